//! Rejected inputs: every one is a typed error, never a panic.

use tfstl::stl::{
    Cmp, Formula, FormulaError, Interval, Mode, Signals, Step, StlError, StlScratch, Workspace,
    workspace_floats,
};

/// `F[0,3] (x > 0) U G (y < 1)`: 5 nodes over 2 signals.
fn formula() -> Formula<8> {
    let mut f = Formula::new();
    let p = f.pred(0, Cmp::Gt, 0.0).unwrap();
    let fp = f.eventually(Interval::bounded(0, 3).unwrap(), p).unwrap();
    let q = f.pred(1, Cmp::Lt, 1.0).unwrap();
    let gq = f.always(Interval::ALL, q).unwrap();
    f.until(Interval::ALL, fp, gq).unwrap();
    f
}

const N: usize = 6;
const SIG: [f32; 2 * N] = [
    0.5, -1.0, 2.0, 0.0, 1.0, 3.0, 0.0, 0.5, -2.0, 0.25, 0.75, 0.0,
];

#[test]
fn building_past_capacity_is_an_error() {
    let mut f = Formula::<3>::new();
    let p = f.pred(0, Cmp::Gt, 0.0).unwrap();
    let q = f.not(p).unwrap();
    let r = f.not(q).unwrap();
    assert_eq!(f.not(r), Err(FormulaError::CapacityExceeded));
}

#[test]
fn too_small_workspace_is_rejected_for_every_entry_point() {
    let f = formula();
    let s = Signals::new(&SIG, N).unwrap();
    let need = workspace_floats(f.len(), N);
    let mut grad = [0.0; 2 * N];
    let mut out = [0.0; N];
    let mut steps = [Step { node: 0, t: 0 }; 8];
    let smooth = Mode::Smooth { beta: 2.0 };
    // Forward-only entry points need (nodes + 5) · n.
    let fwd = (f.len() + 5) * N;
    for len in [0, 1, fwd - 1] {
        let mut buf = vec![0.0; len];
        let mut ws = Workspace::new(&mut buf, &mut []);
        let e = Err(StlError::WorkspaceTooSmall);
        assert_eq!(f.robustness(s, Mode::Exact, &mut ws), e);
        assert_eq!(f.trace(s, smooth, &mut ws, &mut out), e.map(|_: f32| ()));
        assert_eq!(f.explain(s, &mut ws, &mut steps), e.map(|_: f32| 0));
        assert_eq!(f.gradient(s, Mode::Exact, &mut ws, &mut grad), e);
    }
    let mut buf = vec![0.0; fwd];
    let mut ws = Workspace::new(&mut buf, &mut []);
    assert!(f.robustness(s, Mode::Exact, &mut ws).is_ok());
    assert!(f.gradient(s, Mode::Exact, &mut ws, &mut grad).is_ok());
    assert_eq!(
        f.gradient(s, smooth, &mut ws, &mut grad),
        Err(StlError::WorkspaceTooSmall)
    );
    let mut buf = vec![0.0; need - 1];
    let mut ws = Workspace::new(&mut buf, &mut []);
    assert_eq!(
        f.gradient(s, smooth, &mut ws, &mut grad),
        Err(StlError::WorkspaceTooSmall)
    );
    let mut buf = vec![0.0; need];
    let mut ws = Workspace::new(&mut buf, &mut []);
    assert!(f.gradient(s, smooth, &mut ws, &mut grad).is_ok());
    // An owned scratch sized for fewer nodes or samples is too small too.
    let mut small = StlScratch::<2, N>::new();
    assert_eq!(
        f.gradient(s, smooth, &mut small.workspace(), &mut grad),
        Err(StlError::WorkspaceTooSmall)
    );
    let mut short = StlScratch::<4, 2>::new();
    assert_eq!(
        f.robustness(s, Mode::Exact, &mut short.workspace()),
        Err(StlError::WorkspaceTooSmall)
    );
    let mut ok = StlScratch::<8, N>::new();
    assert!(
        f.gradient(s, smooth, &mut ok.workspace(), &mut grad)
            .is_ok()
    );
}

