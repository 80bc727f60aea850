"""Equations of motion: SymPy derivation, printed equations, energy balance (thesis ch. 2-3)."""

from functools import cache

import numpy as np
import pytest
import sympy as sp
from _modelcheck import integrate_with_work, moving_profile
from numpy.testing import assert_allclose

from beamcart import ConstantGains, Stationary, System, Trapezoid
from beamcart.model.basis import cantilever
from beamcart.model.kernel import make_kernel


@cache
def _lagrange_equations(n: int):
    """Lagrange equations of the discretised Lagrangian (2.11)-(2.13), with feedback forces.

    The mode shapes enter as the printed closed form (2.33) in ``x``, evaluated at ``x = s(t)``,
    so SymPy differentiates through s(t) itself and the check is independent of the kernel's
    stable form. Returns a lambdified function of the numeric inputs -> (M, f) with M x'' = f.
    """
    t = sp.symbols("t")
    m, wp2, wq2, pe, qe, Kp, Kq, Kdp, Kdq = sp.symbols("m wp2 wq2 pe qe Kp Kq Kdp Kdq")
    s = sp.Function("s")(t)
    p = sp.Function("p")(t)
    q = sp.Function("q")(t)
    a = [sp.Function(f"a{i}")(t) for i in range(n)]
    x = sp.symbols("x")
    ks = [sp.Float(k, 30) for k in cantilever(n).k]
    F = []
    for k in ks:
        sig = (sp.cos(k) + sp.cosh(k)) / (sp.sin(k) + sp.sinh(k))
        F.append(sp.cosh(k * x) - sp.cos(k * x) - sig * (sp.sinh(k * x) - sp.sin(k * x)))
    phi = [Fi.subs(x, s) for Fi in F]
    dphi = [sp.diff(Fi, x).subs(x, s) for Fi in F]
    vt = sum(a[i].diff(t) * phi[i] for i in range(n))  # dv/dt at fixed x, at x = s
    th = sum(a[i] * dphi[i] for i in range(n))  # v' at x = s
    sd, pd, qd = s.diff(t), p.diff(t), q.diff(t)
    # eq. (2.11): kinetic energy of the mass; (2.8), (2.6): beam (M = I, K = diag k^4)
    Tm = (
        m * ((pd + vt * th) * sd + vt * th * pd + vt * qd + vt**2 / 2)
        + m * (sd**2 + pd**2 + qd**2) / 2
    )
    Tb = sum(ai.diff(t) ** 2 for ai in a) / 2
    U = sum(ks[i] ** 4 * a[i] ** 2 for i in range(n)) / 2
    Vm = m * wp2 * (p - pe) ** 2 / 2 + m * wq2 * (q - qe) ** 2 / 2  # (2.12)
    L = Tb + Tm - U - Vm
    coords = [p, q, *a]
    # generalised forces of the feedback (sec. 3.3): K_p(p - p_e) - K_dp p' (mass-weighted)
    Q = [m * (Kp * (p - pe) - Kdp * pd), m * (Kq * (q - qe) - Kdq * qd)] + [0] * n
    eqs = [sp.diff(sp.diff(L, c.diff(t)), t) - sp.diff(L, c) - Q[j] for j, c in enumerate(coords)]

    X = sp.symbols(f"X0:{n + 2}")
    V = sp.symbols(f"V0:{n + 2}")
    Acc = sp.symbols(f"A0:{n + 2}")
    S, Sd, Sdd = sp.symbols("S Sd Sdd")
    subs = [(c.diff(t, 2), Acc[j]) for j, c in enumerate(coords)]
    subs += [(s.diff(t, 2), Sdd)]
    subs += [(c.diff(t), V[j]) for j, c in enumerate(coords)]
    subs += [(s.diff(t), Sd)]
    subs += [(c, X[j]) for j, c in enumerate(coords)]
    subs += [(s, S)]
    out = [e.doit().subs(subs) for e in eqs]
    args = [m, wp2, wq2, pe, qe, Kp, Kq, Kdp, Kdq, S, Sd, Sdd, *X, *V]
    leftover = set().union(*(e.free_symbols for e in out)) - set(args) - set(Acc)
    assert not leftover, leftover
    Mmat = sp.Matrix([[sp.diff(e, A) for A in Acc] for e in out])
    rhs = sp.Matrix([-e.subs(dict.fromkeys(Acc, 0)) for e in out])
    return sp.lambdify(args, (Mmat, rhs), "numpy")


