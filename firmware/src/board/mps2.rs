//! QEMU's MPS2 FPGA images: `mps2-an386` (Cortex-M4F, the default) and `mps2-an500`
//! (Cortex-M7, feature `mps2-an500`). Semihosting for output and exit; SysTick counts
//! instructions under `-icount shift=0`. Their DWT is QEMU's, which does not count.

use super::Board;
use super::systick::{self, Clock};
use cortex_m_semihosting::{debug, hprintln};
use tfstl_episodes::line::{self, Count, CounterKind};

/// The SysTick clock QEMU gives both images (their 25 MHz SYSCLK): 40 instructions per tick.
const CORE_HZ: u64 = 25_000_000;

/// An MPS2 image under QEMU.
pub struct Mps2 {
    clock: Clock,
    cpuid: u32,
}

impl Board for Mps2 {
    fn start(p: cortex_m::Peripherals) -> Self {
        Mps2 {
            cpuid: p.CPUID.base.read(),
            clock: Clock::start(p.SYST),
        }
    }

    fn describe(&self) -> line::Board<&'static str> {
        line::Board {
            name: if cfg!(feature = "mps2-an500") {
                "mps2-an500"
            } else {
                "mps2-an386"
            },
            cpuid: self.cpuid,
            sysclk_hz: CORE_HZ as u32,
            clock: "fixed",
            flash_ws: None,
            counter: CounterKind::Instructions,
        }
    }

    #[inline(always)]
    fn now(&self) -> u64 {
        self.clock.ticks()
    }

    fn count(&self, start: u64, end: u64) -> Count {
        Count {
            kind: CounterKind::Instructions,
            n: systick::instructions(start, end, CORE_HZ),
        }
    }

    fn write_line(args: core::fmt::Arguments<'_>) {
        hprintln!("{}", args);
    }

    fn exit(ok: bool) -> ! {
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
}
