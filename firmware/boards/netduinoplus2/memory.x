/* The stm32f4 layout for QEMU's netduinoplus2 (an STM32F405): flash and the statics' 128 KiB
   where the part has them; the 64 KiB stack, which the part keeps in its CCM at 0x10000000,
   in the SRAM that QEMU 7.2's model has beyond 128 KiB (it models 192 KiB there and no CCM).
   Same sizes, so the same budgets hold. */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
  STACK : ORIGIN = 0x20020000, LENGTH = 64K
}

_stack_start = ORIGIN(STACK) + LENGTH(STACK);
_stack_end = ORIGIN(STACK);
