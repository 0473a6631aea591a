//! proptest strategies: random formulas (depth ≤ 4, every operator, every interval kind) and
//! signal matrices (tie-heavy, constant, continuous, with infinities).
#![allow(dead_code)]

use proptest::prelude::*;
use tfstl::stl::{Cmp, Formula, Interval, Node};

/// Formula capacity used by the property tests (a depth-4 binary tree has 15 nodes).
pub const CAP: usize = 16;
/// Signals per matrix.
pub const SIGNALS: usize = 3;

/// A formula as a tree, flattened to postfix nodes by [`Tree::build`].
#[derive(Clone, Debug)]
pub enum Tree {
    Pred(u16, Cmp, f32),
    Not(Box<Tree>),
    And(Box<Tree>, Box<Tree>),
    Or(Box<Tree>, Box<Tree>),
    Implies(Box<Tree>, Box<Tree>),
    F(Interval, Box<Tree>),
    G(Interval, Box<Tree>),
    U(Interval, Box<Tree>, Box<Tree>),
}

impl Tree {
    fn push(&self, f: &mut Formula<CAP>) -> u16 {
        match self {
            Tree::Pred(s, c, v) => f.pred(*s, *c, *v).unwrap(),
            Tree::Not(a) => {
                let a = a.push(f);
                f.not(a).unwrap()
            }
            Tree::And(a, b) | Tree::Or(a, b) | Tree::Implies(a, b) => {
                let (a2, b2) = (a.push(f), b.push(f));
                match self {
                    Tree::And(..) => f.and(a2, b2),
                    Tree::Or(..) => f.or(a2, b2),
                    _ => f.implies(a2, b2),
                }
                .unwrap()
            }
            Tree::F(i, a) | Tree::G(i, a) => {
                let a2 = a.push(f);
                match self {
                    Tree::F(..) => f.eventually(*i, a2),
                    _ => f.always(*i, a2),
                }
                .unwrap()
            }
            Tree::U(i, a, b) => {
                let (a2, b2) = (a.push(f), b.push(f));
                f.until(*i, a2, b2).unwrap()
            }
        }
    }

    /// The formula, built with the builder.
    pub fn build(&self) -> Formula<CAP> {
        let mut f = Formula::new();
        self.push(&mut f);
        f
    }

    /// Its nodes in postfix order.
    pub fn nodes(&self) -> Vec<Node> {
        self.build().nodes().to_vec()
    }
}

/// Bounded (short and long), `[a, inf]`, omitted, and empty-for-most-N intervals.
pub fn interval() -> impl Strategy<Value = Interval> {
    prop_oneof![
        3 => (0u32..5, 0u32..8).prop_map(|(a, d)| Interval::bounded(a, a + d).unwrap()),
        1 => (0u32..4, 20u32..250).prop_map(|(a, d)| Interval::bounded(a, a + d).unwrap()),
        1 => (0u32..6).prop_map(Interval::from),
        1 => Just(Interval::ALL),
        1 => (150u32..300).prop_map(Interval::from),
        1 => (150u32..300, 0u32..u32::MAX / 2).prop_map(|(a, d)| Interval::bounded(a, a + d).unwrap()),
    ]
}

fn cmp() -> impl Strategy<Value = Cmp> {
    prop_oneof![Just(Cmp::Gt), Just(Cmp::Ge), Just(Cmp::Lt), Just(Cmp::Le)]
}

/// Depth ≤ 4 trees with thresholds from a small set (so tie-heavy signals give ties).
pub fn tree() -> impl Strategy<Value = Tree> {
    let leaf = (
        0..SIGNALS as u16,
        cmp(),
        prop::sample::select(vec![0.0f32, 0.5, -1.0]),
    )
        .prop_map(|(s, c, v)| Tree::Pred(s, c, v));
    leaf.prop_recursive(3, 15, 2, |inner| {
        let b = || inner.clone().prop_map(Box::new);
        prop_oneof![
            b().prop_map(Tree::Not),
            (b(), b()).prop_map(|(x, y)| Tree::And(x, y)),
            (b(), b()).prop_map(|(x, y)| Tree::Or(x, y)),
            (b(), b()).prop_map(|(x, y)| Tree::Implies(x, y)),
            (interval(), b()).prop_map(|(i, x)| Tree::F(i, x)),
            (interval(), b()).prop_map(|(i, x)| Tree::G(i, x)),
            (interval(), b(), b()).prop_map(|(i, x, y)| Tree::U(i, x, y)),
            (interval(), b(), b()).prop_map(|(i, x, y)| Tree::U(i, x, y)),
        ]
    })
}

/// `SIGNALS × n` samples: values from {−1, 0, 1}, constant, or continuous in [−5, 5].
pub fn signals(n: usize) -> impl Strategy<Value = Vec<f32>> {
    let len = SIGNALS * n;
    prop_oneof![
        2 => prop::collection::vec(prop::sample::select(vec![-1.0f32, 0.0, 1.0]), len),
        1 => prop::sample::select(vec![-1.0f32, 0.0, 0.5, 2.0]).prop_map(move |v| vec![v; len]),
        1 => prop::collection::vec(-5.0f32..5.0, len),
    ]
}

/// Tie-heavy samples that may be ±∞.
pub fn signals_with_infinities(n: usize) -> impl Strategy<Value = Vec<f32>> {
    let vals = vec![-1.0f32, 0.0, 1.0, f32::INFINITY, f32::NEG_INFINITY];
    prop::collection::vec(prop::sample::select(vals), SIGNALS * n)
}

/// Continuous samples (ties have probability zero).
pub fn signals_continuous(n: usize) -> impl Strategy<Value = Vec<f32>> {
    prop::collection::vec(-5.0f32..5.0, SIGNALS * n)
}

/// A formula with `n ∈ [1, max_n]` and signals from `sig`.
pub fn case<S: Strategy<Value = Vec<f32>>>(
    max_n: usize,
    sig: impl Fn(usize) -> S,
) -> impl Strategy<Value = (Tree, usize, Vec<f32>)> {
    (tree(), 1..=max_n).prop_flat_map(move |(t, n)| (Just(t), Just(n), sig(n)))
}
