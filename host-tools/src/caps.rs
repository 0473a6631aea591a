//! Capacities and horizons of the host's const-generic types, in one place.
//!
//! The runtime's types are sized by const generics; these are the values the host picks. A
//! capacity bounds what an input may hold (a blob with more formula nodes than [`HOST_CAP`] is
//! refused with a message naming the limit) and sizes every state built for it; none of them
//! changes a result, since the runtime loops over what a blob holds, not over its capacity.
//! The model shapes themselves (hidden size, encoder) are listed in [`crate::registry`].

/// Formula nodes of a blob decoded on the host and of a spec the `spec` commands parse.
pub const HOST_CAP: usize = 256;
/// Signals of a blob decoded on the host.
pub const HOST_NS: usize = 16;
/// Signal-template terms of a blob decoded on the host.
pub const HOST_NT: usize = 16;

/// Formula nodes of a task file's spec, and so of the blobs `train` and `init` write (the
/// coverage spec has 15).
pub const TASK_CAP: usize = 32;
/// Signals of a task file (the coverage task has 4).
pub const TASK_NS: usize = 8;
/// Signal-template terms of a task file (the coverage task has 2).
pub const TASK_NT: usize = 8;
/// Environment parameters of a task file.
pub const TASK_ENV: usize = 8;
/// Largest horizon a task file may ask for.
pub const TASK_MAX_HORIZON: u32 = 10_000;

/// Disturbance samples `M` a host controller state holds: a blob (or `--samples`) asking for
/// more is refused, since TF* would silently estimate with fewer.
pub const MAX_SAMPLES: usize = 64;
/// Rollout tapes, each with a gate tape, in a host controller state
/// ([`tfstl::model::LockStepState`]): adaptation with up to this many samples runs no forward
/// pass for a gradient and recomputes no LSTM gates; the bits are those of the firmware, which
/// keeps one tape.
pub const HOST_TAPES: usize = 16;

/// Applies the macro `$m` to the horizons of [`HORIZONS`] (the one list of them).
macro_rules! horizons {
    ($m:ident) => {
        $m!(10 20 40 55 80 100)
    };
}
pub(crate) use horizons;

macro_rules! array {
    ($($h:literal)*) => {
        [$($h),*]
    };
}

/// Horizons `T` (control steps per episode) the host's closed loop runs: `simulate`,
/// `rollout` and `verify-latency` accept a blob of any of these.
pub const HORIZONS: [usize; 6] = horizons!(array);
/// The horizon `train` trains at (the coverage task's 55 steps, 56 states); a task of another
/// horizon is refused. The training buffers are sized by it.
pub const TRAIN_HORIZON: usize = 55;
