//! A blob either runs or is refused at decode: every value a configuration or a tensor may
//! carry is bounded to where the arithmetic stays finite (each bound with the exact error that
//! names it, the bound itself accepted), and a model that decodes resets and steps. What a
//! decoder cannot know — the caller's horizon and sample capacity — `Model::reset` refuses.

use tfstl::controller::{StepError, Strategy};
use tfstl::dynamics::{Bicycle, ParamError};
use tfstl::encoder::{Cnn, CnnParams, InitStateParams, MlpEncoder, MlpEncoderTape};
use tfstl::model::{ConfigError, ModelParams, ModelState, ResetError};
use tfstl::nn::{DenseParams, LstmParams, ParamSet};
use tfstl::policy::Standardise;
use tfstl::stl::{Mode, SignalError, SignalMap};
use tfstl::weights::tensors::TENSOR_LIMIT;
use tfstl::weights::{AlignedBlob, BlobError, decode, encode};
use tfstl_tests::mutate::RawBlob;
use tfstl_tests::tiny::{self, CAP, NE, NH, NP, NS, NT};

type Mlp<'a> = MlpEncoder<'a, NP, NE>;
type SmallCnn<'a> = Cnn<'a, 4, 64, 4, 8, 17, 4, 2, 4>;
/// The tiny blob's horizon, four samples.
type State = ModelState<NH, 55, 56, 4, NS, CAP>;

fn raw() -> RawBlob {
    let b = encode(&*tiny::params(), &tiny::config(), &tiny::provenance(), 0).unwrap();
    RawBlob::parse::<CAP, NS, NT>(&b)
}

fn dec(b: &RawBlob) -> Result<(), BlobError> {
    let a = AlignedBlob::new(&b.write());
    decode::<Mlp, NH, NE, CAP, NS, NT>(a.bytes()).map(|_| ())
}

fn config(e: ConfigError) -> Result<(), BlobError> {
    Err(BlobError::Config(e))
}

fn out_of_range(field: &'static str) -> Result<(), BlobError> {
    config(ConfigError::OutOfRange { field })
}

/// `f` applied to the tiny blob's configuration.
fn edited(f: impl FnOnce(&mut RawBlob)) -> Result<(), BlobError> {
    let mut b = raw();
    f(&mut b);
    dec(&b)
}

#[test]
fn the_plant_is_bounded() {
    let domain = |field| config(ConfigError::Dynamics(ParamError::OutOfDomain { field }));
    // A control box of ±3e38: its width overflows, every control would be non-finite.
    let huge = edited(|b| {
        b.config.dynamics.u_min[0] = -3e38;
        b.config.dynamics.u_max[0] = 3e38;
    });
    assert_eq!(huge, domain("a_min"));
    assert_eq!(
        edited(|b| b.config.dynamics.u_max[0] = 1.1e6),
        domain("a_max")
    );
    assert_eq!(edited(|b| b.config.dynamics.l_r = 1e-7), domain("l_r"));
    assert_eq!(edited(|b| b.config.dynamics.dt = 2e6), domain("dt"));
    let limits = edited(|b| {
        b.config.dynamics.u_min[0] = -Bicycle::LIMIT;
        b.config.dynamics.u_max[0] = Bicycle::LIMIT;
        b.config.dynamics.l_f = Bicycle::MIN_LENGTH;
    });
    assert_eq!(limits, Ok(()));
}

