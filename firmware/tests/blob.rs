//! placeholder
#![no_std]
#![no_main]
use cortex_m_rt::entry;
use tfstl_firmware::check::Suite;
#[entry]
fn main() -> ! {
    let mut s = Suite::new("rng");
    s.check("x", true);
    s.finish()
}
