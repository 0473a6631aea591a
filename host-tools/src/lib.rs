//! Host tools for tfstl: the library behind the `tfstl` binary.
//!
//! Every command's logic lives in a module here; `main.rs` only parses arguments, calls into the
//! library and turns errors into one line on stderr with exit status 2.

pub mod convert;
pub mod coverage;
pub mod demos;
pub mod figure;
pub mod init;
pub mod inspect;
pub mod latency;
pub mod report;
pub mod rollout_cmd;
pub mod signal_csv;
pub mod simulate;
pub mod spec;
pub mod spec_cmd;
pub mod spec_eval;
pub mod table;
pub mod task;
pub mod tfw;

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
pub mod train;
