//! A free-running 64-bit SysTick tick counter, and instructions from ticks under QEMU's
//! `-icount shift=0` (one instruction per virtual nanosecond).

use core::sync::atomic::{AtomicU32, Ordering};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::{SCB, SYST};
use cortex_m_rt::exception;

const RELOAD: u32 = 0x00FF_FFFF;

static WRAPS: AtomicU32 = AtomicU32::new(0);

#[exception]
fn SysTick() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

/// SysTick at its full 24-bit reload, wraps counted by its exception.
pub struct Clock {
    _syst: SYST,
}

impl Clock {
    /// Starts SysTick (core clock, reload 2²⁴ − 1, wrap interrupt on).
    pub fn start(mut syst: SYST) -> Self {
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(RELOAD);
        syst.clear_current();
        syst.enable_interrupt();
        syst.enable_counter();
        Clock { _syst: syst }
    }

    /// Ticks since [`Clock::start`]. A wrap that happened but whose exception is still pending
    /// is counted too.
    pub fn ticks(&self) -> u64 {
        cortex_m::interrupt::free(|_| {
            let mut hi = WRAPS.load(Ordering::Relaxed);
            let mut v = SYST::get_current();
            if SCB::is_pendst_pending() {
                hi += 1;
                v = SYST::get_current();
            }
            (u64::from(hi) << 24) | u64::from(RELOAD - v)
        })
    }
}

/// Instructions between two tick readings when SysTick runs at `core_hz` under `-icount
/// shift=0`: `ticks × 10⁹ / core_hz`, exact when `core_hz` divides 10⁹ (25 MHz: 40 per
/// tick), otherwise to within one tick's worth.
pub const fn instructions(start: u64, end: u64, core_hz: u64) -> u64 {
    let ticks = end.saturating_sub(start);
    if 1_000_000_000 % core_hz == 0 {
        ticks * (1_000_000_000 / core_hz)
    } else {
        ticks * 1_000_000_000 / core_hz
    }
}
