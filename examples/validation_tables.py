"""Every number quoted in docs/validation.md, as the generated blocks of that page.

The page holds blocks between ``<!-- generated:NAME -->`` and ``<!-- /generated:NAME -->``; each
is the output of one function of :data:`BLOCKS`. ``tests/test_docs.py`` regenerates the fast
blocks and fails when a number in the page differs from a fresh run by more than one unit in its
last printed digit (the slow blocks are checked under ``-m slow``).

Run:
    .venv/bin/python examples/validation_tables.py            # print every block
    .venv/bin/python examples/validation_tables.py --check    # compare with docs/validation.md
    .venv/bin/python examples/validation_tables.py --write    # rewrite the blocks in the page
    .venv/bin/python examples/validation_tables.py --only chapter4 --write
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

import beamcart as bc
from beamcart.analysis import metrics, spectral
from beamcart.analysis.metrics import envelope, envelope_at, settling_time
from beamcart.analysis.references import (
    exact_point_mass_frequencies,
    exact_tip_spring_mass_frequencies,
    galerkin_point_mass_frequencies,
)
from beamcart.apps.reproduce import Settings, chapter3, run_cases, suppression_summary
from beamcart.control.tuning import tune
from beamcart.model.basis import cantilever
from beamcart.model.linear import frequencies

sys.path.insert(0, str(Path(__file__).resolve().parent))
import detuned_alternatives  # the scripts next to this one
import docblocks
import energy_drift

DOC = Path(__file__).resolve().parents[1] / "docs" / "validation.md"


# ---------------------------------------------------------------------------------- blocks
def basis_table() -> str:
    b = cantilever(4)
    k = b.k
    return "\n".join(
        [
            "| quantity | thesis | beamcart | check |",
            "|---|---|---|---|",
            "| k_1..k_4 | 1.875104069, 4.694091133, 7.854757438, 10.995547073 | "
            + ", ".join(f"{x:.9f}" for x in k)
            + " | roots of cos k cosh k = -1 to 1e-14 (`test_basis.py`); thesis k_4 is a typo |",
            "| K = diag k^4 | 12.36236340, 485.5188211, 3806.546524, 14617.25610 | "
            + ", ".join(f"{x:.10g}" for x in np.diag(b.stiffness_matrix()))
            + " | Gauss-Legendre quadrature to 1e-9 relative for n = 4 and 12 |",
            "| sigma_i | printed with cos k_1 | cos k_i | typo; the printed form is not even a "
            "mode shape for i > 1 |",
            "| phi_i(1) | | "
            + f"{'+-'}{abs(cantilever(16).values(1.0)).max():g} for all i <= 16"
            + " | |",
            "| stability | | stable form agrees with the printed form in 60-digit arithmetic to "
            "1e-10 (scaled by k^d) for n <= 16 | the naive float64 printed form is off by > 1e-6 "
            "at mode 16 |",
        ]
    )


def point_mass_tables() -> str:
    lines = [
        f"It reproduces the bare-beam roots at m = 0 and Blevins' tip-mass value lambda_1 = "
        f"{np.sqrt(exact_point_mass_frequencies(1.0, 1.0, 1)[0]):.4f} at m = 1 (s = 1).",
        "Relative error of the Galerkin first frequency:",
        "",
        "| m | s | exact omega_1 | n=1 | n=2 | n=4 | n=8 | n=12 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    worst4 = 0.0
    for m, s in itertools.product((0.1, 0.5, 1.0, 2.0), (0.5, 1.0)):
        ex = exact_point_mass_frequencies(m, s, 1)[0]
        errs = [(galerkin_point_mass_frequencies(m, s, n)[0] - ex) / ex for n in (1, 2, 4, 8, 12)]
        worst4 = max(worst4, errs[2])
        lines.append(f"| {m:g} | {s:g} | {ex:.8f} | " + " | ".join(f"{e:.2e}" for e in errs) + " |")
    lines += [
        "",
        "Every error is positive and decreases monotonically with n (Rayleigh-Ritz upper bounds), "
        "asserted for",
        "the first three frequencies in `test_galerkin_converges_from_above_to_exact_point_mass`. "
        "The rate is",
        "about n^-3: the point load puts a jump in W''' that the smooth modes resolve slowly. With "
        "four modes,",
        f"the thesis's choice, the first frequency is within {worst4:.1e} for m <= 2.",
        "",
        "Second frequency, relative error:",
        "",
        "| m | s | exact omega_2 | n=2 | n=4 | n=8 | n=12 |",
        "|---|---|---|---|---|---|---|",
    ]
    for m, s in itertools.product((0.1, 1.0), (0.5, 1.0)):
        ex = exact_point_mass_frequencies(m, s, 2)[1]
        errs = [(galerkin_point_mass_frequencies(m, s, n)[1] - ex) / ex for n in (2, 4, 8, 12)]
        lines.append(f"| {m:g} | {s:g} | {ex:.8f} | " + " | ".join(f"{e:.2e}" for e in errs) + " |")
    return "\n".join(lines)


def spring_mass_table() -> str:
    ex = exact_tip_spring_mass_frequencies(1.0, 2.0, 3)
    lines = [
        "For m = 1, omega_q = 2 the exact frequencies are "
        + ", ".join(f"{w:.8f}" for w in ex)
        + "; the n-mode",
        "model (cart at rest at s = 1) approaches them from above:",
        "",
        "| n | rel. error 1 | 2 | 3 |",
        "|---|---|---|---|",
    ]
    for n in (2, 4, 8, 12):
        f = frequencies(bc.System(m=1.0, omega_q=2.0, omega_p=80.0, n_modes=n), 1.0)
        w = np.sort(f.omega[np.abs(f.omega - 80) > 1e-9])[:3]
        errs = [(a - b) / b for a, b in zip(w, ex, strict=False)]
        lines.append(f"| {n} | " + " | ".join(f"{e:.2e}" for e in errs) + " |")
    return "\n".join(lines)


def chapter3_table() -> str:
    c = chapter3()
    (t1, t2), (s1, s2) = c["fig3_2_t"], c["fig3_2_s"]
    sg1, sg2 = c["fig3_2_min_sigma"]
    m0, m1 = c["fig3_4_m_range"]
    a, b = c["fig3_4_sigma_range"]
    lo, hi = c["fig3_6_sddot_range"]
    T0, T1 = c["fig3_6_travel_times"]
    mono = "rises monotonically" if c["fig3_4_sigma_increases_with_m"] else "does NOT rise"
    wq = "falls monotonically" if c["fig3_4_omega_q_decreases_with_m"] else "does NOT fall"
    return "\n".join(
        [
            "| thesis claim | beamcart measures (`summary.json` -> `chapter3`) |",
            "|---|---|",
            f"| Fig. 3.2: sigma cannot be tuned to zero | minimum sigma over omega_q in [0.5, 6]: "
            f"{sg1:.3f} at t = {t1:g} (s = {s1:.3f}), {sg2:.3f} at t = {t2:g} (s = {s2:.3f}), "
            "m = 0.1 |",
            f"| Fig. 3.4: larger m increases the minimum gap | sigma {mono} from {a:.3f} "
            f"(m = {m0:g}) to {b:.3f} (m = {m1:g}) at s = 0.9; omega_q* {wq} |",
            f"| Fig. 3.6: acceleration has very little influence | over s'' from {lo:.3g} to "
            f"{hi:.3g} (T = {T0:g}..{T1:g}) at s = 0.9, m = 0.1: omega_q* varies by "
            f"{100 * c['fig3_6_relative_spread_omega_q']:.2f} %, Omega_3 by "
            f"{100 * c['fig3_6_relative_spread_omega3']:.3f} %, sigma by "
            f"{100 * c['fig3_6_relative_spread_sigma']:.3f} % |",
        ]
    )


def tuning_cost_table() -> str:
    lines = [
        "| s | omega_q* 1-mode | omega_q* 4-mode | sigma (1-mode tuning, 4-mode model) | "
        "sigma_min (4-mode) | abs(omega_p - 2 Omega_3)/omega_p |",
        "|---|---|---|---|---|---|",
    ]
    sysm = bc.System(m=1.0, n_modes=4)
    worst = 0.0
    for s in (0.2, 0.4, 0.6, 0.8, 1.0):
        one = tune(sysm, s, 1 / 300, 0.0, "one_mode")
        four = tune(sysm, s, 1 / 300, 0.0, "n_mode")
        f = frequencies(
            dataclasses.replace(sysm, omega_q=one.omega_q, omega_p=one.omega_p), s, 1 / 300
        )
        mis = abs(one.omega_p - 2 * f.omega3) / one.omega_p
        worst = max(worst, mis)
        lines.append(
            f"| {s:g} | {one.omega_q:.6f} | {four.omega_q:.6f} | {f.sigma:.6f} | "
            f"{four.sigma:.6f} | {mis:.2e} |"
        )
    sim = {}
    for tuning in ("one_mode", "n_mode"):
        r = bc.simulate(
            bc.System(m=1.0),
            bc.Trapezoid(),
            bc.Initial(),
            controller=bc.InternalResonanceController(0.3, 0.3, tuning=tuning),
        )
        sim[tuning] = (envelope_at(r.t, r.tip, [200.0])["200"], settling_time(r.t, r.tip))
    (e1, s1), (e4, s4) = sim["one_mode"], sim["n_mode"]
    lines += [
        "",
        "The gap sigma is nearly optimal either way (the minimum is flat), but the 1:2 condition "
        "is missed by up",
        f"to {100 * worst:.1f} % mid-span. In simulation it does not matter for Set 2 (default "
        "solver settings): tip envelope at",
        f"t = 200 is {e1:.3g} (one-mode tuning) and {e4:.3g} (four-mode); 5 % settling at "
        f"t = {s1:.2f} and {s4:.2f}.",
    ]
    return "\n".join(lines)


def _tuning_ranges() -> tuple[float, float, float, float]:
    sysm = bc.System(m=1.0)
    motion = bc.Trapezoid()
    tuned = [tune(sysm, *motion(t)) for t in np.linspace(0, 400, 41)]
    wq = [x.omega_q for x in tuned]
    wp = [x.omega_p for x in tuned]
    return min(wq), max(wq), min(wp), max(wp)


def detuning_text() -> str:
    q0, q1, p0, p1 = _tuning_ranges()
    ts, w = detuned_alternatives.path_frequencies(12.0, 8.0, 801)
    sums = [(n, t) for n, t in detuned_alternatives.crossings(12.0, 8.0) if "+" in n]
    name, tc = sums[0]
    i = int(np.argmin(np.abs(ts - tc)))
    a, b = (1 + "abc".index(ch) for ch in re.findall(r"Omega_([abc])", name))
    und = bc.simulate(
        bc.System(m=1.0, omega_p=12.0, omega_q=8.0), bc.Trapezoid(), bc.Initial(), sample_dt=0.05
    )
    return "\n".join(
        [
            "The thesis gives no values. Fixed springs must be far from the tuning curves (for "
            f"m = 1 along the trapezoid, omega_q* in [{q0:.3f}, {q1:.3f}], omega_p* = 2 Omega_3 in "
            f"[{p0:.3f}, {p1:.3f}]). A moving cart sweeps the frequencies, so sums and differences "
            "of mode frequencies cross almost any fixed omega_p somewhere on the path: the first "
            f"choice, omega_p = 12, omega_q = 8, crosses the sum-type combination resonance "
            f"`{name}` ({w[i, a]:.2f} + {w[i, b]:.2f}) at t = {tc:.1f} "
            f"(s = {bc.Trapezoid()(tc)[0]:.2f}), and p grows from 1e-5 to "
            f"{np.max(np.abs(und.p)):.1e}. (Omega_a < Omega_b < Omega_c are the three lowest "
            "frequencies other than the p mode's Omega_1, from `examples/detuned_alternatives.py`.)"
            " We therefore simulated a grid and took the quietest (set 1 initial values, no "
            "damping, default solver settings, samples every 0.05):",
        ]
    )


def detuned_choice_table() -> str:
    lines = ["| omega_p | omega_q | max abs q | max abs p |", "|---|---|---|---|"]
    rows = []
    for wp in (6, 9, 12, 15, 18, 24):
        for wq in (6, 8, 10, 12, 16, 20):
            r = bc.simulate(
                bc.System(m=1.0, omega_p=wp, omega_q=wq),
                bc.Trapezoid(),
                bc.Initial(),
                sample_dt=0.05,
            )
            rows.append((float(np.max(np.abs(r.q))), float(np.max(np.abs(r.p))), wp, wq))
    rows.sort(key=lambda x: x[0] * x[1])
    for q, p, wp, wq in rows[:5] + [x for x in rows if (x[2], x[3]) == (12, 8)]:
        lines.append(f"| {wp} | {wq} | {q:.2e} | {p:.2e} |")
    q, p, wp, wq = rows[0]
    lines += [
        "",
        f"**Chosen: omega_p = {wp}, omega_q = {wq}** (`System` defaults, "
        "`examples/nonresonant.toml`). The mass then barely moves (q <= "
        f"{q:.1e}, p <= {p:.1e} against a 0.1 tip), as the thesis describes for Fig. 4.2.",
    ]
    return "\n".join(lines)


def control_resonances_text() -> str:
    mg = detuned_alternatives.margins(24.0, 20.0)
    cr = detuned_alternatives.crossings(24.0, 20.0)
    return "\n".join(
        [
            "**The chosen control is not resonance-free either.** The project's own diagnostic "
            "(`detuned_alternatives.margins`: the closest relative distance of Omega_1 to a "
            "resonance condition on an 81-point path) puts omega_p = 24, omega_q = 20 "
            f"{100 * mg['combination']:.1f} % from the combination resonance "
            f"`{mg['combination_name']}` and {100 * mg['1:2']:.1f} % from the 1:2 resonance "
            f"`{mg['1:2_name']}`. On an 801-point path it crosses {len(cr)} resonance conditions:",
            "",
            detuned_alternatives.crossings_text(24.0, 20.0),
            "",
            "The mass still barely moves (table above), so these crossings are brief and weak; "
            "but on a sweeping path every fixed choice crosses some, and the suppression claim "
            "must not hinge on one control: section 7 measures it against four other detuned "
            "choices.",
        ]
    )


@cache
def _chapter4() -> tuple[dict[str, bc.Result], dict[str, Any], dict[str, Any]]:
    results, cases, _captions = run_cases(Settings.for_mode(False))
    return results, cases, suppression_summary(results, cases)


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def chapter4_table() -> str:
    results, cases, _sup = _chapter4()
    c = cases
    nr, s1, s2, s3, s4 = (c[k] for k in ("nonresonant", "set1", "set2", "set3", "set4"))
    sp1, sp3 = s1["spectral"], s3["spectral"]
    f1, f3 = sp1["even_harmonic_power_fraction"], sp3["even_harmonic_power_fraction"]
    r_nr = results["nonresonant"]
    env0 = float(envelope(r_nr.t, r_nr.tip)[0])
    tr1, tr3 = s1["energy_first_10pct"], s3["energy_first_10pct"]
    r2, r4 = results["set2"], results["set4"]
    ps = metrics.quasi_static_p(r2)[-1]
    tq = s4["q"]["settling_time"]
    s_at = float(r4.motion(tq)[0])
    phi = float(cantilever(4).values(s_at)[0])
    beam4 = float(np.max(metrics.energy_partition(r4)["beam_of_initial"]))
    p4 = float(np.max(metrics.energy_partition(r4)["p_of_initial"]))
    floor = s4["noise_floor"]["amplitude"]
    w3lo, w3hi = sp1["omega3_range"]
    (b2lo, b2hi), (b3lo, b3hi) = sp1["beam_bands"]

    def t10(x: float | None) -> str:
        return "never" if x is None else f"{x:.1f}"

    return "\n".join(
        [
            "| thesis (figure, text) | beamcart | agrees? |",
            "|---|---|---|",
            "| Fig. 4.2: away from internal resonance the mass barely moves | max abs p = "
            f"{nr['p']['max_abs']:.1e}, max abs q = {nr['q']['max_abs']:.1e}; tip envelope "
            f"{env0:.3f} -> {nr['tip']['envelope']['400']:.3f} at t = 400 | yes |",
            "| Fig. 4.3: tuned, energy goes beam -> q -> p and back | first time each holds "
            f"10 % of E(0): beam {t10(tr1['beam'])}, q {t10(tr1['q'])}, p {t10(tr1['p'])}; q "
            f"reaches {s1['q']['max_abs']:.3f}, p {s1['p']['max_abs']:.3f} | yes (order and "
            "exchange) |",
            "| Fig. 4.4: p's peaks near even multiples of Omega_3, the beam's near odd ones | of "
            "the power near multiples k Omega_3(t) (k <= 8, +-0.25 Omega_3, local Omega_3 from "
            f"the schedule, per spectrogram slice): p {_pct(f1['p'])} at even k; tip "
            f"{_pct(1 - f1['tip'])} and q {_pct(1 - f1['q'])} at odd k | yes |",
            "| Fig. 4.4: peaks are broad because the system is time-varying | whole-record PSD "
            f"({sp1['psd_segments']} Welch segments of {sp1['psd_nperseg']} points at dt "
            f"{spectral.THESIS_DT:g}, resolution {sp1['psd_resolution']:.3f} rad): lines "
            f"smeared over the sweep of Omega_3 from {w3hi:.2f} to {w3lo:.2f}, so `summary.json` "
            "labels no whole-record peak by a harmonic (only peaks above "
            f"{sp1['peak_threshold']:g} of the largest are listed); beam modes 2, 3 sweep "
            f"{b2lo:.2f}-{b2hi:.2f} and {b3lo:.2f}-{b3hi:.2f} | yes |",
            "| Figs. 4.5-4.10: frequencies change as the cart moves, side bands separate | "
            f"spectrograms show the Omega_2/Omega_3 branches diverging from {w3hi:.2f} after "
            "t ~ 100 and their harmonics (Figs. 4.9, 4.10 overlay Omega_3(t), Omega_2(t), "
            "2 Omega_3(t)) | yes (qualitative) |",
            "| Fig. 4.11: q excited, energy goes q -> beam and p -> back to q | first 10 % of "
            f"E(0): q {t10(tr3['q'])}, beam {t10(tr3['beam'])}, p {t10(tr3['p'])} | yes |",
            "| Fig. 4.12: weak high-frequency content when q is excited | the tip's harmonic "
            f"power is {100 * (1 - f3['tip']):.0f} % odd (set 3) vs {100 * (1 - f1['tip']):.0f} % "
            "(set 1); fewer high harmonics visible in Figs. 4.13-4.15 | yes (qualitative) |",
            "| Fig. 4.16: tuned + damped (Set 2) suppresses beam and mass quickly | tip envelope "
            f"{s2['tip']['envelope']['100']:.3f} at t = 100, {s2['tip']['envelope']['200']:.1e} "
            f"at t = 200; 5 % settling at t = {s2['tip']['settling_time']:.1f}; residual "
            f"vibration E_vib(400)/E_vib(0) = {s2['energy']['final_over_initial']:.1e} | yes |",
            f"| Fig. 4.21: Set 4 suppresses quickly | q settles (5 %) at t = {tq:.1f}, with the "
            f"cart still at the root (s = {s_at:.4f}, phi_1(s) = {phi:.1e}): q's own damper "
            "(K_dq = 0.9) removes the energy, not a transfer to the beam; beam and p never hold "
            f"more than {max(beam4, p4):.0e} of E(0); tip envelope at t = 200 below the noise "
            f"floor {floor:.0e} "
            "| yes, but not by internal resonance (see below) |",
            "| Central claim: tuned + damped beats the same damping detuned | see section 7 | "
            "yes, against five detuned controls |",
            "",
            "**Residual vibration is measured about the quasi-static equilibrium.** "
            "`summary.json` -> `energy` is E_vib (`beamcart.metrics.vibration_energy`): the energy "
            "of the motion about p_s = p_e - s''/(omega_p^2 - K_p), q = q_e, alpha = 0. For Set 2 "
            f"E_vib(400)/E_vib(0) = {s2['energy']['final_over_initial']:.1e}, above its noise "
            f"floor ((10 atol / initial amplitude)^2 = {s2['energy']['noise_floor_ratio']:.0e}): "
            "what is "
            "left is the p oscillator lagging its slowly moving equilibrium and ringing from the "
            "jerk at t = 300. The total energy ratio E(400)/E(0) = "
            f"{s2['energy_total_effective']['final_over_initial']:.1e} that earlier versions "
            "quoted as residual vibration is the spring energy of the mass's static offset "
            f"p_s = {ps:.2e} under the deceleration: it is the same for Set 4 (E(400) = "
            f"{s4['energy_total_effective']['final']:.3e} in both) and for any damping that has "
            "removed the vibration. `summary.json` keeps it, named for what it is, as "
            "`energy_total_effective`.",
            "",
            "**What Set 4 shows, and what it does not.** Its q excitation dies within "
            f"t = {tq:.1f} in q's own damper (K_dq = 0.9), while the cart is still at the root "
            f"(s = {s_at:.4f}), where the mass hardly couples to the beam "
            f"(phi_1(s) = {phi:.1e}; phi(0) = 0). No energy moves to the beam or to p: neither "
            f"ever holds more than {max(beam4, p4):.0e} of E(0). So Set 4 shows that a damper on "
            "the excited coordinate works; it does not test suppression by internal resonance. (A "
            "share of the current total energy, the earlier definition of the transfer times, "
            "reported a spurious transfer to the beam once q's energy had decayed; the shares are "
            "now thresholded against E(0).)",
        ]
    )


def suppression_table() -> str:
    _results, _cases, sup = _chapter4()

    def ratio(cmp: dict[str, Any]) -> str:
        if cmp["at_noise_floor"]:
            return f">= {cmp['lower_bound']:.1e} (tuned below the floor {cmp['noise_floor']:.0e})"
        return f"{cmp['ratio']:.3g}"

    def settle(x: float | None) -> str:
        return "never (within 400)" if x is None else f"{x:.1f}"

    lines = [
        "| formulation | tip env. ratio detuned/tuned, t = 200 | t = 400 | settling tuned | "
        "settling detuned | E_vib(400)/E_vib(0) tuned | detuned |",
        "|---|---|---|---|---|---|---|",
    ]
    for form, s in sup.items():
        lines.append(
            f"| {form} | {ratio(s['tip_envelope']['200'])} | {ratio(s['tip_envelope']['400'])} | "
            f"{settle(s['settling_time_tuned'])} | {settle(s['settling_time_detuned'])} | "
            f"{s['vibration_energy_final_over_initial_tuned']:.1e} | "
            f"{s['vibration_energy_final_over_initial_detuned']:.2f} |"
        )
    lag = sup["lagrangian"]["tip_envelope"]["200"]["tuned"]
    the = sup["thesis"]["tip_envelope"]["200"]["tuned"]
    floor = sup["lagrangian"]["noise_floor"]
    lines += [
        "",
        f"At t = 400 the tuned tip envelope is below the integration's noise floor "
        f"(10 atol = {floor:.0e}), so that",
        "ratio is only a lower bound, detuned / floor. The claim holds in both formulations; "
        "their difference (the",
        f"missing slope-variation terms) changes the tuned envelope at t = 200 by "
        f"{100 * abs(the / lag - 1):.0f} % and not the conclusion.",
    ]
    return "\n".join(lines)


def adiabatic_text() -> str:
    sysm = bc.System(m=1.0, omega_p=24.0, omega_q=20.0)
    r = bc.simulate(sysm, bc.Trapezoid(), bc.Initial())
    w0 = frequencies(sysm, 0.0).omega3
    w1 = frequencies(sysm, 1.0).omega3
    e = metrics.vibration_energy(r)
    return (
        "* **Undamped runs lose energy with no damping at all.** The non-resonant run ends with\n"
        f"  E_vib(400)/E_vib(0) = {e[-1] / e[0]:.4f}. This is the adiabatic invariant E/omega of "
        "a slowly varying oscillator: the\n"
        f"  beam-mode frequency falls from {w0:.4f} (mass at the root) to {w1:.4f} (mass at the "
        f"tip), ratio {w1 / w0:.4f},\n"
        "  equal to four digits. The drive does negative work on the beam as the mass moves out, "
        "a check of the\n"
        "  energy bookkeeping along a moving traverse."
    )


def energy_drift_text() -> str:
    drift: dict[str, list[float]] = {"lagrangian": [], "thesis": []}
    for form, _n, _tip, _s, _steps, d in energy_drift.drift_runs():
        drift[form].append(d)
    lo, hi = min(drift["thesis"]), max(drift["thesis"])
    worst = max(drift["lagrangian"])
    return (
        "Energy is conserved by the Lagrangian formulation with the cart at rest (max abs(E - "
        f"E0)/E0 <= {worst:.0e} over 100 time units, the cases of `examples/energy_drift.py`) "
        f"and not by the printed one ({100 * lo:.0f}-{100 * hi:.0f} %)."
    )


def alternatives_table() -> str:
    return detuned_alternatives.table()


class _Flipped:
    """The clamped-free modes with every other sign flipped, as a plain object (a second basis)."""

    def __init__(self, n: int) -> None:
        self.inner = bc.cantilever(n)
        self.sign = np.array([(-1.0) ** i for i in range(n)])

    @property
    def n(self) -> int:
        return self.inner.n

    def eval(self, x: Any, derivative: int = 0) -> np.ndarray:
        return self.inner.eval(x, derivative) * self.sign

    def stiffness(self) -> np.ndarray:
        return self.inner.k**4


def _agreement(d: float, rtol: float) -> str:
    """A relative deviation between two integrations; below rtol it is noise, so give the bound."""
    return f"< {rtol:g} (rtol: agreement at the noise floor)" if d < rtol else f"{d:.1e}"


def _about(count: int) -> str:
    """A step count to two digits, ``4596 -> "4.6e3"``: its last digits depend on rounding."""
    mant, exp = f"{count:.1e}".split("e")
    return f"{mant}e{int(exp)}"


def seams_table() -> str:
    """The plug-in points of issue #9 measured: each against the path it generalises."""
    from beamcart.model.basis import tabulate

    rows = ["| seam | check | measured |", "|---|---|---|"]
    b16 = bc.cantilever(16)
    x = np.random.default_rng(1).uniform(0, 1, 2000)
    errs = []
    for pieces in (1024, 2048):
        tab = tabulate(_Flipped(16), pieces)
        errs.append(
            [
                float(
                    np.max(
                        np.abs(tab.eval(x, d) * _Flipped(16).sign - b16.eval(x, d))
                        / np.max(np.abs(b16.eval(x, d)), axis=0)
                    )
                )
                for d in (0, 1, 2)
            ]
        )
    (v1, s1, c1), (_, _, c2) = errs
    rows.append(
        "| tabulated basis (16 clamped-free modes as a plain object) | largest error of phi, phi', "
        "phi'' relative to each mode's largest value, 1024 pieces (curvature with 2048) | "
        f"{v1:.1e}, {s1:.1e}, {c1:.1e} ({c2:.1e}) |"
    )
    system = bc.System(m=1.0, n_modes=4)
    motion = bc.Trapezoid(t1=10, t2=20, t3=30)
    kw: dict[str, Any] = dict(
        t_end=30.0, controller=bc.ConstantGains(kdp=0.3, kdq=0.3), rtol=1e-10, atol=1e-13
    )
    ref = bc.simulate(system, motion, **kw)
    alt = bc.simulate(system, motion, basis=_Flipped(4), **kw)
    dev = float(np.max(np.abs(alt.tip - ref.tip)) / np.max(np.abs(ref.tip)))
    rows.append(
        "| basis seam in a simulation | tip through the tabulated path vs the closed form, "
        f"rtol 1e-10, relative to the tip amplitude | {_agreement(dev, 1e-10)} |"
    )
    g = bc.Gains(kp=3.0, kq=1.0, kdp=0.3, kdq=0.2)
    plant = bc.System(m=1.0, omega_p=12.0, omega_q=8.0)
    mot = bc.Trapezoid(t1=20, t2=60, t3=80)
    kw2: dict[str, Any] = dict(t_end=80.0, rtol=1e-9, atol=1e-12)

    class Hold:
        dt_c = 0.5

        def update(self, m: bc.Measurement) -> bc.Gains:
            return g

        def to_dict(self) -> dict[str, Any]:
            return {"kind": "hold"}

    sched = bc.simulate(
        plant, mot, controller=bc.ConstantGains(kp=3, kq=1, kdp=0.3, kdq=0.2), **kw2
    )
    for backend in ("fast", "scipy"):
        zoh = bc.simulate(plant, mot, controller=Hold(), backend=backend, **kw2)
        d = float(np.max(np.abs(zoh.tip - sched.tip)) / np.max(np.abs(sched.tip)))
        rows.append(
            f"| sampled-data controller ({backend}) | constant gains every 0.5 vs the same gains "
            f"as a schedule, tip, relative, rtol 1e-9 | {_agreement(d, 1e-9)} "
            f"(about {_about(zoh.stats.steps)} vs {_about(sched.stats.steps)} steps) |"
        )
    ir = bc.InternalResonanceController(kdp=0.3, kdq=0.3)
    a = bc.simulate(system, mot, controller=ir, t_end=80.0)
    b = bc.simulate(system, mot, controller=dataclasses.replace(ir, model=system), t_end=80.0)
    same = bool(np.array_equal(a.y, b.y))
    rows.append(
        "| plant vs model | `model` equal to the plant vs no model: states identical to the last "
        f"digit | {'yes' if same else 'NO'} |"
    )
    stiff = dataclasses.replace(system, stiffness_scale=1.1)
    c = bc.simulate(stiff, mot, controller=dataclasses.replace(ir, model=system), t_end=80.0)
    own = bc.simulate(stiff, mot, controller=ir, t_end=80.0)
    rows.append(
        "| plant vs model | EI 10 % stiffer than the model: schedule unchanged, largest tip "
        f"change | {'unchanged' if np.array_equal(c.gains['kq'], a.gains['kq']) else 'CHANGED'}, "
        f"{float(np.max(np.abs(c.tip - a.tip))):.2e} (tuned to the true plant: K_q differs by "
        f"up to {float(np.max(np.abs(own.gains['kq'] - c.gains['kq']))):.3g}) |"
    )
    for method in ("RK45", "RKF45", "DOP853"):
        kw3: dict[str, Any] = dict(
            t_end=60.0, rtol=1e-8, atol=1e-12, controller=bc.ConstantGains(kdp=0.3, kdq=0.3)
        )
        f = bc.simulate(plant, motion, backend="fast", method=method, **kw3)
        r = bc.simulate(plant, motion, backend="scipy", method=method, **kw3)
        d = float(np.max(np.abs(f.tip - r.tip)) / np.max(np.abs(r.tip)))
        # RK45 and RKF45 take the very same steps as SciPy; DOP853's counts differ by a few
        # (its error estimate is a difference of two nearly equal sums, where rounding decides
        # a few accepts), and by how many depends on the platform's rounding: quoted as such
        same = f.stats.steps == r.stats.steps
        steps = (
            f"{f.stats.steps} vs {r.stats.steps}"
            if same
            else (
                f"about {_about(f.stats.steps)} vs {_about(r.stats.steps)} (rounding decides a few)"
            )
        )
        rows.append(
            f"| tableau as data: {method} | compiled loop vs SciPy, same tableau: tip, relative; "
            f"accepted steps | {_agreement(d, 1e-8)}; {steps} |"
        )
    return "\n".join(rows)


