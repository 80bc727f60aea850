"""Online estimation of the dominant beam frequency from a sampled signal (issue #12, item 2).

Three estimators behind one interface. Each is a frozen, validated *spec* (a config entry, with
``kind`` and :meth:`to_dict`) whose :meth:`tracker` makes the stateful object a controller feeds
one sample at a time:

* :class:`SineFit` -- sliding-window nonlinear least-squares fit of a sinusoid (optionally with
  harmonics ``2 w, 3 w, ...`` and a constant or linear trend), the maximum-likelihood estimator
  for a tone in white Gaussian noise; global search on a zero-padded periodogram of the window
  restricted to a band, then Brent refinement of the exact least-squares cost.
* :class:`DFTPeak` -- Hann-windowed DFT of the window, the largest bin in the band, and the
  exact three-bin interpolation of the Hann main lobe (``delta = (2 a - 1) / (1 + a)``).
* :class:`NotchFilter` -- a recursive constrained-pole adaptive notch filter (poles at radius
  ``rho`` behind the zeros on the unit circle) whose coefficient ``a = -2 cos w`` is estimated
  by exponentially weighted least squares (pseudo-linear regression); O(1) per sample.

The interface of a tracker (:class:`FrequencyTracker`): ``update(sample) -> float | None``
(the current estimate in rad per unit time, None until the first one), ``value``,
``confidence`` (in [0, 1]: the fraction of the signal the fitted tone explains; 0 when the
estimate is pinned to an edge of the search band), ``std`` (nominal standard deviation, from the
Cramer-Rao bound at the estimated signal-to-noise ratio), ``lag`` (units of tau: how long ago
the frequency the estimate refers to was current), ``set_band(lo, hi)`` and ``reset()``.

Lag of a sliding-window fit (stated in ``docs/response_tuning.md``, tested): for a linear chirp
``w(n) = w_0 + beta n`` the window's phase about its centre ``c = n_last - (N - 1) / 2`` is
``phi_c + w_c (n - c) + beta (n - c)^2 / 2``; the quadratic part is even about ``c``, so the
least-squares cost of a constant-frequency fit is even in ``w - w_c`` and its maximum is at
``w_c = w(c)``: the estimate is the frequency ``(N - 1) / 2`` samples ago. For the notch
filter the lag is the mean age of its exponentially weighted regression, ``1 / (1 - lambda)``
samples (= ``memory``); its resonant prefilter adds none while it tracks (see
:attr:`NotchTracker.lag`).

Cramer-Rao bound (Rife & Boorstyn 1974; Kay, *Fundamentals of Statistical Signal Processing I*,
1993, eq. 3.41): for ``A cos(w n + phi) + noise`` of variance ``sigma^2``, N samples, unit
spacing, ``var(w_hat) >= 12 / (SNR N (N^2 - 1))`` rad^2/sample^2 with ``SNR = A^2 / (2
sigma^2)``; with harmonics of amplitudes ``A_k`` the bound on the fundamental is ``24 sigma^2 /
(N (N^2 - 1) sum k^2 A_k^2)``. :func:`crb_frequency` evaluates it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from ..core.memo import Memo
from ..model.params import check_real

if TYPE_CHECKING:  # pragma: no cover
    import xarray as xr
    from matplotlib.figure import Figure

__all__ = [
    "DETRENDS",
    "ESTIMATORS",
    "DFTPeak",
    "DFTPeakTracker",
    "FrequencyTracker",
    "NotchFilter",
    "NotchTracker",
    "SineFit",
    "SineFitTracker",
    "ToneFit",
    "Track",
    "crb_frequency",
    "estimator_from_dict",
    "fit_tone",
    "track",
]

#: Trend models fitted jointly with the tone: none, a constant, a constant and a slope.
DETRENDS = ("none", "mean", "linear")
#: Smallest window in samples (fewer cannot separate a tone from a trend).
MIN_WINDOW = 8
#: Parabolic refinement of the fit: stages, and the factor the spacing shrinks by per stage
#: (quadratic convergence: 4 stages from a quarter-bin start reach ~1e-12 rad/sample).
REFINE_STAGES = 4
REFINE_SHRINK = 32.0


def crb_frequency(n: int, snr: float, amplitudes: Any = None) -> float:
    """Cramer-Rao bound on the variance of a tone's frequency, rad^2 per sample^2.

    ``12 / (SNR N (N^2 - 1))`` for one real tone with ``SNR = A^2 / (2 sigma^2)`` (Kay 1993,
    eq. 3.41). With ``amplitudes = (A_1, A_2, ...)`` of the harmonics relative to the noise
    standard deviation (``A_k / sigma``), the bound on the fundamental, ``24 / (N (N^2 - 1)
    sum k^2 (A_k / sigma)^2)``; ``snr`` is then ignored.

    Parameters
    ----------
    n : int
        Number of samples, >= 2.
    snr : float
        ``A^2 / (2 sigma^2)``, > 0 (linear, not dB).
    amplitudes : array_like, optional
        Harmonic amplitudes in units of the noise standard deviation.

    Returns
    -------
    float
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 2:
        raise ValueError(f"n = {n!r} must be an integer >= 2")
    nn = float(n)
    if amplitudes is not None:
        a = np.asarray(amplitudes, dtype=float)
        k = np.arange(1, a.size + 1)
        return 24.0 / (nn * (nn * nn - 1.0) * float(np.sum(k**2 * a**2)))
    snr = check_real("snr", snr, lo=0.0, lo_open=True)
    return 12.0 / (snr * nn * (nn * nn - 1.0))


