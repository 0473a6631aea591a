"""Shared fixtures: the repository, the `tfstl` CLI binary the tests compare against, and a
random STL formula generator."""

from __future__ import annotations

import json
import os
import random
import shutil
import subprocess
from pathlib import Path
from typing import List, Optional, Sequence

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]


def _find_cli() -> Optional[Path]:
    env = os.environ.get("TFSTL_BIN")
    if env:
        return Path(env)
    roots = []
    if os.environ.get("CARGO_TARGET_DIR"):
        roots.append(Path(os.environ["CARGO_TARGET_DIR"]))
    roots.append(REPO / "target")
    for r in roots:
        p = r / "release" / "tfstl"
        if p.exists():
            return p
    found = shutil.which("tfstl")
    return Path(found) if found else None


@pytest.fixture(scope="session")
def cli() -> "Cli":
    p = _find_cli()
    if p is None or not p.exists():
        pytest.fail(
            "the tfstl CLI is needed to compare against: build it with "
            "`cargo build --release -p tfstl-tools` or set TFSTL_BIN"
        )
    return Cli(p)


class Cli:
    """Runs the `tfstl` binary."""

    def __init__(self, path: Path):
        self.path = path

    def run(self, args: Sequence[str], ok: bool = True) -> subprocess.CompletedProcess:
        r = subprocess.run(
            [str(self.path), *args], capture_output=True, text=True, cwd=REPO, timeout=600
        )
        if ok and r.returncode != 0:
            raise AssertionError(f"tfstl {' '.join(args)} failed ({r.returncode}): {r.stderr}")
        return r

    def json(self, args: Sequence[str]):
        return json.loads(self.run(args).stdout)


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


def write_csv(path: Path, signals: dict) -> None:
    """A CSV the CLI reads back to the same float32 bits (shortest round-trip decimals)."""
    names = list(signals)
    cols = [np.asarray(signals[n], dtype=np.float32) for n in names]
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        for row in zip(*cols):
            f.write(",".join(repr(float(v)) for v in row) + "\n")


def cli_float(v) -> float:
    """A number of the CLI's JSON (infinities are the strings "inf" / "-inf")."""
    if isinstance(v, str):
        return {"inf": np.inf, "-inf": -np.inf, "nan": np.nan}[v]
    return float(v)


class Formulas:
    """Random formulas over named signals, as spec text with every operand parenthesised."""

    def __init__(self, seed: int, names: List[str], max_window: int = 6):
        self.rng = random.Random(seed)
        self.names = names
        self.max_window = max_window

    def interval(self) -> str:
        r = self.rng.random()
        a = self.rng.randint(0, self.max_window)
        if r < 0.15:
            return ""
        if r < 0.3:
            return f"[{a},inf]"
        return f"[{a},{a + self.rng.randint(0, self.max_window)}]"

    def pred(self) -> str:
        s = self.rng.choice(self.names)
        op = self.rng.choice(["<", "<=", ">", ">="])
        c = round(self.rng.uniform(-1, 1), 2)
        return f"{s} {op} {c}"

    def formula(self, depth: int) -> str:
        if depth == 0 or self.rng.random() < 0.2:
            return self.pred()
        k = self.rng.choice(["!", "&", "|", "->", "F", "G", "U", "U", "F", "G"])
        a = self.formula(depth - 1)
        if k == "!":
            return f"!({a})"
        if k in ("F", "G"):
            return f"{k}{self.interval()} ({a})"
        b = self.formula(depth - 1)
        if k == "U":
            return f"({a}) U{self.interval()} ({b})"
        return f"({a}) {k} ({b})"


@pytest.fixture
def formulas():
    return Formulas
