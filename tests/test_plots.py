"""Figures draw the data they claim to (the line equals the signal), into given axes or new ones."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from numpy.testing import assert_array_equal

import beamcart as bc
from beamcart.control.tuning import tuning_curve
from beamcart.viz import plots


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


def test_response_plot_shows_the_midspan_where_the_tip_is_pinned():
    system = bc.System(boundary="pinned-pinned", n_modes=2)
    r = bc.simulate(system, bc.Stationary(0.3), bc.Initial(tip=0.01, at=0.5), t_end=2.0)
    fig = r.plot()
    ax = fig.axes[2]
    assert "midspan" in ax.get_ylabel()
    assert_array_equal(_line(ax)[1], r.deflection(0.5))
    assert np.abs(r.deflection(0.5)).max() > 1e-3  # the panel shows motion, not the still tip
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
    # a negative damping gain: the run diverges and stops early (not refusable up front)
    r = bc.simulate(
        bc.System(), bc.Stationary(0.5), t_end=50.0, controller=bc.ConstantGains(kdq=-5)
    )
    assert not r.complete
    fig = r.plot()
    assert fig.axes[0].get_title().startswith("INCOMPLETE")
    plt.close(fig)


def _display_points(ax, x, y):
    return ax.transData.transform(np.column_stack([np.asarray(x, float), np.asarray(y, float)]))


def _inside(bbox, pts, pad=0.0):
    return (
        (pts[:, 0] > bbox.x0 + pad)
        & (pts[:, 0] < bbox.x1 - pad)
        & (pts[:, 1] > bbox.y0 + pad)
        & (pts[:, 1] < bbox.y1 - pad)
    )


def test_control_diagram_is_a_closed_loop_with_arrows_clear_of_text():
    # issue #10, item 21: Fig. 3.7 drew arrows through text, open loop, with K_dp p' added
    from matplotlib.text import Annotation

    from beamcart.viz.plots import _DIAGRAM_BLOCKS

    fig = plots.control_diagram_plot()
    fig.canvas.draw()
    ax = fig.axes[0]
    renderer = fig.canvas.get_renderer()
    texts = [t for t in ax.texts if t.get_text()]
    arrows = [t for t in ax.texts if isinstance(t, Annotation) and t.arrow_patch is not None]
    boxes = [t.get_window_extent(renderer) for t in texts]
    for a in arrows:
        (x0, y0), (x1, y1) = a.xyann, a.xy
        s = np.linspace(0.0, 1.0, 200)
        pts = _display_points(ax, x0 + s * (x1 - x0), y0 + s * (y1 - y0))
        for t, bb in zip(texts, boxes, strict=True):
            assert not np.any(_inside(bb, pts, pad=1.0)), (a.xyann, a.xy, t.get_text())

    def block_of(point):
        for name, (x, y, w, h, _text) in _DIAGRAM_BLOCKS.items():
            if abs(point[0] - x) <= w / 2 + 1e-9 and abs(point[1] - y) <= h / 2 + 1e-9:
                return name
        return None

    links = {(block_of(a.xyann), block_of(a.xy)) for a in arrows}
    for link in (
        ("motion", "tuning"),
        ("tuning", "schedule"),
        ("schedule", "fb_p"),
        ("schedule", "fb_q"),
        ("plant", "fb_p"),  # measured p, p'
        ("fb_p", "plant"),  # force u_p
        ("plant", "fb_q"),
        ("fb_q", "plant"),
    ):
        assert link in links, link
    feedback = _DIAGRAM_BLOCKS["fb_p"][4] + _DIAGRAM_BLOCKS["fb_q"][4]
    # (3.7)-(3.8): f = -m[... + (omega^2 - K)(x - x_e) + K_d x'] -> u = m [K (x - x_e) - K_d x']
    assert r"- K_{dp}" in feedback and r"- K_{dq}" in feedback
    assert "+ K_{dp}" not in feedback and "+ K_{dq}" not in feedback
    plt.close(fig)


def _assert_legend_clear_of_data(fig):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is None:
            continue
        bb = leg.get_window_extent(renderer)
        for line in ax.get_lines():
            x, y = line.get_data()
            if np.size(x) < 3:
                continue
            pts = _display_points(ax, x, np.where(np.asarray(y, float) > 0, y, np.nan))
            ok = np.isfinite(pts).all(axis=1)
            assert not np.any(_inside(bb, pts[ok])), line.get_label()


def test_legends_are_placed_clear_of_the_data(result):
    # issue #10, item 21: the energy legend sat over the data (set 1's partition fills the axes)
    from types import SimpleNamespace

    t = np.linspace(0, 400, 8001)
    grow = np.minimum(1.0, t / 80.0)
    parts = {
        "beam": 1e-2 * (0.6 + 0.4 * np.cos(t / 9.0) ** 2),
        "q": 1e-2 * grow**6 * np.sin(t / 7.0) ** 2,
        "p": 1e-3 * grow**8 * np.sin(t / 5.0) ** 2,
        "coupling": 1e-2 * grow**4 * np.sin(3.3 * t),
    }
    busy = SimpleNamespace(t=t, energy_parts_effective=parts, energy_effective=sum(parts.values()))
    _assert_legend_clear_of_data(plots.energy_plot(busy))
    _assert_legend_clear_of_data(plots.energy_plot(result))
    env = [(f"run {k}", result.t, np.abs(result.tip) * 10.0**-k + 1e-12) for k in range(3)]
    fig2 = plots.envelope_compare_plot(env, floor=1e-10)
    _assert_legend_clear_of_data(fig2)
    plt.close("all")


def _spectrum(w0=3.0):
    from beamcart.analysis.spectral import psd

    t = np.arange(0, 200, 0.01)
    return psd(t, np.sin(w0 * t) + 1e-3 * np.sin(22.1 * t), nperseg=4096)


def test_psd_plot_draws_what_its_legend_names():
    # issue #10, item 21 (Fig. 4.4): no harmonic lines unless asked for; every marking labelled
    sp = _spectrum()
    fig = plots.psd_plot([("(a) x", sp)], beam=np.array([[22.0, 22.4]]))
    ax = fig.axes[0]
    styles = {ln.get_linestyle() for ln in ax.get_lines()[1:]}
    assert styles == set()  # no vertical lines without omega3
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["beam mode 2"]
    plt.close(fig)
    fig = plots.psd_plot([("(a) x", sp), ("(b) y", sp)], omega3=1.5)
    handles, labels = fig.axes[0].get_legend_handles_labels()
    drawn = dict(zip(labels, (h.get_linestyle() for h in handles), strict=True))
    assert drawn == {
        "odd multiples of $\\Omega_3$ = 1.5": ":",
        "even multiples of $\\Omega_3$ = 1.5": "--",
    }
    _assert_legend_clear_of_data(fig)
    plt.close(fig)


def test_spectrogram_frequency_axis_is_cropped_to_the_content():
    # issue #10, item 21: spectrograms with 80 % empty panels
    from beamcart.analysis.spectral import spectrogram

    t = np.arange(0, 200, 0.01)
    sg = spectrogram(t, np.sin(3.0 * t), nperseg=2048).band(0, 70)
    fig = plots.spectrogram_plot(sg)
    top = fig.axes[0].get_ylim()[1]
    assert 3.0 < top < 20.0
    assert plots.content_limit(sg) == top
    full = plots.spectrogram_plot(sg, crop=False)
    assert full.axes[0].get_ylim()[1] >= 69.0
    plt.close("all")
