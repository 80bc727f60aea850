"""System parameters and the SI converter (thesis eq. 2.1)."""

import dataclasses
import math

import pytest
from numpy.testing import assert_allclose

from beamcart import Physical, System


def test_defaults_and_replace():
    s = System()
    assert (s.m, s.n_modes, s.formulation) == (1.0, 4, "lagrangian")
    s2 = dataclasses.replace(s, m=0.1)
    assert s2.m == 0.1 and s.m == 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.m = 2.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"m": 0.0}, r"m = 0.0 is outside the allowed range \(0"),
        ({"m": float("nan")}, "m must be finite"),
        ({"omega_p": -1.0}, "omega_p"),
        ({"omega_q": "3"}, "omega_q must be a real number"),
        ({"n_modes": 0}, r"n_modes = 0 must be an integer in \[1, 16\]"),
        ({"n_modes": 4.0}, "n_modes"),
        ({"formulation": "newton"}, "formulation = 'newton' is not one of"),
        ({"p_e": 2.0}, "p_e"),
    ],
)
def test_validation_names_field_and_range(kw, match):
    with pytest.raises(ValueError, match=match):
        System(**kw)


def test_si_conversion():
    # steel strip: l = 2 m, 50 x 5 mm, rho = 7850, E = 210 GPa; a 3.925 kg mass (= beam mass)
    l, b, h = 2.0, 0.05, 0.005
    A, I = b * h, b * h**3 / 12
    phys = Physical(
        length=l,
        area=A,
        density=7850.0,
        inertia=I,
        modulus=210e9,
        mass=3.925,
        k_p=1000.0,
        k_q=500.0,
        p_e=0.01,
    )
    sc = phys.scales()
    tau = math.sqrt(7850 * A * l**4 / (210e9 * I))  # eq. (2.1)
    assert_allclose(sc.time, tau, rtol=1e-14)
    s = phys.to_system()
    assert_allclose(s.m, 3.925 / (7850 * A * l), rtol=1e-14)
    # omega_p^2 = k_p rho A l^4 / (m E I)
    assert_allclose(s.omega_p**2, 1000.0 * 7850 * A * l**4 / (3.925 * 210e9 * I), rtol=1e-13)
    assert_allclose(s.p_e, 0.005)
    # frequencies back to SI: the nondimensional omega_p is sqrt(k/m) in rad/s
    assert_allclose(sc.frequency_to_si(s.omega_p), math.sqrt(1000 / 3.925), rtol=1e-13)
    assert_allclose(sc.time_from_si(sc.time_to_si(123.0)), 123.0)
    # first bare-beam frequency k_1^2 = 3.516 -> 3.516 / tau rad/s (Euler-Bernoulli)
    assert_allclose(
        sc.frequency_to_si(1.875104068711961**2),
        1.875104068711961**2 * math.sqrt(210e9 * I / (7850 * A)) / l**2,
        rtol=1e-13,
    )


def test_physical_validation():
    with pytest.raises(ValueError, match="modulus"):
        Physical(length=1, area=1, density=1, inertia=1, modulus=-1, mass=1, k_p=1, k_q=1)


def test_physical_values_that_overflow_are_a_valueerror():
    import pytest

    tiny = dict(length=1e-300, area=1e-300, density=1.0, inertia=1e-300, modulus=1.0, mass=1.0,
                k_p=1.0, k_q=1.0)  # fmt: skip
    with pytest.raises(ValueError, match="no finite time or mass scale"):
        Physical(**tiny).to_system()
    huge = dict(tiny, length=1e200, area=1e200, density=1e200)
    with pytest.raises(ValueError, match="no finite time or mass scale"):
        Physical(**huge).scales()


def test_supports_names_each_end_of_every_boundary():
    from beamcart.model.params import BOUNDARIES, supports

    ends = {b: supports(b) for b in BOUNDARIES}
    assert ends["clamped-free"] == ("clamped", "free")
    assert ends["pinned-pinned"] == ("pinned", "pinned")
    # the tip moves (the plots and the animation show it) for the cantilever only
    assert [b for b, (_, right) in ends.items() if right == "free"] == ["clamped-free"]
    with pytest.raises(ValueError, match="boundary"):
        supports("free-clamped")


def _bad_trapezoid_file():
    from beamcart.io.config import parse_config

    return parse_config({"system": {"m": 1.0}, "motion": {"kind": "trapezoid", "t1": 100.0,
                         "t2": 50.0, "t3": 400.0}})  # fmt: skip


def _fit_tone_band():
    import numpy as np

    from beamcart.control.estimate import fit_tone

    fit_tone(np.sin(0.3 * np.arange(64.0)), band=(0.5, 0.2))


def _frames_start():
    import numpy as np

    from beamcart.viz.animate import frame_times

    frame_times(np.linspace(0.0, 10.0, 101), start=12.0)


def _resample_dt():
    import numpy as np

    from beamcart.analysis.spectral import resample

    t = np.linspace(0.0, 1.0, 11)
    resample(t, t, 5.0)


def _slowflow_sample_dt():
    from beamcart import Initial, Stationary
    from beamcart.analysis.slowflow import solve

    solve(System(), Stationary(0.9), Initial(tip=1e-3, p=0.0, q=0.0), t_end=10.0, sample_dt=20.0)


def _kq_too_stiff():
    from beamcart import ConstantGains, Trapezoid, simulate

    simulate(System(omega_q=8.0), Trapezoid(), t_end=1.0, controller=ConstantGains(kq=100.0))


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: __import__("beamcart").Trapezoid(t1=100.0, t2=50.0),
         r"motion.t2 = 50.0 is outside the allowed range \[100, inf\] \(the lower bound is "
         r"motion.t1\)"),
        (lambda: __import__("beamcart").Trapezoid(t1=100.0, t2=300.0, t3=200.0),
         r"motion.t3 = 200.0 is outside the allowed range \(300, inf\] \(the lower bound is "
         r"motion.t2\)"),
        (_bad_trapezoid_file, r"\[motion\] t2 = 50.0 is outside the allowed range \[100, inf\] "
                              r"\(the lower bound is motion.t1\)"),
        (_fit_tone_band, r"band\[1\] = 0.2 .* \(the lower bound is band\[0\]\)"),
        (_frames_start, r"start = 12.0 .* \(the upper bound is the last sample time of the run\)"),
        (_resample_dt, r"dt = 5.0 .* \(the upper bound is the length of the record\)"),
        (_slowflow_sample_dt, r"sample_dt = 20.0 .* \(the upper bound is t_end\)"),
        (_kq_too_stiff, r"it must be < omega_q\^2 = 64"),
    ],
)  # fmt: skip
def test_a_bound_set_by_another_field_is_named(make, match):
    """Issue #23 item 5: a range whose bound comes from another field says which field."""
    with pytest.raises(ValueError, match=match):
        make()
