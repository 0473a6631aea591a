/* STM32F405/407: 1 MiB flash, 128 KiB SRAM (SRAM1 + SRAM2, contiguous) for the statics, and
   the 64 KiB core-coupled memory (CCM: data bus only, zero wait states, no DMA, no code) for
   the stack, which is data only and never a DMA buffer. */
MEMORY
{
  FLASH  : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM    : ORIGIN = 0x20000000, LENGTH = 128K
  CCMRAM : ORIGIN = 0x10000000, LENGTH = 64K
}

_stack_start = ORIGIN(CCMRAM) + LENGTH(CCMRAM);
_stack_end = ORIGIN(CCMRAM);
