//! Every use of the host-tools library (`tfstl_tools`) by the extension goes through this
//! module, so that a move of a host-tools item changes this file only.

use std::path::{Path, PathBuf};

pub use tfstl_tools::closed_loop::{HostState, WORKER_STACK};
pub use tfstl_tools::registry::{
    EncoderInput, HorizonVisitor, HostModel, HostView, ModelVisitor, with_horizon, with_model,
};
pub use tfstl_tools::rollout::{EnvArg, EnvInfo, encoder_input, env_info, env_values};
pub use tfstl_tools::spec::HostFormula;
pub use tfstl_tools::tfw::{EncoderShape, TfwFile};

use tfstl::controller::Strategy;
use tfstl::stl::{Mode, Node};
use tfstl_tools::spec::{SignalNames, parse_host, print, signals_read};

/// A parsed spec whose predicates read signals `0..names.len()`, in order of first appearance.
pub struct ParsedSpec {
    /// The formula (boxed: a host formula is a few KiB).
    pub formula: Box<HostFormula>,
    /// The signals it reads, by index.
    pub names: Vec<String>,
}

/// Parses spec text as `tfstl spec` does; the error is the CLI's one-line message.
pub fn parse_spec(text: &str) -> Result<ParsedSpec, String> {
    let mut names = SignalNames::in_order();
    let f = parse_host(text, &mut names).map_err(|e| e.in_source("spec").to_string())?;
    // Definitions that are never used still name signals; keep only those the formula reads,
    // renumbered densely, so a caller passes exactly the signals that matter.
    let read = signals_read(&f);
    let mut dense = HostFormula::new();
    for node in f.nodes() {
        let node = match *node {
            Node::Pred { signal, cmp, c } => Node::Pred {
                signal: read.binary_search(&signal).map_or(signal, |i| i as u16),
                cmp,
                c,
            },
            other => other,
        };
        dense.push(node).map_err(|e| format!("spec: {e}"))?;
    }
    let all = names.names();
    let names = read
        .iter()
        .map(|&i| all.get(i as usize).cloned().unwrap_or_default())
        .collect();
    Ok(ParsedSpec {
        formula: Box::new(dense),
        names,
    })
}

/// The canonical text of a formula (`tfstl spec check`'s `formula:` line).
pub fn spec_text(f: &HostFormula, names: &[String]) -> String {
    print(f, names)
}

/// `spec eval --explain` as a JSON value: `{"rho", "steps": [{"t", "rho", "formula"}],
/// "decided_by", "lines"}` (`lines`: the text the CLI prints after ρ(0)).
pub fn explain_json(
    f: &HostFormula,
    names: &[String],
    n: usize,
    data: Vec<f32>,
    smooth: bool,
) -> Result<serde_json::Value, String> {
    use tfstl_tools::spec::csv::SignalTable;
    let table = SignalTable::new(names.to_vec(), n, data)
        .ok_or_else(|| "explain needs at least one signal and one sample".to_owned())?;
    let e = tfstl_tools::spec::eval::explain(f, &table).map_err(|e| format!("{e}"))?;
    // Numbers as the CLI writes them (serde's shortest f32 decimals), read back as JSON.
    let num = |x: f32| -> serde_json::Value {
        if x.is_finite() {
            serde_json::to_string(&x)
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok())
                .unwrap_or(serde_json::Value::Null)
        } else if x.is_nan() {
            serde_json::json!("nan")
        } else if x > 0.0 {
            serde_json::json!("inf")
        } else {
            serde_json::json!("-inf")
        }
    };
    let steps: Vec<serde_json::Value> = e
        .steps
        .iter()
        .map(|s| serde_json::json!({"t": s.t, "rho": num(s.rho), "formula": s.text}))
        .collect();
    Ok(serde_json::json!({
        "rho": num(e.rho),
        "steps": steps,
        "decided_by": e.decided_by(names),
        "lines": e.lines(names, smooth),
    }))
}

