/* Arm (thumbv7em / thumbv8m.main): one map for QEMU mps2-an386 (M4F), mps2-an500 (M7) and
   mps3-an547 (M55). The an547 is the smallest: ITCM 512 KiB at 0x0, DTCM 512 KiB at
   0x2000_0000 (the mps2 boards have 4 MiB at each). Code, read-only data and the int8
   model go to FLASH; .data/.bss (the arena and the outputs) and the stack to RAM. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 512K
  RAM   : ORIGIN = 0x20000000, LENGTH = 512K
}