@dataclass(frozen=True, eq=False)
class ToneFit:
    """Least-squares fit of a tone (and harmonics) to one window; frequencies in rad/sample.

    Attributes
    ----------
    omega : float
        Fundamental frequency (rad per sample).
    amplitudes : numpy.ndarray
        Amplitude of each harmonic ``k = 1..H``.
    confidence : float
        Fraction of the detrended window's energy the harmonics explain, in [0, 1]; 0 when the
        maximum is on an edge of the band (no peak inside it).
    noise_var : float
        Residual variance per sample (``|residual|^2 / (N - p - 1)``).
    std : float
        Nominal standard deviation of ``omega`` (rad per sample): the Cramer-Rao bound at the
        fitted amplitudes and residual variance.
    edge : bool
        The maximum is on an edge of the search band.
    """

    omega: float
    amplitudes: np.ndarray
    confidence: float
    noise_var: float
    std: float
    edge: bool


def _trend_columns(nc: np.ndarray, detrend: str) -> list[np.ndarray]:
    cols = []
    if detrend in ("mean", "linear"):
        cols.append(np.ones_like(nc))
    if detrend == "linear":
        cols.append(nc / max(1.0, float(nc[-1])))
    return cols


class _Window:
    """Precomputed pieces of the least-squares fit for one window length and model."""

    def __init__(self, n: int, harmonics: int, detrend: str) -> None:
        self.n = n
        self.h = harmonics
        self.nc = np.arange(n) - (n - 1) / 2.0  # centred: phase reference at the window centre
        self.kn = np.outer(np.arange(1, harmonics + 1), self.nc)  # (H, N)
        trend = _trend_columns(self.nc, detrend)
        self.trend = np.array(trend).T if trend else np.zeros((n, 0))
        self.q_trend = np.linalg.qr(self.trend)[0] if trend else self.trend
        self.nfft = 1 << max(math.ceil(math.log2(4 * n)), 4)

    def design(self, w: float) -> np.ndarray:
        ph = w * self.kn
        return np.hstack([self.trend, np.cos(ph).T, np.sin(ph).T])

    def explained(self, w: float, y: np.ndarray) -> float:
        """``|P(w) y|^2``: energy of ``y`` in the span of the trend and the harmonics of w."""
        q = np.linalg.qr(self.design(w))[0]
        b = q.T @ y
        return float(b @ b)

    def explained_batch(self, ws: np.ndarray, y: np.ndarray) -> np.ndarray:
        """:meth:`explained` for several frequencies at once (normal equations, batched)."""
        ph = ws[:, None, None] * self.kn[None]  # (M, H, N)
        m = ws.size
        x = np.concatenate(
            [np.broadcast_to(self.trend.T, (m, *self.trend.T.shape)), np.cos(ph), np.sin(ph)],
            axis=1,
        )  # (M, p, N)
        g = x @ np.swapaxes(x, 1, 2)
        b = x @ y
        return np.einsum("mp,mp->m", b, np.linalg.solve(g, b[..., None])[..., 0])

    def refine(self, y: np.ndarray, w0: float, step: float, lo: float, hi: float) -> float:
        """Maximise :meth:`explained` near ``w0`` (within ``step``) inside ``[lo, hi]``.

        Successive three-point parabolic steps on the exact cost, the spacing shrinking
        :data:`REFINE_SHRINK`-fold each time (a Newton iteration with difference derivatives,
        quadratically convergent near the maximum); a vertex outside the bracket is moved to
        its edge, and three points that are not concave (or cross the bracket) give their best
        point.
        """
        a, b = max(lo, w0 - step), min(hi, w0 + step)
        if b <= a:
            return a
        w = min(max(w0, a), b)
        h = 0.5 * step
        for _ in range(REFINE_STAGES):
            ws = np.array([w - h, w, w + h])
            clipped = bool(ws[0] < a or ws[2] > b)
            ws = np.clip(ws, a, b)  # at the bracket's edge: the best point, no parabola
            j = self.explained_batch(ws, y)
            den = j[0] - 2.0 * j[1] + j[2]
            w = float(ws[int(np.argmax(j))])
            if not clipped and den < 0.0:  # concave: the vertex, kept inside the bracket
                w = min(max(float(ws[1] + 0.5 * h * (j[0] - j[2]) / den), a), b)
            h /= REFINE_SHRINK
        return float(w)


_WINDOWS = Memo("estimate.windows", 32)


def _window(n: int, harmonics: int, detrend: str) -> _Window:
    return _WINDOWS.get_or_compute((n, harmonics, detrend), lambda: _Window(n, harmonics, detrend))


