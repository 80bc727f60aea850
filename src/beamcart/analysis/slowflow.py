"""The slow flow: first-order multiple scales of the tuned system (thesis Appendix A, finished).

Three parts (``docs/slowflow.md`` has the derivation, the checks and their numbers):

1. **The engine** (:func:`derive`, SymPy, imported only when called). For oscillators
   ``u_k'' + Omega_k^2 u_k = eps f_k(u, u', u'', forcing)`` with ``Omega_k`` slowly varying, it
   substitutes ``u_k = A_k e^{i theta_k} + cc`` (``theta_k' = Omega_k``), expands ``f_k`` into
   harmonics, keeps the terms resonant with ``e^{i theta_k}`` (or all of them, their phase
   kept explicit) and applies the solvability condition

       2 i Omega_k A_k' + i Omega_k' A_k = [f_k]_{e^{i theta_k}},

   whose ``Omega_k'`` term is the adiabatic factor (``|A_k|^2 Omega_k``, i.e. E/omega, is
   invariant when nothing else acts). :meth:`Modulation.polar` writes ``A_k = a_k e^{i beta_k}/2``
   and returns ``a_k'`` and ``a_k beta_k'`` in the phases ``gamma_r = n_r . beta + sigma_r T_1`` of
   the declared resonances ``n_r . Omega = eps sigma_r``.
2. **Beamcart's slow flow.** At every cart state the linearisation at rest (eq. 3.1 with
   ``s' = s'' = 0``, symmetric) gives mass-normalised modes ``x = Phi(s) u``: the p mode
   (``Omega_1``), the two lowest modes of the (q, beam) block (``Omega_2 > Omega_3``; their
   mixture of q and beam mode 1 depends on s) and the other beam-like modes (spectators: linear,
   adiabatic). Everything else is the right-hand side ``eps f``: the quadratic terms of the
   model's equations (:func:`quadratic_forces`, the kernel's (3.7)-(3.9), both formulations),
   the speed terms (gyroscopic, O(s')), the damping gains, and the motion of the modes
   themselves (``Phi'`` by Nelson's formula). The engine derives the generic three-mode
   modulation equations once; their term table is stored in ``slowflow_terms.json`` and read at
   run time without SymPy (:func:`modal_table` re-derives it; a test compares).
3. **Use.** :func:`solve` integrates the slow flow along a traverse (compiled RK4; coefficients
   on the step grid), :class:`SlowFlowResult` rebuilds tip, p and q from amplitudes and phases
   and takes :func:`beamcart.metrics.envelope` of them. :class:`Triad` is the 2:1 slow flow at a
   frozen state in closed form: invariants, exchange period, phase-locked states and their
   stability, damped decay.

Scaling: the engine treats every right-hand-side term as O(eps), so the slow flow is first order
in the amplitude (the quadratic coupling), the damping, the detuning and the cart speed. It
drops the O(s'^2, s'') changes of the modes except their frequency shift (Phi'' and C Phi'), the
O(a^2) frequency shifts of second order, and the cubic terms of the small-slope model.
``solve(..., damped_rates=True)`` keeps the O(a^2 mu) terms as well (the rates in the quadratic
terms, the jump and initial conditions with each mode's own linear rate: first order in the
damping too); ``docs/slowflow.md`` measures what that and a wider ``band`` remove.

Speed: the modes and coefficients on the coefficient grid, the table's coefficients, the RK4
and the rebuild of the signals are compiled (numba; the RK4 steps without reference counting);
the gain schedule and the modes on the coefficient grid are memoised per controller tuning and
path (:func:`clear_cache`), the velocity gains entering afterwards.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import json
import math
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ParamSpec, TypeVar

import numpy as np
from numba import njit

from ..control.controllers import ConstantGains, is_sampled
from ..core.executors import deferred_interrupt
from ..core.memo import Memo, memoize
from ..model.basis import cantilever, mode_table
from ..model.kernel import G_KP, G_KQ, NO_REFCOUNT, gain_pieces
from ..model.motion import Motion
from ..model.params import Initial, Scales, System, check_real
from ..model.piecewise import pp_table
from ..solvers.simulate import Y_LIMIT
from .metrics import envelope as _metrics_envelope

if TYPE_CHECKING:  # pragma: no cover
    import xarray as xr
    from matplotlib.figure import Figure

    from ..solvers.result import Result

__all__ = [
    "INTEGRATORS",
    "MAX_COEF_POINTS",
    "MAX_SAMPLES",
    "MAX_STEPS",
    "MODE_NAMES",
    "SIGNALS",
    "TERMS_FILE",
    "ModalCoefficients",
    "Modulation",
    "SlowFlowResult",
    "Triad",
    "clear_cache",
    "derive",
    "fast_objective",
    "load_table",
    "modal_coefficients",
    "modal_table",
    "quadratic_forces",
    "solve",
    "triad_at_rest",
]

#: The resonant modes, in the thesis's numbering (A.9): 1 the p mode, 2 and 3 the upper and
#: lower mode of the (q, beam-1) pair.
MODE_NAMES = ("p", "upper", "lower")
#: Signals :meth:`SlowFlowResult.envelope` rebuilds (as the full model's ``Result`` attributes).
SIGNALS = ("tip", "p", "q")
#: Integrators of :func:`solve` (the default first).
INTEGRATORS = ("lawson", "rk4")
#: The stored term table of the three-mode modulation equations (derived by :func:`modal_table`).
TERMS_FILE = Path(__file__).with_name("slowflow_terms.json")
_N_RES = 3
_TENSORS = ("P", "R", "S", "T")  # u_i u_j, u_i u_j', u_i' u_j', u_i u_j''


# ============================================================================ 1. the engine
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
        import sympy as sp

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
        import sympy as sp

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
    import sympy as sp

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


# ---------------------------------------------------------- the generic three-mode table
def _generic_symbols(n: int = _N_RES) -> dict[str, Any]:
    import sympy as sp

    sym: dict[str, Any] = {}
    for name in _TENSORS:
        for k, i, j in itertools.product(range(n), repeat=3):
            sym[f"{name}_{k}_{i}_{j}"] = sp.Symbol(f"{name}_{k}_{i}_{j}")
    for name in ("D", "G"):
        for k, j in itertools.product(range(n), repeat=2):
            sym[f"{name}_{k}_{j}"] = sp.Symbol(f"{name}_{k}_{j}")
    return sym


def modal_table(n: int = _N_RES) -> dict[str, Any]:
    """Derive the term table of the generic n-mode slow flow (SymPy; a few seconds).

    The oscillators are ``u_k'' + Omega_k^2 u_k = -sum_j (D_kj u_j' + G_kj u_j) + sum_ij (P_kij
    u_i u_j + R_kij u_i u_j' + S_kij u_i' u_j' + T_kij u_i u_j'')`` with slowly varying
    ``Omega_k``; every term is kept with its phase (``resonances=None``).

    Parameters
    ----------
    n : int
        Number of oscillators.

    Returns
    -------
    dict
        ``{"modes": n, "rows": [...]}``; each row is equation ``eq``, amplitude factors ``amps``
        (``[mode, conjugated]``), phase vector ``phase`` and the coefficient as a sum of
        ``terms``: ``{"sym": name, "c": [re, im] (exact rationals as strings), "om": powers of
        Omega_0..Omega_{n-1}}``. The form stored in :data:`TERMS_FILE`.
    """
    import sympy as sp

    sym = _generic_symbols(n)
    u = sp.symbols(f"u0:{n}")
    v = sp.symbols(f"v0:{n}")
    w = sp.symbols(f"w0:{n}")
    om = sp.symbols(f"Omega0:{n}", positive=True)
    rhs = []
    for k in range(n):
        f = -sum(sym[f"D_{k}_{j}"] * v[j] + sym[f"G_{k}_{j}"] * u[j] for j in range(n))
        for i, j in itertools.product(range(n), repeat=2):
            f += (
                sym[f"P_{k}_{i}_{j}"] * u[i] * u[j]
                + sym[f"R_{k}_{i}_{j}"] * u[i] * v[j]
                + sym[f"S_{k}_{i}_{j}"] * v[i] * v[j]
                + sym[f"T_{k}_{i}_{j}"] * u[i] * w[j]
            )
        rhs.append(f)
    mod = derive(rhs, u, v, w, om, slow=True)
    names = {s: name for name, s in sym.items()}
    for k, d in enumerate(mod.domega):
        names[d] = f"dOm_{k}"
    rows: list[dict[str, Any]] = []
    cplx = mod.complex()
    for k in range(n):
        # group dA_k/dT1 by (monomial, phase): re-collect from the complex form
        expr = sp.expand(cplx[k])
        groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
        for term in sp.Add.make_args(expr):
            c = sp.Integer(1)
            symname = None
            powers = [0] * n
            amps: list[list[int]] = []
            phase = [0] * n
            for f in sp.Mul.make_args(term):
                base, ex = f.as_base_exp()
                if f.is_number:
                    c *= f
                elif base in names:
                    symname = names[base]
                elif base in om:
                    powers[om.index(base)] += int(ex)
                elif base in mod.A or base in mod.Abar:
                    conj = base in mod.Abar
                    idx = (mod.Abar if conj else mod.A).index(base)
                    amps += [[idx, int(conj)]] * int(ex)
                elif isinstance(base, sp.exp) or f.func == sp.exp:
                    arg = sp.expand(f.args[0] / sp.I)
                    for j, th in enumerate(mod.theta[:n]):
                        phase[j] += int(arg.coeff(th))
                else:
                    raise RuntimeError(f"unexpected factor {f} in the slow flow of mode {k}")
            if symname is None:
                raise RuntimeError(f"a term without a coefficient symbol: {term}")
            key = (tuple(map(tuple, sorted(amps))), tuple(phase))
            cr, ci = sp.re(c), sp.im(c)
            groups.setdefault(key, []).append(
                {"sym": symname, "c": [str(cr), str(ci)], "om": powers}
            )
        for (amps_t, phase_t), tl in sorted(groups.items()):
            rows.append(
                {
                    "eq": k,
                    "amps": [list(a) for a in amps_t],
                    "phase": list(phase_t),
                    "terms": sorted(tl, key=lambda d: (d["sym"], d["om"])),
                }
            )
    return {
        "generator": "beamcart.slowflow.modal_table",
        "modes": n,
        "equations": (
            "u_k'' + Omega_k^2 u_k = -sum_j (D_kj u_j' + G_kj u_j) + sum_ij (P_kij u_i u_j + "
            "R_kij u_i u_j' + S_kij u_i' u_j' + T_kij u_i u_j''); Omega_k slowly varying"
        ),
        "rows": rows,
    }


@memoize("slowflow.table", 1)
def load_table() -> dict[str, Any]:
    """Read the stored term table (:data:`TERMS_FILE`) once; no SymPy needed.

    Returns
    -------
    dict
        As :func:`modal_table`.
    """
    return json.loads(TERMS_FILE.read_text())


def _frac(s: str) -> float:
    if "/" in s:
        a, b = s.split("/")
        return float(a) / float(b)
    return float(s)


@dataclass(frozen=True)
class _CompiledTable:
    """The term table as arrays for the vectorised evaluation of the coefficients."""

    eq: np.ndarray  # (rows,)
    f1: np.ndarray  # (rows, 2): mode, conj of the first factor
    f2: np.ndarray  # (rows, 2): mode (-1 for a linear row), conj
    phase: np.ndarray  # (rows, n) ints
    term_row: np.ndarray  # (terms,)
    term_col: np.ndarray  # (terms,) column of the symbol in the coefficient matrix
    term_c: np.ndarray  # (terms,) complex
    term_om: np.ndarray  # (terms, n) powers
    columns: tuple[str, ...]


@memoize("slowflow.compiled_table", 1)
def _compiled_table() -> _CompiledTable:
    tab = load_table()
    n = int(tab["modes"])
    columns: list[str] = []
    for name in _TENSORS:
        columns += [f"{name}_{k}_{i}_{j}" for k, i, j in itertools.product(range(n), repeat=3)]
    for name in ("D", "G"):
        columns += [f"{name}_{k}_{j}" for k, j in itertools.product(range(n), repeat=2)]
    columns += [f"dOm_{k}" for k in range(n)]
    col = {c: i for i, c in enumerate(columns)}
    eq, f1, f2, ph, tr, tc, tcc, tom = [], [], [], [], [], [], [], []
    for r, row in enumerate(tab["rows"]):
        eq.append(row["eq"])
        amps = row["amps"]
        f1.append(amps[0])
        f2.append(amps[1] if len(amps) > 1 else [-1, 0])
        ph.append(row["phase"])
        for t in row["terms"]:
            tr.append(r)
            tc.append(col[t["sym"]])
            tcc.append(_frac(t["c"][0]) + 1j * _frac(t["c"][1]))
            tom.append(t["om"])
    return _CompiledTable(
        eq=np.array(eq, dtype=np.int64),
        f1=np.array(f1, dtype=np.int64),
        f2=np.array(f2, dtype=np.int64),
        phase=np.array(ph, dtype=np.int64),
        term_row=np.array(tr, dtype=np.int64),
        term_col=np.array(tc, dtype=np.int64),
        term_c=np.array(tcc, dtype=complex),
        term_om=np.array(tom, dtype=float),
        columns=tuple(columns),
    )


# =================================================== 2. beamcart's modal coefficients
def _check_cantilever(system: System) -> None:
    """Refuse supports other than the cantilever: the slow flow is derived for it alone."""
    if system.boundary != "clamped-free":
        raise ValueError(
            f"boundary = {system.boundary!r}: the slow flow is derived and validated for the "
            "cantilever (boundary = 'clamped-free') only"
        )
    if system.formulation == "large_amplitude":
        raise ValueError(
            "formulation = 'large_amplitude': the slow flow is derived from the quadratic terms "
            "of the small-slope formulations ('lagrangian', 'thesis') only"
        )
    # what the slow flow's equations leave out: refused rather than silently ignored
    if system.load != "spring_mass":
        raise ValueError(
            f"load = {system.load!r}: the slow flow is derived for the spring-mass load only"
        )
    for name in ("gravity", "p_e", "q_e"):
        if getattr(system, name) != 0.0:
            raise ValueError(
                f"{name} = {getattr(system, name)!r}: the slow flow is derived about the "
                f"unloaded equilibrium ({name} = 0); use the full model (beamcart.simulate)"
            )


def _check_initial(initial: Initial) -> None:
    """Refuse initial values the slow flow cannot start from (it would ignore them)."""
    if initial.at != 1.0:
        raise ValueError(
            f"initial.at = {initial.at!r}: the slow flow starts from the tip value (at = 1) only"
        )
    if initial.static:
        raise ValueError(
            "initial.static = true: the slow flow is derived without gravity, so there is no "
            "static sag to start from; use the full model (beamcart.simulate)"
        )


def quadratic_forces(
    system: System,
    s: float,
    sdot: float,
    x: np.ndarray,
    xd: np.ndarray,
    xdd: np.ndarray,
) -> np.ndarray:
    """Compute the quadratic part ``N`` of the equations of motion, rows ``(p, q, alpha)``.

    With ``M(x) = M_0 + M_1(x)`` and ``f = f_0 + f_1 + f_2`` (constant, linear, quadratic parts
    of the kernel's forces, :mod:`beamcart.model`), ``M_0 x'' + C x' + K x = f_0 + N`` with
    ``N = f_2 - M_1(x) x''`` exactly (``C``, ``K`` of :func:`beamcart.linear.linear_matrices`):

        N_p = -m [ th (phi . alpha'') + s' a1 th + vt (s' c2 + a1) ]
        N_q = 0
        N_i = -m phi_i [ th p'' + p' (s' c2 + a1) ] - L m phi_i' p' (s' th - vt)

    (``th = phi'.alpha``, ``vt = phi.alpha'``, ``a1 = phi'.alpha'``, ``c2 = phi''.alpha`` at
    ``x = s``; ``L = 1`` Lagrangian, 0 thesis). The gains and ``s''`` enter only linearly.

    Parameters
    ----------
    system : System
        ``m``, ``n_modes``, ``formulation``.
    s, sdot : float
        Cart position and speed.
    x, xd, xdd : numpy.ndarray
        Displacements, velocities and accelerations ``(p, q, alpha)``, shape ``(n + 2,)``.

    Returns
    -------
    numpy.ndarray
        ``N``, shape ``(n + 2,)`` (units of the kernel's rows: the p, q rows carry a factor m).
    """
    _check_cantilever(system)
    b = cantilever(system.n_modes)
    phi, dphi, ddphi = (b.eval(float(s), d) for d in range(3))
    m = system.m
    lagr = 1.0 if system.formulation == "lagrangian" else 0.0
    al, ald, aldd = x[2:], xd[2:], xdd[2:]
    th, vt, a1, c2 = dphi @ al, phi @ ald, dphi @ ald, ddphi @ al
    pd, pdd = xd[0], xdd[0]
    out = np.zeros_like(np.asarray(x, dtype=float))
    out[0] = -m * (th * (phi @ aldd) + sdot * a1 * th + vt * (sdot * c2 + a1))
    out[2:] = -m * phi * (th * pdd + pd * (sdot * c2 + a1)) - lagr * m * dphi * pd * (
        sdot * th - vt
    )
    return out


@dataclass(frozen=True)
class ModalCoefficients:
    """The slow flow's coefficients along a time grid (all arrays have ``len(t)`` first).

    Attributes
    ----------
    t : numpy.ndarray
        Times (units of tau).
    s, sdot, sddot : numpy.ndarray
        Cart state.
    omega : numpy.ndarray
        ``(t, n + 2)`` frequencies: ``Omega_1`` (p), ``Omega_2``, ``Omega_3``, then the spectators.
    domega : numpy.ndarray
        Their time derivatives.
    phi : numpy.ndarray
        ``(t, n + 2, n + 2)`` mass-normalised modes ``x = Phi u`` (columns in the order of
        ``omega``), signs continuous along the grid.
    tensors : dict of str to numpy.ndarray
        ``P, R, S, T`` ``(t, 3, 3, 3)`` of the resonant modes, ``D, G`` ``(t, n + 2, n + 2)``.
    p_static : numpy.ndarray
        Quasi-static p offset ``-s'' / (omega_p^2 - K_p)``.
    tip : numpy.ndarray
        ``phi_i(1)``.
    """

    t: np.ndarray
    s: np.ndarray
    sdot: np.ndarray
    sddot: np.ndarray
    omega: np.ndarray
    domega: np.ndarray
    phi: np.ndarray
    tensors: dict[str, np.ndarray]
    p_static: np.ndarray
    tip: np.ndarray

    def columns(self) -> np.ndarray:
        """Assemble the coefficient matrix of the term table, ``(t, columns)``.

        Returns
        -------
        numpy.ndarray
            Columns in the order of the table's symbols (``P_k_i_j``, ..., ``D_k_j``, ``G_k_j``,
            ``dOm_k``) for the three resonant modes.
        """
        nt = self.t.size
        r = _N_RES
        parts = [self.tensors[name].reshape(nt, -1) for name in _TENSORS]
        parts += [self.tensors[name][:, :r, :r].reshape(nt, -1) for name in ("D", "G")]
        parts.append(self.domega[:, :r])
        return np.concatenate(parts, axis=1)


#: Gain schedules per controller tuning and path (:func:`_schedule`).
_SCHEDULES = Memo("slowflow.schedules", 64)
#: Motion pieces, coefficient grid and modes along the path (:func:`_gain_table`).
_PATHS = Memo("slowflow.paths", 16)


def clear_cache() -> None:
    """Forget the memoised gain schedules and modes (benchmarks time their cost with it)."""
    _SCHEDULES.clear()
    _PATHS.clear()


def _tuning_key(system: System, motion: Motion, ctl: Any, t_end: float) -> tuple[Any, ...] | None:
    """Return what the schedule of ``(K_p, K_q)`` depends on (None: unhashable controller)."""
    known = isinstance(ctl, ConstantGains) or type(ctl).__name__ == "InternalResonanceController"
    # the fields but the velocity gains (not dataclasses.replace: no validation per call)
    tmpl = (
        tuple(
            (f.name, getattr(ctl, f.name))
            for f in dataclasses.fields(ctl)
            if f.name not in ("kdp", "kdq")
        )
        if known
        else ctl
    )
    key = (
        type(ctl).__module__,
        type(ctl).__qualname__,
        tmpl,
        system,
        type(motion).__qualname__,
        np.asarray(motion.breaks).tobytes(),
        np.asarray(motion.coeffs).tobytes(),
        float(t_end),
    )
    try:
        hash(key)
    except TypeError:
        return None
    return key


def _schedule(
    system: System, motion: Motion, ctl: Any, t_end: float
) -> tuple[np.ndarray, np.ndarray]:
    """``ctl.schedule(system, motion, t_end)``, memoised per controller tuning and path.

    The schedule of ``(K_p, K_q)`` depends on the controller's fields but not on its velocity
    gains (:func:`beamcart.model.gain_pieces` adds those), so a sweep over ``kdp``, ``kdq``
    builds it once; unhashable controllers are not memoised.
    """
    key = _tuning_key(system, motion, ctl, t_end)
    if key is None:  # an unhashable controller
        return ctl.schedule(system, motion, t_end)
    return _SCHEDULES.get_or_compute(key, lambda: ctl.schedule(system, motion, t_end))


def _gain_table(
    system: System, motion: Motion, controller: Any, t: np.ndarray, t_end: float
) -> np.ndarray:
    """``(3, len(t), 4)``: gains K_p, K_q, K_dp, K_dq and their derivatives at ``t``."""
    ctl = controller if controller is not None else ConstantGains()
    if is_sampled(ctl):
        raise ValueError(
            "controller: the slow flow takes a scheduled controller (ConstantGains or "
            f"InternalResonanceController), not a sampled-data one ({type(ctl).__name__})"
        )
    gb, gc = gain_pieces(_schedule(system, motion, ctl, t_end), float(ctl.kdp), float(ctl.kdq))
    return pp_table(gb, gc, np.ascontiguousarray(t, dtype=float))


@memoize("slowflow.basis", 16)
def _basis(n: int) -> Any:
    """Return the cantilever basis (its roots found once per process)."""
    return cantilever(n)


@njit(cache=True)
def _modes(wp2, wq2, tab3, stiff, m):
    """Mass-normalised modes ``Phi`` and ``Omega^2`` at every point (the velocity gains aside)."""
    nt = wp2.size
    n = stiff.size
    nb = n + 1
    nx = n + 2
    Phi = np.zeros((nt, nx, nx))
    om2 = np.zeros((nt, nx))
    unres = np.zeros(nt, dtype=np.bool_)
    Mb = np.zeros((nb, nb))
    Lc = np.zeros((nb, nb))
    Li = np.zeros((nb, nb))
    for a in range(nt):
        # (q, alpha) block at rest: M = [[m, m phi^T], [m phi, I + m phi phi^T]],
        # K = diag(m wq2, k^4); mass-normalised modes by Cholesky and a symmetric eigenproblem
        f0 = tab3[0, a]
        Mb[0, 0] = m
        for i in range(n):
            Mb[0, 1 + i] = m * f0[i]
            Mb[1 + i, 0] = m * f0[i]
            for j in range(n):
                Mb[1 + i, 1 + j] = m * f0[i] * f0[j] + (1.0 if i == j else 0.0)
        # Cholesky M = L L^T and L^{-1} (small: by hand, no LAPACK call per point)
        Lc[:, :] = 0.0
        for i in range(nb):
            for j in range(i + 1):
                acc = Mb[i, j]
                for q in range(j):
                    acc -= Lc[i, q] * Lc[j, q]
                Lc[i, j] = math.sqrt(acc) if i == j else acc / Lc[j, j]
        Li[:, :] = 0.0
        for j in range(nb):
            Li[j, j] = 1.0 / Lc[j, j]
            for i in range(j + 1, nb):
                acc = 0.0
                for q in range(j, i):
                    acc -= Lc[i, q] * Li[q, j]
                Li[i, j] = acc / Lc[i, i]
        Ks = np.zeros((nb, nb))
        for i in range(nb):
            for k in range(i + 1):
                acc = Li[i, 0] * (m * wq2[a]) * Li[k, 0]
                for j in range(1, nb):
                    acc += Li[i, j] * stiff[j - 1] * Li[k, j]
                Ks[i, k] = acc
                Ks[k, i] = acc
        lam, V = np.linalg.eigh(Ks)
        Vb = Li.T @ V  # ascending frequencies
        Phi[a, 0, 0] = 1.0 / math.sqrt(m)
        om2[a, 0] = wp2[a]
        for c in range(nb):  # columns (p, upper, lower, spectators...)
            src_c = 1 if c == 0 else (0 if c == 1 else c)
            om2[a, 1 + c] = lam[src_c]
            for i in range(nb):
                Phi[a, 1 + i, 1 + c] = Vb[i, src_c]
        unres[a] = (lam[1] - lam[0]) < 1e-9 * lam[1]
    # where the pair is degenerate to rounding (the cart at the clamp, no coupling) any basis of
    # it is a basis of modes: take the one of the nearest resolved point (the next one, else the
    # last), so that the modes stay continuous
    ok = np.flatnonzero(~unres)
    if ok.size > 0 and ok.size < nt:
        for a in range(nt):
            if unres[a]:
                pos = min(int(np.searchsorted(ok, a)), ok.size - 1)
                Phi[a, 1:, 1:3] = Phi[ok[pos], 1:, 1:3]
    # continuous signs (eigh's are arbitrary): the first point by its beam-mode-1 (or q)
    # component, then flip wherever consecutive raw modes point apart (cumulatively)
    for c in range(1, nx):
        ref = Phi[0, 2, c] if abs(Phi[0, 2, c]) > 1e-8 else Phi[0, 1, c]
        if ref < 0:
            Phi[0, :, c] *= -1.0
    prev = Phi[0].copy()
    flip = np.ones(nx)
    for a in range(1, nt):
        for c in range(nx):
            dot = 0.0
            for i in range(nx):
                dot += prev[i, c] * Phi[a, i, c]
            if dot < 0:
                flip[c] = -flip[c]
        prev[:, :] = Phi[a]
        for c in range(nx):
            Phi[a, :, c] *= flip[c]
    return Phi, om2


@njit(cache=True)
def _coefficients(Phi, om2, sd, sdd, kdp, kdq, dkp, dkq, tab3, m, L):
    """``dOmega, D, G, R, S, T`` from the modes (:func:`_modes`) and the cart state and gains."""
    nt = sd.size
    n = tab3.shape[2]
    nx = n + 2
    r = 3
    domega = np.zeros((nt, nx))
    D = np.zeros((nt, nx, nx))
    G = np.zeros((nt, nx, nx))
    R = np.zeros((nt, r, r, r))
    S = np.zeros((nt, r, r, r))
    T = np.zeros((nt, r, r, r))
    w0 = np.zeros(nx)
    w1 = np.zeros(nx)
    w2 = np.zeros(nx)
    dM = np.zeros((nx, nx))
    for a in range(nt):
        Pp = Phi[a, 0]
        Pq = Phi[a, 1]
        for c in range(nx):  # beam deflection, slope, curvature under the cart
            x0 = 0.0
            x1 = 0.0
            x2 = 0.0
            for i in range(n):
                x0 += tab3[0, a, i] * Phi[a, 2 + i, c]
                x1 += tab3[1, a, i] * Phi[a, 2 + i, c]
                x2 += tab3[2, a, i] * Phi[a, 2 + i, c]
            w0[c] = x0
            w1[c] = x1
            w2[c] = x2
        s1 = sd[a]
        big = 0.0
        for c in range(nx):
            big = max(big, om2[a, c])
        for k in range(nx):
            for j in range(nx):
                dM[k, j] = m * s1 * (Pq[k] * w1[j] + w1[k] * Pq[j] + w1[k] * w0[j] + w0[k] * w1[j])
        for k in range(nx):
            for j in range(nx):
                dK = -m * (dkp[a] * Pp[k] * Pp[j] + dkq[a] * Pq[k] * Pq[j])
                X = dK - om2[a, j] * dM[k, j]  # Phi_k^T (K' - Omega_j^2 M') Phi_j
                if k == j:
                    Y = -0.5 * dM[k, k]
                    domega[a, k] = X / (2.0 * math.sqrt(om2[a, k]))
                else:
                    gap = om2[a, j] - om2[a, k]
                    Y = X / gap if abs(gap) > 1e-9 * big else 0.0
                C = (
                    m * kdp[a] * Pp[k] * Pp[j]
                    + m * kdq[a] * Pq[k] * Pq[j]
                    + m * s1 * Pq[k] * w1[j]
                    + L * m * s1 * w1[k] * Pq[j]
                    + 2.0 * m * s1 * w0[k] * w1[j]
                )
                D[a, k, j] = C + 2.0 * Y
                G[a, k, j] = m * sdd[a] * w0[k] * w1[j] + m * s1 * s1 * (
                    w0[k] * w2[j] + L * w1[k] * w1[j]
                )
        for i in range(r):
            for j in range(r):
                for k in range(r):
                    T[a, i, j, k] = -m * (Pp[i] * w1[j] * w0[k] + w0[i] * w1[j] * Pp[k])
                    R[a, i, j, k] = (
                        -m
                        * s1
                        * (
                            Pp[i] * w1[j] * w1[k]
                            + Pp[i] * w2[j] * w0[k]
                            + w0[i] * w2[j] * Pp[k]
                            + L * w1[i] * w1[j] * Pp[k]
                        )
                    )
                    S[a, i, j, k] = -m * (
                        Pp[i] * w0[j] * w1[k] + w0[i] * Pp[j] * w1[k] - L * w1[i] * Pp[j] * w0[k]
                    )
    return domega, D, G, R, S, T


@dataclass(frozen=True, eq=False)
class _Path:
    """What the slow flow's coefficients on a grid ``t`` take from the path and the tuning.

    Everything but the velocity gains ``K_dp``, ``K_dq`` (constant: they enter only ``D``): the
    cart state, the scheduled springs and the modes, so a sweep over the velocity gains computes
    them once (:func:`_path_memo`). ``extra`` holds what :func:`solve` derives from them alone.
    """

    t: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    sdd: np.ndarray
    wp2: np.ndarray
    wq2: np.ndarray
    dkp: np.ndarray
    dkq: np.ndarray
    tab3: np.ndarray
    phi: np.ndarray
    om2: np.ndarray
    omega: np.ndarray
    tip: np.ndarray
    extra: dict[Any, Any] = field(default_factory=dict, repr=False)


def _path(system: System, motion: Motion, ctl: Any, t: np.ndarray, t_end: float) -> _Path:
    """Build the :class:`_Path` of ``t`` (checks the gains and the motion)."""
    _check_cantilever(system)
    n = system.n_modes
    s, sd, sdd = motion(t)
    g = _gain_table(system, motion, ctl, t, t_end)
    kp, kq = g[0, :, G_KP], g[0, :, G_KQ]
    dkp, dkq = g[1, :, G_KP], g[1, :, G_KQ]
    wp2 = system.omega_p**2 - kp
    wq2 = system.omega_q**2 - kq
    if np.any(wp2 <= 0) or np.any(wq2 <= 0):
        raise ValueError("controller: the effective spring stiffness omega^2 - K must stay > 0")
    if not (np.all(np.isfinite(s)) and s.min() >= 0.0 and s.max() <= 1.0):
        raise ValueError("motion: the cart position s(t) must stay in [0, 1] (units of l)")
    b = _basis(n)
    tab3 = mode_table(b.k, np.ascontiguousarray(s, dtype=float))  # (3, t, n): phi, phi', phi''
    stiff = system.stiffness_scale * b.stiffness()
    wp2 = np.ascontiguousarray(wp2)
    wq2 = np.ascontiguousarray(wq2)
    Phi, om2 = _modes(
        wp2,
        np.ascontiguousarray(wq2),
        tab3,
        np.ascontiguousarray(stiff, dtype=float),
        float(system.m),
    )
    return _Path(
        t=t,
        s=s,
        sd=np.ascontiguousarray(sd, dtype=float),
        sdd=np.ascontiguousarray(sdd, dtype=float),
        wp2=wp2,
        wq2=wq2,
        dkp=np.ascontiguousarray(dkp),
        dkq=np.ascontiguousarray(dkq),
        tab3=tab3,
        phi=Phi,
        om2=om2,
        omega=np.sqrt(om2),
        tip=np.asarray(b.eval(1.0, 0), dtype=float),
    )


def _path_memo(
    system: System, motion: Motion, ctl: Any, t_end: float, coef_dt: float
) -> tuple[list[tuple[float, float]], np.ndarray, np.ndarray, _Path]:
    """Return the pieces of the motion, the coefficient grid and its :class:`_Path` (memo).

    Memoised per controller tuning, path and ``coef_dt`` (as :func:`_schedule`): the velocity
    gains are not part of the key, they enter afterwards (:func:`_coefficients_on`).
    """
    key = _tuning_key(system, motion, ctl, t_end)

    def compute() -> tuple[list[tuple[float, float]], np.ndarray, np.ndarray, _Path]:
        segs = _segments(motion, t_end)
        tc, seg_c, _, _ = _grid(segs, coef_dt, 1, 3)
        return (segs, tc, seg_c, _path(system, motion, ctl, tc, t_end))

    if key is None:
        return compute()
    return _PATHS.get_or_compute((*key, float(coef_dt)), compute)


def _gain_free(
    path: _Path, system: System
) -> tuple[tuple[np.ndarray, ...], np.ndarray, np.ndarray]:
    """Return the coefficients at ``K_dp = K_dq = 0`` and the damping per unit gain (memo).

    ``D`` is affine in the velocity gains, ``D = D_0 + K_dp m Phi_p Phi_p^T + K_dq m Phi_q
    Phi_q^T`` (the damper terms of ``C`` in :func:`_coefficients`); nothing else depends on them.
    """
    key = ("gain_free", system.formulation)
    if key not in path.extra:
        nt = path.t.size
        zero = np.zeros(nt)
        base = _coefficients(
            path.phi,
            path.om2,
            path.sd,
            path.sdd,
            zero,
            zero,
            path.dkp,
            path.dkq,
            path.tab3,
            float(system.m),
            1.0 if system.formulation == "lagrangian" else 0.0,
        )
        pp, pq = path.phi[:, 0, :], path.phi[:, 1, :]
        unit_p = system.m * pp[:, :, None] * pp[:, None, :]
        unit_q = system.m * pq[:, :, None] * pq[:, None, :]
        path.extra[key] = (base, unit_p, unit_q)
    return path.extra[key]


def _coefficients_on(path: _Path, system: System, ctl: Any) -> ModalCoefficients:
    """Return the :class:`ModalCoefficients` of a :class:`_Path`, velocity gains of ``ctl``."""
    (domega, D0, G, R, S, T), unit_p, unit_q = _gain_free(path, system)
    D = D0 + float(ctl.kdp) * unit_p + float(ctl.kdq) * unit_q
    return _with_damping(path, (domega, D, G, R, S, T))


def _with_damping(path: _Path, parts: tuple[np.ndarray, ...]) -> ModalCoefficients:
    domega, D, G, R, S, T = parts
    if "P" not in path.extra:
        path.extra["P"] = np.zeros_like(T)  # every quadratic term carries a rate
        path.extra["p_static"] = -path.sdd / path.wp2
    tensors = {"P": path.extra["P"], "R": R, "S": S, "T": T, "D": D, "G": G}
    return ModalCoefficients(
        t=path.t,
        s=path.s,
        sdot=path.sd,
        sddot=path.sdd,
        omega=path.omega,
        domega=domega,
        phi=path.phi,
        tensors=tensors,
        p_static=path.extra["p_static"],
        tip=path.tip,
    )


def _gammas_on(
    path: _Path, system: System, ctl: Any, rows: np.ndarray, weight: np.ndarray, key: Any
) -> np.ndarray:
    """``weight`` times :func:`_gammas` of ``rows`` at the gains of ``ctl``, from memoised parts.

    The coefficients are linear in the table's columns and the columns affine in the gains
    (:func:`_gain_free`), so ``gamma = gamma_0 + K_dp gamma_p + K_dq gamma_q``; ``key`` names
    ``rows`` and ``weight`` in the memo.
    """
    memo = ("gammas", system.formulation, key)
    if memo not in path.extra:
        (domega, D0, G, R, S, T), unit_p, unit_q = _gain_free(path, system)
        z3, zn = np.zeros_like(T), np.zeros_like(G)
        zo = np.zeros_like(domega)
        path.extra[memo] = tuple(
            _gammas(_with_damping(path, parts), rows) * weight
            for parts in (
                (domega, D0, G, R, S, T),
                (zo, unit_p, zn, z3, z3, z3),
                (zo, unit_q, zn, z3, z3, z3),
            )
        )
    g0, gp, gq = path.extra[memo]
    return g0 + float(ctl.kdp) * gp + float(ctl.kdq) * gq


def modal_coefficients(
    system: System,
    motion: Motion,
    t: np.ndarray,
    controller: Any = None,
    t_end: float | None = None,
) -> ModalCoefficients:
    """Modes, frequencies and slow-flow coefficients at the times ``t`` (vectorised).

    At each time the modes are those of the linearisation at rest at ``s(t)`` with the effective
    springs ``omega^2 - K(t)`` (symmetric: ``K_0 Phi = M_0 Phi Omega^2``, ``Phi^T M_0 Phi = I``);

    p mode is ``e_p / sqrt(m)``. In modal coordinates the equations are ``u'' + Omega^2 u =
    -D u' - G u + Phi^T N`` with ``D = Phi^T C Phi + 2 Phi^T M_0 Phi'`` (gyroscopic speed terms,
    damping gains, moving modes: Nelson's formula ``(Phi^T M_0 Phi')_kj = Phi_k^T (K_0' - Omega_j^2
    M_0') Phi_j / (Omega_j^2 - Omega_k^2)``, diagonal ``-(Phi^T M_0' Phi)_kk / 2``) and ``G = Phi^T
    K_eps Phi`` (the ``s''`` and ``s'^2`` stiffness terms of (3.1)). ``N``
    (:func:`quadratic_forces`) is bilinear in the modal displacements, velocities and
    accelerations: the tensors ``R, S, T`` (``P = 0``: every quadratic term carries a rate).

    Parameters
    ----------
    system : System
        The plant.
    motion : Motion
        Cart motion.
    t : numpy.ndarray
        Times (units of tau).
    controller : ConstantGains or InternalResonanceController, optional
        Gains (default none).
    t_end : float, optional
        End of the gain schedule (default ``max(t)``).

    Returns
    -------
    ModalCoefficients
    """
    t = np.ascontiguousarray(t, dtype=float)
    ctl = controller if controller is not None else ConstantGains()
    path = _path(system, motion, ctl, t, float(t_end if t_end is not None else t[-1]))
    return _coefficients_on(path, system, ctl)


# ======================================================= 3. integration along a traverse
# The RK4 of the slow flow is compiled without reference counting (``model.NO_REFCOUNT``, as
# ``integrate.rk_run``): it allocates nothing, and its wrapper owns every array it touches. With
# reference counting every row view ``gam[gi]`` passed to the right-hand side cost an atomic
# increment and decrement (``docs/slowflow.md``, "Cost").
@njit(cache=True, inline="always", **NO_REFCOUNT)
def _sf_rhs(A, th, gam, gi, eq, i1, i2, ip, pv, dA, Z, E, P, new_theta):
    """``dA = sum_r gam[gi, r] A_f1 A_f2 e^{i d_r . theta}`` (conjugates as flagged).

    Branch-free gathers (:func:`_kernel_rows`): ``Z = [A, conj(A), 1]`` and ``P = [e^{i pv_v .
    theta}, their conjugates, 1]``; row ``r`` multiplies ``Z[i1[r]] Z[i2[r]] P[ip[r]]`` (a
    linear row's ``i2`` and a phase-free row's ``ip`` point at the 1). ``P`` is recomputed
    from the powers ``E`` of each ``e^{i theta_j}`` when ``new_theta``.
    """
    nx = A.size
    nv = pv.shape[0]
    for k in range(nx):
        dA[k] = 0.0
        Z[k] = A[k]
        Z[nx + k] = np.conj(A[k])
    Z[2 * nx] = 1.0
    if new_theta:  # E[j, d + 3] = e^{i d theta_j}, |d| <= 3: one sine and cosine per mode
        for j in range(pv.shape[1]):
            e1 = math.cos(th[j]) + 1j * math.sin(th[j])
            E[j, 3] = 1.0
            for d in range(1, 4):
                E[j, 3 + d] = E[j, 2 + d] * e1
                E[j, 3 - d] = np.conj(E[j, 3 + d])
        for v in range(nv):
            x = E[0, pv[v, 0] + 3]
            for j in range(1, pv.shape[1]):
                x = x * E[j, pv[v, j] + 3]
            P[v] = x
            P[nv + v] = np.conj(x)
        P[2 * nv] = 1.0
    for r in range(eq.size):
        dA[eq[r]] += gam[gi, r] * (Z[i1[r]] * Z[i2[r]] * P[ip[r]])


@njit(cache=True, inline="always", **NO_REFCOUNT)
def _sf_coefs(t, tc, lo, top, i, gc, lc, omc, p, W, LW, OW):
    """Interpolate the coefficient grid at ``t`` into row ``p`` of ``W``, ``LW``, ``OW``.

    ``i`` is the interval found for the previous (earlier) time; returns the one of ``t``:
    the last ``tc[i] <= t`` in ``[lo, top]`` (the piece of the motion ``t`` lies in).
    """
    while i < top and tc[i + 1] <= t:
        i += 1
    d = tc[i + 1] - tc[i]
    w = (t - tc[i]) / (d if d > 1e-300 else 1e-300)
    w = min(max(w, 0.0), 1.0)
    for c in range(gc.shape[1]):
        W[p, c] = (1.0 - w) * gc[i, c] + w * gc[i + 1, c]
    for c in range(lc.shape[1]):
        LW[p, c] = (1.0 - w) * lc[i, c] + w * lc[i + 1, c]
    for c in range(omc.shape[1]):
        OW[p, c] = (1.0 - w) * omc[i, c] + w * omc[i + 1, c]
    return i


@njit(cache=True, **NO_REFCOUNT)
def _sf_steps(
    A,
    gc,
    lc,
    omc,
    tc,
    c_lo,
    c_top,
    eq,
    i1,
    i2,
    ip,
    pv,
    seg_steps,
    seg_h,
    seg_t0,
    seg_t1,
    kick,
    tout,
    Aout,
    thout,
    omout,
    segout,
    th,
    k1,
    k2,
    k3,
    k4,
    At,
    tt,
    Z,
    E,
    P,
    X,
    W,
    LW,
    OW,
):
    """Lawson RK4 over the segments into ``tout``, ``Aout``, ``thout``, ``omout`` (no allocation).

    The coefficients are interpolated linearly from the grid ``tc`` (within each piece of the
    motion) at the node, midpoint and end of every step; at a piece's ends the times move
    inward by ``1e-9`` of its length (``s''`` is one-sided there). The resonant modes' own
    linear rates (``lc``: the diagonal rows, ``A_k' = lam_k A_k + ...``) are integrated exactly
    through the factors ``X[k] = exp(int lam_k)`` over the half and the whole step (Simpson's
    rule on the node, midpoint and end values); classical RK4 acts on the rest. With ``lam = 0``
    every factor is 1 and the step is classical RK4, bit for bit.
    """
    nx = A.size
    npm = lc.shape[1]
    nseg = seg_steps.size
    o = 0
    for j in range(nseg):
        h = seg_h[j]
        a = seg_t0[j]
        ns = seg_steps[j]
        eps = 1e-9 * (seg_t1[j] - a)
        lo = c_lo[j]
        top = c_top[j]
        if j > 0 and kick[j] != 0.0:  # jump of the quasi-static p offset: p is continuous
            A[0] += kick[j] * (math.cos(th[0]) - 1j * math.sin(th[0]))
        ci = _sf_coefs(a + eps, tc, lo, top, lo, gc, lc, omc, 2, W, LW, OW)
        for n in range(ns + 1):
            tout[o] = a + n * h
            segout[o] = j
            for i in range(nx):
                Aout[o, i] = A[i]
                thout[o, i] = th[i]
                omout[o, i] = OW[2, i]  # the end of the last step is this node
            o += 1
            if n == ns:
                break
            for c in range(W.shape[1]):  # the node: the previous step's end
                W[0, c] = W[2, c]
            for c in range(npm):
                LW[0, c] = LW[2, c]
            for c in range(nx):
                OW[0, c] = OW[2, c]
            ci = _sf_coefs(a + (h / 2.0) * (2 * n + 1), tc, lo, top, ci, gc, lc, omc, 1, W, LW, OW)
            t1 = a + (h / 2.0) * (2 * n + 2)
            if n + 1 == ns:
                t1 -= eps
            ci = _sf_coefs(t1, tc, lo, top, ci, gc, lc, omc, 2, W, LW, OW)
            # X[0]: exp over [t, t + h/2], X[2]: over [t + h/2, t + h], X[1]: over the step
            for k in range(npm):
                l0 = LW[0, k]
                lm = LW[1, k]
                l1 = LW[2, k]
                if l0 == 0.0 and lm == 0.0 and l1 == 0.0:
                    X[0, k] = 1.0
                    X[1, k] = 1.0
                    X[2, k] = 1.0
                else:
                    half = h / 24.0 * (5.0 * l0 + 8.0 * lm - l1)
                    rest = h / 24.0 * (-l0 + 8.0 * lm + 5.0 * l1)  # the two add up to Simpson's
                    X[0, k] = np.exp(half)
                    X[2, k] = np.exp(rest)
                    X[1, k] = X[0, k] * X[2, k]
            _sf_rhs(A, th, W, 0, eq, i1, i2, ip, pv, k1, Z, E, P, True)
            for i in range(nx):
                At[i] = X[0, i] * (A[i] + 0.5 * h * k1[i])
                tt[i] = th[i] + 0.5 * h * OW[0, i]
            _sf_rhs(At, tt, W, 1, eq, i1, i2, ip, pv, k2, Z, E, P, True)
            for i in range(nx):
                At[i] = X[0, i] * A[i] + 0.5 * h * k2[i]
            _sf_rhs(At, tt, W, 1, eq, i1, i2, ip, pv, k3, Z, E, P, False)
            for i in range(nx):
                At[i] = X[1, i] * A[i] + h * (X[2, i] * k3[i])
                tt[i] = th[i] + h * OW[2, i]
            _sf_rhs(At, tt, W, 2, eq, i1, i2, ip, pv, k4, Z, E, P, True)
            for i in range(nx):
                A[i] = X[1, i] * A[i] + h / 6.0 * (
                    X[1, i] * k1[i] + 2.0 * (X[2, i] * k2[i]) + 2.0 * (X[2, i] * k3[i]) + k4[i]
                )
                th[i] += h / 6.0 * (OW[0, i] + 4.0 * OW[1, i] + OW[2, i])


@njit(cache=True)
def _sf_run(
    A0, gc, lc, omc, tc, c_lo, c_top, eq, i1, i2, ip, pv, seg_steps, seg_h, seg_t0, seg_t1, kick
):
    """Lawson RK4 over the segments (:func:`_sf_steps`); returns t, A, theta, Omega, piece.

    Allocates the outputs and the work arrays; :func:`_sf_steps` (no reference counting) steps.
    """
    nx = A0.size
    nn = 0
    for j in range(seg_steps.size):
        nn += seg_steps[j] + 1
    tout = np.empty(nn)
    Aout = np.empty((nn, nx), dtype=np.complex128)
    thout = np.empty((nn, nx))
    omout = np.empty((nn, nx))
    segout = np.empty(nn, dtype=np.int64)
    A = A0.copy()
    th = np.zeros(nx)
    k1 = np.empty(nx, dtype=np.complex128)
    k2 = np.empty(nx, dtype=np.complex128)
    k3 = np.empty(nx, dtype=np.complex128)
    k4 = np.empty(nx, dtype=np.complex128)
    At = np.empty(nx, dtype=np.complex128)
    tt = np.empty(nx)
    Z = np.empty(2 * nx + 1, dtype=np.complex128)
    E = np.empty((pv.shape[1], 7), dtype=np.complex128)
    P = np.empty(2 * pv.shape[0] + 1, dtype=np.complex128)
    X = np.ones((3, nx), dtype=np.complex128)  # the spectators' stay 1
    W = np.empty((3, gc.shape[1]), dtype=np.complex128)
    LW = np.empty((3, lc.shape[1]), dtype=np.complex128)
    OW = np.empty((3, nx))
    _sf_steps(
        A, gc, lc, omc, tc, c_lo, c_top, eq, i1, i2, ip, pv, seg_steps, seg_h, seg_t0, seg_t1,
        kick, tout, Aout, thout, omout, segout, th, k1, k2, k3, k4, At, tt, Z, E, P, X, W, LW, OW,
    )  # fmt: skip
    return tout, Aout, thout, omout, segout


def _segments(motion: Motion, t_end: float) -> list[tuple[float, float]]:
    cuts = sorted({0.0, t_end, *[float(b) for b in motion.breaks if 0.0 < b < t_end]})
    return [(a, b) for a, b in itertools.pairwise(cuts) if b - a > 1e-9 * max(1.0, t_end)]


def _gammas(co: ModalCoefficients, rows: np.ndarray) -> np.ndarray:
    """Complex coefficient of every kept table row at every time of ``co``, ``(t, rows)``."""
    tab = _compiled_table()
    where = np.full(tab.eq.size, -1, dtype=np.int64)
    where[rows] = np.arange(rows.size)
    return _gammas_kernel(
        co.columns(),
        np.ascontiguousarray(co.omega[:, :_N_RES]),
        where,
        rows.size,
        tab.term_row,
        tab.term_col,
        tab.term_c,
        tab.term_om,
    )


@njit(cache=True)
def _gammas_kernel(cols, om, where, nrows, term_row, term_col, term_c, term_om):
    nt = cols.shape[0]
    nm = om.shape[1]
    # integer powers Omega_k^p, -4 <= p <= 4 (the table has -1..2)
    pw = np.ones((nt, nm, 9))
    for a in range(nt):
        for k in range(nm):
            for e in range(1, 5):
                pw[a, k, 4 + e] = pw[a, k, 3 + e] * om[a, k]
                pw[a, k, 4 - e] = 1.0 / pw[a, k, 4 + e]
    ip = np.empty(term_om.shape, dtype=np.int64)
    for q in range(term_row.size):
        for k in range(nm):
            e = round(term_om[q, k])
            if abs(e - term_om[q, k]) > 0 or abs(e) > 4:
                raise ValueError("the term table has a power of Omega outside -4..4")
            ip[q, k] = 4 + e
    out = np.zeros((nt, nrows), dtype=np.complex128)
    for q in range(term_row.size):
        w = where[term_row[q]]
        if w < 0:
            continue
        c = term_col[q]
        for a in range(nt):
            f = cols[a, c]
            for k in range(nm):
                f *= pw[a, k, ip[q, k]]
            out[a, w] += f * term_c[q]
    return out


def _quadratic_gammas(
    co: ModalCoefficients, rows: np.ndarray, kappa: np.ndarray | None = None
) -> np.ndarray:
    """Coefficients of quadratic table rows computed directly from the tensors, ``(t, rows)``.

    Row ``A_i^(c_i) A_j^(c_j)`` of equation k: ``sum X_kab / (2 i Omega_k)`` over the orderings
    of the two factors, ``X_kab = P_kab + R_kab l_b + S_kab l_a l_b + T_kab w_b`` with ``l =
    i Omega + kappa``, ``w = -Omega^2 + 2 i Omega kappa`` (conjugated for a conjugated factor):
    the rates of ``u = A e^{i theta} + cc`` when ``A' = kappa A``. With ``kappa = 0`` these are
    the stored table's coefficients (a test compares); with ``kappa`` the linear diagonal rate of
    each mode (its damping and frequency shift) they are first order in the damping too.
    """
    tab = _compiled_table()
    om = np.ascontiguousarray(co.omega[:, :_N_RES])
    kap = np.zeros(om.shape, dtype=complex) if kappa is None else np.ascontiguousarray(kappa)
    te = co.tensors
    return _quad_kernel(
        te["P"], te["R"], te["S"], te["T"], om, kap, tab.eq[rows], tab.f1[rows], tab.f2[rows]
    )


@njit(cache=True)
def _quad_kernel(P, R, S, T, om, kap, eq, f1, f2):
    nt = om.shape[0]
    nr = eq.size
    out = np.zeros((nt, nr), dtype=np.complex128)
    for a in range(nt):
        for r in range(nr):
            k = eq[r]
            acc = 0.0j
            for o in range(2):
                if o == 1 and f1[r, 0] == f2[r, 0] and f1[r, 1] == f2[r, 1]:
                    break  # A_i^2: one ordering
                i, ci = (f1[r, 0], f1[r, 1]) if o == 0 else (f2[r, 0], f2[r, 1])
                j, cj = (f2[r, 0], f2[r, 1]) if o == 0 else (f1[r, 0], f1[r, 1])
                li = 1j * om[a, i] + kap[a, i]
                lj = 1j * om[a, j] + kap[a, j]
                wj = -(om[a, j] ** 2) + 2j * om[a, j] * kap[a, j]
                if ci:
                    li = np.conj(li)
                if cj:
                    lj = np.conj(lj)
                    wj = np.conj(wj)
                acc += P[a, k, i, j] + R[a, k, i, j] * lj + S[a, k, i, j] * li * lj
                acc += T[a, k, i, j] * wj
            out[a, r] = acc / (2j * om[a, k])
    return out


def _from_state(u: Any, ud: Any, lam: Any) -> Any:
    """Solve ``u = A + conj(A)``, ``u' = lam A + conj(lam A)`` for ``A``.

    ``lam = i Omega + kappa``; ``kappa = 0`` gives ``A = (u - i u'/Omega) / 2``.
    """
    lb = np.conj(lam)
    return (lb * u - ud) / (lb - lam)


def _mass_at_start(co: ModalCoefficients, system: System) -> np.ndarray:
    """Return the mass matrix ``M_0`` at rest at the cart position ``s(t_0)`` (eq. 3.1)."""
    n = system.n_modes
    m = system.m
    phi0 = _basis(n).eval(float(co.s[0]), 0)
    M0 = np.zeros((n + 2, n + 2))
    M0[0, 0] = M0[1, 1] = m
    M0[1, 2:] = M0[2:, 1] = m * phi0
    M0[2:, 2:] = np.eye(n) + m * np.outer(phi0, phi0)
    return M0


def _initial_amplitudes(
    co: ModalCoefficients,
    initial: Initial,
    system: System,
    kappa0: np.ndarray | None = None,
    M0: np.ndarray | None = None,
) -> np.ndarray:
    """``A_k(0)`` from ``u = Phi^T M_0 (x - x_s)``, ``u' = Phi^T M_0 x'`` (:func:`_from_state`)."""
    n = system.n_modes
    y0 = initial.state(system, tip_value=float(co.tip[0]))
    x0 = y0[: n + 2].copy()
    x0[0] -= co.p_static[0]
    if M0 is None:
        M0 = _mass_at_start(co, system)
    u0 = co.phi[0].T @ M0 @ x0
    ud0 = co.phi[0].T @ M0 @ y0[n + 2 :]
    lam = 1j * co.omega[0] + (0.0 if kappa0 is None else kappa0)
    return _from_state(u0, ud0, lam).astype(complex)


def _taper(rate: np.ndarray, band: float) -> np.ndarray:
    """Weight of a term with phase rate ``rate``: 1 below ``band``, 0 above ``2 band`` (C1)."""
    x = np.clip((np.abs(rate) - band) / band, 0.0, 1.0)
    return 1.0 - x * x * (3.0 - 2.0 * x)


def _interp_weights(
    tc: np.ndarray, seg_c: np.ndarray, t: np.ndarray, seg_t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Interval ``idx`` (within the same piece of the motion) and weight of each ``t`` in ``tc``."""
    first = np.searchsorted(seg_c, seg_t)
    last = np.searchsorted(seg_c, seg_t, side="right") - 1
    idx = np.clip(np.searchsorted(tc, t, side="right") - 1, first, np.maximum(first, last - 1))
    w = np.clip((t - tc[idx]) / np.maximum(tc[idx + 1] - tc[idx], 1e-300), 0.0, 1.0)
    return idx, w


def _lerp(y: np.ndarray, idx: np.ndarray, w: np.ndarray) -> np.ndarray:
    if y.ndim == 2:
        return _lerp2(np.ascontiguousarray(y), idx, w)
    ww = w.reshape((-1,) + (1,) * (y.ndim - 1))
    return (1.0 - ww) * y[idx] + ww * y[idx + 1]


@njit(cache=True)
def _lerp2(y, idx, w):
    out = np.empty((idx.size, y.shape[1]), dtype=y.dtype)
    for a in range(idx.size):
        i = idx[a]
        for c in range(y.shape[1]):
            out[a, c] = (1.0 - w[a]) * y[i, c] + w[a] * y[i + 1, c]
    return out


def _grid(
    segs: list[tuple[float, float]], dt: float, refine: int, least: int
) -> tuple[np.ndarray, ...]:
    """Split each piece of the motion into ``n`` intervals of at most ``dt`` (at least ``least``).

    Returns the times (``refine`` per interval, the ends nudged inward for the one-sided s''),
    the piece of each time, ``n`` and the spacing per piece.
    """
    times, seg, ns, hs = [], [], [], []
    for j, (a, b) in enumerate(segs):
        n = max(least, math.ceil((b - a) / dt - 1e-9))
        hh = (b - a) / n
        tt = a + (hh / refine) * np.arange(refine * n + 1)
        eps = 1e-9 * (b - a)
        tt[0] += eps
        tt[-1] -= eps
        times.append(tt)
        seg.append(np.full(tt.size, j))
        ns.append(n)
        hs.append(hh)
    return np.concatenate(times), np.concatenate(seg), np.array(ns, dtype=np.int64), np.array(hs)


#: Most steps :func:`solve` takes (its nodes cost ~100 bytes and ~1 us each): more is refused
#: up front with the reason.
MAX_STEPS = 1_000_000
#: Most samples of the rebuilt signals (``t_end / sample_dt``).
MAX_SAMPLES = 2_000_000
#: Most points of the coefficient grid (``t_end / coef_dt``; ~15 us each).
MAX_COEF_POINTS = 50_000

_KERNEL_ROWS = Memo("slowflow.kernel_rows", 256)


def _kernel_rows(rows: np.ndarray, nx: int, integrator: str) -> tuple[np.ndarray, ...]:
    """``own, quad, lin, eq, i1, i2, ip, pv``: the kernel's view of the table's ``rows`` (memo).

    ``own`` flags each resonant mode's own linear rate (its phase-free diagonal row), exact
    under ``"lawson"`` and left out of the RK4 stages; ``quad`` the quadratic rows, ``lin`` the
    other linear ones (with ``quad``, they bound the default step). The kernel's rows are those
    not ``own``, then the spectators' diagonal rows. ``i1``, ``i2`` index ``[A, conj(A), 1]``
    and ``ip`` indexes ``[e^{i pv . theta}, conjugates, 1]``, ``pv`` the distinct phase vectors
    up to sign (first nonzero entry positive), products of powers of each ``e^{i theta_j}``
    (:func:`_sf_rhs`).
    """
    key = (rows.tobytes(), nx, integrator)
    hit = _KERNEL_ROWS.get(key)
    if hit is None:
        tab = _compiled_table()
        own = (
            (tab.f2[rows, 0] < 0)
            & (tab.f1[rows, 0] == tab.eq[rows])
            & (tab.f1[rows, 1] == 0)
            & ~np.any(tab.phase[rows] != 0, axis=1)
        )
        if integrator == "rk4":
            own[:] = False
        krows = rows[~own]
        if np.any(np.abs(tab.phase[krows]) > 3):
            raise RuntimeError("the term table has a phase with |d_j| > 3")
        spect = np.arange(_N_RES, nx)
        eq = np.concatenate([tab.eq[krows], spect]).astype(np.int64)
        one = 2 * nx  # Z[2 nx] = 1
        i1 = np.concatenate([tab.f1[krows, 0] + nx * tab.f1[krows, 1], spect])
        f2 = tab.f2[krows]
        i2 = np.concatenate(
            [np.where(f2[:, 0] >= 0, f2[:, 0] + nx * f2[:, 1], one), 0 * spect + one]
        )
        vecs: list[tuple[int, ...]] = []
        sign = np.zeros(eq.size, dtype=np.int64)
        vi = np.zeros(eq.size, dtype=np.int64)
        for r, d in enumerate(tab.phase[krows]):  # phases only over the resonant modes
            nz = np.flatnonzero(d)
            if nz.size:
                sign[r] = 1 if d[nz[0]] > 0 else -1
                v = tuple(int(x) for x in sign[r] * d)
                if v not in vecs:
                    vecs.append(v)
                vi[r] = vecs.index(v)
        nv = len(vecs)
        ip = np.where(sign > 0, vi, np.where(sign < 0, nv + vi, 2 * nv))
        pv = np.array(vecs, dtype=np.int64).reshape(nv, _N_RES)
        quad = tab.f2[rows, 0] >= 0
        lin = ~quad & ~own  # the own rates are exact: they do not bound the step
        hit = _KERNEL_ROWS.put(
            key, (own, quad, lin, eq, i1.astype(np.int64), i2.astype(np.int64), ip, pv)
        )
    return hit


_P = ParamSpec("_P")
_R = TypeVar("_R")


def _interrupt_at_the_end(fn: Callable[_P, _R]) -> Callable[_P, _R]:
    """Serve a Ctrl-C that arrives during ``fn`` when it returns (:func:`deferred_interrupt`).

    :func:`solve` is bounded (:data:`MAX_STEPS`, :data:`MAX_SAMPLES`, :data:`MAX_COEF_POINTS`:
    about a second at most) and mostly compiled code, where a ``KeyboardInterrupt`` raised
    inside numba's dispatcher surfaces as a ``SystemError``.
    """

    @functools.wraps(fn)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        with deferred_interrupt():
            out = fn(*args, **kwargs)
        return out

    return wrapper


@_interrupt_at_the_end
def solve(
    system: System,
    motion: Motion,
    initial: Initial | None = None,
    controller: Any = None,
    t_end: float | None = None,
    *,
    band: float = 0.25,
    step: float | None = None,
    accuracy: float = 0.6,
    coef_dt: float = 4.0,
    sample_dt: float = 0.05,
    window: float = 10.0,
    damped_rates: bool = False,
    integrator: str = "lawson",
) -> SlowFlowResult:
    """Integrate the slow flow of the tuned system along the cart's motion.

    Parameters
    ----------
    system : System
        The plant (``formulation`` selects the quadratic terms).
    motion : Motion
        Cart motion.
    initial : Initial, optional
        Initial values (eqs. 2.24-2.25); default ``Initial()``.
    controller : ConstantGains or InternalResonanceController, optional
        The gains (scheduled tuning, damping); default none.
    t_end : float, optional
        End time (default: the end of the motion, or 100 for a cart at rest).
    band : float
        Resonance band (rad / tau): a term of the modulation equations whose phase rate
        ``|d . Omega|`` is below ``band`` counts fully, above ``2 band`` not at all (a smooth
        taper between). The tuned combination ``Omega_1 - 2 Omega_3`` has a rate ~1e-3.
    step : float, optional
        RK4 step (units of tau); default from ``accuracy``.
    accuracy : float
        Default step: ``accuracy`` over the fastest rate of the slow flow (largest kept phase
        rate, damping, coupling at the initial amplitude), at most 1.
    coef_dt : float
        Spacing of the grid on which modes and coefficients are computed (linear in between,
        within each piece of the motion); at most :data:`MAX_COEF_POINTS` points.
    sample_dt : float
        Spacing of the rebuilt signals behind :meth:`SlowFlowResult.envelope`.
    window : float
        Envelope window (as :func:`beamcart.metrics.envelope`).
    damped_rates : bool
        Evaluate the velocities and accelerations in the quadratic terms with each resonant
        mode's own linear rate ``kappa_k`` (``A_k' = kappa_k A_k``: its damping, adiabatic
        factor and frequency shift), ``u' = (i Omega + kappa) A e^{i theta} + cc``: the
        coupling then is first order in the damping as well (strict first order drops these
        O(a^2 mu) terms; they matter when ``mu / Omega`` is not small, e.g. Set 2).
    integrator : {"lawson", "rk4"}
        ``"lawson"`` (default) integrates each resonant mode's own linear rate (its damping,
        adiabatic factor and frequency shift: the phase-free diagonal rows) exactly, by an
        integrating factor, and RK4 the rest (Lawson's method); the default step is then bounded
        by the coupling and the phase rates alone. ``"rk4"``: classical RK4 on everything, the
        default step bounded by the damping too (Set 2's damping halves it).

    Returns
    -------
    SlowFlowResult

    Raises
    ------
    ValueError
        For out-of-range settings or a sampled-data controller.
    """
    t_wall = time.perf_counter()
    initial = initial if initial is not None else Initial()
    for name, value, kind in (
        ("system", system, System),
        ("motion", motion, Motion),
        ("initial", initial, Initial),
    ):
        if not isinstance(value, kind):
            raise ValueError(
                f"{name} must be a beamcart.{kind.__name__}, not {type(value).__name__}"
            )
    if controller is not None and not all(hasattr(controller, k) for k in ("kdp", "kdq")):
        raise ValueError(
            "controller must be a ConstantGains or an InternalResonanceController, not "
            f"{type(controller).__name__}"
        )
    if not isinstance(damped_rates, bool):
        raise ValueError(f"damped_rates = {damped_rates!r} must be True or False")
    _check_initial(initial)
    if t_end is None:
        t_end = motion.t_end if motion.t_end > 0 else 100.0
    t_end = check_real("t_end", t_end, lo=1e-3, hi=1e7)
    band = check_real("band", band, lo=0.0, lo_open=True, hi=10.0)
    accuracy = check_real("accuracy", accuracy, lo=1e-4, hi=1.0)
    coef_dt = check_real("coef_dt", coef_dt, lo=1e-3, hi=1e4)
    sample_dt = check_real("sample_dt", sample_dt, lo=1e-4, hi=t_end)
    window = check_real("window", window, lo=0.0, lo_open=True)
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator = {integrator!r} is not one of {', '.join(INTEGRATORS)}")
    if t_end / coef_dt > MAX_COEF_POINTS:
        raise ValueError(
            f"t_end / coef_dt = {t_end / coef_dt:.3g} points of the coefficient grid (an "
            f"eigenproblem each) is more than {MAX_COEF_POINTS:.0e}: raise coef_dt or shorten "
            "t_end"
        )
    if t_end / sample_dt > MAX_SAMPLES:
        raise ValueError(
            f"t_end / sample_dt = {t_end / sample_dt:.3g} samples of the rebuilt signals is more "
            f"than {MAX_SAMPLES:.0e}: raise sample_dt or shorten t_end"
        )
    ctl = controller if controller is not None else ConstantGains()
    segs, tc, seg_c, path = _path_memo(system, motion, ctl, t_end, coef_dt)
    co = _coefficients_on(path, system, ctl)
    tab = _compiled_table()
    if band not in path.extra:  # the phase rates and the band's weights: the modes' alone
        rate_all = co.omega[:, :_N_RES] @ tab.phase.T  # (t, rows): d . Omega
        wgt = _taper(rate_all, band)
        cand = np.flatnonzero(np.any(wgt > 0, axis=0))
        # each candidate's fastest phase rate where it counts (bounds the default step)
        top = np.max(np.abs(rate_all[:, cand]) * (wgt[:, cand] > 0), axis=0)
        path.extra[band] = (rate_all, wgt, cand, top)
    rate_all, wgt, cand, top_rate = path.extra[band]
    gam_c = _gammas_on(path, system, ctl, cand, wgt[:, cand], band)
    nx = system.n_modes + 2
    # spectators (beam-like modes above the pair): linear rows, as the table's diagonal rows
    spect = np.arange(_N_RES, nx)
    skey = ("spectators", system.formulation)
    if skey not in path.extra:  # their gyroscopic and adiabatic parts: free of the gains
        om_s = co.omega[:, spect]
        path.extra[skey] = (
            0.5j * co.tensors["G"][:, spect, spect] / om_s - 0.5 * co.domega[:, spect] / om_s
        )
    gam_s = path.extra[skey] - 0.5 * co.tensors["D"][:, spect, spect]
    kappa = np.zeros(co.omega.shape, dtype=complex)  # each mode's own linear rate
    if damped_rates:
        diag = np.array([_row(None, k, [[k, 0]], [0, 0, 0]) for k in range(_N_RES)])
        kappa[:, :_N_RES] = _gammas(co, diag)  # the phase-free diagonal rows: weight 1
        kappa[:, _N_RES:] = gam_s
        quad = np.flatnonzero(tab.f2[cand, 0] >= 0)
        gam_c[:, quad] = _quadratic_gammas(co, cand[quad], kappa[:, :_N_RES]) * wgt[:, cand[quad]]
    big = np.max(np.abs(gam_c), axis=0)
    keep = big > 1e-12 * max(1.0, float(np.max(big, initial=0.0)))
    rows, gam_c, big, top_rate = cand[keep], gam_c[:, keep], big[keep], top_rate[keep]
    own, quad, lin, eq, i1, i2, ip, pv = _kernel_rows(rows, nx, integrator)
    lam_c = np.zeros((gam_c.shape[0], _N_RES), dtype=complex)
    lam_c[:, tab.eq[rows[own]]] = gam_c[:, own]
    if "M0" not in path.extra:
        path.extra["M0"] = _mass_at_start(co, system)
    A0 = _initial_amplitudes(co, initial, system, kappa[0], path.extra["M0"])
    if step is None:
        if "om_ratio" not in path.extra:
            om = co.omega[:, :_N_RES]
            path.extra["om_ratio"] = math.sqrt(float(np.max(om) / np.min(om)))
        amax = 2.0 * float(np.max(np.abs(A0[:_N_RES]))) * path.extra["om_ratio"]
        rates = {
            "phase": float(np.max(top_rate, initial=0.0)),
            "linear": float(np.max(big[lin], initial=0.0)),
            "coupling": amax * float(np.max(big[quad], initial=0.0)),
        }
        h = min(1.0, accuracy / max(sum(rates.values()), 1e-12))
    else:
        h = check_real("step", step, lo=1e-6, hi=t_end)
        rates = {}
    # RK4 steps of at most h per piece of the motion (as _grid(segs, h, 2, 1), times in the kernel)
    steps = np.array([max(1, math.ceil((b - a) / h - 1e-9)) for a, b in segs], dtype=np.int64)
    if int(steps.sum()) > MAX_STEPS:  # refused before the memory and the time are spent
        raise ValueError(
            f"the slow flow needs {int(steps.sum()):.3g} steps of {h:.3g} over t_end = "
            f"{t_end:g}, more than {MAX_STEPS:.0e}: shorten t_end or raise the step"
        )
    t0, t1 = np.array(segs).T
    hs = (t1 - t0) / steps
    if "pieces" not in path.extra:  # each piece's interval range on the coefficient grid
        lo = np.searchsorted(seg_c, np.arange(len(segs)))
        hi = np.searchsorted(seg_c, np.arange(len(segs)), side="right") - 1
        path.extra["pieces"] = (lo, hi, np.maximum(lo, hi - 1))
    c_lo, c_hi, c_top = path.extra["pieces"]
    # p's amplitude jump where a piece starts; without damped_rates (kappa = 0) the path's alone
    kick = None if damped_rates else path.extra.get("kick")
    if kick is None:
        kick = np.zeros(len(segs), dtype=complex)
        for j in range(1, len(segs)):
            du = -math.sqrt(system.m) * (co.p_static[c_lo[j]] - co.p_static[c_hi[j - 1]])
            lam = 1j * co.omega[c_lo[j], 0] + kappa[c_lo[j], 0]
            kick[j] = _from_state(du, 0.0, lam)
        if not damped_rates:
            path.extra["kick"] = kick
    # the coefficients vary on the scale of the motion: linear in between the coefficient grid
    # (its error in theta is -(dt^2/12) times the change of Omega' over the run)
    tn, An, thn, omn, segn = _sf_run(
        A0,
        np.ascontiguousarray(np.concatenate([gam_c[:, ~own], gam_s], axis=1)),
        lam_c,
        np.ascontiguousarray(co.omega),
        tc,
        c_lo,
        c_top,
        eq,
        i1,
        i2,
        ip,
        pv,
        steps,
        hs,
        t0,
        t1,
        kick,
    )
    # a slow flow that grows without bound (negative damping, say): cut where it leaves the
    # range the full model accepts (simulate.Y_LIMIT), marked incomplete
    complete, message = True, ""
    big_a = ~np.isfinite(An).all(axis=1) | (np.abs(An).max(axis=1, initial=0.0) > Y_LIMIT)
    if big_a.any():
        k = max(int(np.argmax(big_a)), 2)
        tn, An, thn, omn, segn = tn[:k], An[:k], thn[:k], omn[:k], segn[:k]
        complete = False
        message = (
            f"the slow flow diverged at t = {tn[-1]:.6g} (a modal amplitude beyond {Y_LIMIT:g}); "
            "cut there"
        )
        warnings.warn(message, RuntimeWarning, stacklevel=3)  # the caller of solve
    return SlowFlowResult(
        t=tn,
        A=An,
        theta=thn,
        omega=omn,
        segment=segn,
        coef=co,
        coef_segment=seg_c,
        system=system,
        rows=rows,
        step=float(h),
        integrator=integrator,
        step_rates=rates,
        complete=complete,
        message=message,
        sample_dt=sample_dt,
        window=window,
        wall_time=time.perf_counter() - t_wall,
    )


@njit(cache=True)
def _rebuild(A, theta, omega, idx, x, h, rows, p_static, ci, cw):
    """Rebuild p, q and the tip at the samples (compiled body of ``samples``).

    ``u = 2 Re(A e^{i theta})`` (A linear, theta cubic Hermite with ``theta' = Omega`` at the
    nodes), then the interpolated rows of ``Phi`` (and the quasi-static p offset).
    """
    ns = idx.size
    nx = A.shape[1]
    out = np.empty((3, ns))
    for a in range(ns):
        i = idx[a]
        xx = x[a]
        x2 = xx * xx
        x3 = x2 * xx
        hh = h[a]
        c0 = 2 * x3 - 3 * x2 + 1
        c1 = x3 - 2 * x2 + xx
        c2 = 3 * x2 - 2 * x3
        c3 = x3 - x2
        j = ci[a]
        w = cw[a]
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for k in range(nx):
            Ak = (1 - xx) * A[i, k] + xx * A[i + 1, k]
            th = (
                c0 * theta[i, k]
                + c1 * omega[i, k] * hh
                + c2 * theta[i + 1, k]
                + c3 * omega[i + 1, k] * hh
            )
            u = 2.0 * (Ak.real * math.cos(th) - Ak.imag * math.sin(th))
            s0 += ((1.0 - w) * rows[j, 0, k] + w * rows[j + 1, 0, k]) * u
            s1 += ((1.0 - w) * rows[j, 1, k] + w * rows[j + 1, 1, k]) * u
            s2 += ((1.0 - w) * rows[j, 2, k] + w * rows[j + 1, 2, k]) * u
        out[0, a] = s0 + (1.0 - w) * p_static[j] + w * p_static[j + 1]
        out[1, a] = s1
        out[2, a] = s2
    return out


@dataclass(frozen=True, eq=False)
class SlowFlowResult:
    """The slow flow along a traverse: complex modal amplitudes at the RK4 nodes.

    ``u_k(t) = 2 Re(A_k e^{i theta_k})`` with ``theta_k' = Omega_k(t)``; ``x = Phi(s(t)) u``
    (modes of :class:`ModalCoefficients`, resonant ones first: :data:`MODE_NAMES`), plus the
    quasi-static p offset.

    Attributes
    ----------
    t : numpy.ndarray
        Node times (a boundary between pieces of the motion appears twice: before and after
        the jump of the quasi-static p offset).
    A : numpy.ndarray
        ``(t, n + 2)`` complex amplitudes.
    theta : numpy.ndarray
        ``(t, n + 2)`` fast phases ``int Omega_k dt``.
    omega : numpy.ndarray
        ``(t, n + 2)`` frequencies.
    segment : numpy.ndarray
        Piece of the motion each node belongs to.
    coef : ModalCoefficients
        Modes and coefficients on the coefficient grid. Its arrays are shared with the memo of
        :func:`solve` (per tuning and path): treat them as read-only, or copy them first.
    coef_segment : numpy.ndarray
        Piece of the motion of each coefficient-grid point.
    system : System
    rows : numpy.ndarray
        Rows of the term table kept (:func:`load_table`).
    step : float
        RK4 step.
    integrator : str
        ``"lawson"`` or ``"rk4"`` (:func:`solve`).
    step_rates : dict of str to float
        What bounded the default step (1 / tau): ``"phase"`` (the largest kept phase rate),
        ``"linear"`` (the largest linear rate the RK4 stages see: under ``"lawson"`` not the
        modes' own), ``"coupling"`` (the quadratic terms at the initial amplitude); the step
        is ``accuracy`` over their sum, at most 1. Empty when ``step`` was given.
    complete : bool
        False when the slow flow diverged (an amplitude beyond ``simulate.Y_LIMIT`` or not
        finite): the nodes end there, and ``message`` says where.
    message : str
        Why the result is incomplete ("" when complete).
    sample_dt, window : float
        Sample spacing of the rebuilt signals and the envelope window.
    wall_time : float
        Seconds spent in :func:`solve`.
    """

    t: np.ndarray = field(repr=False)
    A: np.ndarray = field(repr=False)
    theta: np.ndarray = field(repr=False)
    omega: np.ndarray = field(repr=False)
    segment: np.ndarray = field(repr=False)
    coef: ModalCoefficients = field(repr=False)
    coef_segment: np.ndarray = field(repr=False)
    system: System
    rows: np.ndarray = field(repr=False)
    step: float
    integrator: str
    step_rates: dict[str, float]
    complete: bool
    message: str
    sample_dt: float
    window: float
    wall_time: float
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def amplitudes(self) -> np.ndarray:
        """``a_k = 2 |A_k|`` of the three resonant modes, ``(t, 3)`` (modal units)."""
        return 2.0 * np.abs(self.A[:, :_N_RES])

    @property
    def phases(self) -> np.ndarray:
        """``beta_k = arg A_k`` of the three resonant modes, ``(t, 3)`` (rad)."""
        return np.angle(self.A[:, :_N_RES])

    @property
    def energies(self) -> np.ndarray:
        """Modal energies ``2 Omega_k^2 |A_k|^2`` of all modes, ``(t, n + 2)`` (E I / l)."""
        return 2.0 * self.omega**2 * np.abs(self.A) ** 2

    def samples(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Rebuild tip, p and q on a uniform grid of spacing ``sample_dt``.

        Returns
        -------
        t : numpy.ndarray
        signals : dict
            ``tip``, ``p``, ``q`` (units of l), with the meaning of the ``Result`` attributes.
        """
        if "samples" in self._cache:
            return self._cache["samples"]
        t = self.t
        ts = np.arange(0.0, t[-1] + 0.5 * self.sample_dt, self.sample_dt)
        ts = ts[ts <= t[-1] + 1e-12]
        # the node interval of each sample (at a duplicated boundary: the node after the jump)
        idx = np.clip(np.searchsorted(t, ts, side="right") - 1, 0, t.size - 2)
        idx = np.where(t[idx + 1] - t[idx] <= 0, idx + 1, idx)
        idx = np.clip(idx, 0, t.size - 2)
        h = np.maximum(t[idx + 1] - t[idx], 1e-300)
        x = np.clip((ts - t[idx]) / h, 0.0, 1.0)
        co = self.coef
        seg_s = self.segment[idx]
        ci, cw = _interp_weights(co.t, self.coef_segment, ts, seg_s)
        # the rows of Phi that make p, q and the tip: (coefficient grid, 3, modes)
        rows = np.stack([co.phi[:, 0, :], co.phi[:, 1, :], co.tip @ co.phi[:, 2:, :]], axis=1)
        sig = _rebuild(self.A, self.theta, self.omega, idx, x, h, rows, co.p_static, ci, cw)
        out = (ts, {"tip": sig[2], "p": sig[0], "q": sig[1]})
        self._cache["samples"] = out
        return out

    def envelope(self, name: str) -> np.ndarray:
        """Envelope of a rebuilt signal, as :func:`beamcart.metrics.envelope` of a full run.

        Parameters
        ----------
        name : {"tip", "p", "q"}

        Returns
        -------
        numpy.ndarray
            On the times of :meth:`samples` (``sample_t``).

        Raises
        ------
        ValueError
            For an unknown name.
        """
        if name not in SIGNALS:
            raise ValueError(f"name = {name!r} is not one of {', '.join(SIGNALS)}")
        ts, sig = self.samples()
        return _metrics_envelope(ts, sig[name], self.window)

    @property
    def sample_t(self) -> np.ndarray:
        """Times of :meth:`samples` and :meth:`envelope`."""
        return self.samples()[0]

    def to_xarray(self, scales: Scales | None = None) -> xr.Dataset:
        """Amplitudes, phases, frequencies (node times) and envelopes (sample times).

        Every variable is nondimensional (``units = "1"``, eq. 2.1: lengths in units of the beam
        length l, times in units of tau), as :meth:`beamcart.Result.to_xarray`.

        Parameters
        ----------
        scales : Scales, optional
            For a case described in SI units: adds the auxiliary coordinates ``time`` along
            ``t`` and ``time_sample`` along ``t_sample`` in seconds, and the global attributes
            ``scale_length_m``, ``scale_time_s``, ``scale_mass_kg`` to convert back.

        Returns
        -------
        xarray.Dataset
            Dimensions ``t`` (nodes), ``mode`` (:data:`MODE_NAMES`), ``t_sample``; CF attributes.
        """
        import xarray as xr

        from ..core.version import __version__

        ts, sig = self.samples()
        r = _N_RES
        data: dict[str, Any] = {
            "amplitude": (
                ("t", "mode"),
                self.amplitudes,
                {
                    "units": "1",
                    "long_name": "slow-flow amplitude a_k = 2 |A_k| (modal, mass-normalised)",
                },
            ),
            "phase": (
                ("t", "mode"),
                self.phases,
                {"units": "rad", "long_name": "slow phase beta_k = arg A_k"},
            ),
            "omega": (
                ("t", "mode"),
                self.omega[:, :r],
                {"units": "1", "long_name": "frozen-state linear frequency Omega_k (rad / tau)"},
            ),
        }
        for name in SIGNALS:
            data[name] = (
                ("t_sample",),
                sig[name],
                {"units": "1", "long_name": f"{name} rebuilt from the slow flow (units of l)"},
            )
            data[f"envelope_{name}"] = (
                ("t_sample",),
                self.envelope(name),
                {
                    "units": "1",
                    "long_name": f"envelope of {name} (units of l), window {self.window:g} tau",
                },
            )
        coords = {
            "t": (
                "t",
                self.t,
                {
                    "units": "1",
                    "long_name": "nondimensional time t / tau (integration nodes; a boundary "
                    "between pieces of the motion appears twice, before and after p's jump)",
                },
            ),
            "t_sample": (
                "t_sample",
                ts,
                {"units": "1", "long_name": "nondimensional time t / tau (samples)"},
            ),
            "mode": (
                "mode",
                list(MODE_NAMES),
                {"long_name": "resonant mode of the frozen-state linear system"},
            ),
        }
        if scales is not None:  # an SI case: the times in seconds alongside, on the same axes
            for name, tt in (("time", self.t), ("time_sample", ts)):
                dim = "t" if name == "time" else "t_sample"
                coords[name] = (
                    dim,
                    scales.time_to_si(tt),
                    {"long_name": "time", "units": "s", "standard_name": "time"},
                )
        attrs = {
            **{f"system_{k}": v for k, v in self.system.to_dict().items()},
            "step": self.step,
            "integrator": self.integrator,
            "complete": int(self.complete),
            "window": self.window,
            "wall_time": self.wall_time,
            "model": "first-order multiple scales (beamcart.slowflow)",
            "beamcart_version": __version__,
            "Conventions": "CF-1.8",
        }
        if scales is not None:
            attrs.update(
                scale_length_m=scales.length, scale_time_s=scales.time, scale_mass_kg=scales.mass
            )
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def plot(self, full: Result | None = None, ax: Any = None) -> Figure:
        """Slow-flow envelopes of tip, p and q, over a full simulation's if given.

        Parameters
        ----------
        full : Result, optional
            A full simulation of the same case: its signals (grey) and envelopes (dashed).
        ax : sequence of 3 matplotlib Axes, optional

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        if ax is None:
            fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
        else:
            axes = list(ax)
            fig = axes[0].figure
        ts = self.sample_t
        for a, name in zip(axes, SIGNALS, strict=True):
            if full is not None:
                x = getattr(full, name)
                a.plot(full.t, x, color="0.8", lw=0.4, label=f"{name}, full model")
                a.plot(
                    full.t,
                    _metrics_envelope(full.t, x, self.window),
                    "k--",
                    lw=1.0,
                    label="envelope, full model",
                )
            a.plot(ts, self.envelope(name), "C3", lw=1.3, label="envelope, slow flow")
            a.set_ylabel(name)
        axes[0].legend(loc="upper right", fontsize=8)
        axes[-1].set_xlabel("t (tau)")
        return fig

    def beam_energy(self, band: float = 0.25) -> float:
        """Phase-averaged ``int E_beam dt`` (the design objective ``beam_energy``).

        ``E_beam = 1/2 |alpha'|^2 + 1/2 alpha^T K alpha`` averaged over the fast phases:
        ``sum_jk Re(A_j conj(A_k) e^{i (theta_j - theta_k)}) (Omega_j Omega_k Phi_aj^T Phi_ak +
        Phi_aj^T K Phi_ak)``. The cross terms of a pair are kept while their beat is slow
        (``|Omega_j - Omega_k|`` below ``band``, tapered to ``2 band``, as in :func:`solve`):
        near the clamp the tuned pair is degenerate and the beam's energy beats between them.
        Trapezoid rule on the nodes.

        Parameters
        ----------
        band : float
            Beat-frequency band (rad / tau).

        Returns
        -------
        float
            Units of ``E I / l`` times tau.
        """
        co = self.coef
        iw = _interp_weights(co.t, self.coef_segment, self.t, self.segment)
        phia = _lerp(co.phi, *iw)[:, 2:, :]
        stiff = self.system.stiffness_scale * _basis(self.system.n_modes).stiffness()
        om = self.omega
        kern = om[:, :, None] * om[:, None, :] * np.einsum("tij,tik->tjk", phia, phia)
        kern += np.einsum("tij,i,tik->tjk", phia, stiff, phia)
        z = self.A * np.exp(1j * self.theta)
        pair = z[:, :, None] * np.conj(z)[:, None, :]
        w = _taper(om[:, :, None] - om[:, None, :], band)
        e = np.sum(np.real(pair) * kern * w, axis=(1, 2))
        return float(np.sum(0.5 * (e[1:] + e[:-1]) * np.diff(self.t)))


# ================================================ 4. the frozen-state 2:1 resonance
@dataclass(frozen=True)
class Triad:
    """The 2:1 slow flow of a low mode L and a high mode H at a frozen cart state.

        A_L' = -mu_L A_L + g_L A_H conj(A_L) e^{i sigma t}
        A_H' = -mu_H A_H + g_H A_L^2 e^{-i sigma t},      sigma = Omega_H - 2 Omega_L

    (Nayfeh and Mook's (6.5) with ``g_L = i delta_1 / (2 omega_1)``, ``g_H = i delta_2 / (2
    omega_2)``). For beamcart L is the lower mode of the (q, beam-1) pair and H the p mode
    (:func:`triad_at_rest`). Conservative coupling has ``g = i c`` with real ``c``; then ``N =
    |A_L|^2 / c_L + |A_H|^2 / c_H`` is invariant (Manley-Rowe) and ``H = Re Z - sigma |A_L|^2 /
    (2 c_L)``, ``Z = A_H conj(A_L)^2 e^{i sigma t}``, too.

    Parameters
    ----------
    omega_low, omega_high : float
        Frequencies.
    g_low, g_high : complex
        Coupling coefficients.
    sigma : float
        Detuning ``Omega_H - 2 Omega_L``.
    mu_low, mu_high : float
        Linear decay rates.
    """

    omega_low: float
    omega_high: float
    g_low: complex
    g_high: complex
    sigma: float = 0.0
    mu_low: float = 0.0
    mu_high: float = 0.0

    @property
    def c(self) -> tuple[float, float]:
        """``(c_L, c_H) = (Im g_L, Im g_H)``."""
        return float(np.imag(self.g_low)), float(np.imag(self.g_high))

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """Autonomous real form in ``(A_L, B_H = A_H e^{i sigma t})``: ``y = (Re, Im, Re, Im)``.

        Parameters
        ----------
        t : float
        y : numpy.ndarray

        Returns
        -------
        numpy.ndarray
        """
        aL, bH = y[0] + 1j * y[1], y[2] + 1j * y[3]
        dL = -self.mu_low * aL + self.g_low * bH * np.conj(aL)
        dH = (1j * self.sigma - self.mu_high) * bH + self.g_high * aL * aL
        return np.array([dL.real, dL.imag, dH.real, dH.imag])

    def integrate(
        self, a_low: complex, a_high: complex, t: np.ndarray, rtol: float = 1e-11
    ) -> tuple[np.ndarray, np.ndarray]:
        """``A_L(t)``, ``A_H(t)`` from the given initial amplitudes (SciPy DOP853).

        Parameters
        ----------
        a_low, a_high : complex
            ``A_L(0)``, ``A_H(0)``.
        t : numpy.ndarray
            Output times (increasing, from 0).
        rtol : float
            Relative tolerance (absolute: ``rtol`` times the initial size).

        Returns
        -------
        A_L, A_H : numpy.ndarray
        """
        from scipy.integrate import solve_ivp

        y0 = np.array(
            [complex(a_low).real, complex(a_low).imag, complex(a_high).real, complex(a_high).imag]
        )
        scale = max(float(np.max(np.abs(y0))), 1e-300)
        sol = solve_ivp(
            self.rhs,
            (0.0, float(t[-1])),
            y0,
            method="DOP853",
            t_eval=t,
            rtol=rtol,
            atol=rtol * scale,
        )
        aL = sol.y[0] + 1j * sol.y[1]
        aH = (sol.y[2] + 1j * sol.y[3]) * np.exp(-1j * self.sigma * sol.t)
        return aL, aH

    def sech(self, a_low: float, t: np.ndarray) -> np.ndarray:
        """``|A_L|(t) = |A_L(0)| sech(kappa t)``, ``kappa = |A_L(0)| sqrt(c_L c_H)``: the exchange.

        Exact for ``sigma = mu = 0`` and ``A_H(0) = 0`` (the high mode takes all the energy,
        asymptotically); the time scale is inversely proportional to the initial amplitude.

        Parameters
        ----------
        a_low : float
            ``|A_L(0)|``.
        t : numpy.ndarray

        Returns
        -------
        numpy.ndarray
        """
        cl, ch = self.c
        return abs(a_low) / np.cosh(abs(a_low) * math.sqrt(cl * ch) * np.asarray(t))

    def exchange_period(self, a_low: complex, a_high: complex = 0.0) -> float:
        """Period of the undamped energy exchange (complete elliptic integral of the first kind).

        With ``X = |A_L|^2``: ``X'^2 = P(X) = 4 c_L^2 [c_H X^2 (N - X / c_L) - (H + sigma X / (2
        c_L))^2]``, a cubic; ``X`` oscillates between its two largest roots ``e_2 <= X <= e_1``
        and the period is ``4 K(k) / sqrt(4 c_L c_H (e_1 - e_3))`` with ``k^2 = (e_1 - e_2) /
        (e_1 - e_3)``. Infinite when ``sigma = 0`` and ``A_H(0) = 0`` (the sech solution).

        Parameters
        ----------
        a_low, a_high : complex
            Initial amplitudes.

        Returns
        -------
        float
            Time units (inf for the heteroclinic case).

        Raises
        ------
        ValueError
            If the coupling is not conservative (``Re g != 0``) or ``c_L c_H <= 0``.
        """
        from scipy.special import ellipk

        cl, ch = self.c
        if abs(np.real(self.g_low)) > 1e-9 * abs(self.g_low) or abs(
            np.real(self.g_high)
        ) > 1e-9 * abs(self.g_high):
            raise ValueError("exchange_period needs conservative coupling (g purely imaginary)")
        if not cl * ch > 0:
            raise ValueError(f"c_L c_H = {cl * ch:g} must be > 0 for a bounded exchange")
        aL, aH = complex(a_low), complex(a_high)
        X0 = abs(aL) ** 2
        N = X0 / cl + abs(aH) ** 2 / ch
        H = (aH * np.conj(aL) ** 2).real - self.sigma * X0 / (2 * cl)
        # P(X) = -4 cl ch X^3 + 4 cl^2 ch N X^2 - 4 cl^2 (H + sigma X / (2 cl))^2
        coeffs = [
            -4 * cl * ch,
            4 * cl**2 * ch * N - self.sigma**2,
            -4 * cl * H * self.sigma,
            -4 * cl**2 * H**2,
        ]
        e = np.sort(np.roots(coeffs).real)[::-1]
        e1, e2, e3 = e
        if e1 - e3 <= 0:
            return math.inf
        k2 = (e1 - e2) / (e1 - e3)
        if k2 >= 1.0 - 1e-15:
            return math.inf
        return float(4.0 * ellipk(k2) / math.sqrt(4 * cl * ch * (e1 - e3)))

    def fixed_points(self, n_invariant: float) -> list[dict[str, Any]]:
        """Steady states of the undamped slow flow at a given ``N`` and their stability.

        In a frame rotating with ``A_L = r e^{i lambda t}``, ``A_H = rho e^{i phi} e^{i (2 lambda -
        sigma) t}``: the semi-trivial state (``r = 0``, all in H) and the two phase-locked states
        ``phi = 0, pi`` with ``3 c_L rho^2 -+ sigma rho - c_H c_L N = 0``. Stability from the
        eigenvalues of the real Jacobian in that frame (one zero pair is the phase symmetry).

        Parameters
        ----------
        n_invariant : float
            ``N = |A_L|^2 / c_L + |A_H|^2 / c_H``.

        Returns
        -------
        list of dict
            ``kind``, ``a_low``, ``a_high`` (|A|), ``lam`` (frequency shift of L),
            ``max_growth`` (largest real part of the eigenvalues) and ``stable``.
        """
        cl, ch = self.c
        # A_H -> -A_H flips the signs of both couplings: work with c_L > 0
        flip = -1.0 if cl < 0 else 1.0
        cl, ch, n_invariant = flip * cl, flip * ch, flip * n_invariant
        g_low, g_high = flip * self.g_low, flip * self.g_high
        out = []
        rho_s = math.sqrt(max(ch * n_invariant, 0.0))
        states: list[tuple[str, float, complex, float]] = []
        # semi-trivial: A_L = 0, A_H = rho (any lambda; take the one locking L to H/2)
        states.append(("high mode only", 0.0, complex(rho_s), 0.5 * self.sigma))
        for kind, sgn in (("phase-locked, phi = 0", 1.0), ("phase-locked, phi = pi", -1.0)):
            disc = self.sigma**2 + 12 * cl**2 * ch * n_invariant
            rho = (sgn * self.sigma + math.sqrt(disc)) / (6 * cl)
            r2 = cl * (n_invariant - rho**2 / ch)
            if rho > 0 and r2 > 0:
                states.append((kind, math.sqrt(r2), complex(sgn * rho), sgn * cl * rho))
        for kind, r, bh, lam in states:
            y = np.array([r, 0.0, bh.real, bh.imag])

            def f(yy: np.ndarray, lam: float = lam) -> np.ndarray:
                aL, bH = yy[0] + 1j * yy[1], yy[2] + 1j * yy[3]
                dL = -1j * lam * aL + g_low * bH * np.conj(aL)
                dH = -1j * (2 * lam - self.sigma) * bH + g_high * aL * aL
                return np.array([dL.real, dL.imag, dH.real, dH.imag])

            Jm = np.zeros((4, 4))
            h = 1e-7 * max(1.0, float(np.max(np.abs(y))))
            for j in range(4):
                e = np.zeros(4)
                e[j] = h
                Jm[:, j] = (f(y + e) - f(y - e)) / (2 * h)
            growth = float(np.max(np.linalg.eigvals(Jm).real))
            scale = max(abs(cl), abs(ch)) * max(r, abs(bh), 1e-300)
            out.append(
                {
                    "kind": kind,
                    "a_low": r,
                    "a_high": abs(bh),
                    "lam": lam,
                    "max_growth": growth,
                    "stable": growth <= 1e-6 * scale,
                }
            )
        return out

    def parametric_threshold(self) -> float:
        """Give ``|A_H|`` above which the high-mode-only state is unstable.

        The lower mode grows parametrically where ``|g_L| |A_H| > sqrt(mu_L^2 + sigma^2 / 4)``.

        Returns
        -------
        float
        """
        return math.sqrt(self.mu_low**2 + 0.25 * self.sigma**2) / abs(self.g_low)

    def algebraic_rate(self) -> float:
        """``kappa`` of the algebraic decay ``|A_L|^2 ~ 1 / (2 kappa t)`` when only H is damped.

        With ``mu_L = 0`` the high mode is slaved, ``A_H ~ g_H A_L^2 / (mu_H - i sigma) e^{-i sigma
        t}``, so ``|A_L|' = -kappa |A_L|^3``, ``kappa = c_L c_H mu_H / (mu_H^2 + sigma^2)``; with
        ``mu_L > 0`` the decay turns exponential, ``e^{-mu_L t}``, once ``mu_L > kappa |A_L|^2``.

        Returns
        -------
        float
        """
        cl, ch = self.c
        return cl * ch * self.mu_high / (self.mu_high**2 + self.sigma**2)


def _row(rows: np.ndarray | None, eq: int, amps: list[list[int]], phase: list[int]) -> int:
    tab = _compiled_table()
    f2 = amps[1] if len(amps) > 1 else [-1, 0]
    for r in rows if rows is not None else range(tab.eq.size):
        if (
            tab.eq[r] == eq
            and list(tab.f1[r]) == amps[0]
            and list(tab.f2[r]) == f2
            and list(tab.phase[r]) == phase
        ):
            return int(r)
    raise KeyError((eq, amps, phase))


def triad_at_rest(system: System, s: float, kdp: float = 0.0, kdq: float = 0.0) -> Triad:
    """Build the 2:1 slow flow of the lower pair mode (L) and the p mode (H), the cart at rest.

    Coefficients from the stored term table evaluated with :func:`modal_coefficients` at
    ``s`` (springs as in ``system``, constant damping gains).

    Parameters
    ----------
    system : System
        Springs ``omega_p``, ``omega_q`` (e.g. the one-mode tuning at s), ``n_modes``,
        ``formulation``.
    s : float
        Cart position.
    kdp, kdq : float
        Velocity gains.

    Returns
    -------
    Triad
    """
    from ..model.motion import Stationary

    co = modal_coefficients(
        system, Stationary(s=float(s)), np.array([0.0, 1.0]), ConstantGains(kdp=kdp, kdq=kdq), 1.0
    )
    lo, hi = 2, 0
    rows = np.array(
        [
            _row(None, lo, [[hi, 0], [lo, 1]], [1, 0, -2]),
            _row(None, hi, [[lo, 0], [lo, 0]], [-1, 0, 2]),
            _row(None, lo, [[lo, 0]], [0, 0, 0]),
            _row(None, hi, [[hi, 0]], [0, 0, 0]),
        ]
    )
    g = _gammas(co, rows)[0]
    om = co.omega[0]
    return Triad(
        omega_low=float(om[lo]),
        omega_high=float(om[hi]),
        g_low=complex(g[0]),
        g_high=complex(g[1]),
        sigma=float(om[hi] - 2 * om[lo]),
        mu_low=float(-g[2].real),
        mu_high=float(-g[3].real),
    )


# ========================================================= 5. the design's fast stage
def fast_objective(
    system: System,
    motion: Motion,
    initial: Initial,
    controller: Any,
    t_end: float | None = None,
    **options: Any,
) -> Callable[[Mapping[str, float]], float]:
    """Return ``beam_energy`` (:func:`beamcart.design.evaluate`) from the slow flow, per gains.

    For :func:`beamcart.design.minimize` as a first stage: ``x`` holds fields of the controller
    (``kdp``, ``kdq``, ``detune_p``, ``detune_q``); each call costs one :func:`solve`.

    Parameters
    ----------
    system, motion, initial, controller
        As :func:`solve`; ``controller`` is the template whose fields ``x`` replaces.
    t_end : float, optional
        End time.
    **options
        Passed to :func:`solve`.

    Returns
    -------
    callable
        ``f(x) -> float``: :meth:`SlowFlowResult.beam_energy`.
    """

    def f(x: Mapping[str, float]) -> float:
        ctl = dataclasses.replace(controller, **dict(x))
        return solve(system, motion, initial, ctl, t_end, **options).beam_energy()

    return f
