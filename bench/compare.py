#!/usr/bin/env python3
"""Side-by-side table of tfstl (criterion medians) and the PyTorch eager reference.

Reads target/criterion/<group>/<id>/new/estimates.json for the groups of
runtime/benches/controller.rs, the JSON written by bench/torch_reference.py, and the
"tfstl-check" lines of the bench log; prints a Markdown table with the speed-up of tfstl over
torch eager, the ratio of M = 4 to M = 1, the goals, and the cross-check of E[rho] and |grad|
between the two.
Standard library only.
"""

import argparse
import json
import os
import re
import sys

NHS = (32, 128)
MS = (1, 4, 16)
# (row label, criterion group, torch key, per-M?)
ROWS = [
    ("rollout + robustness", "rollout_rho", "rollout_rho", True),
    ("rollout + backward (recompute tape)", "rollout_grad_recompute", "rollout_grad", True),
    ("rollout + backward (full tape)", "rollout_grad_full", "rollout_grad", True),
    ("rollout + backward, a tape and a gate tape per sample", "rollout_grad_tapes", "rollout_grad", True),
    ("TF*-3 step, worst case (3 steps)", "tfstar3_step", "tfstar3_step", True),
    ("TF*-3 step, worst case, a tape per sample", "tfstar3_step_tapes", "tfstar3_step", True),
    ("TF step", "tf_step", "tf_step", False),
]
# Goals at NH = 128. Times: (criterion group, id) -> largest median in seconds; the TF*-3
# step's is for the step as the host runs it (a tape and a gate tape per sample, the buffers the
# host tools use).
GOALS = {
    ("rollout_rho", "nh128_m1"): 0.3e-3,
    ("tfstar3_step_tapes", "nh128_m4"): 2e-3,
}
# Speed-ups over torch eager in the same run: (group, id) -> least speed-up; every other row
# must reach ROW_SPEEDUP.
SPEEDUP_GOALS = {
    ("tfstar3_step_tapes", "nh128_m4"): 50.0,
    ("rollout_rho", "nh128_m16"): 20.0,
}
ROW_SPEEDUP = 10.0
# On every row, M = 4 may cost at most this many times M = 1.
M4_OVER_M1 = 5.0


def fmt_time(s):
    if s is None:
        return "—"
    if s < 1e-3:
        return f"{s * 1e6:.1f} µs"
    if s < 1.0:
        return f"{s * 1e3:.2f} ms"
    return f"{s:.2f} s"


def criterion_median(root, group, bench_id, since):
    path = os.path.join(root, group, bench_id, "new", "estimates.json")
    if not os.path.exists(path):
        return None
    if since is not None and os.path.getmtime(path) < since:
        sys.exit(f"error: {path} is older than this run (did the bench run?)")
    with open(path) as f:
        return json.load(f)["median"]["point_estimate"] * 1e-9


