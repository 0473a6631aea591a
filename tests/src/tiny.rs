//! A tiny, fully deterministic model (MLP encoder, NH = 4) for blob tests: small enough that
//! its whole byte string is pinned as a golden file.

use tfstl::adapt::AdaptConfig;
use tfstl::dynamics::Bicycle;
use tfstl::encoder::{MlpEncoder, MlpEncoderParams};
use tfstl::model::{Model, ModelConfig, ModelParams};
use tfstl::nn::ParamSet;
use tfstl::policy::Standardise;
use tfstl::stl::{Cmp, EnvTerm, Formula, Interval, MapField, SignalMap, SignalSet, SignalTemplate};
use tfstl::weights::Provenance;

/// Environment parameters.
pub const NP: usize = 1;
/// Code size.
pub const NE: usize = 3;
/// Hidden size.
pub const NH: usize = 4;
/// Formula capacity.
pub const CAP: usize = 32;
/// Signals.
pub const NS: usize = 4;
/// Template terms.
pub const NT: usize = 4;

/// The owned weights type.
pub type Params = ModelParams<MlpEncoderParams<NP, NE>, NH, NE>;
/// The model type.
pub type TinyModel<'a> = Model<'a, MlpEncoder<'a, NP, NE>, NH, NE, CAP, NS, NT>;

/// Weights `0.01 · ((7 i) mod 23 − 11)` over all scalars in [`ParamSet`] order.
pub fn params() -> Box<Params> {
    let mut p = Box::new(Params {
        encoder: MlpEncoderParams::zeros(),
        init: tfstl::encoder::InitStateParams::zeros(),
        lstm: tfstl::nn::LstmParams::zeros(),
        head: tfstl::nn::DenseParams::zeros(),
    });
    let mut k = 0usize;
    for i in 0..Params::TENSORS {
        for v in p.tensor_mut(i) {
            *v = 0.01 * (((7 * k) % 23) as f32 - 11.0);
            k += 1;
        }
    }
    p
}

/// The coverage spec with its signal template (`x_cov` is environment parameter 0).
pub fn config() -> ModelConfig<CAP, NS, NT> {
    let mut s = SignalSet::new();
    s.push(
        "d_cov",
        SignalMap::Circle {
            x: 0,
            y: 1,
            centre: [0.0, 3.5],
            radius: 2.0,
        },
    )
    .unwrap();
    s.push("V", SignalMap::Component { index: 3 }).unwrap();
    s.push(
        "d_goal",
        SignalMap::Circle {
            x: 0,
            y: 1,
            centre: [5.0, 13.0],
            radius: 1.0,
        },
    )
    .unwrap();
    s.push(
        "d_obs",
        SignalMap::Circle {
            x: 0,
            y: 1,
            centre: [2.5, 9.0],
            radius: 1.5,
        },
    )
    .unwrap();
    let mut t = SignalTemplate::fixed(s);
    t.push_term(EnvTerm {
        signal: 0,
        field: MapField::CentreX,
        env: 0,
        coeff: 1.0,
    })
    .unwrap();
    t.push_term(EnvTerm {
        signal: 3,
        field: MapField::CentreX,
        env: 0,
        coeff: 0.5,
    })
    .unwrap();
    ModelConfig {
        dynamics: Bicycle::PAPER,
        input: Standardise {
            mean: [5.0, 4.0, 1.5, 1.0],
            std: [2.5, 5.0, 0.7, 0.8],
        },
        controls: Standardise {
            mean: [0.0, 0.0],
            std: [1.0, 0.15],
        },
        horizon: 55,
        env_dim: 1,
        formula: paper_formula(),
        signals: t,
        adapt: AdaptConfig::default(),
    }
}

/// `((F G[0,8] (d_cov < 0 & V < 2)) U (F G (d_goal < 0 & V < 0.5))) & G !(d_obs < 0)`.
pub fn paper_formula() -> Formula<CAP> {
    let mut f = Formula::new();
    let a = f.pred(0, Cmp::Lt, 0.0).unwrap();
    let b = f.pred(1, Cmp::Lt, 2.0).unwrap();
    let cov = f.and(a, b).unwrap();
    let g = f.always(Interval::bounded(0, 8).unwrap(), cov).unwrap();
    let lhs = f.eventually(Interval::ALL, g).unwrap();
    let c = f.pred(2, Cmp::Lt, 0.0).unwrap();
    let d = f.pred(1, Cmp::Lt, 0.5).unwrap();
    let goal = f.and(c, d).unwrap();
    let gg = f.always(Interval::ALL, goal).unwrap();
    let rhs = f.eventually(Interval::ALL, gg).unwrap();
    let u = f.until(Interval::ALL, lhs, rhs).unwrap();
    let o = f.pred(3, Cmp::Lt, 0.0).unwrap();
    let no = f.not(o).unwrap();
    let safe = f.always(Interval::ALL, no).unwrap();
    f.and(u, safe).unwrap();
    f
}

/// Fixed provenance (no date, so the bytes are reproducible).
pub fn provenance() -> Provenance<'static> {
    Provenance {
        producer: "tfstl-tests tiny",
        source: "tests/src/tiny.rs",
        seed: 7,
        created: "2026-01-01",
        note: "golden",
    }
}