/// Parses a strategy name as `tfstl rollout --strategy` does.
pub fn parse_strategy(s: &str) -> Result<Strategy, String> {
    tfstl_tools::closed_loop::parse_strategy(s)
}

/// A strategy's CLI name.
pub fn strategy_name(s: Strategy) -> String {
    tfstl_tools::closed_loop::StrategyKind::Runtime(s).name()
}

/// Checks blob bytes as `tfstl inspect` does; the error is its message.
pub fn parse_blob(bytes: Vec<u8>) -> Result<TfwFile, String> {
    TfwFile::parse(bytes)
}

/// What `tfstl inspect --json` prints, as JSON text.
pub fn inspect_json(f: &TfwFile, shown: &str, samples: Option<usize>) -> Result<String, String> {
    let r = tfstl_tools::inspect::report(f, shown, samples);
    serde_json::to_string(&r).map_err(|e| e.to_string())
}

/// The environment vector of `info` from `(name, value)` pairs (all named) or bare values.
pub fn environment(
    f: &TfwFile,
    named: Option<Vec<(String, f32)>>,
    values: Option<Vec<f32>>,
) -> Result<(Vec<f32>, EnvInfo), String> {
    let info = env_info(f, None).map_err(|e| e.0)?;
    let args: Vec<EnvArg> = match (named, values) {
        (Some(kv), _) => kv
            .into_iter()
            .map(|(name, value)| EnvArg {
                name: Some(name),
                value,
            })
            .collect(),
        (None, Some(v)) => v
            .into_iter()
            .map(|value| EnvArg { name: None, value })
            .collect(),
        (None, None) => Vec::new(),
    };
    let env = env_values(&info, &args).map_err(|e| e.0.replacen("--env: ", "env: ", 1))?;
    Ok((env, info))
}

/// The blob's environment parameter names.
pub fn env_names(f: &TfwFile) -> Result<Vec<String>, String> {
    env_info(f, None).map(|i| i.names).map_err(|e| e.0)
}

/// One step of the blob's plant: `x' = step(x, actuate(u, w))`, as `tfstl rollout` runs it.
pub fn plant_step(f: &TfwFile, x: &[f32; 4], u: &[f32; 2], w: &[f32; 2]) -> [f32; 4] {
    use tfstl::dynamics::Dynamics;
    let bike = &f.config.dynamics;
    bike.step(x, &bike.actuate(u, w))
}

/// `tfstl rollout`'s inputs.
pub struct RolloutArgs {
    /// Blob path.
    pub weights: PathBuf,
    /// Initial state.
    pub x0: [f32; 4],
    /// `(name, value)` environment items, or bare values (as `--env`).
    pub env: Vec<(Option<String>, f32)>,
    /// Image file (`--image`).
    pub image: Option<PathBuf>,
    /// `--task`.
    pub task: Option<String>,
    /// `--strategy`.
    pub strategy: Strategy,
    /// `--disturbance` text (`zero`, `seed=N`, `file=PATH`).
    pub disturbance: String,
    /// `--steps`.
    pub steps: Option<usize>,
    /// `--seed`.
    pub seed: u64,
}

/// A closed-loop episode: states, commanded controls, exact ρ.
pub type Episode = (Vec<[f32; 4]>, Vec<[f32; 2]>, f32);

/// Runs `tfstl rollout`.
pub fn rollout(a: RolloutArgs) -> Result<Episode, String> {
    use tfstl_tools::closed_loop::StrategyKind;
    use tfstl_tools::rollout::{EpisodeSource, RolloutOptions, parse_disturbance};
    let o = RolloutOptions {
        weights: a.weights,
        episode: EpisodeSource::Given {
            x0: a.x0,
            disturbance: parse_disturbance(&a.disturbance)
                .map_err(|e| format!("disturbance: {e}"))?,
            seed: a.seed,
        },
        env: a
            .env
            .into_iter()
            .map(|(name, value)| EnvArg { name, value })
            .collect(),
        image: a.image,
        task: a.task,
        strategy: StrategyKind::Runtime(a.strategy),
        steps: a.steps,
    };
    let e = tfstl_tools::rollout::rollout(&o).map_err(|e| e.0)?;
    Ok((e.states, e.controls, e.rho))
}

