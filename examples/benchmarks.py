"""Classical moving-load benchmarks (issue #17): every number of docs/benchmarks.md.

* **Moving force on a simply supported beam** (Fryba, *Vibration of Solids and Structures
  under Moving Loads*, 1972/1999, ch. 1, eq. (1.22)): the closed-form series of the midspan
  deflection, its dynamic amplification ``DAF(alpha) = max_{0 <= t <= L/c} v(L/2, t) / v_0``
  with ``v_0 = P L^3 / (48 E I)`` and ``alpha = c / (2 f_1 L)``, against beamcart
  (``boundary = "pinned-pinned"``, ``load = "force"``, ``ConstantSpeed``).
* **Crane girder in SI** (``examples/crane_girder.toml``): the run's midspan and quarter-span
  signals (``[outputs]``) against the hand statics.
* **Moving force and moving mass on a cantilever**, root to tip (``load = "force"`` and
  ``"rigid_mass"``): the maximum tip deflection over ``P L^3 / (3 E I)`` for traverse times of
  0.5, 1, 2 and 5 first-mode periods, converged in modes (the finite-element reference is in
  ``tests/test_moving_loads.py``).

The runs take ~1 min; they store their results in ``docs/data/benchmarks.json`` (``--run``);
the page's generated blocks are rendered from that file (``--write``), and
``tests/test_moving_loads.py`` fails when page and file disagree, and recomputes a sample.

    .venv/bin/python examples/benchmarks.py --run --write
    .venv/bin/python examples/benchmarks.py --check

Nondimensional throughout (E I = rho A = L = 1): ``f_1 = pi / 2`` for the simply supported beam,
so ``alpha = c / pi``; the load is ``P = m * gravity = 1`` (m = 1, gravity = 1).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

import beamcart as bc

sys.path.insert(0, str(Path(__file__).resolve().parent))
import docblocks  # the scripts next to this one

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "benchmarks.md"
DATA = ROOT / "docs" / "data" / "benchmarks.json"

ALPHAS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.25, 1.5, 2.0)
MODES = (1, 2, 4, 8, 16)
CONVERGENCE_ALPHAS = (0.3, 0.6, 1.0)
SERIES_TERMS = 4001  # odd terms up to 4001: the tail of sum 1/j^4 is < 1e-11
RTOL, ATOL = 1e-11, 1e-14
SAMPLES = 4000  # samples per passage
PERIODS = (0.5, 1.0, 2.0, 5.0)  # cantilever traverse times in first-mode periods
CANTILEVER_MASS = 0.2  # m / (rho A L) of the moving mass


# ------------------------------------------------------------------ Fryba's closed form
def fryba_midspan(alpha: float, t: np.ndarray, terms: int = SERIES_TERMS) -> np.ndarray:
    """``v(L/2, t) / v_0`` of Fryba's eq. (1.22), undamped, the force entering at t = 0.

    ``v / v_0 = (96 / pi^4) sum_j sin(j pi / 2) [sin(j w t) - (alpha / j) sin(w_j t)] /
    (j^2 (j^2 - alpha^2))`` with ``w = pi c / L``, ``w_j = j^2 pi^2`` (nondimensional); the
    resonant term ``j = alpha`` is replaced by its limit ``(sin th / j - j pi^2 t cos th) /
    (2 j^3)``, ``th = j^2 pi^2 t``. Only odd j contribute at midspan.
    """
    t = np.asarray(t, dtype=float)
    c = alpha * math.pi
    out = np.zeros_like(t)
    for j in range(1, terms + 1, 2):
        sgn = 1.0 if (j // 2) % 2 == 0 else -1.0  # sin(j pi / 2)
        th = j * j * math.pi**2 * t
        if abs(j - alpha) < 1e-12:
            term = (np.sin(th) / j - j * math.pi**2 * t * np.cos(th)) / (2.0 * j**3)
        else:
            term = (np.sin(j * math.pi * c * t) - (alpha / j) * np.sin(th)) / (
                j * j * (j * j - alpha * alpha)
            )
        out += sgn * term
    return 96.0 / math.pi**4 * out


def fryba_daf(alpha: float, terms: int = SERIES_TERMS) -> tuple[float, float]:
    """``(DAF, t_max / T)``: maximum of :func:`fryba_midspan` over the passage ``[0, T]``."""
    T = 1.0 / (alpha * math.pi)
    t = np.linspace(0.0, T, 4001)
    v = fryba_midspan(alpha, t, terms)
    i = int(np.argmax(v))
    if i == t.size - 1:
        return float(v[i]), 1.0
    lo, hi = t[max(i - 1, 0)], t[min(i + 1, t.size - 1)]
    res = minimize_scalar(
        lambda z: -float(fryba_midspan(alpha, np.array([z]), terms)[0]),
        bounds=(lo, hi),
        method="bounded",
        options={"xatol": 1e-13},
    )
    return float(-res.fun), float(res.x / T)


def beamcart_midspan(alpha: float, n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """beamcart's ``(t, v(L/2, t) / v_0)`` for the moving force, ``n_modes`` sine modes."""
    T = 1.0 / (alpha * math.pi)
    system = bc.System(
        boundary="pinned-pinned",
        load="force",
        m=1.0,
        gravity=1.0,
        self_weight=False,
        n_modes=n_modes,
    )
    r = bc.simulate(
        system,
        bc.ConstantSpeed(T=T),
        bc.Initial(tip=0.0, at=0.5),
        sample_dt=T / SAMPLES,
        rtol=RTOL,
        atol=ATOL,
    )
    assert r.complete, r.stats.message
    return r.t, -r.deflection(0.5) * 48.0  # the weight acts towards -v; v_0 = P / 48


