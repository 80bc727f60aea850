"""Frequency estimators (issue #12, item 2): bias, Cramer-Rao efficiency, lag, beats, harmonics.

References:
* Cramer-Rao bound for one real tone in white Gaussian noise, N samples at unit spacing:
  ``var(w_hat) >= 12 / (SNR N (N^2 - 1))`` rad^2/sample^2, ``SNR = A^2 / (2 sigma^2)`` (Rife &
  Boorstyn, IEEE Trans. IT 20, 1974; Kay, Fundamentals of Statistical Signal Processing I,
  1993, eq. 3.41).
* Lag of a sliding-window fit on a linear chirp: ``(N - 1) / 2`` samples (the quadratic phase is
  even about the window centre; derivation in the docstring of ``beamcart.estimate`` and in
  docs/response_tuning.md). Notch: ``1 / (1 - lambda)`` samples.
* Two tones ``A_s e^{i W_s t} + A_w e^{i W_w t}``, ``r = A_w / A_s < 1``, ``D = W_w - W_s``: the
  instantaneous frequency is ``W_s + D r (r + cos D t) / (1 + r^2 + 2 r cos D t)``, with mean
  ``W_s`` over a beat period and range ``[W_s - r D / (1 - r), W_s + r D / (1 + r)]`` (for
  ``D > 0``; mirrored for ``D < 0``).
* Linear frequencies along a simulated path: ``beamcart.linear.frequencies`` (eq. 3.1) of the
  system with the effective springs ``w^2 = omega^2 - K`` (control.py).
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy import stats

import beamcart as bc
from beamcart.control.estimate import (
    ESTIMATORS,
    DFTPeak,
    FrequencyTracker,
    NotchFilter,
    SineFit,
    crb_frequency,
    estimator_from_dict,
    fit_tone,
    track,
)
from beamcart.model.linear import frequencies

DT = 0.05


# ---------------------------------------------------------------------------- pure tones
# (N, w in rad/sample, harmonics) that a fit can resolve: every harmonic below Nyquist
# (H w < pi) and at least one period in the window (w N >= 2 pi); the others are not cases
TONES = [
    (n, w, h)
    for n in (16, 64, 201)
    for w in (0.25, 0.9, 2.0, 2.9)
    for h in (1, 3)
    if w * h < math.pi and w * n >= 2 * math.pi
]


def test_the_tone_cases_cover_every_window_frequency_and_harmonic_count():
    assert {c[0] for c in TONES} == {16, 64, 201}
    assert {c[1] for c in TONES} == {0.25, 0.9, 2.0, 2.9}
    assert {c[2] for c in TONES} == {1, 3}
    assert len(TONES) == 16  # 24 combinations, 8 impossible (3 w > pi, or w N < 2 pi)


@pytest.mark.parametrize(("n", "w", "harmonics"), TONES)
def test_noise_free_tone_is_recovered_to_rounding(n, w, harmonics):
    # unbiased on a pure tone: the exact least-squares cost peaks at the true frequency
    band = (w / 1.4, min(w * 1.4, math.pi))
    for phase in (0.0, 1.0, 2.5):
        y = 0.8 * np.cos(w * np.arange(n) + phase) + 0.3
        fit = fit_tone(y, band, harmonics=harmonics, detrend="mean")
        assert abs(fit.omega - w) < 1e-9
        assert fit.amplitudes[0] == pytest.approx(0.8, rel=1e-8)
        assert fit.confidence == pytest.approx(1.0, abs=1e-9)
        assert not fit.edge


def test_tracker_estimate_is_the_fit_of_its_last_window_and_refits_every_hop():
    rng = np.random.default_rng(0)
    x = np.cos(3.0 * DT * np.arange(600)) + 0.1 * rng.standard_normal(600)
    spec = SineFit(window=10.0, hop=7)
    trk = spec.tracker(DT)
    assert isinstance(trk, FrequencyTracker)
    assert trk.n_window == 200 and trk.lag == pytest.approx(199 * DT / 2)
    out = [trk.update(v) for v in x]
    assert all(v is None for v in out[:199]) and out[199] is not None
    assert trk.confidence > 0.9
    fit = fit_tone(x[-200:], (trk.band[0] * DT, trk.band[1] * DT))
    # 600 - 200 = 400 is not a multiple of 7: the last refit was at sample 599 - 400 % 7
    last = 199 + 7 * ((599 - 199) // 7)
    fit_last = fit_tone(x[last - 199 : last + 1], (trk.band[0] * DT, trk.band[1] * DT))
    assert trk.value == pytest.approx(fit_last.omega / DT, rel=1e-12)
    assert abs(fit.omega - fit_last.omega) > 0  # a different window gives a different fit
    np.testing.assert_array_equal(trk.window(), x[-200:])
    trk.reset()
    assert trk.value is None and trk.confidence == 0.0 and trk.count == 0


@pytest.mark.parametrize(
    ("spec", "tol"),
    [
        (SineFit(window=10.0), 1e-9),
        (SineFit(window=10.0, harmonics=3, detrend="linear"), 1e-9),
        # Hann interpolation is exact for a complex tone; a real tone's image at -w biases it
        # (measured 3.2e-4 at w = 3, N = 200: examples/estimator_study.py, block noise_free)
        (DFTPeak(window=10.0), 1e-3),
        # the notch's fixed point is exact; its transient decays as rho^n (rho = 0.99)
        (NotchFilter(memory=5.0, bandwidth=0.4), 1e-6),
    ],
)
def test_every_estimator_finds_a_pure_tone(spec, tol):
    t = np.arange(0.0, 300.0, DT)
    tr = track(spec, np.cos(3.0 * t + 0.4) + 0.2, DT, band=(3.0 / 1.4, 3.0 * 1.4))
    late = t > 200.0
    assert np.max(np.abs(tr.value[late] - 3.0)) < tol
    assert np.min(tr.confidence[late]) > 0.99


# ----------------------------------------------------------------------- noise: the CRB
@pytest.mark.parametrize(("n", "snr", "trials"), [(64, 10.0, 2000), (128, 1.0, 1000)])
def test_variance_is_within_twice_the_cramer_rao_bound(n, snr, trials):
    """Monte Carlo of the sliding fit on independent windows (what the tracker fits).

    Each trial: frequency uniform within half a bin of 0.3 rad/sample (no grid luck), random
    phase, white Gaussian noise. With M trials ``(M - 1) s^2 / var ~ chi^2_(M-1)`` (errors
    near Gaussian above the SNR threshold): the test asserts that the *upper* 99.9 %
    confidence bound of ``var / CRB`` is below 2, so passing means var < 2 CRB at 99.9 %
    confidence, not a lucky sample; and that this upper bound is at least 1: the data must not
    claim to beat the bound (a CRB formula or unit off by a factor 2 fails here). Measured
    ratios 1.10 (N = 64, 10 dB) and 1.08 (N = 128, 0 dB). The bias: the mean error within
    3.3 standard errors (99.9 %, two-sided). The seed is fixed, so the test is deterministic.
    """
    rng = np.random.default_rng(12345 + n)
    sigma = math.sqrt(1.0 / (2.0 * snr))
    k = np.arange(n)
    err = np.empty(trials)
    for i in range(trials):
        w = 0.3 + rng.uniform(-0.5, 0.5) * 2 * math.pi / n
        y = np.cos(w * k + rng.uniform(0.0, 2 * math.pi)) + sigma * rng.standard_normal(n)
        err[i] = fit_tone(y, (0.3 / 1.4, 0.3 * 1.4)).omega - w
    crb = crb_frequency(n, snr)
    assert crb == pytest.approx(12.0 / (snr * n * (n * n - 1)))
    ratio = err.var(ddof=1) / crb
    q_lo, q_hi = stats.chi2.ppf([0.001, 0.999], trials - 1)
    ratio_hi = ratio * (trials - 1) / q_lo  # upper 99.9 % bound of var / CRB
    ratio_lo = ratio * (trials - 1) / q_hi
    print(f"N = {n}, SNR = {snr:g}: var/CRB = {ratio:.3f} in [{ratio_lo:.3f}, {ratio_hi:.3f}]")
    assert ratio_hi < 2.0, f"var/CRB = {ratio:.3f} (99.9 % upper bound {ratio_hi:.3f})"
    assert ratio_hi >= 1.0, f"var/CRB = {ratio:.3f} claims to beat the Cramer-Rao bound"
    assert ratio_lo < 2.0
    se = err.std(ddof=1) / math.sqrt(trials)
    assert abs(err.mean()) < 3.3 * se


def test_nominal_std_matches_the_spread_of_the_estimates():
    # ToneFit.std is the CRB at the fitted amplitude and residual variance: above threshold
    # the estimator is efficient, so it predicts the actual spread (within 20 %: 500 trials
    # give the sample std to ~3 %, and the SNR estimate is itself noisy)
    rng = np.random.default_rng(3)
    n, sigma = 100, 0.2
    fits = [
        fit_tone(np.cos(0.5 * np.arange(n) + rng.uniform(0, 6.3)) + sigma * rng.standard_normal(n))
        for _ in range(500)
    ]
    spread = np.std([f.omega for f in fits], ddof=1)
    nominal = np.median([f.std for f in fits])
    assert nominal == pytest.approx(spread, rel=0.2)
    assert np.median([f.noise_var for f in fits]) == pytest.approx(sigma**2, rel=0.05)


# -------------------------------------------------------------------------------- chirps
def test_sliding_fit_lags_a_linear_chirp_by_half_its_window():
    beta = 2e-3  # rad per unit time^2; w goes 2.4 -> 3.0 over the record
    t = np.arange(0.0, 300.0, DT)
    w = 2.4 + beta * t
    x = np.cos(2.4 * t + 0.5 * beta * t**2 + 0.3)
    spec = SineFit(window=10.0, hop=3)
    tr = track(spec, x, DT, band=(2.0, 3.4))
    derived = 0.5 * (200 - 1) * DT  # (N - 1) / 2 samples
    assert tr.lag == pytest.approx(derived)
    k = np.flatnonzero((t > 60.0) & (t < 280.0))
    k = k[(k - 199) % 3 == 0]  # the samples where a refit happened
    lag = -(tr.value[k] - w[k]) / beta
    # the mean over many phases is the derivation's; single estimates scatter by the real
    # tone's image at -w (its phase turns at 2 w): measured 4.78..5.17 in
    # examples/estimator_study.py. A lag of 0 or of N dt would be off by 100 %.
    assert np.mean(lag) == pytest.approx(derived, rel=0.005)
    assert np.max(np.abs(lag - derived)) < 0.06 * derived
    # referred back by the lag, the estimate is the current frequency of the chirp
    np.testing.assert_allclose(
        tr.value[k], 2.4 + beta * (t[k] - tr.lag), atol=0.06 * beta * derived
    )


def test_notch_lags_a_linear_chirp_by_its_memory():
    beta = 2e-3
    t = np.arange(0.0, 300.0, DT)
    w = 2.4 + beta * t
    x = np.cos(2.4 * t + 0.5 * beta * t**2 + 0.3)
    spec = NotchFilter(memory=5.0, bandwidth=0.4)
    tr = track(spec, x, DT, band=(2.0, 3.4))
    assert tr.lag == pytest.approx(5.0)  # dt / (1 - lambda)
    k = (t > 60.0) & (t < 280.0)
    lag = -(tr.value[k] - w[k]) / beta
    # measured mean 4.96 (examples/estimator_study.py); the prefilter's group delay
    # rho / (1 - rho) = 99 samples = 4.95 would double it, if it added
    assert np.mean(lag) == pytest.approx(5.0, rel=0.02)


# ---------------------------------------------------------------------------- two tones
def _two_tones(ws: float, ww: float, r: float, t: np.ndarray) -> np.ndarray:
    return np.cos(ws * t + 0.3) + r * np.cos(ww * t + 1.1)


@pytest.mark.parametrize(("strong", "weak"), [(3.0, 3.2), (3.2, 3.0)])
def test_unresolved_close_tones_report_the_stronger_on_average(strong, weak):
    # gap 0.2 rad/time, window 10: D * window = 2 rad < 2 pi, unresolved. Amplitude ratio 0.5.
    r, d = 0.5, weak - strong
    t = np.arange(0.0, 6 * 2 * math.pi / 0.2, DT)  # six beat periods
    tr = track(SineFit(window=10.0, hop=5), _two_tones(strong, weak, r, t), DT, band=(2.2, 4.2))
    period = 2 * math.pi / abs(d)
    tc = t - tr.lag  # the time each estimate refers to
    keep = (tc >= 15.0) & (tc < 15.0 + 5 * period) & np.isfinite(tr.value)  # five whole beats
    v = tr.value[keep]
    # a window short against the beat averages the instantaneous frequency, whose mean over a
    # beat is the stronger tone's; a window of finite length leans toward the power centroid
    # W_s + D r^2 / (1 + r^2) (what a long, unresolving window reports), to second order in
    # D window / (2 pi) = 0.32: measured 0.0037 of the centroid's 0.04 (examples/
    # estimator_study.py). Asserted: less than a quarter of the way to the centroid.
    centroid = strong + d * r**2 / (1 + r**2)
    assert abs(np.mean(v) - strong) < 0.25 * abs(centroid - strong)
    lo = strong - r * abs(d) / (1 - r) if d > 0 else strong - r * abs(d) / (1 + r)
    hi = strong + r * abs(d) / (1 + r) if d > 0 else strong + r * abs(d) / (1 - r)
    assert lo - 2e-3 <= v.min() and v.max() <= hi + 2e-3
    assert v.max() - v.min() > 0.5 * (hi - lo)  # it does follow the beat
    assert np.min(tr.confidence[keep]) > 0.9


def test_equal_close_tones_report_the_centre_and_lose_confidence_at_the_nulls():
    # 2 cos(D t / 2) cos(W t): carrier at the centre, envelope nulls with a phase jump of pi
    t = np.arange(0.0, 6 * 2 * math.pi / 0.2, DT)
    x = _two_tones(3.0, 3.2, 1.0, t)
    tr = track(SineFit(window=10.0, hop=5), x, DT, band=(2.2, 4.2))
    keep = (t > 20.0) & np.isfinite(tr.value)
    # envelope at the window centre (t - lag): |2 cos(D (t - lag) / 2 + (1.1 - 0.3) / 2)|
    env = np.abs(2 * np.cos(0.1 * (t - tr.lag) + 0.4))
    strong = keep & (env > 1.5)
    assert np.max(np.abs(tr.value[strong] - 3.1)) < 0.01
    assert np.min(tr.confidence[strong]) > 0.9  # the envelope varies across the window
    assert np.min(tr.confidence[keep & (env < 0.3)]) < 0.6


@pytest.mark.parametrize(("r", "expect"), [(0.5, 3.0), (2.0, 4.0)])
def test_resolved_tones_report_the_stronger(r, expect):
    # gap 1.0 rad/time, window 20: D * window = 20 rad, three bins apart
    t = np.arange(0.0, 150.0, DT)
    tr = track(SineFit(window=20.0, hop=5), _two_tones(3.0, 4.0, r, t), DT, band=(2.2, 4.4))
    v = tr.value[(t > 30.0) & np.isfinite(tr.value)]
    # the weaker tone's leakage (rectangular window sidelobes ~ 1 / (D N dt)) biases it:
    # measured max |error| 0.014 when this test was written; 0.03 is far from the other tone
    assert np.max(np.abs(v - expect)) < 0.03


# ---------------------------------------------------------------------------- harmonics
def test_harmonics_are_removed_by_the_harmonic_model_and_excluded_by_the_band():
    w = 3.0
    t = np.arange(0.0, 100.0, DT)
    x = np.cos(w * t + 0.2) + 0.5 * np.cos(2 * w * t + 1.0) + 0.3 * np.cos(3 * w * t + 2.0)
    band = (w / 1.4, w * 1.4)  # hi < 2 lo: 2 w and w / 2 are outside
    late = t > 20.0
    exact = track(SineFit(window=10.0, harmonics=3, hop=4), x, DT, band=band)
    v = exact.value[late & np.isfinite(exact.value)]
    assert np.max(np.abs(v - w)) < 1e-8  # the model is exact
    plain = track(SineFit(window=10.0, hop=4), x, DT, band=band)
    v = plain.value[late & np.isfinite(plain.value)]
    # the plain sine fit sees the harmonics only through the window's sidelobes: measured
    # max 2.2e-2 at 50 % / 30 % harmonics (examples/estimator_study.py, block noise_free)
    assert np.max(np.abs(v - w)) < 0.03
    # without a band a stronger second harmonic wins -- the reason for hi < 2 lo
    y = np.cos(w * t) + 1.5 * np.cos(2 * w * t + 1.0)
    wide = track(SineFit(window=10.0, hop=4), y, DT)
    assert np.nanmedian(wide.value[late]) == pytest.approx(2 * w, abs=0.01)
    narrow = track(SineFit(window=10.0, hop=4), y, DT, band=band)
    assert np.nanmedian(narrow.value[late]) == pytest.approx(w, abs=0.01)


def test_a_maximum_on_the_band_edge_has_no_confidence():
    t = np.arange(0.0, 30.0, DT)
    # a tone just above the band: the cost rises to the edge, where the estimate is pinned
    tr = track(SineFit(window=10.0, hop=10), np.cos(4.1 * t), DT, band=(2.0, 4.0))
    assert tr.value[-1] == pytest.approx(4.0, abs=1e-6)
    assert tr.confidence[-1] == 0.0
    # far above it: what is left in the band is sidelobe leakage
    tr = track(SineFit(window=10.0, hop=10), np.cos(5.0 * t), DT, band=(2.0, 4.0))
    assert tr.confidence[-1] < 0.1
    # noise only: no estimate deserves confidence
    rng = np.random.default_rng(1)
    tr = track(SineFit(window=10.0, hop=10), rng.standard_normal(t.size), DT, band=(2.0, 4.0))
    assert np.nanmax(tr.confidence) < 0.2


# --------------------------------------------------------------------- a simulated beam
@pytest.fixture(scope="module")
def set2():
    """Set 2-like run, sampled every 0.05, and (Omega_3, Omega_2) along it."""
    res = bc.simulate(
        bc.System(m=1.0, omega_p=24.0, omega_q=20.0),
        bc.Trapezoid(),
        bc.Initial(tip=0.1, p=1e-5, q=1e-5),
        t_end=150.0,
        controller=bc.InternalResonanceController(kdp=0.3, kdq=0.3),
        sample_dt=DT,
        method="DOP853",
        rtol=1e-8,
        atol=1e-11,
    )
    assert res.stats.complete
    g = res.gains
    ref = np.empty((res.t.size, 2))
    for i in range(res.t.size):
        eff = bc.System(
            m=1.0, omega_p=math.sqrt(24.0**2 - g["kp"][i]), omega_q=math.sqrt(20.0**2 - g["kq"][i])
        )
        f = frequencies(eff, float(res.s[i]), float(res.sdot[i]))
        ref[i] = f.omega3, f.omega2
    return res, ref


def test_estimate_from_a_simulated_tip_follows_the_linear_frequencies(set2):
    """The tip of a tuned, damped traverse against the linear (Omega_2, Omega_3) at t - lag.

    While the pair is closer than the window resolves (sigma * window < 2 pi, t < 100 here)
    and both modes carry comparable energy (internal resonance: the beat *is* the energy
    exchange), the tip oscillates at the carrier (Omega_2 + Omega_3) / 2, not at Omega_3: the
    estimate follows the centre (measured median 2e-4, max 0.030 as the pair starts to
    resolve: examples/estimator_study.py, block simulation). Later the pair is
    resolved and the q-like mode Omega_2 is the stronger in the tip: the estimate follows it.
    """
    res, ref = set2
    o3, o2 = ref[:, 0], ref[:, 1]
    tr = track(SineFit(window=10.0, hop=2), res.tip, DT, band=(3.516 / 1.4, 3.516 * 1.4))
    lag_k = round(tr.lag / DT)
    assert lag_k == 100  # 4.975 / 0.05 rounds to 99.5 -> 100 (0.025 of 0.005 rad/time^2 slope)
    early = np.flatnonzero((res.t >= 20.0) & (res.t < 100.0))
    early = early[np.isfinite(tr.value[early])]
    centre = 0.5 * (o3 + o2)[early - lag_k]
    err = np.abs(tr.value[early] - centre)
    assert np.median(err) < 2e-3
    assert np.max(err) < 0.05
    # ... and not at Omega_3 once the pair has split (sigma > 0.1 from t ~ 75)
    split = (o2 - o3)[early - lag_k] > 0.1
    assert np.min(np.abs(tr.value[early][split] - o3[early - lag_k][split])) > 0.02
    # the fitted tone explains less where the pair starts to resolve (min 0.87 when written)
    assert np.min(tr.confidence[early]) > 0.8
    late = np.flatnonzero((res.t >= 110.0) & (res.t < 150.0))
    e2 = np.abs(tr.value[late] - o2[late - lag_k])
    e3 = np.abs(tr.value[late] - o3[late - lag_k])
    assert np.median(e2) < 0.1  # measured 0.054
    assert np.median(e3) > 0.3  # measured 0.66: it is Omega_2, not Omega_3
    # the tip is harmonic-rich enough to matter here only at the percent level: 2x, 3x
    fit = fit_tone(res.tip[1800:2200], (2.5 * DT, 4.9 * DT), harmonics=3)
    assert 0.005 < fit.amplitudes[1] / fit.amplitudes[0] < 0.1


# ------------------------------------------------------------------ specs and interface
@pytest.mark.parametrize(
    "spec",
    [
        SineFit(window=7.5, harmonics=2, detrend="linear", hop=3, band=(1.0, 1.9)),
        DFTPeak(window=12.0, hop=2),
        NotchFilter(memory=3.0, bandwidth=0.2, band=(2.0, 3.0)),
    ],
)
def test_config_form_round_trips(spec):
    d = spec.to_dict()
    assert d["kind"] in ESTIMATORS
    back = estimator_from_dict(d)
    assert back == spec and hash(back) == hash(spec)
    if spec.band is not None:
        assert d["band"] == list(spec.band)


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda: SineFit(window=0.0), "estimator.window"),
        (lambda: SineFit(harmonics=0), "harmonics"),
        (lambda: SineFit(detrend="cubic"), "detrend"),
        (lambda: SineFit(hop=0), "estimator.hop"),
        (lambda: SineFit(band=(3.0, 2.0)), "estimator.band[1]"),
        (lambda: SineFit(band=(1.0,)), "estimator.band must be a pair"),
        (lambda: SineFit(window=0.2).tracker(0.05), "needs at least 8"),
        (lambda: SineFit().tracker(0.0), "dt"),
        (lambda: NotchFilter(memory=0.01).tracker(0.05), "must exceed dt"),
        (lambda: NotchFilter(bandwidth=50.0).tracker(0.05), "estimator.bandwidth"),
        (lambda: SineFit().tracker(0.05).set_band(1.0, 100.0), "band[1]"),
        (lambda: SineFit().tracker(0.05).update(math.nan), "sample"),
        (lambda: estimator_from_dict({"kind": "pll"}), "estimator.kind"),
        (lambda: estimator_from_dict({"kind": "notch", "window": 3}), "unknown key 'window'"),
        (lambda: fit_tone(np.ones(4)), "at least 8"),
        (lambda: crb_frequency(1, 1.0), "n = 1"),
    ],
)
def test_bad_inputs_raise_naming_the_field(make, needle):
    with pytest.raises(ValueError, match=re.escape(needle)):
        make()


def test_track_result_exports_and_plots():
    t = np.arange(0.0, 40.0, DT)
    tr = track(SineFit(window=10.0, hop=10), np.cos(3.0 * t), DT, band=lambda _t: (2.0, 4.0))
    ds = tr.to_xarray()
    assert ds["omega_hat"].attrs["units"] == "1"  # rad per unit of tau: nondimensional
    assert ds.attrs["Conventions"] == "CF-1.8" and ds.attrs["lag"] == pytest.approx(4.975)
    assert np.isnan(ds["omega_hat"].values[0]) and ds["omega_hat"].values[-1] == pytest.approx(3)
    fig = tr.plot(reference=(t, np.full(t.size, 3.0)))
    assert len(fig.axes) == 2
    import matplotlib.pyplot as plt

    plt.close(fig)


@pytest.mark.slow
def test_docs_quote_what_the_study_computes():
    """docs/response_tuning.md's blocks are examples/estimator_study.py's output (~2 min)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
    import estimator_study as study

    for name, make in study.BLOCKS.items():
        if name in study.UNCHECKED:
            continue
        problems = study.compare(study.doc_block(name), make())
        assert not problems, f"block {name}: {problems} (rerun the study with --write)"