@pytest.mark.parametrize("n", [1, 2, 3])
def test_lagrangian_kernel_matches_sympy_derivation(n):
    fun = _lagrange_equations(n)
    rng = np.random.default_rng(20261213 + n)
    motion = moving_profile()
    for _ in range(6):
        sysm = System(
            m=rng.uniform(0.05, 2.0),
            omega_p=rng.uniform(0.5, 8),
            omega_q=rng.uniform(0.5, 8),
            p_e=rng.uniform(-0.1, 0.1),
            q_e=rng.uniform(-0.1, 0.1),
            n_modes=n,
        )
        gains = ConstantGains(
            kp=rng.uniform(-0.2, 0.2),
            kq=rng.uniform(-0.2, 0.2),
            kdp=rng.uniform(0, 1),
            kdq=rng.uniform(0, 1),
        )
        kern = make_kernel(sysm, motion, gains.schedule(sysm, motion, 20.0), gains.kdp, gains.kdq)
        t = rng.uniform(1.0, 19.0)
        # states well inside the region where M is positive definite (m th^2 |phi|^2 < 1)
        y = rng.normal(scale=0.02, size=2 * (n + 2))
        s, sd, sdd = motion(t)
        assert abs(sd) > 1e-3 and abs(sdd) > 1e-4
        Msym, fsym = fun(
            sysm.m,
            sysm.omega_p**2,
            sysm.omega_q**2,
            sysm.p_e,
            sysm.q_e,
            gains.kp,
            gains.kq,
            gains.kdp,
            gains.kdq,
            s,
            sd,
            sdd,
            *y,
        )
        Msym = np.array(Msym, dtype=float)
        acc_sym = np.linalg.solve(Msym, np.array(fsym, dtype=float).ravel())
        assert_allclose(kern.mass_matrix(t, y), Msym, rtol=1e-12, atol=1e-12)
        acc = kern.accelerations(t, y)
        assert_allclose(acc, acc_sym, rtol=1e-10, atol=1e-10 * np.max(np.abs(acc_sym)))


def _printed_thesis_accelerations(sysm, gains, motion, t, y):
    """Eqs. (3.7)-(3.9) transcribed term by term in index notation, numerically.

    With the typo fixed that SYSTEM.md sec. 9 lists: (3.7)/(3.8) act on (p - p_e), (q - q_e).
    """
    n = sysm.n_modes
    b = cantilever(n)
    s, sd, sdd = motion(t)
    f, f1, f2 = b.eval(s, 0), b.eval(s, 1), b.eval(s, 2)
    al, ald = y[2 : n + 2], y[n + 4 :]
    p, q, pd, qd = y[0], y[1], y[n + 2], y[n + 3]
    m = sysm.m
    # unknowns X = (pdd, qdd, add): linear system A X = r, row by row as printed
    A = np.zeros((n + 2, n + 2))
    r = np.zeros(n + 2)
    # (3.7): pdd + Kdp pd + sdd + (wp^2 - Kp)(p - pe)
    #        + sd [phi_i phi_j'' + phi_i' phi_j'] ad_i a_j + [phi_i phi_j'] (ad_i ad_j + add_i a_j)
    A[0, 0] = 1.0
    A[0, 2:] = np.outer(f, f1) @ al  # coefficient of add_i: sum_j phi_i phi_j' a_j
    r[0] = -(
        gains.kdp * pd
        + sdd
        + (sysm.omega_p**2 - gains.kp) * (p - sysm.p_e)
        + sd * ald @ (np.outer(f, f2) + np.outer(f1, f1)) @ al
        + ald @ np.outer(f, f1) @ ald
    )
    # (3.8): qdd + Kdq qd + (wq^2 - Kq)(q - qe) + sd phi_i' ad_i + phi_i add_i
    A[1, 1] = 1.0
    A[1, 2:] = f
    r[1] = -(gains.kdq * qd + (sysm.omega_q**2 - gains.kq) * (q - sysm.q_e) + sd * f1 @ ald)
    # (3.9): m{[phi_i phi_j] add_j + qdd phi_i + [phi_i phi_j'] ((pdd + sdd) a_j + (2 sd + pd) ad_j)
    #         + (sd pd + sd^2) [phi_i phi_j''] a_j} + [M] add + [K] a = 0
    PP = np.outer(f, f)
    P1 = np.outer(f, f1)
    P2 = np.outer(f, f2)
    A[2:, 2:] = m * PP + b.mass_matrix()
    A[2:, 1] = m * f
    A[2:, 0] = m * P1 @ al
    r[2:] = -(
        m * (sdd * P1 @ al + (2 * sd + pd) * P1 @ ald + (sd * pd + sd**2) * P2 @ al)
        + b.stiffness_matrix() @ al
    )
    return np.linalg.solve(A, r)


