"""The gain design of Set 2 (issue #11): optimum, dense check grid, stroke limits, detuning.

Every number of docs/design.md's along-the-traverse sections comes from here. The studies run
once (``--run``, ~10 min on 2 cores) and store their results in ``design_set2.json`` of
:data:`beamcart.apps.reproduce.STUDIES` (``src/beamcart/apps/studies``: package data, since the
reproduction's report shows the figures too); the page's generated blocks are rendered from that
file (``--write``), and
``tests/test_design_doc.py`` fails when the page and the file disagree, or (``-m slow``) when a
fresh simulation of the optimum and of the thesis's gain pairs differs from the file.

    .venv/bin/python examples/design_set2.py --run --write   # recompute, rewrite the blocks
    .venv/bin/python examples/design_set2.py --write         # re-render from the JSON
    .venv/bin/python examples/design_set2.py --check         # compare the page with the JSON
    .venv/bin/python examples/design_set2.py --figures       # redraw the figures from the JSON

The case: Set 2 of Table 4.1 (``examples/set2.toml``: m = 1, trapezoid 0 -> 1 over t = 0..400,
tip 0.1, internal-resonance controller with one-mode tuning), samples every 0.05 (the objective's
trapezoid rule; the same for every design), rtol 1e-8.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from beamcart.analysis.design import GainDesign, optimize_gains
from beamcart.apps.reproduce import STUDIES
from beamcart.io.config import load_config

sys.path.insert(0, str(Path(__file__).resolve().parent))
import docblocks  # the scripts next to this one

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "design.md"
DATA = STUDIES / "design_set2.json"
FIG = STUDIES  # the page's figures, shown by the reproduction's report too
BOUNDS = {"kdp": (0.0, 3.0), "kdq": (0.0, 3.0)}
GRID = 9  # global stage of the design
DENSE = 41  # the check grid (issue: at least 41 x 41)
STROKE_FRACTIONS = (0.75, 0.5, 0.3)  # q-stroke limits, as fractions of the optimum's stroke
DETUNE = 0.15  # detuning bounds +-15 %


def case() -> dict[str, Any]:
    """The inputs of every design here (Set 2, coarser samples)."""
    cfg = load_config(ROOT / "examples" / "set2.toml")
    return {
        "system": cfg.plant_system,
        "motion": cfg.motion,
        "initial": cfg.initial,
        "controller": cfg.bound_controller,
        "solver": dataclasses.replace(cfg.solver, t_end=cfg.t_end, sample_dt=0.05),
    }


def _design(workers: int, **kw: Any) -> GainDesign:
    c = case()
    return optimize_gains(
        c["system"],
        c["motion"],
        c["initial"],
        controller=c["controller"],
        solver=c["solver"],
        workers=workers,
        log=lambda m: print(m, file=sys.stderr),
        **kw,
    )


QUANTITIES = (
    "beam_energy", "settling", "settled", "tip_envelope", "stroke_p", "stroke_q", "force_q"
)  # fmt: skip


def _row(rec: dict[str, Any]) -> dict[str, Any]:
    return {k: rec[k] for k in ("kdp", "kdq", "detune_p", "detune_q", *QUANTITIES) if k in rec}


def run(workers: int) -> dict[str, Any]:
    """Run the four studies; return the JSON-ready results."""
    t0 = time.perf_counter()
    out: dict[str, Any] = {"case": "examples/set2.toml, sample_dt 0.05", "bounds": BOUNDS}
    # 1. the unconstrained optimum of the default objective, against sets 2 and 4
    d = _design(workers, bounds=BOUNDS, grid=GRID)
    out["optimum"] = {
        "x": d.optimum,
        "at": _row(d.at_optimum),
        "runs": len(d.points),
        "wall_s": d.timings["total"],
        "global_best": _row(
            min(
                (p for p in d.points if p["stage"] == "global"),
                key=lambda p: p["beam_energy"],
            )
        ),
        "local_message": d.message,
    }
    out["references"] = {k: _row(v) for k, v in d.references.items()}
    # 2. the dense check grid: does any grid point beat the optimum?
    g = _design(workers, bounds=BOUNDS, grid=DENSE, local=None, references={})
    best = min((p for p in g.points if p["complete"]), key=lambda p: p["beam_energy"])
    fastest = min((p for p in g.points if p["complete"]), key=lambda p: p["settling"])
    out["dense"] = {
        "grid": DENSE,
        "runs": len(g.points),
        "best": _row(best),
        "best_over_optimum": best["beam_energy"] / d.value,
        "fastest_settling": _row(fastest),
        "wall_s": g.timings["total"],
        # columns, not rows: the file stays small
        "points": {k: [p.get(k) for p in g.points] for k in ("kdp", "kdq", *QUANTITIES)},
    }
    # 2b. the settling time as the objective (piecewise constant: grid, then Nelder-Mead)
    st = _design(workers, bounds=BOUNDS, grid=GRID, objective="settling")
    out["settling_design"] = {"x": st.optimum, "at": _row(st.at_optimum), "runs": len(st.points)}
    # 3. stroke limits on q
    rows = []
    for frac in STROKE_FRACTIONS:
        lim = frac * d.at_optimum["stroke_q"]
        c = _design(workers, bounds=BOUNDS, grid=GRID, constraints={"stroke_q": lim})
        rows.append(
            {
                "fraction": frac,
                "limit": lim,
                "x": c.optimum,
                "at": _row(c.at_optimum),
                "feasible": c.feasible,
                "runs": len(c.points),
            }
        )
    out["stroke_limits"] = rows
    # 4. is exact tuning optimal? detunings as design variables, gains free too
    t = _design(
        workers,
        bounds={**BOUNDS, "detune_p": (-DETUNE, DETUNE), "detune_q": (-DETUNE, DETUNE)},
        samples=128,
        references={"exact tuning, optimum gains": {**d.optimum}},
    )
    out["detuning"] = {
        "bounds": DETUNE,
        "x": t.optimum,
        "at": _row(t.at_optimum),
        "runs": len(t.points),
        "exact_optimum": _row(next(iter(t.references.values()))),
        "improvement": 1.0 - t.value / d.value,
    }
    # 4b. detuning scan at the thesis's set-2 gains: both objectives
    scan = _design(
        workers,
        bounds={"detune_p": (-0.1, 0.1), "detune_q": (-0.1, 0.1)},
        grid=5,
        local=None,
        references={},
    )
    out["detuning_scan"] = [_row(p) for p in scan.points]
    out["wall_s"] = time.perf_counter() - t0
    return out


def figures(r: dict[str, Any]) -> None:
    """Draw the landscape and Pareto figures of docs/design.md from the stored results."""
    import matplotlib.pyplot as plt

    cols = r["dense"]["points"]
    n = len(cols["kdp"])
    pts = [{k: cols[k][i] for k in cols} | {"stage": "global", "complete": True} for i in range(n)]
    refs = {k: dict(v) for k, v in r["references"].items()}

    def design(objective: str, at: dict[str, Any]) -> GainDesign:
        return GainDesign(
            variables=("kdp", "kdq"), bounds={k: tuple(v) for k, v in BOUNDS.items()},
            objective=objective, objective_time=200.0, constraints={},
            optimum={"kdp": at["kdp"], "kdq": at["kdq"]}, value=at[objective], at_optimum=at,
            feasible=True, points=pts, references=refs, grid=r["dense"]["grid"], success=True,
            message="", timings={}, base={},
        )  # fmt: skip

    for name, fig in (
        ("design_landscape.png", design("beam_energy", r["optimum"]["at"]).plot()),
        ("design_pareto.png", design("beam_energy", r["optimum"]["at"]).pareto()),
        (
            "design_landscape_settling.png",
            design("settling", r["settling_design"]["at"]).plot(log=False),
        ),
    ):
        fig.savefig(FIG / name, dpi=100)
        plt.close(fig)


# --------------------------------------------------------------------------- rendering
def _g(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}g}"


#: 10 x atol of the runs (beamcart.metrics.noise_floor): envelopes below it are solver noise
FLOOR = 10 * 1e-11


def _env(x: float) -> str:
    return f"< {FLOOR:.0e} (noise floor)" if x < FLOOR else f"{x:.3e}"


def _settle(a: dict[str, Any]) -> str:
    return _g(a["settling"]) if a["settled"] else f">= {_g(a['settling'])} (never)"


def block_optimum(r: dict[str, Any]) -> str:
    o = r["optimum"]
    refs = r["references"]
    lines = [
        "| design | K_dp | K_dq | beam energy integral | settling time (5 %) | tip envelope "
        "at t = 200 | peak q stroke |",
        "|---|---|---|---|---|---|---|",
    ]
    dn = r["dense"]
    sd = r["settling_design"]
    rows = [
        ("optimum of beam_energy", o["at"]),
        *[(f"thesis {k} (Table 4.1)", v) for k, v in refs.items()],
        ("optimum of settling", sd["at"]),
        (f"fastest settling on the {dn['grid']} x {dn['grid']} grid", dn["fastest_settling"]),
    ]
    for name, a in rows:
        lines.append(
            f"| {name} | {a['kdp']:.4f} | {a['kdq']:.4f} | {_g(a['beam_energy'])} | "
            f"{_settle(a)} | {_env(a['tip_envelope'])} | {a['stroke_q']:.4f} |"
        )
    gain2 = 1 - o["at"]["beam_energy"] / refs["set2"]["beam_energy"]
    gain4 = 1 - o["at"]["beam_energy"] / refs["set4"]["beam_energy"]
    lines += [
        "",
        f"The optimum lowers the beam-energy integral by {100 * gain2:.1f} % against set 2 and "
        f"{100 * gain4:.1f} % against set 4",
        f"({o['runs']} runs: a {GRID} x {GRID} grid, the two references and the local stage, "
        f"{o['wall_s']:.0f} s on 2 workers).",
        f"On the dense {dn['grid']} x {dn['grid']} check grid ({dn['runs']} runs) the best point "
        f"is K_dp = {dn['best']['kdp']:.3f}, K_dq = {dn['best']['kdq']:.3f}",
        f"with {_g(dn['best']['beam_energy'])}, {dn['best_over_optimum']:.4f} times the optimum "
        "(the issue asks that no grid point beat it by more than 1 %).",
        f"The settling-time design took {sd['runs']} runs (a {GRID} x {GRID} grid, the "
        "references and Nelder-Mead).",
        f"Across the grid, K_dp moves the beam-energy integral by at most "
        f"{100 * _kdp_effect(r, 'beam_energy'):.2f} % and the settling time by at most "
        f"{100 * _kdp_effect(r, 'settling'):.2f} % at fixed K_dq > 0",
        "(the p mass is hardly excited: its peak stroke stays below "
        f"{max(a['stroke_p'] for a in r['references'].values()):.1e} for sets 2 and 4).",
    ]
    return "\n".join(lines)


def _kdp_effect(r: dict[str, Any], name: str) -> float:
    """Largest relative spread over K_dp of ``name`` at one K_dq > 0 on the dense grid."""
    c = r["dense"]["points"]
    by_q: dict[float, list[float]] = {}
    for kdq, v in zip(c["kdq"], c[name], strict=True):
        if kdq > 0:
            by_q.setdefault(kdq, []).append(v)
    return max((max(v) - min(v)) / min(v) for v in by_q.values())


def _dominating(r: dict[str, Any], ref: dict[str, Any]) -> int:
    """Dense-grid designs with no more q stroke and a smaller beam-energy integral than ref."""
    c = r["dense"]["points"]
    return sum(
        sq <= ref["stroke_q"] and e < ref["beam_energy"]
        for sq, e in zip(c["stroke_q"], c["beam_energy"], strict=True)
    )


def block_stroke(r: dict[str, Any]) -> str:
    o = r["optimum"]["at"]
    lines = [
        "| limit on peak q stroke | K_dp | K_dq | beam energy integral | vs unconstrained | "
        "peak q stroke | settling | tip envelope at t = 200 |",
        "|---|---|---|---|---|---|---|---|",
        f"| none | {o['kdp']:.4f} | {o['kdq']:.4f} | {_g(o['beam_energy'])} | 1 | "
        f"{o['stroke_q']:.5f} | {_settle(o)} | {_env(o['tip_envelope'])} |",
    ]
    for row in r["stroke_limits"]:
        a = row["at"]
        ok = "" if row["feasible"] else " (infeasible)"
        lines.append(
            f"| {row['limit']:.5f} ({row['fraction']:g} x){ok} | {a['kdp']:.4f} | "
            f"{a['kdq']:.4f} | {_g(a['beam_energy'])} | "
            f"{a['beam_energy'] / o['beam_energy']:.3f} | {a['stroke_q']:.5f} | "
            f"{_settle(a)} | {_env(a['tip_envelope'])} |"
        )
    n2, n4 = (_dominating(r, r["references"][k]) for k in ("set2", "set4"))
    lines += [
        "",
        f"Of the {r['dense']['runs']} designs of the dense grid, {n2} have no more q stroke than "
        f"set 2 and a smaller beam-energy integral, and {n4} do so against set 4.",
    ]
    return "\n".join(lines)


def _q_cost(r: dict[str, Any], dq: float) -> float:
    """Relative change of the settling time at detune_q = dq (detune_p = 0) against exact."""

    def at(p: float, q: float) -> float:
        return next(
            a["settling"]
            for a in r["detuning_scan"]
            if abs(a["detune_p"] - p) < 1e-9 and abs(a["detune_q"] - q) < 1e-9
        )

    return at(0.0, dq) / at(0.0, 0.0) - 1.0


def block_detuning(r: dict[str, Any]) -> str:
    t = r["detuning"]
    a, e = t["at"], t["exact_optimum"]
    lines = [
        "| design | K_dp | K_dq | detune_p | detune_q | beam energy integral |",
        "|---|---|---|---|---|---|",
        f"| exact tuning, optimal gains | {e['kdp']:.4f} | {e['kdq']:.4f} | 0 | 0 | "
        f"{_g(e['beam_energy'], 6)} |",
        f"| gains and detunings free (+-{100 * t['bounds']:g} %) | {a['kdp']:.4f} | "
        f"{a['kdq']:.4f} | {a['detune_p']:+.4f} | {a['detune_q']:+.4f} | "
        f"{_g(a['beam_energy'], 6)} |",
        "",
        f"Freeing the detunings lowers the objective by {100 * t['improvement']:.2f} % "
        f"({t['runs']} runs: a 128-point Sobol sample and the local stage).",
        "",
        "Detuning at the thesis's set-2 gains (K_dp = K_dq = 0.3), both objectives:",
        "",
        "| detune_p | detune_q | beam energy integral | settling time (5 %) | tip envelope at "
        "t = 200 |",
        "|---|---|---|---|---|",
    ]
    for a in sorted(r["detuning_scan"], key=lambda a: (a["detune_p"], a["detune_q"])):
        lines.append(
            f"| {a['detune_p']:+.2f} | {a['detune_q']:+.2f} | {a['beam_energy']:.4f} | "
            f"{_settle(a)} | {_env(a['tip_envelope'])} |"
        )
    spread = {
        name: max(
            (max(v) - min(v)) / min(v)
            for dq in {a["detune_q"] for a in r["detuning_scan"]}
            for v in [[a[name] for a in r["detuning_scan"] if a["detune_q"] == dq]]
        )
        for name in ("beam_energy", "settling")
    }
    lines += [
        "",
        f"At fixed detune_q, detune_p moves the beam-energy integral by at most "
        f"{100 * spread['beam_energy']:.2f} % and the settling time by at most "
        f"{100 * spread['settling']:.2f} %; a detune_q of -5 % / +5 % lengthens the settling "
        f"time by {100 * _q_cost(r, -0.05):.0f} % / {100 * _q_cost(r, 0.05):.0f} %.",
    ]
    return "\n".join(lines)


BLOCKS = {
    "design_optimum": block_optimum,
    "design_stroke": block_stroke,
    "design_detuning": block_detuning,
}


def doc_block(name: str) -> str:
    """The body of block ``name`` of the page."""
    return docblocks.read_block(DOC, name)


def load() -> dict[str, Any]:
    return json.loads(DATA.read_text(encoding="utf-8"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", action="store_true", help="recompute the stored design_set2.json")
    ap.add_argument("--write", action="store_true", help="rewrite the blocks of docs/design.md")
    ap.add_argument("--check", action="store_true", help="compare the page with the JSON")
    ap.add_argument("--figures", action="store_true", help="redraw the stored design_*.png")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    args = ap.parse_args(argv)
    if args.run:
        FIG.mkdir(parents=True, exist_ok=True)
        DATA.parent.mkdir(parents=True, exist_ok=True)
        res = run(args.workers)
        DATA.write_text(json.dumps(res, allow_nan=True) + "\n", encoding="utf-8")
    r = load()
    if args.run or args.figures:
        figures(r)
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
