"""Galerkin bases: Euler-Bernoulli modes for four supports (thesis eqs. 2.33-2.36 and beyond).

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

**The supports.** Which modes a support has is its entry in
:data:`beamcart.model.supports.SUPPORTS`; its :attr:`~beamcart.model.supports.Support.modes`
names a family of :data:`MODE_SHAPES` (:class:`ModeShapes`: root finding, range, evaluation,
the closed-form constants when clamped at ``x = 0``). :func:`make_basis` and :class:`Basis`
look both up; there is no chain of cases on the support's name.

**The basis seam.** The simulation kernel needs, of a basis, the values and first two
derivatives of its modes at a point and the diagonal of its stiffness matrix (the modes must be
orthonormal, ``int phi_i phi_j = delta_ij``, as eq. 2.35). Anything with that interface
(:class:`ModeBasis`) can be handed to :func:`beamcart.simulate`. The modes clamped at ``x = 0``
(:data:`CLOSED_FORM`) are evaluated in closed form inside the compiled kernel
(:func:`mode_eval`); any other basis is tabulated once into piecewise quintic Hermite
polynomials (:class:`TabulatedBasis`, values and two derivatives exact at the nodes) that the
same compiled routine evaluates as it evaluates s(t).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numba import njit
from scipy.optimize import brentq

from .params import MAX_MODES, System
from .piecewise import pp_table
from .supports import allowing, support

__all__ = [
    "CLOSED_FORM",
    "MAX_SINES",
    "MODE_SHAPES",
    "Basis",
    "ModeBasis",
    "ModeShapes",
    "TabulatedBasis",
    "basis_for",
    "beam_field",
    "cantilever",
    "cantilever_roots",
    "clamped_clamped",
    "clamped_consts",
    "clamped_pinned",
    "closed_form_kinds",
    "make_basis",
    "mode_integrals",
    "mode_shapes",
    "pinned_pinned",
    "roots",
    "tabulate",
]

#: Largest number of pinned-pinned (sine) modes :func:`pinned_pinned` builds.
MAX_SINES = 1024
#: Largest number of roots the clamped kinds' frequency equations are solved for.
_MAX_ROOTS = 64


@runtime_checkable
class ModeBasis(Protocol):
    """What the simulation kernel needs of a Galerkin basis on ``[0, 1]``.

    The modes must be orthonormal (``int_0^1 phi_i phi_j dx = delta_ij``) and their stiffness
    matrix diagonal (``int_0^1 phi_i'' phi_j'' dx = K_i delta_ij``), as the eigenfunctions of
    any self-adjoint beam problem are.
    """

    @property
    def n(self) -> int:
        """Number of modes."""
        ...

    def eval(self, x: float | np.ndarray, derivative: int = 0) -> np.ndarray:
        """``phi_i`` (``derivative=0``), ``phi_i'`` (1) or ``phi_i''`` (2) at ``x``."""
        ...

    def stiffness(self) -> np.ndarray:
        """Diagonal ``K_i`` of the stiffness matrix (``k_i^4`` for a uniform beam)."""
        ...


def cantilever_roots(n: int) -> np.ndarray:
    """First ``n`` roots of ``cos k cosh k = -1`` (clamped-free frequency equation).

    Solved as ``cos k + 1/cosh k = 0`` (same roots, no overflow), bracketed in
    ``((i - 1) pi, i pi)`` for root ``i`` and refined by Brent's method to machine precision.

    Parameters
    ----------
    n : int
        Number of roots, 1..64.

    Returns
    -------
    numpy.ndarray
        The wavenumbers ``k_1 < ... < k_n`` (eq. 2.34), shape ``(n,)``.

    Raises
    ------
    ValueError
        If ``n`` is not an integer in [1, 64].
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 1 <= n <= _MAX_ROOTS:
        raise ValueError(f"n = {n!r} must be an integer in [1, {_MAX_ROOTS}]")

    def f(k: float) -> float:
        return math.cos(k) + 1.0 / math.cosh(k)

    roots = []
    for i in range(1, int(n) + 1):
        lo = (i - 1) * math.pi + (0.5 if i == 1 else 1e-9)
        hi = i * math.pi
        roots.append(brentq(f, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200))
    return np.asarray(roots)


def _bracketed_roots(f: Callable[[float], float], width: float, n: int) -> np.ndarray:
    """Root ``i`` of ``f`` in ``(i pi, i pi + width)``, ``i = 1..n``, by Brent's method."""
    out = [
        brentq(f, i * math.pi, i * math.pi + width, xtol=1e-15, rtol=4 * np.finfo(float).eps)
        for i in range(1, n + 1)
    ]
    return np.asarray(out)


