"""Exact solutions used as checks of the Galerkin model (docs/validation.md).

* :func:`exact_point_mass_frequencies`: clamped-free Euler-Bernoulli beam carrying a rigid point
  mass ``m`` at ``x = s`` (two-segment transfer solution; e.g. Laura, Pombo & Susemihl, J. Sound
  Vib. 37 (1974) for the tip case);
* :func:`exact_tip_spring_mass_frequencies`: the same beam with a spring-mass at the tip;
* :func:`galerkin_point_mass_frequencies`: the n-mode Rayleigh-Ritz approximation of the first,
  which must converge to it from above.

Classical tuned-mass-damper (TMD) results, the limits the design module is checked against
(``docs/design.md``, "Classical limits"). All are for an undamped primary (mass ``M_1``,
stiffness ``K_1``, frequency ``omega_1``) with an absorber of mass ``mu M_1``, frequency
``f omega_1`` and viscous damping ratio ``zeta = c / (2 mu M_1 f omega_1)``, excited by a
harmonic force on the primary; ``g = omega / omega_1``:

* :func:`tmd_receptance`: the primary's displacement per static deflection ``F / K_1``
  (Den Hartog, *Mechanical Vibrations*, 4th ed., McGraw-Hill 1956, ch. 3);
* :func:`den_hartog_fixed_points`, :func:`den_hartog_tuning`: the two frequencies where
  ``|H|`` does not depend on ``zeta``, and the fixed-point tuning ``f = 1 / (1 + mu)``,
  ``zeta = sqrt(3 mu / (8 (1 + mu)^3))`` (same source; Brock's approximate average);
* :func:`hinf_optimum`: the exact H-infinity optimum (minimum of the maximum of ``|H|``),
  Nishihara & Asami, J. Vib. Acoust. 124(4) (2002) 576-582;
* :func:`max_damping_tuning`: the tuning that maximises the smallest modal damping ratio
  (the two pole pairs coalesce), derived in ``docs/design.md``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg
from scipy.optimize import brentq

from ..model.basis import cantilever
from ..model.params import check_real

__all__ = [
    "den_hartog_fixed_points",
    "den_hartog_tuning",
    "exact_point_mass_frequencies",
    "exact_tip_spring_mass_frequencies",
    "galerkin_point_mass_frequencies",
    "hinf_optimum",
    "max_damping_tuning",
    "tmd_receptance",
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


def _check_mu(mu: Any) -> float:
    return check_real("mu", mu, lo=0.0, lo_open=True, hi=100.0)


def tmd_receptance(g: Any, f: float, zeta: float, mu: float) -> np.ndarray:
    """Complex receptance of the primary of a classical TMD, per static deflection ``F / K_1``.

    With ``e^{i omega t}`` time dependence (Den Hartog 1956, ch. 3):

        H(g) = (f^2 - g^2 + 2 i zeta f g)
               / ((1 - g^2)(f^2 - g^2) - mu f^2 g^2 + 2 i zeta f g (1 - g^2 - mu g^2)).

    Parameters
    ----------
    g : array_like
        Forcing frequency over the primary's frequency, ``omega / omega_1``, >= 0.
    f : float
        Tuning ratio ``omega_a / omega_1``, > 0.
    zeta : float
        Absorber damping ratio ``c / (2 m_a omega_a)``, >= 0.
    mu : float
        Mass ratio ``m_a / M_1``, in (0, 100].

    Returns
    -------
    numpy.ndarray
        Complex, the shape of ``g``.
    """
    f = check_real("f", f, lo=0.0, lo_open=True)
    zeta = check_real("zeta", zeta, lo=0.0)
    mu = _check_mu(mu)
    g = np.asarray(g, dtype=float)
    if not np.all(np.isfinite(g) & (g >= 0)):
        raise ValueError("g must be finite and >= 0")
    c = 2j * zeta * f * g
    num = f * f - g * g + c
    den = (1 - g * g) * (f * f - g * g) - mu * f * f * g * g + c * (1 - g * g - mu * g * g)
    return num / den


def den_hartog_fixed_points(mu: float, f: float) -> tuple[float, float]:
    """Return the fixed points ``g_P < g_Q``, where ``|H|`` does not depend on the damping.

    For :func:`tmd_receptance` they are the positive roots of
    ``(2 + mu) g^4 - 2 (1 + (1 + mu) f^2) g^2 + 2 f^2 = 0`` (equate ``|H|`` at ``zeta = 0``
    and ``zeta -> inf``); there ``|H| = 1 / |1 - (1 + mu) g^2|``.

    Parameters
    ----------
    mu : float
        Mass ratio, in (0, 100].
    f : float
        Tuning ratio, > 0.

    Returns
    -------
    (float, float)
    """
    mu = _check_mu(mu)
    f = check_real("f", f, lo=0.0, lo_open=True)
    a, b, c = 2.0 + mu, -2.0 * (1.0 + (1.0 + mu) * f * f), 2.0 * f * f
    disc = math.sqrt(b * b - 4 * a * c)
    # the smaller root without cancellation: c / (a * larger)
    big = (-b + disc) / (2 * a)
    return math.sqrt(c / (a * big)), math.sqrt(big)


def den_hartog_tuning(mu: float) -> tuple[float, float]:
    """Den Hartog's fixed-point tuning ``(f, zeta)`` for mass ratio ``mu``.

    ``f = 1 / (1 + mu)`` makes the two fixed points equally high (``|H| = sqrt(1 + 2 / mu)``,
    exact); ``zeta = sqrt(3 mu / (8 (1 + mu)^3))`` is Brock's (1946) average of the squared
    damping ratios that make the curve horizontal at one or the other fixed point, an
    approximation of those (Den Hartog 1956, ch. 3).

    Parameters
    ----------
    mu : float
        Mass ratio, in (0, 100].

    Returns
    -------
    (float, float)
    """
    mu = _check_mu(mu)
    return 1.0 / (1.0 + mu), math.sqrt(3.0 * mu / (8.0 * (1.0 + mu) ** 3))


def hinf_optimum(mu: float) -> tuple[float, float, float]:
    """Exact H-infinity optimum ``(f, zeta, peak)`` of a TMD on an undamped primary.

    Nishihara & Asami, "Closed-form solutions to the exact optimizations of dynamic vibration
    absorbers (minimizations of the maximum amplitude magnification factors)", J. Vib. Acoust.
    124(4) (2002) 576-582, for force excitation and the primary's displacement:

        f    = 2 / (1 + mu) sqrt(2 (16 + 23 mu + 9 mu^2 + 2 (2 + mu) sqrt(4 + 3 mu))
                                 / (3 (64 + 80 mu + 27 mu^2)))
        zeta = 1/4 sqrt((8 + 9 mu - 4 sqrt(4 + 3 mu)) / (1 + mu))
        peak^2 = ((8 + 9 mu)^2 (16 + 9 mu) - 128 (4 + 3 mu)^(3/2)) / (27 mu^2 (32 + 27 mu))

    The two resonance peaks are then equal. ``f`` and ``zeta`` are the paper's result as quoted
    from memory (its text was not at hand); the tests, not the citation, establish them. The
    expression for the peak was identified here
    from the paper's (f, zeta) (an exact algebraic number; ``tests/test_references.py``
    evaluates the peaks at (f, zeta) and checks equality, the formula and local optimality).

    Parameters
    ----------
    mu : float
        Mass ratio, in (0, 100].

    Returns
    -------
    (float, float, float)
        Tuning ratio, damping ratio and the minimal maximum of ``|H|`` (per ``F / K_1``).
    """
    mu = _check_mu(mu)
    r = math.sqrt(4.0 + 3.0 * mu)
    f = (2.0 / (1.0 + mu)) * math.sqrt(
        2.0
        * (16.0 + 23.0 * mu + 9.0 * mu**2 + 2.0 * (2.0 + mu) * r)
        / (3.0 * (64.0 + 80.0 * mu + 27.0 * mu**2))
    )
    zeta = 0.25 * math.sqrt((8.0 + 9.0 * mu - 4.0 * r) / (1.0 + mu))
    peak2 = ((8.0 + 9.0 * mu) ** 2 * (16.0 + 9.0 * mu) - 128.0 * r**3) / (
        27.0 * mu**2 * (32.0 + 27.0 * mu)
    )
    return f, zeta, math.sqrt(peak2)


def max_damping_tuning(mu: float) -> tuple[float, float, float]:
    """Tuning ``(f, zeta, zeta_modal)`` that maximises the smallest modal damping ratio.

    The characteristic polynomial of the TMD on an undamped primary (time in ``1/omega_1``) is
    ``l^4 + 2 zeta f (1 + mu) l^3 + (1 + (1 + mu) f^2) l^2 + 2 zeta f l + f^2``. Both pole
    pairs get the same damping ratio ``xi`` and frequency ``w`` when it equals
    ``(l^2 + 2 xi w l + w^2)^2``; matching coefficients gives ``w^2 = f``,
    ``f = 1 / (1 + mu)``, ``zeta = sqrt(mu / (1 + mu))`` and ``xi = sqrt(mu) / 2``
    (derivation in ``docs/design.md``; checked with SymPy and by optimisation in the tests).

    Parameters
    ----------
    mu : float
        Mass ratio, in (0, 100].

    Returns
    -------
    (float, float, float)
        Tuning ratio, absorber damping ratio and the common modal damping ratio.
    """
    mu = _check_mu(mu)
    return 1.0 / (1.0 + mu), math.sqrt(mu / (1.0 + mu)), 0.5 * math.sqrt(mu)
