"""The stored term table of the generic three-mode slow flow, and its compiled view.

The engine (:func:`beamcart.analysis.slowflow.engine.derive`) derives the modulation equations
of the generic three-mode system once (:func:`modal_table`, SymPy, a few seconds); their terms
are stored in ``slowflow_terms.json`` beside this module (:data:`TERMS_FILE`) and read at run
time without SymPy (:func:`load_table`; a test re-derives and compares). :func:`compiled_table`
is the same table as arrays, :func:`table_row` finds a row, :func:`taper` is the resonance
band's weight of a term by its phase rate.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...core.memo import memoize
from .engine import derive, require_sympy

__all__ = [
    "N_RES",
    "TENSORS",
    "TERMS_FILE",
    "CompiledTable",
    "compiled_table",
    "load_table",
    "modal_table",
    "table_row",
    "taper",
]

#: The stored term table of the three-mode modulation equations (derived by :func:`modal_table`).
TERMS_FILE = Path(__file__).with_name("slowflow_terms.json")
N_RES = 3
TENSORS = ("P", "R", "S", "T")  # u_i u_j, u_i u_j', u_i' u_j', u_i u_j''


# ---------------------------------------------------------- the generic three-mode table
def _generic_symbols(n: int = N_RES) -> dict[str, Any]:
    sp = require_sympy("modal_table")

    sym: dict[str, Any] = {}
    for name in TENSORS:
        for k, i, j in itertools.product(range(n), repeat=3):
            sym[f"{name}_{k}_{i}_{j}"] = sp.Symbol(f"{name}_{k}_{i}_{j}")
    for name in ("D", "G"):
        for k, j in itertools.product(range(n), repeat=2):
            sym[f"{name}_{k}_{j}"] = sp.Symbol(f"{name}_{k}_{j}")
    return sym


def modal_table(n: int = N_RES) -> dict[str, Any]:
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
    sp = require_sympy("modal_table")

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
        "generator": "beamcart.analysis.slowflow.modal_table",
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
class CompiledTable:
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
def compiled_table() -> CompiledTable:
    """Return the stored term table (:func:`load_table`) as arrays, built once.

    Returns
    -------
    CompiledTable
    """
    tab = load_table()
    n = int(tab["modes"])
    columns: list[str] = []
    for name in TENSORS:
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
    return CompiledTable(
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


def table_row(rows: np.ndarray | None, eq: int, amps: list[list[int]], phase: list[int]) -> int:
    """Find the row of equation ``eq`` with the amplitude factors ``amps`` and phase ``phase``.

    Parameters
    ----------
    rows : numpy.ndarray or None
        Rows of :func:`compiled_table` to search (None: all).
    eq : int
        Equation (resonant mode).
    amps : list of [mode, conjugated]
        One factor (a linear row) or two (a quadratic one), as the table's ``amps``.
    phase : list of int
        Phase vector over the resonant modes.

    Returns
    -------
    int
        Index of the row in the table.

    Raises
    ------
    KeyError
        If no such row is searched.
    """
    tab = compiled_table()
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


def taper(rate: np.ndarray, band: float) -> np.ndarray:
    """Weight of a term with phase rate ``rate``: 1 below ``band``, 0 above ``2 band`` (C1)."""
    x = np.clip((np.abs(rate) - band) / band, 0.0, 1.0)
    return 1.0 - x * x * (3.0 - 2.0 * x)
