//! Peak stack use by painting: fill the unused stack with a pattern at start, and after the
//! work find the lowest word that changed. The stack grows down from `_stack_start` (top of
//! RAM) to `_stack_end` (end of the statics), both from cortex-m-rt's linker script.
//!
//! The only `unsafe` of the firmware: volatile access to stack memory below the live stack,
//! which no Rust object owns.
#![allow(unsafe_code)]

const PATTERN: u32 = 0xC0DE_57AC;
/// Words left unpainted below the current stack pointer (the painting loop's own frame).
const MARGIN: usize = 64;

unsafe extern "C" {
    static _stack_start: u32;
    static _stack_end: u32;
}

fn bounds() -> (usize, usize) {
    // Only the addresses of the linker symbols are taken, never their contents.
    (
        core::ptr::addr_of!(_stack_end) as usize,
        core::ptr::addr_of!(_stack_start) as usize,
    )
}

/// Bytes reserved for the stack (top of RAM down to the end of the statics).
pub fn size() -> usize {
    let (lo, hi) = bounds();
    hi - lo
}

/// Paints the free stack below the current stack pointer. Call first thing in `main`.
pub fn paint() {
    let (lo, _) = bounds();
    let sp = cortex_m::register::msp::read() as usize;
    let end = sp.saturating_sub(MARGIN * 4) & !3;
    let mut p = lo;
    while p < end {
        // SAFETY: `[lo, end)` lies between the end of the statics and below the live stack
        // (with a margin), is word-aligned, and is not referenced by any Rust object.
        unsafe { core::ptr::write_volatile(p as *mut u32, PATTERN) };
        p += 4;
    }
}

/// Peak stack use in bytes since [`paint`]: top of RAM minus the lowest overwritten word.
pub fn peak() -> usize {
    let (lo, hi) = bounds();
    let mut p = lo;
    // SAFETY: reads of aligned words in the stack region `[lo, hi)`.
    while p < hi && unsafe { core::ptr::read_volatile(p as *const u32) } == PATTERN {
        p += 4;
    }
    hi - p
}
