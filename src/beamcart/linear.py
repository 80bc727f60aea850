"""Linear frequencies about equilibrium with the cart state frozen (thesis sec. 3.1-3.2).

Linearising (3.7)-(3.9) about ``p = p_e``, ``q = q_e``, ``alpha = 0`` with ``s, s', s''`` frozen
(eq. 3.1) gives ``M x'' + C x' + K x = 0`` with ``x = (p, q, alpha)`` (p and q rows scaled by m):

    M = [[m, 0, 0], [0, m, m phi^T], [0, m phi, I + m phi phi^T]]
    C : C_pp = m K_dp, C_qq = m K_dq, C_qa = m s' phi'^T, C_aa = 2 m s' phi phi'^T,
        C_aq = L m s' phi'
    K : K_pp = m w_p^2, K_qq = m w_q^2,
        K_aa = diag(k^4) + m s'' phi phi'^T + m s'^2 phi phi''^T + L m s'^2 phi' phi'^T

(``L = 1`` for the Lagrangian formulation, 0 for the printed one; ``w^2`` are the effective
stiffnesses). The p row decouples: ``Omega_1 = w_p`` (undamped). The constant ``s''`` forcing of
the p row only shifts p's equilibrium and does not enter.

With ``x ~ e^{i Omega t}`` the frequencies are the real parts of the roots ``Omega`` with
positive real part; the speed terms make them complex (gyroscopic and damping-like). The
one-mode model (3.2)-(3.6) is the same system for ``n = 1`` with the beam row divided by
``1 + m phi_1^2``; its quartic (3.6) is coded with the two printed typos fixed (SYSTEM.md sec. 5),
and extended by the Lagrangian term ``c_5 = L m s' phi_1' / (1 + m phi_1^2)``:

    (1 - c1 c3) W^4 + i(c1 c5 + c2 c3 - c4) W^3 + (c2 c5 - w_1^2 - w_q^2) W^2 + i c4 w_q^2 W
        + w_1^2 w_q^2 = 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from .basis import cantilever
from .params import System, check_real

__all__ = ["MODELS", "Frequencies", "frequencies", "linear_matrices", "quartic_coefficients"]

MODELS = ("one_mode", "n_mode")


def _check_state(s: Any, sdot: Any, sddot: Any) -> tuple[float, float, float]:
    return (
        check_real("s", s, lo=0.0, hi=1.0),
        check_real("sdot", sdot, lo=-10.0, hi=10.0),
        check_real("sddot", sddot, lo=-100.0, hi=100.0),
    )


def linear_matrices(
    system: System,
    s: float,
    sdot: float = 0.0,
    sddot: float = 0.0,
    kdp: float = 0.0,
    kdq: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(M, C, K)`` of the linearised n-mode system (eq. 3.1), coordinates ``(p, q, alpha)``."""
    s, sd, sdd = _check_state(s, sdot, sddot)
    b = cantilever(system.n_modes)
    n = b.n
    f0, f1, f2 = b.eval(s, 0), b.eval(s, 1), b.eval(s, 2)
    m = system.m
    lagr = 1.0 if system.formulation == "lagrangian" else 0.0
    M = np.zeros((n + 2, n + 2))
    C = np.zeros_like(M)
    K = np.zeros_like(M)
    M[0, 0] = M[1, 1] = m
    M[1, 2:] = M[2:, 1] = m * f0
    M[2:, 2:] = b.mass_matrix() + m * np.outer(f0, f0)
    C[0, 0] = m * kdp
    C[1, 1] = m * kdq
    C[1, 2:] = m * sd * f1
    C[2:, 1] = lagr * m * sd * f1
    C[2:, 2:] = 2.0 * m * sd * np.outer(f0, f1)
    K[0, 0] = m * system.omega_p**2
    K[1, 1] = m * system.omega_q**2
    K[2:, 2:] = (
        system.stiffness_scale * b.stiffness_matrix()
        + m * sdd * np.outer(f0, f1)
        + m * sd**2 * np.outer(f0, f2)
        + lagr * m * sd**2 * np.outer(f1, f1)
    )
    return M, C, K


