//! Sharded runs of `tfstl simulate` and their merge.
//!
//! A run of `trials` trials is split into `N` shards: shard `I` runs trials `I, I + N, I + 2N,
//! …` of the same seeded trial list (every trial draws from its own random stream, so a shard
//! draws exactly what the unsharded run draws for those indices). A shard writes one
//! JSON-lines file, `shard-I-of-N.jsonl`: a header line (`{"header": …}`: the run's key and the
//! shard), one line per trial (`{"trial": …}`, the record `simulate --json` lists under
//! `results`), and an end line (`{"end": …}`: the record count, the step-time histograms). The
//! file is written under a temporary name and renamed when complete, so a file with the final
//! name is whole. [`merge`] checks that a folder's shards are complete, of one run and
//! non-overlapping, and gives the summary, the verification and the records of the unsharded
//! run.

pub mod bound;
pub mod hist;

use crate::simulate::StrategySummary;
use crate::simulate::stats::{Timing, TimingSummary};
use crate::stats;
pub use hist::StepHistogram;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

/// Version tag of the shard file format.
pub const FORMAT: &str = "tfstl-shard-1";

/// The longest line a shard file may hold (a trial record is well under 2 KiB; the header and
/// end lines are a few KiB).
pub const MAX_LINE: u64 = 1 << 20;

/// Most shards a run may be split into.
pub const MAX_SHARDS: u64 = 1 << 20;

/// One shard of a run: `index` of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardId {
    /// This shard, `0 ≤ index < count`.
    pub index: u64,
    /// How many shards the run has.
    pub count: u64,
}

impl ShardId {
    /// Parses `I/N`, or `auto` / `auto/N`: the index from `SLURM_ARRAY_TASK_ID` (a Slurm array
    /// task) or `JOB_COMPLETION_INDEX` (a Kubernetes indexed job), and with `auto` alone the
    /// count from `SLURM_ARRAY_TASK_COUNT`. `var` reads the environment.
    pub fn parse(s: &str, var: impl Fn(&str) -> Option<String>) -> Result<ShardId, String> {
        let number = |what: &str, v: &str| -> Result<u64, String> {
            v.trim()
                .parse::<u64>()
                .map_err(|_| format!("--shard: {what} `{v}` is not a whole number"))
        };
        let (i, n) = match s.split_once('/') {
            Some((i, n)) => (i, Some(n)),
            None if s == "auto" => ("auto", None),
            None => return Err(format!("--shard takes I/N, auto or auto/N, not `{s}`")),
        };
        let index = if i == "auto" {
            let (name, v) = ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"]
                .iter()
                .find_map(|k| var(k).map(|v| (*k, v)))
                .ok_or(
                    "--shard auto: neither SLURM_ARRAY_TASK_ID nor JOB_COMPLETION_INDEX is set",
                )?;
            number(name, &v)?
        } else {
            number("index", i)?
        };
        let count = match n {
            Some(n) => number("count", n)?,
            None => number(
                "SLURM_ARRAY_TASK_COUNT",
                &var("SLURM_ARRAY_TASK_COUNT")
                    .ok_or("--shard auto: SLURM_ARRAY_TASK_COUNT is not set (give auto/N)")?,
            )?,
        };
        if count == 0 || count > MAX_SHARDS {
            return Err(format!(
                "--shard: the count must be 1 to {MAX_SHARDS}, not {count}"
            ));
        }
        if index >= count {
            return Err(format!(
                "--shard {index}/{count}: the index must be below the count"
            ));
        }
        Ok(ShardId { index, count })
    }

    /// How many of `trials` trials this shard runs.
    pub fn len(&self, trials: u64) -> u64 {
        if self.index >= trials {
            0
        } else {
            (trials - 1 - self.index) / self.count + 1
        }
    }

    /// The trial indices this shard runs, in order.
    pub fn indices(&self, trials: u64) -> impl Iterator<Item = u64> + use<> {
        let (i, n) = (self.index, self.count);
        (0..self.len(trials)).map(move |k| i + k * n)
    }

    /// The shard's file name.
    pub fn file_name(&self) -> String {
        format!("shard-{}-of-{}.jsonl", self.index, self.count)
    }
}

