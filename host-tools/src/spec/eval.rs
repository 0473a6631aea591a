//! Robustness of a spec on a recorded signal table: ρ(0), the trace ρ(t), the gradient, and a
//! human-readable account of which predicate and sample decide ρ(0).

use super::csv::SignalTable;
use super::{print_node, signal_name, subformula, threshold_text};
use serde::ser::{Serialize, SerializeMap, SerializeStruct, Serializer};
use tfstl::stl::{
    Cmp, Formula, Interval, Mode, Node, NodeId, Step, StlError, Workspace, workspace_floats,
    workspace_indices,
};

/// ρ(0), ρ(t) for every sample, and ∂ρ(0)/∂s(t) for every signal and sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// ρ(0).
    pub rho: f32,
    /// ρ(t), t = 0..N−1.
    pub trace: Vec<f32>,
    /// ∂ρ(0)/∂s_i(t), laid out `[signal][t]` like the table.
    pub grad: Vec<f32>,
}

/// Heap-backed STL workspace for a formula of `nodes` nodes on `n` samples.
struct Scratch {
    floats: Vec<f32>,
    indices: Vec<u32>,
}

impl Scratch {
    fn new(nodes: usize, n: usize) -> Self {
        Scratch {
            floats: vec![0.0; workspace_floats(nodes, n)],
            indices: vec![0; workspace_indices(nodes, n)],
        }
    }

    fn ws(&mut self) -> Workspace<'_> {
        Workspace::new(&mut self.floats, &mut self.indices)
    }
}

/// Evaluates `f` on `table` in `mode`.
pub fn evaluate<const CAP: usize>(
    f: &Formula<CAP>,
    table: &SignalTable,
    mode: Mode,
) -> Result<Evaluation, StlError> {
    let s = table.signals()?;
    let mut scratch = Scratch::new(f.len(), table.len());
    let mut grad = vec![0.0; table.data().len()];
    let rho = f.gradient(s, mode, &mut scratch.ws(), &mut grad)?;
    let mut trace = vec![0.0; table.len()];
    f.trace(s, mode, &mut scratch.ws(), &mut trace)?;
    Ok(Evaluation { rho, trace, grad })
}

/// One link of the deciding chain: a subformula, the sample it is evaluated at, its exact ρ.
#[derive(Clone, Debug, PartialEq)]
pub struct ExplainedStep {
    /// The node.
    pub node: NodeId,
    /// The sample.
    pub t: u32,
    /// Exact ρ of the subformula at `t`.
    pub rho: f32,
    /// The subformula as canonical text.
    pub text: String,
}

/// What the chain ends at.
#[derive(Clone, Debug, PartialEq)]
pub enum Decider {
    /// A predicate at a sample.
    Predicate {
        /// Signal index.
        signal: u16,
        /// Comparison.
        cmp: Cmp,
        /// Threshold.
        c: f32,
        /// The sample.
        t: u32,
        /// The signal's value there.
        value: f32,
        /// The predicate's robustness there (`sign · (value − c)`).
        margin: f32,
        /// Whether an odd number of negations (`!`, the left side of `->`) lie on the way up,
        /// so that ρ(0) is `−margin` rather than `margin`.
        negated: bool,
    },
    /// A temporal operator whose window at `t` lies past the end of the signal.
    EmptyWindow {
        /// The operator's node.
        node: NodeId,
        /// The sample.
        t: u32,
        /// Its interval.
        interval: Interval,
        /// Its value there (`-inf` for F and U, `inf` for G).
        rho: f32,
    },
}

/// The exact-mode chain that decides ρ(0), root first, and what it ends at.
#[derive(Clone, Debug, PartialEq)]
pub struct Explanation {
    /// Exact ρ(0).
    pub rho: f32,
    /// The chain, root first.
    pub steps: Vec<ExplainedStep>,
    /// The chain's end; `None` only if the engine returned an empty chain.
    pub decider: Option<Decider>,
    /// Samples in the table (for describing empty windows).
    pub n: usize,
}

