"""tfstl from Python against the Python STL peers, side by side in one run.

Rows: ``F[0,w] p``, ``G[0,w] p``, ``p U[0,w] q`` (p = ``x > 0``, q = ``y > 0.2``) for
w in {10, 100, 1000} at N = 100 000 (one trace), and the coverage formula
``((F G[0,8] cov) U (F G goal)) & G !obs`` at N = 56 and N = 5 000 with a batch of 64, and
``F[0,100] p``, ``G[0,100] p`` at N = 5 000 with a batch of 64 (the batch shape stlcgpp reaches at
that length: its unbounded until does not fit in memory there).

Columns (median seconds of one call; each peer on inputs already in its own format, tfstl from
numpy dicts):

- tfstl ``Spec.robustness`` (exact rho(0)), ``Spec.trace`` (exact rho(t) for every t),
  ``Spec.robustness_and_grad`` exact and smooth (beta = 10); next to each the Rust engine alone
  on the same work (``Spec._engine_seconds``: the same calls without the Python layer), which
  is what the "2x the engine's ns per sample + 5 us" goal compares with;
- RTAMT discrete-time offline (full robustness trace, exact, float64);
- mstlo-python (``DelayedQuantitative`` monitor over the whole trace, ``update_batch``);
- SENTIL (``Formula.robustness`` = rho(0), ``robustness_signal`` = the trace,
  ``smooth_value_and_gradient`` = smooth rho(0) and its gradient);
- stlcgpp (PyTorch, one thread: exact ``approx_method="true"`` forward, which computes the
  whole trace, and forward + backward with ``logsumexp`` at the same temperature).

Every peer's values are compared with tfstl's on the samples where both are defined (see
``SEMANTICS`` for the known differences, which are rewritten away before comparing).

    PYTHON bench/python/compare_peers.py [--quick] [--json out.json] [--md out.md]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
import warnings
from typing import Callable, Dict, List, Optional

import numpy as np

import tfstl

warnings.filterwarnings("ignore")
import logging  # noqa: E402

logging.disable(logging.WARNING)  # RTAMT warns about its implicit output variable

BETA = 10.0
# RTAMT's bounded until costs O(N w^2): at w = 1000, N = 100 000 hours of Python; above this
# window it is reported as not run unless asked for.
RTAMT_UNTIL_MAX_W = 100
COVERAGE = (
    "cov = d_cov < 0 & V < 2; goal = d_goal < 0 & V < 0.5; obs = d_obs < 0\n"
    "((F G[0,8] cov) U (F G goal)) & G !obs"
)

SEMANTICS = {
    "rtamt": "RTAMT's until is strict in its left operand (phi on [t, t') rather than [t, t']): "
    "it is compared on `p until[0,w] (p and q)`, which is tfstl's `p U[0,w] q`; it is timed "
    "on its own `p until[0,w] q`.",
    "sentil": "SENTIL's until is strict like RTAMT's (compared on the same rewrite); its "
    "robustness() evaluates rho(0) alone (lazily, only the samples the formula reaches), like "
    "tfstl's Spec.robustness; its smooth semantics is not tfstl's (values not compared).",
    "mstlo": "mstlo is an online monitor over dense time (zero-order hold): it emits rho(t) once "
    "the window of t has passed, so its verdicts stop w samples before the end; it has no "
    "unbounded operators (the coverage formula needs them).",
    "stlcgpp": "stlcgpp builds [N + b + 1, N] masked matrices per temporal operator (and N of "
    "them for an unbounded until): at N = 100 000 that is 10^10 elements per operator; its "
    "until equals tfstl's on random traces (not strict), but a bounded G whose window runs "
    "past the last sample is -10^9 (violated) where tfstl cuts the window at the last sample, "
    "so the coverage formula (F G[0,8] cov inside an unbounded until) differs; its "
    "logsumexp soft min/max is over the padded matrix rows, so its smooth values differ from "
    "tfstl's (compared in exact mode only).",
}


def timeit(f: Callable[[], object], min_time: float, max_reps: int = 1000) -> float:
    """Median seconds of one call of f: at least 3 calls (1 when one call takes > min_time)."""
    t0 = time.perf_counter()
    f()
    first = time.perf_counter() - t0
    if first > min_time:
        return first
    times = []
    start = time.perf_counter()
    while (len(times) < 3 or time.perf_counter() - start < min_time) and len(times) < max_reps:
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def signals(n: int, batch: Optional[int], seed: int) -> Dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    shape = (n,) if batch is None else (batch, n)
    return {k: rng.uniform(-1, 1, size=shape).astype(np.float32) for k in ("x", "y")}


def coverage_signals(n: int, batch: int, seed: int) -> Dict[str, np.ndarray]:
    """Smooth random trajectories of the four signals (float32, (B, N))."""
    rng = np.random.default_rng(seed)
    walk = lambda lo, hi: np.clip(  # noqa: E731
        rng.uniform(lo, hi, (batch, 1)) + np.cumsum(rng.normal(0, 0.3, (batch, n)), axis=1), -5, 8
    ).astype(np.float32)
    return {"d_cov": walk(-2, 3), "V": np.abs(walk(0, 2)), "d_goal": walk(-1, 6), "d_obs": walk(0, 5)}


class Row:
    def __init__(self, name: str, n: int, batch: int):
        self.name, self.n, self.batch = name, n, batch
        self.t: Dict[str, Optional[float]] = {}
        self.notes: List[str] = []
        self.agree: Dict[str, str] = {}


def agreement(a: np.ndarray, b: np.ndarray) -> str:
    """Largest |a - b| relative to max(1, |a|), or 'differs' with the first mismatch."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape:
        return f"shape {a.shape} vs {b.shape}"
    both_inf = np.isinf(a) & np.isinf(b) & (np.sign(a) == np.sign(b))
    d = np.where(both_inf, 0.0, np.abs(a - b) / np.maximum(1.0, np.abs(np.where(both_inf, 0, a))))
    worst = float(np.nanmax(d)) if d.size else 0.0
    return "equal" if worst == 0.0 else f"{worst:.1e}"


