"""Figures. Each ``*_plot(..., ax=None)`` draws into given axes or a new figure and returns it."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..model.params import supports

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from ..solvers.result import Result

__all__ = [
    "content_limit",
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
    """Time response, thesis Fig. 4.2 layout: (a) p, (b) q, (c) beam tip deflection.

    Where the right end is supported (``boundary`` not ending in ``free``), the tip does not move
    and panel (c) shows the midspan deflection v(1/2, t) instead.
    """
    fig, ax = _figure(ax, 3, (7.0, 6.5))
    sc = getattr(result, "scales", None)  # an SI run: seconds and metres
    ft, fl = (1.0, 1.0) if sc is None else (sc.time, sc.length)
    unit = "" if sc is None else " [m]"
    if supports(str(getattr(result.system, "boundary", "clamped-free")))[1] == "free":
        beam = (result.tip, "(c) tip deflection v(1,t)")
    else:
        beam = (result.deflection(0.5), "(c) midspan deflection v(1/2,t)")
    for a, (sig, label) in zip(
        ax, ((result.p, "(a) p(t)"), (result.q, "(b) q(t)"), beam), strict=True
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
    ax[1].legend(frameon=False, loc="best")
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
        a.legend(frameon=False, loc="best")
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

    Parameters
    ----------
    spectra : list of (str, Spectrum)
        Label and :class:`~beamcart.spectral.Spectrum` of each panel.
    omega3 : float, optional
        Draw multiples of Omega_3: odd ones dotted, even ones dashed. Give it only for a record
        over which Omega_3 stays within the resolution; default no harmonic lines.
    beam : array_like, optional
        Beam frequencies, drawn as red dash-dot lines (shape ``(k,)``), or the bands they sweep
        over the record, drawn shaded (shape ``(k, 2)``, ``[low, high]`` per mode); the k-th
        entry is labelled "beam mode k + 2" (modes 2 and up: mode 1 is in the Omega_2/Omega_3
        pair).
    ax : array of matplotlib.axes.Axes, optional
        One axes per spectrum; default a new figure.
    omega_max : float
        Upper end of the frequency axis.
    title : str, optional
        Title of the top panel.

    Returns
    -------
    matplotlib.figure.Figure
        With a legend (outside the data, right of the top panel) naming every marking drawn.
    """
    spectra = list(spectra)
    fig, ax = _figure(ax, len(spectra), (8.0, 2.4 * len(spectra)))
    bands = None
    if beam is not None and len(beam):
        b = np.asarray(beam, dtype=float)
        bands = np.column_stack([b, b]) if b.ndim == 1 else b
    for row, (a, (label, sp)) in enumerate(zip(ax, spectra, strict=True)):
        k = sp.omega <= omega_max
        a.semilogy(sp.omega[k], np.maximum(sp.power[k], 1e-300), "k-", lw=0.6, label="_spectrum")
        if omega3:
            for j in range(1, int(omega_max / omega3) + 1):
                odd = bool(j % 2)
                tag = "odd" if odd else "even"
                a.axvline(
                    j * omega3,
                    color="0.6" if odd else "0.35",
                    lw=0.5,
                    ls=":" if odd else "--",
                    label=f"{tag} multiples of $\\Omega_3$ = {omega3:.3g}"
                    if row == 0 and j <= 2
                    else "_nolegend_",
                )
        for i, (lo, hi) in enumerate(bands if bands is not None else []):
            if lo > omega_max:
                continue
            lab = f"beam mode {i + 2}" if row == 0 else "_nolegend_"
            if hi - lo > 0:
                a.axvspan(lo, min(hi, omega_max), color="tab:red", alpha=0.18, lw=0, label=lab)
            else:
                a.axvline(lo, color="tab:red", lw=0.6, ls="-.", label=lab)
        a.set_ylabel(f"{label}\nmean sq. amplitude")
        a.grid(alpha=0.2)
    ax[-1].set_xlabel(r"$\omega$ (rad / unit time)")
    handles, labels = ax[0].get_legend_handles_labels()
    if handles:
        ax[0].legend(
            handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize=8
        )
    if title:
        ax[0].set_title(title, fontsize=9)
    return fig