def _check_band(band: Any, hi_limit: float, name: str = "band") -> tuple[float, float]:
    if not isinstance(band, tuple | list | np.ndarray) or len(band) != 2:
        raise ValueError(f"{name} must be a pair (lo, hi), got {band!r}")
    nyq = "the Nyquist frequency pi / dt"
    lo = check_real(
        f"{name}[0]", band[0], lo=0.0, lo_open=True, hi=hi_limit, hi_open=True, hi_from=nyq
    )
    hi = check_real(
        f"{name}[1]", band[1], lo=lo, lo_open=True, hi=hi_limit, lo_from=f"{name}[0]", hi_from=nyq
    )
    return lo, hi


def fit_tone(
    y: Any,
    band: tuple[float, float] | None = None,
    harmonics: int = 1,
    detrend: str = "mean",
) -> ToneFit:
    """Maximum-likelihood (least-squares) fit of a tone with harmonics to one window.

    Model ``y_n = trend_n + sum_k a_k cos(k w n') + b_k sin(k w n')`` with ``n'`` the sample
    index from the window centre; ``w`` maximises the energy ``|P(w) y|^2`` explained by the
    model (for white Gaussian noise, the likelihood). The global maximum in the band is located
    on a zero-padded (4 N or more) periodogram of the detrended window, summed over the
    harmonics (``sum_k |Y(k w)|^2``), and refined by bounded Brent iteration on the exact cost
    to 1e-12 rad/sample.

    Parameters
    ----------
    y : array_like
        The window, uniformly sampled, at least :data:`MIN_WINDOW` samples.
    band : (float, float), optional
        Search band ``(lo, hi)`` in rad per sample, ``0 < lo < hi <= pi``; default ``(2 pi / N,
        0.95 pi / H)``. Keep ``hi < 2 lo`` to exclude the harmonics and sub-harmonics of any
        frequency in the band.
    harmonics : int
        Number of harmonics in the model, ``H`` in 1..8 (1: a pure sinusoid).
    detrend : {"none", "mean", "linear"}
        Trend fitted jointly with the tone.

    Returns
    -------
    ToneFit
    """
    x = np.asarray(y, dtype=float)
    if x.ndim != 1 or x.size < MIN_WINDOW:
        raise ValueError(f"y must be 1-D with at least {MIN_WINDOW} samples, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("y must be finite")
    h = _check_harmonics(harmonics)
    d = _check_detrend(detrend)
    n = x.size
    lo, hi = (
        _check_band(band, math.pi, "band")
        if band is not None
        else (2 * math.pi / n, 0.95 * math.pi / h)
    )
    win = _window(n, h, d)
    yt = win.q_trend.T @ x if win.q_trend.shape[1] else np.zeros(0)
    e_trend = float(yt @ yt)
    e_total = float(x @ x)
    e_ac = e_total - e_trend  # energy left after the trend
    if e_ac <= 1e-300 * max(1.0, e_total):
        return ToneFit(math.nan, np.zeros(h), 0.0, 0.0, math.inf, False)
    # coarse global search: harmonic-summed zero-padded periodogram of the detrended window
    xd = x - win.q_trend @ yt if win.q_trend.shape[1] else x
    p = np.abs(np.fft.rfft(xd, win.nfft)) ** 2
    step = 2 * math.pi / win.nfft
    j = np.arange(math.ceil(lo / step), math.floor(hi / step) + 1)
    if j.size == 0:  # band narrower than the grid: its centre
        j = np.array([round(0.5 * (lo + hi) / step)])
    score = np.zeros(j.size)
    for k in range(1, h + 1):
        jk = k * j
        ok = jk < p.size
        score[ok] += p[jk[ok]]
    w0 = float(j[int(np.argmax(score))] * step)
    w = win.refine(x, w0, step, lo, hi)
    tol = 1e-7 * max(1.0, hi)
    edge = (w - lo <= tol) or (hi - w <= tol)
    # amplitudes and residual at the estimate
    design = win.design(w)
    coef, *_ = np.linalg.lstsq(design, x, rcond=None)
    nt = win.trend.shape[1]
    ca, sb = coef[nt : nt + h], coef[nt + h :]
    amps = np.hypot(ca, sb)
    fitted = design @ coef
    e_fit = float(fitted @ fitted)
    resid = max(e_total - e_fit, 0.0)
    dof = n - (nt + 2 * h + 1)
    noise_var = resid / dof if dof > 0 else 0.0
    conf = 0.0 if edge else float(min(max((e_fit - e_trend) / e_ac, 0.0), 1.0))
    weight = float(np.sum(np.arange(1, h + 1) ** 2 * amps**2))
    if noise_var > 0.0 and weight > 0.0:
        std = math.sqrt(24.0 * noise_var / (n * (n * n - 1.0) * weight))
    else:
        std = 0.0 if weight > 0.0 else math.inf
    return ToneFit(w, amps, conf, noise_var, std, bool(edge))


def _check_harmonics(h: Any) -> int:
    if isinstance(h, np.integer):
        h = int(h)
    if isinstance(h, bool) or not isinstance(h, int) or not 1 <= h <= 8:
        raise ValueError(f"harmonics = {h!r} must be an integer in [1, 8]")
    return h


def _check_detrend(d: Any) -> str:
    if d not in DETRENDS:
        raise ValueError(f"detrend = {d!r} is not one of {', '.join(DETRENDS)}")
    return str(d)


@runtime_checkable
class FrequencyTracker(Protocol):
    """What a controller needs of an online frequency estimator (see the module docstring)."""

    @property
    def dt(self) -> float:
        """Sample spacing, units of tau."""
        ...

    @property
    def value(self) -> float | None:
        """Current estimate (rad per unit time), None before the first."""
        ...

    @property
    def confidence(self) -> float:
        """In [0, 1]; 0 before the first estimate and when it is pinned to a band edge."""
        ...

    @property
    def std(self) -> float:
        """Nominal standard deviation of :attr:`value` (rad per unit time)."""
        ...

    @property
    def lag(self) -> float:
        """Age (units of tau) of the frequency the estimate refers to, at a new estimate."""
        ...

    @property
    def band(self) -> tuple[float, float]:
        """Search band (rad per unit time)."""
        ...

    def update(self, sample: float) -> float | None:
        """Take the next sample; return the current estimate (None before the first)."""
        ...

    def set_band(self, lo: float, hi: float) -> None:
        """Move the search band (rad per unit time), e.g. around the model's Omega_3."""
        ...

    def reset(self) -> None:
        """Forget every sample and estimate (the band is kept)."""
        ...


class _Spec:
    """What every estimator spec shares: its config form."""

    kind: ClassVar[str]

    def to_dict(self) -> dict[str, Any]:
        """Config form with ``kind`` (``band`` only if set).

        Returns
        -------
        dict
        """
        out: dict[str, Any] = {"kind": self.kind}
        for f in fields(self):  # type: ignore[arg-type]  # subclasses are dataclasses
            v = getattr(self, f.name)
            if v is not None:
                out[f.name] = list(v) if isinstance(v, tuple) else v
        return out


def _check_window_spec(spec: Any) -> None:
    """Validate and store the fields the windowed specs share (window, detrend, hop, band)."""
    set_ = object.__setattr__
    set_(spec, "window", check_real("estimator.window", spec.window, lo=0.0, lo_open=True))
    set_(spec, "detrend", _check_detrend(spec.detrend))
    set_(spec, "hop", _check_hop(spec.hop))
    set_(spec, "band", _check_spec_band(spec.band))


def _check_spec_band(band: Any) -> tuple[float, float] | None:
    if band is None:
        return None
    return _check_band(band, math.inf, "estimator.band")


class _TrackerBase:
    """Common state of the trackers: dt, band, the current estimate."""

    def __init__(self, dt: float, band: tuple[float, float] | None, default_lo: float) -> None:
        self._dt = check_real("dt", dt, lo=0.0, lo_open=True, hi=100.0)
        self._nyq = math.pi / self._dt
        self._band = (
            _check_band(band, self._nyq, "band")
            if band is not None
            else (default_lo, 0.95 * self._nyq)
        )
        self._clear()

    def _clear(self) -> None:
        self._value: float | None = None
        self._conf = 0.0
        self._std = math.inf
        self._count = 0

    @property
    def dt(self) -> float:
        """Sample spacing, units of tau."""
        return self._dt

    @property
    def value(self) -> float | None:
        """Current estimate (rad per unit time), None before the first."""
        return self._value

    @property
    def confidence(self) -> float:
        """In [0, 1]; 0 before the first estimate and when it is pinned to a band edge."""
        return self._conf

    @property
    def std(self) -> float:
        """Nominal standard deviation of :attr:`value` (rad per unit time), inf if none."""
        return self._std

    @property
    def band(self) -> tuple[float, float]:
        """Search band (rad per unit time)."""
        return self._band

    @property
    def count(self) -> int:
        """Samples taken since the last reset."""
        return self._count

    def set_band(self, lo: float, hi: float) -> None:
        """Move the search band.

        Parameters
        ----------
        lo, hi : float
            Band edges in rad per unit time, ``0 < lo < hi <= pi / dt``.
        """
        self._band = _check_band((lo, hi), self._nyq, "band")

    def reset(self) -> None:
        """Forget every sample and estimate (the band is kept)."""
        self._clear()


class _WindowTracker(_TrackerBase):
    """A ring buffer of the last N samples and an estimate every ``hop`` samples."""

    def __init__(self, dt: float, n: int, hop: int, band: tuple[float, float] | None) -> None:
        self._n = n
        self._hop = hop
        self._buf = np.zeros(2 * n)
        super().__init__(dt, band, 2 * math.pi / (n * dt))

    def _clear(self) -> None:
        super()._clear()
        self._buf = np.zeros(2 * self._n)

    @property
    def n_window(self) -> int:
        """Window length in samples."""
        return self._n

    @property
    def lag(self) -> float:
        """``(N - 1) / 2 * dt``: the estimate is the frequency at the window centre."""
        return 0.5 * (self._n - 1) * self._dt

    def window(self) -> np.ndarray:
        """Return the last N samples, oldest first (zeros before N samples were taken).

        Returns
        -------
        numpy.ndarray
        """
        i = self._count % self._n
        return self._buf[i : i + self._n].copy()

    def update(self, sample: float) -> float | None:
        """Take the next sample; refit every ``hop`` samples once the window is full.

        Parameters
        ----------
        sample : float
            The sensed signal.

        Returns
        -------
        float or None
            The current estimate in rad per unit time; None before the window first fills.
        """
        x = check_real("sample", sample)
        n = self._n
        i = self._count % n
        self._buf[i] = self._buf[i + n] = x  # doubled ring: any window is contiguous
        self._count += 1
        if self._count >= n and (self._count - n) % self._hop == 0:
            self._estimate(self.window())
        return self._value

    def _estimate(self, y: np.ndarray) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


#: Most samples in one window (a sample period far below the beam's periods is a unit error,
#: and the tracker's buffer holds two windows).
MAX_WINDOW = 1_000_000


def _check_window(window: Any, dt: float) -> int:
    n = round(window / dt)
    if n < MIN_WINDOW:
        raise ValueError(
            f"estimator.window = {window:g} holds {n} samples at dt = {dt:g} (the sample period, "
            f"sensors.dt_c); it needs at least {MIN_WINDOW}: lower dt_c or widen the window"
        )
    if n > MAX_WINDOW:
        raise ValueError(
            f"estimator.window = {window:g} holds {n:.3g} samples at dt = {dt:g} (the sample "
            f"period, sensors.dt_c); at most {MAX_WINDOW}: raise dt_c or shorten the window"
        )
    return int(n)


def _check_hop(hop: Any) -> int:
    if isinstance(hop, np.integer):
        hop = int(hop)
    if isinstance(hop, bool) or not isinstance(hop, int) or not 1 <= hop <= 1_000_000:
        raise ValueError(f"estimator.hop = {hop!r} must be an integer in [1, 1000000]")
    return hop


@dataclass(frozen=True)
class SineFit(_Spec):
    """Sliding-window least-squares sinusoid fit (maximum likelihood); see :func:`fit_tone`.

    The estimator chosen in ``docs/response_tuning.md``; its defaults are that choice.

    Parameters
    ----------
    window : float
        Window length in units of tau (``N = round(window / dt)`` samples, >= 8). The estimate
        lags by ``(N - 1) dt / 2``; its variance falls as ``N^-3``.
    harmonics : int
        Harmonics in the model (1..8). More than 1 removes the bias of harmonics of the tone
        and uses their information, but a band with ``hi < 2 lo`` is then needed to exclude the
        sub-harmonic ``w / 2``.
    detrend : {"none", "mean", "linear"}
        Trend fitted jointly (``"mean"``: a static deflection; ``"linear"``: also a drift).
    hop : int
        Refit every ``hop`` samples (>= 1); between refits the estimate is held.
    band : (float, float), optional
        Initial search band in rad per unit time (default ``(2 pi / window, 0.95 pi / dt)``);
        a controller moves it with ``set_band``.
    """

    kind: ClassVar[str] = "sine_fit"
    window: float = 10.0
    harmonics: int = 1
    detrend: str = "mean"
    hop: int = 1
    band: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        _check_window_spec(self)
        object.__setattr__(self, "harmonics", _check_harmonics(self.harmonics))

    def tracker(self, dt: float) -> SineFitTracker:
        """Return a fresh tracker sampling every ``dt`` (units of tau).

        Parameters
        ----------
        dt : float
            Sample spacing.

        Returns
        -------
        SineFitTracker
        """
        return SineFitTracker(self, dt)


class SineFitTracker(_WindowTracker):
    """Stateful :class:`SineFit`: ring buffer of N samples, :func:`fit_tone` every hop.

    Parameters
    ----------
    spec : SineFit
    dt : float
        Sample spacing (units of tau).
    """

    def __init__(self, spec: SineFit, dt: float) -> None:
        self.spec = spec
        dt = check_real("dt", dt, lo=0.0, lo_open=True, hi=100.0)
        super().__init__(dt, _check_window(spec.window, dt), spec.hop, spec.band)
        self.last_fit: ToneFit | None = None

    def _estimate(self, y: np.ndarray) -> None:
        lo, hi = self._band
        fit = fit_tone(y, (lo * self._dt, hi * self._dt), self.spec.harmonics, self.spec.detrend)
        self.last_fit = fit
        if math.isfinite(fit.omega):
            self._value = fit.omega / self._dt
            self._conf = fit.confidence
            self._std = fit.std / self._dt
        else:
            self._conf = 0.0


@dataclass(frozen=True)
class DFTPeak(_Spec):
    """Hann-windowed DFT peak with exact Hann three-bin interpolation.

    For a complex tone at bin ``k + delta`` the periodic-Hann spectrum gives ``|X_{k+1}| /
    |X_k| = (1 + delta) / (2 - delta)``, so ``delta = (2 a - 1) / (1 + a)`` with ``a`` the
    ratio of the larger neighbour to the peak (Grandke 1983). Exact for a complex tone; a real
    tone's negative-frequency image biases it slightly (Hann sidelobes fall as ``1/k^3``).

    Parameters
    ----------
    window : float
        Window length in units of tau (N samples, >= 8).
    detrend : {"none", "mean", "linear"}
        Trend removed (least squares) before windowing.
    hop : int
        Recompute every ``hop`` samples.
    band : (float, float), optional
        Search band in rad per unit time.
    """

    kind: ClassVar[str] = "dft_peak"
    window: float = 10.0
    detrend: str = "mean"
    hop: int = 1
    band: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        _check_window_spec(self)

    def tracker(self, dt: float) -> DFTPeakTracker:
        """Return a fresh tracker sampling every ``dt`` (units of tau).

        Parameters
        ----------
        dt : float
            Sample spacing.

        Returns
        -------
        DFTPeakTracker
        """
        return DFTPeakTracker(self, dt)


class DFTPeakTracker(_WindowTracker):
    """Stateful :class:`DFTPeak`.

    Parameters
    ----------
    spec : DFTPeak
    dt : float
        Sample spacing (units of tau).
    """

    def __init__(self, spec: DFTPeak, dt: float) -> None:
        self.spec = spec
        dt = check_real("dt", dt, lo=0.0, lo_open=True, hi=100.0)
        n = _check_window(spec.window, dt)
        super().__init__(dt, n, spec.hop, spec.band)
        k = np.arange(n)
        self._hann = 0.5 - 0.5 * np.cos(2 * math.pi * k / n)  # periodic ("DFT-even") Hann
        self._q = _window(n, 1, spec.detrend).q_trend

    def _estimate(self, y: np.ndarray) -> None:
        n, dt = self._n, self._dt
        if self._q.shape[1]:
            y = y - self._q @ (self._q.T @ y)
        mag = np.abs(np.fft.rfft(y * self._hann))
        lo, hi = self._band
        kb = 2 * math.pi / (n * dt)  # bin spacing, rad per unit time
        k = np.arange(max(1, math.ceil(lo / kb)), min(mag.size - 2, math.floor(hi / kb)) + 1)
        if k.size == 0 or mag.max() == 0.0:
            self._conf = 0.0
            return
        kp = int(k[np.argmax(mag[k])])
        left, mid, right = mag[kp - 1], mag[kp], mag[kp + 1]
        if right >= left:
            a = right / mid
            delta = (2 * a - 1) / (1 + a)
        else:
            a = left / mid
            delta = -(2 * a - 1) / (1 + a)
        w = (kp + delta) * kb
        edge = w <= lo or w >= hi
        w = min(max(w, lo), hi)
        self._value = w
        # share of the (non-DC) windowed energy in the main lobe, and a nominal CRB std
        e = mag[1:] ** 2
        lobe = float(np.sum(mag[max(kp - 2, 1) : kp + 3] ** 2))
        total = float(np.sum(e))
        self._conf = 0.0 if edge or total == 0 else min(lobe / total, 1.0)
        # Hann amplitude: peak ~ A N / 4 for a bin-centred tone (scalloping ignored: nominal)
        amp = 4.0 * mid / n
        noise = max(total - lobe, 0.0) / max(e.size - 5, 1) / (0.375 * n / 2)
        self._std = math.sqrt(crb_frequency(n, amp**2 / (2 * noise))) / dt if noise > 0 else 0.0


@dataclass(frozen=True)
class NotchFilter(_Spec):
    """Recursive adaptive notch filter (constrained poles, exponentially weighted LS).

    Notch ``H(z) = A(z) / A(z / rho)`` with ``A(z) = 1 + a z^-1 + z^-2``, ``a = -2 cos w``.
    The input (first-differenced to remove a static deflection) is passed through the resonant
    prefilter ``1 / A(z / rho)``, giving ``y``; then ``a`` minimises ``sum lambda^(n - k) (y_k
    + a y_(k-1) + y_(k-2))^2`` (pseudo-linear regression: Nehorai 1985; Kay 1993, sec. 8.10).
    For a noise-free tone the fixed point is exact.

    Parameters
    ----------
    memory : float
        Time constant of the exponential forgetting, units of tau: ``lambda = 1 - dt /
        memory`` (needs ``memory > dt``).
    bandwidth : float
        Notch width, rad per unit time: ``rho = 1 - bandwidth dt / 2`` (needs ``bandwidth dt <
        2``).
    band : (float, float), optional
        Estimates are clipped to this band (rad per unit time).
    """

    kind: ClassVar[str] = "notch"
    memory: float = 5.0
    bandwidth: float = 0.5
    band: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "memory", check_real("estimator.memory", self.memory, lo=0.0, lo_open=True)
        )
        object.__setattr__(
            self,
            "bandwidth",
            check_real("estimator.bandwidth", self.bandwidth, lo=0.0, lo_open=True),
        )
        object.__setattr__(self, "band", _check_spec_band(self.band))

    def tracker(self, dt: float) -> NotchTracker:
        """Return a fresh tracker sampling every ``dt`` (units of tau).

        Parameters
        ----------
        dt : float
            Sample spacing.

        Returns
        -------
        NotchTracker
        """
        return NotchTracker(self, dt)


