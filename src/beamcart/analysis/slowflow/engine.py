"""The multiple-scales engine (SymPy, imported only when called; ``docs/slowflow.md``).

For oscillators ``u_k'' + Omega_k^2 u_k = eps f_k(u, u', u'', forcing)`` with ``Omega_k`` slowly
varying, :func:`derive` substitutes ``u_k = A_k e^{i theta_k} + cc`` (``theta_k' = Omega_k``),
expands ``f_k`` into harmonics, keeps the terms resonant with ``e^{i theta_k}`` (or all of them,
their phase kept explicit) and applies the solvability condition

    2 i Omega_k A_k' + i Omega_k' A_k = [f_k]_{e^{i theta_k}},

whose ``Omega_k'`` term is the adiabatic factor (``|A_k|^2 Omega_k``, i.e. E/omega, is invariant
when nothing else acts). :meth:`Modulation.polar` writes ``A_k = a_k e^{i beta_k}/2`` and
returns ``a_k'`` and ``a_k beta_k'`` in the phases ``gamma_r = n_r . beta + sigma_r T_1`` of the
declared resonances ``n_r . Omega = eps sigma_r``.

SymPy is an optional dependency (the ``derive`` extra): without it everything here raises an
``ImportError`` that says how to install it (:func:`require_sympy`); the rest of the slow flow
reads the stored term table and does not need it.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import Any

__all__ = ["Modulation", "derive", "require_sympy"]


def require_sympy(what: str) -> ModuleType:
    """Import SymPy for ``what``, or raise an ``ImportError`` of one line naming the extra.

    Parameters
    ----------
    what : str
        What needs SymPy, as named in the message (``"derive"``: the function
        ``beamcart.analysis.slowflow.derive``).

    Returns
    -------
    module
        ``sympy``.

    Raises
    ------
    ImportError
        When SymPy is not installed: ``pip install 'beamcart[derive]'``.
    """
    try:
        import sympy
    except ImportError:
        raise ImportError(
            f"beamcart.analysis.slowflow.{what} needs SymPy, which is not installed: "
            "pip install 'beamcart[derive]'"
        ) from None
    return sympy


@dataclass(frozen=True)
class Modulation:
    """Modulation equations from :func:`derive` (SymPy objects).

    Attributes
    ----------
    A, Abar : tuple of sympy.Symbol
        Complex amplitudes and their conjugates (independent symbols).
    omega, domega : tuple of sympy.Symbol
        Frequencies and their slow derivatives ``d Omega_k / d T_1``.
    theta : tuple of sympy.Symbol
        Fast phases (oscillators, then the forcing phases).
    terms : tuple of tuple
        Per equation k, the kept terms ``(coefficient, monomial, d)``: the monomial a tuple of
        ``(mode, conjugated)`` factors, ``d`` the integer phase vector of the term relative to
        ``e^{i theta_k}`` (zero for the exactly resonant ones).
    """

    A: tuple[Any, ...]
    Abar: tuple[Any, ...]
    omega: tuple[Any, ...]
    domega: tuple[Any, ...]
    theta: tuple[Any, ...]
    terms: tuple[tuple[tuple[Any, tuple[tuple[int, bool], ...], tuple[int, ...]], ...], ...]
    slow: bool

    def complex(self) -> list[Any]:
        """``dA_k/dT_1`` with the phases written ``exp(i d . theta)``.

        Returns
        -------
        list of sympy.Expr
        """
        sp = require_sympy("Modulation.complex")

        out = []
        for k, rows in enumerate(self.terms):
            rhs = sp.Integer(0)
            for coef, mono, d in rows:
                rhs += coef * _mono(self, mono) * sp.exp(sp.I * _dot(d, self.theta))
            if self.slow:
                rhs -= sp.I * self.domega[k] * self.A[k]
            out.append(sp.expand(rhs / (2 * sp.I * self.omega[k])))
        return out

    def polar(
        self, resonances: Sequence[Sequence[int]], detunings: Sequence[Any]
    ) -> tuple[list[Any], list[Any], tuple[Any, ...], tuple[Any, ...]]:
        """``a_k'`` and ``a_k beta_k'`` with ``A_k = a_k e^{i beta_k} / 2``.

        Parameters
        ----------
        resonances : sequence of integer vectors
            ``n_r`` over (oscillators, forcing phases) with ``n_r . Omega = eps sigma_r``.
        detunings : sequence of sympy.Symbol
            ``sigma_r``.

        Returns
        -------
        a_dot, a_beta_dot : list of sympy.Expr
            In ``a_k``, ``gamma_r = n_r . beta + sigma_r T_1`` (forcing phases have no beta).
        a, gamma : tuple of sympy.Symbol
        """
        sp = require_sympy("Modulation.polar")

        n = len(self.A)
        a = sp.symbols(f"a1:{n + 1}", positive=True)
        gam = sp.symbols(f"gamma1:{len(resonances) + 1}", real=True)
        da, dphase = [], []
        for k, rows in enumerate(self.terms):
            # a_k' + i a_k beta_k' = 2 e^{-i beta_k} (rhs_k) / (2 i Omega_k) ... collected per term
            tot = sp.Integer(0)
            for coef, mono, d in rows:
                c = _lattice(d, resonances)
                if c is None:
                    raise ValueError(f"phase {d} of equation {k} is not a resonance combination")
                amp = sp.Integer(1)
                for mode, _conj in mono:
                    amp *= a[mode] / 2
                tot += coef * amp * sp.exp(sp.I * sum(ci * g for ci, g in zip(c, gam, strict=True)))
            if self.slow:
                tot -= sp.I * self.domega[k] * a[k] / 2
            z = sp.expand_complex(2 * tot / (2 * sp.I * self.omega[k]))
            da.append(sp.simplify(sp.re(z)))
            dphase.append(sp.simplify(sp.im(z)))
        return da, dphase, a, gam


def _dot(d: Sequence[int], theta: Sequence[Any]) -> Any:
    return sum(int(di) * th for di, th in zip(d, theta, strict=True))


def _mono(m: Modulation, mono: tuple[tuple[int, bool], ...]) -> Any:
    out = 1
    for mode, conj in mono:
        out *= m.Abar[mode] if conj else m.A[mode]
    return out


def _lattice(d: Sequence[int], resonances: Sequence[Sequence[int]]) -> tuple[int, ...] | None:
    """Small integer coefficients ``c`` with ``d = sum c_r n_r`` (``|c_r| <= 2``), or None."""
    d = tuple(int(x) for x in d)
    if not any(d):
        return tuple(0 for _ in resonances)
    for c in itertools.product(range(-2, 3), repeat=len(resonances)):
        v = [sum(ci * nr[j] for ci, nr in zip(c, resonances, strict=True)) for j in range(len(d))]
        if tuple(v) == d:
            return c
    return None


def derive(
    rhs: Sequence[Any],
    u: Sequence[Any],
    v: Sequence[Any],
    w: Sequence[Any] | None = None,
    omega: Sequence[Any] | None = None,
    *,
    forcing: Sequence[tuple[Any, Any]] = (),
    resonances: Sequence[Sequence[int]] | None = None,
    slow: bool = False,
) -> Modulation:
    """First-order multiple scales of ``u_k'' + Omega_k^2 u_k = eps rhs_k`` (SymPy).

    Parameters
    ----------
    rhs : sequence of sympy.Expr
        ``rhs_k``, polynomial in the displacement, velocity and acceleration symbols and in the
        forcing's ``cos``/``sin`` symbols; other symbols are coefficients.
    u, v, w : sequence of sympy.Symbol
        Symbols standing for ``u_k``, ``u_k'`` and ``u_k''`` (``w`` optional). At first order
        they take their zeroth-order values ``A e^{i theta} + cc``, ``i Omega A e^{i theta} + cc``
        and ``-Omega^2 A e^{i theta} + cc``.
    omega : sequence of sympy.Symbol, optional
        ``Omega_k`` (default symbols ``Omega1, ...``, positive).
    forcing : sequence of (cos_symbol, sin_symbol)
        Harmonic forcing: symbols standing for ``cos psi_f``, ``sin psi_f`` with external fast
        phases ``psi_f`` (appended to the phase vectors after the oscillators).
    resonances : sequence of integer vectors, optional
        ``n_r`` with ``n_r . Omega ~ 0`` (small detunings): a term is kept in equation k when its
        phase relative to ``e^{i theta_k}`` is a small integer combination of them (zero
        included). None keeps every term, its phase explicit (generalised averaging: which are
        resonant is then decided numerically).
    slow : bool
        Slowly varying frequencies: adds the ``i Omega_k' A_k`` term of the solvability condition.

    Returns
    -------
    Modulation

    Raises
    ------
    ValueError
        If the symbol lists disagree in length.
    """
    sp = require_sympy("derive")

    n = len(rhs)
    if len(u) != n or len(v) != n or (w is not None and len(w) != n):
        raise ValueError("rhs, u, v (and w) must have one entry per oscillator")
    omega = tuple(omega) if omega is not None else sp.symbols(f"Omega1:{n + 1}", positive=True)
    nf = len(forcing)
    dim = n + nf
    A = sp.symbols(f"A1:{n + 1}")
    Ab = sp.symbols(f"Abar1:{n + 1}")
    dom = sp.symbols(f"dOmega1:{n + 1}", real=True)
    theta = sp.symbols(f"theta1:{n + 1}", real=True) + sp.symbols(f"psi1:{nf + 1}", real=True)

    def unit(j: int, sign: int = 1) -> tuple[int, ...]:
        e = [0] * dim
        e[j] = sign
        return tuple(e)

    # harmonic expansion of each generator: {phase vector: (coefficient, monomial)}
    Harm = dict[tuple[int, ...], list[tuple[Any, tuple[tuple[int, bool], ...]]]]
    harm: dict[Any, Harm] = {}
    for k in range(n):
        harm[u[k]] = {unit(k): [(1, ((k, False),))], unit(k, -1): [(1, ((k, True),))]}
        harm[v[k]] = {
            unit(k): [(sp.I * omega[k], ((k, False),))],
            unit(k, -1): [(-sp.I * omega[k], ((k, True),))],
        }
        if w is not None:
            harm[w[k]] = {
                unit(k): [(-(omega[k] ** 2), ((k, False),))],
                unit(k, -1): [(-(omega[k] ** 2), ((k, True),))],
            }
    for f, (c, s) in enumerate(forcing):
        harm[c] = {
            unit(n + f): [(sp.Rational(1, 2), ())],
            unit(n + f, -1): [(sp.Rational(1, 2), ())],
        }
        harm[s] = {unit(n + f): [(-sp.I / 2, ())], unit(n + f, -1): [(sp.I / 2, ())]}
    gens = list(harm)

    def mul(x: Harm, y: Harm) -> Harm:
        out: Harm = {}
        for ex, tx in x.items():
            for ey, ty in y.items():
                e = tuple(a + b for a, b in zip(ex, ey, strict=True))
                lst = out.setdefault(e, [])
                for cx, mx in tx:
                    for cy, my in ty:
                        lst.append((cx * cy, tuple(sorted(mx + my))))
        return out

    terms = []
    for k in range(n):
        poly = sp.Poly(sp.expand(rhs[k]), *gens)
        acc: dict[tuple[tuple[tuple[int, bool], ...], tuple[int, ...]], Any] = {}
        for monom, coeff in poly.terms():
            h: Harm = {tuple([0] * dim): [(sp.Integer(1), ())]}
            for g, p in zip(gens, monom, strict=True):
                for _ in range(p):
                    h = mul(h, harm[g])
            for e, lst in h.items():
                d = tuple(a - b for a, b in zip(e, unit(k), strict=True))
                if resonances is not None and _lattice(d, resonances) is None:
                    continue
                for c, mono in lst:
                    key = (mono, d)
                    acc[key] = acc.get(key, 0) + coeff * c
        rows = tuple(
            (sp.expand(c), mono, d)
            for (mono, d), c in sorted(acc.items(), key=lambda kv: (kv[0][1], kv[0][0]))
            if sp.expand(c) != 0
        )
        terms.append(rows)
    return Modulation(
        A=A, Abar=Ab, omega=omega, domega=dom, theta=theta, terms=tuple(terms), slow=slow
    )