# ---------------------------------------------------------------- peers


def rtamt_spec(text: str, names):
    import rtamt

    s = rtamt.StlDiscreteTimeOfflineSpecification()
    for v in names:
        s.declare_var(v, "float")
    s.declare_var("out", "float")
    s.spec = "out = " + text
    s.parse()
    return s


def rtamt_eval(spec, sig: Dict[str, np.ndarray]) -> np.ndarray:
    n = len(next(iter(sig.values())))
    data = {"time": list(range(n))}
    data.update({k: v.astype(np.float64).tolist() for k, v in sig.items()})
    return np.array([v for _, v in spec.evaluate(data)], np.float64)


def mstlo_eval(text: str, sig: Dict[str, np.ndarray]) -> Callable[[], np.ndarray]:
    import mstlo_python as ms

    phi = ms.parse_formula(text)
    n = len(next(iter(sig.values())))
    ts = [float(i) for i in range(n)]
    batch = {k: list(zip(v.astype(np.float64).tolist(), ts)) for k, v in sig.items()}

    def run():
        m = ms.Monitor(phi, semantics="DelayedQuantitative")
        out = m.update_batch(batch)
        return np.array([v for _, v in out.verdicts()], np.float64)

    return run


def sentil_trace(sig: Dict[str, np.ndarray]):
    import sentil

    n = len(next(iter(sig.values())))
    return sentil.Trace(np.arange(n, dtype=np.float64), {k: v.astype(np.float64) for k, v in sig.items()})


