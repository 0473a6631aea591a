//! A sharded run read back: the text and JSON of the unsharded `simulate`.

use super::{StrategySummary, header_text, stats, summaries, verification_text, verify};
use crate::shard::{self, Merged, Verification};
use std::io::Write;
use std::path::Path;

/// The shards of one run, checked and totalled.
pub struct MergedRun {
    merged: Merged,
    summary: Vec<StrategySummary>,
    verification: Vec<Verification>,
}

impl MergedRun {
    /// Reads and checks the shard files in `dir` (complete, one run, no overlap).
    pub fn read(dir: &Path) -> Result<MergedRun, String> {
        let merged = shard::merge(dir)?;
        let summary = summaries(&merged.run, &merged.totals);
        let verification = verify(&merged.run, &merged.totals);
        Ok(MergedRun {
            merged,
            summary,
            verification,
        })
    }

    /// The text `simulate` prints for the whole run (step times from the shards' histograms).
    pub fn text(&self) -> String {
        let r = &self.merged.run;
        format!(
            "{}merged from {} shard(s); step-time quantiles from histograms (within 4.4 %)\n\n{}\n{}\n{:.1} s in all shards\n",
            header_text(
                &r.weights,
                &r.task,
                &r.model,
                &r.provenance,
                r.trials as usize,
                r.env.as_deref(),
                r.seed,
                "each shard's thread(s)",
            ),
            self.merged.shards,
            stats::table(&self.summary).to_text(),
            verification_text(&self.verification),
            self.merged.shard_seconds
        )
    }

    /// The JSON `simulate --json` prints for the whole run, the trial records streamed from
    /// the shards in index order. Keys as `simulate`'s, in the same (sorted) order, plus
    /// `shards`; `threads` is null and `seconds` the shards' sum.
    pub fn write_json(&self, out: &mut dyn Write) -> Result<(), String> {
        let r = &self.merged.run;
        let io = |e: std::io::Error| e.to_string();
        write!(
            out,
            "{{\"env\":{},\"model\":{},\"provenance\":{},\"results\":[",
            js(&r.env),
            js(&r.model),
            js(&r.provenance),
        )
        .map_err(io)?;
        let mut first = true;
        self.merged.for_each_record(|v| {
            let sep = if first { "\n" } else { ",\n" };
            first = false;
            write!(out, "{sep}{v}").map_err(io)
        })?;
        writeln!(
            out,
            "\n],\"seconds\":{},\"seed\":{},\"shards\":{},\"summary\":{},\"task\":{},\"threads\":null,\"trials\":{},\"verification\":{},\"weights\":{}}}",
            self.merged.shard_seconds,
            r.seed,
            self.merged.shards,
            js(&self.summary),
            js(&r.task),
            r.trials,
            js(&self.verification),
            js(&r.weights),
        )
        .map_err(io)
    }
}

/// `v` as compact JSON (plain data: serialising cannot fail, `null` if it did).
fn js<T: serde::Serialize + ?Sized>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_else(|_| "null".into())
}
