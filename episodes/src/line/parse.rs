//! Reading the lines back (host side): one line at a time ([`parse_line`]) or a whole run
//! ([`Run::parse`]). Strict: a line with a known tag must have exactly the fields its
//! `Display` writes, in that order, so the two cannot drift apart.

use super::{
    Board, Count, CounterKind, Decode, EpisodeEnd, EpisodeOutcome, EpisodeStart, Error, Firmware,
    Fpu, Outcome, Panic, Ran, Stack, Step, Summary, Transpose, milli,
};
use crate::StrategyName;
use std::fmt;
use std::format;
use std::str::FromStr;
use std::string::{String, ToString};
use std::vec::Vec;
use tfstl::controller::Strategy;

/// One parsed line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Line {
    /// `fw`.
    Firmware(Firmware<String>),
    /// `board`.
    Board(Board<String>),
    /// `fpu`.
    Fpu(Fpu),
    /// `decode`.
    Decode(Decode<String>),
    /// `transpose`.
    Transpose(Transpose<String>),
    /// `episode`.
    Episode(EpisodeStart),
    /// `step`.
    Step(Step),
    /// `result`.
    Result(EpisodeEnd<String>),
    /// `stack`.
    Stack(Stack),
    /// `summary`.
    Summary(Summary),
    /// `error`.
    Error(Error<String>),
    /// `PANIC`.
    Panic(Panic<String>),
}

impl fmt::Display for Line {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Line::Firmware(l) => l.fmt(f),
            Line::Board(l) => l.fmt(f),
            Line::Fpu(l) => l.fmt(f),
            Line::Decode(l) => l.fmt(f),
            Line::Transpose(l) => l.fmt(f),
            Line::Episode(l) => l.fmt(f),
            Line::Step(l) => l.fmt(f),
            Line::Result(l) => l.fmt(f),
            Line::Stack(l) => l.fmt(f),
            Line::Summary(l) => l.fmt(f),
            Line::Error(l) => l.fmt(f),
            Line::Panic(l) => l.fmt(f),
        }
    }
}

/// Why a line with a known tag did not parse.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LineError {
    /// The line's tag.
    pub tag: &'static str,
    /// What was wrong.
    pub what: String,
}

impl fmt::Display for LineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "malformed `{}` line: {}", self.tag, self.what)
    }
}

impl std::error::Error for LineError {}

/// The fields of one line, consumed left to right.
struct Fields<'a> {
    tag: &'static str,
    rest: &'a str,
}

impl<'a> Fields<'a> {
    fn err(&self, what: impl Into<String>) -> LineError {
        LineError {
            tag: self.tag,
            what: what.into(),
        }
    }

    /// The next space-separated word.
    fn word(&mut self, what: &str) -> Result<&'a str, LineError> {
        if self.rest.is_empty() {
            return Err(self.err(format!("missing {what}")));
        }
        let (w, rest) = self.rest.split_once(' ').unwrap_or((self.rest, ""));
        if w.is_empty() {
            return Err(self.err(format!("two blanks before {what}")));
        }
        self.rest = rest;
        Ok(w)
    }

    /// The value of the next word, which must be `key=value`.
    fn value(&mut self, key: &str) -> Result<&'a str, LineError> {
        let w = self.word(key)?;
        match w.split_once('=') {
            Some((k, v)) if k == key => Ok(v),
            _ => Err(self.err(format!("expected `{key}=…`, found `{w}`"))),
        }
    }

    fn num<T: FromStr>(&mut self, key: &str) -> Result<T, LineError> {
        let v = self.value(key)?;
        v.parse()
            .map_err(|_| self.err(format!("`{key}={v}` is not a number of its range")))
    }

    /// A hexadecimal value written as `0x` and exactly `digits` digits.
    fn hex(&mut self, key: &str, digits: usize) -> Result<u64, LineError> {
        let v = self.value(key)?;
        match v.strip_prefix("0x") {
            Some(h) if h.len() == digits && h.bytes().all(|b| b.is_ascii_hexdigit()) => {
                u64::from_str_radix(h, 16).map_err(|_| self.err("bad hex"))
            }
            _ => Err(self.err(format!("`{key}={v}` is not 0x and {digits} hex digits"))),
        }
    }

    fn hex32(&mut self, key: &str) -> Result<u32, LineError> {
        self.hex(key, 8).map(|v| v as u32)
    }

    /// A non-negative index written bare (`episode 3`).
    fn index(&mut self) -> Result<u32, LineError> {
        let w = self.word("index")?;
        w.parse()
            .map_err(|_| self.err(format!("`{w}` is not an index")))
    }

    fn count(&mut self) -> Result<Count, LineError> {
        let w = self.word("count")?;
        let (k, v) = w
            .split_once('=')
            .ok_or_else(|| self.err(format!("expected `cycles=…` or `instr=…`, found `{w}`")))?;
        let kind = counter_kind(k)
            .ok_or_else(|| self.err(format!("expected `cycles=…` or `instr=…`, found `{w}`")))?;
        let n = v
            .parse()
            .map_err(|_| self.err(format!("`{w}` is not a count")))?;
        Ok(Count { kind, n })
    }

    /// `ok` or `FAILED` as the last word.
    fn verdict(&mut self) -> Result<bool, LineError> {
        let ok = match self.word("verdict")? {
            "ok" => true,
            "FAILED" => false,
            w => return Err(self.err(format!("expected `ok` or `FAILED`, found `{w}`"))),
        };
        self.end()?;
        Ok(ok)
    }

    /// The rest of the line as a message (non-empty).
    fn message(&mut self) -> Result<String, LineError> {
        if self.rest.is_empty() {
            return Err(self.err("missing message"));
        }
        Ok(core::mem::take(&mut self.rest).to_string())
    }

    /// ` ok` or ` FAILED <message>` to the end of the line.
    fn outcome(&mut self) -> Result<Outcome<String>, LineError> {
        match self.word("verdict")? {
            "ok" => self.end().map(|()| Outcome::Ok),
            "FAILED" => self.message().map(Outcome::Failed),
            w => Err(self.err(format!("expected `ok` or `FAILED`, found `{w}`"))),
        }
    }

    fn end(&self) -> Result<(), LineError> {
        if self.rest.is_empty() {
            Ok(())
        } else {
            Err(self.err(format!("unexpected `{}`", self.rest)))
        }
    }
}