def stlcgpp_formula(kind: str, w: Optional[int]):
    from stlcgpp.formula import Always, And, Eventually, GreaterThan, LessThan, Negation, Predicate, Until

    x = Predicate("x", lambda s: s[..., 0])
    y = Predicate("y", lambda s: s[..., 1])
    p, q = GreaterThan(x, 0.0), GreaterThan(y, 0.2)
    iv = None if w is None else [0, w]
    if kind == "F":
        return Eventually(p, interval=iv)
    if kind == "G":
        return Always(p, interval=iv)
    if kind == "U":
        return Until(p, q, interval=iv)
    if kind == "Ustrict":
        return Until(p, And(p, q), interval=iv)
    if kind == "coverage":
        d_cov, v, d_goal, d_obs = (Predicate(n, (lambda i: lambda s: s[..., i])(i)) for i, n in enumerate(["d_cov", "V", "d_goal", "d_obs"]))
        cov = And(LessThan(d_cov, 0.0), LessThan(v, 2.0))
        goal = And(LessThan(d_goal, 0.0), LessThan(v, 0.5))
        obs = LessThan(d_obs, 0.0)
        return And(Until(Eventually(Always(cov, interval=[0, 8])), Eventually(Always(goal))), Always(Negation(obs)))
    raise ValueError(kind)


# ---------------------------------------------------------------- rows


def attempt(row: Row, key: str, f: Callable[[], float]) -> None:
    """Times f into row.t[key]; a peer that refuses the computation gets a note instead."""
    try:
        row.t[key] = f()
    except Exception as e:  # noqa: BLE001 -- the peer's own refusal, reported verbatim
        row.notes.append(f"{key}: no ({type(e).__name__}: {str(e).splitlines()[0]})")


def temporal_row(kind: str, w: int, n: int, min_time: float, peers: set) -> Row:
    text = {"F": f"F[0,{w}] (x > 0)", "G": f"G[0,{w}] (x > 0)", "U": f"(x > 0) U[0,{w}] (y > 0.2)"}[kind]
    row = Row(text, n, 1)
    sig = signals(n, None, seed=w)
    spec = tfstl.Spec(text)
    mine_trace = spec.trace(sig)
    mine_rho = spec.robustness(sig)
    med = statistics.median
    row.t["robustness"] = timeit(lambda: spec.robustness(sig), min_time)
    row.t["robustness.engine"] = med(spec._engine_seconds(sig, repeat=max(3, int(min_time / max(row.t["robustness"], 1e-7)))))
    row.t["trace"] = timeit(lambda: spec.trace(sig), min_time)
    row.t["grad"] = timeit(lambda: spec.robustness_and_grad(sig), min_time)
    row.t["grad.engine"] = med(spec._engine_seconds(sig, grad=True, repeat=max(3, int(min_time / row.t["grad"]))))
    row.t["grad.smooth"] = timeit(lambda: spec.robustness_and_grad(sig, smooth=BETA), min_time)
    row.t["grad.smooth.engine"] = med(spec._engine_seconds(sig, smooth=BETA, grad=True, repeat=max(3, int(min_time / row.t["grad.smooth"]))))
    # Trace engine time = a forward pass over every sample: robustness on a formula whose
    # horizon covers the signal costs the same; use the engine's exact gradient-free run on
    # the full signal through trace's own call.
    if "rtamt" in peers and kind == "U" and w > RTAMT_UNTIL_MAX_W:
        row.notes.append(
            f"rtamt: not run (its bounded until is a nested loop of w^2 / 2 min operations per "
            f"sample: {n * w * w / 2:.0e} at w = {w}, N = {n}; --rtamt-until-max-w {w} runs it)"
        )
    elif "rtamt" in peers:
        op = {"F": f"eventually[0,{w}](x > 0)", "G": f"always[0,{w}](x > 0)", "U": f"(x > 0) until[0,{w}] (y > 0.2)"}[kind]
        rs = rtamt_spec(op, ["x", "y"])
        row.t["rtamt"] = timeit(lambda: rtamt_eval(rs, sig), min_time)
        cmp = rs if kind != "U" else rtamt_spec(f"(x > 0) until[0,{w}] ((x > 0) and (y > 0.2))", ["x", "y"])
        got = rtamt_eval(cmp, sig)
        k = n - w  # samples whose window lies inside the signal
        row.agree["rtamt"] = agreement(got[:k], mine_trace[:k])
    if "mstlo" in peers:
        op = {"F": f"F[0,{w}](x > 0)", "G": f"G[0,{w}](x > 0)", "U": f"(x > 0) U[0,{w}] (y > 0.2)"}[kind]
        run = mstlo_eval(op, sig)
        row.t["mstlo"] = timeit(run, min_time)
        got = run()
        k = min(len(got), n - w)
        row.agree["mstlo"] = agreement(got[:k], mine_trace[:k])
    if "sentil" in peers:
        import sentil

        op = {"F": f"F[0,{w}] (x > 0)", "G": f"G[0,{w}] (x > 0)", "U": f"(x > 0) U[0,{w}] (y > 0.2)"}[kind]
        f = sentil.Formula.parse(op)
        tr = sentil_trace(sig)
        row.t["sentil.rho"] = timeit(lambda: f.robustness(tr), min_time)
        row.t["sentil.trace"] = timeit(lambda: f.robustness_signal(tr), min_time)
        cfg = sentil.SmoothConfig(temperature=BETA)
        attempt(row, "sentil.grad", lambda: timeit(lambda: f.smooth_value_and_gradient(tr, cfg), min_time))
        cmpf = f if kind != "U" else sentil.Formula.parse(f"(x > 0) U[0,{w}] ((x > 0) & (y > 0.2))")
        k = n - w
        row.agree["sentil"] = agreement(cmpf.robustness_signal(tr)[:k], mine_trace[:k])
        row.agree["sentil.rho"] = agreement(np.array([cmpf.robustness(tr)]), np.array([mine_rho]))
    if "stlcgpp" in peers:
        row.notes.append(f"stlcgpp: no (a [N+{w}+1, N] matrix per operator at N = {n})")
    return row


