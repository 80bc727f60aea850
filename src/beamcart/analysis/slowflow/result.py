"""The slow flow along a traverse as a result: :class:`SlowFlowResult`.

``u_k(t) = 2 Re(A_k e^{i theta_k})`` rebuilt into tip, p and q (compiled), their envelopes as
:func:`beamcart.analysis.metrics.envelope` of a full run, NetCDF, a figure, and the phase-
averaged beam energy of the design's fast stage.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit

from ...core.provenance import SOFTWARE, netcdf_attrs
from ...model.params import Scales, System
from ..metrics import envelope as _metrics_envelope
from .coefficients import ModalCoefficients, cantilever_basis
from .table import N_RES, taper

if TYPE_CHECKING:  # pragma: no cover
    import xarray as xr
    from matplotlib.figure import Figure

    from ...solvers.result import Result

__all__ = ["MODE_NAMES", "SIGNALS", "SlowFlowResult"]

#: What ``slowflow.nc`` says it holds (its ``model`` attribute).
MODEL = "first-order multiple scales (beamcart.analysis.slowflow)"

#: The resonant modes, in the thesis's numbering (A.9): 1 the p mode, 2 and 3 the upper and
#: lower mode of the (q, beam-1) pair.
MODE_NAMES = ("p", "upper", "lower")
#: Signals :meth:`SlowFlowResult.envelope` rebuilds (as the full model's ``Result`` attributes).
SIGNALS = ("tip", "p", "q")


def _interp_weights(
    tc: np.ndarray, seg_c: np.ndarray, t: np.ndarray, seg_t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Interval ``idx`` (within the same piece of the motion) and weight of each ``t`` in ``tc``."""
    first = np.searchsorted(seg_c, seg_t)
    last = np.searchsorted(seg_c, seg_t, side="right") - 1
    idx = np.clip(np.searchsorted(tc, t, side="right") - 1, first, np.maximum(first, last - 1))
    w = np.clip((t - tc[idx]) / np.maximum(tc[idx + 1] - tc[idx], 1e-300), 0.0, 1.0)
    return idx, w


def _lerp(y: np.ndarray, idx: np.ndarray, w: np.ndarray) -> np.ndarray:
    if y.ndim == 2:
        return _lerp2(np.ascontiguousarray(y), idx, w)
    ww = w.reshape((-1,) + (1,) * (y.ndim - 1))
    return (1.0 - ww) * y[idx] + ww * y[idx + 1]


@njit(cache=True)
def _lerp2(y, idx, w):
    out = np.empty((idx.size, y.shape[1]), dtype=y.dtype)
    for a in range(idx.size):
        i = idx[a]
        for c in range(y.shape[1]):
            out[a, c] = (1.0 - w[a]) * y[i, c] + w[a] * y[i + 1, c]
    return out


@njit(cache=True)
def _rebuild(A, theta, omega, idx, x, h, rows, p_static, ci, cw):
    """Rebuild p, q and the tip at the samples (compiled body of ``samples``).

    ``u = 2 Re(A e^{i theta})`` (A linear, theta cubic Hermite with ``theta' = Omega`` at the
    nodes), then the interpolated rows of ``Phi`` (and the quasi-static p offset).
    """
    ns = idx.size
    nx = A.shape[1]
    out = np.empty((3, ns))
    for a in range(ns):
        i = idx[a]
        xx = x[a]
        x2 = xx * xx
        x3 = x2 * xx
        hh = h[a]
        c0 = 2 * x3 - 3 * x2 + 1
        c1 = x3 - 2 * x2 + xx
        c2 = 3 * x2 - 2 * x3
        c3 = x3 - x2
        j = ci[a]
        w = cw[a]
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for k in range(nx):
            Ak = (1 - xx) * A[i, k] + xx * A[i + 1, k]
            th = (
                c0 * theta[i, k]
                + c1 * omega[i, k] * hh
                + c2 * theta[i + 1, k]
                + c3 * omega[i + 1, k] * hh
            )
            u = 2.0 * (Ak.real * math.cos(th) - Ak.imag * math.sin(th))
            s0 += ((1.0 - w) * rows[j, 0, k] + w * rows[j + 1, 0, k]) * u
            s1 += ((1.0 - w) * rows[j, 1, k] + w * rows[j + 1, 1, k]) * u
            s2 += ((1.0 - w) * rows[j, 2, k] + w * rows[j + 1, 2, k]) * u
        out[0, a] = s0 + (1.0 - w) * p_static[j] + w * p_static[j + 1]
        out[1, a] = s1
        out[2, a] = s2
    return out