class NotchTracker(_TrackerBase):
    """Stateful :class:`NotchFilter`; O(1) work per sample.

    Parameters
    ----------
    spec : NotchFilter
    dt : float
        Sample spacing (units of tau).
    """

    def __init__(self, spec: NotchFilter, dt: float) -> None:
        self.spec = spec
        dt = check_real("dt", dt, lo=0.0, lo_open=True, hi=100.0)
        if spec.memory <= dt:
            raise ValueError(f"estimator.memory = {spec.memory:g} must exceed dt = {dt:g}")
        if spec.bandwidth * dt >= 2.0:
            raise ValueError(
                f"estimator.bandwidth = {spec.bandwidth:g} must be below 2 / dt = {2 / dt:g}"
            )
        self.lam = 1.0 - dt / spec.memory
        self.rho = 1.0 - 0.5 * spec.bandwidth * dt
        self._warm = math.ceil(spec.memory / dt)
        super().__init__(dt, spec.band, 1e-3 * math.pi / dt)

    def _clear(self) -> None:
        super()._clear()
        lo, hi = self._band if hasattr(self, "_band") else (0.0, 0.0)
        w0 = 0.5 * (lo + hi) * self._dt
        self._a = -2.0 * math.cos(w0)
        self._y1 = self._y2 = 0.0
        self._x1 = 0.0
        self._r = 1e-300
        self._q = -self._a * self._r
        self._ee = self._ex = 0.0

    def reset(self) -> None:
        """Forget every sample; the coefficient restarts at the band centre."""
        self._clear()

    @property
    def lag(self) -> float:
        """``dt / (1 - lambda) = memory``: the mean age of the regression's data.

        The regression relates ``y_k + y_(k-2)`` to ``y_(k-1)``, so the datum of weight
        ``lambda^j`` refers to the frequency ``j + 1`` samples ago; the mean age is
        ``lambda / (1 - lambda) + 1 = 1 / (1 - lambda)``. The prefilter adds no lag while
        tracking: its phase at the signal depends only on ``w - w_hat``, constant on a chirp.
        """
        return self._dt / (1.0 - self.lam)

    def update(self, sample: float) -> float | None:
        """Take the next sample and update the notch coefficient.

        Parameters
        ----------
        sample : float
            The sensed signal.

        Returns
        -------
        float or None
            The current estimate in rad per unit time; None during the first ``memory``.
        """
        x = check_real("sample", sample)
        dx = x - self._x1 if self._count else 0.0
        self._x1 = x
        rho, lam, a = self.rho, self.lam, self._a
        y = dx - rho * a * self._y1 - rho * rho * self._y2
        self._r = lam * self._r + self._y1 * self._y1
        self._q = lam * self._q + self._y1 * (y + self._y2)
        lo, hi = self._band
        ca = 0.5 * self._q / self._r if self._r > 0 else math.cos(0.5 * (lo + hi) * self._dt)
        w = math.acos(min(max(ca, -1.0), 1.0)) / self._dt
        wc = min(max(w, lo), hi)
        self._a = -2.0 * math.cos(wc * self._dt)
        e = y + self._a * self._y1 + self._y2
        self._ee = lam * self._ee + e * e
        self._ex = lam * self._ex + y * y
        self._y2, self._y1 = self._y1, y
        self._count += 1
        if self._count >= self._warm:
            self._value = wc
            edge = wc != w
            ratio = self._ee / self._ex if self._ex > 0 else 1.0
            self._conf = 0.0 if edge else min(max(1.0 - ratio, 0.0), 1.0)
            neff = max((1.0 + lam) / (1.0 - lam), 2.0)
            snr = (1.0 - ratio) / ratio if 0 < ratio < 1 else math.inf
            self._std = (
                math.sqrt(crb_frequency(int(neff), snr)) / self._dt
                if math.isfinite(snr) and snr > 0
                else 0.0
            )
        return self._value


