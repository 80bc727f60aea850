"""The slow flow against the full model (issue #13): every number of docs/slowflow.md.

Two kinds of block. *Fast* ones (the generated modulation equations, the frozen-state 2:1
coefficients, the fixed points) are computed afresh by ``--write`` and by
``tests/test_slowflow_doc.py``. *Long* ones (full simulations of up to 6000 time units, the
design's fast stage against the full-model optimum, timings) run once (``--run``, ~10 min on 2
cores) into ``docs/data/slowflow.json`` and are rendered from it; a slow test re-simulates a few
points.

    .venv/bin/python examples/slowflow_study.py --run --write   # recompute, rewrite the blocks
    .venv/bin/python examples/slowflow_study.py --run --only scaling,timing --write
    .venv/bin/python examples/slowflow_study.py --write         # re-render
    .venv/bin/python examples/slowflow_study.py --check         # compare the page and the JSON
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import beamcart as bc
from beamcart.analysis import slowflow as sf
from beamcart.analysis.design import evaluate, minimize
from beamcart.analysis.metrics import envelope
from beamcart.control.tuning import tune
from beamcart.io.config import load_config

sys.path.insert(0, str(Path(__file__).resolve().parent))
import docblocks  # the scripts next to this one

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "slowflow.md"
DATA = ROOT / "docs" / "data" / "slowflow.json"
FIG = ROOT / "docs" / "img"
REST_S = 0.9
REST_TIPS = (1e-3, 1e-2, 0.1)
MOVING_TIPS = (1e-3, 1e-2, 0.1)
SAMPLE_DT = 0.05


# ------------------------------------------------------------------------------- cases
def rest_case() -> dict[str, Any]:
    """Cart at rest at s = 0.9, m = 1, springs at the one-mode tuning at rest, no damping."""
    s0 = bc.System(m=1.0, n_modes=4)
    tu = tune(s0, REST_S)
    return {
        "system": dataclasses.replace(s0, omega_p=tu.omega_p, omega_q=tu.omega_q),
        "motion": bc.Stationary(s=REST_S),
    }


def rest_t_end(tip: float) -> float:
    """Long enough for the first peak of the p envelope (half the exchange period), <= 6000."""
    c = rest_case()
    tr = sf.triad_at_rest(c["system"], REST_S)
    r = sf.solve(c["system"], c["motion"], bc.Initial(tip=tip, p=0.0, q=0.0), t_end=10.0)
    period = tr.exchange_period(r.A[0, 2], r.A[0, 0])
    return float(min(6000.0, 0.75 * period))


def moving_case(name: str) -> dict[str, Any]:
    """Set 1 or Set 2 of Table 4.1 (examples/set1.toml, set2.toml)."""
    cfg = load_config(ROOT / "examples" / f"{name}.toml")
    return {
        "system": cfg.plant_system,
        "motion": cfg.motion,
        "controller": cfg.bound_controller,
        "initial": cfg.initial,
        "solver": dataclasses.replace(cfg.solver, t_end=cfg.t_end, sample_dt=SAMPLE_DT),
        "t_end": float(cfg.t_end),
    }


def half_time(t: np.ndarray, env: np.ndarray) -> float | None:
    """First time the envelope falls to half its initial value (the beam's exchange time)."""
    below = np.flatnonzero(env <= 0.5 * env[0])
    return float(t[below[0]]) if below.size else None


def compare(full: Any, slow: sf.SlowFlowResult) -> dict[str, Any]:
    """Envelope errors (max |difference| / max envelope) and the exchange time of the tip."""
    out: dict[str, Any] = {}
    ts = slow.sample_t
    for name in sf.SIGNALS:
        ef = envelope(full.t, getattr(full, name))
        es = np.interp(full.t, ts, slow.envelope(name))
        out[f"err_{name}"] = float(np.max(np.abs(ef - es)) / np.max(ef))
        out[f"peak_{name}_full"] = float(np.max(ef))
        out[f"peak_{name}_slow"] = float(np.max(es))
        out[f"t_peak_{name}_full"] = float(full.t[np.argmax(ef)])
        out[f"t_peak_{name}_slow"] = float(full.t[np.argmax(es)])
    ef, es = envelope(full.t, full.tip), slow.envelope("tip")
    out["t_half_full"] = half_time(full.t, ef)
    out["t_half_slow"] = half_time(ts, es)
    return out


def run_rest(tip: float) -> dict[str, Any]:
    c = rest_case()
    ini = bc.Initial(tip=tip, p=0.0, q=0.0)
    t_end = rest_t_end(tip)
    t0 = time.perf_counter()
    slow = sf.solve(c["system"], c["motion"], ini, t_end=t_end, sample_dt=SAMPLE_DT)
    t_slow = time.perf_counter() - t0
    t0 = time.perf_counter()
    full = bc.simulate(
        c["system"], c["motion"], ini, t_end, sample_dt=SAMPLE_DT, rtol=1e-9, atol=1e-9 * tip
    )
    t_full = time.perf_counter() - t0
    tr = sf.triad_at_rest(c["system"], REST_S)
    rec = {
        "tip": tip,
        "t_end": t_end,
        "wall_slow": t_slow,
        "wall_full": t_full,
        "period": tr.exchange_period(slow.A[0, 2], slow.A[0, 0]),
        **compare(full, slow),
    }
    return rec


def run_moving(name: str, tip: float) -> dict[str, Any]:
    c = moving_case(name)
    ini = dataclasses.replace(c["initial"], tip=tip)
    t0 = time.perf_counter()
    slow = sf.solve(c["system"], c["motion"], ini, c["controller"], c["t_end"], sample_dt=SAMPLE_DT)
    t_slow = time.perf_counter() - t0
    t0 = time.perf_counter()
    full = bc.simulate(c["system"], c["motion"], ini, None, c["controller"], solver=c["solver"])
    t_full = time.perf_counter() - t0
    return {
        "set": name,
        "tip": tip,
        "wall_slow": t_slow,
        "wall_full": t_full,
        **compare(full, slow),
    }


def run_design() -> dict[str, Any]:
    """Set 2 (tip 0.1): the slow flow's optimum of beam_energy, then the full model's from it."""
    c = moving_case("set2")
    bounds = {"kdp": (0.0, 3.0), "kdq": (0.0, 3.0)}
    fast = sf.fast_objective(c["system"], c["motion"], c["initial"], c["controller"], c["t_end"])
    t0 = time.perf_counter()
    m_sf = minimize(fast, bounds, grid=41, local="cobyqa")
    wall_sf = time.perf_counter() - t0

    def full_j(x: dict[str, float]) -> float:
        ctl = dataclasses.replace(c["controller"], **x)
        res = bc.simulate(c["system"], c["motion"], c["initial"], None, ctl, solver=c["solver"])
        return float(evaluate(res)["beam_energy"])

    # second stage: the full model, a 3 x 3 grid in a box of +-0.15 around the slow optimum,
    # then COBYQA (what the design issue's optimiser does, on a box the slow flow found)
    box = {k: (max(0.0, v - 0.15), min(3.0, v + 0.15)) for k, v in m_sf.x.items()}
    t0 = time.perf_counter()
    m_full = minimize(full_j, box, grid=3, local="cobyqa")
    wall_full = time.perf_counter() - t0
    # the full-model optimum from scratch (design.optimize_gains' settings: 9 x 9, COBYQA)
    t0 = time.perf_counter()
    m_ref = minimize(full_j, bounds, grid=9, local="cobyqa")
    wall_ref = time.perf_counter() - t0
    return {
        "slow": {
            "x": m_sf.x,
            "fun": m_sf.fun,
            "nfev": m_sf.nfev,
            "wall": wall_sf,
            "full_at_x": full_j(m_sf.x),
        },
        "two_stage": {"x": m_full.x, "fun": m_full.fun, "nfev": m_full.nfev, "wall": wall_full},
        "full": {"x": m_ref.x, "fun": m_ref.fun, "nfev": m_ref.nfev, "wall": wall_ref},
    }


def run_timing(repeat: int = 41) -> dict[str, Any]:
    """Wall time of one traverse, slow flow against full model: ``benchmarks/bench_slowflow.py``.

    Its ``measure`` (the definition of what is timed is in its docstring): Set 1 and Set 2 as
    configured, same inputs, same process, both warm, best of ``repeat`` consecutive calls.
    """
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "bench_slowflow", ROOT / "benchmarks" / "bench_slowflow.py"
    )
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    import os

    out: dict[str, Any] = {"repeat": repeat, "load_start": os.getloadavg()[0]}
    for name in ("set1", "set2"):
        b = bench.measure(name, repeat)
        steps = {i: bench.breakdown(name, repeat, i) for i in ("lawson", "rk4")}
        out[name] = {
            "steps": steps,
            "slow": b["slow"],
            "slow_cold": b["slow_cold_schedule"],
            "slow_env": b["slow_env"],
            "full": b["full"],
            "ratio": b["full"] / b["slow"],
            "ratio_cold": b["full"] / b["slow_cold_schedule"],
            "ratio_env": b["full"] / b["slow_env"],
        }
    out["load_end"] = os.getloadavg()[0]
    return out


