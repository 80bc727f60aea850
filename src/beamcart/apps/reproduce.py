"""The thesis reproduction: every case of Table 4.1, every figure of chapters 3 and 4.

``reproduce(out_dir, quick)`` writes ``fig3_1.png`` ... ``fig4_25.png`` (numbered as in the
thesis), a few extra figures (``extra_*.png``), ``summary.json`` (per case: solver stats, max
amplitudes, envelopes, settling times, residual vibration energy about the quasi-static
equilibrium, energy-transfer times against E(0), the noise floor of 10 atol; the suppression
ratios, given only as lower bounds where the tuned envelope is below the floor; the spectral
checks, with whole-record peaks listed above :data:`beamcart.spectral.PEAK_THRESHOLD` of the
largest and labelled by harmonics only when Omega_3 stays within the resolution) and
``report.html`` (self-contained), with GIF animations of sets 1, 2 and Set 2's damping
detuned side by side (``anim_*.gif``, :data:`ANIMATIONS`) and the figures of the gain design and
the robustness study (:data:`STUDY_FIGURES`, shipped in :data:`STUDIES`).
:func:`run_cases`, :func:`chapter3` and :func:`suppression_summary` give the same numbers
without the figures (``examples/validation_tables.py`` quotes them in ``docs/validation.md``).
``quick`` keeps every figure and case but uses shorter FFTs and the default tolerance; the full
mode resamples to the thesis's step (0.00529) and uses its 32768-point FFTs at rtol 1e-10.

Choices the thesis leaves open (documented in ``docs/validation.md``):

* the trapezoid t1 = 100, t2 = 300, t3 = 400 (SYSTEM.md sec. 3);
* the non-resonant case uses fixed omega_p = 24, omega_q = 20, well above the m = 1 tuning curves
  (omega_q* <= 3.52, 2 Omega_3 <= 7.04 along the path) and the quietest of a simulated grid
  (with 12, 8 the cart passes a sum-type combination resonance Omega_1 = Omega_3 + Omega_2 at
  t ~ 217). On the sweeping path 24/20 also crosses combination resonances (every fixed choice
  does), so ``examples/detuned_alternatives.py`` measures the suppression claim against other
  detuned controls too;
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

from ..analysis import metrics, spectral
from ..control.controllers import ConstantGains, InternalResonanceController
from ..control.tuning import (
    TuningCurve,
    sweep_acceleration,
    sweep_mass,
    sweep_omega_q,
    tuning_curve,
)
from ..core import provenance
from ..core.fileio import output_folder, write_figure, write_json
from ..io.config import RunConfig
from ..model.linear import frequencies
from ..model.motion import ConstantDeceleration, Trapezoid
from ..model.params import Initial, System
from ..solvers.options import SolverOptions
from ..solvers.result import Result
from ..viz import plots

__all__ = [
    "ANIMATIONS",
    "CASES",
    "STUDY_FIGURES",
    "SUPPRESSION_PAIRS",
    "Case",
    "Settings",
    "chapter3",
    "reproduce",
    "reproduce_to",
    "run_cases",
    "suppression_summary",
]

DETUNED: dict[str, Any] = {"omega_p": 24.0, "omega_q": 20.0}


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
    anim_frames: int = 80  # frames of each animation in the report (whole traverse)
    anim_fps: float = 10.0

    @classmethod
    def for_mode(cls, quick: bool) -> Settings:
        """Return the settings of the quick or the full reproduction.

        Parameters
        ----------
        quick : bool
            True: ``rtol = 1e-8``, ``sample_dt = 0.01``, an 8192-point FFT and 80-frame
            animations (10 fps); False: tighter tolerances (``rtol = 1e-10``),
            ``sample_dt = 0.005``, the thesis's FFT step and length
            (:data:`beamcart.spectral.THESIS_DT`, :data:`beamcart.spectral.THESIS_NFFT`) and
            400-frame animations (20 fps).

        Returns
        -------
        Settings
        """
        if quick:
            return cls(
                rtol=1e-8,
                atol=1e-11,
                sample_dt=0.01,
                fft_dt=0.01,
                nfft=8192,
                spec_nperseg=2048,
                anim_frames=80,
                anim_fps=10.0,
            )
        return cls(
            rtol=1e-10,
            atol=1e-13,
            sample_dt=0.005,
            fft_dt=spectral.THESIS_DT,
            nfft=spectral.THESIS_NFFT,
            spec_nperseg=4096,
            anim_frames=400,
            anim_fps=20.0,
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
    "fig3_7": "Control logic (closed loop): the cart motion feeds the tuning, which schedules the "
    "position gains K_p = omega_p^2 - (2 Omega_3)^2 and K_q = omega_q^2 - omega_q*^2; the measured "
    "p, p', q, q' come back to the feedback laws u_p = m [K_p (p - p_e) - K_dp p'] and "
    "u_q = m [K_q (q - q_e) - K_dq q'] (eqs. 3.7-3.8: the position gains cancel part of the "
    "springs, the velocity gains damp), which act on the beam and mass.",
    "fig4_1": "Prescribed cart motion for all Chapter 4 simulations (same as Fig. 3.1).",
    "fig4_6": "Grey level of the spectrograms: dark is high power (log scale).",
    "extra_suppression": "Tip envelopes: tuned + damped (set 2) against the same damping detuned, "
    "and the undamped cases, on a log scale; the grey band is the noise floor (10 x atol): "
    "envelopes inside it are integration noise.",
    "extra_energy_set1": "Energy in beam, q and p over time for set 1 (springs at controlled "
    "stiffness; symmetric log scale, the coupling term is a sign-indefinite kinetic cross term): "
    "it moves back and forth between the subsystems under internal resonance.",
    "extra_energy_set2": "Energy in beam, q and p for set 2: with damping the exchanged energy is "
    "dissipated in the mass.",
}


def _case_caption(case: Case, kind: str) -> str:
    what = {
        "response": "time response (a) p, (b) q, (c) tip deflection",
        "spec_p": "spectrogram of p",
        "spec_q": "spectrogram of q",
        "spec_tip": "spectrogram of the tip deflection",
        "zoom_q": "magnified spectrogram of q (fundamental band)",
        "zoom_tip": "magnified spectrogram of the tip deflection (fundamental band)",
    }[kind]
    if kind.startswith("spec"):
        what += " (frequency axis cropped to the visible content)"
    elif kind.startswith("zoom"):
        what += "; red lines: Omega_3(t), Omega_2(t) and 2 Omega_3(t) of the tuning along the path"
    return f"{case.title}: {what}."


def _psd_caption(case: Case, sp: dict[str, Any]) -> str:
    """Caption of a whole-record PSD figure, stating exactly the markings drawn."""
    lo, hi = sp["omega3_range"]
    text = (
        f"{case.title}: power spectra (mean squared amplitude, Welch, Hann, "
        f"{sp['psd_segments']} segments of {sp['psd_nperseg']} points, resolution "
        f"{sp['psd_resolution']:.3g} rad) of p, q and the tip. "
    )
    if sp["harmonic_lines"]:
        text += "Grey lines: multiples of Omega_3 (odd dotted, even dashed). "
    else:
        text += (
            f"No harmonic lines: Omega_3 sweeps from {hi:.3g} to {lo:.3g} over the record, more "
            "than the resolution, so no single multiple marks a line (the harmonic content is "
            "measured on the spectrograms: summary.json even_harmonic_power_fraction). "
        )
    bands = ", ".join(f"mode {i + 2} {a:.2f}-{b:.2f}" for i, (a, b) in enumerate(sp["beam_bands"]))
    return text + f"Red shading: the bands swept by the beam's own modes along the path ({bands})."


def _save(fig: Any, out: Path, name: str, written: list[str]) -> None:
    import matplotlib.pyplot as plt

    write_figure(
        out / f"{name}.png",
        fig,
        dpi=100,
        metadata=provenance.image_metadata(
            f"thesis reproduction figure {name}; rerun: beamcart reproduce (see summary.json)"
        ),
    )
    plt.close(fig)
    written.append(name)


def chapter3(out: Path | None = None, written: list[str] | None = None) -> dict[str, Any]:
    """Measure the claims of thesis sec. 3.2 (and draw Figs. 3.1-3.7 into ``out`` if given).

    Parameters
    ----------
    out : pathlib.Path, optional
        Folder for the figures; default the numbers only.
    written : list of str, optional
        Names of the figures written, appended to (needed with ``out``).

    Returns
    -------
    dict
        The ``chapter3`` entry of ``summary.json``: minimum gaps of Fig. 3.2 (with the times and
        cart positions of the two sweeps), monotonicity and range of Fig. 3.4, relative spreads
        over the s'' range of Fig. 3.6.
    """
    sys01 = System(m=0.1)
    trap = Trapezoid()
    sweeps = []
    sweep_t = (150.0, 350.0)
    for t in sweep_t:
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
    c33 = tuning_curve(sys01, trap, np.linspace(0, 400, 201))
    c34 = sweep_mass(System(), np.linspace(0.01, 2.0, 100), s=0.9, sdot=1 / 300)
    T = np.linspace(7, 407, 81)
    c36 = sweep_acceleration(sys01, T, s=0.9)
    claims = {
        "fig3_2_min_sigma": [float(sw.sigma.min()) for sw in sweeps],
        "fig3_2_t": list(sweep_t),
        "fig3_2_s": [float(trap(t)[0]) for t in sweep_t],
        "fig3_4_sigma_increases_with_m": bool(np.all(np.diff(c34.sigma) > 0)),
        "fig3_4_omega_q_decreases_with_m": bool(np.all(np.diff(c34.omega_q) < 0)),
        "fig3_4_m_range": [float(c34.x[0]), float(c34.x[-1])],
        "fig3_4_sigma_range": [float(c34.sigma[0]), float(c34.sigma[-1])],
        "fig3_6_relative_spread_omega_q": float(np.ptp(c36.omega_q) / np.mean(c36.omega_q)),
        "fig3_6_relative_spread_omega3": float(np.ptp(c36.omega3) / np.mean(c36.omega3)),
        "fig3_6_relative_spread_sigma": float(np.ptp(c36.sigma) / np.mean(c36.sigma)),
        "fig3_6_sddot_range": [float(c36.x.min()), float(c36.x.max())],
        "fig3_6_travel_times": [float(T[0]), float(T[-1])],
    }
    if out is None or written is None:
        return claims
    _save(
        plots.motion_plot(trap, 420, title="Fig. 3.1 prescribed cart motion"),
        out,
        "fig3_1",
        written,
    )
    _save(plots.omega_sweep_plot(sweeps, title="Fig. 3.2"), out, "fig3_2", written)
    _save(
        plots.tuning_plot(c33, coord="s", title="Fig. 3.3 tuning along the path, m = 0.1"),
        out,
        "fig3_3",
        written,
    )
    _save(plots.tuning_plot(c34, title="Fig. 3.4 tuning vs m at s = 0.9"), out, "fig3_4", written)
    _save(
        plots.motion_plot(
            ConstantDeceleration(T=400), 400, title="Fig. 3.5 constant deceleration (T = 400)"
        ),
        out,
        "fig3_5",
        written,
    )
    _save(
        plots.tuning_plot(c36, title="Fig. 3.6 tuning vs s'' at s = 0.9, m = 0.1"),
        out,
        "fig3_6",
        written,
    )
    _save(
        plots.control_diagram_plot(title="Fig. 3.7 control logic (closed loop)"),
        out,
        "fig3_7",
        written,
    )
    return claims


def _omega3_path(cfg: RunConfig, t: np.ndarray) -> TuningCurve:
    """Tuning of the system along the path (the schedule's target: Omega_2, Omega_3, ...)."""
    return tuning_curve(cfg.system, cfg.motion, t)


def _beam_bands(r: Result, t: np.ndarray, modes: int = 2) -> np.ndarray:
    """Bands ``[low, high]`` swept by beam modes 2, 3, ... of the simulated plant along the path.

    At each time of ``t`` the linear frequencies (eq. 3.1) of the plant with its springs at the
    controlled stiffness the run applied (``omega^2 - K``, from the recorded gains) are computed;
    the beam modes above the first are those left after the p mode and the (q, beam-1) pair.
    """
    sysm = r.system
    kp = np.interp(t, r.t, r.gains["kp"])
    kq = np.interp(t, r.t, r.gains["kq"])
    s, sd, sdd = r.motion(t)
    rows = []
    for i in range(t.size):
        eff = dataclasses.replace(
            sysm,
            omega_p=float(np.sqrt(sysm.omega_p**2 - kp[i])),
            omega_q=float(np.sqrt(sysm.omega_q**2 - kq[i])),
        )
        f = frequencies(eff, float(s[i]), float(sd[i]), float(sdd[i]))
        pair = (f.omega1, f.omega2, f.omega3)
        rest = np.sort([w for w in f.omega if min(abs(w - x) for x in pair) > 1e-9])
        rows.append(rest[:modes])
    w = np.array(rows)
    return np.column_stack([w.min(axis=0), w.max(axis=0)])


def _spectral(
    case: Case,
    cfg: RunConfig,
    r: Result,
    st: Settings,
    out: Path | None = None,
    written: list[str] | None = None,
) -> dict[str, Any]:
    """Spectral checks of one case; its figures too when ``out`` is given."""
    sigs = [("p", r.p), ("q", r.q), ("tip", r.tip)]
    if st.fft_dt != st.sample_dt:
        rs = [(n, *spectral.resample(r.t, x, st.fft_dt)) for n, x in sigs]
    else:
        rs = [(n, r.t, x) for n, x in sigs]
    specs = [(n, spectral.psd(t, x, nperseg=st.nfft)) for n, t, x in rs]
    resolution = specs[0][1].resolution
    w3_path = _omega3_path(cfg, np.linspace(0, r.t[-1], 401)).omega3
    steady = spectral.within_resolution(w3_path, resolution)
    w3_label = float(np.mean(w3_path)) if steady else None
    bands = _beam_bands(r, np.linspace(0, r.t[-1], 81))
    sgs = {n: spectral.spectrogram(r.t, x, nperseg=st.spec_nperseg) for n, x in sigs}
    path = _omega3_path(cfg, sgs["p"].t)  # local Omega_3 of every spectrogram slice
    frac = {
        n: spectral.harmonic_fractions(sgs[n], path.omega3)["record_even_fraction"]
        for n in ("p", "q", "tip")
    }
    threshold = spectral.PEAK_THRESHOLD
    peaks = {
        n: spectral.label_peaks(sp, w3_label, bands, count=8, threshold=threshold)
        for n, sp in specs
    }
    result = {
        "omega3_range": [float(np.min(w3_path)), float(np.max(w3_path))],
        "psd_resolution": resolution,
        "psd_segments": specs[0][1].segments,
        "psd_nperseg": specs[0][1].nperseg,
        "harmonic_lines": steady,
        "harmonic_labels": (
            "peaks labelled by the nearest multiple of Omega_3"
            if steady
            else "omitted: Omega_3 varies over the record by more than the frequency resolution; "
            "harmonic content is measured per spectrogram slice against the local Omega_3(t) "
            "(even_harmonic_power_fraction)"
        ),
        "beam_bands": bands.tolist(),
        "beam_label": "k: the peak lies within 3 bins of the band swept by beam mode k + 1",
        "even_harmonic_power_fraction": frac,
        "peak_threshold": threshold,
        "peak_threshold_definition": "peaks listed only if their power is at least this fraction "
        "of the largest power of the spectrum",
        "peaks": peaks,
    }
    if out is None or written is None:
        return result
    names = case.figures
    _save(
        plots.psd_plot(
            [(f"({'abc'[i]}) {n}", sp) for i, (n, sp) in enumerate(specs)],
            omega3=w3_label,
            beam=bands,
            title=f"Fig. {names[1][3:].replace('_', '.')}: {case.title}",
        ),
        out,
        names[1],
        written,
    )
    for (n, _x), fig_name in zip(sigs, names[2:5], strict=True):
        _save(
            plots.spectrogram_plot(
                sgs[n].band(0, 70),
                title=f"Fig. {fig_name[3:].replace('_', '.')}: spectrogram of {n}, {case.title}",
            ),
            out,
            fig_name,
            written,
        )
    curves = [
        (path.x, path.omega3, r"$\Omega_3(t)$"),
        (path.x, path.omega2, r"$\Omega_2(t)$"),
        (path.x, 2 * path.omega3, r"$2\Omega_3(t)$"),
    ]
    for n, fig_name in zip(("q", "tip"), names[5:7], strict=False):
        _save(
            plots.spectrogram_plot(
                sgs[n].band(0, 10),
                title=f"Fig. {fig_name[3:].replace('_', '.')}"
                f": magnified spectrogram of {n}, {case.title}",
                crop=False,
                curves=curves,
            ),
            out,
            fig_name,
            written,
        )
    return result


def run_cases(
    st: Settings,
    out: Path | None = None,
    written: list[str] | None = None,
    progress: Callable[[str], None] | None = None,
) -> tuple[dict[str, Result], dict[str, Any], dict[str, str]]:
    """Simulate every case of :data:`CASES` and measure it (figures only if ``out`` is given).

    Parameters
    ----------
    st : Settings
        Numerical settings (:meth:`Settings.for_mode`).
    out : pathlib.Path, optional
        Folder for the case figures; default no figures (the numbers only, as
        ``examples/validation_tables.py`` uses them).
    written : list of str, optional
        Names of the figures written, appended to (needed with ``out``).
    progress : callable, optional
        Called with a message per step.

    Returns
    -------
    results : dict
        Case name -> :class:`Result`.
    cases : dict
        Case name -> its ``summary.json`` entry (config, solver stats, :func:`metrics.summarize`,
        spectral checks).
    captions : dict
        Figure name -> caption, for the figures of the cases.
    """
    say = progress or (lambda _msg: None)
    solver = SolverOptions(t_end=400.0, rtol=st.rtol, atol=st.atol, sample_dt=st.sample_dt)
    results: dict[str, Result] = {}
    cases: dict[str, Any] = {}
    captions: dict[str, str] = {}
    for case in CASES:
        say(f"simulating {case.name}")
        cfg = case.config(solver)
        r = cfg.simulate()
        if not r.complete:  # a figure or a number from a cut-short run would mislead
            if r.stats.message.startswith("interrupted"):
                raise KeyboardInterrupt
            raise RuntimeError(f"case {case.name} stopped early: {r.stats.message}")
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
            captions[fig_name] = _case_caption(case, "response")
            if out is not None and written is not None:
                label = fig_name[3:].replace("_", ".") if fig_name.startswith("fig") else case.name
                _save(
                    plots.response_plot(r, title=f"Fig. {label}: {case.title}"),
                    out,
                    fig_name,
                    written,
                )
        if len(case.figures) > 1:
            say(f"spectra of {case.name}")
            entry["spectral"] = _spectral(case, cfg, r, st, out, written)
            captions[case.figures[1]] = _psd_caption(case, entry["spectral"])
            for kind, name in zip(
                ("spec_p", "spec_q", "spec_tip", "zoom_q", "zoom_tip"),
                case.figures[2:],
                strict=False,
            ):
                captions[name] = _case_caption(case, kind)
        cases[case.name] = entry
    return results, cases, captions


#: The pairs compared for the central claim: formulation -> (tuned + damped, detuned + same).
SUPPRESSION_PAIRS = {
    "lagrangian": ("set2", "set2_detuned"),
    "thesis": ("set2_thesis", "set2_detuned_thesis"),
}


def suppression_summary(results: dict[str, Result], cases: dict[str, Any]) -> dict[str, Any]:
    """Measure the central claim: tuned + damped against detuned + the same damping.

    Parameters
    ----------
    results, cases : dict
        As returned by :func:`run_cases`.

    Returns
    -------
    dict
        Per formulation: the two case names; ``tip_envelope``, the comparison at t = 200 and 400
        (:func:`beamcart.metrics.suppression_at`: both envelopes, the ratio or, where the tuned
        envelope is below the noise floor of 10 x atol, only a lower bound); the same ratios
        flat (``tip_envelope_ratio_t200``, ``tip_envelope_ratio_t400``: None at the noise
        floor); the noise floor; settling times; the residual vibration energy ratios
        E_vib(400)/E_vib(0) and the ratio below which they are noise.
    """
    out = {}
    for form, (a, b) in SUPPRESSION_PAIRS.items():
        ra, rb = results[a], results[b]
        at = {f"{t:g}": metrics.suppression_at(ra, rb, t) for t in (200.0, 400.0)}
        out[form] = {
            "tuned": a,
            "detuned": b,
            "noise_floor": metrics.noise_floor(ra),
            "noise_floor_definition": "10 x atol of the tuned run; a tuned envelope below it is "
            "integration noise and only the lower bound detuned / noise_floor is reported",
            "tip_envelope": at,
            "tip_envelope_ratio_t200": at["200"]["ratio"],
            "tip_envelope_ratio_t400": at["400"]["ratio"],
            "settling_time_tuned": cases[a]["tip"]["settling_time"],
            "settling_time_detuned": cases[b]["tip"]["settling_time"],
            "vibration_energy_final_over_initial_tuned": cases[a]["energy"]["final_over_initial"],
            "vibration_energy_final_over_initial_detuned": cases[b]["energy"]["final_over_initial"],
            "vibration_energy_noise_floor_ratio": cases[a]["energy"]["noise_floor_ratio"],
        }
    return out


#: The animations of the report, side by side: case name -> what to look at.
ANIMATIONS: dict[str, str] = {
    "set1": "Set 1, tuned and undamped: the beam's swing passes to the mass (q, then p) and "
    "comes back; nothing is dissipated, so the exchange goes on for the whole traverse",
    "set2": "Set 2, tuned and damped (K_dp = K_dq = 0.3): the same exchange, but the dampers "
    "on the mass take the energy out; the beam is quiet well before the cart stops",
    "set2_detuned": "Set 2's damping without tuning (omega_p = 24, omega_q = 20): the mass "
    "hardly moves, so its dampers have nothing to work on and the beam keeps swinging",
}
#: Frame size of the report's animations (inches at 75 dpi: 480 x 384 pixels).
_ANIM_SIZE = (6.4, 5.12)
_ANIM_DPI = 75.0


def _animations(
    results: dict[str, Result], cases: dict[str, Any], out: Path, st: Settings, say: Any
) -> dict[str, Any]:
    """GIFs of :data:`ANIMATIONS` (one exaggeration for all three: comparable side by side)."""
    from ..viz.animate import animate, auto_exaggeration

    amp = max(
        float(np.max(np.abs(x)))
        for n in ANIMATIONS
        for x in (results[n].tip, results[n].p, results[n].q)
    )
    X = auto_exaggeration(amp)
    entries: dict[str, Any] = {}
    for name, what in ANIMATIONS.items():
        say(f"animation of {name}")
        movie = animate(
            results[name],
            out / f"anim_{name}.gif",
            frames=st.anim_frames,
            fps=st.anim_fps,
            exaggerate=X,
            size=_ANIM_SIZE,
            dpi=_ANIM_DPI,
            title=cases[name]["title"],
        )
        info = movie.to_dict()
        info["path"] = movie.path.name
        env = cases[name]["tip"]["envelope"]
        info["caption"] = (
            f"{what}. Tip envelope {env['100']:.2g} at t = 100, {env['200']:.2g} at t = 200 "
            f"(summary.json). Displacements x {X:g}; {movie.frames} frames "
            f"{movie.speed / movie.fps:.3g} time units apart, so the beam's oscillation "
            "(period about 1.8) is sampled, not resolved: the grey band spans the deflections "
            "between frames."
        )
        entries[name] = info
    return entries


#: The stored results and figures of the gain design (``docs/design.md``) and of the
#: response-tuning robustness study (``docs/response_tuning.md``), shipped as package data: the
#: one copy, which ``examples/design_set2.py`` and ``examples/robustness_study.py`` write and the
#: docs show. The studies take minutes (their wall times are in the data), so the reproduction
#: quotes them rather than running them.
STUDIES = Path(__file__).with_name("studies")

#: Figures of the two studies in the report: report figure name -> (image, data file), both in
#: :data:`STUDIES`.
STUDY_FIGURES = {
    "study_design_landscape": ("design_landscape.png", "design_set2.json"),
    "study_design_landscape_settling": ("design_landscape_settling.png", "design_set2.json"),
    "study_design_pareto": ("design_pareto.png", "design_set2.json"),
    "study_robustness": ("robustness.png", "robustness.json"),
}


def _studies(out: Path, written: list[str]) -> tuple[dict[str, Any], dict[str, str]]:
    """Copy the study figures of :data:`STUDIES` into ``out``; take their numbers from its data."""
    import json
    import shutil

    try:
        design = json.loads((STUDIES / "design_set2.json").read_text(encoding="utf-8"))
        robust = json.loads((STUDIES / "robustness.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        return {"included": False, "why": f"cannot read the stored studies ({exc})"}, {}
    info: dict[str, Any] = {"included": True}
    opt, ref = design["optimum"]["at"], design["references"]["set2"]
    sett = design["settling_design"]["at"]
    info["design"] = {
        "source": "beamcart/apps/studies/design_set2.json (examples/design_set2.py)",
        "optimum_beam_energy": {k: opt[k] for k in ("kdp", "kdq", "beam_energy", "settling")},
        "set2": {k: ref[k] for k in ("kdp", "kdq", "beam_energy", "settling")},
        "optimum_settling": {k: sett[k] for k in ("kdp", "kdq", "beam_energy", "settling")},
    }
    rows = [r for r in robust["rows"] if r["noise"] == 0.0 and r["m"] == 1.0]
    env = {
        f"{r['controller']}@{r['stiffness_scale']:g}": r["tip_env_200"]
        for r in rows
        if r["stiffness_scale"] in (0.8, 1.0)
    }
    info["robustness"] = {
        "source": "beamcart/apps/studies/robustness.json (examples/robustness_study.py)",
        "tip_env_200_no_noise": env,
    }
    d, rb = info["design"], info["robustness"]["tip_env_200_no_noise"]
    o, s2, so = d["optimum_beam_energy"], d["set2"], d["optimum_settling"]
    captions = {
        "study_design_landscape": (
            "Gain design for Set 2 (docs/design.md): the beam-energy integral over the damping "
            "gains. Look at the horizontal bands: K_dp hardly matters, K_dq does. Optimum "
            f"K_dp = {o['kdp']:.3g}, K_dq = {o['kdq']:.3g} with integral {o['beam_energy']:.4g} "
            f"against {s2['beam_energy']:.4g} for the thesis's 0.3/0.3."
        ),
        "study_design_landscape_settling": (
            "Settling time over the damping gains (docs/design.md): the settling optimum "
            f"K_dp = {so['kdp']:.3g}, K_dq = {so['kdq']:.3g} settles at t = {so['settling']:.4g} "
            f"against {s2['settling']:.4g} for 0.3/0.3; it is piecewise constant in the gains."
        ),
        "study_design_pareto": (
            "Beam-energy integral against peak q stroke (docs/design.md): look at where the "
            "thesis's gain pairs sit, on or next to the front; K_dq trades the two."
        ),
        "study_robustness": (
            "Suppression against model error (docs/response_tuning.md): tip envelope at t = 200 "
            "when the beam is 20 % softer than the model. Model-tuned "
            f"{rb['model-tuned@0.8']:.2g}, response-tuned {rb['response-tuned@0.8']:.2g}, "
            f"the controller designed on the true plant {rb['oracle@0.8']:.2g}, detuned "
            f"{rb['detuned@0.8']:.2g}: look at how far the model-tuned bars rise off the exact "
            "model and how the response-tuned ones stay with the oracle."
        ),
    }
    for name, (img, _data) in STUDY_FIGURES.items():
        shutil.copyfile(STUDIES / img, out / f"{name}.png")
        written.append(name)
    return info, captions


def reproduce(
    out_dir: str | Path, quick: bool = False, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Run every case and write every figure, ``summary.json`` and ``report.html`` into ``out_dir``.

    ``out_dir`` must exist; :func:`reproduce_to` builds it in a temporary folder and moves it into
    place.
    """
    from .report import write_report

    out = Path(out_dir)
    st = Settings.for_mode(quick)
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    written: list[str] = []
    say("chapter 3: tuning curves")
    ch3 = chapter3(out, written)
    _save(
        plots.motion_plot(Trapezoid(), 420, title="Fig. 4.1 prescribed cart motion"),
        out,
        "fig4_1",
        written,
    )
    _save(plots.greyscale_plot(), out, "fig4_6", written)
    results, cases, case_captions = run_cases(st, out, written, say)
    captions = {**CAPTIONS, **case_captions}
    suppression = suppression_summary(results, cases)
    env = [
        (
            f"{n} ({results[n].system.formulation})",
            results[n].t,
            metrics.envelope(results[n].t, results[n].tip),
        )
        for n in ("set1", "set2", "set2_detuned", "nonresonant", "set2_thesis")
    ]
    _save(
        plots.envelope_compare_plot(
            env,
            title="tip envelopes (10-unit moving max)",
            floor=metrics.noise_floor(results["set2"]),
        ),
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
    animations = _animations(results, cases, out, st, say)
    studies, study_captions = _studies(out, written)
    captions.update(study_captions)
    summary: dict[str, Any] = provenance.record(
        {
            "mode": "quick" if quick else "full",
            "settings": dataclasses.asdict(st),
            "wall_time_s": None,
            "chapter3": ch3,
            "cases": cases,
            "suppression": suppression,
            "figures": sorted(written, key=_fig_key),
            "captions": {k: captions[k] for k in written if k in captions},
            "animations": animations,
            "studies": studies,
        }
    )
    summary["wall_time_s"] = time.perf_counter() - t0
    write_json(out / "summary.json", summary)
    say("report")
    write_report(out, summary)
    return summary


def reproduce_to(
    out: str | Path,
    force: bool = False,
    quick: bool = False,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Build the output folder ``out`` with :func:`reproduce` (``beamcart reproduce``).

    The folder is built beside ``out`` and moved into place when complete
    (:func:`beamcart.core.fileio.output_folder`): a failure or Ctrl-C leaves ``out`` as it was.

    Parameters
    ----------
    out : str or Path
        The output folder.
    force : bool
        Replace an existing folder that beamcart wrote.
    quick : bool
        Shorter FFTs and the default tolerance (every figure is still made).
    progress : callable, optional
        Receives one line per stage.

    Returns
    -------
    dict
        What ``summary.json`` holds.
    """
    with output_folder(out, force) as folder:
        return reproduce(folder, quick=quick, progress=progress)


def _fig_key(name: str) -> tuple[int, int, str]:
    if name.startswith("fig"):
        a, b = name[3:].split("_")
        return (int(a), int(b), "")
    return (99 if name.startswith("extra") else 100, 0, name)
