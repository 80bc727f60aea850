"""Embedded Runge-Kutta pairs as data: the tableaux, their checks and SciPy's reference solvers.

Three pairs are offered (thesis sec. 1.4.2 uses the first):

* ``RKF45`` -- the textbook Runge-Kutta-Fehlberg 4(5) pair (Fehlberg 1969; e.g. Burden & Faires,
  *Numerical Analysis*, sec. 5.5): the 4th-order solution is propagated and the 5th-order one only
  estimates the error (no local extrapolation). Dense output: cubic Hermite.
* ``DOP853`` -- Dormand-Prince 8(5,3) (Hairer, Norsett & Wanner, *Solving ODEs I*, II.10), with
  its 7th-order dense output (three extra stages). Coefficients: the class attributes of SciPy's
  public ``scipy.integrate.DOP853``, the reference backend's own solver, so both backends use the
  same floats.
* ``RK45`` -- Dormand-Prince 5(4) with its quartic dense output (Shampine 1986). Coefficients:
  those of ``scipy.integrate.RK45``. It needs no code of its own in the loop: it is the proof that
  a pair is data.

A :class:`Tableau` holds everything method-specific: stages, weights, error weights, the error
exponent and the dense-output polynomial, checked against the rooted-tree order conditions. The
compiled loop (:func:`beamcart.solvers.loop.rk_run`) reads only the tableau's arrays
(:meth:`Tableau.loop_arrays`), so adding a pair needs no change to the loop. The SciPy backend
steps ``scipy.integrate``'s own solvers (:func:`scipy_solver_class`); RKF45, which SciPy does not
have, is its public ``RK45`` stepper with the tableau replaced (:class:`SciPyRKF45`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction as Fr
from typing import NamedTuple

import numpy as np
from scipy.integrate import DOP853 as _ScipyDOP853
from scipy.integrate import RK45 as _ScipyRK45

from ..core.memo import memoize

__all__ = [
    "DOP853",
    "ERROR_DOP853",
    "ERROR_RMS",
    "METHODS",
    "RK45",
    "RKF45",
    "TABLEAUX",
    "LoopTableau",
    "SciPyRKF45",
    "Tableau",
    "rooted_trees",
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


@memoize("tableaux.stability_limits", 16)  # a Tableau hashes by identity (eq=False)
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


@memoize("tableaux.loop_arrays", 16)  # a Tableau hashes by identity (eq=False)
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


@memoize("tableaux.rooted_trees", 16)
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


def _dop853_dense_P(B: np.ndarray, D: np.ndarray, total: int) -> np.ndarray:
    """DOP853's dense output (SciPy's nested form in x and 1 - x) in the power basis.

    SciPy evaluates ``y_old + F0 x + F1 x(1-x) + F2 x^2(1-x) + F3 x^2(1-x)^2 + F4 x^3(1-x)^2
    + F5 x^3(1-x)^3 + F6 x^4(1-x)^3`` with ``F0 = dy``, ``F1 = h K_0 - dy``,
    ``F2 = 2 dy - h (K_12 + K_0)``, ``F3.. = h D K``, ``dy = h b.K``: each ``F_r`` is ``h G_r.K``.
    ``B`` are the ``s`` weights, ``D`` the ``(4, total)`` dense-output coefficients of SciPy's
    ``DOP853`` (``total = s + 1 + extra stages``).
    """
    s = B.size
    b = np.zeros(total)
    b[:s] = B
    e0 = np.zeros(total)
    e0[0] = 1.0
    es = np.zeros(total)
    es[s] = 1.0
    G = [b, e0 - b, 2.0 * b - e0 - es, *np.asarray(D, dtype=float)]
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
    # Hairer, Norsett & Wanner, Solving ODEs I, II.10 (their DOP853 code), as the public class
    # attributes of scipy.integrate.DOP853 hold them: C, A and B of the 12 stages, A_EXTRA and
    # C_EXTRA of the 3 dense-output stages (rows of length 16: the 12, the FSAL stage, the 3),
    # E5 and E3 (13 each, SciPy's b - b5 and b - b3 with the FSAL stage), D (4 x 16).
    # tests/test_integrate.py checks them bit for bit against scipy's coefficient module.
    r = _ScipyDOP853
    s = r.n_stages
    return Tableau(
        "DOP853",
        r.C[:s].copy(),
        r.A[:s, :s].copy(),
        r.B.copy(),
        r.B - r.E5[:s],  # the 5th-order embedded weights (SciPy stores b - b5)
        order=8,
        error_order=7,
        dense_P=_dop853_dense_P(r.B, r.D, s + 1 + r.C_EXTRA.size),
        extra_c=r.C_EXTRA.copy(),
        extra_A=r.A_EXTRA.copy(),
        error_kind="dop853",
        error_weights=np.asarray(r.E5, dtype=float),
        error_weights2=np.asarray(r.E3, dtype=float),
    )


def _dormand_prince_54() -> Tableau:
    r = _ScipyRK45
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


class SciPyRKF45(_ScipyRK45):
    """The Fehlberg 4(5) pair as a ``scipy.integrate`` solver (cubic Hermite dense output).

    SciPy's public ``RK45`` stepper (its ``RungeKutta`` step-size control, stepping and dense
    output) with the tableau replaced by :data:`RKF45`'s: SciPy reads every method-specific
    number from these class attributes.
    """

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
    classes: dict[str, type] = {"DOP853": _ScipyDOP853, "RK45": _ScipyRK45, "RKF45": SciPyRKF45}
    if name not in classes:
        raise ValueError(f"method = {name!r} is not one of {', '.join(METHODS)}")
    return classes[name]
