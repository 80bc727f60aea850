"""Exact solutions used as checks of the Galerkin model (docs/validation.md).

* :func:`exact_point_mass_frequencies`: clamped-free Euler-Bernoulli beam carrying a rigid point
  mass ``m`` at ``x = s`` (two-segment transfer solution; e.g. Laura, Pombo & Susemihl, J. Sound
  Vib. 37 (1974) for the tip case);
* :func:`exact_tip_spring_mass_frequencies`: the same beam with a spring-mass at the tip;
* :func:`galerkin_point_mass_frequencies`: the n-mode Rayleigh-Ritz approximation of the first,
  which must converge to it from above.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg
from scipy.optimize import brentq

from .basis import cantilever
from .params import check_real

__all__ = [
    "exact_point_mass_frequencies",
    "exact_tip_spring_mass_frequencies",
    "galerkin_point_mass_frequencies",
]


def _point_mass_det(beta: float, m: float, s: float) -> float:
    """Frequency determinant of a clamped-free beam with a rigid point mass m at x = s.

    Segment [0, s]: W = A (cosh bx - cos bx) + B (sinh bx - sin bx) (clamped end built in).
    Segment [s, 1], in xi = 1 - x: W = C (cosh b xi + cos b xi) + D (sinh b xi + sin b xi)
    (free end: W'' = W''' = 0 built in). At x = s: W, W', W'' continuous and
    W'''(s+) - W'''(s-) = m omega^2 W(s) with omega = b^2 (from W'''' = omega^2 (1 + m delta) W).
    Rows are scaled by powers of b and by e^{-b} so the determinant stays O(1).
    """
    b = beta
    x = b * s
    xi = b * (1.0 - s)
    ch, sh, c, sn = math.cosh(x), math.sinh(x), math.cos(x), math.sin(x)
    chx, shx, cx, sx = math.cosh(xi), math.sinh(xi), math.cos(xi), math.sin(xi)
    # left functions and derivatives d^k/dx^k divided by b^k
    L = np.array([[ch - c, sh - sn], [sh + sn, ch - c], [ch + c, sh + sn], [sh - sn, ch + c]])
    # right functions: d/dx = -d/dxi
    R = np.array(
        [
            [chx + cx, shx + sx],
            [-(shx - sx), -(chx + cx)],
            [chx - cx, shx - sx],
            [-(shx + sx), -(chx - cx)],
        ]
    )
    A = np.zeros((4, 4))
    A[0, :2], A[0, 2:] = L[0], -R[0]
    A[1, :2], A[1, 2:] = L[1], -R[1]
    A[2, :2], A[2, 2:] = L[2], -R[2]
    # jump: b^3 (R3 - L3) = m b^4 W(s)  ->  (R3 - L3) - m b L0 = 0
    A[3, :2] = -L[3] - m * b * L[0]
    A[3, 2:] = R[3]
    return float(np.linalg.det(A) * math.exp(-b))


def _roots_by_scan(fun: Any, count: int, hi: float) -> np.ndarray:
    grid = np.linspace(1e-3, hi, int(hi * 400))
    vals = np.array([fun(g) for g in grid])
    roots = []
    for i in np.flatnonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0):
        roots.append(brentq(fun, grid[i], grid[i + 1], xtol=1e-15, rtol=4 * np.finfo(float).eps))
        if len(roots) == count:
            break
    if len(roots) < count:
        raise ValueError(f"found only {len(roots)} of {count} roots below beta = {hi:g}")
    return np.asarray(roots)


def exact_point_mass_frequencies(m: float, s: float, count: int = 4) -> np.ndarray:
    """Exact frequencies ``omega = beta^2`` of a clamped-free beam carrying a rigid point mass.

    Nondimensional (eq. 2.1): ``m`` is the mass ratio, ``s`` its position. For ``s = 1`` this
    reduces to the classic ``1 + cos b cosh b + m b (cos b sinh b - sin b cosh b) = 0``.
    """
    m = check_real("m", m, lo=0.0)
    s = check_real("s", s, lo=0.0, hi=1.0)
    return _roots_by_scan(lambda b: _point_mass_det(b, m, s), count, 3.2 * count + 2) ** 2


def exact_tip_spring_mass_frequencies(m: float, omega_q: float, count: int = 4) -> np.ndarray:
    """Exact frequencies of a clamped-free beam with a spring-mass (2-DOF) attached at the tip.

    The mass on its spring acts on the tip as a frequency-dependent mass
    ``m omega_q^2 / (omega_q^2 - omega^2)``; clearing the pole gives
    ``(omega_q^2 - b^4)(1 + cos b cosh b) + m omega_q^2 b (cos b sinh b - sin b cosh b) = 0``.
    """
    m = check_real("m", m, lo=0.0)
    wq2 = check_real("omega_q", omega_q, lo=0.0, lo_open=True) ** 2

    def g(b: float) -> float:
        e = math.exp(-b)  # scale: cosh, sinh ~ e^b / 2
        ch, sh = 0.5 * (1 + e * e), 0.5 * (1 - e * e)  # cosh b e^-b, sinh b e^-b
        return (
            (wq2 - b**4) * (e + math.cos(b) * ch)
            + m * wq2 * b * (math.cos(b) * sh - math.sin(b) * ch)
        ) / (1.0 + b**4)

    return _roots_by_scan(g, count, 3.2 * count + 2 + math.sqrt(math.sqrt(wq2))) ** 2


def galerkin_point_mass_frequencies(m: float, s: float, n: int) -> np.ndarray:
    """Galerkin (n clamped-free modes) frequencies of the beam with a rigid point mass at s.

    ``K a = omega^2 (I + m phi phi^T) a``: the beam block of :func:`linear_matrices` with the
    mass rigidly attached (Rayleigh-Ritz, so these are upper bounds).
    """
    b = cantilever(n)
    phi = b.values(s)
    w2 = scipy.linalg.eigh(
        b.stiffness_matrix(), b.mass_matrix() + m * np.outer(phi, phi), eigvals_only=True
    )
    return np.sqrt(w2)
