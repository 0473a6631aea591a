//! Research harness of the adaptation study: run adaptation variants on many trials, classify
//! each failure as feasible or not with an offline solver, and trace the adaptation along an
//! episode. Trials are `tfstl simulate`'s (same seed, same draws).
//!
//! ```sh
//! cargo run --release -p tfstl-tools --example rescue -- study --weights weights/coverage-h32.tfw --trials 1000 --seed 1 --adapt paper3,ls3
//! cargo run --release -p tfstl-tools --example rescue -- trace --weights weights/coverage-h32.tfw --seed 1 --trial 86 --adapt paper3
//! cargo run --release -p tfstl-tools --example rescue -- classify --weights weights/coverage-h32.tfw --seed 1 --simulated h32.json --adapt paper3,ls3 --out classes.json
//! ```

use clap::{Parser, Subcommand};
use serde_json::json;
use std::path::{Path, PathBuf};
use tfstl_tools::rescue;
use tfstl_tools::rescue::episode::{Adaptation, EpisodeRun};
use tfstl_tools::rescue::variant::LineSearch;
use tfstl_tools::simulate;
use tfstl_tools::simulate::{Trial, TrialSpec, sample_trials};
use tfstl_tools::task::Task;

use tfstl::adapt::AdaptConfig;
use tfstl::optim::{Adam, Optimizer};
use tfstl::stl::Mode;
use tfstl_tools::tfw::TfwFile;

#[derive(Parser)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(clap::Args, Clone)]
struct Common {
    #[arg(long)]
    weights: PathBuf,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long)]
    x_cov: Option<f32>,
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Comma-separated adaptations: `tf`, `paperN` (the blob's TF*-N), `lsN` (line search,
    /// N gradients), `adamLR:N` (TF*-N with Adam at lr LR), `smoothB:N` (TF*-N on the smooth
    /// robustness at β = B).
    #[arg(long, default_value = "paper3,ls3")]
    adapt: String,
}