def _clamped_clamped_roots(n: int) -> np.ndarray:
    """``cos k - 1/cosh k = 0`` (``cos k cosh k = 1``), root ``i`` in ``(i pi, (i + 1) pi)``."""

    def f(k: float) -> float:
        return math.cos(k) - 1.0 / math.cosh(k)

    return _bracketed_roots(f, math.pi, n)


def _clamped_pinned_roots(n: int) -> np.ndarray:
    """``sin k - cos k tanh k = 0`` (``tan k = tanh k``), root ``i`` in ``(i pi, (i + 1/2) pi)``."""

    def f(k: float) -> float:
        return math.sin(k) - math.cos(k) * math.tanh(k)

    return _bracketed_roots(f, 0.5 * math.pi, n)


def _sine_roots(n: int) -> np.ndarray:
    """``k_i = i pi`` exactly (``sin k = 0``)."""
    return np.pi * np.arange(1, n + 1, dtype=float)


def roots(boundary: str, n: int) -> np.ndarray:
    """First ``n`` wavenumbers ``k_i`` of a uniform beam with the given supports.

    Solved, not tabulated, by Brent's method to machine precision, in a form that does not
    overflow (the :attr:`ModeShapes.roots` of the support's modes):

    * ``"clamped-free"``: ``cos k + 1/cosh k = 0`` (:func:`cantilever_roots`);
    * ``"clamped-clamped"``: ``cos k - 1/cosh k = 0`` (``cos k cosh k = 1``), root ``i`` in
      ``(i pi, (i + 1) pi)``;
    * ``"clamped-pinned"``: ``sin k - cos k tanh k = 0`` (``tan k = tanh k``), root ``i`` in
      ``(i pi, (i + 1/2) pi)``;
    * ``"pinned-pinned"``: ``k_i = i pi`` exactly.

    Parameters
    ----------
    boundary : str
        One of :data:`beamcart.model.supports.SUPPORTS`.
    n : int
        Number of roots, 1..:attr:`ModeShapes.max_roots` (64; :data:`MAX_SINES` for
        ``"pinned-pinned"``).

    Returns
    -------
    numpy.ndarray
        ``k_1 < ... < k_n``, shape ``(n,)``; the bare-beam frequencies are ``k_i^2``.

    Raises
    ------
    ValueError
        If ``boundary`` is unknown or ``n`` is out of range.
    """
    shapes = mode_shapes(boundary)
    top = shapes.max_roots
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 1 <= n <= top:
        raise ValueError(f"n = {n!r} must be an integer in [1, {top}]")
    return shapes.roots(int(n))


def _held_consts(k: float) -> tuple[float, float, float, float, float]:
    """``(ek, sk, ck, den, sigma)`` of a beam clamped at 0 and held (clamped or pinned) at 1."""
    ek = math.exp(-k)
    sk, ck = math.sin(k), math.cos(k)
    den = 1.0 - ek * ek - 2.0 * sk * ek  # (sinh k - sin k) * 2 e^{-k}
    sigma = (1.0 + ek * ek - 2.0 * ck * ek) / den
    return ek, sk, ck, den, sigma


def _clamped_clamped_consts(k: float) -> tuple[float, float, float, float]:
    """:func:`mode_eval` constants of the clamped-clamped mode: ``a = cos k - sin k - e^{-k}``."""
    ek, sk, ck, den, sigma = _held_consts(k)
    return ek, sigma, ck - sk - ek, den


def _clamped_pinned_consts(k: float) -> tuple[float, float, float, float]:
    """:func:`mode_eval` constants of the clamped-pinned mode (``a`` from ``tan k = tanh k``).

    ``cos k - sin k = cos k (1 - tanh k)``, so ``a = 2 cos k e^{-2k} / (1 + e^{-2k}) - e^{-k}``.
    """
    ek, _sk, ck, den, sigma = _held_consts(k)
    return ek, sigma, 2.0 * ck * ek * ek / (1.0 + ek * ek) - ek, den


def closed_form_kinds() -> tuple[str, ...]:
    """Names of the supports whose modes the kernel evaluates in closed form (:func:`mode_eval`).

    Read from :data:`beamcart.model.supports.SUPPORTS` and :data:`MODE_SHAPES` when called
    (:data:`CLOSED_FORM` is the same at import).

    Returns
    -------
    tuple of str
    """
    return allowing(lambda s: s.modes in MODE_SHAPES and MODE_SHAPES[s.modes].consts is not None)