# settings that remove the slow flow's numerical error (coefficient grid; a fixed step, the same at
# every amplitude, so that its error cancels from the amplitude-dependent part), and the
# corrected variant (first order in the damping: damped rates, wider band)
TIGHT = {"coef_dt": 0.5, "step": 0.05}
CORRECTED = {**TIGHT, "damped_rates": True, "band": 0.5}
SCALING_TIPS = (1e-5, 1e-3, 3e-3, 1e-2)


def _env_diff(full: Any, slow: sf.SlowFlowResult) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per signal: the full model's envelope and (slow - full) envelope, on the full model's t."""
    out = {}
    for name in sf.SIGNALS:
        ef = envelope(full.t, getattr(full, name))
        es = np.interp(full.t, slow.sample_t, slow.envelope(name))
        out[name] = (ef, es - ef)
    return out


def run_scaling() -> dict[str, Any]:
    """Separate the slow flow's numerical error, its linear (a -> 0) error and the part that
    grows with the amplitude, Set 1 and Set 2 (the full model at rtol 1e-10).

    The beam starts with tip a, p = q = 0, so that the linear response of tip and q is
    proportional to a and p's is the response to the cart's acceleration alone (independent of
    a). ``err``: max |envelope difference| / max envelope (as the moving block). ``amp``: the
    amplitude-dependent part, with D the envelope difference (slow - full), E the full envelope
    and ``a0 = 1e-5`` the linear limit: for tip and q ``max_t |D(a)/a - D(a0)/a0| / max_t E(a)/a``;
    for p ``max_t |D(a) - D(a0)| / max_t |E(a) - E(a0)|`` (the error of the part of p the
    resonance drives, relative to that part). First order predicts ``amp ~ a``.
    """
    variants = {"default": {}, "tight": TIGHT, "corrected": CORRECTED}
    out: dict[str, Any] = {"tips": list(SCALING_TIPS), "variants": variants, "cases": [], "kd": []}
    for name in ("set1", "set2"):
        c = moving_case(name)
        diffs: dict[str, dict[float, Any]] = {v: {} for v in variants}
        for tip in SCALING_TIPS:
            print(f"scaling {name} {tip:g}", file=sys.stderr)
            ini = dataclasses.replace(c["initial"], tip=tip, p=0.0, q=0.0)
            solver = dataclasses.replace(c["solver"], rtol=1e-10, atol=1e-10 * tip)
            full = bc.simulate(c["system"], c["motion"], ini, None, c["controller"], solver=solver)
            for v, kw in variants.items():
                slow = sf.solve(c["system"], c["motion"], ini, c["controller"], c["t_end"], **kw)
                diffs[v][tip] = _env_diff(full, slow)
        a0 = SCALING_TIPS[0]
        # the full model's own error at the linear limit (rtol 1e-10 against 1e-12): the floor
        # below which an amplitude-dependent part of tip or q is not a measurement
        ini = dataclasses.replace(c["initial"], tip=a0, p=0.0, q=0.0)
        ref = dataclasses.replace(c["solver"], rtol=1e-12, atol=1e-12 * a0)
        exact = bc.simulate(c["system"], c["motion"], ini, None, c["controller"], solver=ref)
        out.setdefault("noise", {})[name] = {}
        for sig in ("tip", "q"):
            e12 = envelope(exact.t, getattr(exact, sig))
            e10 = diffs["default"][a0][sig][0]
            out["noise"][name][sig] = float(np.max(np.abs(e10 - e12)) / np.max(e12))
        for v in variants:
            for tip in SCALING_TIPS:
                rec: dict[str, Any] = {"set": name, "variant": v, "tip": tip}
                for sig in sf.SIGNALS:
                    ef, d = diffs[v][tip][sig]
                    ef0, d0 = diffs[v][a0][sig]
                    rec[f"err_{sig}"] = float(np.max(np.abs(d)) / np.max(ef))
                    if sig == "p":
                        amp = np.max(np.abs(d - d0)) / np.max(np.abs(ef - ef0))
                    else:
                        amp = np.max(np.abs(d / tip - d0 / a0)) / np.max(ef / tip)
                    rec[f"amp_{sig}"] = float(amp)
                out["cases"].append(rec)
    # the step's share: envelope change from the default accuracy (0.6) to 0.3 and 0.1, tip 1e-3
    out["step"] = {}
    for name in ("set1", "set2"):
        c = moving_case(name)
        ini = dataclasses.replace(c["initial"], tip=1e-3, p=0.0, q=0.0)
        args = (c["system"], c["motion"], ini, c["controller"], c["t_end"])
        ref = sf.solve(*args)
        ch = {}
        for acc in (0.3, 0.1):
            r = sf.solve(*args, accuracy=acc)
            ch[f"{acc:g}"] = max(
                float(np.max(np.abs(ref.envelope(g) - r.envelope(g))) / np.max(r.envelope(g)))
                for g in sf.SIGNALS
            )
        out["step"][name] = ch
    # Set 2's damping, one gain at a time (tip 1e-3, tight numerics): which term costs what
    c = moving_case("set2")
    ini = dataclasses.replace(c["initial"], tip=1e-3)
    solver = dataclasses.replace(c["solver"], rtol=1e-10, atol=1e-13)
    for kdp, kdq in ((0.3, 0.0), (0.0, 0.3), (0.3, 0.3)):
        print(f"scaling kd {kdp:g} {kdq:g}", file=sys.stderr)
        ctl = dataclasses.replace(c["controller"], kdp=kdp, kdq=kdq)
        full = bc.simulate(c["system"], c["motion"], ini, None, ctl, solver=solver)
        for v in ("tight", "corrected"):
            slow = sf.solve(c["system"], c["motion"], ini, ctl, c["t_end"], **variants[v])
            rec = {"kdp": kdp, "kdq": kdq, "variant": v}
            for sig, (ef, d) in _env_diff(full, slow).items():
                rec[f"err_{sig}"] = float(np.max(np.abs(d)) / np.max(ef))
                rec[f"t_{sig}"] = float(full.t[np.argmax(np.abs(d))])
            out["kd"].append(rec)
    return out


PARTS = ("rest", "moving", "design", "timing", "scaling")


def run(only: tuple[str, ...] = PARTS) -> dict[str, Any]:
    """Compute the parts in ``only``; the others are kept from the stored file."""
    out: dict[str, Any] = load() if DATA.exists() else {}
    if "rest" in only:
        out["rest"] = []
        for tip in REST_TIPS:
            print(f"rest, tip {tip:g}", file=sys.stderr)
            out["rest"].append(run_rest(tip))
    if "moving" in only:
        c = moving_case("set1")  # compile first: the wall times are of warm runs
        sf.solve(c["system"], c["motion"], c["initial"], c["controller"], c["t_end"])
        out["moving"] = []
        for name in ("set1", "set2"):
            for tip in MOVING_TIPS:
                print(f"{name}, tip {tip:g}", file=sys.stderr)
                out["moving"].append(run_moving(name, tip))
    if "design" in only:
        print("design", file=sys.stderr)
        out["design"] = run_design()
    if "timing" in only:
        out["timing"] = run_timing()
    if "scaling" in only:
        out["scaling"] = run_scaling()
    return out


# ------------------------------------------------------------------- rendering blocks
def _g(x: float | None, d: int = 3) -> str:
    return "-" if x is None else f"{x:.{d}g}"


def _pct(x: float) -> str:
    return f"{100 * x:.2g} %"


def block_equations() -> str:
    """The generated modulation equations of Nayfeh & Mook's two-mode 2:1 problem (fresh)."""
    import sympy as sp

    u1, u2, v1, v2 = sp.symbols("u1 u2 v1 v2")
    w1, w2, mu1, mu2, d1, d2, sig = sp.symbols(
        "omega1 omega2 mu1 mu2 delta1 delta2 sigma", positive=True
    )
    m = sf.derive(
        [-2 * mu1 * v1 - d1 * u1 * u2, -2 * mu2 * v2 - d2 * u1**2],
        [u1, u2],
        [v1, v2],
        omega=[w1, w2],
        resonances=[(-2, 1)],
    )
    da, dp, _a, _g = m.polar([(-2, 1)], [sig])
    lines = ["```"]
    for k, e in enumerate(m.complex()):
        lines.append(f"dA{k + 1}/dT1 = {sp.sstr(e)}")
    for k in range(2):
        lines.append(f"d a{k + 1}/dT1 = {sp.sstr(da[k])}")
        lines.append(f"a{k + 1} d beta{k + 1}/dT1 = {sp.sstr(dp[k])}")
    lines.append("gamma1 = beta2 - 2 beta1 + sigma T1")
    lines.append("```")
    return "\n".join(lines)


