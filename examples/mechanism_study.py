"""What carries Set 2's suppression: the 1:1 path through q or the 2:1 path through p (issue #24).

The README used to say the beam's vibration is suppressed "by internal resonance" (Omega_1 ~ 2
Omega_3 through p, Omega_2 ~ Omega_3 through q). This study takes each path away in turn and
measures what is left, on the thesis's own cases (``examples/set1.toml``, ``set2.toml``, the
internal-resonance controller, ``one_mode`` tuning, fast backend, the configs' tolerances):

* Set 2 (tuned along the path, K_dp = K_dq = 0.3): p detuned by -50 % and +50 % (the schedule
  aims at ``(1 + detune_p) omega_p*``, q still tuned), K_dp = 0 (p undamped), K_dq = 0 (q
  undamped), q detuned by +-20 % (p still tuned), and the thesis's own baseline, both springs
  fixed far from resonance with the same damping (``examples/set2_detuned.toml``).
* Set 1 (tuned, undamped): the same p detunings, to see whether the beam -> q -> p exchange
  needs p at 2 Omega_3.

Metrics: the tip envelope (:func:`beamcart.analysis.metrics.envelope`, window 10) at t = 100,
200 and 400, the 5 % settling time of the tip envelope, the peak |p| and |q|, and the share of
the initial energy that the mass's p coordinate ever holds (max over t of its energy
``E_p / E(0)`` with the springs at their controlled stiffness,
:attr:`Result.energy_parts_effective`).

    .venv/bin/python examples/mechanism_study.py            # print the block
    .venv/bin/python examples/mechanism_study.py --write    # rerun, store JSON, write doc

Results go to ``docs/data/mechanism_study.json``; the table is the ``mechanism`` block of
``docs/mechanism.md``.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np

from beamcart.analysis.metrics import envelope_at, settling_time
from beamcart.io.config import load_config

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))
from docblocks import stored_study_main  # noqa: E402

DATA = ROOT / "docs" / "data" / "mechanism_study.json"
DOC = ROOT / "docs" / "mechanism.md"
TIMES = (100.0, 200.0, 400.0)

#: (name, config, controller changes) in table order.
CASES: tuple[tuple[str, str, dict[str, float]], ...] = (
    ("Set 2: tuned (both paths)", "set2", {}),
    ("Set 2: p detuned -50 %", "set2", {"detune_p": -0.5}),
    ("Set 2: p detuned +50 %", "set2", {"detune_p": 0.5}),
    ("Set 2: K_dp = 0 (p undamped)", "set2", {"kdp": 0.0}),
    ("Set 2: K_dq = 0 (q undamped)", "set2", {"kdq": 0.0}),
    ("Set 2: q detuned -20 %", "set2", {"detune_q": -0.2}),
    ("Set 2: q detuned +20 %", "set2", {"detune_q": 0.2}),
    ("Set 2: both fixed far off (thesis baseline)", "set2_detuned", {}),
    ("Set 1: tuned, undamped", "set1", {}),
    ("Set 1: p detuned -50 %", "set1", {"detune_p": -0.5}),
    ("Set 1: p detuned +50 %", "set1", {"detune_p": 0.5}),
)


def run(config: str, changes: dict[str, float]) -> dict[str, Any]:
    """One case: the metrics of the module docstring."""
    cfg = load_config(ROOT / "examples" / f"{config}.toml")
    if changes:
        cfg = dataclasses.replace(cfg, controller=dataclasses.replace(cfg.controller, **changes))
    r = cfg.simulate()
    env = envelope_at(r.t, r.tip, TIMES)
    parts = r.energy_parts_effective  # the springs at their controlled stiffness
    e0 = float(r.energy_effective[0])
    return {
        "complete": bool(r.complete),
        "tip_envelope": env,
        "settling": settling_time(r.t, r.tip),
        "peak_p": float(np.max(np.abs(r.p))),
        "peak_q": float(np.max(np.abs(r.q))),
        "max_p_energy_share": float(np.max(parts["p"]) / e0),
    }


def study() -> dict[str, Any]:
    """Every case of :data:`CASES`."""
    return {name: {"config": c, "changes": ch, **run(c, ch)} for name, c, ch in CASES}


#: 10 atol of the configs (atol 1e-11): an envelope below it is not a measurement.
FLOOR = 1e-10


def _g(x: float | None, fmt: str = ".3g") -> str:
    return "never" if x is None else format(x, fmt)


def _env(x: float | None) -> str:
    return "< 1e-10 (floor)" if x is not None and x < FLOOR else _g(x)


def table(res: dict[str, Any]) -> str:
    """The ``mechanism`` block."""
    head = (
        "| case | tip env. t = 100 | t = 200 | t = 400 | 5 % settling | peak abs(p) | "
        "peak abs(q) | max E_p / E(0) |\n|---|---|---|---|---|---|---|---|"
    )
    rows = []
    for name, r in res.items():
        env = r["tip_envelope"]
        rows.append(
            f"| {name} | {_env(env['100'])} | {_env(env['200'])} | {_env(env['400'])} | "
            f"{_g(r['settling'], '.1f')} | {_g(r['peak_p'])} | {_g(r['peak_q'])} | "
            f"{_g(r['max_p_energy_share'])} |"
        )
    return "\n".join([head, *rows])


if __name__ == "__main__":
    stored_study_main(
        sys.argv[1:], __doc__.splitlines()[0], doc=DOC, block="mechanism", data=DATA,
        study=study, table=table,
    )  # fmt: skip
