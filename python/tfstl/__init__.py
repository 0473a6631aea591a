"""tfstl from Python: exact STL robustness with gradients, trajectory-feedback controllers,
closed-loop simulation.

Everything is computed by the Rust engine of tfstl (the ``tfstl`` runtime crate and the host
tools' library), with the GIL released during long calls.

- :class:`Spec` -- an STL spec (the syntax of ``tfstl spec``): robustness, trace, gradient and
  explanation on numpy signals, one trace ``(N,)`` or a batch ``(B, N)``.
- :func:`tfstl.torch.robustness` -- the same as a differentiable PyTorch function.
- :class:`Blob`, :class:`Controller` -- ``.tfw`` weights and their controller, stepped with the
  runtime's exact semantics (the bits of ``tfstl rollout``).
- :func:`rollout`, :func:`simulate`, :func:`convert` -- the CLI's commands as functions.

Example::

    import numpy as np, tfstl
    spec = tfstl.Spec("G[0,5] (x < 1) & F (y > 0.5)")
    t = np.linspace(0, 1, 50, dtype=np.float32)
    rho = spec.robustness({"x": t, "y": t})            # float
    rho, grad = spec.robustness_and_grad({"x": t, "y": t}, smooth=10.0)
"""

from __future__ import annotations

import json
import os
import tempfile
from typing import Any, Dict, Iterable, Mapping, Optional, Sequence, Union

from ._tfstl import Blob, Controller, Spec, StepReport, __version__
from . import _tfstl

__all__ = [
    "Spec",
    "Blob",
    "Controller",
    "StepReport",
    "rollout",
    "simulate",
    "convert",
    "__version__",
]

PathLike = Union[str, "os.PathLike[str]"]


def _blob_path(weights: Union[PathLike, Blob], tmp: str) -> str:
    """A file holding ``weights``: its own path, or ``weights`` written into ``tmp``."""
    if isinstance(weights, Blob):
        if weights.path is not None:
            return os.fspath(weights.path)
        p = os.path.join(tmp, "weights.tfw")
        weights.save(p)
        return p
    return os.fspath(weights)


def rollout(
    weights: Union[PathLike, Blob],
    x0: Sequence[float],
    env: Union[Mapping[str, float], Sequence[float]],
    *,
    image: Optional[PathLike] = None,
    task: Optional[str] = None,
    strategy: str = "tf",
    disturbance: Union[str, int] = "zero",
    steps: Optional[int] = None,
    seed: int = 0,
) -> Dict[str, Any]:
    """One closed-loop episode, as ``tfstl rollout`` runs it.

    ``env`` is a dict name -> value (``--env NAME=VALUE``) or the values in order;
    ``disturbance`` is ``"zero"``, ``"seed=N"`` (or an int N) or ``"file=W.csv"``;
    ``image`` a safetensors file with the CNN's input (``--image``).

    Returns ``{"states": (K+1, 4) float32, "controls": (K, 2) float32, "rho": float}``: the
    rows and the final ``rho`` line of the CLI's CSV.
    """
    if isinstance(env, Mapping):
        items = [(str(k), float(v)) for k, v in env.items()]
    else:
        items = [(None, float(v)) for v in env]
    if isinstance(disturbance, int) and not isinstance(disturbance, bool):
        disturbance = f"seed={disturbance}"
    with tempfile.TemporaryDirectory(prefix="tfstl-") as tmp:
        return _tfstl._rollout(
            _blob_path(weights, tmp),
            [float(v) for v in x0],
            items,
            image=None if image is None else os.fspath(image),
            task=task,
            strategy=strategy,
            disturbance=disturbance,
            steps=steps,
            seed=seed,
        )


def simulate(
    weights: Union[PathLike, Blob],
    *,
    trials: int = 100,
    strategies: Union[str, Iterable[str]] = "open-loop,tf,tfstar1,tfstar3,baseline",
    seed: int = 0,
    x_cov: Optional[float] = None,
    task: str = "coverage",
    threads: int = 1,
    progress: bool = False,
) -> Dict[str, Any]:
    """Closed-loop evaluation of every strategy, as ``tfstl simulate --json`` prints it (as
    Python objects; ``"plots"`` is empty). A progress bar on stderr only with ``progress=True``.
    """
    if not isinstance(strategies, str):
        strategies = ",".join(strategies)
    with tempfile.TemporaryDirectory(prefix="tfstl-") as tmp:
        text = _tfstl._simulate(
            _blob_path(weights, tmp),
            task,
            strategies,
            int(trials),
            int(seed),
            None if x_cov is None else float(x_cov),
            int(threads),
            bool(progress),
        )
    return json.loads(text)


def _tensor_items(state_dict: Mapping[str, Any]) -> list:
    """``(name, dtype str, shape, bytes)`` of every tensor, C order, dtype kept as it is."""
    import numpy as np

    out = []
    for name, value in state_dict.items():
        if hasattr(value, "detach"):  # a torch tensor
            value = value.detach().cpu().contiguous().numpy()
        if not isinstance(value, np.ndarray):
            raise TypeError(
                f"{name}: expected a torch tensor or numpy array, found {type(value).__name__}"
            )
        arr = np.ascontiguousarray(value)
        if arr.dtype.byteorder == ">":
            raise TypeError(f"{name}: big-endian dtype {arr.dtype.str} (expected float32)")
        out.append((str(name), arr.dtype.str, list(arr.shape), arr.tobytes()))
    return out


def convert(
    state_dict: Mapping[str, Any],
    *,
    task: Optional[str] = None,
    stats: Optional[Union[PathLike, Mapping[str, Sequence[float]]]] = None,
    image_side: Optional[int] = None,
    note: Optional[str] = None,
    source: str = "state_dict",
) -> bytes:
    """A ``.tfw`` blob from an in-memory PyTorch ``state_dict`` (or a dict of numpy arrays):
    the bytes ``tfstl convert --from pytorch FILE --task TASK`` writes for that state_dict saved
    as safetensors at ``FILE``, given ``source=FILE`` (the blob's provenance records its
    source and the date). ``stats`` is ``--stats``: a JSON file or a dict ``{"mean": [6],
    "std": [6]}``. Tensors must be float32; others raise ``ValueError`` as the CLI does.
    """
    items = _tensor_items(state_dict)
    with tempfile.TemporaryDirectory(prefix="tfstl-") as tmp:
        path = os.path.join(tmp, "state_dict.safetensors")
        _tfstl._write_safetensors(items, path)
        stats_path = None
        if stats is not None:
            if isinstance(stats, Mapping):
                stats_path = os.path.join(tmp, "stats.json")
                with open(stats_path, "w") as f:
                    json.dump({k: [float(x) for x in v] for k, v in stats.items()}, f)
            else:
                stats_path = os.fspath(stats)
        return _tfstl._convert(
            path,
            source,
            task=task,
            stats=stats_path,
            image_side=image_side,
            note=note,
        )
