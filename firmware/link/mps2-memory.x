/* The thumbv7em firmware (96x64, and `--features qvga`) on QEMU mps2-an386 (M4F) and mps2-an500
   (M7), whose maps share (QEMU hw/arm/mps2.c): ZBT SSRAM1, 4 MiB at 0x0 (code, the model and
   the image pair: "flash"), and ZBT SSRAM2&3, 4 MiB at 0x2000_0000 (.data/.bss: the
   509 KiB arena, the 375 KiB of outputs; and the stack). Their PSRAMs (16 MiB; at
   0x2100_0000 on the an386, 0x6000_0000 on the an500) stay unused, so one ELF runs on both. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
