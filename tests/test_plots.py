"""Figures draw the data they claim to (the line equals the signal), into given axes or new ones."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from numpy.testing import assert_array_equal

import beamcart as bc
from beamcart import plots
from beamcart.tuning import tuning_curve


@pytest.fixture(scope="module")
def result():
    return bc.simulate(
        bc.System(), bc.Trapezoid(t1=5, t2=10, t3=15), controller=bc.ConstantGains(kdq=0.3)
    )


def _line(ax, i=0):
    x, y = ax.get_lines()[i].get_data()
    return np.asarray(x), np.asarray(y)


def test_response_plot_draws_p_q_and_tip(result):
    fig = result.plot()
    axes = fig.axes
    for ax, sig in zip(axes, (result.p, result.q, result.tip), strict=True):
        x, y = _line(ax)
        assert_array_equal(x, result.t)
        assert_array_equal(y, sig)
    plt.close(fig)


def test_plots_draw_into_given_axes(result):
    fig, ax = plt.subplots(3, 1)
    out = plots.response_plot(result, ax=ax)
    assert out is fig and all(len(a.get_lines()) == 1 for a in ax)
    fig2, ax2 = plt.subplots()
    assert plots.energy_plot(result, ax=ax2) is fig2
    plt.close("all")


def test_energy_plot_draws_the_parts_and_the_total(result):
    fig = plots.energy_plot(result)
    ax = fig.axes[0]
    parts = result.energy_parts_effective
    drawn = {ln.get_label(): np.asarray(ln.get_ydata()) for ln in ax.get_lines()}
    for name in ("beam", "q", "p", "coupling"):
        assert_array_equal(drawn[name], parts[name])
    assert_array_equal(drawn["total"], result.energy_effective)
    plt.close(fig)


def test_tuning_plot_draws_the_curve():
    motion = bc.Trapezoid(t1=5, t2=10, t3=15)
    curve = tuning_curve(bc.System(m=0.1), motion, np.linspace(0, 15, 16))
    fig = curve.plot(coord="s")
    a0, a1, a2 = fig.axes
    assert_array_equal(_line(a0)[0], curve.s)
    assert_array_equal(_line(a0)[1], curve.omega_q)
    assert_array_equal(_line(a1, 0)[1], curve.omega2)
    assert_array_equal(_line(a1, 1)[1], curve.omega3)
    assert_array_equal(_line(a2)[1], curve.sigma)
    plt.close(fig)


def test_motion_plot_draws_speed_and_position():
    motion = bc.Trapezoid(t1=5, t2=10, t3=15)
    fig = plots.motion_plot(motion)
    (t, sd), (t2, s) = _line(fig.axes[0]), _line(fig.axes[1])
    assert_array_equal(t2, t)
    ref_s, ref_sd, _ = motion(t)
    assert_array_equal(sd, ref_sd)
    assert_array_equal(s, ref_s)
    plt.close(fig)


def test_incomplete_run_is_marked_in_the_figure():
    r = bc.simulate(bc.System(), bc.Stationary(0.5), t_end=50.0, max_steps=10)
    assert not r.complete
    fig = r.plot()
    assert fig.axes[0].get_title().startswith("INCOMPLETE")
    plt.close(fig)
