//! The board layer: what the closed loop, the kernels harness and the on-target tests need
//! from a board, behind one trait, [`Board`]; a cargo feature picks the implementation
//! ([`Active`]):
//!
//! | feature | board | output | step counts |
//! |---|---|---|---|
//! | (none) | QEMU `mps2-an386` (Cortex-M4F) | semihosting | instructions (SysTick, `-icount`) |
//! | `mps2-an500` | QEMU `mps2-an500` (Cortex-M7) | semihosting | instructions (SysTick, `-icount`) |
//! | `stm32f4` | STM32F405/407 | USART2, 115 200 Bd, PA2 | cycles (DWT), else instructions |
//! | `netduinoplus2` | `stm32f4` linked for QEMU `netduinoplus2` | USART2 (QEMU's second `-serial`) | instructions (QEMU's DWT does not count) |
//!
//! The closed loop prints through [`outln!`](crate::outln) and times with [`Board::now`] /
//! [`Board::count`]; nothing else of it knows the board.

pub mod systick;

#[cfg(not(feature = "stm32f4"))]
mod mps2;
#[cfg(feature = "stm32f4")]
mod stm32f4;

#[cfg(all(feature = "stm32f4", feature = "mps2-an500"))]
compile_error!("features `stm32f4` (or `netduinoplus2`) and `mps2-an500` pick different boards");

/// The board this build is for.
#[cfg(not(feature = "stm32f4"))]
pub type Active = mps2::Mps2;
/// The board this build is for.
#[cfg(feature = "stm32f4")]
pub type Active = stm32f4::Stm32f4;

use cortex_m::peripheral::SCB;
use tfstl_episodes::line;

/// A board: brings the part up, prints lines, counts the work of a step, and ends the run.
pub trait Board: Sized {
    /// Clocks, console and step counter up; takes the core peripherals it needs.
    fn start(p: cortex_m::Peripherals) -> Self;
    /// The `board` line: name, core, the clock reached, what the counts count.
    fn describe(&self) -> line::Board<&'static str>;
    /// A reading of the step counter (cycles or SysTick ticks, see [`Board::count`]).
    fn now(&self) -> u64;
    /// What ran between two readings of [`Board::now`].
    fn count(&self, start: u64, end: u64) -> line::Count;
    /// Writes one line and its line end to the board's console (before [`Board::start`], a
    /// board whose console needs set-up drops it).
    fn write_line(args: core::fmt::Arguments<'_>);
    /// Ends the run: the host (QEMU, a debug probe) sees status 0 for `ok`, 1 otherwise; a
    /// part with none attached halts.
    fn exit(ok: bool) -> !;
}

/// Prints one line on the board's console, like `println!`.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {
        <$crate::board::Active as $crate::board::Board>::write_line(format_args!($($arg)*))
    };
}

/// Ends the run (see [`Board::exit`]).
pub fn exit(ok: bool) -> ! {
    Active::exit(ok)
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

    /// The `fpu` line.
    pub fn line(&self) -> line::Fpu {
        line::Fpu {
            cpacr: self.cpacr,
            fpscr: self.fpscr,
            ok: self.ieee(),
        }
    }
}
