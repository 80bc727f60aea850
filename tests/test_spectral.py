"""Spectral analysis (thesis sec. 1.4.3, 4.2)."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from beamcart.analysis.spectral import harmonic_fractions, label_peaks, psd, resample, spectrogram


def _signal(dt=0.01, T=400.0, seed=0):
    t = np.arange(0, T, dt)
    rng = np.random.default_rng(seed)
    x = 0.7 * np.sin(2.3 * t) + 0.2 * np.cos(9.1 * t + 0.4) + 0.05 * rng.normal(size=t.size)
    return t, x


def test_parseval_density_integrates_to_mean_square():
    t, x = _signal()
    sp = psd(t, x, nperseg=8192, scaling="density")
    integral = np.sum(sp.power) * (sp.omega[1] - sp.omega[0])
    assert abs(integral / np.mean(x**2) - 1) < 0.01


def test_sinusoid_peak_at_its_frequency_with_mean_square_height():
    dt, w0, A = 0.01, 3.7, 0.3
    t = np.arange(0, 400, dt)
    sp = psd(t, A * np.sin(w0 * t), nperseg=16384)
    k = int(np.argmax(sp.power))
    assert abs(sp.omega[k] - w0) <= sp.resolution  # within one bin
    # "mean squared amplitude": the peak is A^2/2 when the line falls on a bin; Hann scalloping
    # loses at most 1.42 dB (factor 0.72) between bins
    assert 0.72 * A**2 / 2 < sp.power[k] <= A**2 / 2 * 1.0001


def test_thesis_default_fft_length_and_record_limit():
    t, x = _signal(dt=0.00529)  # thesis's step: 32768 points = 173 time units
    sp = psd(t, x)
    assert sp.nperseg == 32768 and sp.segments == 3
    assert_allclose(sp.resolution, 2 * math.pi / (32768 * 0.00529))
    short = psd(t[:5000], x[:5000])
    assert short.nperseg == 5000 and short.segments == 1


@pytest.mark.parametrize("h", [0.2, 0.1])
def test_cubic_resampling_is_fourth_order(h):
    f = lambda t: np.sin(1.3 * t) + 0.5 * np.cos(0.7 * t)  # noqa: E731
    err = []
    for hh in (h, h / 2):
        t = np.arange(0, 50 + 1e-9, hh)
        tu, xu = resample(t, f(t), 0.00529)
        inner = (tu > 1) & (tu < 49)
        err.append(np.max(np.abs(xu[inner] - f(tu[inner]))))
    assert_allclose(np.log2(err[0] / err[1]), 4.0, atol=0.3)


def test_resample_and_psd_validation():
    with pytest.raises(ValueError, match="strictly increasing"):
        resample(np.array([0, 1, 1, 2.0]), np.zeros(4), 0.1)
    with pytest.raises(ValueError, match="uniformly spaced"):
        psd(np.array([0, 1, 3, 4, 5.0, 6, 7, 8]), np.zeros(8))
    with pytest.raises(ValueError, match="scaling"):
        psd(np.arange(100.0), np.zeros(100), scaling="power")


def test_spectrogram_times_are_segment_centres_and_track_a_chirp():
    dt = 0.01
    t = np.arange(0, 200, dt)
    w = 2.0 + 0.02 * t  # instantaneous frequency
    x = np.sin(2.0 * t + 0.01 * t**2)
    sg = spectrogram(t, x, nperseg=2048)
    assert_allclose(sg.t[0], 1024 * dt, atol=dt)  # centre of the first segment
    peak = sg.omega[np.argmax(sg.power, axis=0)]
    assert np.max(np.abs(peak - np.interp(sg.t, t, w))) < 2 * (sg.omega[1] - sg.omega[0])


def test_peak_labels_and_harmonic_fractions():
    dt, w3 = 0.01, 1.5
    t = np.arange(0, 300, dt)
    even = np.sin(2 * w3 * t) + 0.3 * np.sin(4 * w3 * t)
    odd = np.sin(w3 * t) + 0.3 * np.sin(3 * w3 * t)
    labels = label_peaks(psd(t, even, nperseg=8192), w3, count=2)
    assert [lab["multiple"] for lab in labels] == [2, 4]
    assert all(lab["parity"] == "even" for lab in labels)
    for x, expect in ((even, 1.0), (odd, 0.0)):
        sg = spectrogram(t, x, nperseg=2048)
        hf = harmonic_fractions(sg, np.full(sg.t.size, w3))
        assert abs(hf["record_even_fraction"] - expect) < 1e-3


def test_peaks_below_the_relative_threshold_are_not_listed():
    # issue #10, item 9: summary.json listed "peaks" at 1e-30 of the largest
    from beamcart.analysis.spectral import PEAK_THRESHOLD

    dt = 0.01
    t = np.arange(0, 300, dt)
    x = np.sin(2.3 * t) + 1e-5 * np.sin(9.1 * t)  # the weak line has 1e-10 of the power
    sp = psd(t, x, nperseg=8192)
    assert PEAK_THRESHOLD == 1e-6
    strong = label_peaks(sp, count=12)
    assert len(strong) >= 1 and all(p["relative_power"] >= PEAK_THRESHOLD for p in strong)
    assert all(abs(p["omega"] - 9.1) > 0.5 for p in strong)
    weak = label_peaks(sp, count=12, threshold=0.0)
    assert any(abs(p["omega"] - 9.1) < 2 * sp.resolution for p in weak)


def test_harmonic_labels_only_with_an_omega3_and_within_resolution():
    from beamcart.analysis.spectral import within_resolution

    dt, w3 = 0.01, 1.5
    t = np.arange(0, 300, dt)
    sp = psd(t, np.sin(2 * w3 * t), nperseg=8192)
    (peak,) = label_peaks(sp, count=1)
    assert peak["multiple"] is None and peak["parity"] is None and peak["offset"] is None
    # a record over which Omega_3 sweeps 3.5 -> 0.65 must not be labelled from its mean
    assert not within_resolution(np.linspace(3.5, 0.65, 50), sp.resolution)
    assert within_resolution(np.full(50, w3) + 0.2 * sp.resolution, sp.resolution)


def test_peaks_are_matched_to_the_band_a_beam_mode_sweeps():
    dt = 0.01
    t = np.arange(0, 300, dt)
    sp = psd(t, np.sin(22.2 * t) + np.sin(40.0 * t), nperseg=8192)
    labels = label_peaks(sp, beam=np.array([[22.0, 22.4], [61.7, 61.9]]), count=4)
    by = {round(p["omega"]): p["beam"] for p in labels}
    assert by[22] == 1 and by[40] is None
