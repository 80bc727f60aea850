"""Galerkin basis: clamped-free Euler-Bernoulli modes (thesis eqs. 2.33-2.36).

The mode shapes are

    phi_i(x) = cosh(k_i x) - cos(k_i x) - sigma_i (sinh(k_i x) - sin(k_i x)),
    sigma_i  = (cos k_i + cosh k_i) / (sin k_i + sinh k_i),

with ``k_i`` the roots of ``cos k cosh k = -1``. (The thesis prints ``cos k_1`` in sigma_i: a
typo.) Written this way, ``cosh - sigma sinh`` cancels catastrophically once ``k`` exceeds ~20
(all digits are lost near ``k = 36``, mode 12). We evaluate the algebraically identical form

    cosh y - sigma sinh y = e^{-y} + (1 - sigma) sinh y,
    1 - sigma = (sin k - cos k - e^{-k}) / (sin k + sinh k),

with ``sinh y / (sin k + sinh k)`` formed from ``e^{y-k}`` so that nothing overflows or cancels.
With this normalisation ``int phi_i phi_j = delta_ij``, ``int phi_i'' phi_j'' = k_i^4 delta_ij``
and ``phi_i(1) = +-2``.

Other boundary conditions can be added as further :class:`Basis` kinds: the simulation kernels
only need values and first two derivatives at a point (:func:`_mode_at`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.optimize import brentq

from .params import MAX_MODES

__all__ = ["Basis", "cantilever", "cantilever_roots"]


def cantilever_roots(n: int) -> np.ndarray:
    """First ``n`` roots of ``cos k cosh k = -1`` (clamped-free frequency equation).

    Solved as ``cos k + 1/cosh k = 0`` (same roots, no overflow), bracketed in
    ``((i - 1) pi, i pi)`` for root ``i`` and refined by Brent's method to machine precision.
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 1 <= n <= 64:
        raise ValueError(f"n = {n!r} must be an integer in [1, 64]")

    def f(k: float) -> float:
        return math.cos(k) + 1.0 / math.cosh(k)

    roots = []
    for i in range(1, int(n) + 1):
        lo = (i - 1) * math.pi + (0.5 if i == 1 else 1e-9)
        hi = i * math.pi
        roots.append(brentq(f, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200))
    return np.asarray(roots)


@njit(cache=True)
def _mode_consts(k: float) -> tuple[float, float, float, float]:
    """Per-mode constants of the stable form, ``(ek, sigma, a, den)`` (see :func:`_mode_eval`).

    ``ek = e^{-k}``, ``den = 2 e^{-k} (sin k + sinh k)``, ``sigma`` as in eq. (2.33) and
    ``a = (1 - sigma)(sin k + sinh k)``, all formed without overflow.
    """
    ek = math.exp(-k)
    sk = math.sin(k)
    ck = math.cos(k)
    den = 1.0 - ek * ek + 2.0 * sk * ek  # (sin k + sinh k) * 2 e^{-k}
    sigma = (1.0 + ek * ek + 2.0 * ck * ek) / den
    a = sk - ck - ek  # (1 - sigma) (sin k + sinh k)
    return ek, sigma, a, den


@njit(cache=True)
def _mode_eval(
    k: float, ek: float, sigma: float, a: float, den: float, x: float
) -> tuple[float, float, float]:
    """phi, phi', phi'' at ``x`` from the constants of :func:`_mode_consts`.

    Three transcendental calls: ``e^{-y}``, ``sin y``, ``cos y`` (``e^{y-k} = e^{-k} / e^{-y}``,
    a ratio of two normal numbers for every k of a 16-mode basis, so nothing overflows).
    """
    y = k * x
    ey = math.exp(-y)
    eyk = ek / ey
    eymk = ey * ek  # e^{-y-k}
    rs = (eyk - eymk) / den  # sinh y / (sin k + sinh k)
    rc = (eyk + eymk) / den  # cosh y / (sin k + sinh k)
    sy = math.sin(y)
    cy = math.cos(y)
    phi = ey + a * rs - cy + sigma * sy
    dphi = k * (-ey + a * rc + sy + sigma * cy)
    ddphi = k * k * (ey + a * rs + cy - sigma * sy)
    return phi, dphi, ddphi


@njit(cache=True)
def _mode_at(k: float, x: float) -> tuple[float, float, float]:
    """phi, phi', phi'' of the clamped-free mode with wavenumber ``k`` at ``x`` in [0, 1]."""
    ek, sigma, a, den = _mode_consts(k)
    return _mode_eval(k, ek, sigma, a, den, x)


@njit(cache=True)
def _mode_table(k: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Array (3, len(x), len(k)): phi, phi', phi'' of every mode at every point."""
    out = np.empty((3, x.size, k.size))
    for a in range(x.size):
        for i in range(k.size):
            f0, f1, f2 = _mode_at(k[i], x[a])
            out[0, a, i] = f0
            out[1, a, i] = f1
            out[2, a, i] = f2
    return out


@dataclass(frozen=True)
class Basis:
    """A set of Galerkin shape functions on ``[0, 1]``.

    Attributes
    ----------
    kind : str
        Boundary conditions; ``"clamped-free"`` is the one implemented.
    k : numpy.ndarray
        Wavenumbers ``k_i`` (eq. 2.34); the beam's own frequencies are ``k_i^2``.
    """

    kind: str
    k: np.ndarray

    @property
    def n(self) -> int:
        """Number of modes."""
        return int(self.k.size)

    def eval(self, x: float | np.ndarray, derivative: int = 0) -> np.ndarray:
        """Mode values (``derivative=0``), slopes (1) or curvatures (2) at ``x``.

        Returns an array of shape ``(n,)`` for scalar ``x`` and ``(len(x), n)`` otherwise.
        """
        if derivative not in (0, 1, 2):
            raise ValueError(f"derivative = {derivative!r} must be 0, 1 or 2")
        xa = np.asarray(x, dtype=float)
        flat = np.atleast_1d(xa).ravel()
        if not np.all(np.isfinite(flat)) or flat.min() < 0.0 or flat.max() > 1.0:
            raise ValueError("x must lie in [0, 1] (positions along the beam, units of l)")
        table = _mode_table(self.k, flat)[derivative]
        return table[0] if xa.ndim == 0 else table.reshape((*xa.shape, self.n))

    def values(self, x: float | np.ndarray) -> np.ndarray:
        """phi_i(x)."""
        return self.eval(x, 0)

    def slopes(self, x: float | np.ndarray) -> np.ndarray:
        """phi_i'(x)."""
        return self.eval(x, 1)

    def curvatures(self, x: float | np.ndarray) -> np.ndarray:
        """phi_i''(x)."""
        return self.eval(x, 2)

    def mass_matrix(self) -> np.ndarray:
        """``M_ij = int_0^1 phi_i phi_j dx = delta_ij`` (eq. 2.35, closed form)."""
        return np.eye(self.n)

    def stiffness_matrix(self) -> np.ndarray:
        """``K_ij = int_0^1 phi_i'' phi_j'' dx = k_i^4 delta_ij`` (eq. 2.36, closed form)."""
        return np.diag(self.k**4)

    def frequencies(self) -> np.ndarray:
        """Natural frequencies of the bare beam, ``k_i^2`` (rad per unit time)."""
        return self.k**2


def cantilever(n: int) -> Basis:
    """Clamped-free basis with ``n`` modes, ``1 <= n <= 16``."""
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 1 <= n <= MAX_MODES:
        raise ValueError(f"n_modes = {n!r} must be an integer in [1, {MAX_MODES}]")
    return Basis(kind="clamped-free", k=cantilever_roots(int(n)))