fn counter_kind(key: &str) -> Option<CounterKind> {
    [CounterKind::Cycles, CounterKind::Instructions]
        .into_iter()
        .find(|k| k.key() == key)
}

fn strategy(s: &str) -> Option<Strategy> {
    match s {
        "tf" => Some(Strategy::Tf),
        "open-loop" => Some(Strategy::OpenLoop),
        _ => {
            let n: u8 = s.strip_prefix("tfstar")?.parse().ok()?;
            // Only as `StrategyName` writes it (no sign, no leading zeros).
            (s == StrategyName(Strategy::TfStar(n)).to_string()).then_some(Strategy::TfStar(n))
        }
    }
}

const TAGS: [&str; 12] = [
    "fw",
    "board",
    "fpu",
    "decode",
    "transpose",
    "episode",
    "step",
    "result",
    "stack",
    "summary",
    "error",
    "PANIC",
];

/// Parses one line (surrounding blanks, e.g. a serial line's `\r`, ignored): `Ok(None)` when
/// it is not a firmware line (its first word is no tag), an error when it has a tag but not
/// the fields that tag's `Display` writes.
pub fn parse_line(line: &str) -> Result<Option<Line>, LineError> {
    let line = line.trim();
    let (first, rest) = line.split_once(' ').unwrap_or((line, ""));
    let Some(&tag) = TAGS.iter().find(|&&t| t == first) else {
        return Ok(None);
    };
    let mut p = Fields { tag, rest };
    let parsed = match tag {
        "fw" => Line::Firmware(Firmware {
            variant: p.value("variant")?.to_string(),
            nh: p.num("nh")?,
            ne: p.num("ne")?,
            blob_bytes: p.num("blob_bytes")?,
            episodes: p.num("episodes")?,
        }),
        "board" => {
            let name = p.value("name")?.to_string();
            let cpuid = p.hex32("cpuid")?;
            let sysclk_hz = p.num("sysclk_hz")?;
            let clock = p.value("clock")?.to_string();
            let flash_ws = if p.rest.starts_with("flash_ws=") {
                Some(p.num("flash_ws")?)
            } else {
                None
            };
            let c = p.value("counter")?;
            let counter = counter_kind(c).ok_or_else(|| p.err(format!("unknown counter `{c}`")))?;
            Line::Board(Board {
                name,
                cpuid,
                sysclk_hz,
                clock,
                flash_ws,
                counter,
            })
        }
        "fpu" => Line::Fpu(Fpu {
            cpacr: p.hex32("cpacr")?,
            fpscr: p.hex32("fpscr")?,
            ok: p.verdict()?,
        }),
        "decode" => Line::Decode(Decode {
            count: p.count()?,
            outcome: p.outcome()?,
        }),
        "transpose" => Line::Transpose(Transpose {
            outcome: p.outcome()?,
        }),
        "episode" => {
            let index = p.index()?;
            let s = p.value("strategy")?;
            let strategy = strategy(s).ok_or_else(|| p.err(format!("unknown strategy `{s}`")))?;
            Line::Episode(EpisodeStart {
                index,
                strategy,
                samples: p.num("m")?,
                steps: p.num("steps")?,
                x_cov_milli: p.num("x_cov_milli")?,
            })
        }
        "step" => Line::Step(Step {
            t: p.num("t")?,
            count: p.count()?,
            adapt: p.num("adapt")?,
        }),
        "result" => {
            let index = p.index()?;
            let outcome = if p.rest.starts_with("FAILED") {
                p.word("verdict")?;
                EpisodeOutcome::Failed(p.message()?)
            } else {
                let hash = p.hex("hash", 16)?;
                let rho_bits = p.hex32("rho")?;
                let rho_milli: i64 = p.num("rho_milli")?;
                let want = milli(f32::from_bits(rho_bits));
                if rho_milli != want {
                    return Err(p.err(format!(
                        "rho_milli={rho_milli} but rho={rho_bits:#010x} is {want} milli"
                    )));
                }
                let max_adapt = p.num("max_adapt")?;
                let expected_hash = p.hex("expected_hash", 16)?;
                let matched = match p.word("verdict")? {
                    "ok" => true,
                    "MISMATCH" => false,
                    w => return Err(p.err(format!("expected `ok` or `MISMATCH`, found `{w}`"))),
                };
                p.end()?;
                EpisodeOutcome::Ran(Ran {
                    hash,
                    rho_bits,
                    max_adapt,
                    expected_hash,
                    matched,
                })
            };
            Line::Result(EpisodeEnd { index, outcome })
        }
        "stack" => Line::Stack(Stack {
            peak: p.num("peak")?,
            boot: p.num("boot")?,
            control_loop: p.num("loop")?,
            size: p.num("size")?,
        }),
        "summary" => Line::Summary(Summary {
            episodes: p.num("episodes")?,
            failed: p.num("failed")?,
            ok: p.verdict()?,
        }),
        "error" => Line::Error(Error(p.message()?)),
        _ => Line::Panic(Panic(p.message()?)),
    };
    p.end()?;
    Ok(Some(parsed))
}

