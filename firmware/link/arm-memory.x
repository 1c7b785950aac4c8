/* thumbv8m.main on QEMU mps3-an547 (M55): ITCM 512 KiB at 0x0, DTCM 512 KiB at 0x2000_0000
   (thumbv7em, the mps2 boards, uses link/mps2-memory.x: 4 MiB at each). Code, read-only data and the int8
   model go to FLASH; .data/.bss (the arena and the outputs) and the stack to RAM. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 512K
  RAM   : ORIGIN = 0x20000000, LENGTH = 512K
}