def batch_row(kind: str, w: int, n: int, batch: int, min_time: float, peers: set) -> Row:
    """A bounded operator over a batch: the one shape stlcgpp reaches at N = 5 000 (its masks
    are [N + w + 1, N]); tfstl against stlcgpp forward and forward + backward."""
    text = {"F": f"F[0,{w}] (x > 0)", "G": f"G[0,{w}] (x > 0)"}[kind]
    row = Row(text, n, batch)
    sig = signals(n, batch, seed=n + w)
    spec = tfstl.Spec(text)
    med = statistics.median
    mine = spec.robustness(sig)
    row.t["robustness"] = timeit(lambda: spec.robustness(sig), min_time)
    row.t["robustness.engine"] = med(spec._engine_seconds(sig, repeat=max(3, int(min_time / row.t["robustness"]))))
    row.t["trace"] = timeit(lambda: spec.trace(sig), min_time)
    row.t["grad"] = timeit(lambda: spec.robustness_and_grad(sig), min_time)
    row.t["grad.engine"] = med(spec._engine_seconds(sig, grad=True, repeat=max(3, int(min_time / row.t["grad"]))))
    row.t["grad.smooth"] = timeit(lambda: spec.robustness_and_grad(sig, smooth=BETA), min_time)
    row.t["grad.smooth.engine"] = med(spec._engine_seconds(sig, smooth=BETA, grad=True, repeat=max(3, int(min_time / row.t["grad.smooth"]))))
    if "stlcgpp" in peers:
        import torch

        torch.set_num_threads(1)
        phi = stlcgpp_formula(kind, w)
        xs = torch.tensor(np.stack([sig["x"], sig["y"]], axis=-1), dtype=torch.float32)  # (B, N, 2)

        def fwd():
            return torch.stack([phi(xs[b], approx_method="true")[0] for b in range(batch)])

        def fwd_bwd():
            x = xs.clone().requires_grad_(True)
            r = torch.stack([phi(x[b], approx_method="logsumexp", temperature=BETA)[0] for b in range(batch)])
            r.sum().backward()
            return x.grad

        attempt(row, "stlcgpp.fwd", lambda: timeit(fwd, min_time))
        attempt(row, "stlcgpp.fwdbwd", lambda: timeit(fwd_bwd, min_time))
        if "stlcgpp.fwd" in row.t:
            with torch.no_grad():
                row.agree["stlcgpp"] = agreement(fwd().numpy(), mine)
    return row


