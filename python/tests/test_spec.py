"""Spec against the CLI: parsing, printing, and robustness / trace / gradient / explanation
bit for bit against `tfstl spec eval --json` on random formulas, one trace and batches."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

import tfstl
from conftest import cli_float, write_csv

NAMES = ["x", "y", "z"]
COVERAGE = (
    "cov = d_cov < 0 & V < 2; goal = d_goal < 0 & V < 0.5; obs = d_obs < 0\n"
    "((F G[0,8] cov) U (F G goal)) & G !obs"
)


def random_signals(rng: np.random.Generator, names, n: int, batch=None) -> dict:
    shape = (n,) if batch is None else (batch, n)
    return {s: rng.uniform(-1.5, 1.5, size=shape).astype(np.float32) for s in names}


def test_check_matches_cli(cli):
    for text in [COVERAGE, "G[0,5] (x < 1) & F (y > 0.5)", "a = z < 3; F[2,4] x >= -1e-3"]:
        spec = tfstl.Spec(text)
        out = dict(
            line.split(": ", 1) for line in cli.run(["spec", "check", "--spec", text]).stdout.splitlines()
        )
        assert str(spec) == out["formula"]
        assert spec.nodes == int(out["nodes"])
        assert spec.depth == int(out["depth"])
        assert spec.horizon == (None if out["horizon"] == "inf" else int(out["horizon"]))
        assert ", ".join(spec.signals) == out["signals"]
    assert tfstl.Spec(COVERAGE).signals == ["d_cov", "V", "d_goal", "d_obs"]


@pytest.mark.parametrize(
    "text",
    ["G[0,5] (x < 1) & F (y > 0.5 ", "x <", "F[3,1] x > 0", "G[0,5] (x < 1) && y > 0", "", "x < nan", "a = x < 1; a U"],
)
def test_bad_spec_message_is_the_cli_line(cli, text):
    r = cli.run(["spec", "check", "--spec", text], ok=False)
    assert r.returncode == 2
    line = r.stderr.strip()
    assert line.startswith("error: ") and "\n" not in line
    with pytest.raises(ValueError) as e:
        tfstl.Spec(text)
    assert str(e.value) == line[len("error: "):]


def test_str_repr_pickle():
    spec = tfstl.Spec(COVERAGE)
    again = tfstl.Spec(str(spec))
    assert str(again) == str(spec)
    assert repr(spec) == f'Spec("{spec}")'
    p = pickle.loads(pickle.dumps(spec))
    assert str(p) == str(spec) and p.source == COVERAGE


def compare_with_cli(cli, tmp_path, text, sig, smooth):
    """Robustness, trace and gradient from the Spec equal the CLI's JSON, bit for bit."""
    spec = tfstl.Spec(text)
    csv = tmp_path / "s.csv"
    write_csv(csv, sig)
    args = ["spec", "eval", "--spec", text, "--signals", str(csv), "--json"]
    if smooth is not None:
        args += ["--smooth", repr(smooth)]
    want = cli.json(args)
    rho = spec.robustness(sig, smooth=smooth)
    assert isinstance(rho, float)
    np.testing.assert_array_equal(np.float32(rho), np.float32(cli_float(want["rho"])))
    trace = spec.trace(sig, smooth=smooth)
    assert trace.dtype == np.float32 and trace.shape == sig[spec.signals[0]].shape
    np.testing.assert_array_equal(trace, np.array([cli_float(v) for v in want["trace"]], np.float32))
    rho2, grad = spec.robustness_and_grad(sig, smooth=smooth)
    assert np.float32(rho2) == np.float32(rho) or (math.isinf(rho) and rho == rho2)
    assert list(grad) == spec.signals
    for name in spec.signals:
        np.testing.assert_array_equal(grad[name], np.array(want["grad"][name], np.float32))
    return spec


@pytest.mark.parametrize("smooth", [None, 4.0])
def test_random_formulas_match_cli(cli, tmp_path, formulas, smooth):
    gen = formulas(seed=7 if smooth is None else 8, names=NAMES)
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(25):
        text = gen.formula(depth=4)
        n = int(rng.integers(1, 40))
        sig = random_signals(rng, NAMES, n)
        compare_with_cli(cli, tmp_path, text, sig, smooth)
        checked += 1
    assert checked == 25