def quartic_terms(
    system: System, s: np.ndarray, sd: np.ndarray, sdd: np.ndarray
) -> tuple[np.ndarray, ...]:
    """``c1, c2, c3, c4, c5, w1^2`` of the one-mode model (3.3), for arrays of cart states."""
    b = cantilever(1)
    f0, f1, f2 = (b.eval(s, d)[..., 0] for d in range(3))
    m = system.m
    lagr = 1.0 if system.formulation == "lagrangian" else 0.0
    den = 1.0 + m * f0**2
    c1 = f0
    c2 = sd * f1
    c3 = m * f0 / den
    c4 = 2.0 * m * sd * f0 * f1 / den
    c5 = lagr * m * sd * f1 / den
    w1 = (
        m * sdd * f0 * f1
        + m * sd**2 * f0 * f2
        + lagr * m * sd**2 * f1**2
        + system.stiffness_scale * b.k[0] ** 4
    ) / den
    return c1, c2, c3, c4, c5, w1


def quartic_from_terms(terms: tuple[np.ndarray, ...], wq: np.ndarray) -> np.ndarray:
    """Quartic coefficients ``(..., 5)`` (highest power first) for spring frequencies ``wq``."""
    c1, c2, c3, c4, c5, w1 = terms
    wq2 = np.asarray(wq, dtype=float) ** 2
    return np.stack(
        [
            (1.0 - c1 * c3) + 0j,
            1j * (c1 * c5 + c2 * c3 - c4),
            (c2 * c5 - w1 - wq2) + 0j,
            1j * c4 * wq2,
            (w1 * wq2) + 0j,
        ],
        axis=-1,
    )


def quartic_coefficients(
    system: System, s: float, sdot: float = 0.0, sddot: float = 0.0
) -> np.ndarray:
    """Coefficients (highest power first) of the one-mode quartic in Omega (eq. 3.6, fixed)."""
    s, sd, sdd = _check_state(s, sdot, sddot)
    terms = quartic_terms(system, np.array([s]), np.array([sd]), np.array([sdd]))
    return quartic_from_terms(terms, np.array([system.omega_q]))[0]


