#!/usr/bin/env python3
"""PyTorch eager reference for tfstl's controller benchmarks (runtime/benches/controller.rs).

The same computations, written the way a user of the paper's code runs them: torch.nn.LSTM
called once per step, a Linear + tanh head scaled into the control box, the kinematic bicycle
of the coverage task in torch ops, and stlcg-style robustness (full traces of every sub-formula with
torch min/max/cummax/unfold; optionally log-sum-exp) of the paper's coverage spec

    ((F G[0,8] cov) U (F G goal)) & G !obs,
    cov = d_cov < 0 & V < 2,  goal = d_goal < 0 & V < 0.5,  obs = d_obs < 0,

for x_cov = 5. CPU, one thread, float32; the M disturbance samples are one batch (the
favourable choice for torch; tfstl's estimates run two or four samples in lock step on a tape
each, and so do its gradients with a gate tape per sample too; with one tape they run one
sample after another).

Timed (median over many repetitions of time.perf_counter):
  rollout_rho    M rollouts from t = 0 + robustness, E[rho] under torch.no_grad();
  rollout_grad   the same with autograd, then backward to the head (LSTM weights frozen);
  tfstar3_step   Controller::step at t = 0 with TF*-3, the work of tfstl's Algorithm 2: one
                 LSTM update, disturbance sampling, E[rho] (no_grad), then 3 x (M rollouts +
                 backward + Adam step + E[rho] (no_grad)), the revert copy, and the control;
  tf_step        one LSTM update + head.

Weights, initial LSTM state and the disturbances of rollout_rho/rollout_grad are drawn from
the same SplitMix64 stream as the Rust bench, so E[rho] and |grad| must agree with the
"tfstl-check" lines the bench prints (bench/compare.py shows both).
"""

import argparse
import json
import math
import platform
import statistics
import sys
import time

import numpy as np
import torch

NX, NU, T = 4, 2, 55
N = T + 1
MCAP = 16
X0 = [4.0, -3.0, 1.2, 1.0]
MEAN = [5.0, 4.0, 1.57, 1.5]
STD = [3.0, 6.0, 0.8, 1.5]
SEED = 0x7F571000

# Kinematic bicycle (the paper's coverage task).
L_R, L_F, DT, V_MIN, V_MAX = 0.7, 0.5, 0.5, 0.0, 5.0
U_LO, U_HI = [-3.0, -0.344], [3.0, 0.344]
W_STD = [0.05, 0.02]

# Environment for x_cov = 5: (centre, radius).
COV = ((5.0, 3.5), 2.0)
OBS = ((5.0, 9.0), 1.5)
GOAL = ((5.0, 13.0), 1.0)

# The spec as a tree: ("lt", signal, c), ("not", a), ("and", a, b), ("F"|"G", window, a),
# ("U", a, b); window None = to the end of the signal, or an int b for [0, b].
COVP = ("and", ("lt", "d_cov", 0.0), ("lt", "V", 2.0))
GOALP = ("and", ("lt", "d_goal", 0.0), ("lt", "V", 0.5))
SPEC = (
    "and",
    ("U", ("F", None, ("G", 8, COVP)), ("F", None, ("G", None, GOALP))),
    ("G", None, ("not", ("lt", "d_obs", 0.0))),
)

MASK64 = (1 << 64) - 1


class SplitMix:
    """SplitMix64, identical to the Rust bench's stream."""

    def __init__(self, seed):
        self.s = seed & MASK64

    def next(self):
        self.s = (self.s + 0x9E3779B97F4A7C15) & MASK64
        z = self.s
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
        return z ^ (z >> 31)

    def sym(self, n, scale):
        """n values scale * u, u on the 24-bit grid of [-1, 1), computed in f32."""
        top = np.array([self.next() >> 40 for _ in range(n)], dtype=np.float32)
        u = top / np.float32(1 << 23) - np.float32(1.0)
        return (np.float32(scale) * u).astype(np.float32)

    def unit(self):
        return (self.next() >> 11) / float(1 << 53)


