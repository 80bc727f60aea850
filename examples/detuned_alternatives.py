"""The suppression claim against several detuned controls (docs/validation.md, section 7).

The reproduction's detuned control, omega_p = 24, omega_q = 20, is not free of resonances: on the
sweeping path every fixed choice crosses some combination resonance Omega_1 = Omega_j +- Omega_k
(here six of them) and 24/20 comes within 1.1 % of the 1:2 resonance Omega_1 = 2 Omega_k. So the
central claim -- tuned + damped beats the same damping detuned -- is measured here against other
detuned choices too, with the same damping (K_dp = K_dq = 0.3), Set 1's initial values and the
quick tolerances of ``beamcart reproduce --quick`` (~0.4 s per run).

Run:  .venv/bin/python examples/detuned_alternatives.py
"""

from __future__ import annotations

import itertools
from functools import cache
from typing import Any

import numpy as np

import beamcart as bc
from beamcart.analysis import metrics
from beamcart.apps.reproduce import Settings
from beamcart.model.linear import frequencies

#: (omega_p, omega_q): the reproduction's control first, then the alternatives.
CHOICES = ((24.0, 20.0), (30.0, 25.0), (10.0, 12.0), (40.0, 10.0), (12.0, 8.0))
DAMPING = 0.3


def path_frequencies(wp: float, wq: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Omega_1 and the three lowest other frequencies (ascending) at ``n`` times of the path."""
    sysm = bc.System(m=1.0, omega_p=wp, omega_q=wq)
    motion = bc.Trapezoid()
    ts = np.linspace(0.0, 400.0, n)
    rows = []
    for t in ts:
        s, sd, sdd = motion(t)
        f = frequencies(sysm, s, sd, sdd)
        others = np.sort([w for w in f.omega if abs(w - f.omega1) > 1e-9])[:3]
        rows.append((f.omega1, *others))
    return ts, np.array(rows)


def _resonances(w: np.ndarray) -> dict[str, np.ndarray]:
    """Relative distance (Omega_1 - x) / Omega_1 to every 1:2 and combination condition x."""
    names = "abc"
    out = {}
    for i in range(3):
        out[f"Omega_1 = 2 Omega_{names[i]}"] = 2 * w[:, 1 + i]
    for i, j in itertools.combinations(range(3), 2):
        out[f"Omega_1 = Omega_{names[i]} + Omega_{names[j]}"] = w[:, 1 + i] + w[:, 1 + j]
        out[f"Omega_1 = Omega_{names[j]} - Omega_{names[i]}"] = w[:, 1 + j] - w[:, 1 + i]
    return {k: (w[:, 0] - v) / w[:, 0] for k, v in out.items()}


def margins(wp: float, wq: float, n: int = 81) -> dict[str, Any]:
    """The project's detuning diagnostic: closest relative distances on an ``n``-point path.

    Returns the smallest ``|Omega_1 - x| / Omega_1`` over the 1:2 conditions (``"1:2"``) and the
    combination conditions (``"combination"``), and the condition reaching each (``"..._name"``).
    """
    _ts, w = path_frequencies(wp, wq, n)
    d = {k: float(np.min(np.abs(v))) for k, v in _resonances(w).items()}
    half = {k: v for k, v in d.items() if "2 Omega" in k}
    comb = {k: v for k, v in d.items() if "2 Omega" not in k}
    k12, kc = min(half, key=half.__getitem__), min(comb, key=comb.__getitem__)
    return {"1:2": half[k12], "1:2_name": k12, "combination": comb[kc], "combination_name": kc}


@cache
def crossings(wp: float, wq: float, n: int = 801) -> tuple[tuple[str, float], ...]:
    """Resonance conditions crossed on the path (sign changes of the distance), with times."""
    ts, w = path_frequencies(wp, wq, n)
    out = []
    for name, d in _resonances(w).items():
        for c in np.flatnonzero(np.sign(d[:-1]) != np.sign(d[1:])):
            tc = ts[c] - d[c] * (ts[c + 1] - ts[c]) / (d[c + 1] - d[c])
            out.append((name, float(tc)))
    return tuple(sorted(out, key=lambda x: x[1]))


def _options() -> dict[str, float]:
    st = Settings.for_mode(True)
    return {"rtol": st.rtol, "atol": st.atol, "sample_dt": st.sample_dt}


@cache
def tuned_run() -> bc.Result:
    """Set 2: tuned (one-mode internal-resonance controller) and damped."""
    return bc.simulate(
        bc.System(m=1.0),
        bc.Trapezoid(),
        bc.Initial(),
        controller=bc.InternalResonanceController(DAMPING, DAMPING),
        **_options(),
    )


@cache
def detuned_run(wp: float, wq: float) -> bc.Result:
    """Set 2's damping with fixed springs omega_p = ``wp``, omega_q = ``wq``."""
    return bc.simulate(
        bc.System(m=1.0, omega_p=wp, omega_q=wq),
        bc.Trapezoid(),
        bc.Initial(),
        controller=bc.ConstantGains(kdp=DAMPING, kdq=DAMPING),
        **_options(),
    )


def _ratio(cmp: dict) -> str:
    if cmp["at_noise_floor"]:
        return f">= {cmp['lower_bound']:.1e} (floor)"
    return f"{cmp['ratio']:.3g}"


def table() -> str:
    """Markdown table of the suppression claim against every detuned choice of :data:`CHOICES`."""
    tuned = tuned_run()
    lines = [
        "| omega_p | omega_q | diagnostic: closest 1:2 / combination | resonances crossed "
        "(801-point path) | max abs p | max abs q | tip env. t = 200 | ratio t = 200 | "
        "ratio t = 400 | settling | E_vib(400)/E_vib(0) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for wp, wq in CHOICES:
        r = detuned_run(wp, wq)
        sm = metrics.summarize(r)
        mg = margins(wp, wq)
        c200 = metrics.suppression_at(tuned, r, 200.0)
        c400 = metrics.suppression_at(tuned, r, 400.0)
        settle = sm["tip"]["settling_time"]
        lines.append(
            f"| {wp:g} | {wq:g} | {100 * mg['1:2']:.1f} % / {100 * mg['combination']:.1f} % | "
            f"{len(crossings(wp, wq))} | {sm['p']['max_abs']:.2e} | {sm['q']['max_abs']:.2e} | "
            f"{c200['detuned']:.3g} | {_ratio(c200)} | {_ratio(c400)} | "
            f"{'never' if settle is None else f'{settle:.1f}'} | "
            f"{sm['energy']['final_over_initial']:.3f} |"
        )
    sm = metrics.summarize(tuned)
    lines.append(
        f"\nTuned Set 2 (same damping, same tolerances: rtol = {tuned.stats.rtol:g}, atol = "
        f"{tuned.stats.atol:g}): tip envelope {sm['tip']['envelope']['200']:.3g} at t = 200, "
        f"below the noise floor {metrics.noise_floor(tuned):.0e} = 10 atol at t = 400, "
        "settling at t = "
        f"{sm['tip']['settling_time']:.1f}."
    )
    return "\n".join(lines)


def crossings_text(wp: float = 24.0, wq: float = 20.0) -> str:
    """One line per resonance crossed by the detuned choice ``(wp, wq)`` on the path."""
    motion = bc.Trapezoid()
    return "\n".join(
        f"* {name} at t = {t:.1f} (s = {motion(t)[0]:.3f})" for name, t in crossings(wp, wq)
    )


if __name__ == "__main__":
    print(table())
    print("\nResonances crossed by omega_p = 24, omega_q = 20:")
    print(crossings_text())