def parse_checks(log):
    checks = {}
    pat = re.compile(r"tfstl-check nh=(\d+) m=(\d+) (.*)")
    with open(log) as f:
        for line in f:
            m = pat.search(line)
            if m:
                kv = dict(p.split("=") for p in m.group(3).split())
                checks[f"nh{m.group(1)}_m{m.group(2)}"] = {
                    k: v if k.endswith("_bits") else float(v) for k, v in kv.items()
                }
    return checks


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--criterion", default="target/criterion", help="criterion output folder")
    ap.add_argument("--torch", required=True, help="JSON from bench/torch_reference.py")
    ap.add_argument("--log", help="bench output with the tfstl-check lines")
    ap.add_argument("--since", type=float, help="reject criterion estimates older than this epoch time")
    args = ap.parse_args()

    with open(args.torch) as f:
        torch_json = json.load(f)
    tres = torch_json["results"]

    print("| benchmark | NH | M | tfstl | torch eager | speed-up | ÷ M = 1 | goal |")
    print("|---|---:|---:|---:|---:|---:|---:|---|")
    misses = []
    for label, group, tkey, per_m in ROWS:
        for nh in NHS:
            one = criterion_median(args.criterion, group, f"nh{nh}_m1", args.since) if per_m else None
            for m in MS if per_m else (None,):
                bid = f"nh{nh}_m{m}" if per_m else f"nh{nh}"
                ours = criterion_median(args.criterion, group, bid, args.since)
                theirs = tres.get(f"{tkey}/{bid}", {}).get("median_s")
                ratio = theirs / ours if ours and theirs else None
                over = ours / one if ours and one and m != 1 else None
                goal = []
                if (group, bid) in GOALS:
                    lim = GOALS[(group, bid)]
                    ok = ours is not None and ours <= lim
                    goal.append(f"≤ {fmt_time(lim)}: {'met' if ok else 'MISSED'}")
                    if not ok:
                        misses.append(f"{group}/{bid} {fmt_time(ours)} > {fmt_time(lim)}")
                want = SPEEDUP_GOALS.get((group, bid))
                if want is not None:
                    ok = ratio is not None and ratio >= want
                    goal.append(f"≥ {want:.0f}× torch: {'met' if ok else 'MISSED'}")
                    if not ok:
                        misses.append(f"{group}/{bid} speed-up {ratio or 0:.1f}× < {want:.0f}×")
                elif ratio is not None and ratio < ROW_SPEEDUP:
                    goal.append(f"≥ {ROW_SPEEDUP:.0f}× torch: MISSED")
                    misses.append(f"{group}/{bid} speed-up {ratio:.1f}× < {ROW_SPEEDUP:.0f}×")
                if m == 4 and over is not None and over > M4_OVER_M1:
                    goal.append(f"≤ {M4_OVER_M1:.0f}× M = 1: MISSED")
                    misses.append(f"{group}/{bid} {over:.2f}× its M = 1")
                print(
                    f"| {label} | {nh} | {m if m else '—'} | {fmt_time(ours)} | {fmt_time(theirs)} | "
                    f"{f'{ratio:.1f}×' if ratio else '—'} | {f'{over:.2f}' if over else '—'} | "
                    f"{'; '.join(goal)} |"
                )
    meta = torch_json.get("meta", {})
    print()
    print(f"torch {meta.get('torch')} eager, {meta.get('threads')} thread, {meta.get('dtype')}, "
          f"{meta.get('semantics')} STL semantics; tfstl: criterion median, one core, exact semantics.")

    if args.log:
        ours = parse_checks(args.log)
        theirs = torch_json.get("checks", {})
        print()
        print("Same inputs on both sides (weights, x0, LSTM state, disturbances from one SplitMix64 stream):")
        print()
        print("| NH, M | E[ρ] tfstl | E[ρ] torch | rel. diff | ‖∇head‖ tfstl | ‖∇head‖ torch | rel. diff |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        for key in sorted(ours, key=lambda k: tuple(int(x) for x in re.findall(r"\d+", k))):
            a, b = ours[key], theirs.get(key)
            if b is None:
                continue
            rr = abs(a["rho"] - b["rho"]) / max(abs(b["rho"]), 1e-30)
            rg = abs(a["grad_norm"] - b["grad_norm"]) / max(abs(b["grad_norm"]), 1e-30)
            print(f"| {key} | {a['rho']:.6f} | {b['rho']:.6f} | {rr:.1e} | "
                  f"{a['grad_norm']:.6e} | {b['grad_norm']:.6e} | {rg:.1e} |")
    print()
    print(f"Goals: the times and speed-ups marked; every other row ≥ {ROW_SPEEDUP:.0f}× torch; "
          f"every M = 4 row ≤ {M4_OVER_M1:.0f}× its M = 1.")
    if misses:
        print()
        print("Goals missed: " + "; ".join(misses))


if __name__ == "__main__":
    main()
