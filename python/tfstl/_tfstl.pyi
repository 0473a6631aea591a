"""Type stubs of the tfstl extension module (the Rust engine)."""

import os
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union, overload

import numpy as np
import numpy.typing as npt

__version__: str

_Signal = Union[npt.NDArray[np.float32], npt.NDArray[np.float64], Sequence[float]]
_PathLike = Union[str, os.PathLike[str]]

class Spec:
    """An STL spec in the syntax of ``tfstl spec``; a bad spec raises ``ValueError`` with the
    CLI's one-line message.

    Signals are a dict of name -> array: ``(N,)`` for one trace or ``(B, N)`` for a batch,
    float32 or float64 (computed in float32); every sample a call reads must be finite (exact
    ``robustness`` reads the first ``horizon + 1`` samples only). ``smooth=beta`` selects smooth
    (log-sum-exp) semantics at temperature ``beta > 0``; ``None`` exact min/max.
    """

    def __init__(self, text: str) -> None: ...
    @property
    def signals(self) -> List[str]:
        """The signals the spec reads, in order of first appearance."""
    @property
    def horizon(self) -> Optional[int]:
        """Samples after t that rho(t) depends on; None when an interval is unbounded."""
    @property
    def nodes(self) -> int:
        """Number of formula nodes."""
    @property
    def depth(self) -> int:
        """Nesting depth (a predicate has depth 1)."""
    @property
    def source(self) -> str:
        """The text the spec was made from."""
    def robustness(
        self, signals: Mapping[str, _Signal], smooth: Optional[float] = None
    ) -> Union[float, npt.NDArray[np.float32]]:
        """rho at t = 0: a float, or float32 ``(B,)`` for a batch (exact semantics reads the
        first ``horizon + 1`` samples only)."""
    def trace(
        self, signals: Mapping[str, _Signal], smooth: Optional[float] = None
    ) -> npt.NDArray[np.float32]:
        """rho(t) at every sample: ``(N,)`` or ``(B, N)``."""
    def robustness_and_grad(
        self, signals: Mapping[str, _Signal], smooth: Optional[float] = None
    ) -> Tuple[Union[float, npt.NDArray[np.float32]], Dict[str, npt.NDArray[np.float32]]]:
        """``(rho, grad)`` with ``grad[name]`` = d rho / d signal, the signal's shape."""
    def explain(self, signals: Mapping[str, _Signal]) -> Dict[str, Any]:
        """Which predicate and sample decide rho(0) (exact semantics), as
        ``tfstl spec eval --explain --json``: ``{"rho", "steps", "decided_by", "lines"}``."""
    def _engine_seconds(
        self,
        signals: Mapping[str, _Signal],
        smooth: Optional[float] = None,
        grad: bool = False,
        repeat: int = 10,
    ) -> List[float]: ...

class Blob:
    """A checked ``.tfw`` weights blob; bad bytes raise ``ValueError``."""

    @staticmethod
    def load(path: _PathLike) -> "Blob":
        """Reads and checks the blob at ``path``."""
    @staticmethod
    def from_bytes(data: bytes) -> "Blob":
        """Checks blob bytes."""
    def to_bytes(self) -> bytes:
        """The blob's bytes."""
    def save(self, path: _PathLike) -> None:
        """Writes the blob to ``path``."""
    @property
    def path(self) -> Optional[str]:
        """The path it was loaded from (None for ``from_bytes``)."""
    def info(self, samples: Optional[int] = None) -> Dict[str, Any]:
        """What ``tfstl inspect --json`` prints, as a dict."""
    @property
    def horizon(self) -> int:
        """Control steps per episode."""
    @property
    def signals(self) -> List[str]:
        """The spec's signal names."""
    @property
    def env_names(self) -> List[str]:
        """The environment parameter names."""
    def plant_step(
        self, x: Sequence[float], u: Sequence[float], w: Optional[Sequence[float]] = None
    ) -> Tuple[float, float, float, float]:
        """One plant step ``x' = step(x, actuate(u, w))`` (w defaults to zero)."""
    def __len__(self) -> int: ...

class StepReport:
    """What a control step did."""

    t: int
    adapted: bool
    steps: int
    rho_before: Optional[float]
    rho_after: Optional[float]
    reverted: bool

class Controller:
    """A blob's controller with the runtime's exact semantics (the bits of ``tfstl rollout``).

    ``strategy``: ``open-loop``, ``tf`` or ``tfstarN``; ``seed``: the controller's own
    disturbance samples (TF*).
    """

    def __init__(self, blob: Blob, strategy: str = "tf", seed: int = 0) -> None: ...
    @property
    def strategy(self) -> str: ...
    @property
    def seed(self) -> int: ...
    @property
    def horizon(self) -> int: ...
    def reset(
        self,
        env: Union[Mapping[str, float], Sequence[float]],
        x0: Sequence[float],
        image: Optional[Union[npt.NDArray[np.uint8], npt.NDArray[np.float32]]] = None,
        seed: Optional[int] = None,
    ) -> None:
        """Starts an episode in ``env`` from ``x0 = (x, y, psi, V)``."""
    def step(self, x: Sequence[float]) -> Tuple[Tuple[float, float], StepReport]:
        """Consumes state ``x``; returns ``((a, delta), report)``. A rejected state raises
        ``ValueError`` and leaves the controller as it was."""

def _rollout(
    weights: str,
    x0: Sequence[float],
    env: Sequence[Tuple[Optional[str], float]],
    image: Optional[str] = None,
    task: Optional[str] = None,
    strategy: str = "tf",
    disturbance: str = "zero",
    steps: Optional[int] = None,
    seed: int = 0,
) -> Dict[str, Any]: ...
def _simulate(
    weights: str,
    task: str,
    strategies: str,
    trials: int,
    seed: int,
    x_cov: Optional[float],
    threads: int,
    progress: bool,
) -> str: ...
def _convert(
    path: str,
    source: str,
    task: Optional[str] = None,
    stats: Optional[str] = None,
    image_side: Optional[int] = None,
    note: Optional[str] = None,
) -> bytes: ...
def _write_safetensors(tensors: List[Tuple[str, str, List[int], bytes]], path: str) -> None: ...
