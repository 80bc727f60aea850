"""Spectral analysis (thesis sec. 1.4.3, 4.2)."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from beamcart.spectral import harmonic_fractions, label_peaks, psd, resample, spectrogram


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