/// What makes two shards parts of one run: equal keys, or they are refused together.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunKey {
    /// [`FORMAT`].
    pub format: String,
    /// The blob's path as given.
    pub weights: String,
    /// CRC-32 of the blob's bytes, hex.
    pub blob_crc: String,
    /// The model in words.
    pub model: String,
    /// The blob's provenance.
    pub provenance: String,
    /// The task's name.
    pub task: String,
    /// The run's seed.
    pub seed: u64,
    /// The fixed environment, if any.
    pub env: Option<Vec<f32>>,
    /// Trials in the whole run.
    pub trials: u64,
    /// Strategy names, in order.
    pub strategies: Vec<String>,
    /// Confidence level of the violation bound.
    pub confidence: f64,
    /// Worst trials listed per strategy.
    pub worst: usize,
    /// The start of the `tfstl rollout` command line that replays one of the run's trials
    /// (`--strategy S --trial I` follow).
    pub replay: String,
}

/// A shard file's first line.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// The run.
    pub run: RunKey,
    /// This shard.
    pub shard: ShardId,
}

/// Step-time histograms of one strategy.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StrategyTiming {
    /// Wall clock.
    pub wall: StepHistogram,
    /// The thread's CPU time.
    pub cpu: StepHistogram,
}

/// A shard file's last line.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct End {
    /// Trial records written.
    pub records: u64,
    /// Wall-clock seconds the shard took.
    pub seconds: f64,
    /// Step times per strategy, in the run's strategy order.
    pub timing: Vec<StrategyTiming>,
}

#[derive(Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
enum Line {
    Header(Box<Header>),
    Trial(Value),
    End(End),
}

/// Writes one shard file: under a temporary name until [`ShardWriter::finish`] renames it.
pub struct ShardWriter {
    tmp: PathBuf,
    path: PathBuf,
    out: BufWriter<File>,
    records: u64,
}

impl ShardWriter {
    /// Creates `dir` if needed and starts `dir/shard-I-of-N.jsonl` with its header.
    pub fn create(dir: &Path, header: &Header) -> Result<ShardWriter, String> {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("--out {}: cannot create the folder: {e}", dir.display()))?;
        let path = dir.join(header.shard.file_name());
        let tmp = dir.join(format!(".{}.tmp", header.shard.file_name()));
        let file = File::create(&tmp).map_err(|e| format!("{}: {e}", tmp.display()))?;
        let mut w = ShardWriter {
            tmp,
            path,
            out: BufWriter::new(file),
            records: 0,
        };
        w.line(&Line::Header(Box::new(header.clone())))?;
        Ok(w)
    }

    fn line(&mut self, l: &Line) -> Result<(), String> {
        serde_json::to_writer(&mut self.out, l)
            .map_err(|e| e.to_string())
            .and_then(|()| self.out.write_all(b"\n").map_err(|e| e.to_string()))
            .map_err(|e| format!("{}: {e}", self.tmp.display()))
    }

    /// Appends one trial record.
    pub fn trial(&mut self, record: Value) -> Result<(), String> {
        self.records += 1;
        self.line(&Line::Trial(record))
    }

    /// Writes the end line, syncs and renames the file to its final name.
    pub fn finish(mut self, seconds: f64, timing: Vec<StrategyTiming>) -> Result<PathBuf, String> {
        let end = End {
            records: self.records,
            seconds,
            timing,
        };
        self.line(&Line::End(end))?;
        let file = self
            .out
            .into_inner()
            .map_err(|e| format!("{}: {e}", self.tmp.display()))?;
        file.sync_all()
            .map_err(|e| format!("{}: {e}", self.tmp.display()))?;
        std::fs::rename(&self.tmp, &self.path)
            .map_err(|e| format!("{}: {e}", self.path.display()))?;
        Ok(self.path)
    }
}

/// One trial's run of one strategy, as the summary needs it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunOutcome {
    /// The trial's index in the run.
    pub trial: u64,
    /// Exact robustness of the executed trajectory.
    pub rho: f32,
    /// Steps that adapted.
    pub adapted_steps: u64,
    /// Steps taken.
    pub steps: u64,
}

