//! Hostile input for the runtime decoder: raw damage (CRCs left alone) must always be an
//! `Err`; structure-aware damage (CRCs repaired, so postcard, configuration and tensor checks
//! run) must decode to a model that then resets and steps without an error, or be a typed
//! `Err` — and nothing panics.
//! Seeds: the golden MLP blob and a small CNN blob.

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use std::sync::Mutex;
use tfstl::controller::{ControllerState, Strategy};
use tfstl::encoder::{Cnn, CnnParams, CnnScratch, InitStateParams, MlpEncoder, MlpEncoderTape};
use tfstl::model::ModelParams;
use tfstl::model::ResetError;
use tfstl::nn::{DenseParams, LstmParams, ParamSet};
use tfstl::weights::{AlignedBlob, BlobError, Body, HEADER_LEN, decode, encode};
use tfstl_tests::mutate::{self, RawBlob};
use tfstl_tests::tiny::{self, CAP, NE, NH, NP, NS, NT};

/// Cases per property.
const RAW_CASES: u32 = 10_000;
const BODY_CASES: u32 = 4_000;
const HEADER_CASES: u32 = 2_000;
const SEMANTIC_CASES: u32 = 6_000;

type Mlp<'a> = MlpEncoder<'a, NP, NE>;
/// CNN on 64-pixel images: code 2 × 2.
type SmallCnn<'a> = Cnn<'a, 4, 64, 4, 8, 17, 4, 2, 4>;
type State = ControllerState<4, 2, NH, 55, 56, 4, NS, CAP>;

fn mlp_seed() -> Vec<u8> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/golden/tiny.tfw");
    std::fs::read(path).expect("golden/tiny.tfw")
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

/// What decoding saw, by outcome.
#[derive(Default)]
struct Seen {
    ok: usize,
    errors: Vec<String>,
}

impl Seen {
    fn note(&mut self, r: &Result<(), BlobError>) {
        match r {
            Ok(()) => self.ok += 1,
            Err(e) => {
                let kind = format!("{e:?}");
                let kind = kind.split(['(', ' ', '{']).next().unwrap_or("").to_owned();
                if !self.errors.contains(&kind) {
                    self.errors.push(kind);
                }
            }
        }
    }
}

/// Decodes with both seeds' types; a model that decodes runs: it resets and steps (TF, TF*-1)
/// from valid inputs without an error, unless the state cannot hold it (another horizon, more
/// adaptation samples than four), which reset names. The environment is `[5, …]`, or the zero
/// environment where the blob's template moves a map out of bounds for that one (the zero
/// environment gives the maps the decoder checked).
fn decode_and_run(bytes: &[u8]) -> [Result<(), BlobError>; 2] {
    let a = AlignedBlob::new(bytes);
    let mlp = decode::<Mlp, NH, NE, CAP, NS, NT>(a.bytes()).map(|d| {
        let mut scratch = MlpEncoderTape::zeros();
        run(&d.model, &[0.5], &mut scratch);
    });
    let cnn = decode::<SmallCnn, NH, 4, CAP, NS, NT>(a.bytes()).map(|d| {
        let image = Box::new([[[1.0f32; 64]; 64]; 4]);
        let mut scratch = Box::new(CnnScratch::<4, 17, 4>::zeros());
        run(&d.model, &image, &mut scratch);
    });
    [mlp, cnn]
}

/// Resets and steps a decoded model; panics (a property failure) on any error a valid input
/// cannot explain.
fn run<E: tfstl::model::EnvEncoder<NE2>, const NE2: usize>(
    m: &tfstl::model::Model<'_, E, NH, NE2, CAP, NS, NT>,
    input: &E::Input,
    scratch: &mut E::Scratch,
) {
    let plant = m.config.dynamics;
    // A valid state: the speed inside the blob's range.
    let v = 0.8f32.clamp(plant.v_min, plant.v_max);
    let x0 = [4.5, -3.0, 1.3, v];
    for strategy in [Strategy::Tf, Strategy::TfStar(1)] {
        let ctl = m.controller(strategy);
        let mut st = Box::new(State::new());
        let mut reset = Err(ResetError::NonFinite);
        for e in [5.0, 0.0] {
            let env = vec![e; m.config.env_dim as usize];
            reset = m.reset(&ctl, &mut st, &env, input, &x0, 1, scratch);
            if !matches!(reset, Err(ResetError::Environment(_))) {
                break;
            }
        }
        match reset {
            Ok(()) => {}
            Err(ResetError::Horizon { model, .. }) if model != 55 => return,
            Err(ResetError::SampleCapacity { samples, .. })
                if !(1..=4).contains(&samples) && strategy != Strategy::Tf =>
            {
                continue;
            }
            Err(e) => panic!("a decoded blob failed to reset with {strategy:?}: {e:?}"),
        }
        let mut x = x0;
        for t in 0..3 {
            let (u, _) = ctl.step(&mut st, &x).unwrap_or_else(|e| {
                panic!("a decoded blob failed step {t} of {strategy:?}: {e:?}")
            });
            // The next state from the blob's own plant, while it stays valid.
            let next = tfstl::dynamics::Dynamics::step(&plant, &x, &u);
            if tfstl::dynamics::Dynamics::check_state(&plant, &next).is_ok() {
                x = next;
            }
        }
    }
}

