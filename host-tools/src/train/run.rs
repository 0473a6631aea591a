//! `tfstl train`: read the config, task and demonstrations, pick the model shape, train
//! (resuming from a checkpoint if asked), then write the blob, the report, the closed-loop
//! metrics and a PNG of TF trajectories.
//!
//! Files in the output folder, named after the config file's stem `NAME`: `NAME.tfw` (the
//! blob), `NAME.report.json` (curves, timings, config echo), `NAME.metrics.json` (closed-loop
//! success and robustness), `NAME.png`, and `NAME.ckpt` while training (removed when done).

use super::config::EncoderKind;
use super::report::{Report, load_average};
use super::setup::{Setup, TrainOptions, io_err, setup};
use super::trainer::Trainer;
use super::{TrainError, finish};
use crate::Outcome;
use crate::registry::{CNN_C, CNN_C1, CNN_K, Encoder, ShapeVisitor, cnn_code, dispatch};
use crate::tfw::{EncoderShape, ModelShape};
use std::io::Write;
use std::path::Path;

/// The model shape `[model]` asks for: an MLP over the task's environment parameters to a
/// code of `code`, or the CNN over `image`-pixel images (its code size follows from the side).
fn model_shape(s: &Setup) -> ModelShape {
    let m = &s.cfg.model;
    let encoder = match m.encoder {
        EncoderKind::Mlp => EncoderShape::Mlp {
            np: s.task.env_names().len(),
            ne: m.code,
        },
        EncoderKind::Cnn => EncoderShape::Cnn {
            channels: CNN_C,
            c1: CNN_C1,
            k: CNN_K,
            side: m.image,
            ne: cnn_code(m.image).unwrap_or(0),
        },
    };
    ModelShape { nh: m.nh, encoder }
}

/// `tfstl train`.
pub fn train(opts: &TrainOptions, out: &mut dyn Write) -> Result<Outcome, TrainError> {
    let s = setup(opts)?;
    let shape = model_shape(&s);
    let mut builder = rayon::ThreadPoolBuilder::new().stack_size(32 << 20);
    if let Some(n) = opts.threads {
        builder = builder.num_threads(n.max(1));
    }
    let pool = builder
        .build()
        .map_err(|e| TrainError::Unsupported(format!("thread pool: {e}")))?;
    // The pool's threads cannot hold `out`: collect the summary lines and print them after.
    let mut lines = Vec::new();
    let result = pool.install(|| {
        dispatch(
            &shape,
            Run {
                s: &s,
                opts,
                out: &mut lines,
            },
        )
        .map_err(|e| {
            let m = e.0.strip_prefix("unsupported ").unwrap_or(&e.0);
            TrainError::Unsupported(format!("[model] nh={}: {m}", shape.nh))
        })?
    });
    out.write_all(&lines)
        .map_err(|e| io_err(Path::new("stdout"), e))?;
    result
}

struct Run<'a> {
    s: &'a Setup,
    opts: &'a TrainOptions,
    out: &'a mut Vec<u8>,
}

impl ShapeVisitor for Run<'_> {
    type Output = Result<Outcome, TrainError>;

    fn visit<E: Encoder<NE>, const NE: usize, const NH: usize>(self) -> Self::Output {
        run::<E, NH, NE>(self.s, self.opts, self.out)
    }
}

fn run<E: Encoder<NE>, const NH: usize, const NE: usize>(
    s: &Setup,
    opts: &TrainOptions,
    out: &mut dyn Write,
) -> Result<Outcome, TrainError> {
    std::fs::create_dir_all(&s.out_dir).map_err(|e| io_err(&s.out_dir, e))?;
    let file = |ext: &str| s.out_dir.join(format!("{}.{ext}", s.name));
    let ckpt = file("ckpt");
    if opts.eval_only {
        let params = finish::params_from_blob::<E, NH, NE>(&file("tfw"), &s.model_config)?;
        let mut report = match std::fs::read(file("report.json")) {
            Ok(bytes) => {
                serde_json::from_slice(&bytes).map_err(|e| io_err(&file("report.json"), e))?
            }
            Err(_) => Report::default(),
        };
        report.eval.clear();
        return finish::outputs::<E, NH, NE>(s, &params, &mut report, out);
    }
    if opts.resume && !ckpt.exists() {
        return Err(TrainError::Checkpoint(format!(
            "{}: nothing to resume",
            ckpt.display()
        )));
    }
    let mut tr = Trainer::<E, NH, NE>::new(s, opts.resume.then_some(ckpt.as_path()))?;
    tr.report.timings.threads = rayon::current_num_threads();
    tr.report.timings.load_start = load_average();
    let done = tr.run(opts, &ckpt)?;
    if !done {
        writeln!(
            out,
            "stopped after {} epochs; checkpoint {}",
            tr.epoch,
            ckpt.display()
        )
        .map_err(|e| io_err(Path::new("stdout"), e))?;
        return Ok(Outcome::Pass);
    }
    let outcome = finish::outputs::<E, NH, NE>(s, &tr.state.params, &mut tr.report, out)?;
    std::fs::remove_file(&ckpt).map_err(|e| io_err(&ckpt, e))?;
    Ok(outcome)
}
