"""Moving-load benchmarks of docs/benchmarks.md (issue #17), and their finite-element reference.

The page's blocks are rendered from ``docs/data/benchmarks.json`` (``examples/benchmarks.py``);
these tests fail when page and file disagree, recompute a sample of the runs, check Fryba's
series against the static influence line, and check the cantilever values against a
finite-element model written here (independent of beamcart's modes).
"""

from __future__ import annotations

import importlib.util
import itertools
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import eigh

import beamcart as bc

ROOT = Path(__file__).resolve().parents[1]


def _load():
    spec = importlib.util.spec_from_file_location(
        "benchmarks_ex", ROOT / "examples" / "benchmarks.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["benchmarks_ex"] = mod
    spec.loader.exec_module(mod)
    return mod


bm = _load()


@pytest.mark.parametrize("name", list(bm.BLOCKS))
def test_benchmark_blocks_render_the_stored_results(name):
    assert bm.doc_block(name) == bm.BLOCKS[name](bm.load()), (
        f"docs/benchmarks.md block {name!r} differs from docs/data/benchmarks.json; rewrite it "
        "with `examples/benchmarks.py --write` after checking why"
    )


# ------------------------------------------------------------------ Fryba
def test_fryba_series_reduces_to_the_static_influence_line():
    # alpha -> 0: v(L/2) under P at x = a <= L/2 is P a (3 L^2 - 4 a^2) / (48 E I)
    # (Roark, Formulas for Stress and Strain, Table 8.1 case 1e), i.e. a (3 - 4 a^2) v_0
    alpha = 1e-4
    c = alpha * math.pi
    for a in (0.1, 0.3, 0.5):
        v = bm.fryba_midspan(alpha, np.array([a / c]))[0]
        assert abs(v - a * (3 - 4 * a * a)) < 1e-6


@pytest.mark.parametrize("alpha", [0.3, 0.6, 1.5])
def test_beamcart_moving_force_matches_fryba(alpha):
    t, v = bm.beamcart_midspan(alpha, 16)
    ref = bm.fryba_midspan(alpha, t)
    # 16 modes: the modal tail (96 / pi^4) sum_{j > 16, odd} j^-4 ~ 4e-5 of v_0
    assert np.max(np.abs(v - ref)) < 5e-5
    daf, _ = bm.fryba_daf(alpha)
    assert abs(np.max(v) - daf) < 1e-4  # the tolerance on the amplification
    # one mode against the one-term series: only the integration error remains
    t1, v1 = bm.beamcart_midspan(alpha, 1)
    assert np.max(np.abs(v1 - bm.fryba_midspan(alpha, t1, terms=1))) < 1e-9


def test_exact_one_term_result_at_alpha_one():
    # Fryba ch. 1: at alpha = 1 the first term is (48 / pi^4)(sin wt - wt cos wt), largest as the
    # force leaves (wt = pi): 48 / pi^3; the terms j >= 2 vanish there, so it is exact
    _, v = bm.beamcart_midspan(1.0, 1)
    assert abs(np.max(v) - 48 / math.pi**3) < 1e-9
    assert abs(bm.fryba_daf(1.0)[0] - 48 / math.pi**3) < 1e-12
    _, v = bm.beamcart_midspan(1.0, 16)
    assert abs(np.max(v) - 48 / math.pi**3) < 1e-9


def test_amplification_peaks_near_alpha_0_6():
    r = bm.load()
    a, d = r["peak"]["alpha"], r["peak"]["daf"]
    assert 0.55 < a < 0.7
    assert abs(bm.fryba_daf(a)[0] - d) < 1e-9
    for other in (a - 0.05, a + 0.05):
        assert bm.fryba_daf(other)[0] < d
    assert max(f["daf"] for f in r["fryba"]) <= d + 1e-12


# ------------------------------------------------------------------ finite elements
def _keep(ne: int, support: str) -> np.ndarray:
    """Free degrees of freedom: clamped at node 0 (w, w'), or pinned at both ends (w)."""
    fixed = [0, 1] if support == "clamped-free" else [0, 2 * ne]
    return np.setdiff1d(np.arange(2 * (ne + 1)), fixed)


def _fe_model(ne: int, support: str = "clamped-free"):
    """Beam of ``ne`` Hermite cubic elements (E I = rho A = L = 1), clamped-free or pinned.

    Element matrices: Przemieniecki, *Theory of Matrix Structural Analysis* (1968), ch. 5 and
    11 (stiffness ``EI / h^3 [12 6h -12 6h; ...]``, consistent mass ``rho A h / 420 [156 22h 54
    -13h; ...]``). Degrees of freedom (w, w') per node, the supported ones removed.
    """
    h = 1.0 / ne
    ke = np.array(
        [[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
         [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]]
    ) / h**3  # fmt: skip
    me = h / 420 * np.array(
        [[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
         [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]]
    )  # fmt: skip
    nd = 2 * (ne + 1)
    K, M = np.zeros((nd, nd)), np.zeros((nd, nd))
    for e in range(ne):
        i = slice(2 * e, 2 * e + 4)
        K[i, i] += ke
        M[i, i] += me
    k = _keep(ne, support)
    return K[np.ix_(k, k)], M[np.ix_(k, k)], h


def _fe_shape(s: float, ne: int, h: float) -> tuple[int, np.ndarray]:
    """Element of ``x = s`` and its four Hermite shape functions with their first two
    x-derivatives there, (3, 4): they act on the element's dofs ``2 e .. 2 e + 3``."""
    e = min(int(s / h), ne - 1)
    xi = (s - e * h) / h
    n = [1 - 3 * xi**2 + 2 * xi**3, h * (xi - 2 * xi**2 + xi**3), 3 * xi**2 - 2 * xi**3,
         h * (-(xi**2) + xi**3)]  # fmt: skip
    dn = np.array([-6 * xi + 6 * xi**2, h * (1 - 4 * xi + 3 * xi**2), 6 * xi - 6 * xi**2,
                   h * (-2 * xi + 3 * xi**2)]) / h  # fmt: skip
    ddn = np.array([-6 + 12 * xi, h * (-4 + 6 * xi), 6 - 12 * xi, h * (-2 + 6 * xi)]) / h**2
    return e, np.array([n, dn, ddn])


def _fe_response(
    load: str, T: float, m: float, support: str, ne: int = 40, keep: int = 16
) -> tuple[np.ndarray, np.ndarray]:
    """FE modal coordinates of a beam crossed from x = 0 to 1 in time ``T``; (eigvecs, q(t)).

    Moving force: ``M w'' + K w = -P N(s)``. Moving mass (Lin & Trethewey, J. Sound Vib. 136,
    1990; Fryba ch. 6): ``(M + m N N^T) w'' + 2 m c N N'^T w' + (K + m c^2 N N''^T) w = -m g N``,
    with N, N', N'' the shape functions at s = c t. Integrated in the ``keep`` lowest modes of
    the FE model (its own eigenvectors, not beamcart's), DOP853 at rtol 1e-10.
    """
    K, M, h = _fe_model(ne, support)
    lam, phi = eigh(K, M)
    lam, phi = lam[:keep], phi[:, :keep]
    # the modes on every dof, zero on the supported ones: an element's rows are then a slice
    full = np.zeros((2 * (ne + 1), keep))
    full[_keep(ne, support)] = phi
    g = 1.0 / m  # P = m g = 1
    c = 1.0 / T

    def rhs(t, z):
        q, qd = z[:keep], z[keep:]
        e, shape = _fe_shape(min(c * t, 1.0), ne, h)
        n0, n1, n2 = shape @ full[2 * e : 2 * e + 4]
        if load == "force":
            acc = -lam * q - m * g * n0
        else:
            a = np.eye(keep) + m * np.outer(n0, n0)
            f = -lam * q - m * g * n0 - 2 * m * c * n0 * (n1 @ qd) - m * c * c * n0 * (n2 @ q)
            acc = np.linalg.solve(a, f)
        return np.concatenate([qd, acc])

    t = np.linspace(0.0, T, bm.SAMPLES + 1)
    sol = solve_ivp(rhs, (0, T), np.zeros(2 * keep), method="DOP853", rtol=1e-10, atol=1e-13,
                    t_eval=t)  # fmt: skip
    assert sol.success
    return phi, sol.y[:keep]


def _fe_tip_ratio(load: str, T: float, m: float) -> float:
    """Largest tip deflection / (P / 3) of the FE cantilever crossed root to tip in ``T``."""
    phi, q = _fe_response(load, T, m, "clamped-free")
    return float(np.max(-(phi[-2] @ q) * 3.0))  # the tip's w is the last-but-one dof


def _stored(load: str, periods: float, n: int) -> float:
    for c in bm.load()["cantilever"]:
        if c["load"] == load and c["periods"] == periods and c["n"] == n:
            return float(c["ratio"])
    raise KeyError((load, periods, n))


@pytest.mark.parametrize("load", ["force", "rigid_mass"])
@pytest.mark.parametrize("periods", [0.5, 1.0, 2.0, pytest.param(5.0, marks=pytest.mark.slow)])
def test_cantilever_passage_matches_finite_elements(load, periods):
    m = 1.0 if load == "force" else bm.CANTILEVER_MASS
    T = periods * bm.cantilever_period()
    fe = _fe_tip_ratio(load, T, m)
    ours = _stored(load, periods, 16)
    # measured agreement ~1e-7; the FE mesh error (20 vs 40 elements) is ~1e-6 and beamcart's
    # 16-mode truncation (8 vs 16 modes, k^-4 tail) ~1e-6 past 16 modes: 2e-5 bounds both
    assert abs(ours - fe) < 2e-5, (ours, fe)


def test_stored_cantilever_values_match_a_fresh_run():
    for load, per in (("force", 0.5), ("rigid_mass", 2.0)):
        fresh = bm.cantilever_tip(load, per, 16)["ratio"]
        assert abs(fresh - _stored(load, per, 16)) < 1e-9


# ------------------------------------------------------------------ Biggs / Yang-Yau
def test_biggs_case_frequencies_and_static_deflection():
    g = bm.load()["biggs"]
    # f_1 = (pi / 2 L^2) sqrt(E I / m) (simply supported beam, Blevins Table 8-1), the vehicle
    # sqrt(k / M) / 2 pi; the SI conversion of beamcart gives the same f_1 from k_1^2 / (2 pi tau)
    assert abs(g["f1"] - 4.7779) < 1e-4
    assert abs(g["fv"] - 2.6507) < 1e-4
    tau = bm.biggs_physical().scales().time
    assert abs(math.pi**2 / (2 * math.pi * tau) - g["f1"]) < 1e-12 * g["f1"]
    assert abs(g["static"] - 2.2062e-3) < 1e-7


def test_biggs_moving_force_equals_fryba_and_sprung_mass_differs_as_documented():
    g = bm.load()["biggs"]
    last = g["rows"][-1]
    assert last["n"] == 16
    # the moving force: Fryba's series at the same alpha, to the 16-mode tail (~4e-5)
    assert abs(last["force"] / g["static"] - g["fryba_daf"]) < 1e-4
    # the classical sprung mass converges in modes: 8 -> 16 changes it by less than the 8-mode
    # tail of a point load's midspan series, (96 / pi^4) sum_{j >= 9, odd} j^-4 = 3.1e-4 ...
    c8 = next(r for r in g["rows"] if r["n"] == 8)
    tail8 = 96 / math.pi**4 * sum(j**-4.0 for j in range(9, 4001, 2))
    assert abs(c8["classical"] / last["classical"] - 1) < 1.1 * tail8
    # ... and beamcart's spring-mass (thesis kinematics, docs/benchmarks.md finding) sits 0.5 to
    # 1.5 % below it: a test that fails if the difference vanishes or grows unnoticed
    assert -0.015 < last["sprung"] / last["classical"] - 1 < -0.005
    # fresh runs reproduce the stored values
    _, v = bm.biggs_beamcart(16)
    assert abs(np.max(v) - last["sprung"]) < 1e-12
    _, vc = bm.biggs_classical(16)
    assert abs(np.max(vc) - last["classical"]) < 1e-12


@pytest.mark.parametrize("alpha", [pytest.param(0.25, marks=pytest.mark.slow), 0.5])
def test_moving_mass_on_simply_supported_beam_matches_finite_elements(alpha):
    ne = 40
    T = 1.0 / (alpha * math.pi)
    stored = [x for x in bm.load()["ss_mass"] if x["alpha"] == alpha]
    for x in stored:
        load, m = ("force", 1.0) if x["m"] == 0.0 else ("rigid_mass", x["m"])
        phi, q = _fe_response(load, T, m, "pinned-pinned", ne=ne)
        mid = 2 * (ne // 2) - 1  # w at node ne/2 (node 0's w is removed)
        fe = float(np.max(-(phi[mid] @ q) * 48.0))
        # FE (40 elements, 16 of its own modes) and beamcart (16 modes): both truncate the modal
        # series near j = 16, whose midspan tail is ~4e-5 of v_0 (docs/benchmarks.md)
        assert abs(fe - x["daf"]) < 4e-5, (x, fe)
    dafs = [x["daf"] for x in stored]
    assert all(b > a for a, b in itertools.pairwise(dafs))  # heavier -> larger DAF


def test_crane_girder_example_matches_the_page_and_the_hand_statics():
    """examples/crane_girder.toml (SI) run afresh: the stored numbers and Roark's statics."""
    c = bm.crane()
    stored = bm.load()["crane"]
    for key in ("deflection", "moment"):
        for field in ("max_abs", "static_max_abs") if key == "deflection" else ("max_abs",):
            np.testing.assert_allclose(
                c[key][field], stored[key][field], rtol=1e-6
            )  # rtol 1e-9 runs
    # the static reference against P L^3 / (48 E I) + 5 w L^4 / (384 E I) (Roark Table 8.1,
    # cases 1e and 2e): 8 sine modes miss (96 / pi^4) sum_{j > 8, odd} j^-4 ~ 3e-4 of the
    # point load's part (76 % of the total); measured -2.4e-4
    assert abs(c["deflection"]["static_max_abs"][0] / c["hand_deflection_mid"] - 1) < 5e-4
    # quasi-static passage (alpha = v / (2 f_1 L) = 0.0015): the amplification is 1 within 1e-4
    assert abs(c["cruise_speed"] / (2 * c["f1_hz"] * c["length_m"]) - 0.0015) < 1e-4
    assert all(abs(d - 1) < 1e-4 for d in c["deflection"]["daf"])
    # the moment's modal series under the point load misses sum_{j > 8, odd} 1 / j^2 of
    # (8 / pi^2) sum_j 1 / j^2 = 1, i.e. 5 % of P L / 4 (4 % of the total): between 3 and 6 %
    assert -0.06 < c["moment"]["max_abs"][0] / c["hand_moment_mid"] - 1 < -0.03
    assert c["separations"] == []
    assert c["deflection"]["max_abs"][0] < c["limit_L600"]


def test_biggs_classical_sprung_mass_matches_a_published_reproduction():
    """The classical column of the Biggs table against vfife's verification case 38.

    Source: https://github.com/maolin2000/vfife (commit 1c76bed),
    verification/case_38_sprung_mass_crossing.yaml: peak midspan deflection 2.40658 mm from
    its own 20 sine modes, "5, 10 and 20 modes agree to 3e-4". Our 16-mode value may differ
    by that much plus our own 16-vs-8-mode change (2e-4 in the stored table): 5e-4.
    """
    rows = {r["n"]: r for r in bm.load()["biggs"]["rows"]}
    assert abs(rows[16]["classical"] / bm.BIGGS_VFIFE_PEAK - 1) < 5e-4
    # beamcart's spring-mass differs from it as from the classical column (the finding above)
    assert -0.012 < rows[16]["sprung"] / bm.BIGGS_VFIFE_PEAK - 1 < -0.006


@pytest.mark.parametrize("formulation", ["thesis", "lagrangian"])
def test_stiff_spring_limit_of_the_two_formulations(formulation):
    """With a stiff spring the printed equations tend to the rigid moving mass; Lagrange's not.

    m = 0.25 (beam masses) of weight 1 crossing the simply supported beam at alpha = 0.5, 8
    modes, starting at rest on its spring; midspan DAF. Measured: thesis - rigid = +3.5e-4
    (omega_p = omega_q = 300) and +7.3e-6 (1000); Lagrangian - rigid = -0.0316 and -0.0319.
    """
    T = 1.0 / (0.5 * math.pi)

    def daf(load, w=None):
        kw = dict(boundary="pinned-pinned", load=load, m=0.25, gravity=4.0, self_weight=False,
                  n_modes=8, formulation=formulation)  # fmt: skip
        if w is not None:
            kw.update(omega_p=w, omega_q=w)
        r = bc.simulate(
            bc.System(**kw), bc.ConstantSpeed(T=T),
            bc.Initial(tip=0.0, p=0.0, q=0.0, at=0.5, static=True), sample_dt=T / 4000,
            rtol=1e-10, atol=1e-13,
        )  # fmt: skip
        assert r.complete, r.stats.message
        return float(np.max(-r.deflection(0.5) * 48.0))

    rigid = daf("rigid_mass")
    d300, d1000 = daf("spring_mass", 300.0) - rigid, daf("spring_mass", 1000.0) - rigid
    if formulation == "thesis":
        assert abs(d1000) < 2e-5 and abs(d1000) < abs(d300) / 10  # tends to the rigid mass
    else:
        assert d300 < -0.02 and d1000 < -0.02  # a fixed offset that a stiffer spring keeps