@dataclass(frozen=True)
class Block:
    """One generated block of docs/validation.md."""

    make: Callable[[], str]
    slow: bool = False


BLOCKS: dict[str, Block] = {
    "basis": Block(basis_table),
    "energy_drift": Block(energy_drift_text, slow=True),
    "point_mass": Block(point_mass_tables),
    "spring_mass": Block(spring_mass_table),
    "chapter3": Block(chapter3_table),
    "tuning_cost": Block(tuning_cost_table),
    "detuning": Block(detuning_text),
    "detuned_grid": Block(detuned_choice_table, slow=True),
    "control_resonances": Block(control_resonances_text),
    "chapter4": Block(chapter4_table),
    "suppression": Block(suppression_table),
    "alternatives": Block(alternatives_table),
    "adiabatic": Block(adiabatic_text),
    "seams": Block(seams_table),
}


# ------------------------------------------------------------------ the page and its blocks
def doc_block(name: str, text: str | None = None) -> str:
    """Return the text of block ``name`` in the page (``text``, default docs/validation.md)."""
    return docblocks.read_block(DOC, name, text)


def write_block(name: str, body: str) -> None:
    """Replace block ``name`` of docs/validation.md with ``body``."""
    docblocks.write_block(DOC, name, body)


def compare(doc: str, fresh: str) -> list[str]:
    """Differences between a block as quoted and a fresh one (:func:`docblocks.compare`)."""
    return docblocks.compare(doc, fresh)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=None, help="block names (default all)")
    ap.add_argument("--write", action="store_true", help="rewrite the blocks in the page")
    ap.add_argument("--check", action="store_true", help="compare the page with a fresh run")
    ap.add_argument("--fast", action="store_true", help="skip the slow blocks")
    args = ap.parse_args(argv)
    names = args.only or list(BLOCKS)
    status = 0
    for name in names:
        block = BLOCKS[name]
        if args.fast and block.slow:
            continue
        body = block.make()
        if args.write:
            write_block(name, body)
        elif args.check:
            problems = compare(doc_block(name), body)
            for p in problems:
                print(f"{name}: {p}")
            status |= bool(problems)
        else:
            print(f"<!-- generated:{name} -->\n{body}\n<!-- /generated:{name} -->\n")
    return status


if __name__ == "__main__":
    raise SystemExit(main())