/// `tfstl simulate`'s inputs.
pub struct SimulateArgs {
    /// Blob path.
    pub weights: PathBuf,
    /// Task name or file.
    pub task: String,
    /// Comma-separated strategies.
    pub strategies: String,
    /// Trials.
    pub trials: usize,
    /// Seed.
    pub seed: u64,
    /// Fixed x_cov.
    pub x_cov: Option<f32>,
    /// Worker threads.
    pub threads: usize,
    /// Progress bar on stderr.
    pub progress: bool,
}

/// Runs `tfstl simulate` and returns what `--json` prints (without plots).
pub fn simulate(a: SimulateArgs) -> Result<String, String> {
    use tfstl_tools::simulate::{SimOptions, StrategyKind};
    let strategies = StrategyKind::parse_list(&a.strategies)?;
    let o = SimOptions {
        weights: a.weights,
        task: a.task,
        strategies,
        trials: a.trials,
        seed: a.seed,
        x_cov: a.x_cov,
        threads: a.threads,
        progress: a.progress,
        ..SimOptions::default()
    };
    let sim = tfstl_tools::simulate::simulate(&o).map_err(|e| e.0)?;
    let mut v = sim.to_json();
    v["plots"] = serde_json::json!([]);
    serde_json::to_string(&v).map_err(|e| e.to_string())
}

/// `tfstl convert --from pytorch FILE --task TASK` on a safetensors file at `path`, with the
/// provenance source `source` (the CLI writes the path it was given).
pub fn convert(
    path: &Path,
    source: &str,
    task: Option<String>,
    stats: Option<PathBuf>,
    image_side: Option<usize>,
    note: Option<String>,
) -> Result<Vec<u8>, String> {
    use tfstl_tools::convert::{ConvertOptions, InputFormat, build::build_blob};
    let o = ConvertOptions {
        from: Some(InputFormat::Safetensors),
        input: path.to_path_buf(),
        task,
        stats,
        image_side,
        note,
    };
    let shown = path.display().to_string();
    let c = tfstl_tools::convert::convert(&o).map_err(|e| e.0.replacen(&shown, source, 1))?;
    // The blob records the input's name as its provenance source; a file written for the
    // conversion is not a name worth keeping, so the blob is rebuilt with the caller's.
    let mut f = TfwFile::parse(c.bytes)?;
    if f.provenance.source == shown {
        f.provenance.source = source.to_owned();
        return build_blob(&f.shape, &f.tensors, &f.config, f.provenance.wire()).map_err(|e| e.0);
    }
    Ok(f.bytes)
}

/// Writes float32 tensors (or tensors of other dtypes, which `convert` then rejects with its
/// own message) as a safetensors file.
pub fn write_safetensors(
    tensors: &[(String, safetensors::Dtype, Vec<usize>, Vec<u8>)],
    path: &Path,
) -> Result<(), String> {
    use safetensors::tensor::TensorView;
    let mut views = Vec::with_capacity(tensors.len());
    for (name, dtype, shape, data) in tensors {
        let v = TensorView::new(*dtype, shape.clone(), data).map_err(|e| format!("{name}: {e}"))?;
        views.push((name.clone(), v));
    }
    let bytes = safetensors::serialize(views, None).map_err(|e| e.to_string())?;
    std::fs::write(path, bytes).map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

/// The mode for an optional smooth temperature (checked as `spec eval --smooth` does).
pub fn mode(smooth: Option<f64>) -> Result<Mode, String> {
    match smooth {
        None => Ok(Mode::Exact),
        Some(b) => {
            let beta = b as f32;
            if beta.is_finite() && beta > 0.0 {
                Ok(Mode::Smooth { beta })
            } else {
                Err(format!("smooth: expected a finite number > 0, found `{b}`"))
            }
        }
    }
}
