//! The training set of Algorithm 1 and how an epoch walks it.
//!
//! Samples are `(environment, x0)` pairs grouped by environment: the initial set draws
//! `envs` environments with `per_env` initial states each, and every adversarial round adds
//! groups of violating initial states per candidate environment. A minibatch is a run of whole
//! groups (so each environment's encoder runs once per minibatch, however many of its samples
//! the minibatch holds) plus a few demonstrations for the imitation term.
//!
//! Every random draw comes from a stream derived from the master seed and the draw's place
//! (purpose, epoch, minibatch, round, candidate) with [`derive()`], so nothing depends on the
//! order in which threads finish and a resumed run redraws exactly what it would have drawn.

use crate::task::{NX, Task};
use serde::{Deserialize, Serialize};
use tfstl::rng::Rng;

/// Stream purposes for [`derive()`].
pub mod stream {
    /// Weight initialisation.
    pub const INIT: u64 = 1;
    /// The initial training set.
    pub const TRAIN_SET: u64 = 2;
    /// The validation set.
    pub const VALID: u64 = 3;
    /// An epoch's shuffle.
    pub const EPOCH: u64 = 4;
    /// A minibatch's disturbances and teacher-forcing masks.
    pub const BATCH: u64 = 5;
    /// Adversarial candidates.
    pub const ADVERSARIAL: u64 = 6;
    /// Evaluation episodes.
    pub const EVAL: u64 = 7;
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A seed for the stream at `parts` under master seed `seed` (SplitMix64 chained over the parts).
pub fn derive(seed: u64, parts: &[u64]) -> u64 {
    parts
        .iter()
        .fold(splitmix(seed), |h, &p| splitmix(h ^ splitmix(p)))
}

/// One environment and the initial states trained in it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Group {
    /// Environment parameters.
    pub env: Vec<f32>,
    /// Initial states.
    pub x0s: Vec<[f32; NX]>,
    /// 0 for the initial set, `k` for groups added by adversarial round `k`.
    pub round: usize,
}

/// The training set: groups in the order they were added.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainSet {
    /// The groups.
    pub groups: Vec<Group>,
}

impl TrainSet {
    /// `envs` environments with `per_env` initial states each, from the task's sampling.
    pub fn sample(task: &Task, envs: usize, per_env: usize, rng: &mut Rng) -> TrainSet {
        let groups = (0..envs)
            .map(|_| {
                let env = task.sample_env(rng).params().to_vec();
                let x0s = (0..per_env).map(|_| task.sample_x0(rng)).collect();
                Group { env, x0s, round: 0 }
            })
            .collect();
        TrainSet { groups }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.groups.iter().map(|g| g.x0s.len()).sum()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One minibatch: groups (indices into the training set) and demonstrations (indices).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Batch {
    /// Groups, in order.
    pub groups: Vec<usize>,
    /// Demonstrations, in order.
    pub demos: Vec<usize>,
}

/// A uniformly random permutation of `0..n` (Fisher–Yates, 24-bit uniforms).
pub fn permutation(n: usize, rng: &mut Rng) -> Vec<usize> {
    let mut p: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        let j = ((rng.next_u32() as u64 * (i as u64 + 1)) >> 32) as usize;
        p.swap(i, j);
    }
    p
}

/// An epoch's minibatches: the groups in a random order cut into runs of at least `batch`
/// samples (the last run may be shorter), and the demonstrations in a random order dealt out
/// `demos_per_batch` at a time (cycling when the minibatches outnumber them).
pub fn epoch_batches(
    set: &TrainSet,
    batch: usize,
    n_demos: usize,
    demos_per_batch: usize,
    rng: &mut Rng,
) -> Vec<Batch> {
    let order = permutation(set.groups.len(), rng);
    let demo_order = permutation(n_demos, rng);
    let mut out = Vec::new();
    let mut cur = Vec::new();
    let mut count = 0;
    for g in order {
        cur.push(g);
        count += set.groups[g].x0s.len();
        if count >= batch {
            out.push(std::mem::take(&mut cur));
            count = 0;
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    let mut next = 0;
    out.into_iter()
        .map(|groups| {
            let demos = (0..demos_per_batch.min(n_demos))
                .map(|_| {
                    let d = demo_order[next % n_demos];
                    next += 1;
                    d
                })
                .collect();
            Batch { groups, demos }
        })
        .collect()
}