/// A listed worst trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorstCase {
    /// The trial's index.
    pub trial: u64,
    /// Its robustness (an `f32`, widened as the trial records write it).
    pub rho: f64,
    /// The `tfstl rollout` command line that replays it bit for bit.
    pub replay: String,
}

/// One strategy's statistical verification.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Verification {
    /// The strategy.
    pub strategy: String,
    /// Trials.
    pub trials: u64,
    /// Trials with ρ ≤ 0.
    pub failures: u64,
    /// Confidence level of the bound.
    pub confidence: f64,
    /// One-sided Clopper–Pearson upper bound on the violation probability.
    pub violation_upper_bound: f64,
    /// The trials with the lowest ρ, lowest first (ties: lower index first).
    pub worst: Vec<WorstCase>,
}

/// `(ρ, trial)` ordered so that a max-heap keeps the `k` lowest: the greatest is the highest ρ,
/// then the highest index.
#[derive(Clone, Copy, PartialEq)]
struct Ranked(f32, u64);
impl Eq for Ranked {}
impl PartialOrd for Ranked {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Ranked {
    fn cmp(&self, other: &Self) -> Ordering {
        self.0.total_cmp(&other.0).then(self.1.cmp(&other.1))
    }
}

/// One strategy's running totals: what its summary and verification need, without the
/// trajectories (4 bytes per trial for the robustness median, a fixed amount besides).
#[derive(Clone, Default)]
pub struct StrategyTotals {
    rhos: Vec<f32>,
    successes: u64,
    adapted_steps: u64,
    steps: u64,
    worst: BinaryHeap<Ranked>,
    /// Step times.
    pub timing: StrategyTiming,
}

impl StrategyTotals {
    /// Counts one run; keeps the `worst` lowest ρ.
    pub fn add(&mut self, r: RunOutcome, worst: usize) {
        self.rhos.push(r.rho);
        self.successes += u64::from(r.rho > 0.0);
        self.adapted_steps += r.adapted_steps;
        self.steps += r.steps;
        if worst > 0 {
            self.worst.push(Ranked(r.rho, r.trial));
            if self.worst.len() > worst {
                self.worst.pop();
            }
        }
    }

    /// The summary `simulate` prints, with `timing` for its step-time columns; the robustness
    /// figures are computed as [`crate::simulate::stats::summarise`] computes them (sorted,
    /// summed in that order), so they are the unsharded run's bit for bit.
    pub fn summary(&self, strategy: &str, timing: Timing) -> StrategySummary {
        let rho = stats::sorted(self.rhos.iter().map(|&r| f64::from(r)));
        let n = rho.len();
        StrategySummary {
            strategy: strategy.to_owned(),
            trials: n,
            successes: self.successes as usize,
            success_rate: if n == 0 {
                0.0
            } else {
                self.successes as f64 / n as f64
            },
            mean_rho: if n == 0 {
                f64::NAN
            } else {
                rho.iter().sum::<f64>() / n as f64
            },
            median_rho: stats::median(&rho).unwrap_or(f64::NAN),
            min_rho: rho.first().copied().unwrap_or(f64::NAN),
            adapted_steps: self.adapted_steps as usize,
            steps: self.steps as usize,
            timing,
        }
    }