def test_thesis_kernel_matches_printed_equations():
    rng = np.random.default_rng(7)
    motion = moving_profile()
    for n in (1, 2, 4):
        for _ in range(5):
            sysm = System(
                m=rng.uniform(0.05, 2.0),
                omega_p=rng.uniform(0.5, 8),
                omega_q=rng.uniform(0.5, 8),
                p_e=0.03,
                q_e=-0.02,
                n_modes=n,
                formulation="thesis",
            )
            gains = ConstantGains(kp=0.1, kq=-0.1, kdp=0.3, kdq=0.9)
            kern = make_kernel(sysm, motion, gains.schedule(sysm, motion, 20), gains.kdp, gains.kdq)
            t = rng.uniform(1, 19)
            y = rng.normal(scale=0.02, size=2 * (n + 2))  # inside the well-posed region
            ref = _printed_thesis_accelerations(sysm, gains, motion, t, y)
            assert_allclose(
                kern.accelerations(t, y), ref, rtol=1e-11, atol=1e-11 * np.max(np.abs(ref))
            )


def test_formulations_differ_only_by_slope_variation_terms():
    # SYSTEM.md sec. 4: beam row i gains m phi_i'(s) [s'(s' + p') th - p' vt + s' q']
    motion = moving_profile()
    sysl = System(m=0.7, n_modes=3)
    syst = System(m=0.7, n_modes=3, formulation="thesis")
    kl, kt = make_kernel(sysl, motion), make_kernel(syst, motion)
    rng = np.random.default_rng(3)
    y = rng.normal(scale=0.1, size=10)
    t = 7.3
    s, sd, _ = motion(t)
    b = cantilever(3)
    f, f1 = b.eval(s, 0), b.eval(s, 1)
    th, vt = f1 @ y[2:5], f @ y[7:10]
    extra = np.zeros(5)
    extra[2:] = -0.7 * f1 * (sd * (sd + y[5]) * th - y[5] * vt + sd * y[6])
    M = kl.mass_matrix(t, y)
    assert_allclose(M @ (kl.accelerations(t, y) - kt.accelerations(t, y)), extra, atol=1e-12)


# --------------------------------------------------------------------------- energy


@pytest.mark.parametrize("n", [1, 4, 8])
@pytest.mark.parametrize("tip", [1e-3, 0.1, 0.25])
def test_lagrangian_conserves_energy_with_cart_at_rest(n, tip):
    from beamcart import Initial, simulate

    sysm = System(m=1.0, omega_p=3.0, omega_q=1.7, n_modes=n)
    r = simulate(
        sysm,
        Stationary(0.8),
        Initial(tip=tip, p=0.02, q=0.05),
        t_end=100,
        rtol=1e-12,
        atol=1e-15,
        sample_dt=0.05,
    )
    E = r.energy
    drift = np.max(np.abs(E - E[0])) / E[0]
    assert r.complete
    assert drift < 1e-8, drift


def test_thesis_formulation_does_not_conserve_energy():
    """Documents the finding of docs/model.md: the printed (2.32) leaks energy at rest.

    With the cart at rest at s = 0.8, m = 1, tip 0.1, p0 = 0.02, q0 = 0.05, 4 modes, the printed
    equations change E by tens of percent within 100 time units (measured 0.1-0.4), while the
    Lagrangian formulation holds it to 1e-13 (test above).
    """
    from beamcart import Initial, simulate

    sysm = System(m=1.0, omega_p=3.0, omega_q=1.7, n_modes=4, formulation="thesis")
    r = simulate(
        sysm,
        Stationary(0.8),
        Initial(tip=0.1, p=0.02, q=0.05),
        t_end=100,
        rtol=1e-12,
        atol=1e-15,
        sample_dt=0.05,
    )
    drift = np.max(np.abs(r.energy - r.energy[0])) / r.energy[0]
    assert drift > 1e-2, drift