def coverage_row(n: int, batch: int, min_time: float, peers: set) -> Row:
    row = Row(f"coverage N={n}", n, batch)
    sig = coverage_signals(n, batch, seed=n)
    spec = tfstl.Spec(COVERAGE)
    med = statistics.median
    mine = spec.robustness(sig)
    mine_trace = spec.trace(sig)
    row.t["robustness"] = timeit(lambda: spec.robustness(sig), min_time)
    row.t["robustness.engine"] = med(spec._engine_seconds(sig, repeat=max(3, int(min_time / row.t["robustness"]))))
    row.t["trace"] = timeit(lambda: spec.trace(sig), min_time)
    row.t["grad"] = timeit(lambda: spec.robustness_and_grad(sig), min_time)
    row.t["grad.engine"] = med(spec._engine_seconds(sig, grad=True, repeat=max(3, int(min_time / row.t["grad"]))))
    row.t["grad.smooth"] = timeit(lambda: spec.robustness_and_grad(sig, smooth=BETA), min_time)
    row.t["grad.smooth.engine"] = med(spec._engine_seconds(sig, smooth=BETA, grad=True, repeat=max(3, int(min_time / row.t["grad.smooth"]))))
    one = [{k: v[b] for k, v in sig.items()} for b in range(batch)]
    names = ["d_cov", "V", "d_goal", "d_obs"]
    if "rtamt" in peers:
        text = "((eventually(always[0,8]((d_cov < 0) and (V < 2)))) until (eventually(always((d_goal < 0) and (V < 0.5))))) and (always(not(d_obs < 0)))"
        strict = text.replace(
            "until (eventually(always((d_goal < 0) and (V < 0.5)))))",
            "until ((eventually(always[0,8]((d_cov < 0) and (V < 2)))) and (eventually(always((d_goal < 0) and (V < 0.5))))))",
        )
        rs, rc = rtamt_spec(text, names), rtamt_spec(strict, names)
        row.t["rtamt"] = timeit(lambda: [rtamt_eval(rs, s) for s in one], min_time)
        got = np.array([rtamt_eval(rc, s)[0] for s in one])
        row.agree["rtamt"] = agreement(got, mine)
    if "mstlo" in peers:
        row.notes.append("mstlo: no (unbounded F, G, U)")
    if "sentil" in peers:
        import sentil

        text = "((F (G[0,8] ((d_cov < 0) & (V < 2)))) U (F (G ((d_goal < 0) & (V < 0.5))))) & (G (!(d_obs < 0)))"
        strict = "((F (G[0,8] ((d_cov < 0) & (V < 2)))) U ((F (G[0,8] ((d_cov < 0) & (V < 2)))) & (F (G ((d_goal < 0) & (V < 0.5)))))) & (G (!(d_obs < 0)))"
        f, fc = sentil.Formula.parse(text), sentil.Formula.parse(strict)
        trs = [sentil_trace(s) for s in one]
        row.t["sentil.rho"] = timeit(lambda: [f.robustness(t) for t in trs], min_time)
        row.t["sentil.trace"] = timeit(lambda: [f.robustness_signal(t) for t in trs], min_time)
        cfg = sentil.SmoothConfig(temperature=BETA)
        attempt(row, "sentil.grad", lambda: timeit(lambda: [f.smooth_value_and_gradient(t, cfg) for t in trs], min_time))
        row.agree["sentil.rho"] = agreement(np.array([fc.robustness(t) for t in trs]), mine)
    if "stlcgpp" in peers:
        if n > 1000:
            row.notes.append(
                f"stlcgpp: no (its unbounded until stacks N = {n} masks of [{2 * n}, {n}]: "
                f"{n * 2 * n * n / 1e9:.0f} G elements)"
            )
        else:
            import torch

            torch.set_num_threads(1)
            phi = stlcgpp_formula("coverage", None)
            xs = torch.tensor(np.stack([sig[k] for k in names], axis=-1), dtype=torch.float32)  # (B, N, 4)

            def fwd(method="true"):
                return torch.stack([phi(xs[b], approx_method=method, temperature=BETA)[0] for b in range(batch)])

            def fwd_bwd():
                x = xs.clone().requires_grad_(True)
                r = torch.stack([phi(x[b], approx_method="logsumexp", temperature=BETA)[0] for b in range(batch)])
                r.sum().backward()
                return x.grad

            row.t["stlcgpp.fwd"] = timeit(lambda: fwd(), min_time)
            row.t["stlcgpp.fwdbwd"] = timeit(fwd_bwd, min_time)
            with torch.no_grad():
                got = fwd().numpy()
            row.agree["stlcgpp"] = agreement(got, mine)
    return row


