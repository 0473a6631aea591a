//! The ablation models: read from `weights/ablation/NAME.tfw` (with `NAME.toml`, the training
//! config, beside it) when present, otherwise trained by [`train_model`] — the one place the
//! report calls the training library.
//!
//! The ablations use the NH = 32 MLP-encoder architecture (code 16): the paper-size model
//! (NH 128, CNN over 480 × 480 images) takes too long to train ten times on the two cores this
//! project's reports are made on. The training recipe is the shipped NH = 32 model's
//! ([`SHIPPED_RECIPE`], when present; otherwise `tfstl train`'s defaults, the paper's
//! hyper-parameters) with only γ and K changed; `--quick` shrinks it to a few epochs on a
//! handful of samples so CI can exercise the whole path in seconds.

use super::ReportError;
use crate::train::config::{DemosSection, TrainConfig};
use crate::train::schedule::Schedule;
use crate::train::{TrainOptions, train};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The γ values of the paper's ablation.
pub const GAMMAS: [f32; 5] = [0.0, 0.35, 0.7, 1.4, 2.8];
/// The γ of the K ablation (and of the shipped models).
pub const GAMMA_DEFAULT: f32 = 1.4;
/// The adversarial rounds of the K ablation.
pub const ROUNDS: [usize; 6] = [0, 1, 2, 3, 4, 5];
/// Adversarial rounds of the γ ablation (the recipe's default).
pub const ROUNDS_DEFAULT: usize = 5;
/// The training config of the shipped NH = 32 model, relative to the repository root: the
/// base of the full ablation recipe when it exists.
pub const SHIPPED_RECIPE: &str = "weights/coverage-h32.toml";
/// The shipped demonstrations, relative to the repository root.
pub const DEMOS_DIR: &str = "weights/demos/coverage";

/// One ablation model to obtain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AblationSpec {
    /// Final imitation weight γ.
    pub gamma: f32,
    /// Adversarial rounds K.
    pub rounds: usize,
}

impl AblationSpec {
    /// File stem, e.g. `gamma1.40-k5`.
    pub fn name(&self) -> String {
        format!("gamma{:.2}-k{}", self.gamma, self.rounds)
    }
}

/// Where a model came from.
#[derive(Clone, Debug, PartialEq)]
pub enum Origin {
    /// Read from the shipped folder.
    Shipped,
    /// Trained by this report, taking this many seconds.
    Trained(f64),
}

/// An ablation model ready to evaluate.
#[derive(Clone, Debug, PartialEq)]
pub struct AblationModel {
    /// What it is.
    pub spec: AblationSpec,
    /// The blob.
    pub blob: PathBuf,
    /// Its training config.
    pub config: PathBuf,
    /// Where it came from.
    pub origin: Origin,
}

/// The training recipe with `spec`'s γ and K: `base` (a config file: the shipped model's, its
/// seed kept), or else the built-in one — `tfstl train`'s defaults (the paper's) at NH 32, MLP
/// code 16, with the train branch's tuned NH 32 data and optimiser settings (64 environments ×
/// 2 initial states, 128 × 8 adversarial candidates, weight decay 0.005, step size 1e-3 → 1e-4
/// over the rounds), the shipped 32 demonstrations and seed `seed`; `quick`: a tiny version
/// (8 generated demos, 16 samples, 4 + K epochs).
///
/// γ scales the imitation weight's whole annealing by `γ / γ_base` (`γ_base` the recipe's
/// final full-phase weight, 1.4 by default: start 14 → end 1.4, 0.93 in the rounds), so the
/// recipe's own γ trains the recipe unchanged and γ = 0 is pure STL training.
pub fn recipe(
    spec: &AblationSpec,
    quick: bool,
    seed: u64,
    base: Option<&Path>,
) -> Result<TrainConfig, ReportError> {
    if let (false, Some(path)) = (quick, base) {
        let mut cfg = TrainConfig::from_path(path)
            .map_err(|e| ReportError(format!("ablation recipe: {e}")))?;
        // Paths in the config are relative to its folder; the copy is written elsewhere.
        // Absolute, so the copy's paths still point at the base's files.
        let dir = path.parent().unwrap_or(Path::new("."));
        let dir = &std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
        if let Some(d) = cfg.demos.dir.as_mut().filter(|d| d.is_relative()) {
            *d = dir.join(&*d);
        }
        if cfg.task.ends_with(".toml") && Path::new(&cfg.task).is_relative() {
            cfg.task = dir.join(&cfg.task).display().to_string();
        }
        return Ok(adjust(cfg, spec));
    }
    let base = if quick {
        r#"
[model]
encoder = "mlp"
nh = 32
code = 16
[demos]
generate = 8
[data]
envs = 4
per_env = 4
batch = 8
valid_envs = 4
valid_per_env = 2
[schedule]
full_epochs = 4
round_epochs = 1
[adversarial]
n_adv = 8
envs = 4
per_env = 8
passes = 1
[eval]
episodes = 0
"#
    } else {
        r#"
[model]
encoder = "mlp"
nh = 32
code = 16
[demos]
generate = 32
[data]
envs = 64
per_env = 2
[adversarial]
envs = 128
per_env = 8
[optim]
weight_decay = 0.005
lr_adv = { start = 1e-3, end = 1e-4, centre = 0.5, width = 0.15 }
[eval]
episodes = 0
"#
    };
    let mut cfg = TrainConfig::from_toml(base, "built-in ablation recipe")
        .map_err(|e| ReportError(format!("ablation recipe: {e}")))?;
    if !quick {
        // The shipped demonstrations replace the placeholder (32 generated) where present.
        cfg.demos = demos_section();
    }
    let mut cfg = adjust(cfg, spec);
    cfg.seed = seed;
    Ok(cfg)
}

