/* QEMU mps2-an386 (Arm AN386, Cortex-M4 on MPS2): code runs from ZBT SSRAM1 at 0x0 (4 MiB,
   the "flash" here), data lives in ZBT SSRAM2/3 at 0x20000000 (4 MiB). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
