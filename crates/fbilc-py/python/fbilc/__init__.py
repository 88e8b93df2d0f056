"""fbilc: feedback-based iterative learning control (a Rust core).

A discrete PID loop runs in real time; norm-optimal ILC (NOILC, (3.1)-(3.6))
learns a feedforward from trial to trial in the lifted framework (2.9)-(2.14);
Algorithm 2 folds feedforward and feedback into a learned PID (3.17), and a
learned reference feedforward F carries the experience to new tasks.
Equation numbers are the article's; docs/theory.md in the repository states each.

Names and argument order follow python-control: ``ss``, ``tf``, ``c2d``,
``dt`` (``None`` for a continuous model). Arrays in are float64 numpy arrays
(anything ``numpy.asarray`` takes); a contiguous float64 array is passed to
Rust without a copy, anything else is converted once.
"""

from __future__ import annotations

import json as _json
from typing import Any, Callable, Optional, Union

import numpy as _np

from . import _fbilc
from ._fbilc import (
    ClosedLoop,
    DivergedError,
    FbilcError,
    Feedforward,
    NoFeasibleControllerError,
    Pid,
    RankDeficientError,
    Record,
    StateSpace,
    UnstableLoopError,
    c2d,
)

__all__ = [
    "ClosedLoop", "DivergedError", "FbilcError", "Feedforward", "NoFeasibleControllerError",
    "Noilc", "Pid", "RankDeficientError", "Record", "StateSpace", "UnstableLoopError",
    "c2d", "fit_feedforward", "fit_pid", "fit_pid_constrained", "from_control", "run_experiment",
    "run_ilc", "ss", "tf",
]

__version__ = "0.1.0"


def _vec(x: Any, name: str) -> _np.ndarray:
    a = _np.ascontiguousarray(x, dtype=_np.float64)
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array, got shape {a.shape}")
    return a


def _mat(x: Any, name: str) -> _np.ndarray:
    a = _np.ascontiguousarray(x, dtype=_np.float64)
    if a.ndim == 0:
        a = a.reshape(1, 1)
    elif a.ndim == 1:
        a = a.reshape(-1, 1) if name == "B" else a.reshape(1, -1)
    if a.ndim != 2:
        raise ValueError(f"{name}: expected a 2-D array, got shape {a.shape}")
    return a


def _dt(dt: Any) -> Optional[float]:
    """python-control's dt: 0 or None is continuous; True (unspecified) is refused."""
    if dt is None or (not isinstance(dt, bool) and dt == 0):
        return None
    if dt is True:
        raise ValueError("dt=True (an unspecified sample time): give the sample time in seconds")
    return float(dt)


def ss(A: Any, B: Any, C: Any, D: Any = 0.0, dt: Any = None) -> StateSpace:
    """A SISO state-space model ``x' = A x + B u, y = C x + D u`` (``dt=None``)
    or ``x(t+1) = A x(t) + B u(t)`` (``dt`` the sample time, (2.1))."""
    return _fbilc._ss(_mat(A, "A"), _mat(B, "B"), _mat(C, "C"), _mat(D, "D"), _dt(dt))


def tf(num: Any, den: Any, dt: Any = None) -> StateSpace:
    """A SISO transfer function, coefficients highest power first (of ``s``
    for ``dt=None``, of ``z`` otherwise), as a state-space model."""
    return _fbilc._tf(_vec(num, "num"), _vec(den, "den"), _dt(dt))


def from_control(sys: Any) -> StateSpace:
    """A python-control ``StateSpace`` or ``TransferFunction`` (duck typed: no
    dependency on python-control), SISO only."""
    dt = getattr(sys, "dt", None)
    if hasattr(sys, "A") and hasattr(sys, "B"):
        A, B, C, D = (_np.asarray(getattr(sys, k), dtype=float) for k in "ABCD")
        if B.ndim == 2 and B.shape[1] != 1 or C.ndim == 2 and C.shape[0] != 1:
            raise ValueError(f"fbilc is SISO: got {B.shape[1]} inputs and {C.shape[0]} outputs")
        return ss(A, B, C, D, dt)
    if hasattr(sys, "num") and hasattr(sys, "den"):
        num, den = sys.num, sys.den
        if len(num) != 1 or len(num[0]) != 1:
            raise ValueError(f"fbilc is SISO: got a {len(num)} x {len(num[0])} transfer matrix")
        return tf(_np.asarray(num[0][0], dtype=float), _np.asarray(den[0][0], dtype=float), dt)
    raise ValueError("from_control: expected a python-control StateSpace or TransferFunction")


def _weight(w: Any) -> Any:
    if isinstance(w, (int, float)):
        return float(w)
    a = _np.ascontiguousarray(w, dtype=_np.float64)
    return float(a) if a.ndim == 0 else a