/// One episode of a run: its start, its steps and how it ended (`None`: it never reported).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EpisodeRecord {
    /// The `episode` line.
    pub start: EpisodeStart,
    /// Its `step` lines.
    pub steps: Vec<Step>,
    /// Its `result` line.
    pub end: Option<EpisodeOutcome<String>>,
}

/// A whole run, in the order the lines came.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Run {
    /// `fw`.
    pub firmware: Option<Firmware<String>>,
    /// `board` (absent from firmware that prints none).
    pub board: Option<Board<String>>,
    /// `fpu`.
    pub fpu: Option<Fpu>,
    /// `decode`.
    pub decode: Option<Decode<String>>,
    /// `transpose`.
    pub transpose: Option<Transpose<String>>,
    /// The episodes.
    pub episodes: Vec<EpisodeRecord>,
    /// `stack`.
    pub stack: Option<Stack>,
    /// `summary`.
    pub summary: Option<Summary>,
    /// `error` lines.
    pub errors: Vec<String>,
    /// `PANIC`.
    pub panic: Option<String>,
}

/// Why a run's output did not read as one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunError {
    /// 1-based line number.
    pub line: usize,
    /// What was wrong.
    pub what: String,
}

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "firmware output line {}: {}", self.line, self.what)
    }
}

impl std::error::Error for RunError {}

impl Run {
    /// Reads a run's output; lines that are no firmware line (no tag) are skipped, so other
    /// output (a runner's, a test harness's) may be mixed in.
    pub fn parse(text: &str) -> Result<Run, RunError> {
        let mut r = Run::default();
        for (no, raw) in text.lines().enumerate() {
            let at = |what: String| RunError { line: no + 1, what };
            let Some(line) = parse_line(raw).map_err(|e| at(e.to_string()))? else {
                continue;
            };
            match line {
                Line::Firmware(l) => r.firmware = Some(l),
                Line::Board(l) => r.board = Some(l),
                Line::Fpu(l) => r.fpu = Some(l),
                Line::Decode(l) => r.decode = Some(l),
                Line::Transpose(l) => r.transpose = Some(l),
                Line::Episode(start) => {
                    if start.index as usize != r.episodes.len() {
                        return Err(at(format!(
                            "episode {} after {} episodes",
                            start.index,
                            r.episodes.len()
                        )));
                    }
                    r.episodes.push(EpisodeRecord {
                        start,
                        steps: Vec::new(),
                        end: None,
                    });
                }
                Line::Step(s) => match r.episodes.last_mut() {
                    Some(e) if e.end.is_none() => e.steps.push(s),
                    _ => return Err(at("a step outside an episode".into())),
                },
                Line::Result(end) => match r.episodes.last_mut() {
                    Some(e) if e.end.is_none() && e.start.index == end.index => {
                        e.end = Some(end.outcome);
                    }
                    _ => {
                        return Err(at(format!(
                            "result {} is not the end of the running episode",
                            end.index
                        )));
                    }
                },
                Line::Stack(l) => r.stack = Some(l),
                Line::Summary(l) => r.summary = Some(l),
                Line::Error(Error(m)) => r.errors.push(m),
                Line::Panic(Panic(m)) => r.panic = Some(m),
            }
        }
        Ok(r)
    }
}
