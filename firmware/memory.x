/* QEMU mps2-an386 (Cortex-M4F), per QEMU's hw/arm/mps2.c for the AN385/AN386 images:
 *   0x00000000 .. 0x003fffff  ZBT SSRAM1 (4 MiB): code, loaded by -kernel
 *   0x20000000 .. 0x203fffff  ZBT SSRAM2&3 (4 MiB): data and stack
 * QEMU models both as RAM; we treat SSRAM1 as flash. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
