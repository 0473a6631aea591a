/* An STM32F407-class budget: 1 MiB flash, 192 KiB RAM. On QEMU's mps2-an386 code runs from
   0x0 and RAM is at 0x20000000 (both larger there; these lengths are the budget). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 192K
}
