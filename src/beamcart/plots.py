"""Figures. Each ``*_plot(..., ax=None)`` draws into given axes or a new figure and returns it."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from .result import Result

__all__ = ["motion_plot", "omega_sweep_plot", "response_plot", "tuning_plot"]


def _figure(axes: Any, nrows: int, figsize: tuple[float, float]) -> tuple[Figure, np.ndarray]:
    import matplotlib.pyplot as plt

    if axes is None:
        fig, ax = plt.subplots(nrows, 1, sharex=True, figsize=figsize, constrained_layout=True)
        return fig, np.atleast_1d(ax)
    ax = np.atleast_1d(axes)
    return ax[0].figure, ax


def response_plot(result: Result, axes: Any = None, title: str | None = None) -> Figure:
    """Time response, thesis Fig. 4.2 layout: (a) p, (b) q, (c) beam tip deflection."""
    fig, ax = _figure(axes, 3, (7.0, 6.5))
    for a, (sig, label) in zip(
        ax,
        ((result.p, "(a) p(t)"), (result.q, "(b) q(t)"), (result.tip, "(c) tip deflection v(1,t)")),
        strict=True,
    ):
        a.plot(result.t, sig, lw=0.6, color="k")
        a.set_ylabel(label)
        a.grid(alpha=0.3)
    ax[-1].set_xlabel("t (nondimensional)")
    if title:
        ax[0].set_title(title)
    if not result.complete:
        ax[0].set_title(f"INCOMPLETE: {result.stats.get('message')}", color="red", fontsize=9)
    return fig


_COORD_LABEL = {"t": "t", "s": "s(t)", "m": "m", "sddot": "s''(t)"}


def tuning_plot(
    curve: Any, axes: Any = None, coord: str | None = None, title: str | None = None
) -> Figure:
    """Tuning curve, thesis Figs. 3.3/3.4/3.6 layout: (a) omega_q*, (b) Omega_2, Omega_3, (c) sigma.

    ``coord`` picks the abscissa (default: the curve's own coordinate; ``"s"`` for Fig. 3.3).
    """
    fig, ax = _figure(axes, 3, (6.5, 7.0))
    coord = coord or curve.coord
    x = curve.x if coord == curve.coord else getattr(curve, coord)
    ax[0].plot(x, curve.omega_q, "k-", lw=1)
    ax[0].set_ylabel(r"(a) $\omega_q^*$")
    ax[1].plot(x, curve.omega2, "k-", lw=1, label=r"$\Omega_2$")
    ax[1].plot(x, curve.omega3, "k--", lw=1, label=r"$\Omega_3$")
    ax[1].set_ylabel(r"(b) $\Omega_2, \Omega_3$")
    ax[1].legend(frameon=False)
    ax[2].plot(x, curve.sigma, "k-", lw=1)
    ax[2].set_ylabel(r"(c) $\sigma = \Omega_2 - \Omega_3$")
    ax[-1].set_xlabel(_COORD_LABEL.get(coord, coord))
    for a in ax:
        a.grid(alpha=0.3)
    if title:
        ax[0].set_title(title)
    return fig


def omega_sweep_plot(sweeps: Any, axes: Any = None, title: str | None = None) -> Figure:
    """Omega_2, Omega_3 vs omega_q at fixed times (thesis Fig. 3.2), one panel per sweep."""
    sweeps = list(sweeps)
    fig, ax = _figure(axes, len(sweeps), (6.5, 3.0 * len(sweeps)))
    for a, sw, tag in zip(ax, sweeps, "abcdefgh", strict=False):
        a.plot(sw.omega_q, sw.omega2, "k-", lw=1, label=r"$\Omega_2$")
        a.plot(sw.omega_q, sw.omega3, "k--", lw=1, label=r"$\Omega_3$")
        a.set_ylabel(rf"({tag}) $\Omega_2, \Omega_3$")
        a.set_title(sw.label, fontsize=9)
        a.grid(alpha=0.3)
        a.legend(frameon=False)
    ax[-1].set_xlabel(r"$\omega_q$")
    if title:
        fig.suptitle(title)
    return fig


def motion_plot(
    motion: Any, t_end: float | None = None, axes: Any = None, title: str | None = None
) -> Figure:
    """Prescribed cart motion, thesis Figs. 3.1/3.5 layout: (a) s'(t), (b) s(t)."""
    fig, ax = _figure(axes, 2, (6.5, 4.5))
    t = np.linspace(0.0, t_end or max(motion.t_end, 1.0), 1001)
    s, sd, _ = motion(t)
    ax[0].plot(t, sd, "k-", lw=1)
    ax[0].set_ylabel("(a) s'(t)")
    ax[1].plot(t, s, "k-", lw=1)
    ax[1].set_ylabel("(b) s(t)")
    ax[-1].set_xlabel("t")
    for a in ax:
        a.grid(alpha=0.3)
    if title:
        ax[0].set_title(title)
    return fig