#: Estimators the config can build, by ``kind``.
ESTIMATORS: dict[str, type] = {cls.kind: cls for cls in (SineFit, DFTPeak, NotchFilter)}


def estimator_from_dict(data: Mapping[str, Any]) -> SineFit | DFTPeak | NotchFilter:
    """Build an estimator spec from its config form (``kind`` and fields).

    Parameters
    ----------
    data : mapping
        ``{"kind": ..., field: value, ...}`` as :meth:`SineFit.to_dict` writes.

    Returns
    -------
    SineFit, DFTPeak or NotchFilter

    Raises
    ------
    ValueError
        Unknown kind or key (named), or an invalid value.
    """
    kind = data.get("kind")
    if kind not in ESTIMATORS:
        raise ValueError(f"estimator.kind = {kind!r} is not one of {', '.join(ESTIMATORS)}")
    cls = ESTIMATORS[kind]
    names = [f.name for f in fields(cls)]
    kw = {k: v for k, v in data.items() if k != "kind"}
    unknown = sorted(set(kw) - set(names))
    if unknown:
        raise ValueError(
            f"estimator ({kind}) has unknown key {unknown[0]!r} (allowed: {', '.join(names)})"
        )
    if isinstance(kw.get("band"), list):
        kw["band"] = tuple(kw["band"])
    spec: SineFit | DFTPeak | NotchFilter = cls(**kw)
    return spec


