//! Test models: seeded random weights at supported shapes, the coverage configuration, and
//! temporary files.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};
use tfstl::adapt::AdaptConfig;
use tfstl::encoder::{CnnParams, InitStateParams, MlpEncoderParams};
use tfstl::model::ModelParams;
use tfstl::nn::{DenseParams, LstmParams, ParamSet};
use tfstl::policy::Standardise;
use tfstl::rng::Rng;
use tfstl::weights::{EncoderLayout, Provenance, encode};
use tfstl_tools::task::Task;
use tfstl_tools::tfw::HostConfig;

pub fn tfstl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tfstl"))
        .args(args)
        .output()
        .expect("run tfstl")
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).expect("utf-8 stdout")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8(o.stderr.clone()).expect("utf-8 stderr")
}

/// Runs and expects success with empty stderr; returns stdout.
pub fn ok(args: &[&str]) -> String {
    let o = tfstl(args);
    assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
    assert_eq!(stderr(&o), "", "{args:?}");
    stdout(&o)
}

/// Runs and expects exit 2, nothing on stdout and one `error: ` line containing `want`.
pub fn fails(args: &[&str], want: &str) -> String {
    let o = tfstl(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(stdout(&o), "", "{args:?}");
    assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
    assert!(err.starts_with("error: "), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains(want), "{args:?}: `{err}` lacks `{want}`");
    err
}

/// A temporary path, removed on drop.
pub struct Tmp(pub PathBuf);

impl Tmp {
    pub fn new(name: &str) -> Tmp {
        static N: AtomicUsize = AtomicUsize::new(0);
        let k = N.fetch_add(1, Ordering::Relaxed);
        Tmp(std::env::temp_dir().join(format!("tfstl-w-{}-{k}-{name}", std::process::id())))
    }

    pub fn with(name: &str, contents: impl AsRef<[u8]>) -> Tmp {
        let t = Tmp::new(name);
        std::fs::write(&t.0, contents).expect("write temp file");
        t
    }

    pub fn path(&self) -> &str {
        self.0.to_str().expect("utf-8 temp path")
    }

    pub fn read(&self) -> Vec<u8> {
        std::fs::read(&self.0).expect("read temp file")
    }
}

impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// A temporary folder, created empty and removed with its contents on drop.
pub struct TmpDir(pub PathBuf);

impl TmpDir {
    pub fn new(tag: &str) -> TmpDir {
        static N: AtomicUsize = AtomicUsize::new(0);
        let k = N.fetch_add(1, Ordering::Relaxed);
        let p = std::env::temp_dir().join(format!("tfstl-d-{}-{k}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).expect("mkdir");
        TmpDir(p)
    }

    pub fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    pub fn path(&self) -> &str {
        s(&self.0)
    }
}

impl Drop for TmpDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A path as `&str` (test paths are UTF-8).
pub fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

pub fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures/pytorch")
        .join(name)
}

/// The built-in coverage task's configuration with the fixture's standardisation.
pub fn coverage_config() -> HostConfig {
    let t = tfstl_tools::convert::task::task_part(&Task::coverage()).unwrap();
    HostConfig {
        dynamics: t.dynamics,
        input: Standardise {
            mean: [5.0, 4.5, 1.5707964, 1.6],
            std: [2.5, 5.0, 0.9, 1.1],
        },
        controls: Standardise {
            mean: [0.0, 0.0],
            std: [1.2, 0.15],
        },
        horizon: t.horizon,
        env_dim: t.env_names.len() as u16,
        formula: t.formula,
        signals: t.signals,
        adapt: AdaptConfig::default(),
    }
}

/// The coverage configuration with the obstacle's threshold changed: a task no build knows.
pub fn custom_config() -> HostConfig {
    let mut c = coverage_config();
    let mut nodes = c.formula.nodes().to_vec();
    for n in &mut nodes {
        if let tfstl::stl::Node::Pred { c: th, .. } = n
            && *th == 2.0
        {
            *th = 1.5;
        }
    }
    c.formula = tfstl::stl::Formula::from_nodes(&nodes).unwrap();
    c
}

pub fn provenance() -> Provenance<'static> {
    Provenance {
        producer: "host-tools tests",
        source: "tests/common",
        seed: 11,
        created: "2026-02-03",
        note: "random weights",
    }
}

fn fill<P: ParamSet>(p: &mut P, seed: u64) {
    let mut rng = Rng::new(seed);
    for i in 0..P::TENSORS {
        for v in p.tensor_mut(i) {
            *v = 0.3 * rng.gaussian();
        }
    }
}

fn blob<EP: EncoderLayout, const NH: usize, const NE: usize>(
    encoder: EP,
    image: u16,
    seed: u64,
    config: &HostConfig,
) -> Vec<u8> {
    let mut p = Box::new(ModelParams::<EP, NH, NE> {
        encoder,
        init: InitStateParams::zeros(),
        lstm: LstmParams::zeros(),
        head: DenseParams::zeros(),
    });
    fill(&mut *p, seed);
    encode(&*p, config, &provenance(), image).unwrap()
}

/// An MLP-encoder blob for the coverage task (1 parameter → code 16, NH 32).
pub fn mlp_blob(seed: u64) -> Vec<u8> {
    blob::<_, 32, 16>(
        MlpEncoderParams::<1, 16>::zeros(),
        0,
        seed,
        &coverage_config(),
    )
}

/// An MLP-encoder blob for [`custom_config`].
pub fn custom_mlp_blob(seed: u64) -> Vec<u8> {
    blob::<_, 32, 16>(
        MlpEncoderParams::<1, 16>::zeros(),
        0,
        seed,
        &custom_config(),
    )
}

/// A CNN blob for the coverage task on 64-pixel images (code 4, NH 32).
pub fn cnn_blob(seed: u64) -> Vec<u8> {
    cnn_blob_for(seed, &coverage_config())
}

/// A CNN blob on 64-pixel images (code 4, NH 32), BatchNorm variances positive.
pub fn cnn_blob_for(seed: u64, config: &HostConfig) -> Vec<u8> {
    let mut p = Box::new(ModelParams::<CnnParams<4, 4, 8>, 32, 4> {
        encoder: CnnParams::zeros(),
        init: InitStateParams::zeros(),
        lstm: LstmParams::zeros(),
        head: DenseParams::zeros(),
    });
    fill(&mut *p, seed);
    for v in &mut p.encoder.bn_var {
        *v = v.abs() + 0.1;
    }
    encode(&*p, config, &provenance(), 64).unwrap()
}