# ------------------------------------------------------------------ cantilever
def cantilever_period() -> float:
    """First-mode period of the bare cantilever, ``2 pi / k_1^2``."""
    return 2.0 * math.pi / float(bc.cantilever(1).k[0]) ** 2


def cantilever_tip(load: str, periods: float, n_modes: int) -> dict[str, float]:
    """Maximum tip deflection over ``P / 3`` during a root-to-tip passage, and when."""
    T = periods * cantilever_period()
    m = 1.0 if load == "force" else CANTILEVER_MASS
    g = 1.0 / m  # P = m g = 1
    system = bc.System(load=load, m=m, gravity=g, self_weight=False, n_modes=n_modes)
    r = bc.simulate(
        system,
        bc.ConstantSpeed(T=T),
        bc.Initial(tip=0.0),
        sample_dt=T / SAMPLES,
        rtol=RTOL,
        atol=ATOL,
    )
    assert r.complete, r.stats.message
    v = -r.tip * 3.0
    i = int(np.argmax(v))
    return {"ratio": float(v[i]), "t_over_T": float(r.t[i] / T)}


# ------------------------------------------------------------------ moving mass, simply supported
MASS_RATIOS = (0.0, 0.1, 0.25, 0.5)  # m / (rho A L); 0 is the moving force
MASS_ALPHAS = (0.25, 0.5)


def ss_mass_daf(m: float, alpha: float, n_modes: int = 16) -> float:
    """Midspan DAF of a rigid mass of weight P = 1 on a simply supported beam (m = 0: force)."""
    T = 1.0 / (alpha * math.pi)
    load, mm = ("force", 1.0) if m == 0.0 else ("rigid_mass", m)
    system = bc.System(
        boundary="pinned-pinned", load=load, m=mm, gravity=1.0 / mm, self_weight=False,
        n_modes=n_modes,
    )  # fmt: skip
    r = bc.simulate(
        system, bc.ConstantSpeed(T=T), bc.Initial(tip=0.0, at=0.5), sample_dt=T / SAMPLES,
        rtol=RTOL, atol=ATOL,
    )  # fmt: skip
    assert r.complete, r.stats.message
    return float(np.max(-r.deflection(0.5) * 48.0))


# ------------------------------------------------------------------ Biggs / Yang-Yau
#: The sprung-mass railway-bridge case of Biggs (*Introduction to Structural Dynamics*, 1964)
#: as used by Yang & Yau (J. Struct. Eng. 123(11), 1997): SI, undamped.
BIGGS = {
    "length": 25.0,  # m
    "modulus": 2.87e9,  # Pa
    "inertia": 2.9,  # m^4
    "mass_per_length": 2303.0,  # kg/m
    "vehicle_mass": 5750.0,  # kg
    "vehicle_stiffness": 1595e3,  # N/m
    "speed": 100.0 / 3.6,  # m/s
    "gravity": 9.81,  # m/s^2
}
BIGGS_MODES = (1, 2, 4, 8, 16)
#: A published reproduction of the case, not the papers themselves (no copy of Biggs 1964 or Yang
#: & Yau 1997 was found): vfife (M. Tian, https://github.com/maolin2000/vfife, commit 1c76bed),
#: ``verification/case_38_sprung_mass_crossing.yaml``: "Yang & Yau (1997)'s sprung mass ...
#: entering in static equilibrium ... the beam's first 20 sine modes coupled to the mass,
#: integrated by DOP853 to rtol 1e-11 (5, 10 and 20 modes agree to 3e-4). Peak midspan
#: deflection 2.40658 mm".
BIGGS_VFIFE_PEAK = 2.40658e-3  # m


