"""Every number quoted in docs/response_tuning.md: the frequency estimators compared.

The page holds blocks between ``<!-- generated:NAME -->`` and ``<!-- /generated:NAME -->``; each
is the output of one function of :data:`BLOCKS`. All but ``cost`` (wall-clock times) are
deterministic (seeded noise); ``--check`` compares them with the page, allowing one unit in the
last printed digit.

Run (from the repository root, about a minute in all):
    .venv/bin/python examples/estimator_study.py            # print every block
    .venv/bin/python examples/estimator_study.py --check    # compare with docs/response_tuning.md
    .venv/bin/python examples/estimator_study.py --write    # rewrite the blocks in the page
    .venv/bin/python examples/estimator_study.py --only monte_carlo
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from functools import cache
from pathlib import Path

import numpy as np

import beamcart as bc
from beamcart.control.estimate import DFTPeak, NotchFilter, SineFit, crb_frequency, track
from beamcart.control.sensors import Sensors
from beamcart.model.linear import frequencies

sys.path.insert(0, str(Path(__file__).resolve().parent))
import docblocks  # the scripts next to this one

DOC = Path(__file__).resolve().parents[1] / "docs" / "response_tuning.md"

DT = 0.05  # the sample period of the study, units of tau (the controller's dt_c)
WINDOW = 10.0  # window of the sliding estimators: N = 200 samples, lag (N - 1) dt / 2 = 4.975
LAG = 0.5 * (round(WINDOW / DT) - 1) * DT
W0 = 3.0  # test tone, rad per unit time (Omega_3 of Set 2 lies in 2.2 .. 3.52)
BAND = (W0 / 1.4, W0 * 1.4)  # hi < 2 lo: no harmonic or sub-harmonic of a tone in the band

#: the estimators compared; the notch's memory is set for the same lag as the windows
METHODS: dict[str, SineFit | DFTPeak | NotchFilter] = {
    "sine fit, H = 1": SineFit(window=WINDOW, harmonics=1),
    "sine fit, H = 3": SineFit(window=WINDOW, harmonics=3),
    "Hann DFT peak": DFTPeak(window=WINDOW),
    "notch (RLS)": NotchFilter(memory=LAG, bandwidth=0.4),
}


def _run(spec: SineFit | DFTPeak | NotchFilter, x: np.ndarray, band=BAND) -> np.ndarray:
    return track(spec, x, DT, band=band).value


# --------------------------------------------------------------------- deterministic signals
def noise_free() -> str:
    """Pure tone, harmonics, chirp lag, close tones: one row per method."""
    t = np.arange(0.0, 200.0, DT)
    late = t > 100.0  # steady state (the notch's prefilter transient decays as rho^n)
    rows = [
        "| method | pure tone: max abs error | 2x, 3x harmonics (50 %, 30 %): max abs error "
        "| chirp: derived lag | chirp: measured lag (min..max) | close tones 2:1: mean - "
        "stronger, range | close tones 1:1: mean - centre, min confidence |",
        "|---|---|---|---|---|---|---|",
    ]
    beta = 2e-3  # chirp rate, rad per unit time^2
    tc = np.arange(0.0, 300.0, DT)
    wc = 2.4 + beta * tc
    chirp = np.cos(2.4 * tc + 0.5 * beta * tc**2 + 0.3)
    tb = np.arange(0.0, 6 * 2 * math.pi / 0.1, DT)  # 6 beat periods of a 0.1 gap
    for name, spec in METHODS.items():
        pure = np.cos(W0 * t + 0.4) + 0.2
        e_pure = np.abs(_run(spec, pure)[late] - W0).max()
        harm = np.cos(W0 * t + 0.2) + 0.5 * np.cos(2 * W0 * t + 1.0) + 0.3 * np.cos(3 * W0 * t + 2)
        e_harm = np.abs(_run(spec, harm)[late] - W0).max()
        trk = track(spec, chirp, DT, band=(2.0, 3.4))
        k = (tc > 60.0) & (tc < 280.0)
        lag_meas = -(trk.value[k] - wc[k]) / beta
        two = np.cos(3.0 * tb + 0.3) + 0.5 * np.cos(3.1 * tb + 1.1)
        v2 = _run(spec, two, (2.2, 4.2))[tb > 30.0]
        one = np.cos(3.0 * tb + 0.3) + np.cos(3.1 * tb + 1.1)
        trk1 = track(spec, one, DT, band=(2.2, 4.2))
        v1 = trk1.value[tb > 30.0]
        rows.append(
            f"| {name} | {e_pure:.1e} | {e_harm:.1e} | {trk.lag:.3f} | "
            f"{lag_meas.mean():.3f} ({lag_meas.min():.2f}..{lag_meas.max():.2f}) | "
            f"{v2.mean() - 3.0:+.1e}, {v2.min():.3f}..{v2.max():.3f} | "
            f"{v1.mean() - 3.05:+.1e}, {trk1.confidence[tb > 30.0].min():.2f} |"
        )
    return "\n".join(rows)


# ----------------------------------------------------------------------------- Monte Carlo
SNRS = (0.1, 0.3, 1.0, 10.0, 100.0)
TRIALS = 1000


def _mc(spec: SineFit | DFTPeak | NotchFilter, snr: float, seed: int) -> np.ndarray:
    """Errors (rad/sample) of the final estimate over TRIALS independent noisy tones."""
    rng = np.random.default_rng(seed)
    n = round(WINDOW / DT)
    length = n if not isinstance(spec, NotchFilter) else round(8 * spec.memory / DT)
    sigma = math.sqrt(1.0 / (2.0 * snr))
    err = np.empty(TRIALS)
    k = np.arange(length)
    for i in range(TRIALS):
        w = (W0 + rng.uniform(-0.5, 0.5) * 2 * math.pi / WINDOW) * DT
        x = np.cos(w * k + rng.uniform(0, 2 * math.pi)) + sigma * rng.standard_normal(length)
        trk = spec.tracker(DT)
        trk.set_band(*BAND)
        for v in x:
            trk.update(float(v))
        assert trk.value is not None
        err[i] = trk.value * DT - w
    return err


def monte_carlo() -> str:
    """Bias and variance against the Cramer-Rao bound, N = 200, per SNR and method."""
    n = round(WINDOW / DT)
    rows = [
        f"N = {n} samples (window {WINDOW:g}, dt = {DT:g}), tone at {W0:g} +- half a bin, "
        f"random phase, {TRIALS} trials per cell (seeded); notch: memory {LAG:g} (same lag), "
        "final value after 8 memories. Cell: bias / standard error of the mean, then "
        "var / CRB (CRB = 12 / (SNR N (N^2 - 1))).",
        "",
        "| method | " + " | ".join(f"SNR {10 * math.log10(s):+.0f} dB" for s in SNRS) + " |",
        "|---|" + "---|" * len(SNRS),
    ]
    for j, (name, spec) in enumerate(METHODS.items()):
        cells = []
        for i, snr in enumerate(SNRS):
            e = _mc(spec, snr, seed=1000 * j + i)
            crb = crb_frequency(n, snr)
            se = e.std(ddof=1) / math.sqrt(e.size)
            cells.append(f"{e.mean() / se:+.1f} / {e.var(ddof=1) / crb:.2f}")
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


# ------------------------------------------------------------------------------ simulation
@cache
def _set2() -> tuple[bc.Result, np.ndarray]:
    """Set 2-like run sampled every DT, and the linear (Omega_3, Omega_2) along it."""
    kdp = kdq = 0.3
    res = bc.simulate(
        bc.System(m=1.0, omega_p=24.0, omega_q=20.0),
        bc.Trapezoid(),
        bc.Initial(tip=0.1, p=1e-5, q=1e-5),
        t_end=200.0,
        controller=bc.InternalResonanceController(kdp=kdp, kdq=kdq),
        sample_dt=DT,
        method="DOP853",
        rtol=1e-8,
        atol=1e-11,
    )
    g = res.gains
    ref = np.empty((res.t.size, 2))
    for i in range(res.t.size):
        # effective spring frequencies w^2 = omega^2 - K (control.py, linear.py)
        eff = bc.System(
            m=1.0, omega_p=math.sqrt(24.0**2 - g["kp"][i]), omega_q=math.sqrt(20.0**2 - g["kq"][i])
        )
        f = frequencies(eff, float(res.s[i]), float(res.sdot[i]))
        ref[i] = f.omega3, f.omega2
    return res, ref


def simulation() -> str:
    """Estimates from the sampled tip of a Set 2-like run against the linear frequencies."""
    res, ref = _set2()
    o3, o2 = ref[:, 0], ref[:, 1]
    band = (3.516 / 1.4, 3.516 * 1.4)  # around the model's Omega_3 at the clamp
    spans = ((20.0, 100.0), (110.0, 150.0), (150.0, 190.0))
    rows = [
        "Tip signal of System(m=1, omega_p=24, omega_q=20), Trapezoid(), Initial(tip=0.1, p=q="
        "1e-5), InternalResonanceController(kdp=0.3, kdq=0.3), sampled every 0.05, no noise; "
        f"fixed band {band[0]:.3f}..{band[1]:.3f}. Reference at t - lag: Omega_2, Omega_3 of "
        "beamcart.linear.frequencies(System(omega_p = sqrt(24^2 - K_p), omega_q = sqrt(20^2 "
        "- K_q)), s, s'). Cells: median (max) of |estimate - reference|.",
        "",
        "| method | t in | sigma = Omega_2 - Omega_3 | vs Omega_3 | vs (Omega_2 + Omega_3) / 2 "
        "| vs Omega_2 | tip amplitude | median confidence |",
        "|---|---|---|---|---|---|---|---|",
    ]
    x = res.tip
    for name, spec in METHODS.items():
        trk = track(spec, x, DT, band=band)
        lag_k = round(trk.lag / DT)
        for a, b in spans:
            k = np.flatnonzero((res.t >= a) & (res.t < b))
            kr = k - lag_k
            cells = []
            for refv in (o3[kr], 0.5 * (o3[kr] + o2[kr]), o2[kr]):
                e = np.abs(trk.value[k] - refv)
                cells.append(f"{np.median(e):.4f} ({e.max():.4f})")
            sig = o2[kr] - o3[kr]
            rows.append(
                f"| {name} | {a:g}..{b:g} | {sig.min():.3f}..{sig.max():.3f} | "
                + " | ".join(cells)
                + f" | {np.abs(x[k]).max():.1e} | {np.median(trk.confidence[k]):.2f} |"
            )
    rate = np.abs(np.gradient(o3, res.t))
    i = int(np.argmax(rate))
    rows += [
        "",
        f"Fastest change of Omega_3 along the path: {rate[i]:.4f} per unit time at t = "
        f"{res.t[i]:.0f} ({rate[i] * LAG:.3f} over one lag).",
    ]
    return "\n".join(rows)


def noisy_simulation() -> str:
    """The same tip signal through Sensors with noise at 1 % and 5 % of the initial tip."""
    res, ref = _set2()
    o3, o2 = ref[:, 0], ref[:, 1]
    band = (3.516 / 1.4, 3.516 * 1.4)
    rows = [
        "Same run; tip sensed by Sensors(signals=('tip',), dt_c=0.05, noise={'tip': level * "
        "0.1}, seed=s), s = 0..2. Cells: median |estimate - (Omega_2 + Omega_3) / 2| over t in "
        "20..100 (median over seeds), and the first t > 20 at which the confidence falls below "
        "0.5 (median over seeds).",
        "",
        "| method | noise 1 %: error | noise 1 %: conf < 0.5 from t = | noise 5 %: error "
        "| noise 5 %: conf < 0.5 from t = |",
        "|---|---|---|---|---|",
    ]
    k = np.flatnonzero((res.t >= 20.0) & (res.t < 100.0))
    for name, spec in METHODS.items():
        cells = []
        for level in (0.01, 0.05):
            errs, drops = [], []
            for seed in range(3):
                sensed = Sensors(signals=("tip",), dt_c=DT, noise={"tip": level * 0.1}, seed=seed)
                y = sensed.apply({"tip": res.tip[res.t < 160.0]})["tip"]
                trk = track(spec, y, DT, band=band)
                kr = k - round(trk.lag / DT)
                errs.append(np.median(np.abs(trk.value[k] - 0.5 * (o3[kr] + o2[kr]))))
                ok = trk.t > 20.0
                low = np.flatnonzero(ok & (trk.confidence < 0.5))
                drops.append(trk.t[low[0]] if low.size else math.inf)
            cells += [f"{np.median(errs):.4f}", f"{np.median(drops):.0f}"]
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def aliasing() -> str:
    """Tip content of each beam mode in the Set 2 run and where sampling at DT folds it."""
    from beamcart.model.basis import cantilever

    res, _ = _set2()
    b = cantilever(res.n_modes)
    phi_tip = b.eval(1.0, 0)
    fs = 2 * math.pi / DT
    rows = [
        f"| mode | bare frequency k^2 | alias at dt = {DT:g} | max tip part, t > 20 "
        "| max tip part, t > 150 |",
        "|---|---|---|---|---|",
    ]
    for i in range(res.n_modes):
        w = float(b.k[i] ** 2)
        alias = abs(w - fs * round(w / fs))
        part = np.abs(res.alpha[:, i] * phi_tip[i])
        rows.append(
            f"| {i + 1} | {w:.2f} | {alias:.2f} | {part[res.t > 20].max():.1e} | "
            f"{part[res.t > 150].max():.1e} |"
        )
    return "\n".join(rows)


def cost() -> str:
    """Wall-clock microseconds per update (this machine; not checked)."""
    res, _ = _set2()
    rows = ["| method | us per update (hop = 1) |", "|---|---|"]
    for name, spec in METHODS.items():
        c0 = time.perf_counter()
        track(spec, res.tip, DT, band=(2.5, 4.9))
        rows.append(f"| {name} | {1e6 * (time.perf_counter() - c0) / res.t.size:.0f} |")
    return "\n".join(rows)


BLOCKS: dict[str, Callable[[], str]] = {
    "noise_free": noise_free,
    "monte_carlo": monte_carlo,
    "simulation": simulation,
    "noisy_simulation": noisy_simulation,
    "aliasing": aliasing,
    "cost": cost,
}
UNCHECKED = {"cost"}


# ------------------------------------------------------------------------- page handling
def compare(old: str, new: str) -> list[str]:
    """Differences beyond one unit in the last printed digit (:func:`docblocks.compare`)."""
    return docblocks.compare(old, new, integers_exact=False)


def doc_block(name: str, text: str | None = None) -> str:
    """The body of block ``name`` of docs/response_tuning.md."""
    return docblocks.read_block(DOC, name, text)


def write(blocks: dict[str, str]) -> None:
    """Replace the bodies of ``blocks`` in the page, all at once."""
    text = DOC.read_text(encoding="utf-8")
    for name, body in blocks.items():
        text = docblocks.replace_block(DOC, name, body, text)
    DOC.write_text(text, encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare with the page")
    ap.add_argument("--write", action="store_true", help="rewrite the blocks in the page")
    ap.add_argument("--only", choices=sorted(BLOCKS), action="append")
    args = ap.parse_args(argv)
    names = args.only or list(BLOCKS)
    made = {}
    bad = 0
    for name in names:
        c0 = time.perf_counter()
        made[name] = BLOCKS[name]()
        print(f"<!-- generated:{name} -->  ({time.perf_counter() - c0:.1f} s)")
        print(made[name])
        if args.check and name not in UNCHECKED:
            problems = compare(doc_block(name), made[name])
            for p in problems:
                print(f"  MISMATCH in {name}: {p}", file=sys.stderr)
            bad += bool(problems)
    if args.write:
        write(made)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
