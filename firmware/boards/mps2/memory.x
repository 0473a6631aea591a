/* QEMU's mps2-an386 (and mps2-an500): code runs from 0x0, RAM is at 0x20000000 (both larger
   there). These lengths are an STM32F407-class budget: 1 MiB flash, 192 KiB RAM. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 192K
}