def biggs_physical() -> bc.Physical:
    """The Biggs bridge and vehicle as :class:`beamcart.Physical` (area 1 m^2, density m)."""
    b = BIGGS
    return bc.Physical(
        length=b["length"],
        area=1.0,
        density=b["mass_per_length"],
        inertia=b["inertia"],
        modulus=b["modulus"],
        mass=b["vehicle_mass"],
        k_p=b["vehicle_stiffness"],  # along the beam: barely excited at constant speed
        k_q=b["vehicle_stiffness"],
        gravity=b["gravity"],
    )


def biggs_beamcart(n_modes: int, load: str = "spring_mass") -> tuple[np.ndarray, np.ndarray]:
    """beamcart's ``(t [s], midspan deflection [m], downward)`` for the Biggs case."""
    ph = biggs_physical()
    sc = ph.scales()
    system = dataclasses.replace(
        ph.to_system(n_modes=n_modes, boundary="pinned-pinned", load=load), self_weight=False
    )
    T = float(sc.time_from_si(BIGGS["length"] / BIGGS["speed"]))
    r = bc.simulate(
        system,
        bc.ConstantSpeed(T=T),
        bc.Initial(tip=0.0, p=0.0, q=0.0, at=0.5, static=True),  # vehicle at rest on its spring
        sample_dt=T / SAMPLES,
        rtol=RTOL,
        atol=ATOL,
    )
    assert r.complete, r.stats.message
    return sc.time_to_si(r.t), -sc.length_to_si(r.deflection(0.5))


