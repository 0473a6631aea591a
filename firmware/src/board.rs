//! Board support for QEMU `mps2-an386`: semihosting exit, the SysTick instruction counter and
//! the FPU configuration check.

use core::sync::atomic::{AtomicU32, Ordering};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::{SCB, SYST};
use cortex_m_rt::exception;
use cortex_m_semihosting::debug;

/// Instructions per SysTick tick under `-icount shift=0`: the virtual CPU retires one
/// instruction per ns and SysTick (core clock source) counts at the 25 MHz SYSCLK.
pub const INSTR_PER_TICK: u64 = 40;

const RELOAD: u32 = 0x00FF_FFFF;

static WRAPS: AtomicU32 = AtomicU32::new(0);

#[exception]
fn SysTick() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

/// Ends the emulation: QEMU exits with status 0 for `ok`, 1 otherwise.
pub fn exit(ok: bool) -> ! {
    debug::exit(if ok {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    // Not reached under QEMU; on hardware without a debugger, stop here.
    loop {
        cortex_m::asm::bkpt();
    }
}

/// A free-running 64-bit tick counter: SysTick at its full 24-bit reload, wraps counted by
/// its exception.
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

    /// Instructions between two tick readings.
    pub fn instructions(start: u64, end: u64) -> u64 {
        end.saturating_sub(start) * INSTR_PER_TICK
    }
}

/// FPU state: CPACR (coprocessor access) and FPSCR (rounding, flush-to-zero, default NaN).
#[derive(Clone, Copy, Debug)]
pub struct FpuState {
    /// CPACR; CP10 and CP11 full access is `0x00F0_0000`.
    pub cpacr: u32,
    /// FPSCR.
    pub fpscr: u32,
}

impl FpuState {
    /// Reads the registers.
    pub fn read(scb: &SCB) -> Self {
        FpuState {
            cpacr: scb.cpacr.read(),
            fpscr: cortex_m::register::fpscr::read().bits(),
        }
    }

    /// CP10/CP11 enabled, FZ (bit 24) = 0, DN (bit 25) = 0, RMode (bits 22–23) = nearest:
    /// IEEE-754 arithmetic with subnormals, as on the host — bit-identical results need it.
    pub fn ieee(&self) -> bool {
        self.cpacr & 0x00F0_0000 == 0x00F0_0000 && self.fpscr & (0b1111 << 22) == 0
    }
}