    /// The verification at `confidence`; `replay(trial)` gives a worst case's command line.
    pub fn verification(
        &self,
        strategy: &str,
        confidence: f64,
        replay: impl Fn(u64) -> String,
    ) -> Verification {
        let trials = self.rhos.len() as u64;
        let failures = trials - self.successes;
        let mut worst: Vec<Ranked> = self.worst.clone().into_vec();
        worst.sort();
        Verification {
            strategy: strategy.to_owned(),
            trials,
            failures,
            confidence,
            violation_upper_bound: bound::violation_upper_bound(failures, trials, confidence)
                .unwrap_or(f64::NAN),
            worst: worst
                .into_iter()
                .map(|Ranked(rho, trial)| WorstCase {
                    trial,
                    rho: f64::from(rho),
                    replay: replay(trial),
                })
                .collect(),
        }
    }
}

/// A step-time summary read from histograms (quantiles within 4.4 %; count, mean and maximum
/// exact).
pub fn timing_from_histogram(h: &StepHistogram) -> TimingSummary {
    TimingSummary {
        steps: h.steps as usize,
        median_ms: h.quantile_ns(0.5) * 1e-6,
        p99_ms: h.quantile_ns(0.99) * 1e-6,
        max_ms: h.max_ns as f64 * 1e-6,
        mean_ms: h.mean_ns() * 1e-6,
    }
}

/// Reads one line of at most [`MAX_LINE`] bytes; `None` at the end of the file.
fn read_line(r: &mut impl BufRead, path: &Path, line: u64) -> Result<Option<Line>, String> {
    let mut buf = Vec::new();
    let n = r
        .by_ref()
        .take(MAX_LINE + 1)
        .read_until(b'\n', &mut buf)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    if n == 0 {
        return Ok(None);
    }
    if buf.last() != Some(&b'\n') {
        return Err(if n as u64 > MAX_LINE {
            format!(
                "{}: line {line} is longer than {MAX_LINE} bytes",
                path.display()
            )
        } else {
            format!(
                "{}: line {line} is cut short (no newline): the shard is incomplete",
                path.display()
            )
        });
    }
    serde_json::from_slice(&buf)
        .map(Some)
        .map_err(|e| format!("{}: line {line} is not a shard line: {e}", path.display()))
}

/// A shard file being read in order.
struct ShardReader {
    path: PathBuf,
    header: Header,
    input: BufReader<File>,
    line: u64,
    next: u64,
    left: u64,
    end: Option<End>,
}

impl ShardReader {
    fn open(path: PathBuf) -> Result<ShardReader, String> {
        let file = File::open(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut input = BufReader::new(file);
        let header = match read_line(&mut input, &path, 1)? {
            Some(Line::Header(h)) => *h,
            _ => {
                return Err(format!(
                    "{}: the first line is not a shard header",
                    path.display()
                ));
            }
        };
        if header.run.format != FORMAT {
            return Err(format!(
                "{}: format `{}`, this tfstl reads `{FORMAT}`",
                path.display(),
                header.run.format
            ));
        }
        let s = header.shard;
        if s.count == 0 || s.count > MAX_SHARDS || s.index >= s.count {
            return Err(format!(
                "{}: shard {}/{} is not a shard",
                path.display(),
                s.index,
                s.count
            ));
        }
        let left = s.len(header.run.trials);
        Ok(ShardReader {
            path,
            input,
            line: 1,
            next: s.index,
            left,
            header,
            end: None,
        })
    }

    /// The next trial record, checked to be the next index of this shard; `None` after the
    /// last one, once the end line has been checked (and kept in `end`).
    fn next_trial(&mut self) -> Result<Option<(u64, Value)>, String> {
        self.line += 1;
        let l = read_line(&mut self.input, &self.path, self.line)?;
        match l {
            Some(Line::Trial(v)) => {
                if self.left == 0 {
                    return Err(format!(
                        "{}: more trial records than shard {}/{} of {} trials has",
                        self.path.display(),
                        self.header.shard.index,
                        self.header.shard.count,
                        self.header.run.trials
                    ));
                }
                let index = v.get("index").and_then(Value::as_u64);
                if index != Some(self.next) {
                    return Err(format!(
                        "{}: line {}: trial {} where trial {} belongs (shards overlap or were edited)",
                        self.path.display(),
                        self.line,
                        index.map_or("without an index".to_owned(), |i| i.to_string()),
                        self.next
                    ));
                }
                self.next += self.header.shard.count;
                self.left -= 1;
                Ok(Some((index.unwrap_or(0), v)))
            }
            Some(Line::End(_)) if self.left > 0 => Err(format!(
                "{}: ends {} trial(s) early",
                self.path.display(),
                self.left
            )),
            Some(Line::End(e)) => {
                let expected = self.header.shard.len(self.header.run.trials);
                if e.records != expected || e.timing.len() != self.header.run.strategies.len() {
                    return Err(format!(
                        "{}: the end line does not match the shard's records",
                        self.path.display()
                    ));
                }
                if read_line(&mut self.input, &self.path, self.line + 1)?.is_some() {
                    return Err(format!("{}: lines after the end line", self.path.display()));
                }
                self.end = Some(e);
                Ok(None)
            }
            Some(Line::Header(_)) => Err(format!(
                "{}: line {}: a second header",
                self.path.display(),
                self.line
            )),
            None => Err(format!(
                "{}: no end line: the shard is incomplete",
                self.path.display()
            )),
        }
    }
}

/// A folder's shards, checked: one run, every shard once, every record in place.
pub struct Merged {
    /// The run.
    pub run: RunKey,
    /// Shards.
    pub shards: u64,
    /// Per strategy, in the run's order.
    pub totals: Vec<StrategyTotals>,
    /// Sum of the shards' seconds.
    pub shard_seconds: f64,
    files: Vec<PathBuf>,
}

/// The shard files in `dir`, by index; checks one run, every index once.
fn shard_files(dir: &Path) -> Result<(RunKey, Vec<PathBuf>), String> {
    let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut found: Vec<(ShardId, PathBuf, RunKey)> = Vec::new();
    for e in entries {
        let e = e.map_err(|e| format!("{}: {e}", dir.display()))?;
        let name = e.file_name();
        let Some(name) = name.to_str() else { continue };
        if !(name.starts_with("shard-") && name.ends_with(".jsonl")) {
            continue;
        }
        let r = ShardReader::open(e.path())?;
        if r.header.shard.file_name() != name {
            return Err(format!(
                "{}: holds shard {}/{} (renamed?)",
                e.path().display(),
                r.header.shard.index,
                r.header.shard.count
            ));
        }
        found.push((r.header.shard, e.path(), r.header.run));
    }
    let Some((first, _, run)) = found.first().cloned() else {
        return Err(format!(
            "{}: no shard files (shard-I-of-N.jsonl)",
            dir.display()
        ));
    };
    for (s, p, r) in &found {
        if r != &run || s.count != first.count {
            return Err(format!(
                "{}: not of the same run as {} (blob, task, seed, trials, strategies, environment or shard count differ)",
                p.display(),
                dir.join(first.file_name()).display()
            ));
        }
    }
    found.sort_by_key(|(s, _, _)| s.index);
    let have: Vec<u64> = found.iter().map(|(s, _, _)| s.index).collect();
    let missing: Vec<String> = (0..first.count)
        .filter(|i| have.binary_search(i).is_err())
        .take(10)
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(format!(
            "{}: {} of {} shards present; missing {}{}",
            dir.display(),
            have.len(),
            first.count,
            missing.join(", "),
            if (have.len() as u64) + 10 < first.count {
                ", …"
            } else {
                ""
            }
        ));
    }
    Ok((run, found.into_iter().map(|(_, p, _)| p).collect()))
}

/// Checks and totals the shards in `dir`.
pub fn merge(dir: &Path) -> Result<Merged, String> {
    let (run, files) = shard_files(dir)?;
    let mut totals = vec![StrategyTotals::default(); run.strategies.len()];
    let mut shard_seconds = 0.0;
    for p in &files {
        let mut r = ShardReader::open(p.clone())?;
        while let Some((trial, v)) = r.next_trial()? {
            let runs = v
                .get("runs")
                .and_then(Value::as_array)
                .filter(|a| a.len() == run.strategies.len())
                .ok_or_else(|| {
                    format!("{}: trial {trial}: not one run per strategy", p.display())
                })?;
            for ((t, name), rv) in totals.iter_mut().zip(&run.strategies).zip(runs) {
                let field = |k: &str| rv.get(k);
                if field("strategy").and_then(Value::as_str) != Some(name) {
                    return Err(format!(
                        "{}: trial {trial}: strategies out of order",
                        p.display()
                    ));
                }
                let rho = field("rho")
                    .and_then(Value::as_f64)
                    .ok_or_else(|| format!("{}: trial {trial}: no rho", p.display()))?;
                let steps = rv
                    .pointer("/timing/wall/steps")
                    .and_then(Value::as_u64)
                    .unwrap_or(0);
                t.add(
                    RunOutcome {
                        trial,
                        rho: rho as f32,
                        adapted_steps: field("adapted_steps").and_then(Value::as_u64).unwrap_or(0),
                        steps,
                    },
                    run.worst,
                );
            }
        }
        let end = r.end.take().unwrap_or_else(|| End {
            records: 0,
            seconds: 0.0,
            timing: Vec::new(),
        });
        for (t, h) in totals.iter_mut().zip(&end.timing) {
            t.timing.wall.merge(&h.wall);
            t.timing.cpu.merge(&h.cpu);
        }
        shard_seconds += end.seconds;
    }
    Ok(Merged {
        shards: files.len() as u64,
        run,
        totals,
        shard_seconds,
        files,
    })
}

impl Merged {
    /// Writes every trial record in index order (as `simulate --json` lists them), each
    /// through `write`, reading the shards round-robin: memory does not grow with the trials.
    pub fn for_each_record(
        &self,
        mut write: impl FnMut(Value) -> Result<(), String>,
    ) -> Result<(), String> {
        let mut readers = self
            .files
            .iter()
            .map(|p| ShardReader::open(p.clone()))
            .collect::<Result<Vec<_>, _>>()?;
        for i in 0..self.run.trials {
            let r = &mut readers[(i % self.shards) as usize];
            match r.next_trial()? {
                Some((_, v)) => write(v)?,
                None => return Err(format!("{}: ends early", r.path.display())),
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: Vec<(String, String)> = pairs
            .iter()
            .map(|(k, v)| ((*k).into(), (*v).into()))
            .collect();
        move |k| m.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone())
    }

    #[test]
    fn shard_ids_parse_and_partition_the_trials() {
        let none = env(&[]);
        assert_eq!(
            ShardId::parse("2/5", &none),
            Ok(ShardId { index: 2, count: 5 })
        );
        for bad in ["5/5", "1/0", "x/2", "3", "-1/4", "1/2/3", ""] {
            assert!(ShardId::parse(bad, &none).is_err(), "{bad}");
        }
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "8"),
        ]);
        assert_eq!(
            ShardId::parse("auto", &slurm),
            Ok(ShardId { index: 3, count: 8 })
        );
        assert_eq!(
            ShardId::parse("auto/4", &slurm),
            Ok(ShardId { index: 3, count: 4 })
        );
        let k8s = env(&[("JOB_COMPLETION_INDEX", "1")]);
        assert_eq!(
            ShardId::parse("auto/2", &k8s),
            Ok(ShardId { index: 1, count: 2 })
        );
        assert!(ShardId::parse("auto", &k8s).is_err());
        assert!(ShardId::parse("auto/2", &none).is_err());
        // Every trial in exactly one shard, for N below, at and above the trial count.
        for trials in [0_u64, 1, 7, 100] {
            for count in [1_u64, 2, 3, 7, 8, 150] {
                let mut seen = vec![0; trials as usize];
                for index in 0..count {
                    let s = ShardId { index, count };
                    let idx: Vec<u64> = s.indices(trials).collect();
                    assert_eq!(idx.len() as u64, s.len(trials));
                    for i in idx {
                        seen[i as usize] += 1;
                    }
                }
                assert!(
                    seen.iter().all(|&n| n == 1),
                    "trials {trials} count {count}"
                );
            }
        }
    }

    #[test]
    fn the_worst_cases_are_the_lowest_rho_lowest_index_first() {
        let mut t = StrategyTotals::default();
        for (i, rho) in [0.3_f32, -0.2, 0.1, -0.2, 0.5, -1.0].iter().enumerate() {
            t.add(
                RunOutcome {
                    trial: i as u64,
                    rho: *rho,
                    adapted_steps: 1,
                    steps: 2,
                },
                3,
            );
        }
        let v = t.verification("tf", 0.95, |i| format!("replay {i}"));
        let got: Vec<(u64, f64)> = v.worst.iter().map(|w| (w.trial, w.rho)).collect();
        let w = f64::from(-0.2_f32);
        assert_eq!(got, [(5, -1.0), (1, w), (3, w)]);
        assert_eq!((v.trials, v.failures), (6, 3));
        assert_eq!(v.worst[0].replay, "replay 5");
        assert_eq!(
            Some(v.violation_upper_bound),
            bound::violation_upper_bound(3, 6, 0.95)
        );
    }
}