def setup(nh):
    """Weights (torch layouts), (h0, c0), and w[MCAP, T, NU], drawn as the Rust bench does."""
    r = SplitMix(SEED + nh)
    scale = np.float32(1.0) / np.sqrt(np.float32(nh))
    w_ih = r.sym(NX * 4 * nh, scale).reshape(NX, 4 * nh).T
    w_hh = r.sym(nh * 4 * nh, scale).reshape(nh, 4 * nh).T
    b_ih = r.sym(4 * nh, scale)
    b_hh = r.sym(4 * nh, scale)
    head_w = r.sym(nh * NU, scale).reshape(nh, NU).T
    head_b = r.sym(NU, scale)
    h0 = r.sym(nh, 0.5)
    c0 = r.sym(nh, 0.5)
    z = []
    while len(z) < MCAP * T * NU:
        u1, u2 = 1.0 - r.unit(), r.unit()
        rad = math.sqrt(-2.0 * math.log(u1))
        th = 2.0 * math.pi * u2
        z += [rad * math.cos(th), rad * math.sin(th)]
    z = np.array(z, dtype=np.float32).reshape(MCAP, T, NU)
    w = (np.array(W_STD, dtype=np.float32) * z).astype(np.float32)
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a))
    return {
        "w_ih": t(w_ih), "w_hh": t(w_hh), "b_ih": t(b_ih), "b_hh": t(b_hh),
        "head_w": t(head_w), "head_b": t(head_b), "h0": t(h0), "c0": t(c0), "w": t(w),
    }


class Policy(torch.nn.Module):
    """LSTM over the standardised state, Linear + tanh head scaled into the control box."""

    def __init__(self, nh, p):
        super().__init__()
        self.lstm = torch.nn.LSTM(NX, nh)
        self.head = torch.nn.Linear(nh, NU)
        with torch.no_grad():
            self.lstm.weight_ih_l0.copy_(p["w_ih"])
            self.lstm.weight_hh_l0.copy_(p["w_hh"])
            self.lstm.bias_ih_l0.copy_(p["b_ih"])
            self.lstm.bias_hh_l0.copy_(p["b_hh"])
            self.head.weight.copy_(p["head_w"])
            self.head.bias.copy_(p["head_b"])
        # Adaptation only trains the head.
        for q in self.lstm.parameters():
            q.requires_grad_(False)
        self.register_buffer("mean", torch.tensor(MEAN))
        self.register_buffer("std", torch.tensor(STD))
        lo, hi = torch.tensor(U_LO), torch.tensor(U_HI)
        self.register_buffer("lo", lo)
        self.register_buffer("hi", hi)
        self.register_buffer("u_mid", 0.5 * (lo + hi))
        self.register_buffer("u_half", 0.5 * (hi - lo))

    def lstm_step(self, x, hc):
        _, hc = self.lstm(((x - self.mean) / self.std).unsqueeze(0), hc)
        return hc

    def control(self, h):
        return self.u_mid + self.u_half * torch.tanh(self.head(h))


def bicycle(x, u):
    """One exact step of the kinematic bicycle with a, delta held constant."""
    px, py, psi, v = x.unbind(-1)
    a, delta = u.unbind(-1)
    v0 = v.clamp(V_MIN, V_MAX)
    v_end = v0 + a * DT
    above, below = v_end > V_MAX, v_end < V_MIN
    a_sat = torch.where(above | below, a, torch.ones_like(a))  # no 0/0 in the unused branch
    tau_hi = (V_MAX - v0) / a_sat
    tau_lo = (V_MIN - v0) / a_sat
    s = torch.where(
        above,
        V_MAX * DT - 0.5 * (V_MAX - v0) * tau_hi,
        torch.where(below, V_MIN * DT - 0.5 * (V_MIN - v0) * tau_lo, v0 * DT + 0.5 * a * DT * DT),
    )
    beta = torch.atan(L_R / (L_R + L_F) * torch.tan(delta))
    dpsi = s * torch.sin(beta) / L_R
    half = 0.5 * dpsi
    chord = s * torch.sinc(half / math.pi)  # torch.sinc(z) = sin(pi z) / (pi z)
    th = psi + beta + half
    return torch.stack(
        [px + chord * torch.cos(th), py + chord * torch.sin(th), psi + dpsi, v_end.clamp(V_MIN, V_MAX)],
        -1,
    )


def rollout(pol, x, hc, w):
    """M closed-loop rollouts (batch) from state x with cached LSTM state hc; returns the
    trajectories [M, N, NX] including x."""
    m = w.shape[0]
    x = x.expand(m, NX)
    h, c = (s.expand(1, m, -1).contiguous() for s in hc)
    xs = [x]
    for k in range(T):
        if k > 0:
            h, c = pol.lstm_step(x, (h, c))
        u = pol.control(h[0])
        ua = torch.maximum(torch.minimum(u + w[:, k], pol.hi), pol.lo)
        x = bicycle(x, ua)
        xs.append(x)
    return torch.stack(xs, 1)


