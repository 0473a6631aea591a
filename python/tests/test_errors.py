"""Bad input gives a clear exception (never a crash, never garbage read as signals)."""

from __future__ import annotations

import numpy as np
import pytest

import tfstl

SPEC = tfstl.Spec("G[0,3] (x < 1) & F (y > 0)")


def ok(n=5, batch=None):
    shape = (n,) if batch is None else (batch, n)
    return {"x": np.zeros(shape, np.float32), "y": np.ones(shape, np.float32)}


@pytest.mark.parametrize("method", ["robustness", "trace", "robustness_and_grad", "explain"])
def test_shapes(method):
    f = getattr(SPEC, method)
    with pytest.raises(ValueError, match=r"signals: missing `y` \(the spec reads x, y\)"):
        f({"x": np.zeros(4, np.float32)})
    with pytest.raises(ValueError, match=r"`x` has shape \[4\] but `y` has shape \[5\]"):
        f({"x": np.zeros(4, np.float32), "y": np.zeros(5, np.float32)})
    with pytest.raises(ValueError, match=r"signal `x`: shape \[2, 2, 2\], expected \(N,\) or \(B, N\)"):
        f({"x": np.zeros((2, 2, 2), np.float32), "y": np.zeros((2, 2, 2), np.float32)})
    with pytest.raises(ValueError, match=r"signal `x`: shape \[\], expected"):
        f({"x": np.float32(1.0), "y": np.float32(1.0)})
    with pytest.raises(ValueError, match=r"signal `x`: no samples"):
        f({"x": np.zeros(0, np.float32), "y": np.zeros(0, np.float32)})
    with pytest.raises(TypeError, match=r"signals: expected a dict"):
        f(3)


@pytest.mark.parametrize("dtype", [np.int64, np.int32, np.float16, np.complex64, np.bool_, object, np.uint8])
def test_wrong_dtypes(dtype):
    with pytest.raises(TypeError, match=r"signal `x`: dtype .*, expected float32 or float64"):
        SPEC.robustness({"x": np.zeros(4, dtype=dtype), "y": np.zeros(4, np.float32)})
    with pytest.raises(TypeError, match=r"signal `x`: dtype"):
        SPEC.robustness({"x": [1, 2, 3], "y": np.zeros(3, np.float32)})  # ints stay ints
    with pytest.raises(TypeError):
        SPEC.robustness({"x": "not numbers", "y": np.zeros(3, np.float32)})


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite(bad):
    s = ok(6)
    s["y"][3] = bad
    with pytest.raises(ValueError, match=r"signal `y`: expected finite samples, found .* at t=3"):
        SPEC.robustness(s)
    b = ok(6, batch=3)
    b["x"][2, 4] = bad
    with pytest.raises(ValueError, match=r"signal `x`: expected finite samples, found .* at \[2, 4\]"):
        SPEC.robustness_and_grad(b, smooth=2.0)
    # float64 values beyond float32's range are not finite once rounded
    with pytest.raises(ValueError, match=r"signal `x`"):
        SPEC.robustness({"x": np.array([1e300, 0.0]), "y": np.zeros(2)})


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_samples_past_the_horizon_are_not_read_by_exact_robustness(bad):
    spec = tfstl.Spec("G[0,3] (x < 1)")
    x = np.zeros(10, np.float32)
    want = spec.robustness({"x": x})
    x[4] = bad  # past the horizon (3): exact rho(0) does not read it
    assert spec.robustness({"x": x}) == want
    x[3] = bad
    with pytest.raises(ValueError, match=r"signal `x`: expected finite samples, found .* at t=3"):
        spec.robustness({"x": x})
    x[3] = 0.0
    for call in (spec.trace, spec.robustness_and_grad, lambda s: spec.robustness(s, smooth=2.0)):
        with pytest.raises(ValueError, match=r"signal `x`: expected finite samples, found .* at t=4"):
            call({"x": x})


@pytest.mark.parametrize("beta", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_temperature(beta):
    with pytest.raises(ValueError, match=r"smooth: expected a finite number > 0"):
        SPEC.robustness(ok(), smooth=beta)


def test_explain_takes_one_trace():
    with pytest.raises(ValueError, match="not a batch"):
        SPEC.explain(ok(batch=2))


def test_bad_spec_types():
    with pytest.raises(TypeError):
        tfstl.Spec(3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^spec:1:1: "):
        tfstl.Spec("")


def test_signal_arrays_are_not_modified_and_readonly_arrays_work():
    s = ok(8)
    s["x"][:] = np.linspace(-1, 2, 8, dtype=np.float32)
    before = {k: v.copy() for k, v in s.items()}
    for v in s.values():
        v.setflags(write=False)
    SPEC.robustness_and_grad(s, smooth=1.0)
    for k in s:
        np.testing.assert_array_equal(s[k], before[k])


def test_empty_batch():
    s = ok(5, batch=0)
    assert SPEC.robustness(s).shape == (0,)
    rho, g = SPEC.robustness_and_grad(s)
    assert rho.shape == (0,) and g["x"].shape == (0, 5)