def content_limit(sg: Any, dynamic_range: float = 8.0, margin: float = 0.1) -> float:
    """Upper frequency of the visible content of a spectrogram (to crop its frequency axis).

    Parameters
    ----------
    sg : Spectrogram
        ``omega`` and ``power[frequency, time]``.
    dynamic_range : float
        Decades below the maximum that the grey scale shows.
    margin : float
        Relative margin added above the highest visible row.

    Returns
    -------
    float
        ``(1 + margin)`` times the highest frequency whose power reaches
        ``max * 10^-dynamic_range`` in some time slice (plus one bin), capped at the band's top.
    """
    p = np.asarray(sg.power)
    omega = np.asarray(sg.omega)
    if p.size == 0:
        return float(omega[-1]) if omega.size else 1.0
    vis = np.flatnonzero(p.max(axis=1) >= p.max() * 10.0**-dynamic_range)
    top = omega[vis[-1]] if vis.size else omega[-1]
    bin_ = omega[1] - omega[0] if omega.size > 1 else 0.0
    return float(min(omega[-1], top * (1.0 + margin) + bin_))


def spectrogram_plot(
    sg: Any,
    ax: Any = None,
    title: str | None = None,
    dynamic_range: float = 8.0,
    crop: bool = True,
    curves: Any = None,
) -> Figure:
    """Spectrogram in grey scale, dark = high power, log scale (thesis Figs. 4.5-4.10).

    Parameters
    ----------
    sg : Spectrogram
        Times ``t``, frequencies ``omega`` and ``power[frequency, time]``.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; default a new figure.
    title : str, optional
        Axes title.
    dynamic_range : float
        Decades of power shown below the maximum.
    crop : bool
        Crop the frequency axis to the content (:func:`content_limit`) instead of showing the
        whole band.
    curves : list of (numpy.ndarray, numpy.ndarray, str), optional
        Frequency histories ``(t, omega(t), label)`` to overlay (e.g. ``k Omega_3(t)``), with a
        legend below the axes.

    Returns
    -------
    matplotlib.figure.Figure
    """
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
    if crop and len(sg.omega) > 1:
        ax.set_ylim(float(sg.omega[0]), content_limit(sg, dynamic_range))
    styles = ("--", ":", "-.", (0, (5, 1, 1, 1)))
    for i, (tc, wc, lab) in enumerate(curves or []):
        ax.plot(tc, wc, color="tab:red", lw=0.9, ls=styles[i % len(styles)], alpha=0.8, label=lab)
    if curves:
        ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.16), ncol=4, frameon=False, fontsize=8)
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
    ax.legend(frameon=False, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title, fontsize=9)
    return fig


