//! What a finished run writes: the blob (checked by decoding it back), the closed-loop
//! evaluation of every `[eval]` strategy (`NAME.metrics.json`), a PNG of the first strategy's
//! episodes and the report (`NAME.report.json`).

use super::config::EncoderKind;
use super::eval::evaluate;
use super::report::{Report, load_average};
use super::setup::{Setup, io_err};
use super::trainer::{Params, zeros};
use super::{TrainError, plot};
use crate::Outcome;
use crate::caps::{TASK_CAP, TASK_NS, TASK_NT};
use crate::init;
use crate::registry::Encoder;
use crate::stats::Quantiles;
use serde::Serialize;
use std::io::Write;
use std::path::Path;
use std::time::Instant;
use tfstl::adapt::AdaptConfig;
use tfstl::model::ModelConfig;
use tfstl::nn::ParamSet;
use tfstl::weights::{AlignedBlob, Body, HEADER_LEN, Provenance, decode, encode};

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    std::fs::write(path, bytes).map_err(|e| io_err(path, e))
}

/// The closed-loop metrics file beside a blob.
#[derive(Serialize)]
struct Metrics<'a> {
    name: &'a str,
    blob: String,
    episodes: usize,
    eval_seed: u64,
    disturbance_std: [f32; 2],
    adapt: AdaptConfig,
    results: Vec<MetricRow<'a>>,
    train_s: f64,
    threads: usize,
    load_start: Option<[f64; 3]>,
    load_end: Option<[f64; 3]>,
}

#[derive(Serialize)]
struct MetricRow<'a> {
    strategy: &'a str,
    successes: usize,
    success_rate: f64,
    rho: &'a Quantiles,
    mean_adapt_steps: f64,
}

/// The weights of the blob at `path` (checked by the runtime's decoder for this model shape),
/// which must have been trained with the standardisation of `config`.
pub fn params_from_blob<E: Encoder<NE>, const NH: usize, const NE: usize>(
    path: &Path,
    config: &ModelConfig<TASK_CAP, TASK_NS, TASK_NT>,
) -> Result<Box<Params<E, NH, NE>>, TrainError> {
    let bytes = std::fs::read(path).map_err(|e| io_err(path, e))?;
    let aligned = AlignedBlob::new(&bytes);
    let d = decode::<E::View<'_>, NH, NE, TASK_CAP, TASK_NS, TASK_NT>(aligned.bytes())?;
    if d.model.config.input != config.input || d.model.config.controls != config.controls {
        return Err(TrainError::Checkpoint(format!(
            "{}: trained with other demonstrations (standardisation differs)",
            path.display()
        )));
    }
    let body: Body<'_, TASK_CAP, TASK_NS, TASK_NT> =
        postcard::from_bytes(&aligned.bytes()[HEADER_LEN..])
            .map_err(|_| TrainError::Blob(tfstl::weights::BlobError::Malformed))?;
    let names = init::names::<E::Params>();
    let mut p = zeros::<E, NH, NE>();
    for (i, name) in names.iter().enumerate() {
        let t = body
            .tensors
            .get(i)
            .filter(|t| t.name == *name)
            .ok_or_else(|| {
                TrainError::Checkpoint(format!("{}: tensor {i} is not {name}", path.display()))
            })?;
        for (v, b) in p.tensor_mut(i).iter_mut().zip(t.data.chunks_exact(4)) {
            *v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        }
    }
    Ok(p)
}

