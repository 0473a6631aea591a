"""tfstl.torch.robustness: values equal the numpy API, gradients checked by gradcheck (smooth,
float64) and by finite differences away from ties (exact), any batch shape, errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import tfstl
import tfstl.torch as tt

NAMES = ["x", "y", "z"]


def tensors(rng, names, shape, dtype=torch.float64, grad=True):
    return {
        k: torch.tensor(rng.uniform(-1.5, 1.5, size=shape), dtype=dtype, requires_grad=grad)
        for k in names
    }


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("smooth", [None, 5.0])
def test_values_and_grads_equal_numpy(formulas, dtype, smooth):
    gen = formulas(seed=21, names=NAMES)
    rng = np.random.default_rng(0)
    for _ in range(8):
        spec = tfstl.Spec(gen.formula(depth=4))
        x = tensors(rng, spec.signals, (2, 3, 11), dtype)
        rho = tt.robustness(spec, x, smooth=smooth)
        assert rho.shape == (2, 3) and rho.dtype == dtype
        w = torch.tensor(rng.uniform(-2, 2, size=(2, 3)), dtype=dtype)
        (rho * w).sum().backward()
        flat = {k: v.detach().reshape(6, 11).numpy() for k, v in x.items()}
        want_rho, want_g = spec.robustness_and_grad(flat, smooth=smooth)
        np.testing.assert_array_equal(rho.detach().reshape(6).numpy().astype(np.float32), want_rho)
        for k in spec.signals:
            want = want_g[k].astype(np.float64) * w.reshape(6, 1).numpy()
            # float32 products of subnormal gradients round coarsely: an absolute floor.
            np.testing.assert_allclose(x[k].grad.reshape(6, 11).numpy(), want, rtol=1e-6, atol=1e-30)


def test_one_trace_gives_a_scalar():
    spec = tfstl.Spec("F[0,2] (x > 0.5)")
    x = torch.tensor([0.0, 0.75, 0.25], requires_grad=True)
    rho = tt.robustness(spec, {"x": x})
    assert rho.shape == () and rho.item() == 0.25
    rho.backward()
    assert x.grad.tolist() == [0.0, 1.0, 0.0]


def test_no_grad_path_and_spec_text():
    x = torch.linspace(-1, 1, 20)
    with torch.no_grad():
        r = tt.robustness("G (x < 2)", {"x": x})
    assert r.item() == pytest.approx(1.0)
    assert not r.requires_grad


def test_gradcheck_smooth(formulas):
    gen = formulas(seed=5, names=NAMES, max_window=4)
    rng = np.random.default_rng(1)
    checked = 0
    while checked < 6:
        spec = tfstl.Spec(gen.formula(depth=3))
        x = tensors(rng, spec.signals, (2, 12))
        names = spec.signals

        def f(*ts):
            return tt.robustness(spec, dict(zip(names, ts)), smooth=3.0)

        if not torch.isfinite(f(*(x[k] for k in names))).all():
            continue  # an empty window: rho = +-inf has no finite differences
        # The engine computes in float32: finite differences of float32 results need a
        # larger step and tolerances than float64 ones.
        assert torch.autograd.gradcheck(f, tuple(x[k] for k in names), eps=1e-3, atol=2e-3, rtol=2e-2)
        checked += 1


def test_exact_gradient_matches_finite_differences_away_from_ties(formulas):
    """Central and one-sided differences of exact robustness: where both one-sided
    differences agree (no tie within the step), the gradient equals them."""
    gen = formulas(seed=9, names=NAMES, max_window=4)
    rng = np.random.default_rng(2)
    h = 1e-3
    checked_nonzero = 0
    checked = 0
    for _ in range(12):
        spec = tfstl.Spec(gen.formula(depth=4))
        x = tensors(rng, spec.signals, (12,))
        rho = tt.robustness(spec, x)
        rho.backward()
        base = {k: v.detach().clone() for k, v in x.items()}
        r0 = rho.item()
        for k in spec.signals:
            for t in range(12):
                up = {kk: vv.clone() for kk, vv in base.items()}
                dn = {kk: vv.clone() for kk, vv in base.items()}
                up[k][t] += h
                dn[k][t] -= h
                fu = (tt.robustness(spec, up).item() - r0) / h
                fd = (r0 - tt.robustness(spec, dn).item()) / h
                if abs(fu - fd) > 1e-2:
                    continue  # a tie (or a switch of the deciding sample) within the step
                checked += 1
                g = x[k].grad[t].item()
                assert abs(g - 0.5 * (fu + fd)) < 1e-2, (str(spec), k, t, g, fu, fd)
                checked_nonzero += g != 0.0
    assert checked > 150 and checked_nonzero >= 8


def test_training_step_reduces_loss():
    spec = tfstl.Spec("G (x < 1) & F[0,10] (x > 0.5)")
    x = torch.zeros(4, 20, requires_grad=True)
    opt = torch.optim.Adam([x], lr=0.05)
    losses = []
    for _ in range(60):
        opt.zero_grad()
        loss = torch.relu(0.2 - tt.robustness(spec, {"x": x}, smooth=20.0)).mean()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0]
    assert (spec.robustness({"x": x.detach().numpy()}) > 0).all()


def test_errors():
    spec = tfstl.Spec("x > 0 & y < 1")
    ok = torch.zeros(5)
    with pytest.raises(TypeError, match="dtype torch.int64"):
        tt.robustness(spec, {"x": torch.zeros(5, dtype=torch.int64), "y": ok})
    with pytest.raises(TypeError, match="dtype torch.float16"):
        tt.robustness(spec, {"x": torch.zeros(5, dtype=torch.float16), "y": ok})
    with pytest.raises(TypeError, match="expected a torch.Tensor"):
        tt.robustness(spec, {"x": np.zeros(5, np.float32), "y": ok})
    with pytest.raises(TypeError, match="use one dtype"):
        tt.robustness(spec, {"x": torch.zeros(5, dtype=torch.float64), "y": ok})
    with pytest.raises(ValueError, match="missing `y`"):
        tt.robustness(spec, {"x": ok})
    with pytest.raises(ValueError, match="all signals need the same shape"):
        tt.robustness(spec, {"x": torch.zeros(2, 5), "y": ok})
    with pytest.raises(ValueError, match="on meta"):
        tt.robustness(spec, {"x": torch.zeros(5, device="meta"), "y": torch.zeros(5, device="meta")})
    with pytest.raises(ValueError, match=r"expected \(\*batch, N\)"):
        tt.robustness(spec, {"x": torch.tensor(1.0), "y": torch.tensor(1.0)})
    bad = torch.zeros(5)
    bad[0] = float("nan")
    with pytest.raises(ValueError, match=r"signal `x`: expected finite samples, found nan at \[0, 0\]"):
        tt.robustness(spec, {"x": bad, "y": ok})
    # Exact rho(0) without a gradient reads the first horizon + 1 samples; the gradient all.
    bad = torch.zeros(5)
    bad[2] = float("nan")
    assert tt.robustness(spec, {"x": bad, "y": ok}).item() == spec.robustness({"x": np.zeros(5, np.float32), "y": np.zeros(5, np.float32)})
    with pytest.raises(ValueError, match=r"signal `x`: expected finite samples, found nan at \[0, 2\]"):
        tt.robustness(spec, {"x": bad.requires_grad_(True), "y": ok})