def test_coverage_formula_matches_cli(cli, tmp_path):
    rng = np.random.default_rng(5)
    sig = {k: rng.uniform(-1, 3, 56).astype(np.float32) for k in ["d_cov", "V", "d_goal", "d_obs"]}
    for smooth in (None, 10.0):
        compare_with_cli(cli, tmp_path, COVERAGE, sig, smooth)


@pytest.mark.parametrize("smooth", [None, 3.0])
def test_batch_equals_one_by_one(formulas, smooth):
    gen = formulas(seed=11, names=NAMES)
    rng = np.random.default_rng(2)
    for _ in range(10):
        spec = tfstl.Spec(gen.formula(depth=4))
        batch = random_signals(rng, spec.signals, n=17, batch=5)
        rho = spec.robustness(batch, smooth=smooth)
        trace = spec.trace(batch, smooth=smooth)
        rho_g, grad = spec.robustness_and_grad(batch, smooth=smooth)
        assert rho.shape == (5,) and rho.dtype == np.float32
        assert trace.shape == (5, 17)
        np.testing.assert_array_equal(rho, rho_g)
        for b in range(5):
            one = {k: v[b] for k, v in batch.items()}
            assert np.float32(spec.robustness(one, smooth=smooth)) == rho[b] or (
                np.isinf(rho[b]) and spec.robustness(one, smooth=smooth) == rho[b]
            )
            np.testing.assert_array_equal(spec.trace(one, smooth=smooth), trace[b])
            _, g1 = spec.robustness_and_grad(one, smooth=smooth)
            for k in spec.signals:
                np.testing.assert_array_equal(g1[k], grad[k][b])
        assert trace[:, 0].tolist() == rho.tolist()


def test_float64_and_strided_inputs_are_read_correctly():
    spec = tfstl.Spec("F[0,3] (x > 0.1) U[1,5] (y < 0.2)")
    rng = np.random.default_rng(3)
    base = rng.uniform(-1, 1, size=(4, 2, 30))
    want = spec.trace({"x": base[:, 0].astype(np.float32), "y": base[:, 1].astype(np.float32)})
    # float64 (rounded to float32), non-contiguous views, and a Fortran-ordered batch
    got = spec.trace({"x": base[:, 0], "y": base[:, 1]})
    np.testing.assert_array_equal(got, want)
    x32 = np.asfortranarray(base[:, 0].astype(np.float32))
    got = spec.trace({"x": x32, "y": base[:, 1].astype(np.float32)[:, ::-1][:, ::-1]})
    np.testing.assert_array_equal(got, want)
    every_other = rng.uniform(-1, 1, size=60).astype(np.float32)
    a = spec.trace({"x": every_other[::2], "y": every_other[1::2]})
    b = spec.trace({"x": every_other[::2].copy(), "y": every_other[1::2].copy()})
    np.testing.assert_array_equal(a, b)
    # lists are converted with numpy.asarray
    assert spec.robustness({"x": [0.5, 0.0, 0.3], "y": [1.0, 0.0, -1.0]}) == spec.robustness(
        {"x": np.array([0.5, 0.0, 0.3]), "y": np.array([1.0, 0.0, -1.0])}
    )


def test_extra_signals_are_ignored_and_unused_definitions_are_not_needed():
    spec = tfstl.Spec("unused = w < 0; G (x > -1)")
    assert spec.signals == ["x"]
    assert spec.robustness({"x": np.zeros(3, np.float32), "other": np.ones(7)}) == 1.0


def test_explain_matches_cli(cli, tmp_path, formulas):
    gen = formulas(seed=3, names=NAMES)
    rng = np.random.default_rng(4)
    for _ in range(10):
        text = gen.formula(depth=3)
        sig = random_signals(rng, NAMES, int(rng.integers(1, 25)))
        csv = tmp_path / "e.csv"
        write_csv(csv, sig)
        want = cli.json(["spec", "eval", "--spec", text, "--signals", str(csv), "--json", "--explain"])["explain"]
        got = tfstl.Spec(text).explain(sig)
        assert got["rho"] == want["rho"]
        assert got["steps"] == want["steps"]
        assert got["decided_by"] == want["decided_by"]
        text_out = cli.run(["spec", "eval", "--spec", text, "--signals", str(csv), "--explain"]).stdout
        assert text_out.splitlines()[1:] == got["lines"]
