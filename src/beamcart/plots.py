"""Figures. Each ``*_plot(..., ax=None)`` draws into given axes or a new figure and returns it."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from .result import Result

__all__ = ["response_plot"]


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