@pytest.mark.parametrize("formulation_gains", [(None, 0.0), ((0.5, 0.4), 0.3)])
def test_energy_change_equals_work_of_drive_and_control(formulation_gains):
    gains_kp_kq, kd = formulation_gains
    sysm = System(m=1.0, omega_p=3.0, omega_q=1.7, n_modes=4)
    # fast traverse so the drive does visible work
    motion = Trapezoid(t1=5, t2=10, t3=20)
    g = ConstantGains(*(gains_kp_kq or (0.0, 0.0)), kdp=kd, kdq=kd)
    kern = make_kernel(sysm, motion, g.schedule(sysm, motion, 25), g.kdp, g.kdq)
    from beamcart import Initial

    y0 = Initial(tip=0.1, p=0.02, q=0.05).state(sysm)
    E, W = integrate_with_work(kern, y0, 25.0)
    assert np.max(np.abs(E - E[0])) > 1e-4  # the energy really changes
    assert_allclose(E - E[0], W, atol=1e-9 * E[0])


@pytest.mark.slow
@pytest.mark.parametrize("n", [12, 16])
def test_energy_conserved_with_many_modes(n):
    # slow: mode 16 has frequency k^2 ~ 2400, so the steps are short. Small amplitude keeps the
    # state inside the well-posed region m th^2 |phi|^2 < 1 (docs/model.md), |phi(0.5)|^2 < 4 n.
    from beamcart import Initial, simulate

    sysm = System(m=1.0, omega_p=3.0, omega_q=1.7, n_modes=n)
    r = simulate(
        sysm,
        Stationary(0.5),
        Initial(tip=0.01, p=0.002, q=0.005),
        t_end=100,
        rtol=1e-12,
        atol=1e-15,
        sample_dt=0.05,
    )
    assert r.complete
    assert np.max(np.abs(r.energy - r.energy[0])) / r.energy[0] < 1e-8


@pytest.mark.parametrize("formulation", ["lagrangian", "thesis"])
def test_closed_form_solve_equals_cholesky(formulation):
    """The Sherman-Morrison solve (docs/model.md) equals the reference Cholesky solve to 1e-13.

    Random systems, gains, times and states, n = 1..8, with ``d = 1 - m th^2 |phi|^2`` spread
    over (0.05, 1) (the rounding of both solves grows like 1/d); the clamped-free basis in
    closed form and a tabulated one (the same modes through the other branch of the kernel).
    """
    rng = np.random.default_rng(141)
    motion = moving_profile()
    worst = 0.0
    for n in range(1, 9):
        for tabulated in (False, True):
            basis = cantilever(n)
            sysm = System(
                m=rng.uniform(0.05, 2.0),
                omega_p=rng.uniform(0.5, 30),
                omega_q=rng.uniform(0.5, 30),
                p_e=rng.uniform(-0.1, 0.1),
                q_e=rng.uniform(-0.1, 0.1),
                n_modes=n,
                formulation=formulation,
            )
            g = ConstantGains(kp=0.1, kq=-0.2, kdp=0.3, kdq=0.7)
            sched = g.schedule(sysm, motion, 20.0)
            kern = make_kernel(
                sysm, motion, sched, g.kdp, g.kdq, basis=_Relabel(basis) if tabulated else None
            )
            for _ in range(8):
                t = rng.uniform(0.0, 20.0)
                y = rng.normal(scale=0.05, size=2 * (n + 2))
                s = motion(t)[0]
                phi, dphi = basis.eval(s, 0), basis.eval(s, 1)
                # scale alpha so that m th^2 |phi|^2 = 1 - d with d drawn in (0.05, 1)
                th = dphi @ y[2 : 2 + n]
                target = np.sqrt((1.0 - rng.uniform(0.05, 1.0)) / (sysm.m * (phi @ phi)))
                if abs(th) > 1e-12:
                    y[2 : 2 + n] *= target / abs(th)
                ref = kern.rhs(t, y, reference=True)
                new = kern.rhs(t, y)
                scale = np.max(np.abs(ref[n + 2 :]))
                worst = max(worst, float(np.max(np.abs(new - ref)[n + 2 :])) / scale)
                assert_allclose(new, ref, rtol=1e-13, atol=1e-13 * scale)
    assert worst > 0.0  # the two solves are different arithmetic (this is not one code path)


