"""What is checked and set up before a run: inputs, feasibility, the initial state, the times.

:func:`validate_inputs` checks the inputs and resolves the final time (:func:`default_t_end`);
:func:`check_feasible` refuses, before it starts, a run too stiff for an explicit method within
its step budget (:func:`stiffest_rate`, :func:`step_estimate`); :func:`initial_state` and
:func:`check_initial_state` give and check the state at t = 0; :func:`sample_times` is the grid
of the output samples. :func:`beamcart.simulate` calls them all in this order, and
``RunConfig.check`` does the same without integrating.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..control.controllers import Controller, is_sampled
from ..model.basis import ModeBasis, basis_for
from ..model.kernel import Kernel, static_state
from ..model.motion import Motion
from ..model.params import Initial, System, check_real
from ..model.supports import require, support
from .options import SolverOptions
from .tableaux import TABLEAUX

__all__ = [
    "ACCURACY_STEP",
    "MAX_CONTROL_SAMPLES",
    "MAX_SAMPLES",
    "REFUSE_FACTOR",
    "check_feasible",
    "check_initial_state",
    "default_t_end",
    "initial_state",
    "sample_times",
    "step_estimate",
    "stiffest_rate",
    "validate_inputs",
]

#: most output samples of one run
MAX_SAMPLES = 20_000_000
#: most sample periods a sampled-data controller may have in one run
MAX_CONTROL_SAMPLES = 10_000_000
#: accuracy, not stability, limits the step on a resolved oscillation: measured h * omega =
#: ACCURACY_STEP * rtol^(1/(q+1)) (DOP853 at rtol 1e-8 on an excited q spring: 0.25); runs
#: whose estimate exceeds the budget by REFUSE_FACTOR are refused (they cannot finish). The
#: estimate treats the stiffest mode as excited: it is 3.5x too high for the 20000-unit run of
#: tests/test_robustness.py (8.8e6 steps, estimated 3.1e7) and 1.5x for an excited RK45 case, so
#: a smaller factor would refuse runs that finish (docs/robustness.md)
ACCURACY_STEP = 2.5
REFUSE_FACTOR = 10.0


def sample_times(t_end: float, sample_dt: float) -> np.ndarray:
    """Return the output sample times of a run: ``0, dt, 2 dt, ...`` and ``t_end`` itself.

    Parameters
    ----------
    t_end : float
        End of the run.
    sample_dt : float
        Spacing of the samples.

    Returns
    -------
    numpy.ndarray
        The samples up to ``t_end``; the last one is ``t_end`` (appended, or moved there when
        ``n sample_dt`` rounded past it).
    """
    n = math.floor(t_end / sample_dt + 1e-9)
    t = np.arange(n + 1) * sample_dt
    if t[-1] > t_end:  # n sample_dt rounded past t_end (0.7 / 0.1): the last sample is t_end
        t[-1] = t_end
    elif t_end - t[-1] > 1e-9 * sample_dt:
        t = np.append(t, t_end)
    return t


def default_t_end(motion: Motion) -> float:
    """Return the final time used when none is given: the end of the profile.

    Parameters
    ----------
    motion : Motion
        Cart motion.

    Returns
    -------
    float
        ``motion.t_end`` (units of tau), or 100 if it is not positive (a cart at rest,
        :class:`~beamcart.motion.Stationary`).
    """
    return motion.t_end if motion.t_end > 0 else 100.0


def validate_inputs(
    system: Any, motion: Any, initial: Any, options: SolverOptions, controller: Any = None
) -> float:
    """Check everything :func:`beamcart.simulate` checks before it runs; returns the final time.

    Parameters
    ----------
    system, motion, initial : object
        Must be a :class:`System`, a :class:`~beamcart.motion.Motion` and an :class:`Initial`.
    options : SolverOptions
        Solver settings.
    controller : object, optional
        A scheduled or sampled-data controller.

    Returns
    -------
    float
        ``t_end``.

    Raises
    ------
    ValueError
        With a one-line message naming the offending input.
    """
    if not isinstance(system, System):
        raise ValueError(f"system must be a beamcart.System, got {type(system).__name__}")
    if not isinstance(motion, Motion):
        raise ValueError(f"motion must be a beamcart motion profile, got {type(motion).__name__}")
    if not isinstance(initial, Initial):
        raise ValueError(f"initial must be a beamcart.Initial, got {type(initial).__name__}")
    if not isinstance(options, SolverOptions):
        raise ValueError(f"solver must be a beamcart.SolverOptions, got {type(options).__name__}")
    if controller is not None and not (
        is_sampled(controller) or isinstance(controller, Controller)
    ):
        raise ValueError(
            f"controller must be a beamcart controller (ConstantGains, "
            f"InternalResonanceController or a sampled-data controller), got {controller!r}"
        )
    t_end = options.t_end if options.t_end is not None else default_t_end(motion)
    if options.sample_dt > t_end:
        raise ValueError(
            f"sample_dt = {options.sample_dt:g} is larger than t_end = {t_end:g}; it must be <="
        )
    if t_end / options.sample_dt > MAX_SAMPLES:
        raise ValueError(
            f"sample_dt = {options.sample_dt:g} gives {t_end / options.sample_dt:.3g} samples "
            f"over t_end = {t_end:g}; at most {MAX_SAMPLES:.0e} are allowed (raise sample_dt)"
        )
    if t_end > motion.t_end and not motion.ends_at_rest():
        raise ValueError(
            f"t_end = {t_end:g} runs past the end of the motion profile ({motion.t_end:g}), "
            "which does not end at rest; extend the profile or shorten t_end"
        )
    if options.on_separation != "ignore" and system.gravity == 0.0:
        raise ValueError(
            f"solver.on_separation = {options.on_separation!r} needs gravity > 0: without weight "
            "the contact force has no sign to keep (it only follows the vibration); set gravity "
            "or leave on_separation = 'ignore'"
        )
    if getattr(controller, "reads_sensors", False):
        reason = "the sensing controllers read the tip signal v(1, t) and are designed for"
        require(system.boundary, "sensing", reason)
    if controller is not None:
        for name in ("to_dict", "update" if is_sampled(controller) else "schedule"):
            if not callable(getattr(controller, name, None)):
                raise ValueError(f"controller.{name} must be a method, got {controller!r}")
        try:
            d = controller.to_dict()
            from ..core.fileio import canonical_json

            canonical_json(d)
        except Exception as exc:
            raise ValueError(
                f"controller.to_dict() must return a JSON-able dict ({type(exc).__name__}: {exc})"
            ) from None
        if not isinstance(d, dict):
            raise ValueError(f"controller.to_dict() must return a dict, got {d!r}")
    if controller is not None and is_sampled(controller):
        dt_c = check_real("controller.dt_c", controller.dt_c, lo=0.0, lo_open=True)
        if t_end / dt_c > MAX_CONTROL_SAMPLES:
            raise ValueError(
                f"controller.dt_c = {dt_c:g} gives {t_end / dt_c:.3g} control samples; at most "
                f"{MAX_CONTROL_SAMPLES:.0e} are allowed"
            )
    return t_end


def stiffest_rate(kernel: Kernel, t_end: float, sampled: bool = False) -> tuple[float, str]:
    """Find the fastest rate of the linear dynamics an explicit method must resolve.

    Parameters
    ----------
    kernel : Kernel
        The model, with its gain schedule.
    t_end : float
        End of the run.
    sampled : bool
        True for a sampled-data controller (its gains are not known in advance; only the beam
        and the passive springs count then).

    Returns
    -------
    rate : float
        ``max(sqrt(K_n), sqrt(omega_p^2 - K_p), sqrt(omega_q^2 - K_q), |K_dp|, |K_dq|)`` over the
        schedule (rad per unit time, or 1 per unit time for the damping rates).
    what : str
        Which term it is (for messages).
    """
    from ..model.kernel import P_WP2, P_WQ2
    from ..model.piecewise import pp_table

    d = kernel.data
    cands = [(float(np.sqrt(np.max(d.stiff))), f"beam mode {d.stiff.size}")]
    if sampled:
        return cands[0]
    b = d.gb[(d.gb >= 0.0) & (d.gb <= t_end)]
    t = np.unique(np.concatenate([b, 0.5 * (b[1:] + b[:-1]), [0.0, t_end]]))
    g = pp_table(d.gb, d.gc, t)[0]  # (len(t), 4): kp, kq, kdp, kdq
    cands += [
        (float(np.sqrt(max(np.max(d.par[P_WP2] - g[:, 0]), 0.0))), "the p spring (omega_p, K_p)"),
        (float(np.sqrt(max(np.max(d.par[P_WQ2] - g[:, 1]), 0.0))), "the q spring (omega_q, K_q)"),
        (float(np.max(np.abs(g[:, 2]))), "the damping gain kdp"),
        (float(np.max(np.abs(g[:, 3]))), "the damping gain kdq"),
    ]
    return max(cands)


def check_feasible(kernel: Kernel, t_end: float, options: SolverOptions, sampled: bool) -> None:
    """Refuse, before it starts, a run that cannot finish within ``options.max_steps``.

    Parameters
    ----------
    kernel : Kernel
        The model with its schedule.
    t_end : float
        End of the run.
    options : SolverOptions
        Step budget and largest step.
    sampled : bool
        Whether the controller is sampled-data (:func:`stiffest_rate`).

    Raises
    ------
    ValueError
        If ``t_end / max_step`` or the stability bound ``t_end * rate / STABILITY_RANGE`` of an
        explicit method exceeds the budget; the message says which and how to fix it.
    """
    if math.isfinite(options.max_step) and t_end / options.max_step > options.max_steps:
        raise ValueError(
            f"max_step = {options.max_step:g} needs at least {t_end / options.max_step:.3g} "
            f"steps over t_end = {t_end:g}, more than max_steps = {options.max_steps}; raise "
            "max_step or max_steps, or shorten t_end"
        )
    need_stab, need_acc, rate, what = step_estimate(kernel, t_end, options, sampled)
    if need_stab > options.max_steps or need_acc > REFUSE_FACTOR * options.max_steps:
        raise ValueError(
            f"the system is too stiff for an explicit method within max_steps = "
            f"{options.max_steps}: {what} has rate {rate:.3g} per unit time, so {options.method} "
            f"needs at least {need_stab:.3g} steps for stability and about {need_acc:.3g} for "
            f"rtol = {options.rtol:g} over t_end = {t_end:g}; lower that stiffness (e.g. a "
            "smaller omega_q or damping gain), shorten t_end, or raise max_steps"
        )


def step_estimate(
    kernel: Kernel, t_end: float, options: SolverOptions, sampled: bool
) -> tuple[float, float, float, str]:
    """Estimate the steps a run needs: a stability lower bound and an accuracy estimate.

    Parameters
    ----------
    kernel : Kernel
        The model with its schedule.
    t_end : float
        End of the run.
    options : SolverOptions
        Method and tolerance.
    sampled : bool
        Whether the controller is sampled-data.

    Returns
    -------
    stability, accuracy : float
        ``t_end * rate / limit`` with the method's stability limit
        (:meth:`beamcart.solvers.tableaux.Tableau.stability_limits`; imaginary axis for
        oscillations, real axis for damping rates), and
        ``t_end * rate / (ACCURACY_STEP rtol^(1/(q+1)))``.
    rate : float
        The fastest rate (:func:`stiffest_rate`).
    what : str
        Its source.
    """
    tab = TABLEAUX[options.method]
    rate, what = stiffest_rate(kernel, t_end, sampled)
    imag, real = tab.stability_limits()
    limit = real if what.startswith("the damping") else imag
    need_stab = t_end * rate / limit
    h_acc = ACCURACY_STEP * options.rtol ** (1.0 / (tab.error_order + 1))
    return need_stab, t_end * rate / h_acc, rate, what


def initial_state(
    system: System,
    initial: Initial,
    basis: ModeBasis | None = None,
    motion: Motion | None = None,
) -> np.ndarray:
    """Return the initial state of a run: the first mode with ``v(initial.at) = tip``.

    Parameters
    ----------
    system : System
        The plant (its supports choose the default basis).
    initial : Initial
        Initial values.
    basis : ModeBasis, optional
        A user basis (default :func:`beamcart.basis.basis_for` of ``system``).
    motion : Motion, optional
        The cart motion; needed with ``initial.static`` (the load sits at ``s(0)``).

    Returns
    -------
    numpy.ndarray
        ``(p, q, alpha, p', q', alpha')``; p = q = 0 for a rigid mass or a moving force.

    Raises
    ------
    ValueError
        If the first mode vanishes at ``initial.at`` and ``initial.tip`` is not 0.
    """
    tip_phi1 = support(system.boundary).tip_phi1  # phi_1(1) exactly, when known (2: the thesis)
    if basis is None and tip_phi1 is not None and initial.at == 1.0:
        y0 = initial.state(system, tip_phi1)
    elif initial.tip == 0.0:
        y0 = initial.state(system)  # alpha_1(0) = 0 whatever phi_1
    else:
        b = basis_for(system) if basis is None else basis
        phi1 = float(np.asarray(b.eval(initial.at))[0])
        if abs(phi1) < 1e-9:
            raise ValueError(
                f"the first mode vanishes at x = {initial.at:g} (phi_1 = {phi1:.3g}), so "
                f"initial.tip = {initial.tip:g} cannot set its amplitude there; give initial.at "
                "inside the span (e.g. 0.5) or initial.tip = 0"
            )
        y0 = initial.state(system, tip_value=phi1)
    if system.load != "spring_mass":
        y0[:2] = 0.0  # no suspension: p = q = 0 by construction (initial.p, q do not apply)
    if initial.static:
        if motion is None:
            raise ValueError("initial.static needs the motion (the load sits at s(0))")
        y0 += static_state(system, float(motion.position(0.0)), basis)
    return y0


def check_initial_state(kernel: Kernel, y0: np.ndarray) -> None:
    """Refuse an initial state at which the mass matrix is not positive definite.

    Parameters
    ----------
    kernel : Kernel
        The model.
    y0 : numpy.ndarray
        Initial state.

    Raises
    ------
    ValueError
        With the value of ``m th^2 |phi(s)|^2`` (it must stay below 1, ``docs/model.md``).
    """
    try:
        kernel.rhs(0.0, y0)
    except FloatingPointError:
        from ..model.kernel import P_M, frame

        n = kernel.n_modes
        _, _, th, _, _, _ = frame(0.0, y0, kernel.data, kernel.work)
        phi2 = float(np.sum(kernel.work.ph[0] ** 2))
        m = float(kernel.data.par[P_M])
        raise ValueError(
            f"the initial state is outside the small-slope model: m th^2 |phi(s)|^2 = "
            f"{m * th * th * phi2:.3g} >= 1 at t = 0 (slope under the cart th = {th:.3g} with "
            f"{n} modes); start with a smaller initial deflection or fewer modes"
        ) from None
