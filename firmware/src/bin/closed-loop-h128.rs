//! Closed-loop coverage episodes with the NH = 128 model (see `tfstl_firmware::closed_loop`).
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use static_cell::{ConstStaticCell, StaticCell};
use tfstl_episodes::fixed::h128::{EPISODES, NE, NH, State};
use tfstl_episodes::fixed::{FwModel, FwScratch};
use tfstl_firmware::closed_loop::{Variant, run};
use tfstl_firmware::{blobs, expected};

static MODEL: StaticCell<FwModel<'static, NH, NE>> = StaticCell::new();
// `new()` is all zero bytes: the state lands in .bss, costing no flash.
static STATE: ConstStaticCell<State> = ConstStaticCell::new(State::new());
static SCRATCH: ConstStaticCell<FwScratch<NE>> = ConstStaticCell::new(FwScratch::zeros());

#[entry]
fn main() -> ! {
    let v = Variant {
        name: "h128",
        blob: &blobs::H128.0,
        episodes: EPISODES,
        expected: expected::H128,
    };
    // The backward pass takes its recurrent product from a transposed copy in flash.
    run(&v, &MODEL, STATE.take(), SCRATCH.take(), |lstm| {
        lstm.with_recurrent_transpose_bytes(&blobs::H128_WHH_T.0)
            .map(Some)
    })
}
