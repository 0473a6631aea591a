"""Trains a tiny PyTorch policy on an STL loss computed by tfstl.

A double integrator (position p, velocity v, acceleration u = tanh(policy) in [-1, 1],
dt = 0.1, 40 steps) must reach the band 0.8 < p < 1.2 between steps 10 and 30 and stay there
for 5 steps, never exceeding speed 1:

    F[10,30] G[0,5] (p > 0.8 & p < 1.2) & G (v < 1 & v > -1)

The loss is relu(margin - rho) with rho the smooth robustness from `tfstl.torch.robustness`
(forward and backward by the Rust engine); the policy is an MLP of (p, v, t).

    python python/examples/train_policy.py
"""

from __future__ import annotations

import torch

import tfstl
import tfstl.torch

SPEC = tfstl.Spec("F[10,30] G[0,5] (p > 0.8 & p < 1.2) & G (v < 1 & v > -1)")
STEPS, DT = 40, 0.1


def rollout(policy: torch.nn.Module, p0: torch.Tensor):
    """Positions and velocities (B, STEPS + 1) from initial positions p0 (B,), at rest."""
    p, v = p0, torch.zeros_like(p0)
    ps, vs = [p], [v]
    for k in range(STEPS):
        t = torch.full_like(p, k / STEPS)
        u = torch.tanh(policy(torch.stack([p, v, t], dim=-1))).squeeze(-1)
        v = v + DT * u
        p = p + DT * v
        ps.append(p)
        vs.append(v)
    return torch.stack(ps, dim=-1), torch.stack(vs, dim=-1)


def main(iterations: int = 150, batch: int = 32, seed: int = 0, verbose: bool = True) -> dict:
    torch.manual_seed(seed)
    policy = torch.nn.Sequential(
        torch.nn.Linear(3, 32), torch.nn.Tanh(), torch.nn.Linear(32, 1)
    )
    opt = torch.optim.Adam(policy.parameters(), lr=1e-2)
    p0 = torch.empty(batch).uniform_(-0.5, 0.5)

    def exact_rho() -> torch.Tensor:
        with torch.no_grad():
            p, v = rollout(policy, p0)
            return tfstl.torch.robustness(SPEC, {"p": p, "v": v})

    before = exact_rho()
    for i in range(iterations):
        p, v = rollout(policy, p0)
        rho = tfstl.torch.robustness(SPEC, {"p": p, "v": v}, smooth=20.0)
        loss = torch.relu(0.1 - rho).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if verbose and i % 25 == 0:
            print(f"iteration {i:3d}: loss {loss.item():.4f}, mean smooth rho {rho.mean().item():+.4f}")
    after = exact_rho()
    result = {
        "rho_before": before.mean().item(),
        "rho_after": after.mean().item(),
        "satisfied_before": (before > 0).float().mean().item(),
        "satisfied_after": (after > 0).float().mean().item(),
    }
    if verbose:
        print(
            f"exact rho: mean {result['rho_before']:+.3f} -> {result['rho_after']:+.3f}; "
            f"satisfied {result['satisfied_before']:.0%} -> {result['satisfied_after']:.0%}"
        )
    return result


if __name__ == "__main__":
    main()
