//! `tfstl demos generate | import | plot`: the commands behind the CLI.

use super::index::{Meta, Origin, write_dir};
use super::{Demo, DemoError, GenerateOptions, csv, generate as gen_demos, load, plot as draw};
use crate::Outcome;
use crate::task::{NX, Task};
use std::io::Write;
use std::path::{Path, PathBuf};
use tfstl::dynamics::Dynamics;

/// The scripted driver's name in `index.json`.
pub const DRIVER: &str = "tfstl scripted driver v1";

fn out_err(e: std::io::Error) -> DemoError {
    DemoError::File {
        path: "stdout".into(),
        message: e.to_string(),
    }
}

fn env_text(task: &Task, d: &Demo) -> String {
    task.env_names()
        .iter()
        .zip(d.env.params())
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Largest `|x_{t+1} − step(x_t, u_t)|` over a run (0 for generated runs).
pub fn model_residual(task: &Task, d: &Demo) -> f32 {
    let bike = task.dynamics();
    let mut worst = 0.0f32;
    for (t, u) in d.controls.iter().enumerate() {
        let next = bike.step(&d.states[t], u);
        for i in 0..NX {
            let e = (next[i] - d.states[t + 1][i]).abs();
            if e > worst || e.is_nan() {
                worst = e;
            }
        }
    }
    worst
}

/// `tfstl demos generate`: writes `opts.count` runs into `dir`, one line per run to `out`.
pub fn generate(
    task: &Task,
    opts: &GenerateOptions,
    dir: &Path,
    force: bool,
    out: &mut dyn Write,
) -> Result<Outcome, DemoError> {
    let generated = gen_demos(task, opts)?;
    let meta: Vec<Meta> = generated
        .tries
        .iter()
        .zip(&generated.starts)
        .map(|(&t, &s)| Meta {
            source: None,
            tries: Some(t),
            starts: Some(s),
        })
        .collect();
    let demos = generated.demos;
    let files = write_dir(
        dir,
        task,
        &demos,
        Origin::Generated {
            driver: DRIVER.into(),
            seed: opts.seed,
            count: opts.count,
        },
        &meta,
        force,
    )?;
    for ((d, f), m) in demos.iter().zip(&files).zip(&meta) {
        writeln!(
            out,
            "{}  {}  rho={}  tries={} starts={}",
            f.display(),
            env_text(task, d),
            d.rho,
            m.tries.unwrap_or(1),
            m.starts.unwrap_or(1)
        )
        .map_err(out_err)?;
    }
    let mut rhos: Vec<f32> = demos.iter().map(|d| d.rho).collect();
    rhos.sort_by(f32::total_cmp);
    if let (Some(lo), Some(hi)) = (rhos.first(), rhos.last()) {
        writeln!(
            out,
            "wrote {} demonstrations and index.json to {} (rho min {lo}, median {}, max {hi})",
            demos.len(),
            dir.display(),
            rhos[rhos.len() / 2]
        )
        .map_err(out_err)?;
    }
    Ok(Outcome::Pass)
}

/// `tfstl demos import`: validates each file, recomputes ρ, reports per file, and writes the
/// runs into `dir` in canonical form. Runs that violate the spec (ρ ≤ 0) are reported and make
/// the command fail (nothing written) unless `allow_violating`.
pub fn import(
    task: &Task,
    files: &[PathBuf],
    dir: &Path,
    force: bool,
    allow_violating: bool,
    out: &mut dyn Write,
) -> Result<Outcome, DemoError> {
    if files.is_empty() {
        return Err(DemoError::Generate("import: no files given".into()));
    }
    let mut demos = Vec::with_capacity(files.len());
    let mut sources = Vec::with_capacity(files.len());
    for f in files {
        let name = f.display().to_string();
        let text = std::fs::read_to_string(f).map_err(|e| DemoError::File {
            path: name.clone(),
            message: format!("cannot read: {e}"),
        })?;
        let r = csv::read(&name, &text, task)?;
        let rho = task.robustness(&r.env, &r.states)?;
        demos.push(Demo {
            env: r.env,
            states: r.states,
            controls: r.controls,
            rho,
        });
        sources.push(name);
    }
    let violating = demos.iter().filter(|d| d.rho <= 0.0).count();
    for (i, (d, s)) in demos.iter().zip(&sources).enumerate() {
        writeln!(
            out,
            "{s} -> {}  {}  rho={}{}  model residual {:e}",
            super::index::file_name(i),
            env_text(task, d),
            d.rho,
            if d.rho > 0.0 { "" } else { " VIOLATES" },
            model_residual(task, d)
        )
        .map_err(out_err)?;
    }
    if violating > 0 && !allow_violating {
        writeln!(
            out,
            "{violating} of {} runs violate the spec (rho <= 0); nothing written \
             (--allow-violating keeps them)",
            demos.len()
        )
        .map_err(out_err)?;
        return Ok(Outcome::Fail);
    }
    let meta: Vec<Meta> = sources
        .iter()
        .map(|s| Meta {
            source: Some(s.clone()),
            ..Meta::default()
        })
        .collect();
    write_dir(dir, task, &demos, Origin::Imported, &meta, force)?;
    writeln!(
        out,
        "wrote {} demonstrations and index.json to {}",
        demos.len(),
        dir.display()
    )
    .map_err(out_err)?;
    Ok(Outcome::Pass)
}

/// `tfstl demos plot`: draws the runs in `dir` into the PNG `png`.
pub fn plot(
    task: &Task,
    dir: &Path,
    png: &Path,
    out: &mut dyn Write,
) -> Result<Outcome, DemoError> {
    let set = load(dir, task)?;
    draw::plot(task, &set.demos, png)?;
    writeln!(
        out,
        "drew {} demonstrations to {}",
        set.demos.len(),
        png.display()
    )
    .map_err(out_err)?;
    Ok(Outcome::Pass)
}
