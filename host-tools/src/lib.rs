//! Host tools for tfstl: the library behind the `tfstl` binary.
//!
//! - [`cli`]: one module per subcommand (its arguments and glue); `main.rs` only dispatches.
//! - [`registry`]: the model shapes the host runs, and the one way every command reaches a
//!   model; [`caps`]: the capacities and horizons of the host's types.
//! - [`closed_loop`]: one episode of a decoded model (`simulate`, `rollout`, `verify-latency`).
//! - Features: [`spec`], [`task`], [`demos`], [`train`], [`init`], [`convert`], [`tfw`],
//!   [`inspect`], [`rollout`], [`simulate`], [`report`], [`latency`].
//! - Shared helpers: [`stats`] (order statistics), [`table`] (text and Markdown tables),
//!   [`figure`] (PNG figures and their style).
//!
//! Errors (bad input, unreadable files) are one line on stderr with exit status 2.

pub mod caps;
pub mod cli;
pub mod closed_loop;
pub mod convert;
pub mod demos;
pub mod figure;
pub mod init;
pub mod inspect;
pub mod latency;
pub mod registry;
pub mod report;
pub mod rescue;
pub mod rollout;
pub mod shard;
pub mod simulate;
pub mod spec;
pub mod stats;
pub mod table;
pub mod task;
pub mod tfw;
pub mod train;

/// How a command that ran to completion came out. Errors (bad input, unreadable files) are
/// not outcomes: the binary reports them with exit status 2.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Done; or checked and passed (exit status 0).
    Pass,
    /// Checked and failed, e.g. a latency over its deadline (exit status 1).
    Fail,
}

impl Outcome {
    /// The process exit status: 0 for [`Outcome::Pass`], 1 for [`Outcome::Fail`].
    pub fn exit_status(self) -> u8 {
        match self {
            Outcome::Pass => 0,
            Outcome::Fail => 1,
        }
    }
}
