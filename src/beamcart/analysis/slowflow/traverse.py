"""Integration of the slow flow along a traverse (:func:`solve`) and the design's fast stage.

:func:`solve` checks the inputs, takes the memoised modes and coefficients of the path
(:mod:`.coefficients`), keeps the terms of the table inside the resonance band, chooses the step
and runs the compiled kernel (:mod:`.kernel`) into a :class:`SlowFlowResult`.
:func:`fast_objective` is the gain design's first stage: ``beam_energy`` from one :func:`solve`
per set of gains (:func:`beamcart.analysis.design.minimize`).

(The module is not named ``solve``: the package exports the function :func:`solve`, which would
hide a submodule of that name.)
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
import warnings
from collections.abc import Callable, Mapping
from typing import Any, ParamSpec, TypeVar

import numpy as np

from ...control.controllers import ConstantGains
from ...core.executors import deferred_interrupt
from ...model.motion import Motion
from ...model.params import Initial, System, check_real
from ...solvers.options import Y_LIMIT
from .coefficients import (
    ModalCoefficients,
    cantilever_basis,
    coefficients_on,
    gammas,
    gammas_on,
    path_memo,
    quadratic_gammas,
)
from .kernel import kernel_rows, sf_run
from .result import SlowFlowResult
from .table import N_RES, compiled_table, table_row, taper

__all__ = [
    "INTEGRATORS",
    "MAX_COEF_POINTS",
    "MAX_SAMPLES",
    "MAX_STEPS",
    "fast_objective",
    "solve",
]

#: Integrators of :func:`solve` (the default first).
INTEGRATORS = ("lawson", "rk4")


#: Most steps :func:`solve` takes (its nodes cost ~100 bytes and ~1 us each): more is refused
#: up front with the reason.
MAX_STEPS = 1_000_000
#: Most samples of the rebuilt signals (``t_end / sample_dt``).
MAX_SAMPLES = 2_000_000
#: Most points of the coefficient grid (``t_end / coef_dt``; ~15 us each).
MAX_COEF_POINTS = 50_000


def _check_initial(initial: Initial) -> None:
    """Refuse initial values the slow flow cannot start from (it would ignore them)."""
    if initial.at != 1.0:
        raise ValueError(
            f"initial.at = {initial.at!r}: the slow flow starts from the tip value (at = 1) only"
        )
    if initial.static:
        raise ValueError(
            "initial.static = true: the slow flow is derived without gravity, so there is no "
            "static sag to start from; use the full model (beamcart.simulate)"
        )


def _from_state(u: Any, ud: Any, lam: Any) -> Any:
    """Solve ``u = A + conj(A)``, ``u' = lam A + conj(lam A)`` for ``A``.

    ``lam = i Omega + kappa``; ``kappa = 0`` gives ``A = (u - i u'/Omega) / 2``.
    """
    lb = np.conj(lam)
    return (lb * u - ud) / (lb - lam)


def _mass_at_start(co: ModalCoefficients, system: System) -> np.ndarray:
    """Return the mass matrix ``M_0`` at rest at the cart position ``s(t_0)`` (eq. 3.1)."""
    n = system.n_modes
    m = system.m
    phi0 = cantilever_basis(n).eval(float(co.s[0]), 0)
    M0 = np.zeros((n + 2, n + 2))
    M0[0, 0] = M0[1, 1] = m
    M0[1, 2:] = M0[2:, 1] = m * phi0
    M0[2:, 2:] = np.eye(n) + m * np.outer(phi0, phi0)
    return M0


def _initial_amplitudes(
    co: ModalCoefficients,
    initial: Initial,
    system: System,
    kappa0: np.ndarray | None = None,
    M0: np.ndarray | None = None,
) -> np.ndarray:
    """``A_k(0)`` from ``u = Phi^T M_0 (x - x_s)``, ``u' = Phi^T M_0 x'`` (:func:`_from_state`)."""
    n = system.n_modes
    y0 = initial.state(system, tip_value=float(co.tip[0]))
    x0 = y0[: n + 2].copy()
    x0[0] -= co.p_static[0]
    if M0 is None:
        M0 = _mass_at_start(co, system)
    u0 = co.phi[0].T @ M0 @ x0
    ud0 = co.phi[0].T @ M0 @ y0[n + 2 :]
    lam = 1j * co.omega[0] + (0.0 if kappa0 is None else kappa0)
    return _from_state(u0, ud0, lam).astype(complex)


_P = ParamSpec("_P")
_R = TypeVar("_R")


def _interrupt_at_the_end(fn: Callable[_P, _R]) -> Callable[_P, _R]:
    """Serve a Ctrl-C that arrives during ``fn`` when it returns (:func:`deferred_interrupt`).

    :func:`solve` is bounded (:data:`MAX_STEPS`, :data:`MAX_SAMPLES`, :data:`MAX_COEF_POINTS`:
    about a second at most) and mostly compiled code, where a ``KeyboardInterrupt`` raised
    inside numba's dispatcher surfaces as a ``SystemError``.
    """

    @functools.wraps(fn)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        with deferred_interrupt():
            out = fn(*args, **kwargs)
        return out

    return wrapper


@_interrupt_at_the_end
def solve(
    system: System,
    motion: Motion,
    initial: Initial | None = None,
    controller: Any = None,
    t_end: float | None = None,
    *,
    band: float = 0.25,
    step: float | None = None,
    accuracy: float = 0.6,
    coef_dt: float = 4.0,
    sample_dt: float = 0.05,
    window: float = 10.0,
    damped_rates: bool = False,
    integrator: str = "lawson",
) -> SlowFlowResult:
    """Integrate the slow flow of the tuned system along the cart's motion.

    Parameters
    ----------
    system : System
        The plant (``formulation`` selects the quadratic terms).
    motion : Motion
        Cart motion.
    initial : Initial, optional
        Initial values (eqs. 2.24-2.25); default ``Initial()``.
    controller : ConstantGains or InternalResonanceController, optional
        The gains (scheduled tuning, damping); default none.
    t_end : float, optional
        End time (default: the end of the motion, or 100 for a cart at rest).
    band : float
        Resonance band (rad / tau): a term of the modulation equations whose phase rate
        ``|d . Omega|`` is below ``band`` counts fully, above ``2 band`` not at all (a smooth
        taper between). The tuned combination ``Omega_1 - 2 Omega_3`` has a rate ~1e-3.
    step : float, optional
        RK4 step (units of tau); default from ``accuracy``.
    accuracy : float
        Default step: ``accuracy`` over the fastest rate of the slow flow (largest kept phase
        rate, damping, coupling at the initial amplitude), at most 1.
    coef_dt : float
        Spacing of the grid on which modes and coefficients are computed (linear in between,
        within each piece of the motion); at most :data:`MAX_COEF_POINTS` points.
    sample_dt : float
        Spacing of the rebuilt signals behind :meth:`SlowFlowResult.envelope`.
    window : float
        Envelope window (as :func:`beamcart.analysis.metrics.envelope`).
    damped_rates : bool
        Evaluate the velocities and accelerations in the quadratic terms with each resonant
        mode's own linear rate ``kappa_k`` (``A_k' = kappa_k A_k``: its damping, adiabatic
        factor and frequency shift), ``u' = (i Omega + kappa) A e^{i theta} + cc``: the
        coupling then is first order in the damping as well (strict first order drops these
        O(a^2 mu) terms; they matter when ``mu / Omega`` is not small, e.g. Set 2).
    integrator : {"lawson", "rk4"}
        ``"lawson"`` (default) integrates each resonant mode's own linear rate (its damping,
        adiabatic factor and frequency shift: the phase-free diagonal rows) exactly, by an
        integrating factor, and RK4 the rest (Lawson's method); the default step is then bounded
        by the coupling and the phase rates alone. ``"rk4"``: classical RK4 on everything, the
        default step bounded by the damping too (Set 2's damping halves it).

    Returns
    -------
    SlowFlowResult

    Raises
    ------
    ValueError
        For out-of-range settings or a sampled-data controller.
    """
    t_wall = time.perf_counter()
    initial = initial if initial is not None else Initial()
    for name, value, kind in (
        ("system", system, System),
        ("motion", motion, Motion),
        ("initial", initial, Initial),
    ):
        if not isinstance(value, kind):
            raise ValueError(
                f"{name} must be a beamcart.{kind.__name__}, not {type(value).__name__}"
            )
    if controller is not None and not all(hasattr(controller, k) for k in ("kdp", "kdq")):
        raise ValueError(
            "controller must be a ConstantGains or an InternalResonanceController, not "
            f"{type(controller).__name__}"
        )
    if not isinstance(damped_rates, bool):
        raise ValueError(f"damped_rates = {damped_rates!r} must be True or False")
    _check_initial(initial)
    if t_end is None:
        t_end = motion.t_end if motion.t_end > 0 else 100.0
    t_end = check_real("t_end", t_end, lo=1e-3, hi=1e7)
    band = check_real("band", band, lo=0.0, lo_open=True, hi=10.0)
    accuracy = check_real("accuracy", accuracy, lo=1e-4, hi=1.0)
    coef_dt = check_real("coef_dt", coef_dt, lo=1e-3, hi=1e4)
    sample_dt = check_real("sample_dt", sample_dt, lo=1e-4, hi=t_end, hi_from="t_end")
    window = check_real("window", window, lo=0.0, lo_open=True)
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator = {integrator!r} is not one of {', '.join(INTEGRATORS)}")
    if t_end / coef_dt > MAX_COEF_POINTS:
        raise ValueError(
            f"t_end / coef_dt = {t_end / coef_dt:.3g} points of the coefficient grid (an "
            f"eigenproblem each) is more than {MAX_COEF_POINTS:.0e}: raise coef_dt or shorten "
            "t_end"
        )
    if t_end / sample_dt > MAX_SAMPLES:
        raise ValueError(
            f"t_end / sample_dt = {t_end / sample_dt:.3g} samples of the rebuilt signals is more "
            f"than {MAX_SAMPLES:.0e}: raise sample_dt or shorten t_end"
        )
    ctl = controller if controller is not None else ConstantGains()
    segs, tc, seg_c, path = path_memo(system, motion, ctl, t_end, coef_dt)
    co = coefficients_on(path, system, ctl)
    tab = compiled_table()
    if band not in path.extra:  # the phase rates and the band's weights: the modes' alone
        rate_all = co.omega[:, :N_RES] @ tab.phase.T  # (t, rows): d . Omega
        wgt = taper(rate_all, band)
        cand = np.flatnonzero(np.any(wgt > 0, axis=0))
        # each candidate's fastest phase rate where it counts (bounds the default step)
        top = np.max(np.abs(rate_all[:, cand]) * (wgt[:, cand] > 0), axis=0)
        path.extra[band] = (rate_all, wgt, cand, top)
    rate_all, wgt, cand, top_rate = path.extra[band]
    gam_c = gammas_on(path, system, ctl, cand, wgt[:, cand], band)
    nx = system.n_modes + 2
    # spectators (beam-like modes above the pair): linear rows, as the table's diagonal rows
    spect = np.arange(N_RES, nx)
    skey = ("spectators", system.formulation)
    if skey not in path.extra:  # their gyroscopic and adiabatic parts: free of the gains
        om_s = co.omega[:, spect]
        path.extra[skey] = (
            0.5j * co.tensors["G"][:, spect, spect] / om_s - 0.5 * co.domega[:, spect] / om_s
        )
    gam_s = path.extra[skey] - 0.5 * co.tensors["D"][:, spect, spect]
    kappa = np.zeros(co.omega.shape, dtype=complex)  # each mode's own linear rate
    if damped_rates:
        diag = np.array([table_row(None, k, [[k, 0]], [0, 0, 0]) for k in range(N_RES)])
        kappa[:, :N_RES] = gammas(co, diag)  # the phase-free diagonal rows: weight 1
        kappa[:, N_RES:] = gam_s
        quad = np.flatnonzero(tab.f2[cand, 0] >= 0)
        gam_c[:, quad] = quadratic_gammas(co, cand[quad], kappa[:, :N_RES]) * wgt[:, cand[quad]]
    big = np.max(np.abs(gam_c), axis=0)
    keep = big > 1e-12 * max(1.0, float(np.max(big, initial=0.0)))
    rows, gam_c, big, top_rate = cand[keep], gam_c[:, keep], big[keep], top_rate[keep]
    own, quad, lin, eq, i1, i2, ip, pv = kernel_rows(rows, nx, integrator)
    lam_c = np.zeros((gam_c.shape[0], N_RES), dtype=complex)
    lam_c[:, tab.eq[rows[own]]] = gam_c[:, own]
    if "M0" not in path.extra:
        path.extra["M0"] = _mass_at_start(co, system)
    A0 = _initial_amplitudes(co, initial, system, kappa[0], path.extra["M0"])
    if step is None:
        if "om_ratio" not in path.extra:
            om = co.omega[:, :N_RES]
            path.extra["om_ratio"] = math.sqrt(float(np.max(om) / np.min(om)))
        amax = 2.0 * float(np.max(np.abs(A0[:N_RES]))) * path.extra["om_ratio"]
        rates = {
            "phase": float(np.max(top_rate, initial=0.0)),
            "linear": float(np.max(big[lin], initial=0.0)),
            "coupling": amax * float(np.max(big[quad], initial=0.0)),
        }
        h = min(1.0, accuracy / max(sum(rates.values()), 1e-12))
    else:
        h = check_real("step", step, lo=1e-6, hi=t_end, hi_from="t_end")
        rates = {}
    # RK4 steps of at most h per piece of the motion (as _grid(segs, h, 2, 1), times in the kernel)
    steps = np.array([max(1, math.ceil((b - a) / h - 1e-9)) for a, b in segs], dtype=np.int64)
    if int(steps.sum()) > MAX_STEPS:  # refused before the memory and the time are spent
        raise ValueError(
            f"the slow flow needs {int(steps.sum()):.3g} steps of {h:.3g} over t_end = "
            f"{t_end:g}, more than {MAX_STEPS:.0e}: shorten t_end or raise the step"
        )
    t0, t1 = np.array(segs).T
    hs = (t1 - t0) / steps
    if "pieces" not in path.extra:  # each piece's interval range on the coefficient grid
        lo = np.searchsorted(seg_c, np.arange(len(segs)))
        hi = np.searchsorted(seg_c, np.arange(len(segs)), side="right") - 1
        path.extra["pieces"] = (lo, hi, np.maximum(lo, hi - 1))
    c_lo, c_hi, c_top = path.extra["pieces"]
    # p's amplitude jump where a piece starts; without damped_rates (kappa = 0) the path's alone
    kick = None if damped_rates else path.extra.get("kick")
    if kick is None:
        kick = np.zeros(len(segs), dtype=complex)
        for j in range(1, len(segs)):
            du = -math.sqrt(system.m) * (co.p_static[c_lo[j]] - co.p_static[c_hi[j - 1]])
            lam = 1j * co.omega[c_lo[j], 0] + kappa[c_lo[j], 0]
            kick[j] = _from_state(du, 0.0, lam)
        if not damped_rates:
            path.extra["kick"] = kick
    # the coefficients vary on the scale of the motion: linear in between the coefficient grid
    # (its error in theta is -(dt^2/12) times the change of Omega' over the run)
    tn, An, thn, omn, segn = sf_run(
        A0,
        np.ascontiguousarray(np.concatenate([gam_c[:, ~own], gam_s], axis=1)),
        lam_c,
        np.ascontiguousarray(co.omega),
        tc,
        c_lo,
        c_top,
        eq,
        i1,
        i2,
        ip,
        pv,
        steps,
        hs,
        t0,
        t1,
        kick,
    )
    # a slow flow that grows without bound (negative damping, say): cut where it leaves the
    # range the full model accepts (simulate.Y_LIMIT), marked incomplete
    complete, message = True, ""
    big_a = ~np.isfinite(An).all(axis=1) | (np.abs(An).max(axis=1, initial=0.0) > Y_LIMIT)
    if big_a.any():
        k = max(int(np.argmax(big_a)), 2)
        tn, An, thn, omn, segn = tn[:k], An[:k], thn[:k], omn[:k], segn[:k]
        complete = False
        message = (
            f"the slow flow diverged at t = {tn[-1]:.6g} (a modal amplitude beyond {Y_LIMIT:g}); "
            "cut there"
        )
        warnings.warn(message, RuntimeWarning, stacklevel=3)  # the caller of solve
    return SlowFlowResult(
        t=tn,
        A=An,
        theta=thn,
        omega=omn,
        segment=segn,
        coef=co,
        coef_segment=seg_c,
        system=system,
        rows=rows,
        step=float(h),
        integrator=integrator,
        step_rates=rates,
        complete=complete,
        message=message,
        sample_dt=sample_dt,
        window=window,
        wall_time=time.perf_counter() - t_wall,
    )


# ========================================================= 5. the design's fast stage
def fast_objective(
    system: System,
    motion: Motion,
    initial: Initial,
    controller: Any,
    t_end: float | None = None,
    **options: Any,
) -> Callable[[Mapping[str, float]], float]:
    """Return the slow flow's ``beam_energy`` (:func:`beamcart.analysis.design.evaluate`) per gains.

    For :func:`beamcart.analysis.design.minimize` as a first stage: ``x`` holds fields of the
    controller (``kdp``, ``kdq``, ``detune_p``, ``detune_q``); each call costs one :func:`solve`.

    Parameters
    ----------
    system, motion, initial, controller
        As :func:`solve`; ``controller`` is the template whose fields ``x`` replaces.
    t_end : float, optional
        End time.
    **options
        Passed to :func:`solve`.

    Returns
    -------
    callable
        ``f(x) -> float``: :meth:`SlowFlowResult.beam_energy`.
    """

    def f(x: Mapping[str, float]) -> float:
        ctl = dataclasses.replace(controller, **dict(x))
        return solve(system, motion, initial, ctl, t_end, **options).beam_energy()

    return f
