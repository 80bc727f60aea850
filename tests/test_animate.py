"""Movies of a run (issue #16): each frame draws exactly the recorded state; files read back."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from _browser import browser

from beamcart import ConstantGains, Initial, System, Trapezoid, simulate
from beamcart.apps.cli import main
from beamcart.viz.animate import Scene, animate, auto_exaggeration, frame_times, is_beamcart_movie

# clamped-free wavenumbers k_i (roots of cos k cosh k = -1), /work/shared/design/SYSTEM.md sec. 2
K = np.array([1.875104069, 4.694091133, 7.854757438, 10.995540735])


def phi_printed(x: np.ndarray) -> np.ndarray:
    """Mode shapes in the printed closed form (eq. 2.33, sigma with cos k_i): (len(x), 4)."""
    x = np.asarray(x)[:, None]
    k = K[None, :]
    sigma = (np.cos(k) + np.cosh(k)) / (np.sin(k) + np.sinh(k))
    return np.cosh(k * x) - np.cos(k * x) - sigma * (np.sinh(k * x) - np.sin(k * x))


@pytest.fixture(scope="module")
def run():
    # p and q start away from zero so that the mass's offset is visible and tested
    return simulate(
        System(m=1.0, n_modes=4, omega_p=24.0, omega_q=20.0),
        Trapezoid(),
        Initial(tip=0.1, p=0.01, q=0.02),
        t_end=30.0,
        controller=ConstantGains(kdp=0.1, kdq=0.1),
        sample_dt=0.01,
    )


def test_frame_draws_beam_cart_and_mass_at_the_recorded_state(run):
    X = 3.0
    sc = Scene(run, exaggerate=X)
    assert sc.exaggeration == X
    for t in (0.0, 12.34, 29.99):
        drawn = sc.update(t)
        i = int(np.argmin(np.abs(run.t - t)))
        assert drawn == run.t[i]
        x, y = sc.beam.get_data()
        # the beam is v(x, t) = sum alpha_i phi_i(x), from the printed closed form of the modes
        # (k_i to 9 decimals: these modes agree with the library's to 5e-10 on [0, 1], and
        # |alpha| < 0.06 here), times the exaggeration
        v = phi_printed(np.asarray(x)) @ run.alpha[i]
        np.testing.assert_allclose(np.asarray(y) / X, v, rtol=0, atol=1e-10)
        # its end is the tip deflection the kernel recorded
        assert abs(y[-1] / X - run.tip[i]) < 1e-12
        # the cart at s(t) (the trapezoid's s = a t^2 / 2 on [0, t1], a = v / t1, v = 1/300)
        (xc,), (yc,) = sc.cart.get_data()
        s_exact = 0.5 * (1 / 300 / 100) * run.t[i] ** 2
        assert abs(xc - s_exact) < 1e-12
        assert abs(yc / X - run.under_cart[i]) < 1e-12  # on the deformed beam: v(s(t), t)
        # the mass at its offset times the exaggeration, above the cart's drawn rest point
        (xm,), (ym,) = sc.mass.get_data()
        assert abs(xm - (xc + X * run.p[i])) < 1e-12
        assert abs(ym - (yc + sc.rest_height + X * run.q[i])) < 1e-12
        assert f"{run.t[i]:7.2f}" in sc.caption.get_text()
        assert "K_dp = 0.1" in sc.caption.get_text()


def test_the_band_spans_the_deflections_between_frames(run):
    sc = Scene(run, exaggerate=2.0)
    sc.update(10.0)
    sc.update(12.0)
    xy = sc.band.get_xy()
    n = sc.x.size
    i0, i1 = sc.index(10.0), sc.index(12.0)
    v = np.array([sc.deflection(i) for i in range(i0, i1 + 1)])
    np.testing.assert_allclose(xy[:n, 1], 2.0 * v.min(axis=0))
    np.testing.assert_allclose(xy[n : 2 * n, 1], 2.0 * v.max(axis=0)[::-1])


def test_auto_exaggeration_and_frame_times():
    assert auto_exaggeration(0.1) == 2.0  # 0.25 / 0.1 = 2.5 -> 2
    assert auto_exaggeration(0.013) == 10.0  # 19.2 -> 10
    assert auto_exaggeration(0.3) == 1.0 and auto_exaggeration(0.0) == 1.0
    t = np.arange(0, 40001) * 0.01
    idx = frame_times(t)  # defaults: 30 fps, 10 time units per second -> 1201 frames
    assert idx.size == 1201 and idx[0] == 0 and idx[-1] == 40000
    np.testing.assert_allclose(t[idx[:4]], [0.0, 1 / 3, 2 / 3, 1.0], atol=0.005)
    assert frame_times(t, frames=5).tolist() == [0, 10000, 20000, 30000, 40000]
    for kw, word in (
        ({"fps": 0}, "fps"),
        ({"speed": -1}, "speed"),
        ({"frames": 1}, "frames"),
        ({"frames": 5, "speed": 2}, "not both"),
        ({"start": 500}, "start"),
        ({"speed": 1e-6}, "frames"),
    ):
        with pytest.raises(ValueError, match=word):
            frame_times(t, **kw)


def test_a_result_of_another_basis_is_refused(run):
    class Flipped:  # the clamped-free modes with the sign of every mode flipped
        n = 4

        def eval(self, x, derivative=0):
            from beamcart.model.basis import cantilever

            return -cantilever(4).eval(x, derivative)

        def stiffness(self):
            return K**4

    with pytest.raises(ValueError, match="another basis"):
        Scene(run, basis=Flipped())
    with pytest.raises(ValueError, match="exaggerate"):
        Scene(run, exaggerate="big")


def test_gif_frame_count_and_duration_read_back(run, tmp_path):
    import imageio.v3 as iio

    m = run.animate(tmp_path / "a.gif", frames=12, fps=10, size=(4.0, 3.2), dpi=50)
    assert (m.frames, m.fps, m.duration) == (12, 10.0, 1.2)
    assert iio.improps(m.path).shape[0] == 12
    delays = [iio.immeta(m.path, index=i)["duration"] for i in range(12)]
    assert sum(delays) == 1200  # milliseconds
    assert is_beamcart_movie(m.path)
    # a GIF's delay is whole centiseconds: 30 fps becomes 100 / 3
    m30 = animate(run, tmp_path / "b.gif", frames=3, fps=30, size=(4.0, 3.2), dpi=50)
    assert math.isclose(m30.fps, 100 / 3)


@pytest.mark.system
def test_mp4_frame_count_and_duration_read_back(run, tmp_path):
    import imageio.v2 as iio2

    m = animate(run, tmp_path / "a.mp4", fps=24, speed=2.0, size=(4.8, 3.2), dpi=100)
    assert m.frames == 361  # 30 time units at 2 per second, 24 fps: 15 s + the first frame
    with iio2.get_reader(m.path, format="FFMPEG") as rd:
        meta = rd.get_meta_data()
        n = rd.count_frames()
    assert n == 361
    assert meta["fps"] == 24.0 and meta["size"] == (480, 320)
    assert abs(meta["duration"] - 361 / 24) < 0.05
    assert is_beamcart_movie(m.path)


def test_ctrl_c_leaves_no_file(run, tmp_path):
    def stop(done, total):
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        animate(run, tmp_path / "a.gif", frames=10, progress=stop, size=(4.0, 3.2), dpi=50)
    assert list(tmp_path.iterdir()) == []


def test_cli_animate_checks_everything_before_writing(run, tmp_path, capsys):
    nc = run.to_netcdf(tmp_path / "response.nc")
    out = tmp_path / "movie.gif"
    base = ["animate", str(nc), "--out", str(out), "--frames", "4", "-q"]
    assert main(base) == 0 and out.is_file()
    # exists: refused without --force; replaced with it (a beamcart movie)
    assert main(base) == 2
    assert "use --force" in capsys.readouterr().err
    assert main([*base, "--force"]) == 0
    foreign = tmp_path / "other.gif"
    foreign.write_bytes(b"GIF89a not ours")
    assert main(["animate", str(nc), "--out", str(foreign), "--frames", "4", "--force"]) == 2
    assert "not a movie beamcart made" in capsys.readouterr().err
    for bad, word in (
        (["--exaggerate", "lots"], "--exaggerate"),
        (["--fps", "-3"], "fps"),
        (["--speed", "2"], "not both"),
        (["--stop", "1e9"], "stop"),
    ):
        o = tmp_path / "x.gif"
        assert main(["animate", str(nc), "--out", str(o), "--frames", "4", *bad]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("beamcart: error:") and word in err and "\n" not in err
        assert not o.exists()
    assert main(["animate", str(nc), "--out", str(tmp_path / "x.avi")]) == 2
    assert main(["animate", str(tmp_path / "none.nc"), "--out", str(tmp_path / "y.gif")]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["movie.gif", "other.gif", "response.nc"]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "out"
    assert main(["reproduce", "--quick", "--out", str(out), "-q"]) == 0
    return out


@pytest.mark.system
def test_report_embeds_the_animations_and_owns_them(report):
    from beamcart.core.fileio import foreign_entries

    s = json.loads((report / "summary.json").read_text())
    assert set(s["animations"]) == {"set1", "set2", "set2_detuned"}
    for a in s["animations"].values():
        assert (report / a["path"]).is_file() and a["caption"]
    assert s["studies"]["included"]
    assert {"study_design_landscape", "study_robustness"} <= set(s["figures"])
    assert foreign_entries(report) == []  # --force may replace the folder: every file is ours
    html = (report / "report.html").read_text()
    assert html.count("data:image/gif;base64,") == 3


@pytest.mark.system
@pytest.mark.browser
def test_report_loads_every_image_and_animation_in_headless_chromium(report, tmp_path):
    s = json.loads((report / "summary.json").read_text())
    n = len(s["figures"]) + len(s["animations"])
    with browser() as drv:
        drv.set_page_load_timeout(120)
        drv.get((report / "report.html").resolve().as_uri())
        check = drv.find_element("id", "render-check-all")
        assert check.get_attribute("data-rendered") == f"{n}/{n}"
        gifs = drv.execute_script(
            "return Array.from(document.querySelectorAll('.anim img'))"
            ".map(function (im) { return [im.complete, im.naturalWidth, im.naturalHeight]; });"
        )
        assert gifs == [[True, 480, 384]] * 3
        drv.execute_script("document.getElementById('anim-set1').scrollIntoView();")
        shot = tmp_path / "report.png"
        assert drv.save_screenshot(str(shot))
    from PIL import Image

    with Image.open(shot) as im:
        assert im.size[0] >= 800 and len(np.unique(np.asarray(im.convert("L")))) > 10  # not blank
    keep = Path(__file__).resolve().parents[1] / "out" / "screenshots"
    keep.mkdir(parents=True, exist_ok=True)
    (keep / "report.png").write_bytes(shot.read_bytes())


def test_gif_frames_longer_than_the_format_allows_are_refused_up_front(tmp_path, capsys):
    """A GIF delay is a 16-bit count of centiseconds: fps below 100/65535 cannot be written."""
    r = simulate(System(m=1.0, omega_p=12.0, omega_q=8.0), Trapezoid(t1=1, t2=2, t3=3),
                 Initial(tip=0.05), 4.0, ConstantGains(), sample_dt=0.05)  # fmt: skip
    src = tmp_path / "r.nc"
    r.to_netcdf(src)
    out = tmp_path / "m.gif"
    assert main(["animate", str(src), "--out", str(out), "--fps", "1e-3", "--frames", "3"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("beamcart: error: --fps 0.001 gives GIF frames of 1000 s")
    assert "rendering" not in err and not out.exists()
    assert main(["animate", str(src), "--out", str(out), "--exaggerate", "-2"]) == 2
    assert "rendering" not in capsys.readouterr().err and not out.exists()
    with pytest.raises(ValueError, match=r"a GIF frame lasts at most 655\.35 s"):
        animate(r, out, fps=1e-3, frames=3)


def test_an_incomplete_run_says_so_on_every_frame(run, tmp_path):
    import dataclasses

    cut = dataclasses.replace(run, stats=dataclasses.replace(run.stats, complete=False))
    assert not cut.complete
    title = Scene(cut).figure._suptitle.get_text()
    assert "INCOMPLETE RUN: stopped at t = 30" in title
    assert "INCOMPLETE" not in Scene(run).figure._suptitle.get_text()
    Scene(cut).figure.savefig(tmp_path / "f.png")


def test_other_supports_are_drawn_with_their_own_modes(tmp_path):
    """A pinned-pinned run animates with its sine modes, its two pins and the midspan strip."""
    from beamcart import ConstantSpeed

    sysm = System(m=0.1, n_modes=3, boundary="pinned-pinned", load="force", gravity=1.0)
    r = simulate(sysm, ConstantSpeed(T=2.0), Initial(tip=0.0), t_end=2.0, sample_dt=0.01)
    sc = Scene(r, exaggerate=1.0)
    t = 1.0
    i = sc.update(t) and int(np.argmin(np.abs(r.t - t)))
    x, y = sc.beam.get_data()
    # sine modes sqrt(2) sin(k pi x) (Fryba ch. 1), times the modal coordinates
    k = np.arange(1, 4)
    v = (np.sqrt(2) * np.sin(np.pi * np.outer(np.asarray(x), k))) @ r.alpha[i]
    np.testing.assert_allclose(y, v, rtol=0, atol=1e-12)
    assert abs(y[0]) < 1e-15 and abs(y[-1]) < 1e-15  # pinned at both ends
    assert sc.ax_strips[0].get_ylabel() == "midspan v(1/2,t)"
    mid = (np.sqrt(2) * np.sin(np.pi * 0.5 * k)) @ r.alpha.T
    np.testing.assert_allclose(sc.ax_strips[0].lines[0].get_ydata(), mid, atol=1e-14)
    animate(r, tmp_path / "pp.gif", frames=3)