#[derive(Subcommand)]
enum Cmd {
    /// Success counts of each adaptation on `trials` trials (or only the listed ones).
    Study {
        #[command(flatten)]
        c: Common,
        #[arg(long, default_value_t = 1000)]
        trials: usize,
        /// Only these trial indices (comma-separated).
        #[arg(long)]
        only: Option<String>,
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// One trial's adaptation step by step.
    Trace {
        #[command(flatten)]
        c: Common,
        #[arg(long)]
        trial: usize,
    },
    /// When a failing episode stopped being recoverable: the solver from the state after the
    /// first `k` executed controls (held fixed), for several `k`.
    Recover {
        #[command(flatten)]
        c: Common,
        /// Trial indices (comma-separated).
        #[arg(long)]
        only: String,
        /// Prefix lengths (comma-separated).
        #[arg(long, default_value = "0,3,6,10,15,20,30")]
        at: String,
    },
    /// Classify every failure: the strategies of a `tfstl simulate --json` file of the same
    /// trials and the given adaptations, with the solver run where all of them failed.
    Classify {
        #[command(flatten)]
        c: Common,
        /// `tfstl simulate --json` output for the same blob, seed, trials and x_cov.
        #[arg(long)]
        simulated: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
}

fn main() {
    if let Err(e) = run(Cli::parse()) {
        eprintln!("rescue: {e}");
        std::process::exit(2);
    }
}

fn parse_adapt(s: &str, blob: &AdaptConfig) -> Result<Vec<(String, Adaptation)>, String> {
    let adam = match blob.optimizer {
        Optimizer::Adam(a) => a,
        _ => Adam::default(),
    };
    s.split(',')
        .map(str::trim)
        .map(|item| {
            let bad = || format!("unknown adaptation `{item}`");
            let a = if item == "tf" {
                Adaptation::None
            } else if let Some(n) = item.strip_prefix("paper") {
                Adaptation::paper(blob, n.parse().map_err(|_| bad())?)
            } else if let Some(rest) = item.strip_prefix("ls") {
                // lsN[:S1/S2/S3][:tTARGET]
                let mut parts = rest.split(':');
                let n = parts.next().ok_or_else(bad)?.parse().map_err(|_| bad())?;
                let mut l = LineSearch::new(blob.samples, blob.mode, adam, n);
                for p in parts {
                    if let Some(t) = p.strip_prefix('t') {
                        l.target = t.parse().map_err(|_| bad())?;
                    } else if let Some(b) = p.strip_prefix('s') {
                        l.mode = Mode::Smooth {
                            beta: b.parse().map_err(|_| bad())?,
                        };
                    } else {
                        let v: Result<Vec<f32>, _> = p.split('/').map(str::parse).collect();
                        let v = v.map_err(|_| bad())?;
                        l.scales = v.try_into().map_err(|_| bad())?;
                    }
                }
                Adaptation::LineSearch(l)
            } else if let Some(rest) = item.strip_prefix("adam") {
                let (lr, n) = rest.split_once(':').ok_or_else(bad)?;
                Adaptation::Runtime(AdaptConfig {
                    max_steps: n.parse().map_err(|_| bad())?,
                    optimizer: Optimizer::Adam(Adam {
                        lr: lr.parse().map_err(|_| bad())?,
                        ..adam
                    }),
                    ..*blob
                })
            } else if let Some(rest) = item.strip_prefix("smooth") {
                let (b, n) = rest.split_once(':').ok_or_else(bad)?;
                Adaptation::Runtime(AdaptConfig {
                    max_steps: n.parse().map_err(|_| bad())?,
                    mode: Mode::Smooth {
                        beta: b.parse().map_err(|_| bad())?,
                    },
                    ..*blob
                })
            } else {
                return Err(bad());
            };
            Ok((item.to_string(), a))
        })
        .collect()
}

struct Setup {
    task: Task,
    file: TfwFile,
    trials: Vec<Trial>,
    names: Vec<String>,
    adapt: Vec<Adaptation>,
    pool: rayon::ThreadPool,
}

fn setup(c: &Common, trials: usize) -> Result<Setup, String> {
    let task = Task::coverage();
    let file = TfwFile::read(&c.weights).map_err(|e| e.to_string())?;
    let env = c
        .x_cov
        .map(|x| simulate::x_cov_env(&task, x))
        .transpose()
        .map_err(|e| e.to_string())?;
    let spec = TrialSpec {
        trials,
        seed: c.seed,
        env,
        disturbance: true,
    };
    let ts = sample_trials(&task, &spec, file.config.horizon as usize);
    let (names, adapt) = parse_adapt(&c.adapt, &file.config.adapt)?
        .into_iter()
        .unzip();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(c.threads)
        .stack_size(64 << 20)
        .build()
        .map_err(|e| e.to_string())?;
    Ok(Setup {
        task,
        file,
        trials: ts,
        names,
        adapt,
        pool,
    })
}

impl Setup {
    fn run(&self, trials: &[Trial], trace: bool) -> Result<Vec<Vec<EpisodeRun>>, String> {
        self.pool
            .install(|| rescue::episode::run(&self.file, &self.task, trials, &self.adapt, trace))
    }
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.cmd {
        Cmd::Study {
            c,
            trials,
            only,
            out,
        } => {
            let s = setup(&c, trials)?;
            let picked: Vec<Trial> = match &only {
                Some(list) => {
                    let idx: Result<Vec<usize>, _> =
                        list.split(',').map(|v| v.trim().parse::<usize>()).collect();
                    let idx = idx.map_err(|e| e.to_string())?;
                    idx.iter()
                        .map(|&i| s.trials.get(i).cloned().ok_or(format!("no trial {i}")))
                        .collect::<Result<_, _>>()?
                }
                None => s.trials.clone(),
            };
            let t0 = std::time::Instant::now();
            let res = s.run(&picked, false)?;
            eprintln!(
                "{} trials in {:.1} s",
                picked.len(),
                t0.elapsed().as_secs_f64()
            );
            for (j, name) in s.names.iter().enumerate() {
                let ok = res.iter().filter(|r| r[j].rho > 0.0).count();
                let worst = res
                    .iter()
                    .map(|r| r[j].worst)
                    .fold((0, 0), |a, b| (a.0.max(b.0), a.1.max(b.1)));
                let cpu = res.iter().map(|r| r[j].worst_cpu_ns).max().unwrap_or(0);
                let failed: Vec<usize> = picked
                    .iter()
                    .zip(&res)
                    .filter(|(_, r)| r[j].rho <= 0.0)
                    .map(|(t, _)| t.index)
                    .collect();
                println!(
                    "{name}: {ok} / {} succeed; worst step {} forward, {} backward rollouts, {:.3} ms thread CPU; failed {:?}",
                    picked.len(),
                    worst.0,
                    worst.1,
                    cpu as f64 * 1e-6,
                    failed
                );
            }
            if let Some(out) = out {
                let doc = json!({
                    "weights": c.weights.display().to_string(),
                    "seed": c.seed,
                    "x_cov": c.x_cov,
                    "adaptations": s.names,
                    "trials": picked.iter().zip(&res).map(|(t, r)| json!({
                        "index": t.index,
                        "rho": r.iter().map(|e| e.rho).collect::<Vec<_>>(),
                        "hash": r.iter().map(|e| format!("{:016x}", e.hash)).collect::<Vec<_>>(),
                        "worst": r.iter().map(|e| [e.worst.0, e.worst.1]).collect::<Vec<_>>(),
                        "worst_cpu_ns": r.iter().map(|e| e.worst_cpu_ns).collect::<Vec<_>>(),
                    })).collect::<Vec<_>>(),
                });
                std::fs::write(&out, doc.to_string()).map_err(|e| e.to_string())?;
            }
            Ok(())
        }
        Cmd::Trace { c, trial } => {
            let s = setup(&c, trial + 1)?;
            let t = &s.trials[trial];
            println!(
                "trial {trial}: env {:?}, x0 {:?} (psi {:.0} deg)",
                t.env.params(),
                t.x0,
                t.x0[2].to_degrees()
            );
            let res = s.run(std::slice::from_ref(t), true)?;
            for (j, name) in s.names.iter().enumerate() {
                let e = &res[0][j];
                println!(
                    "{name}: rho {:.4}, adapted {} steps",
                    e.rho, e.adapted_steps
                );
                println!("  t  E[rho] before  after  steps  |grad|  saturated");
                for st in &e.trace {
                    println!(
                        "  {:2}  {:+.4}  {:+.4}  {}  {:.3e}  {:.2}",
                        st.t, st.rho_before, st.rho_after, st.steps, st.grad_norm, st.saturated
                    );
                }
            }
            Ok(())
        }
        Cmd::Classify { c, simulated, out } => classify(&c, &simulated, &out),
        Cmd::Recover { c, only, at } => recover(&c, &only, &at),
    }
}

/// The strategies of a `tfstl simulate --json` run: names and per trial ρ.
fn read_simulated(p: &Path) -> Result<(Vec<String>, Vec<Vec<f32>>), String> {
    let text = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    let results = v["results"].as_array().ok_or("no results")?;
    let names: Vec<String> = results
        .first()
        .and_then(|r| r["runs"].as_array())
        .ok_or("no runs")?
        .iter()
        .map(|r| r["strategy"].as_str().unwrap_or("?").to_string())
        .collect();
    let rho = results
        .iter()
        .map(|r| {
            r["runs"]
                .as_array()
                .map(|runs| {
                    runs.iter()
                        .map(|x| x["rho"].as_f64().unwrap_or(f64::NAN) as f32)
                        .collect()
                })
                .unwrap_or_default()
        })
        .collect();
    Ok((names, rho))
}

fn classify(c: &Common, simulated: &Path, out: &Path) -> Result<(), String> {
    let (sim_names, sim_rho) = read_simulated(simulated)?;
    let s = setup(c, sim_rho.len())?;
    let t0 = std::time::Instant::now();
    let res = s.run(&s.trials, false)?;
    eprintln!(
        "ran {} trials in {:.1} s",
        res.len(),
        t0.elapsed().as_secs_f64()
    );
    let mut names = sim_names.clone();
    names.extend(s.names.iter().cloned());
    // ρ of every strategy and adaptation, per trial.
    let rho: Vec<Vec<f32>> = sim_rho
        .iter()
        .zip(&res)
        .map(|(a, b)| a.iter().copied().chain(b.iter().map(|e| e.rho)).collect())
        .collect();
    // Solve where nothing succeeded: starts are the adaptations' executed controls.
    let hard: Vec<usize> = (0..rho.len())
        .filter(|&i| rho[i].iter().all(|&r| r <= 0.0))
        .collect();
    eprintln!("{} trials where every strategy failed: solving", hard.len());
    let t1 = std::time::Instant::now();
    let verdicts = s
        .pool
        .install(|| {
            use rayon::prelude::*;
            hard.par_iter()
                .map(|&i| {
                    let starts: Vec<Vec<[f32; 2]>> =
                        res[i].iter().map(|e| e.controls.clone()).collect();
                    rescue::classify::feasibility(
                        &s.file.config,
                        &s.task,
                        &s.trials[i],
                        &starts,
                        &rescue::solve::SolveOptions::default(),
                    )
                })
                .collect::<Result<Vec<_>, _>>()
        })
        .map_err(|e| e.to_string())?;
    eprintln!("solved in {:.1} s", t1.elapsed().as_secs_f64());
    let by: std::collections::HashMap<usize, &rescue::classify::Verdict> =
        verdicts.iter().map(|v| (v.index, v)).collect();
    let counts = rescue::classify::count(&names, &rho, &by);
    println!("{}", rescue::classify::table(&counts).to_text());
    for v in &verdicts {
        println!(
            "trial {}: best rho {:+.4} under its disturbance ({}), {:+.4} without",
            v.index, v.rho, v.start, v.rho_zero
        );
    }
    let doc = json!({
        "weights": c.weights.display().to_string(),
        "seed": c.seed,
        "x_cov": c.x_cov,
        "strategies": names,
        "counts": counts,
        "verdicts": verdicts,
        "missed": counts.iter().map(|k| (k.strategy.clone(), k.missed_trials.clone())).collect::<std::collections::BTreeMap<_, _>>(),
    });
    std::fs::write(out, doc.to_string()).map_err(|e| e.to_string())?;
    Ok(())
}

fn list(s: &str) -> Result<Vec<usize>, String> {
    s.split(',')
        .map(|v| v.trim().parse::<usize>().map_err(|e| format!("`{v}`: {e}")))
        .collect()
}

fn recover(c: &Common, only: &str, at: &str) -> Result<(), String> {
    let idx = list(only)?;
    let ks = list(at)?;
    let n = idx.iter().max().map_or(0, |m| m + 1);
    let s = setup(c, n)?;
    let picked: Vec<Trial> = idx.iter().map(|&i| s.trials[i].clone()).collect();
    let res = s.run(&picked, false)?;
    let opts = rescue::solve::SolveOptions {
        random_starts: 4,
        ..rescue::solve::SolveOptions::default()
    };
    let sig_of = |t: &Trial| rescue::solve::signals(&s.file.config, t.env.params());
    let rows: Vec<String> = s.pool.install(|| {
        use rayon::prelude::*;
        picked
            .par_iter()
            .zip(&res)
            .flat_map(|(t, r)| {
                s.names
                    .iter()
                    .zip(r)
                    .map(|(name, e)| (t, name.clone(), e))
                    .collect::<Vec<_>>()
            })
            .map(|(t, name, e)| {
                let sig = match sig_of(t) {
                    Ok(v) => v,
                    Err(err) => return format!("trial {}: {err}", t.index),
                };
                let mut line = format!("trial {} {name} (rho {:+.3}):", t.index, e.rho);
                for &k in &ks {
                    let k = k.min(e.controls.len());
                    let p = rescue::solve::Problem {
                        dynamics: &s.file.config.dynamics,
                        formula: &s.file.config.formula,
                        signals: &sig,
                        x0: t.x0,
                        w: &t.w,
                        prefix: &e.controls[..k],
                    };
                    let starts = vec![e.controls[k..].to_vec(), vec![[0.0; 2]; t.w.len() - k]];
                    match p.solve(&starts, &opts) {
                        Ok(sol) => line += &format!("  k={k}: {:+.3}", sol.rho),
                        Err(err) => line += &format!("  k={k}: {err}"),
                    }
                }
                line
            })
            .collect()
    });
    for r in rows {
        println!("{r}");
    }
    Ok(())
}