/// Writes the blob, evaluates, draws and writes the metrics and the report.
pub fn outputs<E: Encoder<NE>, const NH: usize, const NE: usize>(
    s: &Setup,
    params: &Params<E, NH, NE>,
    report: &mut Report,
    out: &mut dyn Write,
) -> Result<Outcome, TrainError> {
    let file = |ext: &str| s.out_dir.join(format!("{}.{ext}", s.name));
    let say = |out: &mut dyn Write, line: String| {
        writeln!(out, "{line}").map_err(|e| io_err(Path::new("stdout"), e))
    };
    let cfg = &s.cfg;
    let mut note = format!(
        "{} encoder, NH {NH}, NE {NE}; {} initial samples ({} envs), {} + {} x {} epochs, {} demos",
        match cfg.model.encoder {
            EncoderKind::Mlp => "MLP",
            EncoderKind::Cnn => "CNN",
        },
        cfg.data.envs * cfg.data.per_env,
        cfg.data.envs,
        cfg.schedule.full_epochs,
        cfg.schedule.rounds,
        cfg.schedule.round_epochs,
        s.demos.demos.len()
    );
    if cfg.loss.open_loop > 0.0 {
        note.push_str(&format!("; open-loop loss x {}", cfg.loss.open_loop));
    }
    let producer = format!("tfstl-tools {} train", env!("CARGO_PKG_VERSION"));
    let source = format!("{}.toml", s.name);
    let prov = Provenance {
        producer: &producer,
        source: &source,
        seed: cfg.seed,
        created: &cfg.created,
        note: &note,
    };
    let blob = encode(params, &s.model_config, &prov, E::IMAGE)?;
    let aligned = AlignedBlob::new(&blob);
    tfstl::weights::decode::<E::View<'_>, NH, NE, TASK_CAP, TASK_NS, TASK_NT>(aligned.bytes())?;
    let blob_path = file("tfw");
    write_file(&blob_path, &blob)?;
    if s.write_config {
        // The config as trained (overrides applied), beside the blob.
        write_file(&file("toml"), cfg.to_toml().as_bytes())?;
    }
    report.blob = Some((blob_path.display().to_string(), blob.len()));
    say(
        out,
        format!("wrote {} ({} bytes)", blob_path.display(), blob.len()),
    )?;

    let t = Instant::now();
    let mut plotted = false;
    for strategy in cfg.strategies() {
        if cfg.eval.episodes == 0 {
            break;
        }
        let (ev, eps) = evaluate::<E, NH, NE>(
            &s.task,
            params,
            &s.model_config,
            strategy,
            cfg.eval.episodes,
            cfg.eval.seed,
        )?;
        say(
            out,
            format!(
                "{}: {}/{} satisfied ({:.0}%), rho median {:+.3}, min {:+.3}",
                ev.strategy,
                ev.successes,
                ev.episodes,
                100.0 * ev.success_rate,
                ev.rho.q[4],
                ev.rho.q[0]
            ),
        )?;
        if !plotted && cfg.eval.plot > 0 {
            let n = cfg.eval.plot.min(eps.len());
            let title = format!(
                "{}: {} closed-loop runs ({}), disturbance std {:?}; {} of {} satisfied",
                s.name,
                n,
                ev.strategy,
                s.task.dynamics().disturbance_std,
                eps[..n].iter().filter(|e| e.rho > 0.0).count(),
                n
            );
            plot::episodes(&s.task, &eps[..n], &title, &file("png"))?;
            plotted = true;
        }
        report.eval.push(ev);
    }
    report.timings.eval_s = t.elapsed().as_secs_f64();
    report.timings.load_end = load_average();
    if !report.eval.is_empty() {
        let metrics = Metrics {
            name: &s.name,
            blob: format!("{}.tfw", s.name),
            episodes: cfg.eval.episodes,
            eval_seed: cfg.eval.seed,
            disturbance_std: s.task.dynamics().disturbance_std,
            adapt: s.model_config.adapt,
            results: report
                .eval
                .iter()
                .map(|e| MetricRow {
                    strategy: &e.strategy,
                    successes: e.successes,
                    success_rate: e.success_rate,
                    rho: &e.rho,
                    mean_adapt_steps: e.mean_adapt_steps,
                })
                .collect(),
            train_s: report.timings.train_s,
            threads: report.timings.threads,
            load_start: report.timings.load_start,
            load_end: report.timings.load_end,
        };
        let json =
            serde_json::to_string_pretty(&metrics).map_err(|e| io_err(&file("metrics.json"), e))?;
        write_file(&file("metrics.json"), format!("{json}\n").as_bytes())?;
    }
    let json =
        serde_json::to_string_pretty(&*report).map_err(|e| io_err(&file("report.json"), e))?;
    write_file(&file("report.json"), format!("{json}\n").as_bytes())?;
    say(
        out,
        format!(
            "trained {} epochs in {:.1} s on {} threads; report {}",
            report.epochs.len(),
            report.timings.train_s,
            report.timings.threads,
            file("report.json").display()
        ),
    )?;
    Ok(Outcome::Pass)
}