@dataclass(frozen=True, eq=False)
class SlowFlowResult:
    """The slow flow along a traverse: complex modal amplitudes at the RK4 nodes.

    ``u_k(t) = 2 Re(A_k e^{i theta_k})`` with ``theta_k' = Omega_k(t)``; ``x = Phi(s(t)) u``
    (modes of :class:`ModalCoefficients`, resonant ones first: :data:`MODE_NAMES`), plus the
    quasi-static p offset.

    Attributes
    ----------
    t : numpy.ndarray
        Node times (a boundary between pieces of the motion appears twice: before and after
        the jump of the quasi-static p offset).
    A : numpy.ndarray
        ``(t, n + 2)`` complex amplitudes.
    theta : numpy.ndarray
        ``(t, n + 2)`` fast phases ``int Omega_k dt``.
    omega : numpy.ndarray
        ``(t, n + 2)`` frequencies.
    segment : numpy.ndarray
        Piece of the motion each node belongs to.
    coef : ModalCoefficients
        Modes and coefficients on the coefficient grid. Its arrays are shared with the memo of
        :func:`solve` (per tuning and path): treat them as read-only, or copy them first.
    coef_segment : numpy.ndarray
        Piece of the motion of each coefficient-grid point.
    system : System
    rows : numpy.ndarray
        Rows of the term table kept (:func:`load_table`).
    step : float
        RK4 step.
    integrator : str
        ``"lawson"`` or ``"rk4"`` (:func:`solve`).
    step_rates : dict of str to float
        What bounded the default step (1 / tau): ``"phase"`` (the largest kept phase rate),
        ``"linear"`` (the largest linear rate the RK4 stages see: under ``"lawson"`` not the
        modes' own), ``"coupling"`` (the quadratic terms at the initial amplitude); the step
        is ``accuracy`` over their sum, at most 1. Empty when ``step`` was given.
    complete : bool
        False when the slow flow diverged (an amplitude beyond ``simulate.Y_LIMIT`` or not
        finite): the nodes end there, and ``message`` says where.
    message : str
        Why the result is incomplete ("" when complete).
    sample_dt, window : float
        Sample spacing of the rebuilt signals and the envelope window.
    wall_time : float
        Seconds spent in :func:`solve`.
    """

    t: np.ndarray = field(repr=False)
    A: np.ndarray = field(repr=False)
    theta: np.ndarray = field(repr=False)
    omega: np.ndarray = field(repr=False)
    segment: np.ndarray = field(repr=False)
    coef: ModalCoefficients = field(repr=False)
    coef_segment: np.ndarray = field(repr=False)
    system: System
    rows: np.ndarray = field(repr=False)
    step: float
    integrator: str
    step_rates: dict[str, float]
    complete: bool
    message: str
    sample_dt: float
    window: float
    wall_time: float
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def amplitudes(self) -> np.ndarray:
        """``a_k = 2 |A_k|`` of the three resonant modes, ``(t, 3)`` (modal units)."""
        return 2.0 * np.abs(self.A[:, :N_RES])

    @property
    def phases(self) -> np.ndarray:
        """``beta_k = arg A_k`` of the three resonant modes, ``(t, 3)`` (rad)."""
        return np.angle(self.A[:, :N_RES])

    @property
    def energies(self) -> np.ndarray:
        """Modal energies ``2 Omega_k^2 |A_k|^2`` of all modes, ``(t, n + 2)`` (E I / l)."""
        return 2.0 * self.omega**2 * np.abs(self.A) ** 2

    def samples(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Rebuild tip, p and q on a uniform grid of spacing ``sample_dt``.

        Returns
        -------
        t : numpy.ndarray
        signals : dict
            ``tip``, ``p``, ``q`` (units of l), with the meaning of the ``Result`` attributes.
        """
        if "samples" in self._cache:
            return self._cache["samples"]
        t = self.t
        ts = np.arange(0.0, t[-1] + 0.5 * self.sample_dt, self.sample_dt)
        ts = ts[ts <= t[-1] + 1e-12]
        # the node interval of each sample (at a duplicated boundary: the node after the jump)
        idx = np.clip(np.searchsorted(t, ts, side="right") - 1, 0, t.size - 2)
        idx = np.where(t[idx + 1] - t[idx] <= 0, idx + 1, idx)
        idx = np.clip(idx, 0, t.size - 2)
        h = np.maximum(t[idx + 1] - t[idx], 1e-300)
        x = np.clip((ts - t[idx]) / h, 0.0, 1.0)
        co = self.coef
        seg_s = self.segment[idx]
        ci, cw = _interp_weights(co.t, self.coef_segment, ts, seg_s)
        # the rows of Phi that make p, q and the tip: (coefficient grid, 3, modes)
        rows = np.stack([co.phi[:, 0, :], co.phi[:, 1, :], co.tip @ co.phi[:, 2:, :]], axis=1)
        sig = _rebuild(self.A, self.theta, self.omega, idx, x, h, rows, co.p_static, ci, cw)
        out = (ts, {"tip": sig[2], "p": sig[0], "q": sig[1]})
        self._cache["samples"] = out
        return out

    def envelope(self, name: str) -> np.ndarray:
        """Envelope of a rebuilt signal, as :func:`beamcart.analysis.metrics.envelope` of a run.

        Parameters
        ----------
        name : {"tip", "p", "q"}

        Returns
        -------
        numpy.ndarray
            On the times of :meth:`samples` (``sample_t``).

        Raises
        ------
        ValueError
            For an unknown name.
        """
        if name not in SIGNALS:
            raise ValueError(f"name = {name!r} is not one of {', '.join(SIGNALS)}")
        ts, sig = self.samples()
        return _metrics_envelope(ts, sig[name], self.window)

    @property
    def sample_t(self) -> np.ndarray:
        """Times of :meth:`samples` and :meth:`envelope`."""
        return self.samples()[0]

    def to_xarray(self, scales: Scales | None = None) -> xr.Dataset:
        """Amplitudes, phases, frequencies (node times) and envelopes (sample times).

        Every variable is nondimensional (``units = "1"``, eq. 2.1: lengths in units of the beam
        length l, times in units of tau), as :meth:`beamcart.Result.to_xarray`.

        Parameters
        ----------
        scales : Scales, optional
            For a case described in SI units: adds the auxiliary coordinates ``time`` along
            ``t`` and ``time_sample`` along ``t_sample`` in seconds, and the global attributes
            ``scale_length_m``, ``scale_time_s``, ``scale_mass_kg`` to convert back.

        Returns
        -------
        xarray.Dataset
            Dimensions ``node`` (the integration nodes, with their times ``t``: a boundary
            between pieces of the motion appears twice, so ``t`` is not a coordinate
            variable, which CF requires to be strictly monotonic), ``mode`` (1, 2, 3, named by
            the label ``mode_name``, :data:`MODE_NAMES`) and ``t_sample``; CF 1.8 attributes.
        """
        import xarray as xr

        ts, sig = self.samples()
        r = N_RES
        data: dict[str, Any] = {
            "amplitude": (
                ("node", "mode"),
                self.amplitudes,
                {
                    "units": "1",
                    "long_name": "slow-flow amplitude a_k = 2 |A_k| (modal, mass-normalised)",
                },
            ),
            "phase": (
                ("node", "mode"),
                self.phases,
                {"units": "rad", "long_name": "slow phase beta_k = arg A_k"},
            ),
            "omega": (
                ("node", "mode"),
                self.omega[:, :r],
                {"units": "1", "long_name": "frozen-state linear frequency Omega_k (rad / tau)"},
            ),
        }
        for name in SIGNALS:
            data[name] = (
                ("t_sample",),
                sig[name],
                {"units": "1", "long_name": f"{name} rebuilt from the slow flow (units of l)"},
            )
            data[f"envelope_{name}"] = (
                ("t_sample",),
                self.envelope(name),
                {
                    "units": "1",
                    "long_name": f"envelope of {name} (units of l), window {self.window:g} tau",
                },
            )
        coords = {
            "t": (
                "node",
                self.t,
                {
                    "units": "1",
                    "long_name": "nondimensional time t / tau (integration nodes; a boundary "
                    "between pieces of the motion appears twice, before and after p's jump)",
                },
            ),
            "t_sample": (
                "t_sample",
                ts,
                {"units": "1", "long_name": "nondimensional time t / tau (samples)"},
            ),
            "mode": (
                "mode",
                np.arange(1, len(MODE_NAMES) + 1),
                {"long_name": "resonant mode of the frozen-state linear system", "units": "1"},
            ),
            "mode_name": (
                "mode",
                np.array(MODE_NAMES, dtype=object),
                {
                    "long_name": "name of the resonant mode (1 the p mode, 2 and 3 the upper and "
                    "lower mode of the (q, beam-1) pair)"
                },
            ),
        }
        if scales is not None:  # an SI case: the times in seconds alongside, on the same axes
            for name, tt in (("time", self.t), ("time_sample", ts)):
                dim = "node" if name == "time" else "t_sample"
                coords[name] = (
                    dim,
                    scales.time_to_si(tt),
                    {"long_name": "time", "units": "s", "standard_name": "time"},
                )
        attrs = netcdf_attrs(
            {
                **{f"system_{k}": v for k, v in self.system.to_dict().items()},
                "step": self.step,
                "integrator": self.integrator,
                "complete": int(self.complete),
                "window": self.window,
                "wall_time": self.wall_time,
                "model": MODEL,
            },
            title="beamcart slow flow: modal amplitudes and envelopes of the near-resonant "
            "coupling",
            source=f"{SOFTWARE}: {MODEL} of the Galerkin model of a cantilever beam carrying a "
            "traversing spring-mass cart (docs/slowflow.md)",
        )
        if scales is not None:
            attrs.update(
                scale_length_m=scales.length, scale_time_s=scales.time, scale_mass_kg=scales.mass
            )
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def plot(self, full: Result | None = None, ax: Any = None) -> Figure:
        """Slow-flow envelopes of tip, p and q, over a full simulation's if given.

        Parameters
        ----------
        full : Result, optional
            A full simulation of the same case: its signals (grey) and envelopes (dashed).
        ax : sequence of 3 matplotlib Axes, optional

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        if ax is None:
            fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
        else:
            axes = list(ax)
            fig = axes[0].figure
        ts = self.sample_t
        for a, name in zip(axes, SIGNALS, strict=True):
            if full is not None:
                x = getattr(full, name)
                a.plot(full.t, x, color="0.8", lw=0.4, label=f"{name}, full model")
                a.plot(
                    full.t,
                    _metrics_envelope(full.t, x, self.window),
                    "k--",
                    lw=1.0,
                    label="envelope, full model",
                )
            a.plot(ts, self.envelope(name), "C3", lw=1.3, label="envelope, slow flow")
            a.set_ylabel(name)
        axes[0].legend(loc="upper right", fontsize=8)
        axes[-1].set_xlabel("t (tau)")
        return fig

    def beam_energy(self, band: float = 0.25) -> float:
        """Phase-averaged ``int E_beam dt`` (the design objective ``beam_energy``).

        ``E_beam = 1/2 |alpha'|^2 + 1/2 alpha^T K alpha`` averaged over the fast phases:
        ``sum_jk Re(A_j conj(A_k) e^{i (theta_j - theta_k)}) (Omega_j Omega_k Phi_aj^T Phi_ak +
        Phi_aj^T K Phi_ak)``. The cross terms of a pair are kept while their beat is slow
        (``|Omega_j - Omega_k|`` below ``band``, tapered to ``2 band``, as in :func:`solve`):
        near the clamp the tuned pair is degenerate and the beam's energy beats between them.
        Trapezoid rule on the nodes.

        Parameters
        ----------
        band : float
            Beat-frequency band (rad / tau).

        Returns
        -------
        float
            Units of ``E I / l`` times tau.
        """
        co = self.coef
        iw = _interp_weights(co.t, self.coef_segment, self.t, self.segment)
        phia = _lerp(co.phi, *iw)[:, 2:, :]
        stiff = self.system.stiffness_scale * cantilever_basis(self.system.n_modes).stiffness()
        om = self.omega
        kern = om[:, :, None] * om[:, None, :] * np.einsum("tij,tik->tjk", phia, phia)
        kern += np.einsum("tij,i,tik->tjk", phia, stiff, phia)
        z = self.A * np.exp(1j * self.theta)
        pair = z[:, :, None] * np.conj(z)[:, None, :]
        w = taper(om[:, :, None] - om[:, None, :], band)
        e = np.sum(np.real(pair) * kern * w, axis=(1, 2))
        return float(np.sum(0.5 * (e[1:] + e[:-1]) * np.diff(self.t)))
