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

:func:`state_space` writes the same linearisation, with constant gains (sec. 3.3), as
``x' = A x + B u``, ``y = C x`` with three inputs (:data:`INPUTS`: a force at the tip, the
actuator force between cart and mass, the clamp's acceleration) and four displacement outputs
(:data:`OUTPUTS`); :func:`frequency_response` evaluates one channel on a frequency grid and
:meth:`FrequencyResponse.peak` finds its maximum (the H-infinity norm on the band). The
conventions are in ``docs/design.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.linalg

from ..core import provenance
from ..core.memo import memoize
from .basis import basis_for, make_basis
from .params import GAIN_LIMIT, System, check_real

if TYPE_CHECKING:  # pragma: no cover
    import xarray as xr
    from matplotlib.figure import Figure

__all__ = [
    "INPUTS",
    "MODELS",
    "OUTPUTS",
    "Frequencies",
    "FrequencyResponse",
    "StateSpace",
    "check_linear_model",
    "frame_terms",
    "frequencies",
    "frequency_response",
    "linear_matrices",
    "quartic_coefficients",
    "state_space",
]

MODELS = ("one_mode", "n_mode")


def _check_state(s: Any, sdot: Any, sddot: Any) -> tuple[float, float, float]:
    return (
        check_real("s", s, lo=0.0, hi=1.0),
        check_real("sdot", sdot, lo=-10.0, hi=10.0),
        check_real("sddot", sddot, lo=-100.0, hi=100.0),
    )