def pair_and_slope(coeffs: np.ndarray, wq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched: the two roots with largest real part ``(W2, W3)`` and ``d(W2 - W3)/d omega_q``.

    Roots from the eigenvalues of the stacked companion matrices; the slope by implicit
    differentiation of ``P(W; omega_q) = 0``: ``dW/d omega_q = -(dP/d omega_q) / (dP/dW)``, where
    only the ``omega_q^2`` terms of P depend on omega_q. Exact to rounding.
    """
    n = coeffs.shape[0]
    a = coeffs
    comp = np.zeros((n, 4, 4), dtype=complex)
    comp[:, 0, :] = -a[:, 1:] / a[:, :1]
    comp[:, 1, 0] = comp[:, 2, 1] = comp[:, 3, 2] = 1.0
    raw = np.linalg.eigvals(comp)
    r = np.take_along_axis(raw, np.argsort(-raw.real, axis=1), axis=1)
    W2, W3 = r[:, 0], r[:, 1]
    wq = np.asarray(wq, dtype=float)
    c4i = a[:, 3] / wq**2  # i c4
    w1 = a[:, 4] / wq**2

    def slope(W: np.ndarray) -> np.ndarray:
        dP_dW = 4 * a[:, 0] * W**3 + 3 * a[:, 1] * W**2 + 2 * a[:, 2] * W + a[:, 3]
        return -(2.0 * wq * (-(W**2) + c4i * W + w1)) / dP_dW

    return W2, W3, (slope(W2) - slope(W3)).real


@dataclass(frozen=True)
class Frequencies:
    """Linear frequencies at one frozen cart state.

    Attributes
    ----------
    omega : numpy.ndarray
        All frequencies (real parts of the roots with positive real part), ascending.
    decay : numpy.ndarray
        Matching decay rates (positive = decaying), ``-Re(lambda)`` for ``e^{lambda t}``.
    omega1 : float
        The p-mode frequency Omega_1.
    omega2, omega3 : float
        The pair continuing from the q mode and the first beam mode, ``omega2 >= omega3``
        (identified by eigenvector content in q and alpha_1).
    sigma : float
        ``omega2 - omega3``.
    model : str
    """

    omega: np.ndarray
    decay: np.ndarray
    omega1: float
    omega2: float
    omega3: float
    model: str

    @property
    def sigma(self) -> float:
        """Frequency gap ``omega2 - omega3`` of the (q, beam-1) pair."""
        return self.omega2 - self.omega3

    def to_dict(self) -> dict[str, Any]:
        """Return a plain-dict form (JSON-able: the arrays become lists).

        Returns
        -------
        dict
            ``omega1``, ``omega2``, ``omega3``, ``sigma``, ``omega``, ``decay`` and ``model``.
        """
        return {
            "omega1": self.omega1,
            "omega2": self.omega2,
            "omega3": self.omega3,
            "sigma": self.sigma,
            "omega": self.omega.tolist(),
            "decay": self.decay.tolist(),
            "model": self.model,
        }


def _state_matrix(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> np.ndarray:
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Minv @ K
    A[n:, n:] = -Minv @ C
    return A


def _n_mode(
    system: System,
    s: float,
    sd: float,
    sdd: float,
    kdp: float,
    kdq: float,
    with_vectors: bool = False,
) -> Any:
    M, C, K = linear_matrices(system, s, sd, sdd, kdp, kdq)
    A = _state_matrix(M, C, K)
    if with_vectors:
        lam, w, v = scipy.linalg.eig(A, left=True, right=True)
    else:
        lam, v = np.linalg.eig(A)
        w = None
    nx = M.shape[0]
    keep = np.flatnonzero(lam.imag > 1e-12 * max(1.0, float(np.max(np.abs(lam)))))
    lam_k = lam[keep]
    x = v[:nx, keep]
    dm = np.diag(M)
    energy = (np.abs(x) ** 2) * dm[:, None]
    share = energy / energy.sum(axis=0)
    return lam_k, share, (w[:, keep] if w is not None else None), v[:, keep], M


def _pick(lam: np.ndarray, share: np.ndarray) -> tuple[int, int, int]:
    """Return the indices of the p mode and of the (q, beam-1) pair among the kept roots."""
    i1 = int(np.argmax(share[0]))
    pair_content = share[1] + share[2]
    pair_content[i1] = -1.0
    order = np.argsort(pair_content)[::-1]
    a, b = int(order[0]), int(order[1])
    if lam[a].imag < lam[b].imag:
        a, b = b, a
    return i1, a, b


def frequencies(
    system: System,
    s: float,
    sdot: float = 0.0,
    sddot: float = 0.0,
    model: str = "n_mode",
    kdp: float = 0.0,
    kdq: float = 0.0,
) -> Frequencies:
    """Linear frequencies at cart position ``s`` with speed ``sdot`` and acceleration ``sddot``.

    Parameters
    ----------
    system : System
        ``omega_p``, ``omega_q`` are the (effective) spring frequencies; ``n_modes`` and
        ``formulation`` select the model (``model="one_mode"`` uses the first mode only).
    s, sdot, sddot : float
        Frozen cart state (eq. 3.1).
    model : {"n_mode", "one_mode"}
        ``"one_mode"``: roots of the quartic (3.6); ``"n_mode"``: all ``n + 2`` frequencies of
        the quadratic eigenvalue problem.
    kdp, kdq : float
        Velocity gains (the tuning uses the undamped system, kdp = kdq = 0).

    Returns
    -------
    Frequencies
        For ``"one_mode"`` the three frequencies ``Omega_1 = sqrt(w_p^2 - kdp^2 / 4)``,
        ``Omega_2``, ``Omega_3`` (NaN for the pair if the quartic has no root with positive
        real part); for ``"n_mode"`` all ``n + 2``.

    Raises
    ------
    ValueError
        If the cart state is out of range (s in [0, 1], sdot in [-10, 10], sddot in
        [-100, 100]), ``model`` is unknown, ``kdq != 0`` with ``"one_mode"``, or the n-mode
        problem has fewer than three oscillatory roots.
    """
    s, sd, sdd = _check_state(s, sdot, sddot)
    if model == "one_mode":
        if kdq != 0.0:
            raise ValueError("kdq must be 0 for model='one_mode' (the quartic is undamped)")
        # the same root finder as the tuning (one path for the quartic's roots)
        W2, W3, _ = pair_and_slope(
            quartic_coefficients(system, s, sd, sdd)[None, :], np.array([system.omega_q])
        )
        w2, w3 = (float(W2[0].real), float(W3[0].real)) if W3[0].real > 0 else (np.nan, np.nan)
        wp = float(np.sqrt(system.omega_p**2 - kdp**2 / 4 + 0j).real)
        # decay rates: Im(Omega) for e^{i Omega t}; the p mode decays at kdp / 2
        by_freq = {wp: kdp / 2, w2: float(W2[0].imag), w3: float(W3[0].imag)}
        omega = np.sort(np.array([wp, w2, w3]))
        dec = np.array([by_freq[w] for w in omega])
        return Frequencies(
            omega=omega, decay=dec, omega1=float(wp), omega2=w2, omega3=w3, model=model
        )
    if model != "n_mode":
        raise ValueError(f"model = {model!r} is not one of {', '.join(MODELS)}")
    lam, share, _, _, _ = _n_mode(system, s, sd, sdd, kdp, kdq)
    if lam.size < 3:
        raise ValueError(f"no oscillatory modes at s = {s:g}, sdot = {sd:g} (unstable)")
    i1, a, b = _pick(lam, share)
    order = np.argsort(lam.imag)
    return Frequencies(
        omega=lam.imag[order],
        decay=-lam.real[order],
        omega1=float(lam[i1].imag),
        omega2=float(lam[a].imag),
        omega3=float(lam[b].imag),
        model=model,
    )


def sigma_and_slope(
    system: System, s: float, sd: float, sdd: float, model: str
) -> tuple[float, float, float, float]:
    """``(sigma, d sigma / d omega_q, Omega_2, Omega_3)``, the slope by eigenvalue perturbation.

    Exact to rounding (no finite differences), so the minimum of sigma can be located by a
    root finder on the slope to ~1e-14 in omega_q.
    """
    wq = system.omega_q
    if model == "one_mode":
        coeffs = quartic_coefficients(system, s, sd, sdd)[None, :]
        W2, W3, g = pair_and_slope(coeffs, np.array([wq]))
        if not (W3[0].real > 0):
            return np.nan, np.nan, np.nan, np.nan
        return (float(W2[0].real - W3[0].real), float(g[0]), float(W2[0].real), float(W3[0].real))
    lam, share, w, v, M = _n_mode(system, s, sd, sdd, 0.0, 0.0, with_vectors=True)
    _, a, b = _pick(lam, share)
    nx = M.shape[0]
    # dA/dwq: only the (q, q) entry of -M^-1 K changes: d K_qq = 2 m wq
    dK = np.zeros((nx, nx))
    dK[1, 1] = 2.0 * system.m * wq
    dA = np.zeros((2 * nx, 2 * nx))
    dA[nx:, :nx] = -np.linalg.solve(M, dK)

    def dlam(j: int) -> complex:
        return complex(np.conj(w[:, j]) @ dA @ v[:, j] / (np.conj(w[:, j]) @ v[:, j]))

    # Omega = -i lambda, so Re(dOmega) = Im(dlambda)
    return (
        float(lam[a].imag - lam[b].imag),
        float((dlam(a) - dlam(b)).imag),
        float(lam[a].imag),
        float(lam[b].imag),
    )