@dataclass(frozen=True, eq=False)
class Track:
    """A tracker's output over a recorded signal (:func:`track`).

    Attributes
    ----------
    t : numpy.ndarray
        Sample times (units of tau).
    value : numpy.ndarray
        Estimate after each sample, rad per unit time (NaN before the first).
    confidence, std : numpy.ndarray
        The tracker's confidence and nominal standard deviation after each sample.
    lag : float
        The tracker's lag (units of tau): ``value[k]`` estimates the frequency at
        ``t[k] - lag``.
    estimator : dict
        The estimator's config form.
    """

    t: np.ndarray
    value: np.ndarray
    confidence: np.ndarray
    std: np.ndarray
    lag: float
    estimator: dict[str, Any]

    def to_xarray(self) -> xr.Dataset:
        """Return the track as an :class:`xarray.Dataset` on coordinate ``t`` (CF attributes).

        Returns
        -------
        xarray.Dataset
        """
        import json

        import xarray as xr

        from ..core.provenance import netcdf_attrs

        rad = "1"  # rad per unit of tau: nondimensional ("tau" is no udunits unit)
        return xr.Dataset(
            {
                "omega_hat": (
                    "t",
                    self.value,
                    {"long_name": "estimated frequency (rad / tau)", "units": rad},
                ),
                "confidence": (
                    "t",
                    self.confidence,
                    {"long_name": "fraction of the signal the fitted tone explains", "units": "1"},
                ),
                "omega_std": (
                    "t",
                    self.std,
                    {
                        "long_name": "nominal standard deviation of the estimate (rad / tau)",
                        "units": rad,
                    },
                ),
            },
            coords={"t": ("t", self.t, {"long_name": "nondimensional time t / tau", "units": "1"})},
            attrs=netcdf_attrs(
                lag=self.lag,
                estimator=json.dumps(self.estimator),
                title="beamcart frequency estimate tracked along a run",
            ),
        )

    def plot(self, ax: Any = None, reference: Any = None) -> Figure:
        """Estimate (at ``t - lag``) and confidence against time.

        Parameters
        ----------
        ax : matplotlib axes or pair of axes, optional
            Where to draw (default: a new figure with two panels).
        reference : (array_like, array_like), optional
            ``(t, omega)`` of a reference frequency to draw with the estimate.

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        if ax is None:
            fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 4.5), constrained_layout=True)
        else:
            axes = np.atleast_1d(ax)
            fig = axes[0].figure
        a0 = axes[0]
        kind = self.estimator["kind"]
        a0.plot(self.t - self.lag, self.value, lw=1.0, label=f"estimate ({kind})")
        if reference is not None:
            a0.plot(
                np.asarray(reference[0]), np.asarray(reference[1]), "k--", lw=0.8, label="reference"
            )
        a0.set_ylabel("frequency (rad / tau)")
        a0.legend(loc="best", fontsize=8)
        if len(axes) > 1:
            axes[1].plot(self.t, self.confidence, lw=0.8)
            axes[1].set_ylabel("confidence")
            axes[1].set_ylim(-0.05, 1.05)
        axes[-1].set_xlabel("t (t - lag for the estimate)")
        return fig


def track(
    estimator: SineFit | DFTPeak | NotchFilter,
    samples: Any,
    dt: float,
    t0: float = 0.0,
    band: tuple[float, float] | Any = None,
) -> Track:
    """Run a fresh tracker over a recorded signal, sample by sample.

    Parameters
    ----------
    estimator : SineFit, DFTPeak or NotchFilter
        The estimator spec.
    samples : array_like
        The sensed signal, one sample every ``dt``.
    dt : float
        Sample spacing (units of tau).
    t0 : float
        Time of the first sample.
    band : (float, float) or callable, optional
        A fixed band (rad per unit time), or ``band(t) -> (lo, hi)`` called before each sample
        (as a controller moves it with its model); default the estimator's.

    Returns
    -------
    Track
    """
    x = np.asarray(samples, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"samples must be 1-D, got shape {x.shape}")
    trk = estimator.tracker(dt)
    if band is not None and not callable(band):
        trk.set_band(*band)
    n = x.size
    t = t0 + dt * np.arange(n)
    val = np.full(n, np.nan)
    conf = np.zeros(n)
    std = np.full(n, np.inf)
    for k in range(n):
        if callable(band):
            trk.set_band(*band(t[k]))
        v = trk.update(float(x[k]))
        if v is not None:
            val[k] = v
            conf[k] = trk.confidence
            std[k] = trk.std
    return Track(t, val, conf, std, float(trk.lag), estimator.to_dict())