class Noilc:
    """Norm-optimal ILC (3.1)-(3.6) on the lifted loop: each update minimises
    ``||e||_Q^2 + ||u_{k+1} - u_k||_R^2 + ||u_{k+1}||_S^2`` over the model.

    ``Q``, ``R``, ``S``: a number (times I), a 1-D array (a diagonal) or a 2-D
    array (dense). ``backend``: ``"auto"`` (Riccati, linear time, for diagonal
    weights), ``"dense"`` (the paper's lifted form; also gives beta) or
    ``"riccati"``.
    """

    def __init__(self, loop: ClosedLoop, y_d: Any, Q: Any = 1.0, R: Any = 0.1, S: Any = 0.01,
                 backend: str = "auto", memory_budget_mib: Optional[int] = None,
                 constraints: str = "none") -> None:
        self._y_d = _vec(y_d, "y_d")
        self._inner = _fbilc.Noilc(loop, self._y_d, _weight(Q), _weight(R), _weight(S),
                                   backend, memory_budget_mib, constraints)

    @property
    def n(self) -> int:
        """The lifted window length (``N - r + 1`` for relative degree ``r``)."""
        return self._inner.n

    @property
    def relative_degree(self) -> int:
        return self._inner.relative_degree

    @property
    def backend(self) -> str:
        return self._inner.backend

    @property
    def constraints(self) -> str:
        return self._inner.constraints

    @property
    def y_d(self) -> _np.ndarray:
        return self._y_d.copy()

    def update(self, u_ff: Any, e: Any) -> _np.ndarray:
        """(3.5): the next feedforward from ``u_ff`` and the lifted error ``e``
        (``n`` values each; ``Record.lifted_error()`` for relative degree 1)."""
        return self._inner.update(_vec(u_ff, "u_ff"), _vec(e, "e"))

    def update_trial(self, u_ff: Any, e: Any) -> _np.ndarray:
        """The update from ``u_ff(0..N-1)`` and a whole trial's ``e(0..N)``."""
        return self._inner.update_trial(_vec(u_ff, "u_ff"), _vec(e, "e"))

    def beta(self) -> float:
        """The convergence factor (4.6)/(4.27); below 1, Theorem 4.1 holds."""
        return self._inner.beta()

    def cost(self, e: Any, u_ff: Any, u_prev: Any) -> float:
        """The cost (3.1) of a trial."""
        return self._inner.cost(_vec(e, "e"), _vec(u_ff, "u_ff"), _vec(u_prev, "u_prev"))


def run_ilc(learner: Noilc, plant: Union[ClosedLoop, Callable[[_np.ndarray], Any]], trials: int,
            u0: Any = None) -> dict:
    """Algorithm 1: trial 0 with ``u0`` (default zero), then ``trials``
    learning trials. ``plant`` is a ``ClosedLoop`` (simulated) or a callable
    ``f(u_ff) -> y`` standing in for a real rig (``y`` the N + 1 measured
    outputs; the loop's PID is applied to the error as a drive would).

    Returns ``{"rmse", "rmse_true", "uff_norm", "cost", "max_abs_u",
    "saturated_fraction"}`` per trial (arrays), ``"qp_iterations"`` (a list,
    ``None`` for trial 0 and unconstrained learners),
    ``"next_u_ff"`` and the ``"first"`` and ``"last"`` trials as ``Record``.
    """
    u0 = None if u0 is None else _vec(u0, "u0")
    return _fbilc._run_ilc(learner._inner, plant, int(trials), u0)


def fit_pid(u: Any, e: Any, Ts: float) -> dict:
    """Algorithm 2's literal least-squares fit (3.17) of ``u(0..N)`` on the
    PID regressors of ``e(0..N)``: ``{"kp", "ki", "kd", "relative_residual",
    "cond_phi"}``. Reported as computed, even when the loop it closes is
    unstable (the paper's own example is)."""
    return _fbilc.fit_pid(_vec(u, "u"), _vec(e, "e"), float(Ts))


def fit_pid_constrained(plant: StateSpace, u: Any, e: Any, initial: Pid, rho_max: float = 0.995,
                        gain_margin_min: Optional[float] = None,
                        phase_margin_min_deg: Optional[float] = None) -> dict:
    """The fit of (3.16) subject to a closed-loop spectral radius
    ``<= rho_max`` and optional gain/phase margins on ``plant``."""
    return _fbilc.fit_pid_constrained(plant, _vec(u, "u"), _vec(e, "e"), initial, rho_max,
                                      gain_margin_min, phase_margin_min_deg)


def fit_feedforward(record: Record, Ts: Optional[float] = None, relative_degree: int = 1,
                    data: str = "measured", rho_max: float = 0.995) -> Feedforward:
    """The learned reference feedforward ``F`` (docs/transfer.md) fitted to a
    learned trial: ``data="measured"`` (``y`` to ``u``, an inverse-model fit)
    or ``"reference"`` (``y_d`` to ``u_ff``); poles ``<= rho_max``. Run it
    as ``u = F.apply(y_d) + PID(e)`` on a new reference of any length."""
    if Ts is None:
        t = record.t
        Ts = float(t[1] - t[0])
    return _fbilc.fit_feedforward(record.y_d, record.y_measured, record.u, record.u_ff, float(Ts),
                                  int(relative_degree), data, rho_max)


def run_experiment(path: str) -> dict:
    """``fbilc run PATH`` in process: the experiment file's whole pipeline,
    returning ``summary.json`` as a dict (the same numbers as the CLI)."""
    return _json.loads(_fbilc._run_experiment_json(str(path)))
