"""Embedded Runge-Kutta pairs as data, the solver options, and the compiled adaptive loop.

Three pairs are offered (thesis sec. 1.4.2 uses the first):

* ``RKF45`` -- the textbook Runge-Kutta-Fehlberg 4(5) pair (Fehlberg 1969; e.g. Burden & Faires,
  *Numerical Analysis*, sec. 5.5): the 4th-order solution is propagated and the 5th-order one only
  estimates the error (no local extrapolation). Dense output: cubic Hermite.
* ``DOP853`` -- Dormand-Prince 8(5,3) (Hairer, Norsett & Wanner, *Solving ODEs I*, II.10), with
  its 7th-order dense output (three extra stages). Coefficients: SciPy's.
* ``RK45`` -- Dormand-Prince 5(4) with its quartic dense output (Shampine 1986). Coefficients:
  SciPy's. It needs no code of its own in the loop: it is the proof that a pair is data.

A :class:`Tableau` holds everything method-specific: stages, weights, error weights, the error
exponent and the dense-output polynomial. The compiled loop (:func:`rk_run`) reads only the
tableau's arrays (:meth:`Tableau.loop_arrays`), so adding a pair needs no change to the loop.

Step-size control is SciPy's ``RungeKutta`` controller, reproduced exactly: RMS error norm with
scale ``atol + rtol max(|y_n|, |y_n+1|)``, factor ``0.9 err^(-1/(q+1))`` clipped to ``[0.2, 10]``,
no growth right after a rejection, SciPy's initial-step heuristic and ``min_step = 10 ulp(t)``.
Both backends therefore take the same step sequence up to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from fractions import Fraction as Fr
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from scipy.integrate._ivp import dop853_coefficients as _dop
from scipy.integrate._ivp.rk import RK45 as _SciPyRK45
from scipy.integrate._ivp.rk import RungeKutta

from ..core.memo import memoize
from ..model.kernel import (
    NO_REFCOUNT,
    STATUS_OK,
    KernelData,
    Workspace,
    measure_into,
    rhs_arrays,
    rhs_call,
)
from ..model.params import check_real

__all__ = [
    "BACKENDS",
    "DOP853",
    "METHODS",
    "RK45",
    "RKF45",
    "TABLEAUX",
    "LoopOptions",
    "LoopTableau",
    "LoopWork",
    "SolverOptions",
    "Tableau",
    "rk_run",
    "rk_sampled",
    "scipy_solver_class",
]

#: error-estimate kinds of :attr:`Tableau.error_kind`
ERROR_RMS = 0  # SciPy's RungeKutta: err = rms(h E.K / scale)
ERROR_DOP853 = 1  # Hairer's combined 5th/3rd-order estimate (E = E5, E2 = E3)
_ERROR_KINDS = {"rms": ERROR_RMS, "dop853": ERROR_DOP853}


@dataclass(frozen=True, eq=False)
class Tableau:
    """An explicit embedded Runge-Kutta pair with its error estimate and dense output.

    Parameters
    ----------
    name : str
        Method name.
    c, A, b : numpy.ndarray
        Butcher coefficients of the propagated solution (``s`` stages, ``A`` strictly lower
        triangular).
    b_err : numpy.ndarray
        Weights of the embedded solution that only estimates the error: ``s`` of them, or
        ``s + 1`` when it also uses ``f(t + h, y_new)`` (first same as last, as RK45).
    order : int
        Order of the propagated solution (checked against the rooted-tree conditions).
    error_order : int
        ``q`` in the step-size exponent ``-1/(q+1)``.
    dense_P : numpy.ndarray, optional
        Dense output in the power basis: ``y(t + x h) = y + h sum_r x^(r+1) sum_j P[j, r] K_j``
        over all stages ``j`` (the ``s`` stages, ``f(t+h, y_new)`` as stage ``s``, then any
        extra dense stages). Default: the cubic Hermite interpolant through ``y``, ``f`` at both
        ends of the step.
    extra_c, extra_A : numpy.ndarray
        Extra stages evaluated only for steps that contain output samples (rows of the full
        ``A`` of length ``s + 1 + extra``); empty by default.
    error_kind : {"rms", "dop853"}
        How the error weights combine: ``"rms"`` uses ``E = b - b_err`` (with a zero weight on
        stage ``s``); ``"dop853"`` uses Hairer's combination of ``error_weights`` (5th order) and
        ``error_weights2`` (3rd order).
    error_weights, error_weights2 : numpy.ndarray, optional
        Override ``E`` (length ``s + 1``), and the second estimate for ``"dop853"``.
    """

    name: str
    c: np.ndarray
    A: np.ndarray
    b: np.ndarray
    b_err: np.ndarray
    order: int
    error_order: int
    dense_P: np.ndarray | None = None
    extra_c: np.ndarray = field(default_factory=lambda: np.zeros(0))
    extra_A: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    error_kind: str = "rms"
    error_weights: np.ndarray | None = None
    error_weights2: np.ndarray | None = None

    def __post_init__(self) -> None:
        s = self.b.size
        if self.A.shape != (s, s) or self.c.size != s or self.b_err.size not in (s, s + 1):
            raise ValueError(f"{self.name}: inconsistent tableau shapes")
        if np.any(np.triu(self.A) != 0):
            raise ValueError(f"{self.name}: A must be strictly lower triangular (explicit method)")
        if not np.allclose(self.A.sum(axis=1), self.c, atol=1e-14):
            raise ValueError(f"{self.name}: row sums of A must equal c")
        for w, what in ((self.b, "b"), (self.b_err, "b_err")):
            if abs(w.sum() - 1.0) > 1e-14:
                raise ValueError(f"{self.name}: the weights {what} must sum to 1")
        if self.error_kind not in _ERROR_KINDS:
            raise ValueError(f"{self.name}: error_kind {self.error_kind!r} is not rms or dop853")
        if self.dense_P is None:
            object.__setattr__(self, "dense_P", _hermite_P(self.b))
        assert self.dense_P is not None
        total = s + 1 + self.extra_c.size
        if self.extra_A.size and self.extra_A.shape != (self.extra_c.size, total):
            raise ValueError(f"{self.name}: extra_A must have shape (extra stages, {total})")
        if self.dense_P.ndim != 2 or self.dense_P.shape[0] != total:
            raise ValueError(f"{self.name}: dense_P must have {total} rows (one per stage)")
        # the dense output must end at y_new: sum_r P[j, r] = b_j (and 0 for later stages)
        end = self.dense_P.sum(axis=1)
        if not np.allclose(end[:s], self.b, atol=1e-12) or not np.allclose(end[s:], 0, atol=1e-12):
            raise ValueError(f"{self.name}: dense output does not reproduce y_new at x = 1")
        worst = max(self.order_residuals(self.b, self.order).values())
        if worst > 1e-12:
            raise ValueError(
                f"{self.name}: b fails the order-{self.order} conditions ({worst:.1e})"
            )

    @property
    def stages(self) -> int:
        """Number of stages ``s`` of one step (without the FSAL and dense-output stages)."""
        return int(self.b.size)

    def order_residuals(self, weights: np.ndarray, max_order: int) -> dict[int, float]:
        """Largest ``|w . Phi(t) - 1/gamma(t)|`` over the rooted trees ``t`` of each order.

        Parameters
        ----------
        weights : numpy.ndarray
            Quadrature weights (``b`` or ``b_err``).
        max_order : int
            Highest order checked.

        Returns
        -------
        dict
            Order -> largest residual (0 up to rounding for the orders the weights have).
        """
        return {
            p: max(
                abs(float(weights @ phi) - 1.0 / gam)
                for phi, gam in (_elementary(tree, self.A) for tree in rooted_trees(p))
            )
            for p in range(1, max_order + 1)
        }

    def stability_limits(self) -> tuple[float, float]:
        """Where the propagated method stops being stable on the imaginary and negative real axes.

        The stability function ``R(z) = 1 + z b^T (I - z A)^{-1} 1`` is scanned along
        ``z = i y`` and ``z = -x``; a limit is the first point where ``|R|`` exceeds 1.01 (a
        growth per step that no error controller lets through; RKF45 is weakly unstable,
        ``|R(iy)| - 1 ~ 4e-5``, much closer to the origin, which its error control absorbs).

        Returns
        -------
        imag, real : float
            ``h * omega`` for an undamped oscillation and ``h * rate`` for a decay: a step
        longer than ``limit / rate`` cannot be stable, so ``t_end * rate / limit`` is a lower
        bound on the steps. DOP853: 5.97 and 6.40; RK45: 1.73 and 3.31; RKF45: 1.38 and 3.03.
        """
        return _stability_limits(self)

    def loop_arrays(self) -> LoopTableau:
        """Return the arrays the compiled loop reads (:class:`LoopTableau`).

        Returns
        -------
        LoopTableau
        """
        return _loop_arrays(self)


@memoize("integrate.stability_limits", 16)  # a Tableau hashes by identity (eq=False)
def _stability_limits(tab: Tableau) -> tuple[float, float]:
    s = tab.stages
    eye, one = np.eye(s), np.ones(s)
    ys = np.arange(1, 20001) * 1e-3  # up to 20

    def first(zs: np.ndarray) -> float:
        for z in zs:
            if abs(1.0 + z * (tab.b @ np.linalg.solve(eye - z * tab.A, one))) > 1.01:
                return float(abs(z))
        return float(abs(zs[-1]))

    return first(1j * ys), first(-ys)


class LoopTableau(NamedTuple):
    """A :class:`Tableau` as the compiled loop reads it.

    Attributes
    ----------
    A : numpy.ndarray
        Full stage matrix, ``(S, S)`` with ``S = s + 1 + extra``; row ``s`` holds ``b`` (the
        loop forms ``y_new`` as the input of stage ``s``, evaluated at ``t + h``).
    b : numpy.ndarray
        Propagation weights, ``(s,)``.
    c : numpy.ndarray
        Stage times, ``(S,)``.
    e1, e2 : numpy.ndarray
        Error weights over the first ``s + 1`` stages.
    P : numpy.ndarray
        Dense output, ``(S, degree)``.
    n_stages : int
        ``s``.
    error_kind : int
        ``ERROR_RMS`` or ``ERROR_DOP853``.
    error_exponent : float
        ``-1 / (error_order + 1)``.
    """

    A: np.ndarray
    b: np.ndarray
    c: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    P: np.ndarray
    n_stages: int
    error_kind: int
    error_exponent: float


@memoize("integrate.loop_arrays", 16)  # a Tableau hashes by identity (eq=False)
def _loop_arrays(tab: Tableau) -> LoopTableau:
    s = tab.stages
    total = s + 1 + tab.extra_c.size
    A = np.zeros((total, total))
    A[:s, :s] = tab.A
    A[s, :s] = tab.b  # the stage at t + h is y_new (the loop forms it as a stage)
    if tab.extra_c.size:
        A[s + 1 :, :] = tab.extra_A
    c = np.concatenate([tab.c, [1.0], tab.extra_c])
    if tab.error_weights is not None:
        e1 = np.asarray(tab.error_weights, dtype=float)
    else:
        e1 = np.append(tab.b, 0.0) - np.pad(tab.b_err, (0, s + 1 - tab.b_err.size))
    e2 = np.zeros(s + 1) if tab.error_weights2 is None else np.asarray(tab.error_weights2, float)
    return LoopTableau(
        A=np.ascontiguousarray(A),
        b=np.ascontiguousarray(tab.b),
        c=np.ascontiguousarray(c),
        e1=np.ascontiguousarray(e1),
        e2=np.ascontiguousarray(e2),
        P=np.ascontiguousarray(tab.dense_P, dtype=float),
        n_stages=s,
        error_kind=_ERROR_KINDS[tab.error_kind],
        error_exponent=-1.0 / (tab.error_order + 1),
    )


@memoize("integrate.rooted_trees", 16)
def rooted_trees(order: int) -> tuple[tuple, ...]:
    """All rooted trees with ``order`` nodes, as sorted tuples of child subtrees."""
    if order == 1:
        return ((),)
    out: set[tuple] = set()

    def forests(n: int, max_tree: tuple | None) -> list[tuple]:
        # multisets of trees with n nodes in total, children sorted descending by repr
        if n == 0:
            return [()]
        res = []
        for size in range(1, n + 1):
            for t in rooted_trees(size):
                key = (size, t)
                if max_tree is not None and key > max_tree:
                    continue
                for rest in forests(n - size, key):
                    res.append((t, *rest))
        return res

    for f in forests(order - 1, None):
        out.add(tuple(sorted(f, key=repr)))
    return tuple(sorted(out, key=repr))


def _elementary(tree: tuple, A: np.ndarray) -> tuple[np.ndarray, float]:
    """Elementary weight vector Phi (before the final b-product) and density gamma."""
    phi = np.ones(A.shape[0])
    size = 1
    gamma = 1.0
    for child in tree:
        cphi, cgam = _elementary(child, A)
        phi = phi * (A @ cphi)
        csize = _size(child)
        size += csize
        gamma *= cgam
    return phi, gamma * size


def _size(tree: tuple) -> int:
    return 1 + sum(_size(c) for c in tree)


def _hermite_P(b: np.ndarray) -> np.ndarray:
    """Cubic Hermite dense output through y, f at both ends, in the power basis of the loop."""
    s = b.size
    P = np.zeros((s + 1, 3))
    P[:s, 1] = 3.0 * b
    P[:s, 2] = -2.0 * b
    P[0] += [1.0, -2.0, 1.0]
    P[s] += [0.0, -1.0, 1.0]
    return P


def _fehlberg() -> Tableau:
    c: list[Fr | int] = [0, Fr(1, 4), Fr(3, 8), Fr(12, 13), 1, Fr(1, 2)]
    A: list[list[Fr | int]] = [
        [],
        [Fr(1, 4)],
        [Fr(3, 32), Fr(9, 32)],
        [Fr(1932, 2197), Fr(-7200, 2197), Fr(7296, 2197)],
        [Fr(439, 216), -8, Fr(3680, 513), Fr(-845, 4104)],
        [Fr(-8, 27), 2, Fr(-3544, 2565), Fr(1859, 4104), Fr(-11, 40)],
    ]
    b4 = [Fr(25, 216), 0, Fr(1408, 2565), Fr(2197, 4104), Fr(-1, 5), 0]
    b5 = [Fr(16, 135), 0, Fr(6656, 12825), Fr(28561, 56430), Fr(-9, 50), Fr(2, 55)]
    Am = np.zeros((6, 6))
    for i, row in enumerate(A):
        Am[i, : len(row)] = [float(x) for x in row]
    b = np.array([float(x) for x in b4])
    return Tableau(
        "RKF45",
        np.array([float(x) for x in c]),
        Am,
        b,
        np.array([float(x) for x in b5]),
        order=4,
        error_order=4,
    )


def _dop853_dense_P() -> np.ndarray:
    """DOP853's dense output (SciPy's nested form in x and 1 - x) in the power basis.

    SciPy evaluates ``y_old + F0 x + F1 x(1-x) + F2 x^2(1-x) + F3 x^2(1-x)^2 + F4 x^3(1-x)^2
    + F5 x^3(1-x)^3 + F6 x^4(1-x)^3`` with ``F0 = dy``, ``F1 = h K_0 - dy``,
    ``F2 = 2 dy - h (K_12 + K_0)``, ``F3.. = h D K``, ``dy = h b.K``: each ``F_r`` is ``h G_r.K``.
    """
    s, total = _dop.N_STAGES, _dop.A.shape[0]
    b = np.zeros(total)
    b[:s] = _dop.B
    e0 = np.zeros(total)
    e0[0] = 1.0
    es = np.zeros(total)
    es[s] = 1.0
    G = [b, e0 - b, 2.0 * b - e0 - es, *np.asarray(_dop.D, dtype=float)]
    powers = [(1, 0), (1, 1), (2, 1), (2, 2), (3, 2), (3, 3), (4, 3)]  # x^a (1-x)^c
    P = np.zeros((total, 7))
    for g, (a, cpow) in zip(G, powers, strict=True):
        poly = np.polynomial.polynomial.polymul(
            np.eye(a + 1)[a], np.polynomial.polynomial.polypow([1.0, -1.0], cpow)
        )
        for p_, coef in enumerate(poly):
            if p_ >= 1 and coef != 0.0:
                P[:, p_ - 1] += coef * g
    return P


def _dormand_prince_853() -> Tableau:
    s = _dop.N_STAGES
    return Tableau(
        "DOP853",
        _dop.C[:s].copy(),
        _dop.A[:s, :s].copy(),
        _dop.B.copy(),
        _dop.B - _dop.E5[:s],  # the 5th-order embedded weights (SciPy stores b - b5)
        order=8,
        error_order=7,
        dense_P=_dop853_dense_P(),
        extra_c=_dop.C[s + 1 :].copy(),
        extra_A=_dop.A[s + 1 :, :].copy(),
        error_kind="dop853",
        error_weights=np.asarray(_dop.E5, dtype=float),
        error_weights2=np.asarray(_dop.E3, dtype=float),
    )


def _dormand_prince_54() -> Tableau:
    r = _SciPyRK45
    b = np.asarray(r.B, dtype=float)
    E = np.asarray(r.E, dtype=float)  # SciPy: b_hat - b over the 7 stages (incl. FSAL)
    return Tableau(
        "RK45",
        np.asarray(r.C, dtype=float),
        np.pad(np.asarray(r.A, dtype=float), ((0, 0), (0, 1)))[:, :6],
        b,
        np.append(b, 0.0) - E,
        order=5,
        error_order=4,
        dense_P=np.asarray(r.P, dtype=float),
        error_weights=E,
    )


RKF45 = _fehlberg()
DOP853 = _dormand_prince_853()
RK45 = _dormand_prince_54()
#: The embedded pairs by name: every one runs on both backends.
TABLEAUX: dict[str, Tableau] = {t.name: t for t in (DOP853, RKF45, RK45)}
METHODS = tuple(TABLEAUX)
#: ``"fast"``: the compiled loop (:func:`rk_run`); ``"scipy"``: SciPy's own stepper, the reference.
BACKENDS = ("fast", "scipy")


class SciPyRKF45(RungeKutta):
    """The Fehlberg 4(5) pair as a ``scipy.integrate`` solver (cubic Hermite dense output)."""

    order = 4
    error_estimator_order = 4
    n_stages = 6
    C = RKF45.c
    A = RKF45.A
    B = RKF45.b
    E = np.append(RKF45.b - RKF45.b_err, 0.0)
    P = RKF45.dense_P


def scipy_solver_class(name: str) -> type:
    """Return the ``scipy.integrate`` ``OdeSolver`` class of a beamcart method.

    Parameters
    ----------
    name : str
        One of :data:`METHODS`.

    Returns
    -------
    type
        ``scipy.integrate.DOP853``, ``scipy.integrate.RK45`` or :class:`SciPyRKF45`.

    Raises
    ------
    ValueError
        If ``name`` is not one of :data:`METHODS`.
    """
    from scipy.integrate import DOP853 as _D
    from scipy.integrate import RK45 as _R

    classes: dict[str, type] = {"DOP853": _D, "RK45": _R, "RKF45": SciPyRKF45}
    if name not in classes:
        raise ValueError(f"method = {name!r} is not one of {', '.join(METHODS)}")
    return classes[name]


#: default step budget of one run
MAX_STEPS = 10_000_000
#: Names accepted for :attr:`SolverOptions.on_separation`.
SEPARATION_ACTIONS = ("ignore", "warn", "stop")


@dataclass(frozen=True, kw_only=True)
class SolverOptions:
    """How to integrate: the one definition of every solver setting and its default.

    Parameters
    ----------
    method : {"DOP853", "RKF45", "RK45"}
        Embedded Runge-Kutta pair (:data:`TABLEAUX`).
    backend : {"fast", "scipy"}
        Compiled loop or SciPy's stepper (the reference).
    rtol, atol : float
        Relative and absolute local error tolerances (SciPy's meaning).
    sample_dt : float
        Spacing of the output samples (dense output; steps are chosen adaptively).
    max_step : float
        Largest step allowed (default: unbounded).
    max_steps : int
        Step budget of one run; it stops, incomplete and with a message, when spent.
    t_end : float or None
        Final time; None: the end of the motion profile (100 for a cart at rest).
    on_separation : {"ignore", "warn", "stop"}
        What a run does when the contact force between the load and the beam changes sign
        (the load would lift off; ``Result.separations``): nothing (default), warn
        (``RuntimeWarning``), or stop there: the fast backend stops integrating within 1/200
        of the run after the crossing, and the result ends at the first sample past it,
        marked incomplete with the crossing time (interpolated) as its message.
        Left out of :meth:`to_dict` at its default (hashes unchanged).
    """

    method: str = "DOP853"
    backend: str = "fast"
    rtol: float = 1e-8
    atol: float = 1e-11
    sample_dt: float = 0.01
    max_step: float = math.inf
    max_steps: int = MAX_STEPS
    t_end: float | None = None
    on_separation: str = field(default="ignore", metadata={"omit_default": True})

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.on_separation not in SEPARATION_ACTIONS:
            raise ValueError(
                f"on_separation = {self.on_separation!r} is not one of "
                f"{', '.join(map(repr, SEPARATION_ACTIONS))}"
            )
        if self.method not in TABLEAUX:
            raise ValueError(f"method = {self.method!r} is not one of {', '.join(METHODS)}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend = {self.backend!r} is not one of {', '.join(BACKENDS)}")
        set_(self, "rtol", check_real("rtol", self.rtol, lo=1e-14, hi=0.1))
        set_(self, "atol", check_real("atol", self.atol, lo=1e-300, hi=1.0))
        set_(self, "sample_dt", check_real("sample_dt", self.sample_dt, lo=0.0, lo_open=True))
        ms = self.max_step
        if not (isinstance(ms, int | float) and not isinstance(ms, bool) and math.isinf(ms)):
            set_(self, "max_step", check_real("max_step", ms, lo=0.0, lo_open=True))
        elif ms < 0:
            raise ValueError("max_step must be > 0")
        n = self.max_steps
        if isinstance(n, np.integer):
            n = int(n)
            set_(self, "max_steps", n)
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 10**12:
            raise ValueError(f"max_steps = {n!r} must be a positive integer (at most 1e12)")
        if self.t_end is not None:
            set_(self, "t_end", check_real("t_end", self.t_end, lo=0.0, lo_open=True, hi=1e7))

    def to_dict(self) -> dict[str, Any]:
        """Config form (``[solver]``): every field, except an unset ``t_end``/``max_step``.

        Returns
        -------
        dict
        """
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        if d["t_end"] is None:
            del d["t_end"]
        if math.isinf(d["max_step"]):
            del d["max_step"]
        if d["on_separation"] == "ignore":
            del d["on_separation"]
        return d


# ----------------------------------------------------------------------------- compiled loop

# result codes of rk_run
RUN_PAUSED = 0  # passed t_pause; call again to continue
RUN_DONE = 1
RUN_STEP_TOO_SMALL = -1
RUN_NONFINITE = -2
RUN_SINGULAR = -3
RUN_DIVERGED = -4
RUN_MAX_STEPS = -5


class LoopOptions(NamedTuple):
    """Scalars of one compiled run.

    Attributes
    ----------
    rtol, atol, max_step : float
        As :class:`SolverOptions`.
    h_floor : float
        Smallest step allowed besides SciPy's 10 ulp of t.
    y_limit : float
        A state component beyond this stops the run as diverged.
    max_steps : int
        Step budget.
    """

    rtol: float
    atol: float
    max_step: float
    h_floor: float
    y_limit: float
    max_steps: int


class LoopWork(NamedTuple):
    """Scratch arrays of the compiled loop for a state of size ``n`` and ``S`` stages.

    Attributes
    ----------
    K : numpy.ndarray
        Stage derivatives ``(S, n)``.
    ytmp, ynew, fnew, scale, acc : numpy.ndarray
        ``(n,)`` each.
    Q : numpy.ndarray
        Dense-output coefficients of the current step ``(degree, n)``.
    """

    K: np.ndarray
    ytmp: np.ndarray
    ynew: np.ndarray
    fnew: np.ndarray
    scale: np.ndarray
    Q: np.ndarray
    acc: np.ndarray

    @classmethod
    def for_tableau(cls, tab: LoopTableau, n: int) -> LoopWork:
        """Allocate for ``tab`` and a state of size ``n``.

        Parameters
        ----------
        tab : LoopTableau
            The method.
        n : int
            State size.

        Returns
        -------
        LoopWork
        """
        return cls(
            K=np.zeros((tab.A.shape[0], n)),
            ytmp=np.zeros(n),
            ynew=np.zeros(n),
            fnew=np.zeros(n),
            scale=np.zeros(n),
            Q=np.zeros((tab.P.shape[1], n)),
            acc=np.zeros(n),
        )


@njit(cache=True)
def _initial_step(t0, y0, f0, t_bound, q, opts, y1, f1, data, work) -> float:
    """SciPy's ``select_initial_step`` (Hairer's heuristic), same arithmetic."""
    rtol = opts.rtol
    atol = opts.atol
    n = y0.size
    interval = abs(t_bound - t0)
    if interval == 0.0:
        return 0.0
    d0 = 0.0
    d1 = 0.0
    for i in range(n):
        sc = atol + abs(y0[i]) * rtol
        d0 += (y0[i] / sc) ** 2
        d1 += (f0[i] / sc) ** 2
    d0 = math.sqrt(d0 / n)
    d1 = math.sqrt(d1 / n)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, interval)
    for i in range(n):
        y1[i] = y0[i] + h0 * f0[i]
    par, stiff, k, bb, bc, _tip, mb, mc, gb, gc = data
    M, fw, ph, ev, gv = work
    rhs_call(t0 + h0, y1, f1, par, stiff, k, bb, bc, mb, mc, gb, gc, M, fw, ph, ev, gv)
    d2 = 0.0
    for i in range(n):
        sc = atol + abs(y0[i]) * rtol
        d2 += ((f1[i] - f0[i]) / sc) ** 2
    d2 = math.sqrt(d2 / n) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / (q + 1))
    return min(100.0 * h0, h1, interval, opts.max_step)


# no reference counting in the loop (model.NO_REFCOUNT): it allocates nothing and its caller
# owns the arrays; with it, every array bound to an argument of the inlined RHS's helpers is
# incremented and decremented atomically (108 call sites in the IR of a loop around the RHS),
# which numba's refcount pruning cannot remove across the helpers' branches
# (docs/performance.md, "Why numba's RHS was slower than C")
@njit(cache=True, **NO_REFCOUNT)
def rk_run(tab, opts, data, work, lw, state, y, f, t_bound, t_pause, t_out, y_out, counters):
    """Advance the solution from ``state[0]`` with step ``state[1]`` (0 = choose one).

    Parameters
    ----------
    tab : LoopTableau
        The method (everything method-specific is read from it).
    opts : LoopOptions
        Tolerances and guards.
    data, work : KernelData, Workspace
        The model (:mod:`beamcart.model`).
    lw : LoopWork
        Scratch space.
    state : numpy.ndarray
        ``[t, h]``, updated.
    y, f : numpy.ndarray
        State at ``t`` and its derivative, updated.
    t_bound : float
        No step crosses it; the run returns ``RUN_DONE`` there.
    t_pause : float
        The run returns ``RUN_PAUSED`` after the first accepted step past it. Pauses never
        change the step sequence.
    t_out, y_out : numpy.ndarray
        Sample times and the samples, written as they are passed.
    counters : numpy.ndarray
        ``[next sample, steps, rhs evaluations, rejected steps, pause at step]``, updated; the
        run also pauses once the step count reaches the last entry (a bound on the work of one
        call, so that progress and Ctrl-C are served however stiff the problem).

    Returns
    -------
    int
        ``RUN_DONE``, ``RUN_PAUSED`` or a negative failure code.

    Notes
    -----
    A stage whose mass matrix is not positive definite rejects the step (it shrinks, as for a
    non-finite error); the run stops with ``RUN_SINGULAR`` only when the step reaches its floor.
    """
    A = tab.A
    C = tab.c
    P = tab.P
    K = lw.K
    ytmp = lw.ytmp
    ynew = lw.ynew
    fnew = lw.fnew
    scale = lw.scale
    Q = lw.Q
    acc = lw.acc
    rtol = opts.rtol
    atol = opts.atol
    # the model's arrays, unpacked once (a field read per call would cost a reference count)
    par, stiff, k, bb, bc, _tip, mb, mc, gb, gc = data
    M, fw, ph, ev, gv = work
    n = y.size
    n_stages = tab.n_stages
    n_total = A.shape[0]
    degree = P.shape[1]
    err_exp = tab.error_exponent
    t = state[0]
    h_abs = state[1]
    if h_abs <= 0.0:
        q = -1.0 / err_exp - 1.0
        h_abs = _initial_step(t, y, f, t_bound, q, opts, ytmp, fnew, data, work)
        counters[2] += 1
    while True:
        if t >= t_bound:
            state[0] = t
            state[1] = h_abs
            return RUN_DONE
        min_step = max(10.0 * abs(np.nextafter(t, np.inf) - t), opts.h_floor)
        if counters[1] >= opts.max_steps:
            state[0] = t
            state[1] = h_abs
            return RUN_MAX_STEPS
        h_abs = min(h_abs, opts.max_step)
        h_abs = max(h_abs, min_step)
        accepted = False
        rejected = False
        h = 0.0
        t_new = t
        singular = False
        while not accepted:
            if h_abs < min_step:
                state[0] = t
                state[1] = h_abs
                return RUN_SINGULAR if singular else RUN_STEP_TOO_SMALL
            t_new = t + h_abs
            if t_new > t_bound:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            # stages
            # stages 1..s; stage s (row b of A) is y_new itself and K[s] = f(t_new, y_new):
            # one call site of the inlined right-hand side for all of them
            st = STATUS_OK
            for i in range(n):
                K[0, i] = f[i]
            for s in range(1, n_stages + 1):
                _stage_input(A, s, K, y, h, acc, ytmp)
                ts = t_new if s == n_stages else t + C[s] * h
                st = rhs_arrays(
                    ts, ytmp, K[s], par, stiff, k, bb, bc, mb, mc, gb, gc, M, fw, ph, ev, gv
                )
                if st != STATUS_OK:
                    break
            counters[2] += n_stages
            err = np.inf
            if st != STATUS_OK:
                singular = True
            else:
                singular = False
                finite = True
                for i in range(n):
                    ynew[i] = ytmp[i]
                    if not (math.isfinite(ynew[i]) and math.isfinite(K[n_stages, i])):
                        finite = False
                    scale[i] = atol + max(abs(y[i]), abs(ynew[i])) * rtol
                if finite:
                    err = _error_norm(tab, K, scale, h, n, acc, ytmp)
            if err < 1.0:
                factor = 10.0 if err == 0.0 else min(10.0, 0.9 * err**err_exp)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                if not math.isfinite(err):
                    if h_abs <= min_step * 1.0000001:
                        state[0] = t
                        state[1] = h_abs
                        return RUN_SINGULAR if singular else RUN_NONFINITE
                    h_abs = max(h_abs * 0.2, min_step)
                else:
                    h_abs *= max(0.2, 0.9 * err**err_exp)
                rejected = True
                counters[3] += 1
        # dense output for the samples inside (t, t_new]
        i_out = counters[0]
        if i_out < t_out.size and t_out[i_out] <= t_new:
            for s in range(n_stages + 1, n_total):  # extra stages of the interpolant
                _stage_input(A, s, K, y, h, acc, ytmp)
                rhs_arrays(
                    t + C[s] * h, ytmp, K[s], par, stiff, k, bb, bc, mb, mc, gb, gc,
                    M, fw, ph, ev, gv,
                )  # fmt: skip
            counters[2] += n_total - n_stages - 1
            for r in range(degree):  # interpolant coefficients, once per step
                for i in range(n):
                    Q[r, i] = 0.0
                for j in range(n_total):  # summed in the order of j for every i (vectorised)
                    pj = P[j, r]
                    for i in range(n):
                        Q[r, i] += pj * K[j, i]
            while i_out < t_out.size and t_out[i_out] <= t_new:
                x = (t_out[i_out] - t) / h
                for i in range(n):
                    v = Q[degree - 1, i]
                    for r in range(degree - 2, -1, -1):
                        v = v * x + Q[r, i]
                    y_out[i_out, i] = y[i] + h * v * x
                i_out += 1
            counters[0] = i_out
        t = t_new
        big = False
        for i in range(n):
            y[i] = ynew[i]
            f[i] = K[n_stages, i]
            if abs(ynew[i]) > opts.y_limit:
                big = True
        counters[1] += 1
        if big:
            state[0] = t
            state[1] = h_abs
            return RUN_DIVERGED
        if (t >= t_pause or counters[1] >= counters[4]) and t < t_bound:
            state[0] = t
            state[1] = h_abs
            return RUN_PAUSED


#: index of the step budget of one resumption in the counters of :func:`rk_sampled`
C_BUDGET = 5


@njit(cache=True)
def rk_sampled(tab, opts, data, work, lw, state, y, f, ends, t_out, y_out, counters, gains, meas):
    """Integrate a sampled-data run segment by segment: a compiled generator (zero-order hold).

    The loop state stays in compiled code between samples: Python resumes the generator
    (``next``, ~0.1 us) instead of calling :func:`rk_run` with its arrays once per sample
    (~2 us of argument unboxing, ``docs/performance.md``). It yields

    1. ``RUN_DONE`` once first, with the measurement at ``state[0]`` in ``meas``;
    2. then for each segment ``(t, ends[j]]``: it holds ``gains`` (``[K_p, K_q, K_dp,
       K_dq]``, read when the segment starts, written into every piece of ``data.gc``),
       recomputes the derivative at the segment start with them (one RHS evaluation, counted)
       and advances with :func:`rk_run` to ``ends[j]``, yielding each time that returns:
       ``RUN_PAUSED`` after ``state[2]`` of simulated time or ``counters[C_BUDGET]`` steps
       (progress and Ctrl-C; the steps do not change), ``RUN_DONE`` at ``ends[j]`` with the
       measurement there in ``meas`` (the controller's ``update`` runs before the next
       resumption), or a failure code, after which it stops. ``RUN_SINGULAR`` also if the
       state at a segment start is singular.

    The steps and the arithmetic are those of one :func:`rk_run` call per segment.

    Parameters
    ----------
    tab, opts, data, work, lw, y, f, t_out, y_out
        As :func:`rk_run`.
    state : numpy.ndarray
        ``[t, h, pause interval]``; ``t`` and ``h`` updated.
    ends : numpy.ndarray
        End times of the segments (the sample instants, then the end of the run).
    counters : numpy.ndarray
        :func:`rk_run`'s five counters (the fifth is set here), then the step budget of one
        resumption (int64, 6 entries).
    gains : numpy.ndarray
        The gains to hold from the next segment's start, ``(4,)``.
    meas : numpy.ndarray
        ``(len(MEASURE_FIELDS),)``, the measurement after each ``RUN_DONE``.

    Yields
    ------
    int
        Result codes of :func:`rk_run`.
    """
    par, stiff, k, bb, bc, _tip, mb, mc, gb, gc = data
    M, fw, ph, ev, gv = work
    measure_into(state[0], y, data, work, meas)
    yield RUN_DONE
    for j in range(ends.size):
        t_bound = ends[j]
        for r in range(gc.shape[0]):
            for c in range(gc.shape[2]):
                gc[r, 0, c] = gains[c]
        st = rhs_call(state[0], y, f, par, stiff, k, bb, bc, mb, mc, gb, gc, M, fw, ph, ev, gv)
        counters[2] += 1
        if st != STATUS_OK:
            yield RUN_SINGULAR
            return
        code = RUN_PAUSED
        while code == RUN_PAUSED:
            t_pause = min(state[0] + state[2], t_bound)
            counters[4] = counters[1] + counters[C_BUDGET]
            code = rk_run(
                tab, opts, data, work, lw, state, y, f, t_bound, t_pause, t_out, y_out, counters
            )
            if code == RUN_DONE:
                measure_into(state[0], y, data, work, meas)
            yield code
        if code != RUN_DONE:
            return


@njit(cache=True, inline="always")
def _stage_input(A, s, K, y, h, acc, out) -> None:
    """``out = y + h sum_{j<s} A[s, j] K[j]``, summed in the order of j for every component.

    The loop over components is innermost so that it vectorises; each component's sum is
    formed in the same order as a loop over j would (the same rounding).
    """
    n = y.size
    for i in range(n):
        acc[i] = 0.0
    for j in range(s):
        a = A[s, j]
        for i in range(n):
            acc[i] += a * K[j, i]
    for i in range(n):
        out[i] = y[i] + h * acc[i]


@njit(cache=True)
def _error_norm(tab, K, scale, h, n, a5, a3) -> float:
    """Compute the scaled error norm of one step (SciPy's, for either error kind).

    Numba-compiled. ``ERROR_RMS``: RMS of ``h (e1 . K) / scale``; ``ERROR_DOP853``: SciPy's
    combined 5th/3rd-order estimate of the DOP853 pair.

    Parameters
    ----------
    tab : LoopTableau
        The method (error weights ``e1``, ``e2`` and kind).
    K : numpy.ndarray
        Stage derivatives, ``(S, n)``; the first ``n_stages + 1`` rows are read.
    scale : numpy.ndarray
        ``atol + rtol max(|y_n|, |y_n+1|)``, ``(n,)``.
    h : float
        Step size (units of tau).
    n : int
        Length of the state.
    a5, a3 : numpy.ndarray
        Scratch, ``(n,)`` each (overwritten).

    Returns
    -------
    float
        The error norm; the step is accepted when it is below 1.
    """
    n1 = tab.n_stages + 1
    h_abs = abs(h)
    e1 = tab.e1
    e2 = tab.e2
    for i in range(n):
        a5[i] = 0.0
        a3[i] = 0.0
    if tab.error_kind == ERROR_DOP853:
        for j in range(n1):  # summed in the order of j for every i (vectorised)
            w5 = e1[j]
            w3 = e2[j]
            for i in range(n):
                a5[i] += w5 * K[j, i]
                a3[i] += w3 * K[j, i]
        e5 = 0.0
        e3 = 0.0
        for i in range(n):
            e5 += (a5[i] / scale[i]) ** 2
            e3 += (a3[i] / scale[i]) ** 2
        if e5 == 0.0 and e3 == 0.0:
            return 0.0
        return h_abs * e5 / math.sqrt((e5 + 0.01 * e3) * n)
    for j in range(n1):
        w = e1[j]
        for i in range(n):
            a5[i] += w * K[j, i]
    e = 0.0
    for i in range(n):
        e += (h * a5[i] / scale[i]) ** 2
    return math.sqrt(e / n)


#: the per-lane arrays of a batch, in the order :func:`pack_lanes` stores them:
#: the model (:class:`~beamcart.model.KernelData`, :class:`~beamcart.model.Workspace`), the
#: loop's scratch (:class:`LoopWork`), then state, derivative, sample times and samples
LANE_FIELDS = (
    ("par", 1), ("stiff", 1), ("k", 1), ("bb", 1), ("bc", 3), ("tip", 1), ("mb", 1),
    ("mc", 3), ("gb", 1), ("gc", 3),
    ("M", 2), ("f", 1), ("ph", 2), ("ev", 2), ("gv", 2),
    ("K", 2), ("ytmp", 1), ("ynew", 1), ("fnew", 1), ("scale", 1), ("Q", 2), ("acc", 1),
    ("y", 1), ("fy", 1), ("t_out", 1), ("y_out", 2),
)  # fmt: skip


def pack_lanes(lanes: list[list[np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Copy the arrays of every lane (in the order :data:`LANE_FIELDS`) into one buffer.

    One flat float64 buffer with offsets and shapes instead of lists of arrays: the compiled
    batch cuts its views from it, and nothing is compiled per batch size or per list type.

    Parameters
    ----------
    lanes : list of list of numpy.ndarray
        Per lane, the arrays of :data:`LANE_FIELDS`.

    Returns
    -------
    buf : numpy.ndarray
        All arrays, flattened, one after the other.
    off : numpy.ndarray
        ``(lanes, fields + 1)`` int64 offsets into ``buf``.
    shp : numpy.ndarray
        ``(lanes, fields, 3)`` int64 shapes (padded with 1).
    """
    nf = len(LANE_FIELDS)
    off = np.zeros((len(lanes), nf + 1), dtype=np.int64)
    shp = np.ones((len(lanes), nf, 3), dtype=np.int64)
    pos = 0
    for li, arrs in enumerate(lanes):
        for fi, ((name, nd), a) in enumerate(zip(LANE_FIELDS, arrs, strict=True)):
            if a.ndim != nd:
                raise ValueError(f"lane {li}: {name} has {a.ndim} dimensions, expected {nd}")
            off[li, fi] = pos
            shp[li, fi, :nd] = a.shape
            pos += -(-a.size // 8) * 8  # every array on a 64-byte boundary (vector loads)
        off[li, nf] = pos
    buf = _aligned_empty(pos)
    for li, arrs in enumerate(lanes):
        for fi, a in enumerate(arrs):
            buf[off[li, fi] : off[li, fi] + a.size] = a.ravel()
    return buf, off, shp


def _aligned_empty(n: int) -> np.ndarray:
    """Return an uninitialised float64 array of ``n`` elements on a 64-byte boundary."""
    raw = np.empty(n + 8)
    start = (-raw.ctypes.data % 64) // 8
    return raw[start : start + n]


@njit(cache=True)
def _v1(buf, off, shp, lane, f):
    a = off[lane, f]
    return buf[a : a + shp[lane, f, 0]]


@njit(cache=True)
def _v2(buf, off, shp, lane, f):
    a = off[lane, f]
    n0, n1 = shp[lane, f, 0], shp[lane, f, 1]
    return buf[a : a + n0 * n1].reshape((n0, n1))


@njit(cache=True)
def _v3(buf, off, shp, lane, f):
    a = off[lane, f]
    n0, n1, n2 = shp[lane, f, 0], shp[lane, f, 1], shp[lane, f, 2]
    return buf[a : a + n0 * n1 * n2].reshape((n0, n1, n2))


@njit(cache=True)
def rk_run_many(tab, opts, buf, off, shp, states, t_bounds, chunks, counters, codes):
    """Advance every lane of a batch by one :func:`rk_run` call each, in one compiled call.

    Lane ``l`` is an independent run (its own model arrays, state, adaptive steps and samples);
    lanes whose ``codes[l]`` is ``RUN_PAUSED`` are advanced until their next pause
    (``states[l, 0] + chunks[l]`` or the step budget ``counters[l, 4]``), the others are left
    alone. Each lane takes exactly the steps :func:`rk_run` takes for it alone (pauses never
    change the step sequence).

    Parameters
    ----------
    tab : LoopTableau
        The method, shared by all lanes.
    opts : numpy.ndarray
        ``(lanes, 6)``: the fields of :class:`LoopOptions` of each lane.
    buf, off, shp : numpy.ndarray
        The lanes' arrays (:func:`pack_lanes`); state, samples and scratch are updated there.
    states : numpy.ndarray
        ``(lanes, 2)``: ``[t, h]`` of each lane, updated.
    t_bounds, chunks : numpy.ndarray
        Per lane: final time, and the simulated time between pauses.
    counters : numpy.ndarray
        ``(lanes, 5)``, each row as the counters of :func:`rk_run`.
    codes : numpy.ndarray
        ``(lanes,)`` int64: ``RUN_PAUSED`` for lanes still to run; overwritten with each lane's
        result code.

    Returns
    -------
    int
        The number of lanes still paused (0: the batch is done).
    """
    # Each lane's model, scratch and state are copied out of the buffer for the call (and the
    # state copied back): rk_run is inlined here, and on views of the one buffer it ran 1.28x
    # slower than on separate arrays with the same steps and arithmetic (docs/performance.md,
    # "Batches"). The copies are ~40 kB per lane per call; the samples are written in place.
    active = 0
    for lane in range(codes.size):
        if codes[lane] != RUN_PAUSED:
            continue
        v1 = _v1
        data = KernelData(
            v1(buf, off, shp, lane, 0).copy(),
            v1(buf, off, shp, lane, 1).copy(),
            v1(buf, off, shp, lane, 2).copy(),
            v1(buf, off, shp, lane, 3).copy(),
            _v3(buf, off, shp, lane, 4).copy(),
            v1(buf, off, shp, lane, 5).copy(),
            v1(buf, off, shp, lane, 6).copy(),
            _v3(buf, off, shp, lane, 7).copy(),
            v1(buf, off, shp, lane, 8).copy(),
            _v3(buf, off, shp, lane, 9).copy(),
        )
        work = Workspace(
            _v2(buf, off, shp, lane, 10).copy(),
            v1(buf, off, shp, lane, 11).copy(),
            _v2(buf, off, shp, lane, 12).copy(),
            _v2(buf, off, shp, lane, 13).copy(),
            _v2(buf, off, shp, lane, 14).copy(),
        )
        lw = LoopWork(
            _v2(buf, off, shp, lane, 15).copy(),
            v1(buf, off, shp, lane, 16).copy(),
            v1(buf, off, shp, lane, 17).copy(),
            v1(buf, off, shp, lane, 18).copy(),
            v1(buf, off, shp, lane, 19).copy(),
            _v2(buf, off, shp, lane, 20).copy(),
            v1(buf, off, shp, lane, 21).copy(),
        )
        o = opts[lane]
        lo = LoopOptions(o[0], o[1], o[2], o[3], o[4], int(o[5]))
        st = states[lane]
        t_pause = min(st[0] + chunks[lane], t_bounds[lane])
        y_buf = v1(buf, off, shp, lane, 22)
        fy_buf = v1(buf, off, shp, lane, 23)
        y = y_buf.copy()
        fy = fy_buf.copy()
        t_out = v1(buf, off, shp, lane, 24)
        y_out = _v2(buf, off, shp, lane, 25)
        code = rk_run(
            tab, lo, data, work, lw, st, y, fy, t_bounds[lane], t_pause, t_out, y_out,
            counters[lane],
        )  # fmt: skip
        y_buf[:] = y
        fy_buf[:] = fy
        codes[lane] = code
        if code == RUN_PAUSED:
            active += 1
    return active
