"""The thesis reproduction: every case of Table 4.1, every figure of chapters 3 and 4.

``reproduce(out_dir, quick)`` writes ``fig3_1.png`` ... ``fig4_25.png`` (numbered as in the
thesis), a few extra figures (``extra_*.png``), ``summary.json`` (per case: solver stats, max
amplitudes, envelopes, settling times; the suppression ratios; the spectral checks) and
``report.html`` (self-contained). ``quick`` keeps every figure and case but uses shorter FFTs
and the default tolerance; the full mode resamples to the thesis's step (0.00529) and uses its
32768-point FFTs at rtol 1e-10.

Choices the thesis leaves open (documented in ``docs/validation.md``):

* the trapezoid t1 = 100, t2 = 300, t3 = 400 (SYSTEM.md sec. 3);
* the non-resonant case uses fixed omega_p = 24, omega_q = 20, well above the m = 1 tuning curves
  (omega_q* <= 3.52, 2 Omega_3 <= 7.04 along the path) and the quietest of a simulated grid
  (with 12, 8 the cart passes a sum-type combination resonance Omega_1 = Omega_3 + Omega_2 at
  t ~ 217);
* tuning on the one-mode model, as the thesis; the controller schedules the gains every 2 time
  units with splines;
* Chapter 3 figures use m = 0.1, Chapter 4 m = 1 (as the thesis).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import metrics, plots, spectral
from .config import RunConfig
from .control import ConstantGains, InternalResonanceController
from .fileio import write_json
from .integrate import SolverOptions
from .linear import frequencies
from .motion import ConstantDeceleration, Trapezoid
from .params import Initial, System
from .result import Result
from .tuning import (
    sweep_acceleration,
    sweep_mass,
    sweep_omega_q,
    tuning_curve,
)

__all__ = ["CASES", "Case", "reproduce"]

DETUNED = {"omega_p": 24.0, "omega_q": 20.0}


@dataclass(frozen=True)
class Case:
    """One simulated case: its config and the thesis figures it feeds."""

    name: str
    title: str
    tuned: bool
    kdp: float
    kdq: float
    initial: Initial
    figures: tuple[str, ...]  # response, psd, spectrogram p, q, tip, [zoom q, zoom tip]
    formulation: str = "lagrangian"

    def config(self, solver: SolverOptions) -> RunConfig:
        """Build the run config of this case.

        The system is that of Chapter 4 (``m = 1``, 4 modes, this case's formulation) with the
        detuned passive springs :data:`DETUNED`, the default :class:`Trapezoid` traverse and this
        case's initial values. A tuned case gets an :class:`InternalResonanceController`, the
        others :class:`ConstantGains`, both with this case's velocity gains.

        Parameters
        ----------
        solver : SolverOptions
            Solver settings of the reproduction mode.

        Returns
        -------
        RunConfig
        """
        ctl: Any = (
            InternalResonanceController(self.kdp, self.kdq)
            if self.tuned
            else ConstantGains(kdp=self.kdp, kdq=self.kdq)
        )
        return RunConfig(
            System(m=1.0, n_modes=4, formulation=self.formulation, **DETUNED),
            Trapezoid(),
            self.initial,
            ctl,
            solver,
        )


_BEAM = Initial(tip=0.1, p=1e-5, q=1e-5)
_QEXC = Initial(tip=1e-5, p=1e-5, q=0.1)
CASES: tuple[Case, ...] = (
    Case("nonresonant", "Set 1 away from internal resonance", False, 0.0, 0.0, _BEAM, ("fig4_2",)),
    Case(
        "set1",
        "Set 1: tuned, undamped",
        True,
        0.0,
        0.0,
        _BEAM,
        ("fig4_3", "fig4_4", "fig4_5", "fig4_7", "fig4_8", "fig4_9", "fig4_10"),
    ),
    Case(
        "set3",
        "Set 3: q excited, tuned, undamped",
        True,
        0.0,
        0.0,
        _QEXC,
        ("fig4_11", "fig4_12", "fig4_13", "fig4_14", "fig4_15"),
    ),
    Case(
        "set2",
        "Set 2: tuned, damped (K_dp = K_dq = 0.3)",
        True,
        0.3,
        0.3,
        _BEAM,
        ("fig4_16", "fig4_17", "fig4_18", "fig4_19", "fig4_20"),
    ),
    Case(
        "set4",
        "Set 4: q excited, tuned, damped (K_dp = 0.3, K_dq = 0.9)",
        True,
        0.3,
        0.9,
        _QEXC,
        ("fig4_21", "fig4_22", "fig4_23", "fig4_24", "fig4_25"),
    ),
    Case(
        "set2_detuned",
        "Set 2's damping without tuning (control case)",
        False,
        0.3,
        0.3,
        _BEAM,
        ("extra_set2_detuned",),
    ),
    Case("set2_thesis", "Set 2, printed ('thesis') equations", True, 0.3, 0.3, _BEAM, (), "thesis"),
    Case(
        "set2_detuned_thesis",
        "Set 2 detuned, printed ('thesis') equations",
        False,
        0.3,
        0.3,
        _BEAM,
        (),
        "thesis",
    ),
)


@dataclass(frozen=True)
class Settings:
    """Numerical settings of one reproduction mode."""

    rtol: float
    atol: float
    sample_dt: float
    fft_dt: float  # resampling step for the PSD
    nfft: int
    spec_nperseg: int  # spectrogram segment (samples at sample_dt)

    @classmethod
    def for_mode(cls, quick: bool) -> Settings:
        """Return the settings of the quick or the full reproduction.

        Parameters
        ----------
        quick : bool
            True: ``rtol = 1e-8``, ``sample_dt = 0.01`` and an 8192-point FFT; False: tighter
            tolerances (``rtol = 1e-10``), ``sample_dt = 0.005`` and the thesis's FFT step and
            length (:data:`beamcart.spectral.THESIS_DT`, :data:`beamcart.spectral.THESIS_NFFT`).

        Returns
        -------
        Settings
        """
        if quick:
            return cls(
                rtol=1e-8, atol=1e-11, sample_dt=0.01, fft_dt=0.01, nfft=8192, spec_nperseg=2048
            )
        return cls(
            rtol=1e-10,
            atol=1e-13,
            sample_dt=0.005,
            fft_dt=spectral.THESIS_DT,
            nfft=spectral.THESIS_NFFT,
            spec_nperseg=4096,
        )


CAPTIONS: dict[str, str] = {
    "fig3_1": "Prescribed cart motion (trapezoid t1 = 100, t2 = 300, t3 = 400): speed, position.",
    "fig3_2": "Omega_2 and Omega_3 against omega_q at t = 150 and 350 (m = 0.1): the pair veers; "
    "the gap has a smooth interior minimum and never closes.",
    "fig3_3": "Tuning along the trapezoid (m = 0.1): omega_q*, the tuned Omega_2, Omega_3 and the "
    "minimum gap sigma against s.",
    "fig3_4": "Tuning against the mass ratio m at s = 0.9: larger m lowers omega_q* and widens the "
    "minimum gap.",
    "fig3_5": "Constant-deceleration motion (T = 400), used to study the effect of s''.",
    "fig3_6": "Tuning against s'' at s = 0.9 (m = 0.1, travel times 7..407): almost no influence.",
    "fig3_7": "Control logic: tuning sets position gains K_p, K_q; velocity gains add damping.",
    "fig4_1": "Prescribed cart motion for all Chapter 4 simulations (same as Fig. 3.1).",
    "fig4_6": "Grey level of the spectrograms: dark is high power (log scale).",
    "extra_suppression": "Tip envelopes: tuned + damped (set 2) against the same damping detuned, "
    "and the undamped cases, on a log scale.",
    "extra_energy_set1": "Energy in beam, q and p over time for set 1: it moves back and forth "
    "between the subsystems under internal resonance.",
    "extra_energy_set2": "Energy in beam, q and p for set 2: with damping the exchanged energy is "
    "dissipated in the mass.",
}


def _case_caption(case: Case, kind: str) -> str:
    what = {
        "response": "time response (a) p, (b) q, (c) tip deflection",
        "psd": "power spectra (mean squared amplitude, Welch, Hann) of p, q and the tip; "
        "dotted lines: multiples of the record-averaged Omega_3",
        "spec_p": "spectrogram of p",
        "spec_q": "spectrogram of q",
        "spec_tip": "spectrogram of the tip deflection",
        "zoom_q": "magnified spectrogram of q (fundamental band)",
        "zoom_tip": "magnified spectrogram of the tip deflection (fundamental band)",
    }[kind]
    return f"{case.title}: {what}."


def _save(fig: Any, out: Path, name: str, written: list[str]) -> None:
    import matplotlib.pyplot as plt

    from .version import __version__

    fig.savefig(
        out / f"{name}.png",
        dpi=100,
        metadata={
            "Software": f"beamcart {__version__}",
            "Description": f"thesis reproduction figure {name}; rerun: beamcart "
            "reproduce (see summary.json)",
        },
    )
    plt.close(fig)
    written.append(name)


def _chapter3(out: Path, written: list[str]) -> dict[str, Any]:
    sys01 = System(m=0.1)
    trap = Trapezoid()
    _save(
        plots.motion_plot(trap, 420, title="Fig. 3.1 prescribed cart motion"),
        out,
        "fig3_1",
        written,
    )
    sweeps = []
    for t in (150.0, 350.0):
        s, sd, sdd = trap(t)
        sweeps.append(
            sweep_omega_q(
                sys01,
                np.linspace(0.5, 6.0, 300),
                s,
                sd,
                sdd,
                label=f"t = {t:g} (s = {s:.3f}), m = 0.1",
            )
        )
    _save(plots.omega_sweep_plot(sweeps, title="Fig. 3.2"), out, "fig3_2", written)
    c33 = tuning_curve(sys01, trap, np.linspace(0, 400, 201))
    _save(
        plots.tuning_plot(c33, coord="s", title="Fig. 3.3 tuning along the path, m = 0.1"),
        out,
        "fig3_3",
        written,
    )
    c34 = sweep_mass(System(), np.linspace(0.01, 2.0, 100), s=0.9, sdot=1 / 300)
    _save(plots.tuning_plot(c34, title="Fig. 3.4 tuning vs m at s = 0.9"), out, "fig3_4", written)
    _save(
        plots.motion_plot(
            ConstantDeceleration(T=400), 400, title="Fig. 3.5 constant deceleration (T = 400)"
        ),
        out,
        "fig3_5",
        written,
    )
    T = np.linspace(7, 407, 81)
    c36 = sweep_acceleration(sys01, T, s=0.9)
    _save(
        plots.tuning_plot(c36, title="Fig. 3.6 tuning vs s'' at s = 0.9, m = 0.1"),
        out,
        "fig3_6",
        written,
    )
    _save(plots.control_diagram_plot(), out, "fig3_7", written)
    # claims of sec. 3.2, measured
    rel = float(np.ptp(c36.omega_q) / np.mean(c36.omega_q))
    return {
        "fig3_2_min_sigma": [float(sw.sigma.min()) for sw in sweeps],
        "fig3_4_sigma_increases_with_m": bool(np.all(np.diff(c34.sigma) > 0)),
        "fig3_4_sigma_range": [float(c34.sigma[0]), float(c34.sigma[-1])],
        "fig3_6_relative_spread_omega_q": rel,
        "fig3_6_relative_spread_omega3": float(np.ptp(c36.omega3) / np.mean(c36.omega3)),
        "fig3_6_relative_spread_sigma": float(np.ptp(c36.sigma) / np.mean(c36.sigma)),
        "fig3_6_sddot_range": [float(c36.x.min()), float(c36.x.max())],
    }


def _omega3_path(cfg: RunConfig, t: np.ndarray) -> np.ndarray:
    """Omega_3(t) of the tuned system along the path (the schedule's target)."""
    return tuning_curve(cfg.system, cfg.motion, t).omega3


def _spectral(
    case: Case, cfg: RunConfig, r: Result, st: Settings, out: Path, written: list[str]
) -> dict[str, Any]:
    sigs = [("p", r.p), ("q", r.q), ("tip", r.tip)]
    if st.fft_dt != st.sample_dt:
        rs = [(n, *spectral.resample(r.t, x, st.fft_dt)) for n, x in sigs]
    else:
        rs = [(n, r.t, x) for n, x in sigs]
    specs = [(n, spectral.psd(t, x, nperseg=st.nfft)) for n, t, x in rs]
    t_avg = np.linspace(0, r.t[-1], 401)
    w3_path = _omega3_path(cfg, t_avg)
    w3_mean = float(np.mean(w3_path))
    beam = frequencies(dataclasses.replace(cfg.system, omega_q=1e3, omega_p=2e3), 0.5).omega
    beam = beam[beam < 500]  # beam-dominated modes (spring frequencies moved out of the way)
    names = case.figures
    _save(
        plots.psd_plot(
            [(f"({'abc'[i]}) {n}", s) for i, (n, s) in enumerate(specs)],
            omega3=w3_mean,
            beam=beam[1:3],
            title=f"Fig. {names[1][3:].replace('_', '.')}: {case.title}; "
            f"mean Omega_3 = {w3_mean:.3f}",
        ),
        out,
        names[1],
        written,
    )
    sgs = {}
    for (n, x), fig_name in zip(sigs, names[2:5], strict=True):
        sg = spectral.spectrogram(r.t, x, nperseg=st.spec_nperseg)
        sgs[n] = sg
        _save(
            plots.spectrogram_plot(
                sg.band(0, 70),
                title=f"Fig. {fig_name[3:].replace('_', '.')}: spectrogram of {n}, {case.title}",
            ),
            out,
            fig_name,
            written,
        )
    for n, fig_name in zip(("q", "tip"), names[5:7], strict=False):
        _save(
            plots.spectrogram_plot(
                sgs[n].band(0, 10),
                title=f"Fig. {fig_name[3:].replace('_', '.')}"
                f": magnified spectrogram of {n}, {case.title}",
            ),
            out,
            fig_name,
            written,
        )
    w3_slices = _omega3_path(cfg, sgs["p"].t)
    frac = {
        n: spectral.harmonic_fractions(sgs[n], w3_slices)["record_even_fraction"]
        for n in ("p", "q", "tip")
    }
    peaks = {n: spectral.label_peaks(s, w3_mean, beam, count=8) for n, s in specs}
    return {
        "omega3_mean": w3_mean,
        "psd_resolution": specs[0][1].resolution,
        "psd_segments": specs[0][1].segments,
        "psd_nperseg": specs[0][1].nperseg,
        "even_harmonic_power_fraction": frac,
        "peaks": peaks,
    }


def reproduce(
    out_dir: str | Path, quick: bool = False, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Run every case and write every figure, ``summary.json`` and ``report.html`` into ``out_dir``.

    ``out_dir`` must exist; the CLI builds it in a temporary folder and moves it into place.
    """
    from .report import write_report

    out = Path(out_dir)
    st = Settings.for_mode(quick)
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    written: list[str] = []
    say("chapter 3: tuning curves")
    ch3 = _chapter3(out, written)
    _save(
        plots.motion_plot(Trapezoid(), 420, title="Fig. 4.1 prescribed cart motion"),
        out,
        "fig4_1",
        written,
    )
    _save(plots.greyscale_plot(), out, "fig4_6", written)
    solver = SolverOptions(t_end=400.0, rtol=st.rtol, atol=st.atol, sample_dt=st.sample_dt)
    results: dict[str, Result] = {}
    cases: dict[str, Any] = {}
    captions = dict(CAPTIONS)
    for case in CASES:
        say(f"simulating {case.name}")
        cfg = case.config(solver)
        r = cfg.simulate()
        results[case.name] = r
        entry: dict[str, Any] = {
            "title": case.title,
            "config": cfg.to_dict(),
            "config_sha256": cfg.digest(),
            "complete": r.complete,
            "solver": {
                k: getattr(r.stats, k)
                for k in ("steps", "rhs_evals", "rejected", "wall_time", "message")
            },
            **metrics.summarize(r),
        }
        if case.figures:
            fig_name = case.figures[0]
            label = fig_name[3:].replace("_", ".") if fig_name.startswith("fig") else case.name
            _save(
                plots.response_plot(r, title=f"Fig. {label}: {case.title}"), out, fig_name, written
            )
            captions[fig_name] = _case_caption(case, "response")
        if len(case.figures) > 1:
            say(f"spectra of {case.name}")
            entry["spectral"] = _spectral(case, cfg, r, st, out, written)
            for kind, name in zip(
                ("psd", "spec_p", "spec_q", "spec_tip", "zoom_q", "zoom_tip"),
                case.figures[1:],
                strict=False,
            ):
                captions[name] = _case_caption(case, kind)
        cases[case.name] = entry
    # the central claim: tuned + damped against detuned + same damping
    suppression = {}
    for form, a, b in (
        ("lagrangian", "set2", "set2_detuned"),
        ("thesis", "set2_thesis", "set2_detuned_thesis"),
    ):
        ra, rb = results[a], results[b]
        suppression[form] = {
            "tuned": a,
            "detuned": b,
            "tip_envelope_ratio_t200": metrics.suppression_ratio(ra, rb, 200.0),
            "tip_envelope_ratio_t400": metrics.suppression_ratio(ra, rb, 400.0),
            "settling_time_tuned": cases[a]["tip"]["settling_time"],
            "settling_time_detuned": cases[b]["tip"]["settling_time"],
            "energy_final_over_initial_tuned": cases[a]["energy"]["final_over_initial"],
            "energy_final_over_initial_detuned": cases[b]["energy"]["final_over_initial"],
        }
    env = [
        (
            f"{n} ({results[n].system.formulation})",
            results[n].t,
            metrics.envelope(results[n].t, results[n].tip),
        )
        for n in ("set1", "set2", "set2_detuned", "nonresonant", "set2_thesis")
    ]
    _save(
        plots.envelope_compare_plot(env, title="tip envelopes (10-unit moving max)"),
        out,
        "extra_suppression",
        written,
    )
    _save(
        plots.energy_plot(results["set1"], title="energy partition, set 1 (tuned, undamped)"),
        out,
        "extra_energy_set1",
        written,
    )
    _save(
        plots.energy_plot(results["set2"], title="energy partition, set 2 (tuned, damped)"),
        out,
        "extra_energy_set2",
        written,
    )
    captions["extra_set2_detuned"] = _case_caption(CASES[5], "response")
    from .version import __version__

    summary: dict[str, Any] = {
        "beamcart_version": __version__,
        "mode": "quick" if quick else "full",
        "settings": dataclasses.asdict(st),
        "wall_time_s": None,
        "chapter3": ch3,
        "cases": cases,
        "suppression": suppression,
        "figures": sorted(written, key=_fig_key),
        "captions": {k: captions[k] for k in written if k in captions},
    }
    summary["wall_time_s"] = time.perf_counter() - t0
    write_json(out / "summary.json", summary)
    say("report")
    write_report(out, summary)
    return summary


def _fig_key(name: str) -> tuple[int, int, str]:
    if name.startswith("fig"):
        a, b = name[3:].split("_")
        return (int(a), int(b), "")
    return (99, 0, name)