# ---------------------------------------------------------------- output


def us(t: Optional[float]) -> str:
    if t is None:
        return "—"
    if t >= 1:
        return f"{t:.2f} s"
    if t >= 1e-3:
        return f"{t * 1e3:.2f} ms"
    return f"{t * 1e6:.1f} µs"


def ratio(a: Optional[float], b: Optional[float]) -> str:
    if a is None or b is None:
        return "—"
    return f"{a / b:.0f}×" if a / b >= 10 else f"{a / b:.1f}×"


def table(rows: List[Row]) -> str:
    out = []
    out.append(
        "| formula | N | B | tfstl ρ(0) | engine | tfstl trace | tfstl ∇ exact | engine | tfstl ∇ smooth | engine "
        "| RTAMT (trace) | mstlo (trace) | SENTIL ρ(0) | SENTIL trace | SENTIL ∇ smooth | stlcgpp fwd | stlcgpp fwd+bwd |"
    )
    out.append("|" + "---|" * 17)
    for r in rows:
        t = r.t.get
        out.append(
            f"| `{r.name}` | {r.n} | {r.batch} | {us(t('robustness'))} | {us(t('robustness.engine'))} | {us(t('trace'))} "
            f"| {us(t('grad'))} | {us(t('grad.engine'))} | {us(t('grad.smooth'))} | {us(t('grad.smooth.engine'))} "
            f"| {us(t('rtamt'))} | {us(t('mstlo'))} | {us(t('sentil.rho'))} | {us(t('sentil.trace'))} "
            f"| {us(t('sentil.grad'))} | {us(t('stlcgpp.fwd'))} | {us(t('stlcgpp.fwdbwd'))} |"
        )
    out.append("")
    out.append("Speed-up of tfstl over each peer on the same computation (peer time / tfstl time):")
    out.append("")
    out.append("| formula | N | B | RTAMT / trace | mstlo / trace | SENTIL ρ(0) / ρ(0) | SENTIL trace / trace | SENTIL ∇ / ∇ smooth | stlcgpp fwd / trace | stlcgpp fwd+bwd / ∇ smooth |")
    out.append("|" + "---|" * 10)
    for r in rows:
        t = r.t.get
        out.append(
            f"| `{r.name}` | {r.n} | {r.batch} | {ratio(t('rtamt'), t('trace'))} | {ratio(t('mstlo'), t('trace'))} "
            f"| {ratio(t('sentil.rho'), t('robustness'))} | {ratio(t('sentil.trace'), t('trace'))} "
            f"| {ratio(t('sentil.grad'), t('grad.smooth'))} | {ratio(t('stlcgpp.fwd'), t('trace'))} "
            f"| {ratio(t('stlcgpp.fwdbwd'), t('grad.smooth'))} |"
        )
    out.append("")
    out.append("Python call against the Rust engine alone (goal: call ≤ 2 × engine + 5 µs):")
    out.append("")
    out.append("| formula | N | B | ρ(0): call / engine | ∇ exact | ∇ smooth |")
    out.append("|---|---|---|---|---|---|")
    for r in rows:
        t = r.t.get
        cells = []
        for k in ("robustness", "grad", "grad.smooth"):
            call, eng = t(k), t(k + ".engine")
            ok = call <= 2 * eng + 5e-6
            cells.append(f"{us(call)} / {us(eng)} {'met' if ok else 'MISSED'}")
        out.append(f"| `{r.name}` | {r.n} | {r.batch} | " + " | ".join(cells) + " |")
    out.append("")
    out.append("Agreement with tfstl (largest difference relative to max(1, |ρ|), on the samples both define):")
    out.append("")
    for r in rows:
        parts = [f"{k}: {v}" for k, v in r.agree.items()] + r.notes
        out.append(f"- `{r.name}` (N = {r.n}): " + "; ".join(parts))
    return "\n".join(out)


