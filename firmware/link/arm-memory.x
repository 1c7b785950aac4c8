/* thumbv8m.main on QEMU mps3-an547 (M55): ITCM 512 KiB at 0x0, DTCM 512 KiB at 0x2000_0000,
   the QSPI flash (8 MiB, execute-in-place ROM) at 0x2800_0000 (thumbv7em, the mps2 boards,
   uses link/mps2-memory.x: 4 MiB at each). Code and read-only data go to the ITCM (FLASH),
   the int8 model to the QSPI flash (`.urs_model`, as on a board whose model lives in external
   flash: the ITCM keeps the hot code), .data/.bss (the arena and the outputs) and the stack
   to RAM. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 512K
  RAM   : ORIGIN = 0x20000000, LENGTH = 512K
  QSPI  : ORIGIN = 0x28000000, LENGTH = 8M
}

SECTIONS
{
  .urs_model : ALIGN(16)
  {
    KEEP(*(.urs_model .urs_model.*));
  } > QSPI
} INSERT AFTER .rodata;
