//! `tfstl demos generate | import | plot`: arguments, and what each writes.

use super::TaskArg;
use crate::Outcome;
use crate::demos::driver::DriverVersion;
use crate::demos::index::{Meta, Origin, file_name, write_dir};
use crate::demos::{
    Demo, DemoError, GenerateOptions, csv, generate as gen_demos, load, plot as draw,
};
use crate::stats::{median, sorted};
use crate::task::Task;
use clap::{Args, Subcommand, ValueEnum};
use std::io::Write;
use std::path::{Path, PathBuf};

/// `tfstl demos …`.
#[derive(Subcommand)]
pub enum DemosCommand {
    /// Drive the task like a person with a joystick; keep runs that satisfy the spec.
    #[command(
        after_help = "The shipped weights/demos/coverage is reproduced byte for byte by\n  \
        tfstl demos generate --task coverage --count 32 --seed 0 --driver v1 --out DIR"
    )]
    Generate(GenerateArgs),
    /// Validate demonstration CSVs recorded elsewhere and write them in canonical form.
    Import(ImportArgs),
    /// Draw the demonstrations of a folder over their environments (PNG).
    Plot(PlotArgs),
}

/// The scripted driver's version.
#[derive(Clone, Copy, ValueEnum)]
pub enum DriverArg {
    /// The first version: enters the cover disc along the line it leaves by (made the shipped
    /// weights/demos/coverage).
    V1,
    /// Enters along a blend of the arrival and exit lines (fewer botched starts).
    V2,
}

/// `tfstl demos generate`.
#[derive(Args)]
pub struct GenerateArgs {
    #[command(flatten)]
    task: TaskArg,
    /// Number of demonstrations.
    #[arg(long, default_value_t = 32, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    count: u32,
    /// Seed (the same seed and driver write byte-identical files).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Version of the scripted driver.
    #[arg(long, value_enum, default_value = "v2")]
    driver: DriverArg,
    /// Output folder.
    #[arg(short, long, value_name = "DIR")]
    out: PathBuf,
    /// Replace the demonstrations already in DIR.
    #[arg(long)]
    force: bool,
}

/// `tfstl demos import`.
#[derive(Args)]
pub struct ImportArgs {
    #[command(flatten)]
    task: TaskArg,
    /// Demonstration CSV files (`# tfstl-demo v1 ...` comment, header t,x,y,psi,V,a,delta).
    #[arg(required = true, value_name = "FILES")]
    files: Vec<PathBuf>,
    /// Output folder.
    #[arg(short, long, value_name = "DIR")]
    out: PathBuf,
    /// Replace the demonstrations already in DIR.
    #[arg(long)]
    force: bool,
    /// Keep runs that violate the spec (rho <= 0) instead of failing.
    #[arg(long)]
    allow_violating: bool,
}

/// `tfstl demos plot`.
#[derive(Args)]
pub struct PlotArgs {
    #[command(flatten)]
    task: TaskArg,
    /// Demonstration folder (with index.json).
    #[arg(value_name = "DIR")]
    dir: PathBuf,
    /// PNG file to write.
    #[arg(short, long, value_name = "PNG")]
    out: PathBuf,
}

/// Runs `tfstl demos …`.
pub fn run(c: &DemosCommand, out: &mut dyn Write) -> Result<Outcome, DemoError> {
    match c {
        DemosCommand::Generate(a) => {
            let task = Task::load(&a.task.task)?;
            let opts = GenerateOptions {
                driver: match a.driver {
                    DriverArg::V1 => DriverVersion::V1,
                    DriverArg::V2 => DriverVersion::V2,
                },
                count: a.count as usize,
                seed: a.seed,
                ..GenerateOptions::default()
            };
            generate(&task, &opts, &a.out, a.force, out)
        }
        DemosCommand::Import(a) => {
            let task = Task::load(&a.task.task)?;
            import(&task, &a.files, &a.out, a.force, a.allow_violating, out)
        }
        DemosCommand::Plot(a) => {
            let task = Task::load(&a.task.task)?;
            plot(&task, &a.dir, &a.out, out)
        }
    }
}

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
            driver: opts.driver.name().into(),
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
    let rhos = sorted(demos.iter().map(|d| f64::from(d.rho)));
    if let (Some(lo), Some(mid), Some(hi)) = (rhos.first(), median(&rhos), rhos.last()) {
        writeln!(
            out,
            "wrote {} demonstrations and index.json to {} (rho min {}, median {}, max {})",
            demos.len(),
            dir.display(),
            *lo as f32,
            mid as f32,
            *hi as f32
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
            file_name(i),
            env_text(task, d),
            d.rho,
            if d.rho > 0.0 { "" } else { " VIOLATES" },
            crate::demos::model_residual(task, d)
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
