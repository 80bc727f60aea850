"""The frozen-state 2:1 resonance in closed form: :class:`Triad`, :func:`triad_at_rest`.

Invariants, exchange period, phase-locked states and their stability, damped decay of the 2:1
slow flow of two modes at a frozen cart state; :func:`triad_at_rest` takes its coefficients from
the stored term table at a cart position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...control.controllers import ConstantGains
from ...model.params import System
from .coefficients import gammas, modal_coefficients
from .table import table_row

__all__ = ["Triad", "triad_at_rest"]


@dataclass(frozen=True)
class Triad:
    """The 2:1 slow flow of a low mode L and a high mode H at a frozen cart state.

        A_L' = -mu_L A_L + g_L A_H conj(A_L) e^{i sigma t}
        A_H' = -mu_H A_H + g_H A_L^2 e^{-i sigma t},      sigma = Omega_H - 2 Omega_L

    (Nayfeh and Mook's (6.5) with ``g_L = i delta_1 / (2 omega_1)``, ``g_H = i delta_2 / (2
    omega_2)``). For beamcart L is the lower mode of the (q, beam-1) pair and H the p mode
    (:func:`triad_at_rest`). Conservative coupling has ``g = i c`` with real ``c``; then ``N =
    |A_L|^2 / c_L + |A_H|^2 / c_H`` is invariant (Manley-Rowe) and ``H = Re Z - sigma |A_L|^2 /
    (2 c_L)``, ``Z = A_H conj(A_L)^2 e^{i sigma t}``, too.

    Parameters
    ----------
    omega_low, omega_high : float
        Frequencies.
    g_low, g_high : complex
        Coupling coefficients.
    sigma : float
        Detuning ``Omega_H - 2 Omega_L``.
    mu_low, mu_high : float
        Linear decay rates.
    """

    omega_low: float
    omega_high: float
    g_low: complex
    g_high: complex
    sigma: float = 0.0
    mu_low: float = 0.0
    mu_high: float = 0.0

    @property
    def c(self) -> tuple[float, float]:
        """``(c_L, c_H) = (Im g_L, Im g_H)``."""
        return float(np.imag(self.g_low)), float(np.imag(self.g_high))

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """Autonomous real form in ``(A_L, B_H = A_H e^{i sigma t})``: ``y = (Re, Im, Re, Im)``.

        Parameters
        ----------
        t : float
        y : numpy.ndarray

        Returns
        -------
        numpy.ndarray
        """
        aL, bH = y[0] + 1j * y[1], y[2] + 1j * y[3]
        dL = -self.mu_low * aL + self.g_low * bH * np.conj(aL)
        dH = (1j * self.sigma - self.mu_high) * bH + self.g_high * aL * aL
        return np.array([dL.real, dL.imag, dH.real, dH.imag])

    def integrate(
        self, a_low: complex, a_high: complex, t: np.ndarray, rtol: float = 1e-11
    ) -> tuple[np.ndarray, np.ndarray]:
        """``A_L(t)``, ``A_H(t)`` from the given initial amplitudes (SciPy DOP853).

        Parameters
        ----------
        a_low, a_high : complex
            ``A_L(0)``, ``A_H(0)``.
        t : numpy.ndarray
            Output times (increasing, from 0).
        rtol : float
            Relative tolerance (absolute: ``rtol`` times the initial size).

        Returns
        -------
        A_L, A_H : numpy.ndarray
        """
        from scipy.integrate import solve_ivp

        y0 = np.array(
            [complex(a_low).real, complex(a_low).imag, complex(a_high).real, complex(a_high).imag]
        )
        scale = max(float(np.max(np.abs(y0))), 1e-300)
        sol = solve_ivp(
            self.rhs,
            (0.0, float(t[-1])),
            y0,
            method="DOP853",
            t_eval=t,
            rtol=rtol,
            atol=rtol * scale,
        )
        aL = sol.y[0] + 1j * sol.y[1]
        aH = (sol.y[2] + 1j * sol.y[3]) * np.exp(-1j * self.sigma * sol.t)
        return aL, aH

    def sech(self, a_low: float, t: np.ndarray) -> np.ndarray:
        """``|A_L|(t) = |A_L(0)| sech(kappa t)``, ``kappa = |A_L(0)| sqrt(c_L c_H)``: the exchange.

        Exact for ``sigma = mu = 0`` and ``A_H(0) = 0`` (the high mode takes all the energy,
        asymptotically); the time scale is inversely proportional to the initial amplitude.

        Parameters
        ----------
        a_low : float
            ``|A_L(0)|``.
        t : numpy.ndarray

        Returns
        -------
        numpy.ndarray
        """
        cl, ch = self.c
        return abs(a_low) / np.cosh(abs(a_low) * math.sqrt(cl * ch) * np.asarray(t))

    def exchange_period(self, a_low: complex, a_high: complex = 0.0) -> float:
        """Period of the undamped energy exchange (complete elliptic integral of the first kind).

        With ``X = |A_L|^2``: ``X'^2 = P(X) = 4 c_L^2 [c_H X^2 (N - X / c_L) - (H + sigma X / (2
        c_L))^2]``, a cubic; ``X`` oscillates between its two largest roots ``e_2 <= X <= e_1``
        and the period is ``4 K(k) / sqrt(4 c_L c_H (e_1 - e_3))`` with ``k^2 = (e_1 - e_2) /
        (e_1 - e_3)``. Infinite when ``sigma = 0`` and ``A_H(0) = 0`` (the sech solution).

        Parameters
        ----------
        a_low, a_high : complex
            Initial amplitudes.

        Returns
        -------
        float
            Time units (inf for the heteroclinic case).

        Raises
        ------
        ValueError
            If the coupling is not conservative (``Re g != 0``) or ``c_L c_H <= 0``.
        """
        from scipy.special import ellipk

        cl, ch = self.c
        if abs(np.real(self.g_low)) > 1e-9 * abs(self.g_low) or abs(
            np.real(self.g_high)
        ) > 1e-9 * abs(self.g_high):
            raise ValueError("exchange_period needs conservative coupling (g purely imaginary)")
        if not cl * ch > 0:
            raise ValueError(f"c_L c_H = {cl * ch:g} must be > 0 for a bounded exchange")
        aL, aH = complex(a_low), complex(a_high)
        X0 = abs(aL) ** 2
        N = X0 / cl + abs(aH) ** 2 / ch
        H = (aH * np.conj(aL) ** 2).real - self.sigma * X0 / (2 * cl)
        # P(X) = -4 cl ch X^3 + 4 cl^2 ch N X^2 - 4 cl^2 (H + sigma X / (2 cl))^2
        coeffs = [
            -4 * cl * ch,
            4 * cl**2 * ch * N - self.sigma**2,
            -4 * cl * H * self.sigma,
            -4 * cl**2 * H**2,
        ]
        e = np.sort(np.roots(coeffs).real)[::-1]
        e1, e2, e3 = e
        if e1 - e3 <= 0:
            return math.inf
        k2 = (e1 - e2) / (e1 - e3)
        if k2 >= 1.0 - 1e-15:
            return math.inf
        return float(4.0 * ellipk(k2) / math.sqrt(4 * cl * ch * (e1 - e3)))

    def fixed_points(self, n_invariant: float) -> list[dict[str, Any]]:
        """Steady states of the undamped slow flow at a given ``N`` and their stability.

        In a frame rotating with ``A_L = r e^{i lambda t}``, ``A_H = rho e^{i phi} e^{i (2 lambda -
        sigma) t}``: the semi-trivial state (``r = 0``, all in H) and the two phase-locked states
        ``phi = 0, pi`` with ``3 c_L rho^2 -+ sigma rho - c_H c_L N = 0``. Stability from the
        eigenvalues of the real Jacobian in that frame (one zero pair is the phase symmetry).

        Parameters
        ----------
        n_invariant : float
            ``N = |A_L|^2 / c_L + |A_H|^2 / c_H``.

        Returns
        -------
        list of dict
            ``kind``, ``a_low``, ``a_high`` (|A|), ``lam`` (frequency shift of L),
            ``max_growth`` (largest real part of the eigenvalues) and ``stable``.
        """
        cl, ch = self.c
        # A_H -> -A_H flips the signs of both couplings: work with c_L > 0
        flip = -1.0 if cl < 0 else 1.0
        cl, ch, n_invariant = flip * cl, flip * ch, flip * n_invariant
        g_low, g_high = flip * self.g_low, flip * self.g_high
        out = []
        rho_s = math.sqrt(max(ch * n_invariant, 0.0))
        states: list[tuple[str, float, complex, float]] = []
        # semi-trivial: A_L = 0, A_H = rho (any lambda; take the one locking L to H/2)
        states.append(("high mode only", 0.0, complex(rho_s), 0.5 * self.sigma))
        for kind, sgn in (("phase-locked, phi = 0", 1.0), ("phase-locked, phi = pi", -1.0)):
            disc = self.sigma**2 + 12 * cl**2 * ch * n_invariant
            rho = (sgn * self.sigma + math.sqrt(disc)) / (6 * cl)
            r2 = cl * (n_invariant - rho**2 / ch)
            if rho > 0 and r2 > 0:
                states.append((kind, math.sqrt(r2), complex(sgn * rho), sgn * cl * rho))
        for kind, r, bh, lam in states:
            y = np.array([r, 0.0, bh.real, bh.imag])

            def f(yy: np.ndarray, lam: float = lam) -> np.ndarray:
                aL, bH = yy[0] + 1j * yy[1], yy[2] + 1j * yy[3]
                dL = -1j * lam * aL + g_low * bH * np.conj(aL)
                dH = -1j * (2 * lam - self.sigma) * bH + g_high * aL * aL
                return np.array([dL.real, dL.imag, dH.real, dH.imag])

            Jm = np.zeros((4, 4))
            h = 1e-7 * max(1.0, float(np.max(np.abs(y))))
            for j in range(4):
                e = np.zeros(4)
                e[j] = h
                Jm[:, j] = (f(y + e) - f(y - e)) / (2 * h)
            growth = float(np.max(np.linalg.eigvals(Jm).real))
            scale = max(abs(cl), abs(ch)) * max(r, abs(bh), 1e-300)
            out.append(
                {
                    "kind": kind,
                    "a_low": r,
                    "a_high": abs(bh),
                    "lam": lam,
                    "max_growth": growth,
                    "stable": growth <= 1e-6 * scale,
                }
            )
        return out

    def parametric_threshold(self) -> float:
        """Give ``|A_H|`` above which the high-mode-only state is unstable.

        The lower mode grows parametrically where ``|g_L| |A_H| > sqrt(mu_L^2 + sigma^2 / 4)``.

        Returns
        -------
        float
        """
        return math.sqrt(self.mu_low**2 + 0.25 * self.sigma**2) / abs(self.g_low)

    def algebraic_rate(self) -> float:
        """``kappa`` of the algebraic decay ``|A_L|^2 ~ 1 / (2 kappa t)`` when only H is damped.

        With ``mu_L = 0`` the high mode is slaved, ``A_H ~ g_H A_L^2 / (mu_H - i sigma) e^{-i sigma
        t}``, so ``|A_L|' = -kappa |A_L|^3``, ``kappa = c_L c_H mu_H / (mu_H^2 + sigma^2)``; with
        ``mu_L > 0`` the decay turns exponential, ``e^{-mu_L t}``, once ``mu_L > kappa |A_L|^2``.

        Returns
        -------
        float
        """
        cl, ch = self.c
        return cl * ch * self.mu_high / (self.mu_high**2 + self.sigma**2)


def triad_at_rest(system: System, s: float, kdp: float = 0.0, kdq: float = 0.0) -> Triad:
    """Build the 2:1 slow flow of the lower pair mode (L) and the p mode (H), the cart at rest.

    Coefficients from the stored term table evaluated with :func:`modal_coefficients` at
    ``s`` (springs as in ``system``, constant damping gains).

    Parameters
    ----------
    system : System
        Springs ``omega_p``, ``omega_q`` (e.g. the one-mode tuning at s), ``n_modes``,
        ``formulation``.
    s : float
        Cart position.
    kdp, kdq : float
        Velocity gains.

    Returns
    -------
    Triad
    """
    from ...model.motion import Stationary

    co = modal_coefficients(
        system, Stationary(s=float(s)), np.array([0.0, 1.0]), ConstantGains(kdp=kdp, kdq=kdq), 1.0
    )
    lo, hi = 2, 0
    rows = np.array(
        [
            table_row(None, lo, [[hi, 0], [lo, 1]], [1, 0, -2]),
            table_row(None, hi, [[lo, 0], [lo, 0]], [-1, 0, 2]),
            table_row(None, lo, [[lo, 0]], [0, 0, 0]),
            table_row(None, hi, [[hi, 0]], [0, 0, 0]),
        ]
    )
    g = gammas(co, rows)[0]
    om = co.omega[0]
    return Triad(
        omega_low=float(om[lo]),
        omega_high=float(om[hi]),
        g_low=complex(g[0]),
        g_high=complex(g[1]),
        sigma=float(om[hi] - 2 * om[lo]),
        mu_low=float(-g[2].real),
        mu_high=float(-g[3].real),
    )