def envelope_compare_plot(
    curves: Any, ax: Any = None, title: str | None = None, floor: float | None = None
) -> Figure:
    """Tip-deflection envelopes of several runs on one log axis (suppression comparison).

    Parameters
    ----------
    curves : list of (str, numpy.ndarray, numpy.ndarray)
        Label, times and envelope of each run.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; default a new figure.
    title : str, optional
        Axes title.
    floor : float, optional
        Noise floor of the runs (``10 atol``): values below it are shaded grey as noise.

    Returns
    -------
    matplotlib.figure.Figure
        With the legend outside the axes, right of the data.
    """
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=(8.0, 3.4), constrained_layout=True)
    else:
        fig = ax.figure
    for label, t, env in curves:
        ax.semilogy(t, np.maximum(env, 1e-16), lw=1, label=label)
    if floor is not None:
        ax.axhspan(1e-16, floor, color="0.85", lw=0, zorder=0, label=f"noise floor ({floor:.0e})")
    ax.set_xlabel("t")
    ax.set_ylabel("tip envelope")
    ax.legend(frameon=False, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(alpha=0.3, which="both")
    if title:
        ax.set_title(title, fontsize=9)
    return fig


#: Blocks of :func:`control_diagram_plot`: name -> (centre x, centre y, width, height, text).
_DIAGRAM_BLOCKS: dict[str, tuple[float, float, float, float, str]] = {
    "motion": (1.9, 6.3, 3.4, 1.1, "prescribed cart motion\n$s(t),\\ s'(t),\\ s''(t)$"),
    "tuning": (6.0, 6.3, 3.4, 1.1, "tuning (sec. 3.2)\n$\\omega_q^*(t),\\ \\Omega_3(t)$"),
    "schedule": (
        10.4,
        6.3,
        3.8,
        1.3,
        "gain schedule\n$K_p = \\omega_p^2 - (2\\Omega_3)^2$\n$K_q = \\omega_q^2 - \\omega_q^{*2}$",
    ),
    "fb_p": (6.0, 3.7, 4.0, 1.1, "p feedback\n$u_p = m\\,[K_p (p - p_e) - K_{dp}\\,\\dot p]$"),
    "fb_q": (
        10.4,
        3.7,
        4.0,
        1.1,
        "q feedback\n$u_q = m\\,[K_q (q - q_e) - K_{dq}\\,\\dot q]$",
    ),
    "plant": (
        8.2,
        0.9,
        7.6,
        1.2,
        "beam + mass on the cart (eqs. 3.7-3.9)\n"
        "passive springs $\\omega_p, \\omega_q$; closed loop: springs $\\omega_p^2 - K_p$, "
        "$\\omega_q^2 - K_q$, dampers $K_{dp}, K_{dq}$",
    ),
}


def control_diagram_plot(title: str | None = None) -> Figure:
    """Control logic of thesis Fig. 3.7 as a closed-loop block diagram.

    The prescribed motion feeds the tuning (omega_q*, Omega_3 along the path), which sets the
    position gains; the plant's measured p, p', q, q' come back to the feedback laws
    ``u_p = m [K_p (p - p_e) - K_dp p']`` and ``u_q = m [K_q (q - q_e) - K_dq q']`` (the terms of
    (3.7)-(3.8): the position gains cancel part of the passive springs, the velocity gains damp),
    which act on the plant; the motion drives the plant as well. Arrows run between block edges
    (never through text); the blocks are :data:`_DIAGRAM_BLOCKS`.

    Parameters
    ----------
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyBboxPatch

    fig, ax = plt.subplots(figsize=(9.0, 5.0), constrained_layout=True)
    ax.set_xlim(0, 12.6)
    ax.set_ylim(0, 7.2)
    ax.axis("off")
    edge: dict[str, dict[str, float]] = {}
    for name, (x, y, w, h, text) in _DIAGRAM_BLOCKS.items():
        ax.add_patch(
            FancyBboxPatch(
                (x - w / 2, y - h / 2),
                w,
                h,
                boxstyle="round,pad=0.02,rounding_size=0.12",
                fc="#f3f6fb" if name == "plant" else "white",
                ec="k",
                lw=1.0,
            )
        )
        ax.text(x, y, text, ha="center", va="center", fontsize=8.5)
        edge[name] = {
            "l": x - w / 2,
            "r": x + w / 2,
            "b": y - h / 2,
            "t": y + h / 2,
            "x": x,
            "y": y,
        }

    def arrow(a: tuple[float, float], b: tuple[float, float], style: str = "-|>") -> None:
        ax.annotate(
            "",
            xy=b,
            xytext=a,
            arrowprops={"arrowstyle": style, "color": "k", "lw": 1.0, "shrinkA": 0, "shrinkB": 0},
        )

    def label(x: float, y: float, text: str, ha: str = "left") -> None:
        ax.text(x, y, text, ha=ha, va="center", fontsize=8, color="0.25")

    e = edge
    arrow((e["motion"]["r"], 6.3), (e["tuning"]["l"], 6.3))
    arrow((e["tuning"]["r"], 6.3), (e["schedule"]["l"], 6.3))
    # gains down to both feedback laws
    arrow((e["schedule"]["x"], e["schedule"]["b"]), (e["fb_q"]["x"], e["fb_q"]["t"]))
    label(e["schedule"]["x"] + 0.1, 4.95, "$K_q(t)$")
    arrow((e["schedule"]["l"] + 0.4, e["schedule"]["b"]), (e["fb_p"]["r"] - 0.4, e["fb_p"]["t"]))
    label(8.05, 4.95, "$K_p(t)$", ha="right")
    # the loop: measured states up, feedback forces down
    for fb, sym in (("fb_p", "p"), ("fb_q", "q")):
        x0 = e[fb]["x"]
        arrow((x0 - 0.7, e["plant"]["t"]), (x0 - 0.7, e[fb]["b"]))
        label(x0 - 0.8, 2.3, f"${sym},\\ \\dot {sym}$", ha="right")
        arrow((x0 + 0.7, e[fb]["b"]), (x0 + 0.7, e["plant"]["t"]))
        label(x0 + 0.8, 2.3, f"$u_{sym}$")
    # the motion drives the plant (and is the tuning's input)
    xm = e["motion"]["x"]
    arrow((xm, e["motion"]["b"]), (xm, 0.9), style="-")
    arrow((xm, 0.9), (e["plant"]["l"], 0.9))
    label(xm + 0.12, 3.7, "$s(t)$ drives\nthe cart")
    if title:
        ax.set_title(title, fontsize=10)
    return fig
