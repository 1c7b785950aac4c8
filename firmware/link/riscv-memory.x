/* RISC-V (riscv32imac): QEMU virt with -bios none jumps to the start of RAM, 0x8000_0000
   (128 MiB by default); everything is loaded there from the ELF. 16 MiB are used. */
MEMORY
{
  RAM : ORIGIN = 0x80000000, LENGTH = 16M
}
REGION_ALIAS("REGION_TEXT", RAM);
REGION_ALIAS("REGION_RODATA", RAM);
REGION_ALIAS("REGION_DATA", RAM);
REGION_ALIAS("REGION_BSS", RAM);
REGION_ALIAS("REGION_HEAP", RAM);
REGION_ALIAS("REGION_STACK", RAM);
