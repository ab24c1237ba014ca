/* QEMU mps2-an386 (Cortex-M4): ZBT SSRAM1 (4 MiB) at 0 holds code and constants, SSRAM2/3
   (4 MiB) at 0x2000_0000 holds data and the stack (checked with QEMU's `info mtree`). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