def clamped_consts(boundary: str, k: float) -> tuple[float, float, float, float]:
    """Constants ``(ek, sigma, a, den)`` of :func:`mode_eval` for a beam clamped at ``x = 0``.

    ``"clamped-free"`` is :func:`mode_consts`. For ``"clamped-clamped"`` and ``"clamped-pinned"``
    (``sigma = (cosh k - cos k) / (sinh k - sin k)``) ``den = 2 e^{-k} (sinh k - sin k)`` and
    ``a = (1 - sigma)(sinh k - sin k) = cos k - sin k - e^{-k}``, with ``cos k - sin k`` taken
    from the frequency equation for the clamped-pinned beam (see the module docstring). The
    :attr:`ModeShapes.consts` of the support's modes.

    Parameters
    ----------
    boundary : str
        One of :data:`CLOSED_FORM`.
    k : float
        A root of the boundary's frequency equation (:func:`roots`), > 0.

    Returns
    -------
    ek, sigma, a, den : float

    Raises
    ------
    ValueError
        If ``boundary`` is not one of :data:`CLOSED_FORM`.
    """
    consts = mode_shapes(boundary).consts if boundary in closed_form_kinds() else None
    if consts is None:
        raise ValueError(
            f"boundary = {boundary!r} has no closed form; one of {closed_form_kinds()}"
        )
    return consts(float(k))


@njit(cache=True)
def mode_consts(k: float) -> tuple[float, float, float, float]:
    """Per-mode constants of the stable form, ``(ek, sigma, a, den)`` (see :func:`mode_eval`).

    ``ek = e^{-k}``, ``den = 2 e^{-k} (sin k + sinh k)``, ``sigma`` as in eq. (2.33) and
    ``a = (1 - sigma)(sin k + sinh k)``, all formed without overflow. Numba-compiled.

    Parameters
    ----------
    k : float
        Wavenumber ``k_i`` of the mode (a root of ``cos k cosh k = -1``, eq. 2.34), > 0.

    Returns
    -------
    ek, sigma, a, den : float
        The constants above, in the order :func:`mode_eval` takes them.
    """
    ek = math.exp(-k)
    sk = math.sin(k)
    ck = math.cos(k)
    den = 1.0 - ek * ek + 2.0 * sk * ek  # (sin k + sinh k) * 2 e^{-k}
    sigma = (1.0 + ek * ek + 2.0 * ck * ek) / den
    a = sk - ck - ek  # (1 - sigma) (sin k + sinh k)
    return ek, sigma, a, den


@njit(cache=True, inline="always")
def mode_eval(
    k: float, ek: float, sigma: float, a: float, den: float, x: float
) -> tuple[float, float, float]:
    """phi, phi', phi'' at ``x`` from the constants of :func:`mode_consts`.

    Three transcendental calls: ``e^{-y}``, ``sin y``, ``cos y`` (``e^{y-k} = e^{-k} / e^{-y}``,
    a ratio of two normal numbers for every k of a 16-mode basis, so nothing overflows).
    Numba-compiled.

    Parameters
    ----------
    k : float
        Wavenumber of the mode.
    ek, sigma, a, den : float
        Its constants from :func:`mode_consts`.
    x : float
        Position along the beam, in [0, 1] (units of l); ``y = k x``.

    Returns
    -------
    phi, dphi, ddphi : float
        The mode shape (eq. 2.33) and its first and second derivatives with respect to x.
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
def mode_at(k: float, x: float) -> tuple[float, float, float]:
    """Evaluate phi, phi', phi'' of the clamped-free mode with wavenumber ``k`` at ``x``.

    Numba-compiled: :func:`mode_consts` followed by :func:`mode_eval`.

    Parameters
    ----------
    k : float
        Wavenumber of the mode (eq. 2.34).
    x : float
        Position along the beam, in [0, 1] (units of l).

    Returns
    -------
    phi, dphi, ddphi : float
        The mode shape (eq. 2.33) and its first and second derivatives with respect to x.
    """
    ek, sigma, a, den = mode_consts(k)
    return mode_eval(k, ek, sigma, a, den, x)


@njit(cache=True)
def mode_table(k: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Tabulate phi, phi', phi'' of every clamped-free mode at every point.

    Numba-compiled; no range check on ``x`` (:meth:`Basis.eval` does it).

    Parameters
    ----------
    k : numpy.ndarray
        Wavenumbers of the modes, shape ``(n,)``.
    x : numpy.ndarray
        Positions along the beam, 1-d, in [0, 1] (units of l).

    Returns
    -------
    numpy.ndarray
        Shape ``(3, len(x), len(k))``: values, slopes and curvatures.
    """
    out = np.empty((3, x.size, k.size))
    for a in range(x.size):
        for i in range(k.size):
            f0, f1, f2 = mode_at(k[i], x[a])
            out[0, a, i] = f0
            out[1, a, i] = f1
            out[2, a, i] = f2
    return out


