//! `tfstl merge`: the shards of a sharded `simulate` run → the run's table and JSON.

use crate::Outcome;
use crate::simulate::merged;
use anyhow::Result;
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

/// `tfstl merge`.
#[derive(Args)]
pub struct MergeArgs {
    /// Folder of `shard-I-of-N.jsonl` files written by `tfstl simulate --shard I/N --out DIR`.
    #[arg(value_name = "DIR")]
    dir: PathBuf,
    /// Print one JSON object (as `simulate --json` does) instead of the table.
    #[arg(long)]
    json: bool,
}

/// Runs `tfstl merge`.
pub fn run(a: MergeArgs, out: &mut dyn Write) -> Result<Outcome> {
    let m = merged::MergedRun::read(&a.dir).map_err(anyhow::Error::msg)?;
    if a.json {
        m.write_json(out).map_err(anyhow::Error::msg)?;
    } else {
        write!(out, "{}", m.text())?;
    }
    Ok(Outcome::Pass)
}
