"""Shared pieces of the model's checks (tests/test_model.py, tests/test_loads.py)."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from beamcart.model.kernel import power_parts
from beamcart.model.motion import Tabulated


def moving_profile() -> Tabulated:
    """A smooth, non-polynomial motion so that s, s', s'' are all nonzero and distinct."""
    t = np.linspace(0.0, 20.0, 201)
    return Tabulated(
        t=tuple(t), s=tuple(0.45 + 0.4 * np.sin(0.3 * t) * np.exp(-0.02 * t)), bc="not-a-knot"
    )


def integrate_with_work(kern, y0, t_end, rtol=1e-12, atol=1e-14):
    """Integrate the model and the work of drive and control, W' = P (augmented state)."""
    n = y0.size
    out = np.empty(2)

    def rhs(t, z):
        dz = np.empty(n + 1)
        dz[:n] = kern.rhs(t, z[:n])
        power_parts(t, z[:n], kern.data, kern.work, out, kern.exact)
        dz[n] = out[0] + out[1]
        return dz

    t_eval = np.linspace(0, t_end, 401)
    sol = solve_ivp(
        rhs, (0, t_end), np.append(y0, 0.0), method="DOP853", rtol=rtol, atol=atol, t_eval=t_eval
    )
    assert sol.success
    E = kern.diagnostics(sol.t, sol.y[:n].T)[:, :4].sum(axis=1)
    return E, sol.y[n]