def cpu_model() -> str:
    """The CPU's model name as the kernel reports it (a VM may hide part of it)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main() -> None:
    global RTAMT_UNTIL_MAX_W
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="short timings (0.2 s per measurement)")
    ap.add_argument("--rtamt-until-max-w", type=int, default=RTAMT_UNTIL_MAX_W,
                    help="largest until window RTAMT runs (its until is O(N w^2))")
    ap.add_argument("--min-time", type=float, default=None, help="seconds per measurement (default 1)")
    ap.add_argument("--peers", default="rtamt,mstlo,sentil,stlcgpp")
    ap.add_argument("--json", help="write the raw timings here")
    ap.add_argument("--md", help="write the tables here")
    a = ap.parse_args()
    min_time = a.min_time or (0.2 if a.quick else 1.0)
    RTAMT_UNTIL_MAX_W = a.rtamt_until_max_w
    peers = set(p for p in a.peers.split(",") if p)
    load0 = os.getloadavg()
    rows: List[Row] = []

    def dump() -> str:
        """The tables and raw timings so far (rewritten after every row)."""
        load1 = os.getloadavg()
        head = (
            f"Taken on {cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"tfstl {tfstl.__version__}; load average {load0[0]:.1f} before, {load1[0]:.1f} "
            f"after (1 min); {min_time} s per measurement."
        )
        text = head + "\n\n" + table(rows) + "\n\nKnown semantic differences:\n\n" + "\n".join(
            f"- {k}: {v}" for k, v in SEMANTICS.items() if k in peers
        )
        if a.md:
            with open(a.md, "w") as f:
                f.write(text + "\n")
        if a.json:
            with open(a.json, "w") as f:
                json.dump(
                    {
                        "cpu": cpu_model(),
                        "load": [load0, load1],
                        "min_time": min_time,
                        "rows": [
                            {"name": r.name, "n": r.n, "batch": r.batch, "seconds": r.t, "agree": r.agree, "notes": r.notes}
                            for r in rows
                        ],
                    },
                    f,
                    indent=1,
                )
        return text

    for kind in ("F", "G", "U"):
        for w in (10, 100, 1000):
            rows.append(temporal_row(kind, w, 100_000, min_time, peers))
            print(f"done {rows[-1].name}", file=sys.stderr)
            dump()
    for n in (56, 5000):
        rows.append(coverage_row(n, 64, min_time, peers))
        print(f"done {rows[-1].name}", file=sys.stderr)
        dump()
    for kind in ("F", "G"):
        rows.append(batch_row(kind, 100, 5000, 64, min_time, peers))
        print(f"done {rows[-1].name} B=64", file=sys.stderr)
        dump()
    print(dump())


if __name__ == "__main__":
    main()
