/* cortex_m.ld: memory map of QEMU's mps2-an386 (Cortex-M4) and mps2-an500 (Cortex-M7)
 * boards: 4 MB of code RAM at 0x00000000 (where the vector table sits), 4 MB of RAM at
 * 0x20000000.  On a board, set FLASH and RAM to its memory regions (an STM32F407:
 * FLASH 0x08000000, 1M; RAM 0x20000000, 128K).  The stack grows down from the top of
 * RAM; newlib's heap (unused by the controller) starts at `end`.
 */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
ENTRY(Reset_Handler)
_estack = ORIGIN(RAM) + LENGTH(RAM);

SECTIONS
{
  .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
  .text : { *(.text*) *(.rodata*) . = ALIGN(4); } > FLASH
  .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH
  _sidata = LOADADDR(.data);
  .data : { . = ALIGN(8); _sdata = .; *(.data*) . = ALIGN(8); _edata = .; } > RAM AT > FLASH
  .bss (NOLOAD) : { . = ALIGN(8); _sbss = .; *(.bss*) *(COMMON) . = ALIGN(8); _ebss = .; } > RAM
  end = .;
  __end__ = .;
}