@njit(cache=True)
def consts_table(k: np.ndarray, consts: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Tabulate phi, phi', phi'' of modes given by their :func:`mode_eval` constants.

    Numba-compiled; no range check on ``x``.

    Parameters
    ----------
    k : numpy.ndarray
        Wavenumbers, shape ``(n,)``.
    consts : numpy.ndarray
        ``(n, 4)``: ``(ek, sigma, a, den)`` per mode (:func:`clamped_consts`).
    x : numpy.ndarray
        Positions along the beam, 1-d, in [0, 1] (units of l).

    Returns
    -------
    numpy.ndarray
        Shape ``(3, len(x), len(k))``: values, slopes and curvatures.
    """
    out = np.empty((3, x.size, k.size))
    for a in range(x.size):
        for i in range(k.size):
            c = consts[i]
            f0, f1, f2 = mode_eval(k[i], c[0], c[1], c[2], c[3], x[a])
            out[0, a, i] = f0
            out[1, a, i] = f1
            out[2, a, i] = f2
    return out


def _cantilever_table(b: Basis, x: np.ndarray) -> np.ndarray:
    """phi, phi', phi'' of the clamped-free modes (:func:`mode_table`)."""
    return mode_table(b.k, x)


def _clamped_table(b: Basis, x: np.ndarray) -> np.ndarray:
    """phi, phi', phi'' of clamped-at-0 modes from their constants (:func:`consts_table`)."""
    return consts_table(b.k, b.constants(), x)


def _sine_table(b: Basis, x: np.ndarray) -> np.ndarray:
    """phi, phi', phi'' of ``sqrt(2) sin(k x)`` at every point, shape ``(3, len(x), n)``."""
    k = b.k
    y = np.outer(x, k)
    s, c = math.sqrt(2.0) * np.sin(y), math.sqrt(2.0) * np.cos(y)
    return np.stack([s, c * k, -s * k**2])


def _clamped_third(b: Basis, x: np.ndarray) -> np.ndarray:
    """phi^(3) of clamped-at-0 modes, shape ``(1, len(x), n)`` (the stable form)."""
    k = b.k
    y = np.outer(x, k)
    ek, sigma, a, den = b.constants().T
    ey = np.exp(-y)
    rc = (ek / ey + ey * ek) / den  # cosh y / (sinh k -+ sin k)
    return (k**3 * (-ey + a * rc - np.sin(y) - sigma * np.cos(y)))[None]


def _sine_third(b: Basis, x: np.ndarray) -> np.ndarray:
    """phi^(3) of ``sqrt(2) sin(k x)``, shape ``(1, len(x), n)``."""
    k = b.k
    return (-math.sqrt(2.0) * np.cos(np.outer(x, k)) * k**3)[None]


def _eval_at(
    x: float | np.ndarray,
    derivative: int,
    n: int,
    table: Callable[[np.ndarray], np.ndarray],
    top: int = 2,
) -> np.ndarray:
    """Check ``x`` and ``derivative`` (0..top) and look the values up in ``table(flat)``.

    ``table`` gives ``(3, len(flat), n)`` values indexed by the derivative, or, for
    ``derivative = 3``, ``(1, len(flat), n)``.
    """
    if derivative not in range(top + 1):
        raise ValueError(f"derivative = {derivative!r} must be one of {list(range(top + 1))}")
    xa = np.asarray(x, dtype=float)
    flat = np.atleast_1d(xa).ravel()
    if flat.size == 0:
        raise ValueError("x is empty: give at least one position along the beam")
    if not np.all(np.isfinite(flat)) or flat.min() < 0.0 or flat.max() > 1.0:
        raise ValueError("x must lie in [0, 1] (positions along the beam, units of l)")
    values = table(flat)[derivative if derivative < 3 else 0]
    return values[0] if xa.ndim == 0 else values.reshape((*xa.shape, n))


@dataclass(frozen=True)
class Basis:
    """A set of Galerkin shape functions on ``[0, 1]``.

    Attributes
    ----------
    kind : str
        Boundary conditions, one of :data:`beamcart.model.supports.SUPPORTS` (its entry's
        :data:`MODE_SHAPES` family evaluates the modes).
    k : numpy.ndarray
        Wavenumbers ``k_i`` (eq. 2.34 for the cantilever, :func:`roots` for every kind); the
        beam's own frequencies are ``k_i^2``.
    """

    kind: str
    k: np.ndarray

    @property
    def n(self) -> int:
        """Number of modes."""
        return int(self.k.size)

    def eval(self, x: float | np.ndarray, derivative: int = 0) -> np.ndarray:
        """Evaluate mode values (``derivative=0``), slopes (1), curvatures (2) or phi^(3) (3).

        Parameters
        ----------
        x : float or numpy.ndarray
            Position(s) along the beam, in [0, 1] (units of l).
        derivative : {0, 1, 2, 3}
            Order of the derivative with respect to x (3 gives the shear; the kernel does not
            need it and it is not part of the :class:`ModeBasis` seam).

        Returns
        -------
        numpy.ndarray
            Shape ``(n,)`` for scalar ``x``, ``x.shape + (n,)`` otherwise.

        Raises
        ------
        ValueError
            If ``derivative`` is not 0..3, or ``x`` is not finite or leaves [0, 1].
        """
        shapes = mode_shapes(self.kind)
        if derivative == 3:
            return _eval_at(x, 3, self.n, lambda flat: shapes.third(self, flat), top=3)
        return _eval_at(x, derivative, self.n, lambda flat: shapes.table(self, flat))

    @property
    def closed_form(self) -> bool:
        """Whether the kernel evaluates these modes in closed form (:func:`mode_eval`)."""
        return self.kind in closed_form_kinds()

    def constants(self) -> np.ndarray:
        """``(n, 4)`` constants ``(ek, sigma, a, den)`` of :func:`mode_eval`, per mode.

        Returns
        -------
        numpy.ndarray

        Raises
        ------
        ValueError
            For a kind without that closed form (``"pinned-pinned"``: plain sines).
        """
        return np.array([clamped_consts(self.kind, float(ki)) for ki in self.k]).reshape(-1, 4)

    def values(self, x: float | np.ndarray) -> np.ndarray:
        """phi_i(x)."""
        return self.eval(x, 0)

    def slopes(self, x: float | np.ndarray) -> np.ndarray:
        """phi_i'(x)."""
        return self.eval(x, 1)

    def curvatures(self, x: float | np.ndarray) -> np.ndarray:
        """phi_i''(x)."""
        return self.eval(x, 2)

    def stiffness(self) -> np.ndarray:
        """Diagonal of the stiffness matrix, ``k_i^4`` (eq. 2.36)."""
        return self.k**4

    def mass_matrix(self) -> np.ndarray:
        """``M_ij = int_0^1 phi_i phi_j dx = delta_ij`` (eq. 2.35, closed form)."""
        return np.eye(self.n)

    def stiffness_matrix(self) -> np.ndarray:
        """``K_ij = int_0^1 phi_i'' phi_j'' dx = k_i^4 delta_ij`` (eq. 2.36, closed form)."""
        return np.diag(self.k**4)

    def frequencies(self) -> np.ndarray:
        """Natural frequencies of the bare beam, ``k_i^2`` (rad per unit time)."""
        return self.k**2


@dataclass(frozen=True, kw_only=True)
class ModeShapes:
    """A family of mode shapes: how the modes of one kind of support are found and evaluated.

    :attr:`beamcart.model.supports.Support.modes` names one of :data:`MODE_SHAPES`; a new
    support whose modes are one of these is a registry entry alone.

    Parameters
    ----------
    roots : callable
        ``n -> k`` (shape ``(n,)``): the first ``n`` wavenumbers, ``1 <= n <= max_roots``.
    max_roots : int
        Largest ``n`` :func:`roots` solves for.
    max_modes : int
        Largest number of modes :func:`make_basis` builds (the tested range).
    table : callable
        ``(basis, x) -> (3, len(x), n)``: phi, phi', phi'' of every mode at the points ``x``.
    third : callable
        ``(basis, x) -> (1, len(x), n)``: phi^(3).
    consts : callable, optional
        ``k -> (ek, sigma, a, den)``, the :func:`mode_eval` constants of a mode clamped at
        ``x = 0``: the kernel then evaluates the modes in closed form. None: tabulated.
    """

    roots: Callable[[int], np.ndarray]
    max_roots: int
    max_modes: int
    table: Callable[[Basis, np.ndarray], np.ndarray]
    third: Callable[[Basis, np.ndarray], np.ndarray]
    consts: Callable[[float], tuple[float, float, float, float]] | None = None


#: The mode-shape families, by the key :attr:`beamcart.model.supports.Support.modes` gives
#: (each named after the support it was written for): the one place a support's roots and
#: evaluation are chosen.
MODE_SHAPES: dict[str, ModeShapes] = {
    "clamped-free": ModeShapes(
        roots=cantilever_roots,
        max_roots=_MAX_ROOTS,
        max_modes=MAX_MODES,
        table=_cantilever_table,
        third=_clamped_third,
        consts=mode_consts,
    ),
    "pinned-pinned": ModeShapes(
        roots=_sine_roots,
        max_roots=MAX_SINES,
        max_modes=MAX_SINES,
        table=_sine_table,
        third=_sine_third,
    ),
    "clamped-clamped": ModeShapes(
        roots=_clamped_clamped_roots,
        max_roots=_MAX_ROOTS,
        max_modes=MAX_MODES,
        table=_clamped_table,
        third=_clamped_third,
        consts=_clamped_clamped_consts,
    ),
    "clamped-pinned": ModeShapes(
        roots=_clamped_pinned_roots,
        max_roots=_MAX_ROOTS,
        max_modes=MAX_MODES,
        table=_clamped_table,
        third=_clamped_third,
        consts=_clamped_pinned_consts,
    ),
}
#: Supports whose modes have the clamped-at-0 form that :func:`mode_eval` evaluates (the kernel
#: evaluates them in closed form; any other basis is tabulated): :func:`closed_form_kinds` at
#: import.
CLOSED_FORM = closed_form_kinds()


def mode_shapes(boundary: str) -> ModeShapes:
    """Return the mode-shape family of a support (its registry entry's :attr:`Support.modes`).

    Parameters
    ----------
    boundary : str
        One of :data:`beamcart.model.supports.SUPPORTS`.

    Returns
    -------
    ModeShapes

    Raises
    ------
    ValueError
        If ``boundary`` is not a registered support, or its entry names no family of
        :data:`MODE_SHAPES`.
    """
    key = support(boundary).modes
    if key not in MODE_SHAPES:
        raise ValueError(
            f"boundary = {boundary!r} names the modes {key!r}, not one of {', '.join(MODE_SHAPES)}"
        )
    return MODE_SHAPES[key]


def cantilever(n: int) -> Basis:
    """Return the clamped-free basis with ``n`` modes, ``1 <= n <= 16`` (eqs. 2.33-2.36).

    Parameters
    ----------
    n : int
        Number of modes, 1..:data:`~beamcart.params.MAX_MODES`.

    Returns
    -------
    Basis
        ``kind = "clamped-free"`` with the wavenumbers of :func:`cantilever_roots`.

    Raises
    ------
    ValueError
        If ``n`` is not an integer in [1, 16].
    """
    return make_basis("clamped-free", n)


def make_basis(boundary: str, n: int) -> Basis:
    """Return the ``n``-mode basis of a uniform beam with the given supports.

    Parameters
    ----------
    boundary : str
        One of :data:`beamcart.model.supports.SUPPORTS`.
    n : int
        Number of modes: 1..:attr:`ModeShapes.max_modes` of its modes, that is
        1..:data:`~beamcart.params.MAX_MODES` (the tested range of the clamped kinds),
        1..:data:`MAX_SINES` for ``"pinned-pinned"``.

    Returns
    -------
    Basis

    Raises
    ------
    ValueError
        If ``boundary`` is unknown or ``n`` is out of range.
    """
    top = mode_shapes(boundary).max_modes
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 1 <= n <= top:
        raise ValueError(f"n_modes = {n!r} must be an integer in [1, {top}]")
    return Basis(kind=boundary, k=roots(boundary, int(n)))


def pinned_pinned(n: int) -> Basis:
    """Simply supported beam: ``phi_i = sqrt(2) sin(i pi x)``, ``k_i = i pi`` (1..1024 modes)."""
    return make_basis("pinned-pinned", n)


def clamped_clamped(n: int) -> Basis:
    """Beam clamped at both ends (``cos k cosh k = 1``), 1..16 modes."""
    return make_basis("clamped-clamped", n)


def clamped_pinned(n: int) -> Basis:
    """Beam clamped at ``x = 0``, pinned at ``x = 1`` (``tan k = tanh k``), 1..16 modes."""
    return make_basis("clamped-pinned", n)


def basis_for(system: System, n_modes: int | None = None) -> Basis:
    """Return the Galerkin basis of a system: its supports, its number of modes.

    The one place where a :class:`~beamcart.params.System` becomes mode shapes: the kernel
    (:func:`beamcart.model.make_kernel`), the linearisation and the tuning all call it.

    Parameters
    ----------
    system : System
        Gives :attr:`~beamcart.params.System.boundary` and ``n_modes``.
    n_modes : int, optional
        Override of ``system.n_modes`` (the one-mode models of the tuning take 1).

    Returns
    -------
    Basis
    """
    return make_basis(system.boundary, system.n_modes if n_modes is None else n_modes)


def mode_integrals(basis: ModeBasis, nodes: int = 128) -> np.ndarray:
    """``int_0^1 phi_i dx`` of every mode (the modal load of a uniform weight), by quadrature.

    Gauss-Legendre with ``nodes`` points (128: exact to rounding for the 16 modes, k <= 52).

    Parameters
    ----------
    basis : ModeBasis
        Any basis.
    nodes : int
        Number of Gauss-Legendre nodes.

    Returns
    -------
    numpy.ndarray
        Shape ``(n,)``.
    """
    xg, wg = np.polynomial.legendre.leggauss(nodes)
    return np.asarray((0.5 * wg) @ np.asarray(basis.eval(0.5 * (xg + 1.0)), dtype=float))


def beam_field(basis: ModeBasis, alpha: np.ndarray, x: float, derivative: int) -> np.ndarray:
    """``d^j v / dx^j (x) = sum_i alpha_i phi_i^(j)(x)`` for a time series of modal coordinates.

    Parameters
    ----------
    basis : ModeBasis
        The basis of ``alpha``; ``derivative = 3`` needs a :class:`Basis` (a user basis gives
        only the derivatives 0..2).
    alpha : numpy.ndarray
        Modal coordinates, shape ``(nt, n)``.
    x : float
        Position along the beam, in [0, 1] (units of l).
    derivative : {0, 1, 2, 3}
        Deflection, slope, curvature (moment / EI) or third derivative (shear / EI).

    Returns
    -------
    numpy.ndarray
        Shape ``(nt,)``.

    Raises
    ------
    ValueError
        If ``x`` is not a real in [0, 1], or the basis cannot give that derivative.
    """
    if isinstance(x, bool) or not isinstance(x, int | float | np.integer | np.floating):
        raise ValueError(f"x = {x!r} must be a real position in [0, 1] (units of l)")
    if derivative not in (0, 1, 2, 3):
        raise ValueError(
            f"derivative = {derivative!r} must be one of 0 (deflection), 1 (slope), "
            "2 (curvature) or 3 (third derivative)"
        )
    if derivative == 3 and not isinstance(basis, Basis):
        raise ValueError(
            "the shear needs the third derivative of the modes; a user basis (ModeBasis) "
            "supplies only phi, phi' and phi''"
        )
    phi = np.asarray(basis.eval(float(x), derivative), dtype=float)
    return np.asarray(alpha, dtype=float) @ phi


@dataclass(frozen=True, eq=False)
class TabulatedBasis:
    """Any :class:`ModeBasis`, tabulated as piecewise quintic Hermite polynomials in ``x``.

    On each of ``pieces`` equal intervals the quintic matches phi, phi' and phi'' of every mode at
    both ends, so the table is C2 and exact at the nodes. The errors for 16 clamped-free modes
    and the default 1024 pieces are measured in ``docs/validation.md`` (section 10); the
    curvature error is rounding in the coefficients and does not fall with more pieces. The
    layout is that of :mod:`beamcart.piecewise` (one
    channel per mode), which the compiled kernel evaluates.

    Attributes
    ----------
    breaks : numpy.ndarray
        Nodes ``0 = x_0 < ... < x_N = 1``.
    coeffs : numpy.ndarray
        ``(N, 6, n)``: ascending powers of ``x - x_k`` on piece ``k``, per mode.
    stiffness_diagonal : numpy.ndarray
        The source basis's ``K_i``.
    """

    breaks: np.ndarray
    coeffs: np.ndarray
    stiffness_diagonal: np.ndarray

    @property
    def n(self) -> int:
        """Number of modes."""
        return int(self.coeffs.shape[2])

    def eval(self, x: float | np.ndarray, derivative: int = 0) -> np.ndarray:
        """Evaluate mode values (0), slopes (1) or curvatures (2) at ``x`` from the table.

        Parameters
        ----------
        x : float or numpy.ndarray
            Position(s) along the beam, in [0, 1] (units of l).
        derivative : {0, 1, 2}
            Order of the derivative with respect to x.

        Returns
        -------
        numpy.ndarray
            Shape as :meth:`Basis.eval`: ``(n,)`` for scalar ``x``, ``x.shape + (n,)``
            otherwise.

        Raises
        ------
        ValueError
            If ``derivative`` is not 0, 1 or 2, or ``x`` is not finite or leaves [0, 1].
        """
        return _eval_at(x, derivative, self.n, lambda f: pp_table(self.breaks, self.coeffs, f))

    def stiffness(self) -> np.ndarray:
        """Diagonal of the stiffness matrix (copied from the source basis)."""
        return self.stiffness_diagonal.copy()


def tabulate(basis: ModeBasis, pieces: int = 1024) -> TabulatedBasis:
    """Tabulate a basis for the compiled kernel (:class:`TabulatedBasis`).

    Parameters
    ----------
    basis : ModeBasis
        Source of values, slopes and curvatures.
    pieces : int
        Number of equal intervals on ``[0, 1]``, 8..65536.

    Returns
    -------
    TabulatedBasis

    Raises
    ------
    ValueError
        If ``basis`` lacks the interface or returns arrays of the wrong shape or non-finite ones.
    """
    if not isinstance(basis, ModeBasis):
        raise ValueError(
            f"basis must supply n, eval(x, derivative) and stiffness(); got {type(basis).__name__}"
        )
    if isinstance(basis, TabulatedBasis):
        return basis
    if isinstance(pieces, bool) or not isinstance(pieces, int) or not 8 <= pieces <= 65536:
        raise ValueError(f"pieces = {pieces!r} must be an integer in [8, 65536]")
    n = int(basis.n)
    x = np.linspace(0.0, 1.0, pieces + 1)
    f = [np.asarray(basis.eval(x, d), dtype=float) for d in (0, 1, 2)]
    kd = np.asarray(basis.stiffness(), dtype=float)
    if any(a.shape != (x.size, n) for a in f) or kd.shape != (n,):
        raise ValueError(
            f"basis.eval must return shape (len(x), n) = ({x.size}, {n}) and stiffness() ({n},)"
        )
    if not all(np.all(np.isfinite(a)) for a in (*f, kd)) or np.any(kd <= 0):
        raise ValueError("basis values must be finite and its stiffness diagonal positive")
    h = np.diff(x)[:, None]
    y0, y1 = f[0][:-1], f[0][1:]
    d0, d1 = f[1][:-1], f[1][1:]
    c0, c1 = f[2][:-1], f[2][1:]
    # quintic Hermite on [0, h]: a0..a2 from the left end, a3..a5 solve the right-end conditions
    a0, a1, a2 = y0, d0, 0.5 * c0
    r0 = y1 - (a0 + a1 * h + a2 * h**2)
    r1 = d1 - (a1 + 2.0 * a2 * h)
    r2 = c1 - 2.0 * a2
    a3 = (10.0 * r0 - 4.0 * r1 * h + 0.5 * r2 * h**2) / h**3
    a4 = (-15.0 * r0 + 7.0 * r1 * h - r2 * h**2) / h**4
    a5 = (6.0 * r0 - 3.0 * r1 * h + 0.5 * r2 * h**2) / h**5
    coeffs = np.ascontiguousarray(np.stack([a0, a1, a2, a3, a4, a5], axis=1))
    tab = TabulatedBasis(breaks=x, coeffs=coeffs, stiffness_diagonal=kd)
    # the kernel assumes M = I (eq. 2.35): check it by 6-point Gauss-Legendre on every piece
    # (exact for the product of two quintics)
    gx, gw = np.polynomial.legendre.leggauss(6)
    pts = (x[:-1, None] + 0.5 * h * (gx[None, :] + 1.0)).ravel()
    wts = (0.5 * h * gw[None, :]).ravel()
    phi = tab.eval(np.clip(pts, 0.0, 1.0))
    gram = (phi * wts[:, None]).T @ phi
    off = float(np.max(np.abs(gram - np.eye(n))))
    if off > 1e-6:
        raise ValueError(
            f"the basis is not orthonormal: max |int phi_i phi_j - delta_ij| = {off:.3g} (the "
            "model assumes M = I, eq. 2.35; normalise the modes)"
        )
    return tab