def block_triad() -> str:
    """Frozen-state 2:1 coefficients of beamcart at s = 0.9 (fresh), both formulations."""
    c = rest_case()
    rows = [
        "| formulation | Omega_3 | Omega_1 | sigma = Omega_1 - 2 Omega_3 | g_L | g_H | "
        "c_L / c_H | Manley-Rowe 2 Omega_1 / Omega_3 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for form in ("lagrangian", "thesis"):
        tr = sf.triad_at_rest(dataclasses.replace(c["system"], formulation=form), REST_S)
        cl, ch = tr.c
        rows.append(
            f"| {form} | {tr.omega_low:.5f} | {tr.omega_high:.5f} | {tr.sigma:.3e} | "
            f"{tr.g_low.imag:.5f} i | {tr.g_high.imag:.5f} i | {cl / ch:.4f} | "
            f"{2 * tr.omega_high / tr.omega_low:.4f} |"
        )
    tr = sf.triad_at_rest(c["system"], REST_S, kdp=0.3, kdq=0.3)
    rows.append("")
    rows.append(
        f"With K_dp = K_dq = 0.3 (Set 2's gains): mu_H = K_dp / 2 = {tr.mu_high:.4f}, "
        f"mu_L = {tr.mu_low:.4f} (K_dq / 2 times the q share of the lower mode), and the "
        f"algebraic rate kappa = c_L c_H mu_H / (mu_H^2 + sigma^2) = {tr.algebraic_rate():.3e}."
    )
    return "\n".join(rows)


def block_fixed() -> str:
    """Steady states of the undamped slow flow at rest, and the parametric threshold (fresh)."""
    c = rest_case()
    tr = sf.triad_at_rest(c["system"], REST_S)
    thr = tr.parametric_threshold()
    rows = [
        f"Parametric threshold of the p-only state: |A_H| > sqrt(mu_L^2 + sigma^2/4) / |g_L| = "
        f"{thr:.3e} (p amplitude 2 |A_H| / sqrt(m) = {2 * thr:.3e}).",
        "",
        "| p-mode amplitude 2 abs(A_H) | state | abs(A_L) | abs(A_H) | max Re(eigenvalue) "
        "| stable |",
        "|---|---|---|---|---|---|",
    ]
    for ap in (0.5 * thr, 2.0 * thr):
        n_inv = (ap) ** 2 / tr.c[1]
        for f in tr.fixed_points(n_inv):
            # the growth of a stable state is a rounding residue of the finite-difference
            # Jacobian (the undamped slow flow conserves energy: stable states are centres)
            floor = 1e-6 * max(abs(tr.c[0]), abs(tr.c[1])) * max(f["a_low"], f["a_high"])
            g = f["max_growth"]
            rows.append(
                f"| {2 * ap:.3e} | {f['kind']} | {f['a_low']:.3e} | {f['a_high']:.3e} | "
                f"{'0 (rounding)' if abs(g) <= floor else f'{g:.2e}'} | "
                f"{'yes' if f['stable'] else 'no'} |"
            )
    rows += [
        "",
        "Real parts below 1e-6 of the coupling rate are shown as 0: they are the rounding of the "
        "finite-difference Jacobian (1e-12 .. 1e-20 here, varying by platform), not a growth.",
    ]
    return "\n".join(rows)


def block_rest(r: dict[str, Any]) -> str:
    rows = [
        "| initial tip | run length | exchange period (slow flow) | p envelope peak: full | "
        "slow flow | error | time of the peak: full | slow flow |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for x in r["rest"]:
        err = abs(x["peak_p_slow"] - x["peak_p_full"]) / x["peak_p_full"]
        rows.append(
            f"| {x['tip']:g} | {x['t_end']:.0f} | {x['period']:.0f} | {x['peak_p_full']:.4e} | "
            f"{x['peak_p_slow']:.4e} | {_pct(err)} | {x['t_peak_p_full']:.0f} | "
            f"{x['t_peak_p_slow']:.0f} |"
        )
    return "\n".join(rows)


def block_moving(r: dict[str, Any]) -> str:
    rows = [
        "| set | initial tip | envelope error tip | p | q | tip half-time: full | slow flow |"
        " wall: full (s) | slow flow (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for x in r["moving"]:
        rows.append(
            f"| {x['set']} | {x['tip']:g} | {_pct(x['err_tip'])} | {_pct(x['err_p'])} | "
            f"{_pct(x['err_q'])} | {_g(x['t_half_full'], 4)} | {_g(x['t_half_slow'], 4)} | "
            f"{x['wall_full']:.2f} | {x['wall_slow']:.3f} |"
        )
    return "\n".join(rows)


def block_design(r: dict[str, Any]) -> str:
    d = r["design"]
    rows = [
        "| stage | K_dp | K_dq | beam energy integral | runs | wall (s) |",
        "|---|---|---|---|---|---|",
    ]
    rows.append(
        f"| slow flow, 41 x 41 grid + COBYQA (slow-flow value) | {d['slow']['x']['kdp']:.4f} | "
        f"{d['slow']['x']['kdq']:.4f} | {d['slow']['fun']:.4f} | {d['slow']['nfev']} | "
        f"{d['slow']['wall']:.1f} |"
    )
    rows.append(
        f"| full model at the slow-flow optimum | {d['slow']['x']['kdp']:.4f} | "
        f"{d['slow']['x']['kdq']:.4f} | {d['slow']['full_at_x']:.4f} | 1 | - |"
    )
    rows.append(
        f"| full model, 3 x 3 + COBYQA in +-0.15 around it | {d['two_stage']['x']['kdp']:.4f} | "
        f"{d['two_stage']['x']['kdq']:.4f} | {d['two_stage']['fun']:.4f} | "
        f"{d['two_stage']['nfev']} | {d['two_stage']['wall']:.1f} |"
    )
    rows.append(
        f"| full model alone, 9 x 9 + COBYQA | {d['full']['x']['kdp']:.4f} | "
        f"{d['full']['x']['kdq']:.4f} | {d['full']['fun']:.4f} | {d['full']['nfev']} | "
        f"{d['full']['wall']:.1f} |"
    )
    return "\n".join(rows)


def block_steps(r: dict[str, Any]) -> str:
    """What bounds the default step, and what the compiled kernel takes of a warm call."""
    t = r["timing"]
    rows = [
        "| set | integrator | step | phase rate | linear rate | coupling rate | steps | "
        "kernel (ms) | full model's steps |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in ("set1", "set2"):
        for integ, d in t[name]["steps"].items():
            rows.append(
                f"| {name} | {integ} | {d['step']:.3f} | {d['phase_rate']:.3f} | "
                f"{d['linear_rate']:.3f} | {d['coupling_rate']:.3f} | {d['steps']:.0f} | "
                f"{1e3 * d['kernel_s']:.2f} | {d['full_steps']:.0f} |"
            )
    return "\n".join(rows)


def block_timing(r: dict[str, Any]) -> str:
    t = r["timing"]
    rows = [
        "| set | full model (s) | slow flow (ms) | ratio | schedule rebuilt (ms) | ratio | "
        "slow flow + 3 envelopes (ms) | ratio |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in ("set1", "set2"):
        x = t[name]
        rows.append(
            f"| {name} | {x['full']:.3f} | {1e3 * x['slow']:.2f} | {x['ratio']:.0f} x | "
            f"{1e3 * x['slow_cold']:.2f} | {x['ratio_cold']:.0f} x | "
            f"{1e3 * x['slow_env']:.2f} | {x['ratio_env']:.0f} x |"
        )
    rows.append("")
    load = ""
    if "load_start" in t:
        load = (
            f" Load average (1 min) {t['load_start']:.1f} at the start and {t['load_end']:.1f} "
            "at the end on the 2 cores (other sessions' jobs)."
        )
    rows.append(f"Best of {t['repeat']} consecutive calls each, warm, one process.{load}")
    return "\n".join(rows)


#: where the growth of the amplitude-dependent part is measured (its exponent): Set 2's part at
#: 1e-3 is within the full model's own error (``scaling.noise``)
SLOPE_TIPS = (3e-3, 1e-2)
#: an amplitude-dependent part within this factor of the full model's own error is flagged
NOISE_FACTOR = 3.0


def _slope(r: dict[str, Any], name: str, variant: str, sig: str) -> float:
    """Exponent of the amplitude-dependent part between :data:`SLOPE_TIPS`."""
    by = {
        x["tip"]: x for x in r["scaling"]["cases"] if x["set"] == name and x["variant"] == variant
    }
    lo, hi = SLOPE_TIPS
    return float(np.log(by[hi][f"amp_{sig}"] / by[lo][f"amp_{sig}"]) / np.log(hi / lo))


def _at_noise(r: dict[str, Any], x: dict[str, Any], sig: str) -> bool:
    """Whether the amplitude-dependent part of ``sig`` in case ``x`` is within the noise."""
    floor = r["scaling"]["noise"][x["set"]].get(sig)
    return floor is not None and x[f"amp_{sig}"] < NOISE_FACTOR * floor


def block_scaling(r: dict[str, Any]) -> str:
    sc = r["scaling"]
    rows = [
        "| set | slow flow settings | initial tip | envelope error tip | p | q | "
        "amplitude-dependent part tip | p | q |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    label = {
        "default": "default",
        "tight": "tight numerics",
        "corrected": "tight, damped rates, band 0.5",
    }
    for x in sc["cases"]:
        if x["tip"] == sc["tips"][0]:
            amp = "(linear limit)"
            amps = f"{amp} | - | - |"
        else:
            amps = (
                " | ".join(
                    f"{x[f'amp_{g}']:.1e}" + (" *" if _at_noise(r, x, g) else "")
                    for g in sf.SIGNALS
                )
                + " |"
            )
        rows.append(
            f"| {x['set']} | {label[x['variant']]} | {x['tip']:g} | "
            + " | ".join(_pct(x[f"err_{g}"]) for g in sf.SIGNALS)
            + f" | {amps}"
        )
    noise = sc["noise"]
    rows.append("")
    rows.append(
        f"\\* within {NOISE_FACTOR:g} x the full model's own error at the linear limit (rtol 1e-10 "
        "against 1e-12; "
        + "; ".join(
            f"{name} tip {noise[name]['tip']:.1e}, q {noise[name]['q']:.1e}"
            for name in ("set1", "set2")
        )
        + "): not a measurement."
    )
    rows.append("")
    lo, hi = SLOPE_TIPS
    rows.append(
        f"Growth of the amplitude-dependent part from tip {lo:g} to {hi:g} (its exponent, "
        "log(ratio) / log(tip ratio); first order bounds the part by O(a), an exponent of at "
        "least 1), tight numerics: "
        + "; ".join(
            f"{name} " + ", ".join(f"{g} {_slope(r, name, 'tight', g):.2f}" for g in sf.SIGNALS)
            for name in ("set1", "set2")
        )
        + "."
    )
    rows.append("")
    rows.append(
        "Step: the largest envelope change from the default accuracy 0.6 to 0.3 and 0.1 (tip 1e-3, "
        "default coefficient grid): "
        + "; ".join(
            f"{name} {sc['step'][name]['0.3']:.1e} and {sc['step'][name]['0.1']:.1e}"
            for name in ("set1", "set2")
        )
        + "."
    )
    rows.append("")
    rows.append(
        "| Set 2, tip 1e-3, tight numerics: K_dp | K_dq | slow flow | envelope error tip | p | q "
        "| where (t): tip | p | q |"
    )
    rows.append("|---|---|---|---|---|---|---|---|---|")
    kind = {"tight": "strict first order", "corrected": "damped rates, band 0.5"}
    for x in sc["kd"]:
        rows.append(
            f"| {x['kdp']:g} | {x['kdq']:g} | {kind[x['variant']]} | "
            + " | ".join(_pct(x[f"err_{g}"]) for g in sf.SIGNALS)
            + " | "
            + " | ".join(f"{x[f't_{g}']:.0f}" for g in sf.SIGNALS)
            + " |"
        )
    return "\n".join(rows)


FAST_BLOCKS = {"sf_equations": block_equations, "sf_triad": block_triad, "sf_fixed": block_fixed}
BLOCKS = {
    "sf_rest": block_rest,
    "sf_moving": block_moving,
    "sf_design": block_design,
    "sf_timing": block_timing,
    "sf_steps": block_steps,
    "sf_scaling": block_scaling,
}


def doc_block(name: str) -> str:
    """The body of block ``name`` of the page."""
    return docblocks.read_block(DOC, name)


def load() -> dict[str, Any]:
    return json.loads(DATA.read_text(encoding="utf-8"))


def figures(r: dict[str, Any]) -> None:
    """The overlay figures: Set 1 at tip 1e-3 and 0.1, the cart at rest at 1e-2."""
    FIG.mkdir(parents=True, exist_ok=True)
    for name, tip in (("set1", 1e-3), ("set1", 0.1), ("set2", 1e-2)):
        c = moving_case(name)
        ini = dataclasses.replace(c["initial"], tip=tip)
        slow = sf.solve(c["system"], c["motion"], ini, c["controller"], c["t_end"])
        full = bc.simulate(c["system"], c["motion"], ini, None, c["controller"], solver=c["solver"])
        fig = slow.plot(full)
        fig.suptitle(f"{name}, initial tip {tip:g}: slow flow (red) and full model")
        fig.savefig(FIG / f"slowflow_{name}_{tip:g}.png", dpi=80)
    c = rest_case()
    tip = 1e-2
    ini = bc.Initial(tip=tip, p=0.0, q=0.0)
    t_end = rest_t_end(tip)
    slow = sf.solve(c["system"], c["motion"], ini, t_end=t_end)
    full = bc.simulate(
        c["system"], c["motion"], ini, t_end, sample_dt=SAMPLE_DT, rtol=1e-9, atol=1e-11
    )
    fig = slow.plot(full)
    fig.suptitle(f"cart at rest at s = {REST_S}, initial tip {tip:g}")
    fig.savefig(FIG / "slowflow_rest_0.01.png", dpi=80)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", action="store_true", help="recompute docs/data/slowflow.json")
    ap.add_argument("--write", action="store_true", help="rewrite the blocks of docs/slowflow.md")
    ap.add_argument("--check", action="store_true", help="compare the page with the JSON")
    ap.add_argument("--figures", action="store_true", help="redraw docs/img/slowflow_*.png")
    ap.add_argument(
        "--only",
        default=",".join(PARTS),
        help=f"with --run: the parts to recompute, comma-separated from {','.join(PARTS)} "
        "(the others are kept from docs/data/slowflow.json)",
    )
    args = ap.parse_args(argv)
    only = tuple(x.strip() for x in args.only.split(",") if x.strip())
    bad = [x for x in only if x not in PARTS]
    if bad:
        ap.error(f"--only: unknown part(s) {', '.join(bad)}; choose from {', '.join(PARTS)}")
    if args.run:
        DATA.parent.mkdir(parents=True, exist_ok=True)
        DATA.write_text(json.dumps(run(only), allow_nan=True, indent=1) + "\n", encoding="utf-8")
    if args.figures:
        figures(load())
    r = load()
    makers = {
        **{k: (lambda f=f: f()) for k, f in FAST_BLOCKS.items()},
        **{k: (lambda f=f: f(r)) for k, f in BLOCKS.items()},
    }
    status = 0
    for name, make in makers.items():
        body = make()
        if args.write:
            docblocks.write_block(DOC, name, body)
        elif args.check and doc_block(name) != body:
            print(f"block {name} differs", file=sys.stderr)
            status = 1
        elif not args.check:
            print(f"<!-- {name} -->\n{body}\n")
    return status


if __name__ == "__main__":
    raise SystemExit(main())
