//! STM32F405/407 (feature `stm32f4`; `netduinoplus2` links it for QEMU's model of the part):
//! 168 MHz from the PLL, flash wait states and the ART accelerator as RM0090 prescribes, the
//! DWT cycle counter, output on USART2 (PA2, 115 200 Bd 8N1).
//!
//! Every wait on the part is bounded and the clock actually reached is reported: QEMU's
//! `netduinoplus2` does not model the RCC or the flash interface (they read 0), so there the
//! oscillators never report ready and the core stays on the 16 MHz HSI as far as the part's
//! registers say. Its DWT does not count either; the counts then come from SysTick, which
//! QEMU runs at the model's fixed 168 MHz whatever the RCC says.
//!
//! Registers are written through the `stm32f4` PAC (see `firmware/README.md` for why not a
//! HAL).

use super::Board;
use super::systick::{self, Clock};
use core::cell::RefCell;
use core::fmt::Write as _;
use core::sync::atomic::{AtomicBool, Ordering};
use cortex_m::interrupt::Mutex;
use cortex_m::peripheral::{DCB, DWT};
use stm32f4::stm32f407 as pac;
use tfstl_episodes::line::{self, Count, CounterKind};

/// The HSE crystal in MHz: `TFSTL_FW_HSE_MHZ` at build time, 8 (the STM32F4 Discovery's)
/// when unset. RM0090 allows 4–26 MHz.
const HSE_MHZ: u32 = match option_env!("TFSTL_FW_HSE_MHZ") {
    Some(s) => parse_mhz(s),
    None => 8,
};

const fn parse_mhz(s: &str) -> u32 {
    let b = s.as_bytes();
    assert!(!b.is_empty() && b.len() <= 2, "TFSTL_FW_HSE_MHZ: 4 to 26");
    let mut v = 0;
    let mut i = 0;
    while i < b.len() {
        assert!(b[i].is_ascii_digit(), "TFSTL_FW_HSE_MHZ: 4 to 26");
        v = v * 10 + (b[i] - b'0') as u32;
        i += 1;
    }
    assert!(v >= 4 && v <= 26, "TFSTL_FW_HSE_MHZ: 4 to 26");
    v
}

/// The internal RC oscillator, the clock out of reset.
const HSI_MHZ: u32 = 16;
/// The PLL's VCO: 336 MHz, so P = 2 gives 168 MHz and Q = 7 the 48 MHz USB/SDIO clock.
const VCO_MHZ: u32 = 336;
/// Flash wait states for 168 MHz at 2.7–3.6 V (RM0090, "Number of wait states according to
/// CPU clock frequency"): 5.
const WAIT_STATES: u8 = 5;
/// Polls of a ready flag before giving up: over 100 ms at the 16 MHz reset clock at four
/// cycles per poll (an HSE crystal starts in a few ms, the PLL locks in well under one).
const SPIN: u32 = 400_000;
/// The SysTick clock of QEMU's `netduinoplus2` model (fixed, not the RCC's).
const QEMU_CORE_HZ: u64 = 168_000_000;
/// The console's baud rate.
const BAUD: u32 = 115_200;

/// PLL M and N for a VCO input of `src_mhz`: 2 MHz where it divides evenly (RM0090 advises 2
/// MHz to limit jitter), else 1 MHz.
const fn pll_m_n(src_mhz: u32) -> (u8, u16) {
    let m = if src_mhz.is_multiple_of(2) {
        src_mhz / 2
    } else {
        src_mhz
    };
    (m as u8, (VCO_MHZ / (src_mhz / m)) as u16)
}

static CONSOLE: Mutex<RefCell<Option<pac::USART2>>> = Mutex::new(RefCell::new(None));
/// The DWT cycle counter did not count: an emulator, whose host takes a semihosting exit.
static EMULATED: AtomicBool = AtomicBool::new(false);

/// What counts the steps.
enum Counter {
    /// DWT CYCCNT.
    Cycles,
    /// SysTick ticks at [`QEMU_CORE_HZ`].
    Ticks(Clock),
}

/// The clock the part reached, read back from its registers.
#[derive(Clone, Copy)]
struct Reached {
    sysclk_hz: u32,
    pclk1_hz: u32,
    source: &'static str,
    wait_states: u8,
}

/// An STM32F405/407.
pub struct Stm32f4 {
    counter: Counter,
    cpuid: u32,
    clock: Reached,
}

/// Polls `ready` at most [`SPIN`] times.
fn wait(mut ready: impl FnMut() -> bool) -> bool {
    (0..SPIN).any(|_| ready())
}

