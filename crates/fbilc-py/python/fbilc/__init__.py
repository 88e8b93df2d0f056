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
    DecentralisedLoop as _DecentralisedLoop,
    MimoNoilc,
    MimoStateSpace,
    ClosedLoop,
    Controller,
    DivergedError,
    FbilcError,
    Feedforward,
    NoFeasibleControllerError,
    Pid,
    RankDeficientError,
    Record,
    StateSpace,
    UnstableLoopError,
    c2d as _c2d,
    excitation,
    fit_decentralised,
)

__all__ = [
    "ClosedLoop", "Controller", "DivergedError", "Gradient", "Heuristic", "ModelFree", "FbilcError", "Feedforward", "NoFeasibleControllerError",
    "Noilc", "Pid", "RankDeficientError", "Record", "StateSpace", "UnstableLoopError",
    "c2d", "excitation", "fit_feedforward", "identify_plant", "fit_pid", "fit_pid_constrained", "fit_pid_loop", "from_control", "run_experiment",
    "run_ilc", "ss", "tf", "MimoStateSpace", "DecentralisedLoop", "MimoNoilc", "run_mimo_ilc",
    "fit_decentralised",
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


def _samples(k: Any, name: str) -> int:
    """A whole number of samples >= 0, refused with the argument's name."""
    if isinstance(k, bool) or int(k) != k or k < 0:
        raise ValueError(f"{name}: a whole number of samples >= 0, got {k!r}")
    return int(k)


def ss(A: Any, B: Any, C: Any, D: Any = 0.0, dt: Any = None, input_delay: float = 0.0,
       delay_samples: int = 0) -> StateSpace:
    """A state-space model ``x' = A x + B u, y = C x + D u`` (``dt=None``)
    or ``x(t+1) = A x(t) + B u(t)`` (``dt`` the sample time, (2.1)). With
    ``B`` of several columns or ``C`` of several rows, a ``MimoStateSpace``
    (``D`` a number or ``p x m``).

    A delay on the input as an experiment file's ``[model]`` takes it: a
    continuous model's ``input_delay`` in seconds (a whole number of samples
    of the ``Ts`` given to ``c2d``), a discrete model's ``delay_samples``."""
    b, c = _mat(B, "B"), _mat(C, "C")
    if b.shape[1] > 1 or c.shape[0] > 1:
        # Several inputs or outputs: a MimoStateSpace (docs/mimo.md).
        if input_delay or delay_samples:
            raise ValueError("a MIMO model takes no input delay yet")
        d = _np.asarray(D, dtype=_np.float64)
        if d.size == 1:
            d = _np.full((c.shape[0], b.shape[1]), float(d.ravel()[0]))
        return _fbilc._mimo_ss(_mat(A, "A"), b, c, _mat(d, "D"), _dt(dt))
    return _fbilc._ss(_mat(A, "A"), b, c, _mat(D, "D"), _dt(dt),
                      float(input_delay), _samples(delay_samples, "delay_samples"))


def tf(num: Any, den: Any, dt: Any = None, input_delay: float = 0.0,
       delay_samples: int = 0) -> StateSpace:
    """A SISO transfer function, coefficients highest power first (of ``s``
    for ``dt=None``, of ``z`` otherwise), as a state-space model; the delay
    as in ``ss`` (``tf([1], [0.5, 1], input_delay=0.05)`` is
    ``e^{-0.05 s} / (0.5 s + 1)``)."""
    if isinstance(num, (list, tuple)) and num and isinstance(num[0], (list, tuple)) \
            and num[0] and isinstance(num[0][0], (list, tuple, _np.ndarray)):
        # A transfer-function matrix num[i][j] / den[i][j] (output i, input j).
        def nested(x):
            return [[[float(v) for v in _np.ravel(e)] for e in row] for row in x]
        return _fbilc._mimo_tf(nested(num), nested(den), _dt(dt))
    return _fbilc._tf(_vec(num, "num"), _vec(den, "den"), _dt(dt), float(input_delay),
                      _samples(delay_samples, "delay_samples"))


def c2d(sys: Any, Ts: float) -> Any:
    """Zero-order-hold discretisation at ``Ts`` of a ``StateSpace`` or a
    ``MimoStateSpace`` (``control.c2d(sys, Ts, method="zoh")``)."""
    if isinstance(sys, MimoStateSpace):
        return sys.c2d(float(Ts))
    return _c2d(sys, float(Ts))


class DecentralisedLoop(_DecentralisedLoop):
    """A square discrete MIMO plant under one PID (2.5) per axis,
    ``DecentralisedLoop(plant, [(kp, ki, kd), ...])``, or under a full
    discrete MIMO controller from the errors to the inputs,
    ``DecentralisedLoop(plant, fbilc.from_control(K))``. ``simulate(y_d, u_ff)``
    takes ``y_d`` of shape ``(N + 1, p)`` and ``u_ff`` of shape ``(N, m)``
    and returns ``{"y", "e", "u"}``; ``lifted(N)`` is the time-major lifted
    model; ``poles()``; ``axis_margins()`` (loop at a time, with the disk
    margin)."""

    def poles(self) -> list:
        return [complex(re, im) for re, im in self._poles()]


def run_mimo_ilc(loop: Any, learner: Any, y_d: Any, trials: int) -> list:
    """Trials ``0..=trials`` of MIMO NOILC from zero feedforward on ``loop``
    tracking ``y_d`` (shape ``(N + 1, p)``): the RMSE of each over all
    outputs and samples, ``sqrt(sum_i sum_t e_i(t)^2 / (p (N + 1)))``."""
    y_d = _np.ascontiguousarray(y_d, dtype=_np.float64)
    m = loop.lifted(1).shape[1]
    u = _np.zeros((y_d.shape[0] - 1, m))
    out = []
    for k in range(int(trials) + 1):
        e = loop.simulate(y_d, u)["e"]
        out.append(float(_np.sqrt(_np.sum(e * e) / e.size)))
        if k < trials:
            u = learner.update(u, e)
    return out


def from_control(sys: Any) -> StateSpace:
    """A python-control ``StateSpace`` or ``TransferFunction`` (duck typed: no
    dependency on python-control); a MIMO one becomes a ``MimoStateSpace``
    (a transfer matrix realised minimally)."""
    dt = getattr(sys, "dt", None)
    if hasattr(sys, "A") and hasattr(sys, "B"):
        A, B, C, D = (_np.asarray(getattr(sys, k), dtype=float) for k in "ABCD")
        return ss(A, B, C, D, dt)
    if hasattr(sys, "num") and hasattr(sys, "den"):
        num, den = sys.num, sys.den
        if len(num) != 1 or len(num[0]) != 1:
            return tf([[list(e) for e in row] for row in num], [[list(e) for e in row] for row in den], dt)
        return tf(_np.asarray(num[0][0], dtype=float), _np.asarray(den[0][0], dtype=float), dt)
    raise ValueError("from_control: expected a python-control StateSpace or TransferFunction")


def _weight(w: Any) -> Any:
    if w is None:
        return None
    if isinstance(w, (int, float)):
        return float(w)
    a = _np.ascontiguousarray(w, dtype=_np.float64)
    return float(a) if a.ndim == 0 else a


class Noilc:
    """Learns the feedforward of a repeated task from trial to trial:
    norm-optimal ILC ((3.1)-(3.6) in docs/theory.md) on the lifted loop. Each
    update picks the next feedforward that minimises
    ``||e||_Q^2 + ||u_{k+1} - u_k||_R^2 + ||u_{k+1}||_S^2`` over the model.

    ``Q``, ``R``, ``S``: a number (times I), a 1-D array (a diagonal) or a 2-D
    array (dense); left out, the paper's ``Q = 1, R = 0.1, S = 0.01``, the
    same defaults as an experiment file without ``[weights]``.
    ``backend``: ``"auto"`` (Riccati, linear time, for diagonal weights),
    ``"dense"`` (the paper's lifted form; also gives beta) or ``"riccati"``.
    ``constraints="exact"`` keeps the loop's drive limits on the predicted
    trial (a QP per update).
    """

    def __init__(self, loop: ClosedLoop, y_d: Any, Q: Any = None, R: Any = None, S: Any = None,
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
        """The next trial's feedforward from this trial's (the update (3.5)):
        ``u_ff`` and the lifted error ``e``, ``n`` values each
        (``Record.lifted_error()``)."""
        return self._inner.update(_vec(u_ff, "u_ff"), _vec(e, "e"))

    def update_trial(self, u_ff: Any, e: Any) -> _np.ndarray:
        """The next trial's feedforward from a whole trial: ``u_ff`` (``N``
        values, or a ``Record``'s ``N + 1``) and its error ``e(0..N)``."""
        return self._inner.update_trial(_vec(u_ff, "u_ff"), _vec(e, "e"))

    def beta(self) -> float:
        """How fast learning converges at worst: the factor beta (4.6)/(4.27)
        by which each trial shrinks the distance to the optimum; below 1,
        Theorem 4.1 holds."""
        return self._inner.beta()

    def cost(self, e: Any, u_ff: Any, u_prev: Any) -> float:
        """What the learner minimises, for one trial: the cost (3.1)."""
        return self._inner.cost(_vec(e, "e"), _vec(u_ff, "u_ff"), _vec(u_prev, "u_prev"))


class _LawLearner:
    """A classic ILC law built on ``loop`` for the reference ``y_d``
    (docs/laws.md); learn with ``run_ilc(learner, loop, trials)``."""

    def __init__(self, loop: ClosedLoop, y_d: Any, kind: str, **kw: Any) -> None:
        self._inner = _fbilc._Law(loop, _vec(y_d, "y_d"), kind, **kw)

    def convergence(self) -> Optional[dict]:
        """``{"law", "lifted_norm", "spectral_radius", "frequency_sup",
        "monotone"}`` on the model before trial 0 (``None`` above 2000
        samples), as ``summary.json``'s ``convergence``."""
        return self._inner.convergence()


class Heuristic(_LawLearner):
    """``a+ = Q (a + L e)``: ``q_filter`` and ``l_filter`` are dicts as the
    experiment file's tables, e.g. ``{"kind": "first_order", "tau": 0.05}``
    (or ``butterworth`` with ``order``, ``cutoff_hz``; default none) and
    ``{"kind": "inverse", "gain": 0.5}`` (or ``pd`` with ``kp``, ``kd``)."""

    def __init__(self, loop: ClosedLoop, y_d: Any, l_filter: dict,
                 q_filter: Optional[dict] = None) -> None:
        super().__init__(loop, y_d, "heuristic", q_filter=q_filter, l_filter=l_filter)


class Gradient(_LawLearner):
    """``a+ = a + step G^T e`` with the model's adjoint."""

    def __init__(self, loop: ClosedLoop, y_d: Any, step: float) -> None:
        super().__init__(loop, y_d, "gradient", step=float(step))


class ModelFree(_LawLearner):
    """The gradient step with the adjoint from the plant by time reversal:
    two extra rollouts per update (counted in ``plant_runs``)."""

    def __init__(self, loop: ClosedLoop, y_d: Any, alpha: float, step: float) -> None:
        super().__init__(loop, y_d, "model_free", alpha=float(alpha), step=float(step))


def run_ilc(learner: Union[Noilc, _LawLearner], plant: Union[ClosedLoop, Callable[[_np.ndarray], Any]], trials: int,
            u0: Any = None, safeguard: bool = True, model: str = "adaptive",
            noise_gain: str = "decreasing", taps: Optional[int] = None) -> dict:
    """Runs a repeated task and learns between its trials (Algorithm 1 in
    docs/theory.md): trial 0 with ``u0`` (default zero, a ``Record``'s
    ``u_ff`` is taken as is), then ``trials`` learning trials. ``plant`` is a ``ClosedLoop`` (simulated) or a callable
    ``f(u_ff) -> y`` standing in for a real rig (``y`` the N + 1 measured
    outputs; the loop's PID is applied to the error as a drive would).

    Returns ``{"rmse", "rmse_true", "uff_norm", "cost", "max_abs_u",
    "saturated_fraction"}`` per trial (arrays), ``"qp_iterations"`` (a list,
    ``None`` for trial 0 and unconstrained learners),
    ``"next_u_ff"`` and the ``"first"`` and ``"last"`` trials as ``Record``.

    The learning guard (docs/robust-learning.md) is on by default, as in the
    experiment files: ``safeguard`` (never build on a trial worse than the
    best), ``model`` (``"adaptive"``: the plant corrected from the trials, or
    ``"given"``), ``noise_gain`` (``"decreasing"``: a trial's noise enters the
    feedforward with a weight that shrinks at the noise floor, or ``"constant"``),
    ``taps`` (the correction's length). ``safeguard=False, model="given", noise_gain="constant"`` is
    the paper's Algorithm 1 as printed. With the guard the result has
    ``"guard"``: ``{"model_mismatch", "reverts", "action", "warnings",
    "identified_model"}`` (the last when the plant was corrected).
    """
    u0 = None if u0 is None else _vec(u0, "u0")
    if isinstance(learner, _LawLearner):
        # A classic law (docs/laws.md): {"rmse", "error_norm", "plant_runs",
        # "notes", "next_u_ff", "first", "last"}; the guard is NOILC's.
        return _fbilc._run_law(learner._inner, plant, int(trials), u0)
    return _fbilc._run_ilc(learner._inner, plant, int(trials), u0, bool(safeguard), str(model),
                           str(noise_gain), None if taps is None else int(taps))


def fit_pid(u: Any, e: Any, Ts: float) -> dict:
    """The PID that best reproduces a trial's input from its error, by least
    squares (Algorithm 2's literal fit (3.17)) of ``u(0..N)`` on the PID
    regressors of ``e(0..N)``: ``{"kp", "ki", "kd", "relative_residual",
    "cond_phi"}``. Reported as computed, even when the loop it closes is
    unstable (the paper's own example is)."""
    return _fbilc.fit_pid(_vec(u, "u"), _vec(e, "e"), float(Ts))


def fit_pid_constrained(plant: StateSpace, u: Any, e: Any, initial: Pid,
                        rho_max: Optional[float] = None,
                        gain_margin_min: Optional[float] = None,
                        phase_margin_min_deg: Optional[float] = None,
                        nonnegative_gains: bool = False) -> dict:
    """A learned PID that is stable by construction: the least-squares fit of
    (3.16) subject to a closed-loop spectral radius ``<= rho_max`` (default
    0.995, as ``[fit]``) and optional gain/phase margins on ``plant``.

    Returns ``{"kp", "ki", "kd", "max_pole_radius", "relative_residual",
    "gain_margin", "phase_margin_deg", "sensitivity_peak", "phase_crossover",
    "gain_crossover"}`` (margins as ``ClosedLoop.margins``). With
    ``nonnegative_gains=True`` every gain is ``>= 0`` (``[fit]
    nonnegative_gains``)."""
    return _fbilc.fit_pid_constrained(plant, _vec(u, "u"), _vec(e, "e"), initial, rho_max,
                                      gain_margin_min, phase_margin_min_deg,
                                      bool(nonnegative_gains))


def fit_pid_loop(loop: ClosedLoop, u: Any, e: Any, constrained: bool = False,
                 rho_max: Optional[float] = None,
                 gain_margin_min: Optional[float] = None,
                 phase_margin_min_deg: Optional[float] = None,
                 nonnegative_gains: bool = False) -> dict:
    """Algorithm 2 over ``loop``'s PID family: for the paper's PID its
    gains, for a filtered PID (``Controller.pid_filtered``) its parallel
    gains with the loop's own ``tf`` and discretisation (docs/laws.md). The
    literal fit, or with ``constrained=True`` the fit under the spectral
    radius (default 0.995) and optional margins, from the loop's own gains.
    Returns ``{"controller", "kp", "ki", "kd", "relative_residual",
    "cond_phi", "max_pole_radius"}``; raises ``ValueError`` for a loop that
    learns its feedforward only (any other controller, reference injection,
    continuous feedback)."""
    return _fbilc.fit_pid_loop(loop, _vec(u, "u"), _vec(e, "e"), bool(constrained), rho_max,
                               gain_margin_min, phase_margin_min_deg, bool(nonnegative_gains))


def fit_feedforward(record: Record, loop: ClosedLoop, data: str = "auto",
                    rho_max: Optional[float] = None,
                    zeta_min: Optional[float] = None) -> Feedforward:
    """The learned reference feedforward ``F`` (docs/transfer.md): a filter
    from a reference to the input that tracks it, fitted to a learned trial
    ``record`` of ``loop``, chosen as ``fbilc run`` chooses it.

    The relative degree (so the preview) and the sample time come from
    ``loop``. ``data="auto"`` fits both ``"measured"`` (``y`` to ``u``, an
    inverse-model fit) and ``"reference"`` (``y_d`` to ``u_ff``) and keeps
    the one whose 2-DOF controller ``F + PID`` tracks the record's reference
    better through ``loop``. The poles of ``F`` stay in ``|z| <= rho_max``
    (default 0.995) with damping ratio ``>= zeta_min`` (default 0.2): no pole
    near -1 (the plant's sampling zero inverted, an input alternating every
    sample) or lightly damped; ``warnings`` say when that region was needed,
    and when ``F + PID`` tracks worse than the PID alone
    (``two_dof_rmse``, ``pid_rmse``). Run it as ``u = F.apply(y_d) + PID(e)``
    on a new reference of any length."""
    return _fbilc.fit_feedforward(record, loop, data, rho_max, zeta_min)


def identify_plant(u: Any, y: Any, dt: float, taps: int = 1000) -> dict:
    """The plant from excitation trials that start at rest (what
    ``[learning] model = "identified"`` does; docs/robust-learning.md):
    ``u`` and ``y`` one array of N + 1 samples per trial (the plant input and
    the output). Returns ``{"markov", "uncertainty", "taps", "fit", "order",
    "delay_samples", "misfit", "plant"}``, ``plant`` the realisation with its
    delay as a discrete ``StateSpace`` at ``dt`` (a model for ``ClosedLoop``
    and ``Noilc``). ``excitation(n, amplitude, seed)`` is the designed input."""
    if isinstance(u, _np.ndarray) and u.ndim == 1:
        u, y = [u], [y]
    return _fbilc._identify_plant([_vec(a, "u") for a in u], [_vec(b, "y") for b in y],
                                  float(dt), int(taps))


def run_experiment(path: str) -> dict:
    """Runs an experiment file as ``fbilc run PATH`` does, in process: its whole pipeline,
    returning ``summary.json`` as a dict (the same numbers as the CLI)."""
    return _json.loads(_fbilc._run_experiment_json(str(path)))
