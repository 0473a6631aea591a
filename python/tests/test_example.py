"""The docs' training example runs and trains: the STL loss makes the policy satisfy the spec."""

from __future__ import annotations

import runpy
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "train_policy.py"


def test_train_policy_example():
    mod = runpy.run_path(str(EXAMPLE), run_name="example")
    r = mod["main"](verbose=False)
    assert r["satisfied_before"] < 0.5
    assert r["satisfied_after"] >= 0.9
    assert r["rho_after"] > r["rho_before"]