/// Brings the core to 168 MHz: voltage scale 1, HSE (or the HSI where no crystal starts) into
/// the PLL, then, before switching SYSCLK to it, the flash wait states and the ART
/// accelerator, AHB at SYSCLK, APB1 at ÷4 (42 MHz, its maximum), APB2 at ÷2 (84 MHz). A step
/// that times out leaves the core on the HSI with 0 wait states.
// The PAC marks the PLL's M, N and Q fields unsafe (no range in the SVD); the values are
// RM0090's.
#[allow(unsafe_code)]
fn clock_up(rcc: &pac::RCC, flash: &pac::FLASH, pwr: &pac::PWR) -> Reached {
    // 168 MHz needs the regulator's scale 1 (PWR_CR.VOS, its reset value on the F405/407).
    rcc.apb1enr().modify(|_, w| w.pwren().set_bit());
    pwr.cr().modify(|_, w| w.vos().set_bit());

    rcc.cr().modify(|_, w| w.hseon().set_bit());
    let hse = wait(|| rcc.cr().read().hserdy().bit_is_set());
    if !hse {
        rcc.cr().modify(|_, w| w.hseon().clear_bit());
    }
    let (m, n) = pll_m_n(if hse { HSE_MHZ } else { HSI_MHZ });
    rcc.pllcfgr().write(|w| {
        if hse {
            w.pllsrc().hse();
        } else {
            w.pllsrc().hsi();
        }
        w.pllp().div2();
        // SAFETY: M in 2..=63, N in 50..=432, Q in 2..=15 (RM0090, RCC_PLLCFGR): a
        // 1–2 MHz VCO input, a 336 MHz VCO, 168 MHz and 48 MHz outputs.
        unsafe {
            w.pllm().bits(m);
            w.plln().bits(n);
            w.pllq().bits(7)
        }
    });
    rcc.cr().modify(|_, w| w.pllon().set_bit());
    if wait(|| rcc.cr().read().pllrdy().bit_is_set()) {
        // Caches are reset only while disabled (they are at reset); then the new wait
        // states, prefetch and both caches in one write, read back before the switch.
        flash
            .acr()
            .modify(|_, w| w.icen().clear_bit().dcen().clear_bit());
        flash
            .acr()
            .modify(|_, w| w.icrst().set_bit().dcrst().set_bit());
        flash
            .acr()
            .modify(|_, w| w.icrst().clear_bit().dcrst().clear_bit());
        flash.acr().modify(|_, w| {
            w.latency().ws5();
            w.prften().set_bit().icen().set_bit().dcen().set_bit()
        });
        if wait(|| flash.acr().read().latency().bits() == WAIT_STATES) {
            rcc.cfgr()
                .modify(|_, w| w.hpre().div1().ppre1().div4().ppre2().div2());
            rcc.cfgr().modify(|_, w| w.sw().pll());
            wait(|| rcc.cfgr().read().sws().is_pll());
        }
    }
    reached(rcc, flash)
}

/// The clock as the registers say: SYSCLK from CFGR.SWS (and PLLCFGR), APB1 from PPRE1.
fn reached(rcc: &pac::RCC, flash: &pac::FLASH) -> Reached {
    let cfgr = rcc.cfgr().read();
    let pll = rcc.pllcfgr().read();
    let (source, sysclk_hz) = match cfgr.sws().bits() {
        1 => ("hse", HSE_MHZ * 1_000_000),
        2 => {
            let from_hse = pll.pllsrc().bit_is_set();
            let src_hz = if from_hse { HSE_MHZ } else { HSI_MHZ } * 1_000_000;
            let m = u32::from(pll.pllm().bits()).max(1);
            let p = 2 * (u32::from(pll.pllp().bits()) + 1);
            let hz = (src_hz / m) * u32::from(pll.plln().bits()) / p;
            (if from_hse { "pll-hse" } else { "pll-hsi" }, hz)
        }
        _ => ("hsi", HSI_MHZ * 1_000_000),
    };
    let hpre = cfgr.hpre().bits();
    // HPRE 0xxx: ÷1; 1000..1111: ÷2, 4, 8, 16, 64, 128, 256, 512.
    let hclk = if hpre < 8 {
        sysclk_hz
    } else {
        let shift = [1, 2, 3, 4, 6, 7, 8, 9][usize::from(hpre - 8)];
        sysclk_hz >> shift
    };
    // PPRE1 0xx: ÷1; 100..111: ÷2, 4, 8, 16.
    let ppre1 = cfgr.ppre1().bits();
    let pclk1_hz = if ppre1 < 4 { hclk } else { hclk >> (ppre1 - 3) };
    Reached {
        sysclk_hz,
        pclk1_hz,
        source,
        wait_states: flash.acr().read().latency().bits(),
    }
}

