"""Beam signals at arbitrary points (Result.deflection/slope/moment/shear) and ConstantSpeed."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import beamcart as bc
from beamcart.model.basis import basis_for, beam_field, make_basis


def _static_point_load(a, x):
    """Simply supported beam, unit load at x = a (EI = L = 1): v, v'', v''' at x.

    Roark's Formulas for Stress and Strain (7th ed.), Table 8.1 case 1e (simply supported,
    intermediate concentrated load): for x <= a, v = P b x (L^2 - b^2 - x^2) / (6 L EI), b = L - a,
    so v'' = -P b x / L, v''' = -P b / L; mirrored for x > a.
    """
    if x <= a:
        b = 1.0 - a
        return b * x * (1 - b * b - x * x) / 6, -b * x, -b
    xx = 1.0 - x
    return a * xx * (1 - a * a - xx * xx) / 6, -a * xx, a


@pytest.mark.parametrize("x", [0.5, 0.8])
def test_static_point_load_on_sines_converges_to_roark(x):
    a = 0.3
    err = {}
    for n in (100, 1000):
        b = make_basis("pinned-pinned", n)
        alpha = (b.values(a) / b.k**4)[None]  # static modal solution k_i^4 alpha_i = phi_i(a)
        v, m, V = (float(beam_field(b, alpha, x, d)[0]) for d in (0, 2, 3))
        err[n] = np.abs(np.array([v, m, V]) - _static_point_load(a, x))
    # deflection converges as n^-3 and moment as n^-2 (odd terms); shear only as n^-1
    assert err[1000][0] < 1e-15
    assert err[1000][1] < 1e-9
    assert err[1000][2] < 1e-3
    assert 8.0 < err[100][2] / err[1000][2] < 12.0  # the n^-1 rate of the shear series


def test_static_tip_load_on_cantilever():
    # v = P x^2 (3 - x) / 6 (Roark Table 8.1 case 1a, EI = L = 1): M = v'' = 1 - x at 16 modes
    b = make_basis("clamped-free", 16)
    alpha = (b.values(1.0) / b.k**4)[None]
    for x in (0.25, 0.5, 1.0):
        assert abs(beam_field(b, alpha, x, 0)[0] - x * x * (3 - x) / 6) < 5e-6
    for x in (0.0, 0.5):
        assert abs(beam_field(b, alpha, x, 2)[0] - (1 - x)) < 1e-3


@pytest.mark.parametrize("kind", ["clamped-free", "pinned-pinned", "clamped-clamped"])
def test_point_signals_of_a_run_are_consistent(kind):
    system = bc.System(m=0.5, n_modes=6, boundary=kind)
    r = bc.simulate(
        system, bc.Trapezoid(t1=2, t2=4, t3=6), initial=bc.Initial(tip=0.01, at=0.5), t_end=6.0
    )
    assert_allclose(r.deflection(1.0), r.tip, rtol=0, atol=1e-15)
    # derivatives in x by central differences (h = 1e-4: error h^2 k^2 / 6 ~ 1e-6 relative)
    h = 1e-4
    x = 0.37
    for lower, upper in (
        (r.deflection, r.slope),
        (r.slope, r.moment),
        (r.moment, r.shear),
    ):
        fd = (lower(x + h) - lower(x - h)) / (2 * h)
        exact = upper(x)
        assert np.max(np.abs(fd - exact)) < 1e-5 * np.max(np.abs(exact))
    # boundary conditions of the run's beam: free end -> M = V = 0; pinned -> v = M = 0
    scale = np.max(np.abs(r.alpha))
    if kind == "clamped-free":
        assert np.max(np.abs(r.moment(1.0))) < 1e-10 * scale
        assert np.max(np.abs(r.shear(1.0))) < 1e-9 * scale
    if kind == "pinned-pinned":
        assert np.max(np.abs(r.moment(0.0))) < 1e-12 * scale
        assert np.max(np.abs(r.deflection(1.0))) < 1e-14 * scale


def test_point_signals_check_their_inputs():
    r = bc.simulate(bc.System(n_modes=2), bc.Stationary(0.5), t_end=1.0)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        r.deflection(1.5)
    with pytest.raises(ValueError, match="must be a real position"):
        r.moment([0.5])
    with pytest.raises(ValueError, match="basis has 4 modes but the run has 2"):
        r.deflection(0.5, basis=basis_for(bc.System()))

    class User:
        n = 2

        def eval(self, x, derivative=0):
            return make_basis("clamped-free", 2).eval(x, derivative)

        def stiffness(self):
            return make_basis("clamped-free", 2).stiffness()

    assert_allclose(r.slope(0.5, basis=User()), r.slope(0.5))
    with pytest.raises(ValueError, match="third derivative"):
        r.shear(0.5, basis=User())


# ------------------------------------------------------------------------ ConstantSpeed
def test_constant_speed_profile():
    m = bc.ConstantSpeed(s0=0.2, s1=0.9, T=7.0)
    s, sd, sdd = m(np.array([0.0, 3.5, 7.0]))
    assert_allclose(s, [0.2, 0.55, 0.9], rtol=1e-15)
    assert_allclose(sd[:2], 0.1, rtol=1e-15)
    assert_allclose(sdd, 0.0, atol=0)
    assert m.speed_value == pytest.approx(0.1, rel=1e-15)
    assert not m.ends_at_rest()
    assert m(8.0) == pytest.approx((0.9, 0.0, 0.0), rel=1e-15, abs=0)  # held at rest after T
    assert bc.ConstantSpeed(s0=0.5, s1=0.5, T=1.0).ends_at_rest()
    from beamcart.model.motion import motion_from_dict

    assert motion_from_dict(m.to_dict()) == m
    assert m.to_dict() == {"kind": "constant_speed", "s0": 0.2, "s1": 0.9, "T": 7.0}


def test_constant_speed_run_stops_at_T():
    m = bc.ConstantSpeed(T=5.0)
    r = bc.simulate(bc.System(), m)
    assert r.t[-1] == 5.0
    assert r.s[-1] == 1.0
    assert_allclose(r.sdot, 0.2, rtol=1e-14)
    with pytest.raises(ValueError, match="does not end at rest"):
        bc.simulate(bc.System(), m, t_end=6.0)
    with pytest.raises(ValueError, match=r"motion.T = -1"):
        bc.ConstantSpeed(T=-1.0)


def test_constant_speed_in_a_config():
    from beamcart.io.config import parse_config

    cfg = parse_config(
        {
            "system": {"boundary": "pinned-pinned", "n_modes": 8},
            "motion": {"kind": "constant_speed", "T": 3.0},
            "initial": {"tip": 0.0, "at": 0.5},
        }
    )
    assert cfg.motion == bc.ConstantSpeed(T=3.0)
    assert cfg.system.boundary == "pinned-pinned"
    assert cfg.to_dict()["initial"]["at"] == 0.5
    cfg.check()


def test_outputs_is_public_and_drives_the_netcdf_points():
    """``bc.Outputs`` (the ``[outputs]`` section as an object) is exported and gives the points
    of ``Result.to_xarray``: the variables equal the result's own point signals."""
    r = bc.simulate(bc.System(n_modes=2), bc.Stationary(0.5), bc.Initial(tip=0.01), t_end=1.0)
    ds = r.to_xarray(outputs=bc.Outputs(x=(0.25, 0.5), quantities=("deflection", "moment")))
    np.testing.assert_array_equal(ds["x"].values, [0.25, 0.5])
    np.testing.assert_allclose(ds["deflection"].values[:, 1], r.deflection(0.5), rtol=1e-13)
    np.testing.assert_allclose(ds["moment"].values[:, 0], r.moment(0.25), rtol=1e-13)