def check_linear_model(system: System) -> None:
    """Refuse systems the linearisation (eq. 3.1) does not describe.

    It is the spring-mass about the undeflected beam: a rigid mass or a moving force has no
    q mode to tune, and with gravity the beam sags, so the linearisation would have to be about
    the static deflection (not implemented).

    Parameters
    ----------
    system : System
        The system to check.

    Raises
    ------
    ValueError
        If ``system.load`` is not ``"spring_mass"`` or ``system.gravity`` is not 0.
    """
    if system.load != "spring_mass":
        raise ValueError(
            f"load = {system.load!r}: the linear analysis and the tuning are of the spring-mass "
            "(load = 'spring_mass') only"
        )
    if system.gravity != 0.0:
        raise ValueError(
            f"gravity = {system.gravity:g}: the linear analysis and the tuning are about the "
            "undeflected beam, without gravity (linearising about the static sag is not "
            "implemented)"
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
    check_linear_model(system)
    s, sd, sdd = _check_state(s, sdot, sddot)
    b = basis_for(system)
    n = b.n
    f0, f1, f2 = b.eval(s, 0), b.eval(s, 1), b.eval(s, 2)
    m = system.m
    lagr = 0.0 if system.formulation == "thesis" else 1.0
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
    if system.formulation == "large_amplitude":
        dC, dK = frame_terms(system, s, sd, sdd)
        C += dC
        K += dK
    return M, C, K


def frame_terms(
    system: System, s: float, sdot: float = 0.0, sddot: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Linear-order terms of exact kinematics beyond the Lagrangian formulation: ``(dC, dK)``.

    Expanding the large-amplitude kinetic energy (``docs/model.md``, "Exact kinematics") to
    quadratic order about ``p = q = 0``, ``alpha = 0`` leaves, beyond (2.11),

        dL = m s' a q' + m s'' a q + m s'^2 a^2 / 2 + m s'' alpha^T A(s) alpha / 2

    up to a total time derivative (``a = phi'(s).alpha``, ``A_ij(s) = int_0^s phi_i' phi_j'``):
    the frame turning with the slope (the first two: the issue's ``m s' th q'`` and ``m s'' th
    q``) and the cart riding the shortened beam along its tangent (the last two). Their Lagrange
    terms, in the form ``dC x' + dK x`` on the left-hand side of (3.1):

        dC_qa = m s' phi'^T,   dC_aq = -m s' phi',
        dK_qa = m s'^2 phi''^T,   dK_aq = -m s'' phi',
        dK_aa = -m s'^2 phi' phi'^T - m s'' A(s).

    As for the other formulations, the linearisation is about ``p = p_e`` (the shift of p's
    equilibrium by the constant ``s''`` forcing is left out: with it, ``dK_aq`` is cancelled by
    the p acceleration through the tilted frame, see ``tests/test_large_amplitude.py``).

    They vanish with the cart at rest (the linearisations then coincide exactly; with
    ``p_e != 0`` or ``q_e != 0`` they do not, see ``docs/model.md``).

    Parameters
    ----------
    system : System
        The plant (``n_modes``, ``m``; clamped-free).
    s, sdot, sddot : float
        Frozen cart state.

    Returns
    -------
    dC, dK : numpy.ndarray
        ``(n + 2, n + 2)``, coordinates ``(p, q, alpha)``.
    """
    s, sd, sdd = _check_state(s, sdot, sddot)
    b = basis_for(system)
    n = b.n
    f1, f2 = b.eval(s, 1), b.eval(s, 2)
    m = system.m
    dC = np.zeros((n + 2, n + 2))
    dK = np.zeros_like(dC)
    dC[1, 2:] = m * sd * f1
    dC[2:, 1] = -m * sd * f1
    dK[1, 2:] = m * sd**2 * f2
    dK[2:, 1] = -m * sdd * f1
    if sdd != 0.0 or sd != 0.0:
        g, w = np.polynomial.legendre.leggauss(128)
        xg = 0.5 * s * (g + 1.0)
        d1 = b.eval(xg, 1) if s > 0.0 else np.zeros((g.size, n))
        A = (d1 * (0.5 * s * w)[:, None]).T @ d1
        dK[2:, 2:] = -m * sd**2 * np.outer(f1, f1) - m * sdd * A
    return dC, dK


def quartic_terms(
    system: System, s: np.ndarray, sd: np.ndarray, sdd: np.ndarray
) -> tuple[np.ndarray, ...]:
    """``c1, c2, c3, c4, c5, w1^2, c6, c7`` of the one-mode model (3.3), for arrays of cart states.

    ``c6``, ``c7`` are the stiffness couplings of :func:`frame_terms` (``formulation =
    "large_amplitude"``; zero otherwise): ``c6 = s'^2 phi_1''`` in the q row, ``c7 = -m s''
    phi_1' / (1 + m phi_1^2)`` in the beam row; that formulation also has ``c2 = 2 s' phi_1'``,
    ``c5 = 0`` and ``w1^2`` with ``m s'' (phi_1 phi_1' - A_11(s))`` for ``m s'' phi_1 phi_1'
    + m s'^2 phi_1'^2``.
    """
    check_linear_model(system)
    b = basis_for(system, 1)
    f0, f1, f2 = (b.eval(s, d)[..., 0] for d in range(3))
    m = system.m
    if system.formulation == "large_amplitude":
        den = 1.0 + m * f0**2
        g, w = np.polynomial.legendre.leggauss(48)
        sa = np.asarray(s, dtype=float)
        xg = 0.5 * sa[..., None] * (g + 1.0)
        a11 = np.sum(b.eval(xg.ravel(), 1)[:, 0].reshape(xg.shape) ** 2 * w, axis=-1) * 0.5 * sa
        w1 = (
            m * sdd * (f0 * f1 - a11) + m * sd**2 * f0 * f2 + system.stiffness_scale * b.k[0] ** 4
        ) / den
        zero = np.zeros_like(den)
        return (
            f0, 2.0 * sd * f1, m * f0 / den, 2.0 * m * sd * f0 * f1 / den, zero, w1,
            sd**2 * f2 + zero, -m * sdd * f1 / den,
        )  # fmt: skip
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
    zero = np.zeros_like(den)
    return c1, c2, c3, c4, c5, w1, zero, zero


def quartic_from_terms(terms: tuple[np.ndarray, ...], wq: np.ndarray) -> np.ndarray:
    """Quartic coefficients ``(..., 5)`` (highest power first) for spring frequencies ``wq``.

    ``det [[wq^2 - W^2, c6 + i c2 W - c1 W^2], [c7 + i c5 W - c3 W^2, w1^2 + i c4 W - W^2]]``;
    with ``c6 = c7 = 0`` (the small-slope formulations) the quartic (3.6).
    """
    c1, c2, c3, c4, c5, w1, c6, c7 = terms
    wq2 = np.asarray(wq, dtype=float) ** 2
    return np.stack(
        [
            (1.0 - c1 * c3) + 0j,
            1j * (c1 * c5 + c2 * c3 - c4),
            (c2 * c5 - w1 - wq2) + (c6 * c3 + c7 * c1) + 0j,
            1j * (c4 * wq2 - (c6 * c5 + c7 * c2)),
            (w1 * wq2 - c6 * c7) + 0j,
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


# --------------------------------------------------------------------------------------------
# State space and frequency response at a frozen cart state (issue #11, item 3)
# --------------------------------------------------------------------------------------------

#: Inputs of :func:`state_space`, in the column order of ``B`` (definitions in
#: :func:`state_space` and ``docs/design.md``).
INPUTS = ("tip_force", "cart_force", "base")
#: Outputs of :func:`state_space`, in the row order of ``C``.
OUTPUTS = ("tip", "under_cart", "p", "q")

_QUAD_NODES = 96  # Gauss-Legendre nodes for int_0^1 phi_i dx (exact to rounding for n <= 16)

_INPUT_LONG = {
    "tip_force": "transverse point force on the beam at x = 1",
    "cart_force": "actuator force on the mass along q (reaction on the cart at x = s)",
    "base": "transverse acceleration of the clamp",
}
_INPUT_UNIT = {"tip_force": "E I / l^2", "cart_force": "E I / l^2", "base": "l / tau^2"}
_OUTPUT_LONG = {
    "tip": "tip deflection v(1) relative to the clamp",
    "under_cart": "beam deflection under the cart v(s) relative to the clamp",
    "p": "mass displacement p along the beam, from its equilibrium",
    "q": "mass displacement q across the beam, relative to the cart",
}


def _check_name(name: str, value: Any, allowed: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{name} = {value!r} is not one of {', '.join(allowed)}")
    return value


def _check_gains(kp: Any, kq: Any, kdp: Any, kdq: Any) -> tuple[float, float, float, float]:
    lim = GAIN_LIMIT
    return (
        check_real("kp", kp, lo=-lim, hi=lim),
        check_real("kq", kq, lo=-lim, hi=lim),
        check_real("kdp", kdp, lo=-lim, hi=lim),
        check_real("kdq", kdq, lo=-lim, hi=lim),
    )


@dataclass(frozen=True, eq=False)
class StateSpace:
    """The linearised, damped system at a frozen cart state: ``x' = A x + B u``, ``y = C x + D u``.

    Built by :func:`state_space`; nondimensional (eq. 2.1). The state is
    ``x = (p, q, alpha_1..alpha_n, p', q', alpha_1'..alpha_n')`` (the layout of the simulator's
    state, perturbations about the equilibrium), the inputs are :data:`INPUTS`, the outputs
    :data:`OUTPUTS`. The second-order form it comes from, ``M x'' + C_v x' + K x = G u``,
    ``y = Y x``, is kept as well (:attr:`mck`, :attr:`forcing`, :attr:`observation`).

    Attributes
    ----------
    A, B, C, D : numpy.ndarray
        ``(2 n_x, 2 n_x)``, ``(2 n_x, 3)``, ``(4, 2 n_x)``, ``(4, 3)`` with ``n_x = n + 2``;
        ``D = 0`` (displacement outputs).
    states, inputs, outputs : tuple of str
        Names of the rows/columns.
    mck : tuple of numpy.ndarray
        ``(M, C_v, K)`` of eq. (3.1) with the gains (:func:`linear_matrices`, ``K_pp`` and
        ``K_qq`` lowered by ``m K_p`` and ``m K_q``).
    forcing : numpy.ndarray
        ``G``, ``(n_x, 3)``: generalised forces per unit input.
    observation : numpy.ndarray
        ``Y``, ``(4, n_x)``: outputs per unit displacement coordinate.
    system : System
    s, sdot, sddot : float
        The frozen cart state.
    kp, kq, kdp, kdq : float
        The constant gains.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    mck: tuple[np.ndarray, np.ndarray, np.ndarray]
    forcing: np.ndarray
    observation: np.ndarray
    system: System
    s: float
    sdot: float
    sddot: float
    kp: float
    kq: float
    kdp: float
    kdq: float

    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A`` (``e^{lambda t}``), sorted by imaginary, then real part.

        Returns
        -------
        numpy.ndarray
            Complex, ``(2 n_x,)``; ``Im(lambda)`` is a damped frequency, ``-Re(lambda)`` a decay
            rate (units of 1/tau).
        """
        lam = np.linalg.eigvals(self.A)
        return lam[np.lexsort((lam.real, lam.imag))]

    def damping(self) -> tuple[np.ndarray, np.ndarray]:
        """Natural frequencies and damping ratios of the poles, in the order of :meth:`poles`.

        Returns
        -------
        wn : numpy.ndarray
            ``|lambda|`` (units of 1/tau).
        zeta : numpy.ndarray
            ``-Re(lambda) / |lambda|`` (1 for a decaying real pole, negative for a growing one,
            NaN for ``lambda = 0``), the definition of python-control's ``damp``.
        """
        lam = self.poles()
        wn = np.abs(lam)
        with np.errstate(invalid="ignore", divide="ignore"):
            zeta = np.where(wn > 0, -lam.real / np.where(wn > 0, wn, 1.0), np.nan)
        return wn, zeta

    @property
    def stable(self) -> bool:
        """Whether every pole has a negative real part (a steady harmonic response exists)."""
        return bool(np.all(self.poles().real < 0))

    def _io(self, input: str, output: str) -> tuple[np.ndarray, np.ndarray]:
        j = INPUTS.index(_check_name("input", input, INPUTS))
        i = OUTPUTS.index(_check_name("output", output, OUTPUTS))
        return self.forcing[:, j], self.observation[i]

    def _solve(
        self, omega: np.ndarray, g: np.ndarray, y: np.ndarray, derivative: bool
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """``H = y.Z^-1 g`` with ``Z = K - w^2 M + i w C_v`` and, if asked, ``dH/dw``."""
        M, Cv, K = self.mck
        w = omega[:, None, None]
        Z = K[None] - w**2 * M[None] + 1j * w * Cv[None]
        rhs = np.broadcast_to(g.astype(complex), (omega.size, g.size))[..., None]
        X = _solve_stack(Z, rhs)
        H = (X[..., 0] @ y).astype(complex)
        if not derivative:
            return H, None
        dZ = -2.0 * w * M[None] + 1j * Cv[None]
        with np.errstate(invalid="ignore"):
            dX = -_solve_stack(Z, dZ @ np.where(np.isfinite(X), X, 0.0))
        return H, dX[..., 0] @ y

    def response(self, omega: Any, input: str = "tip_force", output: str = "tip") -> np.ndarray:
        """Complex frequency response ``H(i omega) = C (i omega - A)^-1 B + D`` of one channel.

        Computed from the second-order form, ``H = Y (K - omega^2 M + i omega C_v)^-1 G``.

        Parameters
        ----------
        omega : array_like
            Angular frequencies (units of 1/tau), finite and >= 0.
        input : str
            One of :data:`INPUTS`.
        output : str
            One of :data:`OUTPUTS`.

        Returns
        -------
        numpy.ndarray
            Complex, the shape of ``omega``: displacement (units of l) per unit input (a force
            in E I / l^2, or for ``"base"`` an acceleration in l / tau^2).

        Raises
        ------
        ValueError
            If ``omega`` is not finite and >= 0, or a name is unknown.
        """
        w = _check_omega(omega, increasing=False)
        g, y = self._io(input, output)
        H, _ = self._solve(w.ravel(), g, y, derivative=False)
        return H.reshape(w.shape)

    def to_control(self, name: str | None = None) -> Any:
        """Return the python-control ``StateSpace`` (optional dependency, imported here).

        Parameters
        ----------
        name : str, optional
            System name for python-control.

        Returns
        -------
        control.StateSpace
            Same ``A, B, C, D`` with the state, input and output names.

        Raises
        ------
        ImportError
            If python-control is not installed (``pip install 'beamcart[design]'``).
        """
        try:
            import control
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError(
                "StateSpace.to_control needs python-control: pip install 'control>=0.10' "
                "(or the extra: pip install 'beamcart[design]')"
            ) from exc
        return control.ss(
            self.A,
            self.B,
            self.C,
            self.D,
            states=list(self.states),
            inputs=list(self.inputs),
            outputs=list(self.outputs),
            name=name,
        )

    def to_xarray(self) -> xr.Dataset:
        """Convert the four matrices to an :class:`xarray.Dataset` (dimensions named by channel).

        Returns
        -------
        xarray.Dataset
            Variables ``A (state, state_in)``, ``B (state, input)``, ``C (output, state)``,
            ``D (output, input)`` and ``poles_real``, ``poles_imag`` (dimension ``pole``);
            attributes: the cart state, the gains, the system fields, ``beamcart_version``,
            ``Conventions``.
        """
        import xarray as xr

        one = {"units": "1"}
        lam = self.poles()
        data = {
            "A": (("state", "state_in"), self.A, {**one, "long_name": "state matrix"}),
            "B": (("state", "input"), self.B, {**one, "long_name": "input matrix"}),
            "C": (("output", "state"), self.C, {**one, "long_name": "output matrix"}),
            "D": (("output", "input"), self.D, {**one, "long_name": "feedthrough matrix"}),
            "poles_real": (("pole",), lam.real, {"units": "1", "long_name": "Re(lambda)"}),
            "poles_imag": (("pole",), lam.imag, {"units": "1", "long_name": "Im(lambda)"}),
        }
        coords = {
            "state": ("state", list(self.states)),
            "state_in": ("state_in", list(self.states)),
            "input": ("input", list(self.inputs)),
            "output": ("output", list(self.outputs)),
        }
        title = "beamcart linearised model: state-space matrices at one cart state"
        return xr.Dataset(data, coords=coords, attrs=self._attrs(title))

    def _attrs(self, title: str) -> dict[str, Any]:
        sysd = {f"system_{k}": v for k, v in self.system.to_dict().items()}
        state = {k: getattr(self, k) for k in ("s", "sdot", "sddot", "kp", "kq", "kdp", "kdq")}
        return {
            **state,
            **sysd,
            "nondimensional": "lengths in l, time in tau, forces in E I / l^2 (eq. 2.1)",
            **provenance.netcdf_attrs(title=title),
        }


@memoize("linear.mode_integrals", 64)
def _mode_integrals(boundary: str, n: int) -> np.ndarray:
    """``int_0^1 phi_i dx`` of the first ``n`` modes of a support (Gauss-Legendre, cached)."""
    xg, wg = np.polynomial.legendre.leggauss(_QUAD_NODES)
    out = (0.5 * wg) @ make_basis(boundary, n).values(0.5 * (xg + 1.0))
    out.setflags(write=False)
    return out


def state_space(
    system: System,
    s: float,
    sdot: float = 0.0,
    sddot: float = 0.0,
    *,
    kp: float = 0.0,
    kq: float = 0.0,
    kdp: float = 0.0,
    kdq: float = 0.0,
) -> StateSpace:
    """Linearised, damped system at the frozen cart state ``(s, s', s'')`` in state-space form.

    The second-order system of eq. (3.1) (:func:`linear_matrices`) with the constant feedback of
    sec. 3.3 (effective stiffnesses ``omega_p^2 - K_p``, ``omega_q^2 - K_q``; damping ``m K_dp``,
    ``m K_dq``), driven by three inputs and observed by four outputs. Everything nondimensional
    (eq. 2.1): lengths in ``l``, time in ``tau``, forces in ``E I / l^2``, accelerations in
    ``l / tau^2``. The beam itself is undamped.

    Inputs (columns of ``B``; generalised forces ``G`` per unit input on ``(p, q, alpha)``):

    * ``"tip_force"``: a transverse point force ``F`` on the beam at ``x = 1``;
      ``G = (0, 0, phi(1))``.
    * ``"cart_force"``: an actuator between the cart and the mass along q: ``+u`` on the mass
      (positive q), ``-u`` on the cart, which carries it to the beam at ``x = s``. Its virtual
      work ``u (dq + dv(s)) - u dv(s) = u dq`` gives ``G = (0, 1, 0)``: the beam feels it only
      through the mass's dynamics (no static deflection). The feedback of the simulator,
      ``m (K_q q - K_dq q')``, is this input.
    * ``"base"``: transverse acceleration ``a`` of the clamp; coordinates stay relative to the
      clamp, so every mass feels the inertial load ``-a`` per unit mass:
      ``G = (0, -m, -(int_0^1 phi dx + m phi(s)))``. (The p direction gets ``-m a th``, second
      order, dropped.)

    Outputs (rows of ``C``): ``"tip"`` = ``v(1) = phi(1).alpha``, ``"under_cart"`` =
    ``v(s) = phi(s).alpha`` (both relative to the clamp), ``"p"``, ``"q"`` (relative to the cart,
    from the equilibrium). The frequency response of these is a receptance (displacement per
    unit force, units ``l^3 / (E I)``).

    The modes are those of ``system.boundary`` (:func:`beamcart.basis.basis_for`). "Tip" means
    ``x = 1`` for every support: on a beam supported at ``x = 1`` (pinned or clamped)
    ``phi(1) = 0``, so ``"tip_force"`` and ``"tip"`` vanish identically there; ``"base"`` is
    then the common transverse acceleration of both supports.

    Parameters
    ----------
    system : System
        The plant (``n_modes``, ``formulation``, ``m``, ``omega_p``, ``omega_q``,
        ``stiffness_scale``).
    s, sdot, sddot : float
        Frozen cart state: s in [0, 1], sdot in [-10, 10], sddot in [-100, 100].
    kp, kq, kdp, kdq : float
        Constant position and velocity gains (sec. 3.3), each in [-1e6, 1e6]. Negative
        effective stiffness or damping is allowed here (the result is then unstable,
        :attr:`StateSpace.stable`).

    Returns
    -------
    StateSpace

    Raises
    ------
    ValueError
        If the cart state or a gain is out of range.
    """
    s, sd, sdd = _check_state(s, sdot, sddot)
    kp, kq, kdp, kdq = _check_gains(kp, kq, kdp, kdq)
    M, Cv, K = linear_matrices(system, s, sd, sdd, kdp, kdq)
    m = system.m
    K = K.copy()
    K[0, 0] -= m * kp
    K[1, 1] -= m * kq
    b = basis_for(system)
    n = b.n
    nx = n + 2
    phi_s, phi_1 = b.values(s), b.values(1.0)
    int_phi = _mode_integrals(system.boundary, n)
    G = np.zeros((nx, len(INPUTS)))
    G[2:, 0] = phi_1
    G[1, 1] = 1.0
    G[1, 2] = -m
    G[2:, 2] = -(int_phi + m * phi_s)
    Y = np.zeros((len(OUTPUTS), nx))
    Y[0, 2:] = phi_1
    Y[1, 2:] = phi_s
    Y[2, 0] = 1.0
    Y[3, 1] = 1.0
    A = np.zeros((2 * nx, 2 * nx))
    A[:nx, nx:] = np.eye(nx)
    A[nx:, :nx] = -np.linalg.solve(M, K)
    A[nx:, nx:] = -np.linalg.solve(M, Cv)
    B = np.zeros((2 * nx, len(INPUTS)))
    B[nx:] = np.linalg.solve(M, G)
    C = np.zeros((len(OUTPUTS), 2 * nx))
    C[:, :nx] = Y
    D = np.zeros((len(OUTPUTS), len(INPUTS)))
    coords = ("p", "q", *(f"alpha_{i + 1}" for i in range(n)))
    states = coords + tuple(f"{c}_dot" for c in coords)
    arrays = (A, B, C, D, M, Cv, K, G, Y)
    for a in arrays:
        a.setflags(write=False)
    return StateSpace(
        A=A,
        B=B,
        C=C,
        D=D,
        states=states,
        inputs=INPUTS,
        outputs=OUTPUTS,
        mck=(M, Cv, K),
        forcing=G,
        observation=Y,
        system=system,
        s=s,
        sdot=sd,
        sddot=sdd,
        kp=kp,
        kq=kq,
        kdp=kdp,
        kdq=kdq,
    )


def _solve_stack(Z: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve the stacked systems ``Z[k] X[k] = rhs[k]``.

    A singular ``Z[k]`` (a frequency exactly on an undamped pole) gets the least-squares
    solution if ``rhs[k]`` is in its range (the pole is not excited: the minimum-norm solution,
    which is the limit for a symmetric system at rest) and ``inf`` otherwise (a resonance
    without damping).
    """
    try:
        return np.linalg.solve(Z, rhs)
    except np.linalg.LinAlgError:
        pass
    X = np.empty_like(rhs)
    for k in range(Z.shape[0]):
        try:
            X[k] = np.linalg.solve(Z[k], rhs[k])
        except np.linalg.LinAlgError:
            x, *_ = np.linalg.lstsq(Z[k], rhs[k], rcond=None)
            scale = np.linalg.norm(rhs[k]) + np.linalg.norm(Z[k]) * np.linalg.norm(x)
            ok = np.linalg.norm(Z[k] @ x - rhs[k]) <= 1e-10 * scale
            X[k] = x if ok else np.inf
    return X


def _check_omega(omega: Any, increasing: bool) -> np.ndarray:
    try:
        w = np.array(omega, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"omega = {omega!r} must be real numbers >= 0") from None
    if w.size == 0:
        raise ValueError("omega is empty; give at least one frequency >= 0")
    bad = ~np.isfinite(w) | (w < 0)
    if np.any(bad):
        raise ValueError(
            f"omega = {w[bad].ravel()[0]!r} must be finite and >= 0 (all frequencies in [0, inf))"
        )
    if increasing:
        if w.ndim != 1:
            raise ValueError(f"omega must be one-dimensional; got shape {w.shape}")
        if w.size > 1 and not np.all(np.diff(w) > 0):
            i = int(np.flatnonzero(np.diff(w) <= 0)[0])
            raise ValueError(
                f"omega must be strictly increasing; omega[{i}] = {w[i]!r} >= "
                f"omega[{i + 1}] = {w[i + 1]!r}"
            )
    return w


@dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """Complex frequency response of one input-output channel on a grid (receptance).

    Built by :func:`frequency_response`.

    Attributes
    ----------
    omega : numpy.ndarray
        Angular frequencies, strictly increasing, >= 0 (units of 1/tau).
    response : numpy.ndarray
        Complex ``H(i omega)``: output displacement (units of l) per unit input.
    input, output : str
        The channel (:data:`INPUTS`, :data:`OUTPUTS`).
    state_space : StateSpace
        The system it was computed from (:meth:`peak` evaluates it between grid points).
    """

    omega: np.ndarray
    response: np.ndarray
    input: str
    output: str
    state_space: StateSpace

    @property
    def magnitude(self) -> np.ndarray:
        """``|H|``."""
        return np.abs(self.response)

    @property
    def phase(self) -> np.ndarray:
        """``arg H`` in radians, in (-pi, pi]."""
        return np.angle(self.response)

    def _slope(self, omega: np.ndarray) -> np.ndarray:
        """``d|H|^2 / d omega`` (exact: ``2 Re(conj(H) dH/d omega)``)."""
        g, y = self.state_space._io(self.input, self.output)
        H, dH = self.state_space._solve(omega, g, y, derivative=True)
        assert dH is not None
        return 2.0 * (np.conj(H) * dH).real

    def _abs(self, omega: float) -> float:
        g, y = self.state_space._io(self.input, self.output)
        H, _ = self.state_space._solve(np.array([omega]), g, y, derivative=False)
        return float(abs(H[0]))

    def peaks(self) -> list[tuple[float, float]]:
        """Local maxima of ``|H|`` strictly inside ``[omega[0], omega[-1]]``, refined.

        The slope ``d|H|^2/d omega`` is evaluated exactly (from ``dZ/d omega``) on the grid
        merged with points at and around every lightly damped pole (``Im lambda``,
        ``Im lambda +- |Re lambda|``, ``sqrt(|lambda|^2 - 2 Re(lambda)^2)``), so a resonance
        narrower than the grid spacing is not missed; each sign change from + to - is refined
        by Brent's method on the slope to a relative ``~1e-15`` in omega. The peak value is then
        exact to rounding (it is stationary there). An undamped pole (on the imaginary axis)
        that the channel sees has no finite peak: near it ``|H|`` is as large as the grid
        lets it be, and a grid frequency exactly on it gives ``inf``.

        Returns
        -------
        list of (float, float)
            ``(omega_peak, |H|_peak)``, ascending in omega.
        """
        from scipy.optimize import brentq

        lo, hi = float(self.omega[0]), float(self.omega[-1])
        if hi <= lo:
            return []
        seeds = [self.omega]
        for lam in self.state_space.poles():
            if lam.imag > 0 and abs(lam.real) > 1e-12 * abs(lam):
                re = abs(lam.real)
                sq = abs(lam) ** 2 - 2.0 * lam.real**2
                extra = [lam.imag - re, lam.imag - re / 2, lam.imag, lam.imag + re / 2]
                extra += [lam.imag + re] + ([math.sqrt(sq)] if sq > 0 else [])
                seeds.append(np.array(extra))
        grid = np.unique(np.concatenate(seeds))
        grid = grid[(grid >= lo) & (grid <= hi)]
        d = self._slope(grid)
        out = []
        for i in np.flatnonzero((d[:-1] > 0) & (d[1:] <= 0)):
            a, b = float(grid[i]), float(grid[i + 1])
            if d[i + 1] == 0.0:
                w = b
            else:

                def slope(x: float) -> float:
                    return float(self._slope(np.array([x]))[0])

                w = float(brentq(slope, a, b, xtol=1e-15 * b, rtol=4 * np.finfo(float).eps))
            out.append((w, self._abs(w)))
        return out

    def peak(self) -> tuple[float, float]:
        """Return the largest ``|H|`` on ``[omega[0], omega[-1]]`` (the H-infinity norm there).

        Interior maxima come from :meth:`peaks`; the two ends are candidates too (a response
        that falls from omega = 0, or still rises at the last frequency, peaks there).

        Returns
        -------
        (float, float)
            ``(omega_peak, |H|_peak)``.
        """
        cands = [*self.peaks()]
        for w in (float(self.omega[0]), float(self.omega[-1])):
            cands.append((w, self._abs(w)))
        return max(cands, key=lambda c: c[1])

    def to_xarray(self) -> xr.Dataset:
        """Convert to an :class:`xarray.Dataset` on the dimension ``omega``.

        Returns
        -------
        xarray.Dataset
            Variables ``real``, ``imag``, ``magnitude`` (units ``1``: nondimensional
            receptance, attribute ``scale`` gives its unit) and ``phase`` (rad); attributes:
            ``input``, ``output``, the cart state, the gains and the system.
        """
        import xarray as xr

        scale = f"l / ({_INPUT_UNIT[self.input]})"
        what = f"{self.output} per unit {self.input}"
        meta = {"units": "1", "scale": scale}
        data = {
            "real": (("omega",), self.response.real, {**meta, "long_name": f"Re H: {what}"}),
            "imag": (("omega",), self.response.imag, {**meta, "long_name": f"Im H: {what}"}),
            "magnitude": (("omega",), self.magnitude, {**meta, "long_name": f"|H|: {what}"}),
            "phase": (("omega",), self.phase, {"units": "rad", "long_name": f"arg H: {what}"}),
        }
        attrs = {
            "input": self.input,
            "input_long_name": _INPUT_LONG[self.input],
            "output": self.output,
            "output_long_name": _OUTPUT_LONG[self.output],
            **self.state_space._attrs("beamcart frequency response of the linearised model"),
        }
        coord = {"units": "1", "long_name": "angular frequency (units of 1/tau)"}
        return xr.Dataset(data, coords={"omega": ("omega", self.omega, coord)}, attrs=attrs)

    def plot(self, ax: Any = None, title: str | None = None) -> Figure:
        """Bode-style plot: ``|H|`` (log scale) and phase in degrees against omega.

        Parameters
        ----------
        ax : matplotlib Axes or sequence of two, optional
            One Axes: magnitude only; two: magnitude and phase; none: a new figure with both.
        title : str, optional
            Title above the magnitude.

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        if ax is None:
            fig, axes = plt.subplots(2, 1, sharex=True, figsize=(6.5, 5.0), constrained_layout=True)
            axes = list(np.atleast_1d(axes))
        else:
            axes = list(np.atleast_1d(ax))
            fig = axes[0].figure
        axes[0].semilogy(self.omega, self.magnitude, "k-", lw=1)
        axes[0].set_ylabel(f"|H| ({self.output} / {self.input})")
        axes[0].grid(alpha=0.3, which="both")
        if len(axes) > 1:
            axes[1].plot(self.omega, np.degrees(self.phase), "k-", lw=1)
            axes[1].set_ylabel("phase [deg]")
            axes[1].grid(alpha=0.3)
        axes[-1].set_xlabel(r"$\omega$ (units of $1/\tau$)")
        if title:
            axes[0].set_title(title)
        return fig


def frequency_response(
    system: System,
    omega: Any,
    *,
    s: float,
    sdot: float = 0.0,
    sddot: float = 0.0,
    kp: float = 0.0,
    kq: float = 0.0,
    kdp: float = 0.0,
    kdq: float = 0.0,
    input: str = "tip_force",
    output: str = "tip",
) -> FrequencyResponse:
    """Complex frequency response (receptance) of the frozen, linearised system on ``omega``.

    ``H(i omega) = Y (K - omega^2 M + i omega C_v)^-1 G`` for one column of
    :func:`state_space`'s inputs and one row of its outputs. For an unstable frozen system
    (:attr:`StateSpace.stable` false) this is the transfer function on the imaginary axis, not
    a steady-state amplitude.

    Parameters
    ----------
    system : System
        The plant.
    omega : array_like
        Angular frequencies (units of 1/tau), one-dimensional, strictly increasing, finite,
        >= 0.
    s, sdot, sddot : float
        Frozen cart state (ranges as in :func:`state_space`).
    kp, kq, kdp, kdq : float
        Constant gains (sec. 3.3).
    input : str
        One of :data:`INPUTS` (default ``"tip_force"``).
    output : str
        One of :data:`OUTPUTS` (default ``"tip"``).

    Returns
    -------
    FrequencyResponse

    Raises
    ------
    ValueError
        If ``omega`` is empty, not finite, negative or not strictly increasing, a name is
        unknown, or the state or a gain is out of range.
    """
    _check_name("input", input, INPUTS)
    _check_name("output", output, OUTPUTS)
    w = _check_omega(omega, increasing=True)
    ss = state_space(system, s, sdot, sddot, kp=kp, kq=kq, kdp=kdp, kdq=kdq)
    H = ss.response(w, input, output)
    w.setflags(write=False)
    H.setflags(write=False)
    return FrequencyResponse(omega=w, response=H, input=input, output=output, state_space=ss)
