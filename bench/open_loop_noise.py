#!/usr/bin/env python3
"""How far the plant noise alone carries an open-loop plan in the coverage task.

Executes a straight, centred plan (accelerate, cruise, brake to a stop, then full brake) on the
kinematic bicycle of the paper's coverage task under the disturbance tfstl simulates (a += N(0, 0.05²),
δ += N(0, 0.02²), added before clamping) and reports how often the final position lies within
the goal's 1 m radius of where the noise-free plan ends. An upper bound for open-loop success
of plans shaped like the demonstrations; no plan can do better than its goal phase allows.

    python3 bench/open_loop_noise.py            # numpy only
"""

import numpy as np

LR, LF, DT, K = 0.7, 0.5, 0.5, 55


def run(a_plan, d_plan, rng, n, noise=True, substeps=10):
    x = np.zeros(n)
    y = np.zeros(n)
    psi = np.full(n, np.pi / 2)
    v = np.full(n, 0.3)
    for k in range(K):
        a = a_plan[k] + (rng.normal(0, 0.05, n) if noise else 0.0)
        d = d_plan[k] + (rng.normal(0, 0.02, n) if noise else 0.0)
        a = np.clip(a, -3, 3)
        d = np.clip(d, -0.344, 0.344)
        beta = np.arctan(LR / (LR + LF) * np.tan(d))
        h = DT / substeps
        for _ in range(substeps):
            x += v * np.cos(psi + beta) * h
            y += v * np.sin(psi + beta) * h
            psi += v * np.sin(beta) / LR * h
            v = np.clip(v + a * h, 0, 5)
    return x, y


def main():
    rng = np.random.default_rng(0)
    print("cruise m/s  stop step  path m  std x m  std y m  P(within 1 m)")
    for vmax, stop in [(1.0, 34), (0.7, 50), (1.3, 26)]:
        a = np.zeros(K)
        a[:3] = vmax / 1.5
        a[stop - 4 : stop] = -vmax / 1.5 * 1.2
        a[stop:] = -3
        d = np.zeros(K)
        x0, y0 = run(a, d, rng, 1, noise=False)
        x, y = run(a, d, rng, 4000)
        r = np.hypot(x - x0[0], y - y0[0])
        print(f"{vmax:10.1f}  {stop:9d}  {y0[0]:6.1f}  {x.std():7.2f}  {y.std():7.2f}  {(r < 1).mean():13.3f}")


if __name__ == "__main__":
    main()
