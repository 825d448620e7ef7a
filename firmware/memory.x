/* The MPS2 boards QEMU models (AN386: Cortex-M4, AN500: Cortex-M7): 4 MiB of SSRAM at 0 for
   code, 4 MiB at 0x20000000 for data. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM : ORIGIN = 0x20000000, LENGTH = 4M
}