#[test]
fn standardisations_are_bounded() {
    let lim = Standardise::<4>::LIMIT;
    let tiny_std = Standardise::<4>::MIN_STD;
    let below = f32::from_bits(tiny_std.to_bits() - 1);
    assert_eq!(
        edited(|b| b.config.input_std[2] = 0.0),
        out_of_range("input.std")
    );
    assert_eq!(
        edited(|b| b.config.input_std[1] = below),
        out_of_range("input.std")
    );
    assert_eq!(
        edited(|b| b.config.input_std[0] = 2e6),
        out_of_range("input.std")
    );
    assert_eq!(
        edited(|b| b.config.input_mean[3] = -2e6),
        out_of_range("input.mean")
    );
    assert_eq!(
        edited(|b| b.config.input_mean[0] = f32::NAN),
        out_of_range("input.mean")
    );
    assert_eq!(
        edited(|b| b.config.control_std[1] = f32::INFINITY),
        out_of_range("controls.std")
    );
    assert_eq!(
        edited(|b| b.config.control_mean[0] = 3e38),
        out_of_range("controls.mean")
    );
    let edges = edited(|b| {
        b.config.input_std = [tiny_std, lim, 1.0, 1.0];
        b.config.input_mean = [lim, -lim, 0.0, 0.0];
    });
    assert_eq!(edges, Ok(()));
}

#[test]
fn the_smooth_temperature_is_bounded() {
    for beta in [1e-45, 0.9e-6, 1.1e6, f32::INFINITY, 0.0, -1.0, f32::NAN] {
        assert_eq!(
            edited(|b| b.config.adapt.mode = Mode::Smooth { beta }),
            out_of_range("adapt.beta"),
            "{beta}"
        );
    }
    for beta in [Mode::MIN_BETA, 0.5, 50.0, Mode::MAX_BETA] {
        assert_eq!(
            edited(|b| b.config.adapt.mode = Mode::Smooth { beta }),
            Ok(())
        );
    }
}