/// USART2 on PA2 (AF7), 8N1, transmit only.
fn console_up(rcc: &pac::RCC, gpioa: &pac::GPIOA, usart: pac::USART2, pclk1_hz: u32) {
    rcc.ahb1enr().modify(|_, w| w.gpioaen().set_bit());
    rcc.apb1enr().modify(|_, w| w.usart2en().set_bit());
    gpioa.afrl().modify(|_, w| w.afrl2().af7());
    gpioa.moder().modify(|_, w| w.moder2().alternate());
    // Oversampling by 16: BRR = f_PCLK1 / baud, rounded (mantissa and fraction together).
    let div = (pclk1_hz + BAUD / 2) / BAUD;
    usart.brr().write(|w| {
        w.div_mantissa()
            .set((div >> 4) as u16)
            .div_fraction()
            .set((div & 0xF) as u8)
    });
    usart.cr1().write(|w| w.ue().set_bit().te().set_bit());
    cortex_m::interrupt::free(|cs| CONSOLE.borrow(cs).replace(Some(usart)));
}

/// Starts the DWT cycle counter (DEMCR.TRCENA, then CYCCNT cleared and CTRL.CYCCNTENA set,
/// ARMv7-M ARM C1.8) and reports whether it counts.
fn cycle_counter(dcb: &mut DCB, dwt: &mut DWT) -> bool {
    dcb.enable_trace();
    // The Cortex-M7's DWT has a software lock; elsewhere the write is ignored.
    DWT::unlock();
    if !DWT::has_cycle_counter() {
        return false;
    }
    dwt.set_cycle_count(0);
    dwt.enable_cycle_counter();
    let c0 = DWT::cycle_count();
    cortex_m::asm::delay(64);
    DWT::cycle_count() != c0
}

struct Tx<'u>(&'u pac::USART2);

impl core::fmt::Write for Tx<'_> {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        for b in s.bytes() {
            while self.0.sr().read().txe().bit_is_clear() {}
            self.0.dr().write(|w| w.dr().set(u16::from(b)));
        }
        Ok(())
    }
}

impl Board for Stm32f4 {
    fn start(mut p: cortex_m::Peripherals) -> Self {
        let Some(dp) = pac::Peripherals::take() else {
            Self::exit(false)
        };
        let clock = clock_up(&dp.RCC, &dp.FLASH, &dp.PWR);
        console_up(&dp.RCC, &dp.GPIOA, dp.USART2, clock.pclk1_hz);
        let counter = if cycle_counter(&mut p.DCB, &mut p.DWT) {
            Counter::Cycles
        } else {
            EMULATED.store(true, Ordering::Relaxed);
            Counter::Ticks(Clock::start(p.SYST))
        };
        Stm32f4 {
            counter,
            cpuid: p.CPUID.base.read(),
            clock,
        }
    }

    fn describe(&self) -> line::Board<&'static str> {
        line::Board {
            name: "stm32f4",
            cpuid: self.cpuid,
            sysclk_hz: self.clock.sysclk_hz,
            clock: self.clock.source,
            flash_ws: Some(self.clock.wait_states),
            counter: match self.counter {
                Counter::Cycles => CounterKind::Cycles,
                Counter::Ticks(_) => CounterKind::Instructions,
            },
        }
    }

    #[inline(always)]
    fn now(&self) -> u64 {
        match &self.counter {
            Counter::Cycles => u64::from(DWT::cycle_count()),
            Counter::Ticks(c) => c.ticks(),
        }
    }

    fn count(&self, start: u64, end: u64) -> Count {
        match self.counter {
            // CYCCNT is 32 bits: exact for spans under 2³² cycles (25 s at 168 MHz).
            Counter::Cycles => Count {
                kind: CounterKind::Cycles,
                n: u64::from((end as u32).wrapping_sub(start as u32)),
            },
            Counter::Ticks(_) => Count {
                kind: CounterKind::Instructions,
                n: systick::instructions(start, end, QEMU_CORE_HZ),
            },
        }
    }

    fn write_line(args: core::fmt::Arguments<'_>) {
        cortex_m::interrupt::free(|cs| {
            // A panic while a line is being written finds the console borrowed: dropped.
            if let Ok(mut c) = CONSOLE.borrow(cs).try_borrow_mut()
                && let Some(u) = c.as_mut()
            {
                let mut tx = Tx(u);
                let _ = tx.write_fmt(args);
                let _ = tx.write_str("\r\n");
            }
        });
    }

    fn exit(ok: bool) -> ! {
        // Let the last byte leave the shift register.
        cortex_m::interrupt::free(|cs| {
            if let Ok(c) = CONSOLE.borrow(cs).try_borrow()
                && let Some(u) = c.as_ref()
            {
                wait(|| u.sr().read().tc().bit_is_set());
            }
        });
        // A host that can take a semihosting call: a debug probe (DHCSR.C_DEBUGEN), or QEMU.
        if DCB::is_debugger_attached() || EMULATED.load(Ordering::Relaxed) {
            cortex_m_semihosting::debug::exit(if ok {
                cortex_m_semihosting::debug::EXIT_SUCCESS
            } else {
                cortex_m_semihosting::debug::EXIT_FAILURE
            });
        }
        loop {
            cortex_m::asm::wfi();
        }
    }
}
