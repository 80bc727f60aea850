"""Spectral analysis (thesis sec. 1.4.3, 4.2): resampling, Welch PSD, spectrograms, peak labels.

Thin wrappers over :func:`scipy.signal.welch` and :func:`scipy.signal.spectrogram` that keep the
sampling step with the data and express frequencies in **rad per unit (nondimensional) time**.
How they differ from SciPy:

* frequencies are angular, ``omega = 2 pi f``;
* ``scaling="spectrum"`` is SciPy's ``"spectrum"``: the "mean squared amplitude" of the thesis
  (a sinusoid ``A sin(w t)`` gives a peak of height ``A^2 / 2`` at ``w``; summing bins does not
  give the mean square, because the Hann window spreads a line over ~1.5 bins);
* ``scaling="density"`` is SciPy's ``"density"`` divided by ``2 pi``, a density per rad/unit time:
  ``int P(omega) d omega`` equals the mean square of the signal (Parseval);
* no detrending (the thesis analyses the raw response); one-sided; Hann window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.signal
from scipy.interpolate import CubicSpline

from ..model.params import check_real

__all__ = [
    "PEAK_THRESHOLD",
    "THESIS_DT",
    "THESIS_NFFT",
    "Spectrogram",
    "Spectrum",
    "harmonic_fractions",
    "label_peaks",
    "psd",
    "resample",
    "spectrogram",
    "within_resolution",
]

#: Mean step of the thesis's resampled record (sec. 4.3, Fig. 4.4) and its FFT length.
THESIS_DT = 0.00529
THESIS_NFFT = 32768


def resample(t: np.ndarray, x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Cubic-spline resampling of ``x(t)`` (any increasing ``t``) onto a uniform step ``dt``.

    Not-a-knot cubic spline: the error is O(h^4) in the input spacing h for smooth signals.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.ndim != 1 or t.shape != x.shape[:1] or t.size < 4:
        raise ValueError("t must be 1-D with >= 4 samples, matching the first axis of x")
    if np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    dt = check_real(
        "dt", dt, lo=0.0, lo_open=True, hi=float(t[-1] - t[0]), hi_from="the length of the record"
    )
    tu = t[0] + dt * np.arange(math.floor((t[-1] - t[0]) / dt + 1e-9) + 1)
    return tu, CubicSpline(t, x, axis=0)(tu)


def _uniform_dt(t: np.ndarray) -> float:
    d = np.diff(np.asarray(t, dtype=float))
    if d.size == 0 or np.ptp(d) > 1e-6 * d.mean():
        raise ValueError("samples must be uniformly spaced (use beamcart.spectral.resample)")
    return float(d.mean())


@dataclass(frozen=True, eq=False)
class Spectrum:
    """One-sided Welch power spectrum.

    Attributes
    ----------
    omega : numpy.ndarray
        Angular frequencies (rad per unit time).
    power : numpy.ndarray
        Power per frequency bin (``scaling="spectrum"``) or density per rad/unit time.
    scaling : str
    dt : float
        Sampling step used.
    nperseg, noverlap, segments : int
        Welch parameters and the number of averaged segments.
    """

    omega: np.ndarray
    power: np.ndarray
    scaling: str
    dt: float
    nperseg: int
    noverlap: int
    segments: int

    @property
    def resolution(self) -> float:
        """Bin spacing in rad per unit time, ``2 pi / (nperseg dt)``."""
        return 2.0 * math.pi / (self.nperseg * self.dt)

    def band(self, lo: float, hi: float) -> Spectrum:
        """Return the part of the spectrum with ``lo <= omega <= hi`` (zoomed band).

        Parameters
        ----------
        lo, hi : float
            Band edges (rad per unit time), both included.

        Returns
        -------
        Spectrum
            Same scaling and Welch parameters, only the bins inside the band.
        """
        k = (self.omega >= lo) & (self.omega <= hi)
        return Spectrum(
            self.omega[k],
            self.power[k],
            self.scaling,
            self.dt,
            self.nperseg,
            self.noverlap,
            self.segments,
        )


def _welch_params(n: int, nperseg: int | None, noverlap: int | None) -> tuple[int, int]:
    nps = THESIS_NFFT if nperseg is None else int(nperseg)
    if nps < 8:
        raise ValueError(f"nperseg = {nps} must be >= 8")
    nps = min(nps, n)  # "where the record allows"
    nov = nps // 2 if noverlap is None else int(noverlap)
    if not 0 <= nov < nps:
        raise ValueError(f"noverlap = {nov} must be in [0, nperseg = {nps})")
    return nps, nov


def psd(
    t: np.ndarray,
    x: np.ndarray,
    nperseg: int | None = None,
    noverlap: int | None = None,
    scaling: str = "spectrum",
) -> Spectrum:
    """One-sided Welch PSD of uniformly sampled ``x(t)`` with a Hann window.

    ``nperseg`` defaults to the thesis's 32768 (or the whole record if shorter), ``noverlap`` to
    half a segment. See the module docstring for the two scalings.
    """
    if scaling not in ("spectrum", "density"):
        raise ValueError(f"scaling = {scaling!r} is not one of spectrum, density")
    dt = _uniform_dt(t)
    x = np.asarray(x, dtype=float)
    nps, nov = _welch_params(x.size, nperseg, noverlap)
    f, p = scipy.signal.welch(
        x,
        fs=1.0 / dt,
        window="hann",
        nperseg=nps,
        noverlap=nov,
        detrend=False,
        return_onesided=True,
        scaling=scaling,
    )
    if scaling == "density":
        p = p / (2.0 * math.pi)
    segments = 1 + (x.size - nps) // (nps - nov)
    return Spectrum(2.0 * math.pi * f, p, scaling, dt, nps, nov, segments)


@dataclass(frozen=True, eq=False)
class Spectrogram:
    """Short-time power: ``power[frequency, time]`` at segment-centre times ``t``."""

    t: np.ndarray
    omega: np.ndarray
    power: np.ndarray
    dt: float
    nperseg: int
    noverlap: int

    def band(self, lo: float, hi: float) -> Spectrogram:
        """Return the frequency rows with ``lo <= omega <= hi`` (zoomed band), all times.

        Parameters
        ----------
        lo, hi : float
            Band edges (rad per unit time), both included.

        Returns
        -------
        Spectrogram
        """
        k = (self.omega >= lo) & (self.omega <= hi)
        return Spectrogram(
            self.t, self.omega[k], self.power[k], self.dt, self.nperseg, self.noverlap
        )


def spectrogram(
    t: np.ndarray, x: np.ndarray, nperseg: int = 2048, noverlap: int | None = None
) -> Spectrogram:
    """Spectrogram on short overlapped Hann segments (default 2048 samples, 75 % overlap).

    Power density per rad/unit time (SciPy ``scaling="density"`` / 2 pi); times are segment
    centres measured from ``t[0]``.
    """
    dt = _uniform_dt(t)
    x = np.asarray(x, dtype=float)
    nps, nov = _welch_params(x.size, nperseg, 3 * nperseg // 4 if noverlap is None else noverlap)
    f, tt, p = scipy.signal.spectrogram(
        x,
        fs=1.0 / dt,
        window="hann",
        nperseg=nps,
        noverlap=nov,
        detrend=False,
        scaling="density",
        mode="psd",
    )
    return Spectrogram(float(t[0]) + tt, 2.0 * math.pi * f, p / (2.0 * math.pi), dt, nps, nov)


#: Default relative threshold of :func:`label_peaks`: peaks below this fraction of the largest
#: power in the spectrum are not listed (they are leakage and round-off, not lines).
PEAK_THRESHOLD = 1e-6


def within_resolution(freq: Any, resolution: float) -> bool:
    """Tell whether a frequency history stays within one frequency bin over a record.

    Labelling a whole-record peak by a multiple of Omega_3 (or by a beam frequency) is meaningful
    only if that frequency moves by less than the resolution over the record; otherwise the
    labels must come from time-resolved spectra (:func:`harmonic_fractions`).

    Parameters
    ----------
    freq : array_like
        The frequency over the record (rad per unit time), e.g. Omega_3(t) along the path.
    resolution : float
        Bin spacing of the spectrum (:attr:`Spectrum.resolution`).

    Returns
    -------
    bool
        ``max(freq) - min(freq) <= resolution``.
    """
    f = np.asarray(freq, dtype=float)
    return bool(np.ptp(f) <= resolution) if f.size else True


def label_peaks(
    spec: Spectrum,
    omega3: float | None = None,
    beam: Any = None,
    count: int = 12,
    tol: float | None = None,
    threshold: float = PEAK_THRESHOLD,
) -> list[dict[str, Any]]:
    """Find the ``count`` most prominent peaks above ``threshold`` of the largest power.

    Peaks are those of ``log10(power)`` with a prominence of at least 0.5 (half a decade) and a
    power of at least ``threshold * max(power)``. They are labelled by the nearest multiple of
    ``omega3`` only if ``omega3`` is given: pass it only for a record over which Omega_3 stays
    within the resolution (:func:`within_resolution`), never a record mean of a frequency that
    sweeps.

    Parameters
    ----------
    spec : Spectrum
        The spectrum searched.
    omega3 : float, optional
        Omega_3 (rad per unit time), > 0; default no harmonic labels.
    beam : array_like, optional
        Beam frequencies to match peaks against (rad per unit time), shape ``(k,)``, or the
        bands ``(k, 2)`` they sweep over the record (``[low, high]`` per mode).
    count : int
        Largest number of peaks returned.
    tol : float, optional
        Largest distance from a peak to a matched beam frequency or band; default 3 bins
        (``3 * spec.resolution``).
    threshold : float
        Relative power threshold, in [0, 1) (default :data:`PEAK_THRESHOLD`).

    Returns
    -------
    list of dict
        One per peak, in ascending frequency: ``omega``, ``power``, ``relative_power``
        (``power / max(power)``), ``multiple`` (nearest integer k >= 1 of k Omega_3),
        ``offset`` (omega - k Omega_3), ``parity`` ("even"/"odd") -- these three None without
        ``omega3`` -- and ``beam`` (1-based index of the nearest beam frequency or band within
        ``tol``, else None).

    Raises
    ------
    ValueError
        If ``omega3`` is given and not a positive finite number, or ``threshold`` is not in
        [0, 1).
    """
    if omega3 is not None:
        omega3 = check_real("omega3", omega3, lo=0.0, lo_open=True)
    threshold = check_real("threshold", threshold, lo=0.0, hi=1.0, hi_open=True)
    tol = 3 * spec.resolution if tol is None else tol
    pmax = float(np.max(spec.power)) if spec.power.size else 0.0
    logp = np.log10(np.maximum(spec.power, 1e-300))
    idx, props = scipy.signal.find_peaks(logp, prominence=0.5)
    keep = spec.power[idx] >= threshold * pmax
    idx, prom = idx[keep], props["prominences"][keep]
    order = np.argsort(prom)[::-1][:count]
    bands = None
    if beam is not None and len(beam):
        b = np.asarray(beam, dtype=float)
        bands = np.column_stack([b, b]) if b.ndim == 1 else b
    out = []
    for i in sorted(idx[order], key=lambda j: spec.omega[j]):
        w = float(spec.omega[i])
        nb = None
        if bands is not None:
            dist = np.maximum(bands[:, 0] - w, 0.0) + np.maximum(w - bands[:, 1], 0.0)
            j = int(np.argmin(dist))
            nb = j + 1 if dist[j] <= tol else None
        k = None if omega3 is None else max(1, round(w / omega3))
        out.append(
            {
                "omega": w,
                "power": float(spec.power[i]),
                "relative_power": float(spec.power[i] / pmax),
                "multiple": k,
                "offset": None if k is None or omega3 is None else w - k * omega3,
                "parity": None if k is None else ("even" if k % 2 == 0 else "odd"),
                "beam": nb,
            }
        )
    return out


def harmonic_fractions(
    sg: Spectrogram, omega3: np.ndarray, kmax: int = 8, halfwidth: float = 0.25
) -> dict[str, Any]:
    """Share of power near even vs odd multiples of a time-varying Omega_3, per time slice.

    For each slice, bins with ``|omega / Omega_3(t) - k| < halfwidth`` (k = 1..kmax) are summed
    into an even-k and an odd-k total; ``even_fraction = even / (even + odd)``. The record value
    weights slices by their harmonic power.
    """
    omega3 = np.asarray(omega3, dtype=float)
    if omega3.shape != sg.t.shape:
        raise ValueError("omega3 must give one value per spectrogram time slice")
    ratio = sg.omega[:, None] / omega3[None, :]
    k = np.rint(ratio)
    near = (np.abs(ratio - k) < halfwidth) & (k >= 1) & (k <= kmax)
    even = np.where(near & (k % 2 == 0), sg.power, 0.0).sum(axis=0)
    odd = np.where(near & (k % 2 == 1), sg.power, 0.0).sum(axis=0)
    tot = even + odd
    with np.errstate(invalid="ignore"):
        frac = np.where(tot > 0, even / tot, np.nan)
    weighted = float(np.nansum(even) / np.nansum(tot)) if np.nansum(tot) > 0 else float("nan")
    return {"t": sg.t, "even_fraction": frac, "record_even_fraction": weighted}