def test_closed_form_and_cholesky_refuse_the_same_states():
    """Past ``m th^2 |phi|^2 = 1`` both solves report the mass matrix as not positive definite."""
    sysm = System(m=1.0, n_modes=4)
    kern = make_kernel(sysm, Stationary(1.0))
    phi, dphi = cantilever(4).eval(1.0, 0), cantilever(4).eval(1.0, 1)
    for ratio, ok in ((0.9, True), (0.999, True), (1.001, False), (2.0, False)):
        y = np.zeros(12)
        y[2] = 1.0
        th = dphi[0]
        y[2] *= np.sqrt(ratio / (sysm.m * (phi @ phi))) / abs(th)
        for reference in (False, True):
            if ok:
                kern.rhs(0.0, y, reference=reference)
            else:
                with pytest.raises(FloatingPointError, match="positive definite"):
                    kern.rhs(0.0, y, reference=reference)


class _Relabel:
    """A clamped-free basis seen as a user basis: the kernel tabulates it."""

    def __init__(self, basis):
        self.b = basis
        self.n = basis.n

    def eval(self, x, derivative=0):
        return self.b.eval(x, derivative)

    def stiffness(self):
        return self.b.stiffness()


@pytest.mark.parametrize(
    "kind", ["lagrangian", "thesis", "large_amplitude", "rigid_mass", "force", "tabulated"]
)
def test_diagnostics_equal_the_per_sample_routines(kind):
    """``Kernel.diagnostics`` (one compiled pass without reference counts over all samples)
    gives, bit for bit, what the per-sample routines give: ``energy_parts_into``,
    ``power_parts``, ``frame`` (cart, gains, modes at s) and the tip and under-cart deflections
    summed in the same order, for every formulation, load and both branches of the basis.
    """
    from beamcart.model.kernel import DIAG_COLUMNS, energy_parts_into, frame, power_parts

    rng = np.random.default_rng(1414)
    n = 4
    form = kind if kind in ("lagrangian", "thesis", "large_amplitude") else "lagrangian"
    load = kind if kind in ("rigid_mass", "force") else "spring_mass"
    sysm = System(
        m=0.6, omega_p=7.0, omega_q=5.0, p_e=0.01, q_e=-0.02, n_modes=n, formulation=form,
        load=load, gravity=0.4,
    )  # fmt: skip
    motion = moving_profile()
    g = ConstantGains(kp=0.1, kq=-0.2, kdp=0.3, kdq=0.7)
    basis = _Relabel(cantilever(n)) if kind == "tabulated" else None
    kern = make_kernel(sysm, motion, g.schedule(sysm, motion, 20.0), g.kdp, g.kdq, basis=basis)
    ts = np.sort(rng.uniform(0.0, 20.0, size=25))
    ys = rng.normal(scale=0.02, size=(ts.size, 2 * (n + 2)))
    diag = kern.diagnostics(ts, ys)
    assert diag.shape == (ts.size, len(DIAG_COLUMNS))
    d, w = kern.data, kern.work
    e, pw = np.empty(4), np.empty(2)
    for a in range(ts.size):
        y = ys[a]
        energy_parts_into(ts[a], y, d, w, e, kern.exact)
        power_parts(ts[a], y, d, w, pw, kern.exact)
        frame(ts[a], y, d, w)
        vtip = vcart = 0.0
        for i in range(n):
            vtip += d.tip[i] * y[2 + i]
            vcart += w.ph[0, i] * y[2 + i]
        want = [*e, *pw, w.ev[0, 0], w.ev[1, 0], vtip, vcart, *w.gv[0, :4]]
        np.testing.assert_array_equal(diag[a], np.array(want), err_msg=f"{kind}, sample {a}")