/// Longest subformula text shown in an explanation line.
const TEXT_MAX: usize = 100;

fn shorten(mut s: String) -> String {
    if s.chars().count() > TEXT_MAX {
        s = s.chars().take(TEXT_MAX - 1).collect();
        s.push('…');
    }
    s
}

/// Explains ρ(0) of `f` on `table` (exact semantics).
pub fn explain<const CAP: usize>(
    f: &Formula<CAP>,
    table: &SignalTable,
) -> Result<Explanation, StlError> {
    let s = table.signals()?;
    let n = table.len();
    let mut scratch = Scratch::new(f.len(), n);
    let mut chain = vec![Step { node: 0, t: 0 }; f.len().max(1)];
    let len = f.explain(s, &mut scratch.ws(), &mut chain)?;
    chain.truncate(len);
    let rho = f.robustness(s, Mode::Exact, &mut scratch.ws())?;

    let mut steps = Vec::with_capacity(chain.len());
    let mut trace = vec![0.0; n];
    for st in &chain {
        let sub = subformula(f, st.node).ok_or(StlError::LengthMismatch)?;
        sub.trace(s, Mode::Exact, &mut scratch.ws(), &mut trace)?;
        steps.push(ExplainedStep {
            node: st.node,
            t: st.t,
            rho: trace.get(st.t as usize).copied().unwrap_or(f32::NAN),
            text: shorten(print_node(f, st.node, table.names())),
        });
    }

    let mut negated = false;
    for w in chain.windows(2) {
        match f.nodes()[w[0].node as usize] {
            Node::Not(_) => negated = !negated,
            Node::Implies(a, _) if a == w[1].node => negated = !negated,
            _ => {}
        }
    }
    let decider = chain.last().map(|last| {
        let node = f.nodes()[last.node as usize];
        match node {
            Node::Pred { signal, cmp, c } => {
                let value = table
                    .signal(signal as usize)
                    .and_then(|x| x.get(last.t as usize))
                    .copied()
                    .unwrap_or(f32::NAN);
                Decider::Predicate {
                    signal,
                    cmp,
                    c,
                    t: last.t,
                    value,
                    margin: cmp.sign() * (value - c),
                    negated,
                }
            }
            _ => Decider::EmptyWindow {
                node: last.node,
                t: last.t,
                interval: node.interval().unwrap_or(Interval::ALL),
                rho: steps.last().map_or(f32::NAN, |s| s.rho),
            },
        }
    });
    Ok(Explanation {
        rho,
        steps,
        decider,
        n,
    })
}

impl Explanation {
    /// What decides ρ(0), in words, e.g. `V < 2 at t=12 (V = 2.75, margin -0.75)`.
    pub fn decided_by<S: AsRef<str>>(&self, names: &[S]) -> String {
        match &self.decider {
            None => "nothing (the evaluator returned no chain)".to_owned(),
            Some(Decider::Predicate {
                signal,
                cmp,
                c,
                t,
                value,
                margin,
                negated,
            }) => {
                let name = signal_name(names, *signal);
                let mut s = format!(
                    "{name} {} {} at t={t} ({name} = {value}, margin {margin})",
                    cmp.symbol(),
                    threshold_text(*c)
                );
                if *negated {
                    s.push_str(", negated on the way to the root");
                }
                s
            }
            Some(Decider::EmptyWindow {
                t, interval, rho, ..
            }) => {
                let text = self.steps.last().map_or("", |s| s.text.as_str());
                let end = match interval.b {
                    Some(b) => format!("t+{b}"),
                    None => "the end".to_owned(),
                };
                format!(
                    "empty window of {text} at t={t}: [t+{}, {end}] starts after the last \
                     sample t={}, so rho = {rho}",
                    interval.a,
                    self.n.saturating_sub(1)
                )
            }
        }
    }