/// The shipped demonstrations (`weights/demos/coverage`, 32 scripted runs) by absolute path,
/// or 32 freshly generated ones (the same driver) where the folder is missing.
fn demos_section() -> DemosSection {
    let dir = crate::simulate::resolve_weights(Path::new(DEMOS_DIR));
    if dir.join("index.json").exists() {
        let dir = std::fs::canonicalize(&dir).unwrap_or(dir);
        DemosSection {
            dir: Some(dir),
            ..DemosSection::default()
        }
    } else {
        DemosSection {
            generate: Some(32),
            ..DemosSection::default()
        }
    }
}

fn adjust(mut cfg: TrainConfig, spec: &AblationSpec) -> TrainConfig {
    let base = cfg.loss.gamma.end;
    let k = if base > 0.0 { spec.gamma / base } else { 0.0 };
    cfg.eval.episodes = 0;
    let l = &mut cfg.loss;
    l.gamma = Schedule {
        start: l.gamma.start * k,
        end: l.gamma.end * k,
        ..l.gamma
    };
    l.gamma_adv = Schedule {
        start: l.gamma_adv.start * k,
        end: l.gamma_adv.end * k,
        ..l.gamma_adv
    };
    // The ablations study the paper's recipe: no open-loop loss, whatever the base uses.
    l.open_loop = 0.0;
    cfg.schedule.rounds = spec.rounds;
    cfg.created = "tfstl report".into();
    cfg
}

/// Trains the model of `spec` into `dir` (`NAME.toml`, `NAME.tfw` and the trainer's reports);
/// returns the blob's path and the training time in seconds.
pub fn train_model(
    spec: &AblationSpec,
    quick: bool,
    dir: &Path,
    threads: usize,
) -> Result<(PathBuf, f64), ReportError> {
    let name = spec.name();
    let shipped = crate::simulate::resolve_weights(Path::new(SHIPPED_RECIPE));
    let cfg = recipe(
        spec,
        quick,
        1,
        shipped.exists().then_some(shipped.as_path()),
    )?;
    std::fs::create_dir_all(dir)
        .map_err(|e| ReportError(format!("{}: cannot create: {e}", dir.display())))?;
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, cfg.to_toml())
        .map_err(|e| ReportError(format!("{}: {e}", path.display())))?;
    let t = Instant::now();
    let mut sink = Vec::new();
    train(
        &TrainOptions {
            config: path,
            overrides: Vec::new(),
            name: None,
            out_dir: Some(dir.to_path_buf()),
            threads: Some(threads.max(1)),
            resume: false,
            stop_after: None,
            progress: false,
            eval_only: false,
        },
        &mut sink,
    )
    .map_err(|e| ReportError(format!("training {name}: {e}")))?;
    Ok((dir.join(format!("{name}.tfw")), t.elapsed().as_secs_f64()))
}

/// The model of `spec`: `shipped/NAME.tfw` (with `NAME.toml`) when both exist and `quick` is
/// off, else trained into `work`.
pub fn obtain(
    spec: &AblationSpec,
    quick: bool,
    shipped: &Path,
    work: &Path,
    threads: usize,
) -> Result<AblationModel, ReportError> {
    let name = spec.name();
    let (blob, config) = (
        shipped.join(format!("{name}.tfw")),
        shipped.join(format!("{name}.toml")),
    );
    if !quick && blob.exists() && config.exists() {
        return Ok(AblationModel {
            spec: *spec,
            blob,
            config,
            origin: Origin::Shipped,
        });
    }
    let (blob, secs) = train_model(spec, quick, work, threads)?;
    Ok(AblationModel {
        spec: *spec,
        blob,
        config: work.join(format!("{name}.toml")),
        origin: Origin::Trained(secs),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recipes_scale_gamma_and_set_rounds() {
        let base = recipe(
            &AblationSpec {
                gamma: GAMMA_DEFAULT,
                rounds: 5,
            },
            false,
            1,
            None,
        )
        .unwrap();
        let zero = recipe(
            &AblationSpec {
                gamma: 0.0,
                rounds: 2,
            },
            false,
            1,
            None,
        )
        .unwrap();
        assert_eq!(base.loss.gamma.end, 1.4);
        assert_eq!(base.loss.gamma.start, 14.0);
        assert_eq!(zero.loss.gamma.start, 0.0);
        assert_eq!(zero.loss.gamma_adv.end, 0.0);
        assert_eq!(zero.schedule.rounds, 2);
        assert_eq!((base.model.nh, base.model.code), (32, 16));
        // The text form trains the same thing.
        let again = TrainConfig::from_toml(&zero.to_toml(), "x").unwrap();
        assert_eq!(again, zero);
    }

    #[test]
    fn a_base_config_keeps_its_demonstrations_when_copied() {
        let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/coverage-h32.toml");
        let spec = AblationSpec {
            gamma: 0.7,
            rounds: 2,
        };
        let cfg = recipe(&spec, false, 1, Some(base.as_path())).unwrap();
        let dir = cfg
            .demos
            .dir
            .expect("the shipped recipe names its demonstrations");
        assert!(dir.is_absolute(), "{}", dir.display());
        assert!(dir.join("index.json").exists(), "{}", dir.display());
        assert_eq!((cfg.loss.gamma.end, cfg.schedule.rounds), (0.7, 2));
        assert!(
            TrainConfig::from_path(&base).unwrap().loss.open_loop > 0.0,
            "the shipped recipe has the open-loop loss"
        );
        assert_eq!(cfg.loss.open_loop, 0.0, "the ablations train without it");
    }
}
