"""Figures. Each ``*_plot(..., ax=None)`` draws into given axes or a new figure and returns it."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from .result import Result

__all__ = [
    "control_diagram_plot",
    "energy_plot",
    "envelope_compare_plot",
    "greyscale_plot",
    "motion_plot",
    "omega_sweep_plot",
    "psd_plot",
    "response_plot",
    "spectrogram_plot",
    "tuning_plot",
]


def _figure(ax_in: Any, nrows: int, figsize: tuple[float, float]) -> tuple[Figure, np.ndarray]:
    import matplotlib.pyplot as plt

    if ax_in is None:
        fig, ax = plt.subplots(nrows, 1, sharex=True, figsize=figsize, constrained_layout=True)
        return fig, np.atleast_1d(ax)
    ax = np.atleast_1d(ax_in)
    return ax[0].figure, ax


def response_plot(result: Result, ax: Any = None, title: str | None = None) -> Figure:
    """Time response, thesis Fig. 4.2 layout: (a) p, (b) q, (c) beam tip deflection."""
    fig, ax = _figure(ax, 3, (7.0, 6.5))
    sc = getattr(result, "scales", None)  # an SI run: seconds and metres
    ft, fl = (1.0, 1.0) if sc is None else (sc.time, sc.length)
    unit = "" if sc is None else " [m]"
    for a, (sig, label) in zip(
        ax,
        ((result.p, "(a) p(t)"), (result.q, "(b) q(t)"), (result.tip, "(c) tip deflection v(1,t)")),
        strict=True,
    ):
        a.plot(result.t * ft, sig * fl, lw=0.6, color="k")
        a.set_ylabel(label + unit)
        a.grid(alpha=0.3)
    ax[-1].set_xlabel("t (nondimensional)" if sc is None else "t [s]")
    if title:
        ax[0].set_title(title)
    if not result.complete:
        ax[0].set_title(f"INCOMPLETE: {result.stats.message}", color="red", fontsize=9)
    return fig


_COORD_LABEL = {"t": "t", "s": "s(t)", "m": "m", "sddot": "s''(t)"}


def tuning_plot(
    curve: Any, ax: Any = None, coord: str | None = None, title: str | None = None
) -> Figure:
    """Tuning curve, thesis Figs. 3.3/3.4/3.6 layout: (a) omega_q*, (b) Omega_2, Omega_3, (c) sigma.

    ``coord`` picks the abscissa (default: the curve's own coordinate; ``"s"`` for Fig. 3.3).
    """
    fig, ax = _figure(ax, 3, (6.5, 7.0))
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


def omega_sweep_plot(sweeps: Any, ax: Any = None, title: str | None = None) -> Figure:
    """Omega_2, Omega_3 vs omega_q at fixed times (thesis Fig. 3.2), one panel per sweep."""
    sweeps = list(sweeps)
    fig, ax = _figure(ax, len(sweeps), (6.5, 3.0 * len(sweeps)))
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
    motion: Any, t_end: float | None = None, ax: Any = None, title: str | None = None
) -> Figure:
    """Prescribed cart motion, thesis Figs. 3.1/3.5 layout: (a) s'(t), (b) s(t)."""
    fig, ax = _figure(ax, 2, (6.5, 4.5))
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


def psd_plot(
    spectra: Any,
    omega3: float | None = None,
    beam: Any = None,
    ax: Any = None,
    omega_max: float = 70.0,
    title: str | None = None,
) -> Figure:
    """Power spectra of p, q and the tip (thesis Fig. 4.4 layout), log scale.

    ``spectra`` is a list of (label, :class:`~beamcart.spectral.Spectrum`); dotted lines mark
    multiples of ``omega3`` (even: long dashes) and dash-dot lines the beam frequencies ``beam``.
    """
    spectra = list(spectra)
    fig, ax = _figure(ax, len(spectra), (7.0, 2.4 * len(spectra)))
    for a, (label, sp) in zip(ax, spectra, strict=True):
        k = sp.omega <= omega_max
        a.semilogy(sp.omega[k], np.maximum(sp.power[k], 1e-300), "k-", lw=0.6)
        if omega3:
            for j in range(1, int(omega_max / omega3) + 1):
                a.axvline(
                    j * omega3, color="0.6" if j % 2 else "0.35", lw=0.5, ls=":" if j % 2 else "--"
                )
        for w in beam if beam is not None else []:
            if w <= omega_max:
                a.axvline(w, color="tab:red", lw=0.6, ls="-.")
        a.set_ylabel(f"{label}\nmean sq. amplitude")
        a.grid(alpha=0.2)
    ax[-1].set_xlabel(r"$\omega$ (rad / unit time)")
    if title:
        ax[0].set_title(title, fontsize=9)
    return fig


def spectrogram_plot(
    sg: Any, ax: Any = None, title: str | None = None, dynamic_range: float = 8.0
) -> Figure:
    """Spectrogram in grey scale, dark = high power, log scale (thesis Figs. 4.5-4.10)."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    if ax is None:
        fig, ax = plt.subplots(figsize=(7.0, 4.0), constrained_layout=True)
    else:
        fig = ax.figure
    p = np.maximum(sg.power, 1e-300)
    vmax = float(p.max())
    im = ax.pcolormesh(
        sg.t,
        sg.omega,
        p,
        shading="nearest",
        cmap="gray_r",
        norm=LogNorm(vmin=vmax * 10.0**-dynamic_range, vmax=vmax),
    )
    fig.colorbar(im, ax=ax, label="power density")
    ax.set_xlabel("t (segment centre)")
    ax.set_ylabel(r"$\omega$ (rad / unit time)")
    if title:
        ax.set_title(title, fontsize=9)
    return fig


def greyscale_plot(dynamic_range: float = 8.0, ax: Any = None) -> Figure:
    """Plot the grey scale used by the spectrograms (thesis Fig. 4.6): dark = high power.

    Parameters
    ----------
    dynamic_range : float
        Decades of power shown, from ``10^-dynamic_range`` to 1 of the maximum.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; default a new 6 x 1.4 inch figure.

    Returns
    -------
    matplotlib.figure.Figure
        The figure holding the colour bar, abscissa ``log10(power / max power)``.
    """
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=(6.0, 1.4), constrained_layout=True)
    else:
        fig = ax.figure
    levels = np.logspace(-dynamic_range, 0, 256)[None, :]
    ax.imshow(np.log10(levels), aspect="auto", cmap="gray_r", extent=(-dynamic_range, 0, 0, 1))
    ax.set_yticks([])
    ax.set_xlabel("log10(power / max power)")
    return fig


def energy_plot(result: Any, ax: Any = None, title: str | None = None) -> Figure:
    """Energy of beam, q and p (and coupling) over time, springs at controlled stiffness."""
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=(7.0, 3.2), constrained_layout=True)
    else:
        fig = ax.figure
    parts = result.energy_parts_effective
    for name, style in (("beam", "k-"), ("q", "b-"), ("p", "r-"), ("coupling", "g:")):
        ax.plot(result.t, parts[name], style, lw=0.7, label=name)
    ax.plot(result.t, result.energy_effective, color="0.5", lw=1.2, label="total")
    ax.set_yscale("symlog", linthresh=1e-8)
    ax.set_xlabel("t")
    ax.set_ylabel("energy")
    ax.legend(frameon=False, ncol=5, fontsize=8)
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title, fontsize=9)
    return fig


def envelope_compare_plot(curves: Any, ax: Any = None, title: str | None = None) -> Figure:
    """Tip-deflection envelopes of several runs on one log axis (suppression comparison)."""
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=(7.0, 3.4), constrained_layout=True)
    else:
        fig = ax.figure
    for label, t, env in curves:
        ax.semilogy(t, np.maximum(env, 1e-16), lw=1, label=label)
    ax.set_xlabel("t")
    ax.set_ylabel("tip envelope")
    ax.legend(frameon=False, fontsize=8)
    ax.grid(alpha=0.3, which="both")
    if title:
        ax.set_title(title, fontsize=9)
    return fig


def control_diagram_plot() -> Figure:
    """Conceptual control logic (thesis Fig. 3.7) as a block diagram."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.0, 3.6), constrained_layout=True)
    ax.set_xlim(0, 10)
    ax.set_ylim(0, 5)
    ax.axis("off")
    boxes = {
        "motion": (0.2, 2.0, "prescribed motion\ns, s', s''"),
        "tune": (2.6, 2.0, "tuning (sec. 3.2)\nomega_q*, Omega_3"),
        "b1": (5.2, 3.4, "1: K_p = omega_p^2 - (2 Omega_3)^2"),
        "b3": (5.2, 0.6, "3: K_q = omega_q^2 - omega_q*^2"),
        "b2": (8.0, 3.4, "2: p feedback\nK_p p + K_dp p'"),
        "b4": (8.0, 0.6, "4: q feedback\nK_q q + K_dq q'"),
    }
    for x, y, text in boxes.values():
        ax.text(
            x + 0.9,
            y + 0.45,
            text,
            ha="center",
            va="center",
            fontsize=8,
            bbox={"boxstyle": "round", "fc": "white", "ec": "k"},
        )
    arrows = [
        ((2.0, 2.45), (2.6, 2.45)),
        ((4.4, 2.6), (5.3, 3.7)),
        ((4.4, 2.3), (5.3, 1.1)),
        ((7.2, 3.85), (8.0, 3.85)),
        ((7.2, 1.05), (8.0, 1.05)),
    ]
    for a, b in arrows:
        ax.annotate("", xy=b, xytext=a, arrowprops={"arrowstyle": "->"})
    ax.text(9.0, 2.45, "beam + mass\n(eqs. 3.7-3.9)", ha="center", va="center", fontsize=8)
    return fig