def signals(traj):
    p = traj[..., :2]

    def circle(disc):
        (cx, cy), r = disc
        d = p - torch.tensor([cx, cy])
        return torch.sqrt((d * d).sum(-1)) - r

    return {"d_cov": circle(COV), "V": traj[..., 3], "d_goal": circle(GOAL), "d_obs": circle(OBS)}


class Algebra:
    """Exact (beta None) or log-sum-exp max/min over a tensor dimension."""

    def __init__(self, beta):
        self.beta = beta

    def max2(self, a, b):
        if self.beta is None:
            return torch.maximum(a, b)
        return torch.logaddexp(self.beta * a, self.beta * b) / self.beta

    def min2(self, a, b):
        return -self.max2(-a, -b)

    def max(self, x, dim):
        if self.beta is None:
            return x.amax(dim)
        return torch.logsumexp(self.beta * x, dim) / self.beta

    def min(self, x, dim):
        return -self.max(-x, dim)

    def suffix_max(self, x):
        """max over [t, N-1] for every t."""
        f = torch.flip(x, [-1])
        if self.beta is None:
            r = torch.cummax(f, -1).values
        else:
            r = torch.logcumsumexp(self.beta * f, -1) / self.beta
        return torch.flip(r, [-1])

    def prefix_min(self, x, dim):
        if self.beta is None:
            return torch.cummin(x, dim).values
        return -torch.logcumsumexp(-self.beta * x, dim) / self.beta


def trace(node, sig, alg):
    """Robustness trace rho(t), t = 0..N-1, of every sample in the batch ([M, N])."""
    op = node[0]
    if op == "lt":
        return node[2] - sig[node[1]]
    if op == "not":
        return -trace(node[1], sig, alg)
    if op == "and":
        return alg.min2(trace(node[1], sig, alg), trace(node[2], sig, alg))
    if op in ("F", "G"):
        x = trace(node[2], sig, alg)
        sign = 1.0 if op == "F" else -1.0
        x = sign * x
        if node[1] is None:
            r = alg.suffix_max(x)
        else:
            # Window [t, min(t + b, N - 1)]: pad with the neutral element, slide.
            pad = torch.full(x.shape[:-1] + (node[1],), -math.inf)
            r = alg.max(torch.cat([x, pad], -1).unfold(-1, node[1] + 1, 1), -1)
        return sign * r
    if op == "U":
        phi, psi = trace(node[1], sig, alg), trace(node[2], sig, alg)
        n = phi.shape[-1]
        later = torch.ones(n, n, dtype=torch.bool).triu()  # [t, t']: t' >= t
        # run[t, t'] = min of phi over [t, t'] (t' >= t).
        run = alg.prefix_min(torch.where(later, phi.unsqueeze(-2), math.inf), -1)
        cand = torch.where(later, alg.min2(run, psi.unsqueeze(-2)), -math.inf)
        return alg.max(cand, -1)
    raise ValueError(op)


def expected_rho(pol, x, hc, w, alg):
    traj = rollout(pol, x, hc, w)
    return trace(SPEC, signals(traj), alg)[:, 0].mean()


def head_grad_norm(pol):
    return math.sqrt(sum(float((q.grad.double() ** 2).sum()) for q in pol.head.parameters()))


def tfstar_step(pol, x0, init, m, alg, n_gd=3, lr=1e-3):
    """Controller::step at t = 0 with TF*-n (Algorithm 2), as tfstl does it."""
    opt = torch.optim.Adam(pol.head.parameters(), lr=lr)
    with torch.no_grad():
        hc = pol.lstm_step(x0.unsqueeze(0), init)
        w = torch.randn(m, T, NU) * torch.tensor(W_STD)
        rho0 = expected_rho(pol, x0, hc, w, alg).item()
    rho, steps = rho0, 0
    good = [q.detach().clone() for q in pol.head.parameters()]
    while math.isfinite(rho) and rho < 0.0 and steps < n_gd:
        opt.zero_grad(set_to_none=True)
        (-expected_rho(pol, x0, hc, w, alg)).backward()
        opt.step()
        with torch.no_grad():
            nxt = expected_rho(pol, x0, hc, w, alg).item()
            if not math.isfinite(nxt):
                for q, g in zip(pol.head.parameters(), good):
                    q.copy_(g)
                break
            for q, g in zip(pol.head.parameters(), good):
                g.copy_(q)
        rho, steps = nxt, steps + 1
    with torch.no_grad():
        u = pol.control(hc[0][0, 0])
    return u, rho0, rho, steps


