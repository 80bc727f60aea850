"""Where the small-slope formulations depart from exact kinematics (issue #15).

Sets 1 and 2 (``examples/set1.toml``, ``set2.toml``) are rerun with the initial tip amplitude
scaled from 0.001 to 0.5, with ``formulation = "lagrangian"``, ``"thesis"`` and
``"large_amplitude"`` (fast backend, the sets' own tolerances; p(0), q(0) as in the sets). The
error is that of the tip envelope (the largest |tip| over windows of 10 time units), relative to
the large-amplitude envelope's maximum. Tip 0.001 is the linear limit: an error that does not
shrink from 0.01 to 0.001 is of linear order (the frame-rotation terms on the moving cart,
``docs/model.md``), one that falls like the amplitude squared is nonlinear. Results go to
``docs/data/large_amplitude_study.json``; the table and its summary are the ``large-amplitude``
block of ``docs/validation.md``.

    .venv/bin/python examples/large_amplitude_study.py            # print the block
    .venv/bin/python examples/large_amplitude_study.py --write    # rerun, store JSON, write doc
"""

from __future__ import annotations

import dataclasses
import itertools
import sys
from pathlib import Path

import numpy as np

import beamcart as bc
from beamcart.io.config import load_config

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))
from docblocks import stored_study_main  # noqa: E402

DATA = ROOT / "docs" / "data" / "large_amplitude_study.json"
DOC = ROOT / "docs" / "validation.md"
TIPS = (0.001, 0.01, 0.03, 0.1, 0.3, 0.5)
SETS = ("set1", "set2")
SMALL_SLOPE = ("lagrangian", "thesis")
WINDOW = 10.0


def envelope(t: np.ndarray, tip: np.ndarray, width: float = WINDOW) -> np.ndarray:
    """Largest |tip| over consecutive windows of ``width`` time units."""
    edges = np.arange(t[0], t[-1] + width, width)
    idx = np.searchsorted(t, edges)
    a = np.abs(tip)
    return np.array([a[i:j].max() for i, j in itertools.pairwise(idx) if j > i])


def run(name: str, tip: float, formulation: str) -> tuple[np.ndarray, np.ndarray] | str:
    """The set's run at initial tip ``tip``; the message if the formulation refuses it."""
    cfg = load_config(ROOT / "examples" / f"{name}.toml")
    system = dataclasses.replace(cfg.system, formulation=formulation)
    initial = dataclasses.replace(cfg.initial, tip=tip)
    opts = dataclasses.replace(cfg.solver, backend="fast")
    try:
        r = bc.simulate(system, cfg.motion, initial, controller=cfg.controller, solver=opts)
    except (ValueError, FloatingPointError) as exc:
        return str(exc).split(";")[0]
    if not r.complete:
        return f"stopped at t = {float(r.t[-1]):.4g}"
    return np.asarray(r.t), np.asarray(r.tip)


def study() -> dict[str, dict[str, dict[str, object]]]:
    """Envelope error of each small-slope formulation per set and initial tip amplitude."""
    out: dict[str, dict[str, dict[str, object]]] = {}
    for name in SETS:
        rows: dict[str, dict[str, object]] = {f: {} for f in SMALL_SLOPE}
        for tip in TIPS:
            ref = run(name, tip, "large_amplitude")
            for form in SMALL_SLOPE:
                other = run(name, tip, form)
                if isinstance(ref, str):
                    rows[form][str(tip)] = f"large_amplitude: {ref}"
                elif isinstance(other, str):
                    rows[form][str(tip)] = f"{form} refuses or stops"
                else:
                    e_ref = envelope(*ref)
                    e_oth = envelope(*other)
                    k = min(e_ref.size, e_oth.size)
                    err = np.max(np.abs(e_oth[:k] - e_ref[:k])) / np.max(e_ref)
                    rows[form][str(tip)] = float(err)
            print(name, tip, {f: rows[f][str(tip)] for f in SMALL_SLOPE}, flush=True)
        out[name] = rows
    return out


def _cell(v: object) -> str:
    return f"{v:.1e}" if isinstance(v, float) else str(v)


def table(data: dict[str, dict[str, dict[str, object]]]) -> str:
    """Markdown table of :func:`study`'s results and the sentences that quote them."""
    head = "| initial tip | " + " | ".join(f"{t:g}" for t in TIPS) + " |"
    rows = [head, "|---|" + "---|" * len(TIPS)]
    for name in SETS:
        for form in SMALL_SLOPE:
            cells = [_cell(data[name][form][str(tip)]) for tip in TIPS]
            rows.append(f"| {name} ({form}) | " + " | ".join(cells) + " |")
    s1 = data["set1"]["lagrangian"]
    s2 = data["set2"]["lagrangian"]
    t2 = data["set2"]["thesis"]
    t1 = data["set1"]["thesis"]
    rows += [
        "",
        f"On Set 2 (tuned and damped) the Lagrangian formulation is good to {_cell(s2['0.01'])} "
        f"at tip 0.01 and {_cell(s2['0.1'])} at the thesis's 0.1; at 0.3 it is "
        f"{_cell(s2['0.3'])} off, at 0.5 {_cell(s2['0.5'])}. The thesis formulation (the "
        f"printed beam equation) is {_cell(t2['0.001'])} off at tip 0.001 and "
        f"{_cell(t2['0.1'])} at 0.1. On Set 1 (undamped internal resonance) the envelope "
        "depends on the slow exchange of energy between beam and mass: the Lagrangian "
        f"formulation departs by {_cell(s1['0.01'])} at tip 0.01 and by {_cell(s1['0.001'])} "
        f"at tip 0.001, the thesis one by {_cell(t1['0.01'])} and {_cell(t1['0.001'])}.",
    ]
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> None:
    """Print the block from the stored data, or rerun and write data and doc (``--write``)."""
    stored_study_main(
        argv, __doc__.splitlines()[0], doc=DOC, block="large-amplitude", data=DATA, study=study,
        table=table,
    )  # fmt: skip


if __name__ == "__main__":
    main()