#[test]
fn bad_inputs_are_typed_errors() {
    let f = formula();
    let mut scratch = StlScratch::<8, 16>::new();
    let s = Signals::new(&SIG, N).unwrap();
    let mut grad = [0.0; 2 * N];
    // NaN anywhere a predicate reads.
    let mut nan = SIG;
    nan[N + 4] = f32::NAN;
    let sn = Signals::new(&nan, N).unwrap();
    for mode in [Mode::Exact, Mode::Smooth { beta: 1.0 }] {
        assert_eq!(
            f.robustness(sn, mode, &mut scratch.workspace()),
            Err(StlError::NanSignal)
        );
        assert_eq!(
            f.gradient(sn, mode, &mut scratch.workspace(), &mut grad),
            Err(StlError::NanSignal)
        );
    }
    // Bad temperatures.
    for beta in [0.0, -1.0, f32::NAN, f32::INFINITY, 1e-40] {
        let m = Mode::Smooth { beta };
        assert_eq!(
            f.robustness(s, m, &mut scratch.workspace()),
            Err(StlError::BadTemperature)
        );
    }
    // A missing signal: the formula reads signal 1 of a one-signal matrix.
    let one = Signals::new(&SIG[..N], N).unwrap();
    assert_eq!(
        f.robustness(one, Mode::Exact, &mut scratch.workspace()),
        Err(StlError::SignalOutOfRange)
    );
    // Buffer lengths.
    assert_eq!(Signals::new(&SIG, 5).err(), Some(StlError::LengthMismatch));
    assert_eq!(Signals::new(&SIG, 0).err(), Some(StlError::LengthMismatch));
    let mut out = [0.0; N + 1];
    assert_eq!(
        f.trace(s, Mode::Exact, &mut scratch.workspace(), &mut out),
        Err(StlError::LengthMismatch)
    );
    let mut g = [0.0; 2 * N - 1];
    assert_eq!(
        f.gradient(s, Mode::Exact, &mut scratch.workspace(), &mut g),
        Err(StlError::LengthMismatch)
    );
    // An explain buffer shorter than the chain.
    let mut steps = [Step { node: 0, t: 0 }; 1];
    assert_eq!(
        f.explain(s, &mut scratch.workspace(), &mut steps),
        Err(StlError::OutputTooSmall)
    );
    // An empty formula.
    let e = Formula::<4>::new();
    assert_eq!(
        e.robustness(s, Mode::Exact, &mut scratch.workspace()),
        Err(StlError::Formula(FormulaError::Empty))
    );
    // A disconnected formula.
    let mut d = Formula::<4>::new();
    d.pred(0, Cmp::Gt, 0.0).unwrap();
    d.pred(1, Cmp::Gt, 0.0).unwrap();
    assert_eq!(
        d.robustness(s, Mode::Exact, &mut scratch.workspace()),
        Err(StlError::Formula(FormulaError::Disconnected))
    );
    // Huge intervals do not overflow.
    let mut h = Formula::<4>::new();
    let p = h.pred(0, Cmp::Gt, 0.0).unwrap();
    let q = h.pred(1, Cmp::Gt, 0.0).unwrap();
    h.until(Interval::bounded(u32::MAX - 1, u32::MAX).unwrap(), p, q)
        .unwrap();
    assert_eq!(
        h.robustness(s, Mode::Exact, &mut scratch.workspace()),
        Ok(f32::NEG_INFINITY)
    );
    let mut h = Formula::<4>::new();
    let p = h.pred(0, Cmp::Gt, 0.0).unwrap();
    h.always(Interval::bounded(0, u32::MAX).unwrap(), p)
        .unwrap();
    assert_eq!(
        h.robustness(s, Mode::Exact, &mut scratch.workspace()),
        Ok(-1.0)
    );
    // Errors display one line.
    assert_eq!(StlError::NanSignal.to_string(), "a signal sample is NaN");
}