    /// The explanation as text lines (after the ρ(0) line of `spec eval --explain`).
    pub fn lines<S: AsRef<str>>(&self, names: &[S], smooth: bool) -> Vec<String> {
        let mut out = Vec::with_capacity(self.steps.len() + 2);
        out.push(if smooth {
            format!(
                "why (exact semantics, exact rho = {}; root first):",
                self.rho
            )
        } else {
            "why (root first):".to_owned()
        });
        for s in &self.steps {
            out.push(format!("  t={} rho={}: {}", s.t, s.rho, s.text));
        }
        out.push(format!("decided by: {}", self.decided_by(names)));
        out
    }
}

/// A float for JSON: a number when finite, else `"inf"`, `"-inf"` or `"nan"`.
#[derive(Clone, Copy)]
struct Num(f32);

impl Serialize for Num {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let x = self.0;
        if x.is_finite() {
            s.serialize_f32(x)
        } else if x.is_nan() {
            s.serialize_str("nan")
        } else if x > 0.0 {
            s.serialize_str("inf")
        } else {
            s.serialize_str("-inf")
        }
    }
}

struct Nums<'a>(&'a [f32]);

impl Serialize for Nums<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.0.iter().map(|&x| Num(x)))
    }
}

/// `{"<signal>": [...], ...}` in column order (serde_json writes map entries as given).
struct Grad<'a> {
    names: &'a [String],
    grad: &'a [f32],
    n: usize,
}

impl Serialize for Grad<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.names.len()))?;
        for (i, name) in self.names.iter().enumerate() {
            let g = self.grad.get(i * self.n..(i + 1) * self.n).unwrap_or(&[]);
            m.serialize_entry(name, &Nums(g))?;
        }
        m.end()
    }
}

struct StepJson<'a>(&'a ExplainedStep);

impl Serialize for StepJson<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut st = s.serialize_struct("Step", 3)?;
        st.serialize_field("t", &self.0.t)?;
        st.serialize_field("rho", &Num(self.0.rho))?;
        st.serialize_field("formula", &self.0.text)?;
        st.end()
    }
}

struct ExplainJson<'a> {
    e: &'a Explanation,
    names: &'a [String],
}

impl Serialize for ExplainJson<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut st = s.serialize_struct("Explain", 3)?;
        st.serialize_field("rho", &Num(self.e.rho))?;
        let steps: Vec<StepJson<'_>> = self.e.steps.iter().map(StepJson).collect();
        st.serialize_field("steps", &steps)?;
        st.serialize_field("decided_by", &self.e.decided_by(self.names))?;
        st.end()
    }
}

struct EvalJson<'a> {
    ev: &'a Evaluation,
    names: &'a [String],
    explain: Option<&'a Explanation>,
}

impl Serialize for EvalJson<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut st = s.serialize_struct("Eval", 4)?;
        st.serialize_field("rho", &Num(self.ev.rho))?;
        st.serialize_field("trace", &Nums(&self.ev.trace))?;
        let grad = Grad {
            names: self.names,
            grad: &self.ev.grad,
            n: self.ev.trace.len(),
        };
        st.serialize_field("grad", &grad)?;
        if let Some(e) = self.explain {
            st.serialize_field(
                "explain",
                &ExplainJson {
                    e,
                    names: self.names,
                },
            )?;
        }
        st.end()
    }
}

/// `{"rho": r, "trace": [...], "grad": {"<signal>": [...], ...}}` (plus `"explain"` when
/// given), infinities as the strings `"inf"` / `"-inf"`, one line.
pub fn eval_json(ev: &Evaluation, names: &[String], explain: Option<&Explanation>) -> String {
    let doc = EvalJson { ev, names, explain };
    // Serialising these types to a String cannot fail (no maps with non-string keys, no I/O).
    serde_json::to_string(&doc).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
}