#[test]
fn signal_maps_are_bounded() {
    let bad = config(ConfigError::Signals(SignalError::BadParameter));
    // Weights of ±3e38 would sum infinities of both signs to NaN.
    let affine = edited(|b| {
        b.config.maps[1] = SignalMap::Affine {
            weights: [3e38, -3e38, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            bias: 0.0,
        }
    });
    assert_eq!(affine, bad);
    let far = edited(|b| {
        if let SignalMap::Circle { centre, .. } = &mut b.config.maps[0] {
            centre[1] = -1.5e6;
        }
    });
    assert_eq!(far, bad);
    let edge = edited(|b| {
        b.config.maps[1] = SignalMap::Affine {
            weights: [
                SignalMap::LIMIT,
                -SignalMap::LIMIT,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
            ],
            bias: SignalMap::LIMIT,
        }
    });
    assert_eq!(edge, Ok(()));
}

#[test]
fn tensors_are_bounded() {
    let set = |name: &str, v: f32| {
        edited(|b| {
            let t = b.tensors.iter_mut().find(|t| t.name == name).unwrap();
            t.data[4..8].copy_from_slice(&v.to_le_bytes());
        })
    };
    let past = f32::from_bits(TENSOR_LIMIT.to_bits() + 1);
    assert_eq!(
        set("lstm.w_hh", past),
        Err(BlobError::TensorRange { name: "lstm.w_hh" })
    );
    assert_eq!(
        set("head.b", -1e30),
        Err(BlobError::TensorRange { name: "head.b" })
    );
    assert_eq!(
        set("init.c.l0.wa", f32::NAN),
        Err(BlobError::NonFinite {
            name: "init.c.l0.wa"
        })
    );
    assert_eq!(set("lstm.w_hh", TENSOR_LIMIT), Ok(()));
    assert_eq!(set("enc.l1.w", -TENSOR_LIMIT), Ok(()));
    // A negative BatchNorm variance (its square root is taken).
    let mut cnn = RawBlob::parse::<CAP, NS, NT>(&cnn_seed());
    let var = cnn
        .tensors
        .iter_mut()
        .find(|t| t.name == "cnn.bn.var")
        .unwrap();
    var.data[8..12].copy_from_slice(&(-1e-3f32).to_le_bytes());
    let a = AlignedBlob::new(&cnn.write());
    assert_eq!(
        decode::<SmallCnn, NH, 4, CAP, NS, NT>(a.bytes())
            .map(|_| ())
            .unwrap_err(),
        BlobError::TensorRange { name: "cnn.bn.var" }
    );
}

fn cnn_seed() -> Vec<u8> {
    let mut p = Box::new(ModelParams::<CnnParams<4, 4, 8>, NH, 4> {
        encoder: CnnParams::zeros(),
        init: InitStateParams::zeros(),
        lstm: LstmParams::zeros(),
        head: DenseParams::zeros(),
    });
    let mut k = 0usize;
    for i in 0..<ModelParams<CnnParams<4, 4, 8>, NH, 4> as ParamSet>::TENSORS {
        for v in p.tensor_mut(i) {
            *v = 0.01 * (((7 * k) % 23) as f32 - 11.0);
            k += 1;
        }
    }
    p.encoder.bn_var = [0.5; 4];
    encode(&*p, &tiny::config(), &tiny::provenance(), 64).expect("cnn seed")
}

/// The caller's capacities are checked where they meet the model: the horizon and, for an
/// adapting controller, the sample count.
#[test]
fn reset_refuses_what_the_state_cannot_hold() {
    let b = encode(&*tiny::params(), &tiny::config(), &tiny::provenance(), 0).unwrap();
    let a = AlignedBlob::new(&b);
    let model = decode::<Mlp, NH, NE, CAP, NS, NT>(a.bytes()).unwrap().model;
    let mut st = Box::new(State::new());
    let mut scratch = MlpEncoderTape::zeros();
    let x = [4.5, -3.0, 1.3, 0.8];
    for (strategy, samples, want) in [
        (
            Strategy::TfStar(1),
            5,
            Err(ResetError::SampleCapacity {
                samples: 5,
                capacity: 4,
            }),
        ),
        (
            Strategy::TfStar(3),
            0,
            Err(ResetError::SampleCapacity {
                samples: 0,
                capacity: 4,
            }),
        ),
        (Strategy::TfStar(3), 4, Ok(())),
        (Strategy::Tf, 5, Ok(())),
        (Strategy::OpenLoop, 0, Ok(())),
    ] {
        let mut ctl = model.controller(strategy);
        ctl.adapt.samples = samples;
        let fresh = Box::new(State::new());
        let mut probe = fresh.clone();
        let got = model.reset(&ctl, &mut probe, &[5.0], &[5.0], &x, 1, &mut scratch);
        assert_eq!(got, want, "{strategy:?} with {samples} samples");
        if got.is_err() {
            assert!(probe.same_state(&fresh), "a refused reset changes nothing");
        }
        model
            .reset(
                &model.controller(Strategy::Tf),
                &mut st,
                &[5.0],
                &[5.0],
                &x,
                1,
                &mut scratch,
            )
            .unwrap();
    }
    // The state's own horizon, and states beyond the plant's limits.
    type Short = ModelState<NH, 54, 55, 4, NS, CAP>;
    let ctl = model.controller(Strategy::Tf);
    assert_eq!(
        model.reset(
            &ctl,
            &mut Box::new(Short::new()),
            &[5.0],
            &[5.0],
            &x,
            1,
            &mut scratch
        ),
        Err(ResetError::Horizon {
            model: 55,
            state: 54
        })
    );
    let far = [4.5, 3e38, 1.3, 0.8];
    assert!(matches!(
        model.reset(&ctl, &mut st, &[5.0], &[5.0], &far, 1, &mut scratch),
        Err(ResetError::State(tfstl::dynamics::StateError::AboveMax {
            index: 1,
            ..
        }))
    ));
    // An environment that moves a map beyond its limits.
    assert_eq!(
        model.reset(&ctl, &mut st, &[3e30], &[5.0], &x, 1, &mut scratch),
        Err(ResetError::Environment(SignalError::BadParameter))
    );
    let ctl = model.controller(Strategy::TfStar(1));
    model
        .reset(&ctl, &mut st, &[5.0], &[5.0], &x, 1, &mut scratch)
        .unwrap();
    assert!(matches!(
        ctl.step(&mut st, &[4.5, -3.0, -2e6, 0.8]),
        Err(StepError::State(tfstl::dynamics::StateError::BelowMin {
            index: 2,
            ..
        }))
    ));
}
