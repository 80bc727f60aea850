"""Runge-Kutta pairs (thesis sec. 1.4.2) and the compiled adaptive loop."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import beamcart as bc
from beamcart.solvers.tableaux import DOP853, RKF45, Tableau, rooted_trees


def test_tree_counts():
    # number of rooted trees with n nodes: OEIS A000081 = 1, 1, 2, 4, 9, 20, 48, 115
    assert [len(rooted_trees(n)) for n in range(1, 9)] == [1, 1, 2, 4, 9, 20, 48, 115]


def test_rkf45_is_the_textbook_fehlberg_pair():
    # Fehlberg (1969): the propagated weights satisfy every order condition up to 4 (and not 5);
    # the embedded weights satisfy them up to 5.
    # (coefficients are rounded to float64, so "satisfied" means residuals of a few ulps)
    eps = np.finfo(float).eps
    res4 = RKF45.order_residuals(RKF45.b, 5)
    assert max(res4[p] for p in range(1, 5)) < 10 * eps
    assert res4[5] > 1e-4
    res5 = RKF45.order_residuals(RKF45.b_err, 5)
    assert max(res5.values()) < 10 * eps
    assert_allclose(RKF45.b[[0, 2, 3, 4]], [25 / 216, 1408 / 2565, 2197 / 4104, -1 / 5])


def test_dop853_order_conditions():
    # Hairer-Norsett-Wanner II.10: order 8 (all 200 trees up to 8 nodes)
    res = DOP853.order_residuals(DOP853.b, 8)
    assert max(res.values()) < 1e-13


def _one_step(tab, h, weights):
    # y' = y, y(0) = 1, exact e^h
    K = np.zeros(tab.stages)
    for i in range(tab.stages):
        K[i] = 1.0 + h * (tab.A[i, :i] @ K[:i])
    return 1.0 + h * (weights @ K) - np.exp(h)


@pytest.mark.parametrize(
    ("tab", "order", "h", "tol"), [(RKF45, 4, 0.05, 0.1), (DOP853, 8, 0.4, 0.25)]
)
def test_local_error_order(tab, order, h, tol):
    # local error ~ h^(p+1): halving h divides it by 2^(p+1). Measured slopes: RKF45 4.96
    # (h = 0.05 -> 0.025), DOP853 9.18 (h = 0.4 -> 0.2; below that it reaches roundoff), both
    # still approaching p + 1 from the pre-asymptotic side.
    ratio = _one_step(tab, h, tab.b) / _one_step(tab, h / 2, tab.b)
    assert_allclose(np.log2(abs(ratio)), order + 1, atol=tol)


def test_tableau_validation():
    with pytest.raises(ValueError, match="row sums"):
        Tableau(
            "bad",
            np.array([0.0, 0.3]),
            np.array([[0, 0], [0.5, 0]]),
            np.array([0.5, 0.5]),
            np.array([1.0, 0.0]),
            order=1,
            error_order=1,
        )


@pytest.fixture(scope="module")
def moving_case():
    sysm = bc.System(m=1.0, omega_p=12.0, omega_q=8.0)
    motion = bc.Trapezoid(t1=20, t2=40, t3=60)
    ref = bc.simulate(sysm, motion, bc.Initial(), t_end=60, rtol=1e-13, atol=1e-16)
    return sysm, motion, ref


@pytest.mark.parametrize("method", ["DOP853", "RKF45"])
def test_methods_converge_to_tight_reference(moving_case, method):
    # global error on the tip deflection over a full (fast) traverse, at rtol = 1e-9:
    # measured 0.8 rtol A (DOP853), 52 rtol A (RKF45: 4th order propagated, error grows with steps)
    sysm, motion, ref = moving_case
    r = bc.simulate(sysm, motion, bc.Initial(), t_end=60, method=method, rtol=1e-9, atol=1e-12)
    A = np.max(np.abs(ref.tip))
    assert np.max(np.abs(r.tip - ref.tip)) < 100 * 1e-9 * A


def test_rkf45_and_dop853_agree(moving_case):
    sysm, motion, _ = moving_case
    kw = dict(t_end=60, rtol=1e-8, atol=1e-12)
    a = bc.simulate(sysm, motion, bc.Initial(), method="RKF45", **kw)
    b = bc.simulate(sysm, motion, bc.Initial(), method="DOP853", **kw)
    assert np.max(np.abs(a.tip - b.tip)) < 100 * 1e-8 * np.max(np.abs(b.tip))


@pytest.mark.parametrize("method", ["DOP853", "RKF45", "RK45"])
@pytest.mark.parametrize(
    ("motion", "kd"), [(bc.Trapezoid(t1=20, t2=40, t3=60), 0.3), (bc.Stationary(0.7), 0.0)]
)
def test_fast_and_scipy_backends_agree(method, motion, kd):
    # RK45 has no code of its own in the compiled loop: its tableau is data (issue #9)
    # same model, same controller; SciPy's solver is the reference (goal: within 10x rtol)
    sysm = bc.System(m=1.0, omega_p=12.0, omega_q=8.0)
    ctl = bc.ConstantGains(kdp=kd, kdq=kd)
    kw = dict(t_end=60, rtol=1e-8, atol=1e-12, controller=ctl, method=method)
    fast = bc.simulate(sysm, motion, bc.Initial(), backend="fast", **kw)
    ref = bc.simulate(sysm, motion, bc.Initial(), backend="scipy", **kw)
    assert np.max(np.abs(fast.tip - ref.tip)) < 10 * 1e-8 * np.max(np.abs(ref.tip))
    # accepted steps: same controller, so equal up to rounding-driven drift (few percent)
    assert abs(fast.stats.steps - ref.stats.steps) <= 0.03 * ref.stats.steps


def test_every_tableau_checks_its_own_consistency():
    from beamcart.solvers.tableaux import TABLEAUX

    for tab in TABLEAUX.values():
        res = tab.order_residuals(tab.b, tab.order)
        assert max(res.values()) < 1e-13, tab.name
        lt = tab.loop_arrays()
        # dense output: at x = 1 it returns y_new = y + h b.K
        assert_allclose(lt.P.sum(axis=1)[: tab.stages], tab.b, atol=1e-13)
    good = dict(c=RKF45.c, A=RKF45.A, b=RKF45.b, b_err=RKF45.b_err, order=4, error_order=4)
    with pytest.raises(ValueError, match="sum to 1"):
        Tableau("bad", **{**good, "b": RKF45.b * 1.01})
    with pytest.raises(ValueError, match="order-5 conditions"):
        Tableau("bad", **{**good, "order": 5})
    with pytest.raises(ValueError, match="dense output"):
        Tableau("bad", **good, dense_P=np.ones((7, 3)))


def test_dop853_dense_output_in_the_power_basis_equals_scipys_nested_form():
    """The loop's power-basis interpolant is SciPy's DOP853 interpolant rewritten exactly."""
    from scipy.integrate import DOP853 as SciPyDOP853

    rng = np.random.default_rng(3)
    fun = lambda t, y: np.array([y[1], -y[0] - 0.1 * y[1] ** 3])  # noqa: E731
    sol = SciPyDOP853(fun, 0.0, np.array([1.0, 0.0]), 10.0, rtol=1e-6)
    sol.step()
    dense = sol.dense_output()
    K = sol.K_extended
    h = sol.t - sol.t_old
    P = DOP853.loop_arrays().P
    for x in rng.uniform(0, 1, 20):
        mine = sol.y_old + h * ((K.T @ P) @ x ** np.arange(1, P.shape[1] + 1))
        assert_allclose(mine, dense(sol.t_old + x * h), rtol=1e-13, atol=1e-15)


def _private_scipy(module):
    """Import one of SciPy's private modules (what ``tableaux.py`` used to import), or skip."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        pytest.skip(f"{module} is gone from this SciPy: nothing left to compare against")


