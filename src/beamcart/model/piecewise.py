"""Piecewise polynomials: the one representation of every smooth function of one variable.

Cart profiles s(t) (:mod:`beamcart.motion`), controller gain schedules (:mod:`beamcart.control`)
and tabulated mode shapes (:class:`beamcart.basis.TabulatedBasis`) are all stored as

    breaks : (pieces + 1,)            increasing breakpoints
    coeffs : (pieces, order, channels) coeffs[k, j, c] multiplies (x - breaks[k])**j

and evaluated, with two derivatives, by the compiled :func:`pp_eval`. Outside its breakpoints a
piecewise polynomial is *held*: the value at the nearest end, with zero derivatives.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["pp_eval", "pp_table"]


@njit(cache=True, inline="always")
def pp_eval(breaks: np.ndarray, coeffs: np.ndarray, t: float, out: np.ndarray) -> None:
    """Evaluate a piecewise polynomial and its first two derivatives at ``t``.

    ``coeffs[k, j, c]`` multiplies ``(t - breaks[k])**j`` on piece ``k`` for channel ``c``.
    ``out[0, c]``, ``out[1, c]``, ``out[2, c]`` receive value, first and second derivative.
    Outside ``[breaks[0], breaks[-1]]`` the polynomial is held (value at the nearest end, zero
    derivatives). Numba-compiled; the shapes are not checked.

    Parameters
    ----------
    breaks : numpy.ndarray
        Increasing breakpoints, shape ``(pieces + 1,)``.
    coeffs : numpy.ndarray
        Coefficients in ascending powers, shape ``(pieces, order, channels)``.
    t : float
        Evaluation point (a time for s(t) and gain schedules, a position for a tabulated basis).
    out : numpy.ndarray
        Output, shape ``(3, channels)`` at least; overwritten.
    """
    npieces, order, nch = coeffs.shape
    hold = False
    if t <= breaks[0]:
        k = 0
        tau = 0.0
        hold = bool(t < breaks[0])
    elif t >= breaks[npieces]:
        k = npieces - 1
        tau = breaks[npieces] - breaks[k]
        hold = bool(t > breaks[npieces])
    else:
        k = int(np.searchsorted(breaks, t, side="right")) - 1
        tau = t - breaks[k]
    for c in range(nch):
        v = 0.0
        d1 = 0.0
        d2 = 0.0
        for j in range(order - 1, -1, -1):  # Horner for value and both derivatives
            d2 = d2 * tau + 2.0 * d1
            d1 = d1 * tau + v
            v = v * tau + coeffs[k, j, c]
        out[0, c] = v
        if hold:
            out[1, c] = 0.0
            out[2, c] = 0.0
        else:
            out[1, c] = d1
            out[2, c] = d2


@njit(cache=True)
def pp_table(breaks: np.ndarray, coeffs: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Evaluate a piecewise polynomial and its first two derivatives at many points.

    Numba-compiled; :func:`pp_eval` at each point (held outside the breakpoints).

    Parameters
    ----------
    breaks : numpy.ndarray
        Increasing breakpoints, shape ``(pieces + 1,)``.
    coeffs : numpy.ndarray
        Coefficients in ascending powers, shape ``(pieces, order, channels)``.
    t : numpy.ndarray
        Evaluation points, 1-d.

    Returns
    -------
    numpy.ndarray
        Shape ``(3, len(t), channels)``: values, first and second derivatives.
    """
    nc = coeffs.shape[2]
    out = np.empty((3, t.size, nc))
    tmp = np.empty((3, nc))
    for a in range(t.size):
        pp_eval(breaks, coeffs, t[a], tmp)
        for i in range(3):  # element by element: a slice assignment compiles numba's
            for c in range(nc):  # shape-mismatch error path (~2 s of a cold run's compile)
                out[i, a, c] = tmp[i, c]
    return out
