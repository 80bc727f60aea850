"""Set 2's suppression against cart speed, small-slope vs exact kinematics (issue #15).

The linear-order frame-rotation terms of exact kinematics (``docs/model.md``, "Linear order on
a moving cart") scale with the cart speed. Set 2 (``examples/set2.toml``: tuned, K_dp = K_dq =
0.3) is rerun with its trapezoid's times scaled by ``(1/300) / v``, so that the cruise speed is
``v`` = 1/300 (the set itself), 1/100 and 1/30: same path s = 0 -> 1, same shape (accelerate
over the first quarter of the traverse, decelerate over the last), ``t1, t2, t3 = (100, 300,
400) (1/300) / v``. The run still ends at t = 400 (the cart parked at s = 1 after ``t3``),
at two initial amplitudes: tip 1e-3 (where the linear frame terms are what differs) and the
thesis's 0.1; p(0), q(0) and atol scale with the tip (Set 2: 1e-5, 1e-5, 1e-11 at tip 0.1), so
the noise floor stays at the same fraction of the amplitude. Each formulation gets its own
tuning (the controller tunes with the formulation's linear terms). Fast backend.

The metric is the residual vibration energy ``E_vib(t) / E_vib(0)``
(:func:`beamcart.metrics.vibration_energy`: the energy about the quasi-static equilibrium, the
p spring measured from the offset the cart's acceleration imposes, springs at their controlled
stiffness), so a static offset is not counted as vibration; at the end of the traverse ``t3``
and at t = 400; and the 5 % settling time of the tip envelope (:func:`beamcart.metrics.
settling_time`, window 10). Results go to ``docs/data/frame_speed_study.json``; the table is the
``frame-speed`` block of ``docs/validation.md``.

    .venv/bin/python examples/frame_speed_study.py            # print the block
    .venv/bin/python examples/frame_speed_study.py --write    # rerun, store JSON, write doc
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

import beamcart as bc
from beamcart.analysis.metrics import settling_time, vibration_energy, vibration_energy_parts
from beamcart.io.config import load_config

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))
from docblocks import stored_study_main  # noqa: E402

DATA = ROOT / "docs" / "data" / "frame_speed_study.json"
DOC = ROOT / "docs" / "validation.md"
SPEEDS = ((300, "1/300"), (100, "1/100"), (30, "1/30"))
TIPS = (1e-3, 0.1)
FORMULATIONS = ("lagrangian", "large_amplitude")


def run(inv_speed: int, tip: float, formulation: str) -> dict[str, float | None]:
    """Set 2 at cruise speed ``1 / inv_speed`` and initial tip ``tip``: the metrics."""
    cfg = load_config(ROOT / "examples" / "set2.toml")
    f = inv_speed / 300.0
    motion = dataclasses.replace(cfg.motion, t1=100.0 * f, t2=300.0 * f, t3=400.0 * f)
    scale = tip / cfg.initial.tip
    system = dataclasses.replace(cfg.system, formulation=formulation)
    initial = dataclasses.replace(
        cfg.initial, tip=tip, p=cfg.initial.p * scale, q=cfg.initial.q * scale
    )
    opts = dataclasses.replace(cfg.solver, backend="fast", atol=cfg.solver.atol * scale)
    r = bc.simulate(system, motion, initial, controller=cfg.controller, solver=opts)
    if not r.complete:
        raise RuntimeError(f"{formulation} at 1/{inv_speed}, tip {tip:g}: {r.stats.message}")
    _s, sd, _sdd = motion(np.array([motion.t2 * 0.5 + motion.t1 * 0.5]))
    ev = vibration_energy(r)
    beam = vibration_energy_parts(r)["beam"]
    t = np.asarray(r.t)
    i3 = int(np.argmin(np.abs(t - motion.t3)))
    return {
        "cruise_speed": float(np.asarray(sd).ravel()[0]),
        "t3": float(motion.t3),
        "evib_t3": float(ev[i3] / ev[0]),
        "beam_t3": float(beam[i3] / ev[0]),
        "evib_end": float(ev[-1] / ev[0]),
        "settling": settling_time(t, np.asarray(r.tip)),
        "noise_floor_energy": float((10.0 * opts.atol / tip) ** 2),
    }


def study() -> dict[str, dict[str, dict[str, dict[str, float | None]]]]:
    """The metrics per speed, tip and formulation."""
    out: dict[str, dict[str, dict[str, dict[str, float | None]]]] = {}
    for inv, label in SPEEDS:
        out[label] = {}
        for tip in TIPS:
            out[label][f"{tip:g}"] = {}
            for form in FORMULATIONS:
                res = run(inv, tip, form)
                out[label][f"{tip:g}"][form] = res
                print(label, tip, form, res, flush=True)
    return out


def _num(v: float | None, fmt: str = ".3g") -> str:
    return "never (within 400)" if v is None else format(v, fmt)


def _energy(v: float, floor: float) -> str:
    return f"below the floor {floor:.0e}" if v < floor else f"{v:.2e}"


def table(data: dict[str, dict[str, dict[str, dict[str, float | None]]]]) -> str:
    """Markdown table of :func:`study`'s results."""
    rows = [
        "| cart speed | t3 | initial tip | formulation | E_vib(t3)/E_vib(0) | beam part at t3 "
        "| large_amplitude / lagrangian at t3 | E_vib(400)/E_vib(0) | settling (5 %) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for _inv, label in SPEEDS:
        for tip in TIPS:
            pair = data[label][f"{tip:g}"]
            for form in FORMULATIONS:
                d = pair[form]
                floor = float(d["noise_floor_energy"])
                ratio = (
                    f"{float(d['evib_t3']) / float(pair['lagrangian']['evib_t3']):.3f}"
                    if form == "large_amplitude"
                    else ""
                )
                rows.append(
                    f"| {label} | {_num(d['t3'], '.4g')} | {tip:g} | {form} "
                    f"| {_energy(float(d['evib_t3']), floor)} "
                    f"| {_energy(float(d['beam_t3']), floor)} | {ratio} "
                    f"| {_energy(float(d['evib_end']), floor)} "
                    f"| {_num(d['settling'], '.1f')} |"
                )
    ratios = {
        f"{tip:g}": [
            float(data[label][f"{tip:g}"]["large_amplitude"]["evib_t3"])
            / float(data[label][f"{tip:g}"]["lagrangian"]["evib_t3"])
            for _inv, label in SPEEDS
        ]
        for tip in TIPS
    }
    settle = [
        float(d["settling"])
        for s in data.values()
        for t in s.values()
        for d in t.values()
        if d["settling"] is not None
    ]
    spread = max(
        abs(float(t["large_amplitude"]["settling"]) - float(t["lagrangian"]["settling"]))
        for s in data.values()
        for t in s.values()
    )
    labels = ", ".join(label for _inv, label in SPEEDS)
    small = ", ".join(f"{abs(1.0 - r):.2%}" for r in ratios[f"{TIPS[0]:g}"])
    large = ", ".join(f"{r:.3f}" for r in ratios[f"{TIPS[1]:g}"])
    rows += [
        "",
        f"At tip {TIPS[0]:g} (linear order) exact kinematics changes the vibration energy left at "
        f"the end of the traverse by {small} at cart speeds {labels}: the frame terms' effect "
        "grows with the speed. At tip "
        f"{TIPS[1]:g} the ratios are {large}: a difference that is not of linear order. "
        f"The settling times of the two formulations differ by at most {spread:.2f} (they lie "
        f"between {min(settle):.1f} and {max(settle):.1f}).",
    ]
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> None:
    """Print the block from the stored data, or rerun and write data and doc (``--write``)."""
    stored_study_main(
        argv, __doc__.splitlines()[0], doc=DOC, block="frame-speed", data=DATA, study=study,
        table=table,
    )  # fmt: skip


if __name__ == "__main__":
    main()