def _same_floats(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_dop853_tableau_has_the_floats_the_private_scipy_module_gave():
    """DOP853 from ``scipy.integrate.DOP853``'s public attributes: bit for bit the old tableau.

    Until 0.2 the tableau was read from ``scipy.integrate._ivp.dop853_coefficients``; each array
    is compared with what that module gives (the dense output through the same function).
    """
    from beamcart.solvers.tableaux import DOP853, _dop853_dense_P

    old = _private_scipy("scipy.integrate._ivp.dop853_coefficients")
    s = old.N_STAGES
    expect = {
        "c": old.C[:s],
        "A": old.A[:s, :s],
        "b": old.B,
        "b_err": old.B - old.E5[:s],
        "extra_c": old.C[s + 1 :],
        "extra_A": old.A[s + 1 :, :],
        "error_weights": np.asarray(old.E5, dtype=float),
        "error_weights2": np.asarray(old.E3, dtype=float),
        "dense_P": _dop853_dense_P(old.B, old.D, old.A.shape[0]),
    }
    for name, value in expect.items():
        assert _same_floats(getattr(DOP853, name), value), name


def test_rk45_and_rkf45_use_scipys_public_classes_with_the_old_floats():
    """RK45 is ``scipy.integrate.RK45``'s tableau; SciPy's RKF45 is that public stepper with
    the Fehlberg tableau in place of its own, and steps exactly as the old subclass of SciPy's
    private ``RungeKutta`` did."""
    import scipy.integrate as si

    from beamcart.solvers.tableaux import RK45, SciPyRKF45, scipy_solver_class

    old = _private_scipy("scipy.integrate._ivp.rk")
    r = old.RK45
    assert _same_floats(RK45.c, np.asarray(r.C, dtype=float))
    assert _same_floats(RK45.dense_P, np.asarray(r.P, dtype=float))
    assert _same_floats(RK45.error_weights, np.asarray(r.E, dtype=float))
    assert issubclass(SciPyRKF45, si.RK45)
    assert scipy_solver_class("RK45") is si.RK45 and scipy_solver_class("DOP853") is si.DOP853
    assert scipy_solver_class("RKF45") is SciPyRKF45
    names = ("order", "error_estimator_order", "n_stages", "C", "A", "B", "E", "P")
    Before = type("Before", (old.RungeKutta,), {n: getattr(SciPyRKF45, n) for n in names})
    fun = lambda t, y: np.array([y[1], -y[0] - 0.1 * y[1] ** 3])  # noqa: E731
    runs = []
    for cls in (SciPyRKF45, Before):
        sol = cls(fun, 0.0, np.array([1.0, 0.0]), 20.0, rtol=1e-8, atol=1e-11)
        ts, ys = [], []
        while sol.status == "running":
            sol.step()
            ts.append(sol.t)
            ys.append(sol.y.copy())
        dense = sol.dense_output()(sol.t_old + 0.3 * (sol.t - sol.t_old))
        runs.append((np.array(ts), np.array(ys), dense, sol.nfev))
    (t1, y1, d1, n1), (t2, y2, d2, n2) = runs
    assert len(t1) > 100 and n1 == n2
    assert _same_floats(t1, t2) and _same_floats(y1, y2) and _same_floats(d1, d2)


def _fixed_step_reference(kern, tab, y0, h, n_steps):
    """DOP853 with a fixed step in NumPy, on the reference (Cholesky) right-hand side.

    The same step times as the compiled loop takes with ``state = [0, h]`` and ``max_step = h``
    (``t_new = t + h``, stages at ``t + c_s (t_new - t)``, the last one at ``t_new``).
    """
    lt = tab.loop_arrays()
    s = lt.n_stages
    t, y = 0.0, y0.copy()
    K = np.zeros((s + 1, y.size))
    out = [y.copy()]
    for _ in range(n_steps):
        t_new = t + h
        hh = t_new - t
        K[0] = kern.rhs(t, y, reference=True)
        for j in range(1, s + 1):
            ts = t_new if j == s else t + lt.c[j] * hh
            K[j] = kern.rhs(ts, y + hh * (lt.A[j, :j] @ K[:j]), reference=True)
        y = y + hh * (lt.A[s, :s] @ K[:s])
        t = t_new
        out.append(y.copy())
    return np.array(out)


@pytest.mark.parametrize("method", ["DOP853", "RKF45"])
def test_fast_loop_equals_previous_kernel_at_the_same_steps(method):
    """The compiled loop with the closed-form solve keeps the tip within 1e-12 (relative) of
    the previous kernel (Cholesky solve, loop sums as before) taking the same steps.

    Set 2 of Table 4.1 (internal-resonance controller, K_dp = K_dq = 0.3) on the moving cart,
    1500 steps of h = 0.02 (forced: max_step = h and a tolerance every step passes).
    """
    from beamcart.model.kernel import make_kernel
    from beamcart.solvers.loop import rk_run
    from beamcart.solvers.options import LoopOptions, LoopWork
    from beamcart.solvers.tableaux import TABLEAUX

    system = bc.System(m=1.0, omega_p=24.0, omega_q=20.0)
    motion = bc.Trapezoid()
    ctl = bc.InternalResonanceController(kdp=0.3, kdq=0.3)
    kern = make_kernel(system, motion, ctl.schedule(system, motion, 400.0), 0.3, 0.3)
    y0 = bc.Initial(tip=0.1, p=1e-5, q=1e-5).state(system)
    h, n_steps = 0.02, 1500
    tab = TABLEAUX[method]
    lt = tab.loop_arrays()
    opts = LoopOptions(rtol=0.1, atol=1.0, max_step=h, h_floor=1e-13, y_limit=1e3, max_steps=10**6)
    lw = LoopWork.for_tableau(lt, y0.size)
    y, f = y0.copy(), kern.rhs(0.0, y0)
    state = np.array([0.0, h])
    counters = np.array([0, 0, 0, 0, 0], dtype=np.int64)
    fast = [y.copy()]
    t_out, y_out = np.zeros(0), np.zeros((0, y0.size))
    for _ in range(n_steps):  # pause after every step to read the state
        counters[4] = counters[1] + 1
        code = rk_run(lt, opts, kern.data, kern.work, lw, state, y, f, 1e9, 1e9, t_out, y_out,
                      counters, kern.exact)  # fmt: skip
        assert code == 0
        fast.append(y.copy())
    assert counters[3] == 0 and state[0] == pytest.approx(h * n_steps, rel=1e-12)
    ref = _fixed_step_reference(kern, tab, y0, h, n_steps)
    tipv = kern.data.tip
    tip_fast, tip_ref = np.array(fast)[:, 2:6] @ tipv, ref[:, 2:6] @ tipv
    dev = np.max(np.abs(tip_fast - tip_ref)) / np.max(np.abs(tip_ref))
    assert dev < 1e-12, dev
    assert_allclose(np.array(fast), ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