#[test]
fn seeds_decode_and_the_mirror_writes_them_back() {
    for (seed, cap_ok) in [(mlp_seed(), 0), (cnn_seed(), 1)] {
        let r = decode_and_run(&seed);
        assert!(r[cap_ok].is_ok(), "{:?}", r[cap_ok]);
        assert_eq!(RawBlob::parse::<CAP, NS, NT>(&seed).write(), seed);
    }
}

/// Errors a decoder reports only after the body parsed.
fn after_body(e: &BlobError) -> bool {
    matches!(
        e,
        BlobError::Inconsistent { .. }
            | BlobError::Config(_)
            | BlobError::MissingTensor { .. }
            | BlobError::TensorShape { .. }
            | BlobError::NonFinite { .. }
            | BlobError::TensorRange { .. }
            | BlobError::Misaligned { .. }
            | BlobError::UnexpectedTensor
            | BlobError::DuplicateTensor
            | BlobError::TooManyTensors
    )
}

fn property(cases: u32, f: impl Fn(&mut tfstl::rng::Rng, &[u8]) -> Vec<u8>, raw: bool) -> Seen {
    let seeds = [mlp_seed(), cnn_seed()];
    let seen = Mutex::new(Seen::default());
    let mut runner = TestRunner::new(Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    });
    runner
        .run(&(any::<u64>(), 0..2usize), |(s, which)| {
            let mut rng = tfstl::rng::Rng::new(s);
            let bytes = f(&mut rng, &seeds[which]);
            let r = decode_and_run(&bytes);
            // The decoder walks the tensor sequence in place; it must accept exactly the bodies
            // that parse as a collected `Body`.
            let collected = bytes
                .get(HEADER_LEN..)
                .map(|b| postcard::from_bytes::<Body<CAP, NS, NT>>(b).is_ok());
            match &r[which] {
                Err(BlobError::Malformed) => prop_assert_eq!(collected, Some(false)),
                Ok(()) => prop_assert_eq!(collected, Some(true)),
                Err(e) if after_body(e) => prop_assert_eq!(collected, Some(true), "{:?}", e),
                Err(_) => {}
            }
            if raw {
                prop_assert!(
                    r.iter().all(Result::is_err),
                    "raw mutation decoded: seed {s}"
                );
            }
            let mut seen = seen.lock().unwrap();
            seen.note(&r[which]);
            Ok(())
        })
        .unwrap();
    let s = seen.into_inner().unwrap();
    eprintln!("ok {} errors {:?}", s.ok, s.errors);
    s
}

#[test]
fn raw_damage_is_always_rejected() {
    let seen = property(RAW_CASES, mutate::mutate_raw, true);
    assert_eq!(seen.ok, 0);
    for kind in [
        "Truncated",
        "HeaderChecksum",
        "BodyChecksum",
        "TrailingBytes",
    ] {
        assert!(
            seen.errors.iter().any(|e| e == kind),
            "{kind} never seen: {:?}",
            seen.errors
        );
    }
}

#[test]
fn repaired_body_bytes_are_typed_errors_or_models() {
    let seen = property(BODY_CASES, mutate::mutate_body_repaired, false);
    assert!(
        seen.errors.iter().any(|e| e == "Malformed"),
        "{:?}",
        seen.errors
    );
}

#[test]
fn repaired_headers_are_typed_errors_or_models() {
    let seen = property(HEADER_CASES, mutate::mutate_header_repaired, false);
    for kind in [
        "ShapeMismatch",
        "UnsupportedVersion",
        "Inconsistent",
        "Truncated",
    ] {
        assert!(
            seen.errors.iter().any(|e| e == kind),
            "{kind} never seen: {:?}",
            seen.errors
        );
    }
}

#[test]
fn repaired_structure_edits_are_typed_errors_or_models() {
    let seen = property(
        SEMANTIC_CASES,
        |rng, b| {
            let mut raw = RawBlob::parse::<CAP, NS, NT>(b);
            for _ in 0..1 + rng.next_u32() % 3 {
                mutate::mutate_structure(rng, &mut raw);
            }
            if rng.next_u32() % 4 != 0 {
                raw.sync_key();
            }
            raw.write()
        },
        false,
    );
    // Every layer of checks was reached, and some edits still give runnable models.
    assert!(seen.ok > 0, "{:?}", seen.errors);
    for kind in [
        "Config",
        "MissingTensor",
        "TensorShape",
        "NonFinite",
        "TensorRange",
        "UnexpectedTensor",
        "DuplicateTensor",
        "Malformed",
        "Inconsistent",
    ] {
        assert!(
            seen.errors.iter().any(|e| e == kind),
            "{kind} never seen: {:?}",
            seen.errors
        );
    }
}
