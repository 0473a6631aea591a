"""STL robustness as a differentiable PyTorch function, forward and backward by tfstl's engine.

Example (a loss term)::

    import tfstl, tfstl.torch
    spec = tfstl.Spec("G (x < 1) & F[0,20] (y > 0.5)")
    rho = tfstl.torch.robustness(spec, {"x": x, "y": y}, smooth=10.0)  # x, y: (B, N)
    loss = torch.relu(0.1 - rho).mean()
    loss.backward()

Signals are CPU tensors of float32 or float64, all of one shape ``(*batch, N)``; the result has
shape ``batch`` and the signals' dtype. The engine computes in float32 (float64 inputs are
rounded to float32 first), so ``torch.autograd.gradcheck`` on float64 needs tolerances that
fit float32 (e.g. ``eps=1e-3, atol=1e-3, rtol=1e-2``). Exact semantics (``smooth=None``) give
the "first wins" subgradient: ``+-1`` at the one sample that decides rho; smooth semantics
(``smooth=beta``) the analytic gradient of the log-sum-exp robustness.
"""

from __future__ import annotations

from typing import Mapping, Optional, Union

import numpy as np
import torch
from torch.autograd.function import once_differentiable

from ._tfstl import Spec

__all__ = ["robustness"]


class _Robustness(torch.autograd.Function):
    """rho(0) of ``spec`` on the signals, per batch element; backward = the engine's gradient."""

    @staticmethod
    def forward(ctx, spec: Spec, smooth: Optional[float], *signals: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        shape = signals[0].shape
        n = shape[-1]
        batch = shape[:-1]
        dtype = signals[0].dtype
        arrays = {
            name: t.detach().reshape(-1, n).numpy() for name, t in zip(spec.signals, signals)
        }
        if any(ctx.needs_input_grad[2:]):
            rho, grads = spec.robustness_and_grad(arrays, smooth=smooth)
            saved = [torch.from_numpy(grads[name]).reshape(shape).to(dtype) for name in spec.signals]
            ctx.save_for_backward(*saved)
        else:
            rho = spec.robustness(arrays, smooth=smooth)
        out = torch.from_numpy(np.asarray(rho, dtype=np.float32)).to(dtype)
        return out.reshape(batch)

    @staticmethod
    @once_differentiable
    def backward(ctx, grad_out: torch.Tensor):  # type: ignore[override]
        g = grad_out.unsqueeze(-1)
        return (None, None, *[d * g for d in ctx.saved_tensors])


def robustness(
    spec: Union[Spec, str],
    signals: Mapping[str, torch.Tensor],
    smooth: Optional[float] = None,
) -> torch.Tensor:
    """rho(0) of ``spec`` on ``signals`` (name -> tensor ``(*batch, N)``), differentiable.

    Returns a tensor of shape ``batch`` (a 0-d tensor for 1-D signals) with the signals'
    dtype. ``smooth=beta`` selects smooth (log-sum-exp) semantics at temperature ``beta``.

    Raises ``TypeError`` for a non-tensor or a dtype other than float32/float64 (or mixed
    dtypes), ``ValueError`` for a missing signal, mismatched shapes, a tensor not on the CPU, or
    a non-finite sample.
    """
    if isinstance(spec, str):
        spec = Spec(spec)
    if not isinstance(spec, Spec):
        raise TypeError(f"spec: expected a tfstl.Spec or spec text, found {type(spec).__name__}")
    if not isinstance(signals, Mapping):
        raise TypeError(
            f"signals: expected a dict of signal name -> tensor, found {type(signals).__name__}"
        )
    names = spec.signals
    tensors = []
    for name in names:
        if name not in signals:
            raise ValueError(f"signals: missing `{name}` (the spec reads {', '.join(names)})")
        t = signals[name]
        if not isinstance(t, torch.Tensor):
            raise TypeError(f"signal `{name}`: expected a torch.Tensor, found {type(t).__name__}")
        if t.dtype not in (torch.float32, torch.float64):
            raise TypeError(f"signal `{name}`: dtype {t.dtype}, expected torch.float32 or torch.float64")
        if t.device.type != "cpu":
            raise ValueError(f"signal `{name}`: on {t.device}; tfstl computes on the CPU (call .cpu())")
        if t.dim() == 0 or t.shape[-1] == 0:
            raise ValueError(f"signal `{name}`: shape {tuple(t.shape)}, expected (*batch, N) with N >= 1")
        tensors.append(t)
    first = tensors[0]
    for name, t in zip(names, tensors):
        if t.shape != first.shape:
            raise ValueError(
                f"signals: `{names[0]}` has shape {tuple(first.shape)} but `{name}` has shape "
                f"{tuple(t.shape)}; all signals need the same shape"
            )
        if t.dtype != first.dtype:
            raise TypeError(
                f"signals: `{names[0]}` is {first.dtype} but `{name}` is {t.dtype}; use one dtype"
            )
    return _Robustness.apply(spec, smooth, *tensors)