def timeit(fn, reset=None, min_time=2.0, min_reps=10, max_reps=5000, warmup=3):
    """Median seconds of fn() over repetitions; reset() runs untimed before each call."""
    for _ in range(warmup):
        if reset:
            reset()
        fn()
    times = []
    start = time.perf_counter()
    while len(times) < max_reps and (len(times) < min_reps or time.perf_counter() - start < min_time):
        if reset:
            reset()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), len(times)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--nh", type=int, nargs="+", default=[32, 128])
    ap.add_argument("--m", type=int, nargs="+", default=[1, 4, 16])
    ap.add_argument("--min-time", type=float, default=2.0, help="seconds of repetitions per item")
    ap.add_argument("--smooth", type=float, metavar="BETA", help="log-sum-exp semantics (default: exact)")
    args = ap.parse_args()

    torch.set_num_threads(1)
    torch.set_num_interop_threads(1)
    torch.manual_seed(0)
    alg = Algebra(args.smooth)
    x0 = torch.tensor(X0)
    results, checks = {}, {}
    for nh in args.nh:
        p = setup(nh)
        pol = Policy(nh, p)
        trained = {k: v.clone() for k, v in pol.head.state_dict().items()}
        init = (p["h0"].view(1, 1, nh), p["c0"].view(1, 1, nh))
        with torch.no_grad():
            cached = pol.lstm_step(x0.unsqueeze(0), init)
        for m in args.m:
            w = p["w"][:m]
            key = f"nh{nh}_m{m}"

            def reset_head():
                pol.head.load_state_dict(trained)

            # Checks against the Rust bench's tfstl-check values (trained head).
            reset_head()
            pol.zero_grad(set_to_none=True)
            rho = expected_rho(pol, x0, cached, w, alg)
            rho.backward()
            norm = head_grad_norm(pol)
            _, rb, ra, steps = tfstar_step(pol, x0, init, m, alg)
            reset_head()
            assert steps == 3, f"TF*-3 must take 3 steps here, took {steps}"
            checks[key] = {
                "rho": rho.item(), "grad_norm": norm,
                "tfstar3_rho_before": rb, "tfstar3_rho_after": ra, "tfstar3_steps": steps,
            }

            def value():
                with torch.no_grad():
                    return expected_rho(pol, x0, cached, w, alg).item()

            def value_and_grad():
                pol.head.zero_grad(set_to_none=True)
                r = expected_rho(pol, x0, cached, w, alg)
                r.backward()
                return r.item()

            for name, fn, reset in [
                ("rollout_rho", value, None),
                ("rollout_grad", value_and_grad, None),
                ("tfstar3_step", lambda: tfstar_step(pol, x0, init, m, alg), reset_head),
            ]:
                med, reps = timeit(fn, reset, min_time=args.min_time)
                results[f"{name}/{key}"] = {"median_s": med, "reps": reps}
                print(f"{name}/{key:<10} {med * 1e3:10.3f} ms  ({reps} reps)", file=sys.stderr)

        def tf_step():
            with torch.no_grad():
                hc = pol.lstm_step(x0.unsqueeze(0), init)
                return pol.control(hc[0][0, 0])

        med, reps = timeit(tf_step, min_time=args.min_time)
        results[f"tf_step/nh{nh}"] = {"median_s": med, "reps": reps}
        print(f"tf_step/nh{nh:<10} {med * 1e3:10.3f} ms  ({reps} reps)", file=sys.stderr)

    print(f"{'benchmark':<26} {'median':>12}")
    for k, v in results.items():
        print(f"{k:<26} {v['median_s'] * 1e3:9.3f} ms")
    for k, v in checks.items():
        print(f"check {k}: E[rho] {v['rho']:.6f}  |grad| {v['grad_norm']:.6e}  "
              f"TF*-3 {v['tfstar3_rho_before']:.4f} -> {v['tfstar3_rho_after']:.4f} ({v['tfstar3_steps']} steps)")
    if args.json:
        meta = {
            "torch": torch.__version__, "numpy": np.__version__, "python": platform.python_version(),
            "threads": torch.get_num_threads(), "dtype": "float32", "device": "cpu",
            "semantics": "exact" if args.smooth is None else f"smooth beta={args.smooth}",
            "machine": platform.processor() or platform.machine(),
        }
        with open(args.json, "w") as f:
            json.dump({"meta": meta, "results": results, "checks": checks}, f, indent=2)


if __name__ == "__main__":
    main()
