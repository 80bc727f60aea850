"""Cart motion profiles (thesis Figs. 3.1, 3.5, 4.1)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from beamcart import ConstantDeceleration, Stationary, Tabulated, Trapezoid, from_callable
from beamcart.model.motion import motion_from_dict


def test_trapezoid_defaults():
    m = Trapezoid()
    s, v, a = m(np.array([0.0, 100.0, 200.0, 300.0, 400.0, 500.0]))
    assert_allclose(v[2], 1 / 300, rtol=1e-14)  # SYSTEM.md sec. 3: cruise speed 1/300
    assert_allclose(s[[0, -2, -1]], [0.0, 1.0, 1.0], atol=1e-14)
    assert_allclose(v[[0, -2, -1]], 0.0, atol=1e-15)
    assert_allclose(a[-1], 0.0)
    assert m.ends_at_rest()


def test_trapezoid_derivatives_are_consistent():
    m = Trapezoid(s0=0.2, s1=0.9, t1=30, t2=60, t3=150)
    t = np.linspace(0.5, 149.5, 3000)
    _s, v, a = m(t)
    dt = 1e-4
    assert_allclose((m.position(t + dt) - m.position(t - dt)) / (2 * dt), v, atol=1e-8)
    inner = (np.abs(t - 30) > 1e-2) & (np.abs(t - 60) > 1e-2)
    assert_allclose(((m.speed(t + dt) - m.speed(t - dt)) / (2 * dt))[inner], a[inner], atol=1e-8)


def test_constant_deceleration_range_of_fig_3_6():
    # thesis sec. 3.2: T from 7 to 407 gives s'' from -0.0408 to -0.000012074
    assert_allclose(ConstantDeceleration(T=7).deceleration, -0.0408, rtol=1e-3)
    assert_allclose(ConstantDeceleration(T=407).deceleration, -0.000012074, rtol=1e-4)
    m = ConstantDeceleration(T=50)
    s, v, a = m(np.array([0.0, 50.0]))
    assert_allclose(s, [0, 1], atol=1e-14)
    assert_allclose(v[1], 0, atol=1e-14)
    assert_allclose(a[0], -2 / 50**2)


def test_stationary_and_hold():
    m = Stationary(0.3)
    assert m(123.0) == (0.3, 0.0, 0.0)


def test_tabulated_and_callable():
    fun = lambda t: 0.5 - 0.5 * np.cos(np.pi * t / 100)  # noqa: E731
    m = from_callable(fun, 100.0, num=401, bc="not-a-knot")
    t = np.linspace(0, 100, 77)
    assert_allclose(m.position(t), fun(t), atol=1e-8)
    assert_allclose(m.speed(t), 0.5 * np.pi / 100 * np.sin(np.pi * t / 100), atol=1e-7)
    back = motion_from_dict(m.to_dict())
    assert_allclose(back.position(t), m.position(t))


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Trapezoid(t1=200, t2=100), "motion.t2"),
        (lambda: Trapezoid(t1=0), "motion.t1"),
        (lambda: Trapezoid(s1=1.5), "motion.s1"),
        (lambda: Stationary(-0.1), "motion.s"),
        (lambda: ConstantDeceleration(T=-1), "motion.T"),
        (lambda: Tabulated(t=(0, 1, 2, 3), s=(0, 0.5, 1.2, 1.0)), "leaves the beam"),
        (lambda: Tabulated(t=(0, 2, 1, 3), s=(0, 0.1, 0.2, 0.3)), "strictly increasing"),
        (lambda: Tabulated(t=(0, 1), s=(0, 1)), ">= 4"),
        (lambda: motion_from_dict({"kind": "zigzag"}), "motion.kind"),
    ],
)
def test_bad_profiles(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_overshooting_spline_is_caught():
    # every sample lies in [0, 1] but the spline between them leaves the beam
    with pytest.raises(ValueError, match="leaves the beam"):
        Tabulated(t=(0, 1, 2, 3, 4), s=(0, 1, 1, 0, 0), bc="natural")


def test_from_callable_accepts_scalar_only_functions_and_reports_failures():
    import math

    m = from_callable(lambda t: 0.5 + 0.1 * math.sin(t), 10.0, num=50)  # math.sin: scalars only
    assert abs(m.position(3.0) - (0.5 + 0.1 * math.sin(3.0))) < 1e-4
    with pytest.raises(ValueError, match="the motion callable failed"):
        from_callable(lambda t: {}["x"], 10.0)