def biggs_classical(n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """The classical sprung mass (massless wheel on the deflected beam), written here in SI.

    ``M_v z'' = -k_v (z - w(s))``, ``(mu L / 2)(q_j'' + w_j^2 q_j) = F sin(j pi s / L)``,
    ``F = M_v g + k_v (z - w(s))``, z and w downward, z from the vehicle's static position on a
    rigid support; the wheel path's convective accelerations enter through ``w(s(t), t)``.
    """
    b = BIGGS
    L, V, n = b["length"], b["speed"], n_modes
    j = np.arange(1, n + 1)
    om = (j * math.pi / L) ** 2 * math.sqrt(b["modulus"] * b["inertia"] / b["mass_per_length"])
    mv, kv = b["vehicle_mass"], b["vehicle_stiffness"]

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        q, qd, z, zd = y[:n], y[n : 2 * n], y[2 * n], y[2 * n + 1]
        phi = np.sin(j * math.pi * V * t / L)
        w = phi @ q
        force = mv * b["gravity"] + kv * (z - w)
        qdd = -(om**2) * q + 2.0 / (b["mass_per_length"] * L) * force * phi
        return np.concatenate([qd, qdd, [zd, -kv / mv * (z - w)]])

    T = L / V
    t = np.linspace(0.0, T, SAMPLES + 1)
    from scipy.integrate import solve_ivp

    sol = solve_ivp(rhs, (0, T), np.zeros(2 * n + 2), method="DOP853", rtol=RTOL, atol=1e-16,
                    t_eval=t)  # fmt: skip
    assert sol.success
    return t, np.sin(j * math.pi / 2) @ sol.y[:n]


def biggs() -> dict[str, Any]:
    """Frequencies, static deflection and the maxima of the Biggs case, per number of modes."""
    b = BIGGS
    ei, mu, L = b["modulus"] * b["inertia"], b["mass_per_length"], b["length"]
    f1 = math.pi / (2 * L**2) * math.sqrt(ei / mu)
    fv = math.sqrt(b["vehicle_stiffness"] / b["vehicle_mass"]) / (2 * math.pi)
    alpha = b["speed"] / (2 * f1 * L)
    static = b["vehicle_mass"] * b["gravity"] * L**3 / (48 * ei)
    rows = []
    for n in BIGGS_MODES:
        _, v = biggs_beamcart(n)
        _, vf = biggs_beamcart(n, "force")
        _, vc = biggs_classical(n)
        rows.append(
            {
                "n": n,
                "sprung": float(np.max(v)),
                "force": float(np.max(vf)),
                "classical": float(np.max(vc)),
            }
        )
    out = {"f1": f1, "fv": fv, "alpha": alpha, "static": static}
    return {**out, "fryba_daf": fryba_daf(alpha)[0], "rows": rows}


# ------------------------------------------------------------------ crane girder (SI)
CRANE = ROOT / "examples" / "crane_girder.toml"


def crane() -> dict[str, Any]:
    """Run ``examples/crane_girder.toml`` and return its SI summary with the hand statics.

    Hand statics (Roark, Table 8.1 cases 1e and 2e): midspan deflection ``P L^3 / (48 E I) +
    5 w L^4 / (384 E I)`` and moment ``P L / 4 + w L^2 / 8`` with the payload's weight P at
    midspan and the girder's own weight w per metre.
    """
    from beamcart.io.config import load_config

    cfg = load_config(CRANE)
    r = cfg.simulate()
    assert r.complete, r.stats.message
    ph = cfg.provenance["physical"] if cfg.provenance else {}
    L, ei = ph["length"], ph["modulus"] * ph["inertia"]
    P, w = ph["mass"] * ph["gravity"], ph["area"] * ph["density"] * ph["gravity"]
    mu = ph["area"] * ph["density"]
    mot, sc = cfg.motion, cfg.scales
    assert isinstance(mot, bc.Trapezoid) and sc is not None
    cruise = 2 * (mot.s1 - mot.s0) / (mot.t3 + mot.t2 - mot.t1)  # Trapezoid's cruise speed
    summary = r.summary(cfg.outputs)
    pts = summary["si"]["points"]
    return {
        "f1_hz": math.pi / (2 * L**2) * math.sqrt(ei / mu),
        "f_rope_hz": math.sqrt(ph["k_q"] / ph["mass"]) / (2 * math.pi),
        "f_swing_hz": math.sqrt(ph["k_p"] / ph["mass"]) / (2 * math.pi),
        "cruise_speed": cruise * sc.length / sc.time,  # m/s
        "x_m": pts["x_m"],
        "deflection": pts["deflection_m"],
        "moment": pts["moment_Nm"],
        "hand_deflection_mid": P * L**3 / (48 * ei) + 5 * w * L**4 / (384 * ei),
        "hand_moment_mid": P * L / 4 + w * L**2 / 8,
        "limit_L600": L / 600,
        "separations": summary["separations"],
        "n_modes": cfg.system.n_modes,
        "length_m": L,
        "swing_max_m": summary["si"]["p_m"]["max_abs"],
    }


# ------------------------------------------------------------------ the study
def run() -> dict[str, Any]:
    """Compute every result of the page."""
    fry = []
    for a in ALPHAS:
        daf, tmax = fryba_daf(a)
        t, v = beamcart_midspan(a, 16)
        ref = fryba_midspan(a, t)
        fry.append(
            {
                "alpha": a,
                "daf": daf,
                "t_max": tmax,
                "beamcart16": float(np.max(v)),
                "history_error16": float(np.max(np.abs(v - ref))),
            }
        )
    peak = minimize_scalar(
        lambda a: -fryba_daf(a)[0], bounds=(0.4, 0.9), method="bounded", options={"xatol": 1e-8}
    )
    peak1 = minimize_scalar(
        lambda a: -fryba_daf(a, terms=1)[0],
        bounds=(0.4, 0.9),
        method="bounded",
        options={"xatol": 1e-8},
    )
    conv = []
    for a in CONVERGENCE_ALPHAS:
        daf = fryba_daf(a)[0]
        for n in MODES:
            t, v = beamcart_midspan(a, n)
            conv.append({"alpha": a, "n": n, "daf": float(np.max(v)), "exact": daf})
    cant = []
    for load in ("force", "rigid_mass"):
        for per in PERIODS:
            for n in (4, 8, 16):
                cant.append({"load": load, "periods": per, "n": n, **cantilever_tip(load, per, n)})
    return {
        "fryba": fry,
        "peak": {"alpha": float(peak.x), "daf": float(-peak.fun)},
        "peak_one_term": {"alpha": float(peak1.x), "daf": float(-peak1.fun)},
        "one_term_alpha1": 48.0 / math.pi**3,
        "convergence": conv,
        "cantilever": cant,
        "cantilever_mass": CANTILEVER_MASS,
        "period": cantilever_period(),
        "biggs": biggs(),
        "ss_mass": [
            {"m": m, "alpha": a, "daf": ss_mass_daf(m, a)} for a in MASS_ALPHAS for m in MASS_RATIOS
        ],
        "crane": crane(),
    }


# ------------------------------------------------------------------ the page's blocks
def block_fryba(r: dict[str, Any]) -> str:
    rows = [
        "| alpha | DAF, Fryba (1.22) | at t / T | beamcart, 16 modes "
        "| max abs(v - v_Fryba) / v_0 |",
        "|---|---|---|---|---|",
    ]
    for f in r["fryba"]:
        rows.append(
            f"| {f['alpha']:g} | {f['daf']:.6f} | {f['t_max']:.4f} | {f['beamcart16']:.6f} | "
            f"{f['history_error16']:.1e} |"
        )
    p = r["peak"]
    rows.append("")
    rows.append(
        f"Largest amplification over alpha: DAF = {p['daf']:.5f} at alpha = {p['alpha']:.4f} "
        f"(normalised by the static midspan deflection P L^3 / (48 E I), maximum over the "
        f"passage 0 <= t <= L / c). One-term result at alpha = 1: 48 / pi^3 = "
        f"{r['one_term_alpha1']:.6f}. The first term of the series alone peaks at DAF = "
        f"{r['peak_one_term']['daf']:.5f} (alpha = {r['peak_one_term']['alpha']:.4f}): the "
        "one-term approximation overstates the largest amplification by "
        f"{r['peak_one_term']['daf'] - p['daf']:.4f}."
    )
    return "\n".join(rows)


def block_convergence(r: dict[str, Any]) -> str:
    rows = ["| alpha | modes | DAF, beamcart | minus Fryba |", "|---|---|---|---|"]
    floor = 10 * RTOL  # a DAF of order 1 is integrated to about rtol: below, a difference is noise
    for c in r["convergence"]:
        d = c["daf"] - c["exact"]
        err = f"{d:+.1e}" if abs(d) >= floor else f"< {floor:.0e} (solver tolerance)"
        rows.append(f"| {c['alpha']:g} | {c['n']} | {c['daf']:.6f} | {err} |")
    return "\n".join(rows)


def block_cantilever(r: dict[str, Any]) -> str:
    rows = [
        "| load | T / T_1 | modes | max v(1) / (P L^3 / 3 E I) | at t / T |",
        "|---|---|---|---|---|",
    ]
    for c in r["cantilever"]:
        name = "force" if c["load"] == "force" else f"mass m = {r['cantilever_mass']:g}"
        rows.append(
            f"| {name} | {c['periods']:g} | {c['n']} | {c['ratio']:.5f} | {c['t_over_T']:.4f} |"
        )
    rows.append("")
    rows.append(f"T_1 = 2 pi / k_1^2 = {r['period']:.6f} (first period of the bare cantilever).")
    return "\n".join(rows)


def block_biggs(r: dict[str, Any]) -> str:
    g = r["biggs"]
    st = g["static"]
    rows = [
        f"Bridge f_1 = {g['f1']:.4f} Hz, vehicle f_v = {g['fv']:.4f} Hz, alpha = v / (2 f_1 L) "
        f"= {g['alpha']:.4f}, static midspan deflection under the vehicle's weight M_v g L^3 / "
        f"(48 E I) = {st * 1e3:.4f} mm.",
        "",
        "| modes | sprung mass, beamcart [mm] | DAF | classical sprung mass [mm] | DAF "
        "| moving force, beamcart [mm] | DAF |",
        "|---|---|---|---|---|---|---|",
    ]
    for x in g["rows"]:
        rows.append(
            f"| {x['n']} | {x['sprung'] * 1e3:.4f} | {x['sprung'] / st:.4f} | "
            f"{x['classical'] * 1e3:.4f} | {x['classical'] / st:.4f} | {x['force'] * 1e3:.4f} | "
            f"{x['force'] / st:.4f} |"
        )
    last = g["rows"][-1]
    rows.append("")
    rows.append(
        f"Moving-force DAF at this alpha from Fryba's series: {g['fryba_daf']:.4f}. With "
        f"{last['n']} modes beamcart's sprung mass is "
        f"{100 * (last['sprung'] / last['classical'] - 1):+.2f} % off the classical one."
    )
    rows.append("")
    rows.append(
        f"Published reproduction (vfife, verification case 38; its own 20-mode model of the "
        f"classical sprung mass): peak midspan deflection {BIGGS_VFIFE_PEAK * 1e3:.5f} mm. The "
        f"classical column with {last['n']} modes is "
        f"{100 * (last['classical'] / BIGGS_VFIFE_PEAK - 1):+.3f} % off it, beamcart's sprung "
        f"mass {100 * (last['sprung'] / BIGGS_VFIFE_PEAK - 1):+.2f} %."
    )
    return "\n".join(rows)


def block_ss_mass(r: dict[str, Any]) -> str:
    rows = ["| alpha | " + " | ".join(f"m = {m:g}" for m in MASS_RATIOS) + " |"]
    rows.append("|---|" + "---|" * len(MASS_RATIOS))
    for a in MASS_ALPHAS:
        vals = [x["daf"] for x in r["ss_mass"] if x["alpha"] == a]
        rows.append(f"| {a:g} | " + " | ".join(f"{v:.5f}" for v in vals) + " |")
    return "\n".join(rows)


def block_crane(r: dict[str, Any]) -> str:
    c = r["crane"]
    d, m = c["deflection"], c["moment"]
    rows = [
        f"Girder f_1 = {c['f1_hz']:.3f} Hz; payload on the ropes {c['f_rope_hz']:.3f} Hz, "
        f"swing along the girder {c['f_swing_hz']:.4f} Hz; cruise {c['cruise_speed']:.2f} m/s, "
        f"alpha = v / (2 f_1 L) = {c['cruise_speed'] / (2 * c['f1_hz'] * c['length_m']):.5f} "
        f"({c['n_modes']} modes).",
        "",
        "| x [m] | max deflection [mm] | static reference [mm] | DAF | max moment [kN m] |",
        "|---|---|---|---|---|",
    ]
    for i, x in enumerate(c["x_m"]):
        rows.append(
            f"| {x:g} | {d['max_abs'][i] * 1e3:.4f} | {d['static_max_abs'][i] * 1e3:.4f} | "
            f"{d['daf'][i]:.6f} | {m['max_abs'][i] / 1e3:.2f} |"
        )
    rows.append("")
    rows.append(
        f"By hand at midspan (payload there, girder's own weight): deflection "
        f"{c['hand_deflection_mid'] * 1e3:.4f} mm (beamcart's static reference is "
        f"{100 * (d['static_max_abs'][0] / c['hand_deflection_mid'] - 1):+.3f} % off), moment "
        f"{c['hand_moment_mid'] / 1e3:.2f} kN m (the {c['n_modes']}-mode moment is "
        f"{100 * (m['max_abs'][0] / c['hand_moment_mid'] - 1):+.1f} % off: the modal series of "
        "the moment under a point load converges as 1/n). For scale: EN 1993-6 (Table 7.2) "
        "limits the vertical deflection of crane runway beams to L/600 = "
        f"{c['limit_L600'] * 1e3:.1f} mm. Largest payload swing along the girder "
        f"{c['swing_max_m'] * 1e3:.1f} mm. Lift-off intervals: {len(c['separations'])}."
    )
    return "\n".join(rows)


BLOCKS = {
    "bench_fryba": block_fryba,
    "bench_fryba_modes": block_convergence,
    "bench_cantilever": block_cantilever,
    "bench_biggs": block_biggs,
    "bench_ss_mass": block_ss_mass,
    "bench_crane": block_crane,
}


def doc_block(name: str) -> str:
    """The body of block ``name`` of the page."""
    return docblocks.read_block(DOC, name)


def load() -> dict[str, Any]:
    """The stored results."""
    return json.loads(DATA.read_text(encoding="utf-8"))


def main(argv: list[str] | None = None) -> int:
    """Command line: --run, --write, --check."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--run", action="store_true", help="recompute docs/data/benchmarks.json")
    ap.add_argument("--write", action="store_true", help="rewrite the blocks of the page")
    ap.add_argument("--check", action="store_true", help="compare the page with the JSON")
    ap.add_argument(
        "--run-crane", action="store_true", help="recompute only the crane girder's entry"
    )
    args = ap.parse_args(argv)
    if args.run_crane and not args.run:
        DATA.write_text(json.dumps({**load(), "crane": crane()}) + "\n", encoding="utf-8")
    if args.run:
        DATA.parent.mkdir(parents=True, exist_ok=True)
        DATA.write_text(json.dumps(run()) + "\n", encoding="utf-8")
    r = load()
    status = 0
    for name, make in BLOCKS.items():
        body = make(r)
        if args.write:
            docblocks.write_block(DOC, name, body)
        elif args.check:
            if doc_block(name) != body:
                print(f"block {name} differs from the JSON", file=sys.stderr)
                status = 1
        else:
            print(f"<!-- {name} -->\n{body}\n")
    return status


if __name__ == "__main__":
    sys.exit(main())
