"""The interactive explorer (issue #16): fields -> validated config -> simulate -> figures.

The browser test starts ``beamcart explore`` on a free localhost port, drives it with headless
Chromium through Selenium (Debian's chromium-driver), changes a damping gain and checks the
plotted tip envelope against :func:`beamcart.simulate` for those gains, types a bad value and
checks the page shows the CLI's one-line message and stays usable, then stops the server.
"""

from __future__ import annotations

import copy
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from _browser import browser

from beamcart.analysis import metrics
from beamcart.apps.cli import build_parser, main
from beamcart.io.config import load_config, parse_config, read_toml

ROOT = Path(__file__).resolve().parents[1]
SET2 = ROOT / "examples" / "set2.toml"


def _reference(**changes):
    """examples/set2.toml with fields changed, as a config file would say it."""
    d = copy.deepcopy(read_toml(SET2))
    for where, v in changes.items():
        sec, key = where.split("__")
        d[sec][key] = v
    return parse_config(d)


def _values(**kw):
    v = {"m": "1", "kdp": "0.3", "kdq": "0.3", "travel": "400", "tip": "0.1", "tuned": True}
    v["formulation"] = "lagrangian"
    v.update(kw)
    return v


def test_fields_make_the_config_a_file_would():
    from beamcart.apps.explore import base_values, config_for

    base = load_config(SET2)
    assert base_values(base) == {
        "m": 1.0,
        "kdp": 0.3,
        "kdq": 0.3,
        "travel": 400.0,
        "tip": 0.1,
        "tuned": True,
        "formulation": "lagrangian",
    }
    assert config_for(base, _values()).digest() == base.digest()
    cfg = config_for(base, _values(kdq="0.05", m="0.5"))
    assert cfg.digest() == _reference(controller__kdq=0.05, system__m=0.5).digest()
    # travel time 200: the trapezoid and the run stretched alike
    cfg = config_for(base, _values(travel="200"))
    assert (cfg.motion.t1, cfg.motion.t2, cfg.motion.t3, cfg.t_end) == (50, 150, 200, 200)
    # tuning off: constant gains at the passive springs, same damping
    cfg = config_for(base, _values(tuned=False))
    assert cfg.to_dict()["controller"] == {"kind": "constant", "kp": 0, "kq": 0, "kdp": 0.3,
                                           "kdq": 0.3}  # fmt: skip


def test_a_bad_field_gives_the_cli_message(tmp_path, capsys):
    from beamcart.apps.explore import _error_text, config_for

    base = load_config(SET2)
    bad = tmp_path / "bad.toml"
    bad.write_text(SET2.read_text().replace("m = 1.0", "m = -1.0"))
    assert main(["validate", str(bad)]) == 2
    cli = capsys.readouterr().err.strip()
    with pytest.raises(ValueError) as exc:
        config_for(base, _values(m="-1"))
    page = _error_text(exc.value)
    assert cli == page.replace("beamcart: error: ", f"beamcart: error: {bad}: ")
    with pytest.raises(ValueError, match="kdq"):
        config_for(base, _values(kdq="abc"))


def test_figures_plot_the_envelope_of_the_run():
    from beamcart.apps.explore import MAX_POINTS, figures

    r = _reference(solver__t_end=50.0).simulate()
    f = figures(r)
    tr = {t["name"]: t for t in f["response"]["data"]}
    env = metrics.envelope(r.t, r.tip)
    k = np.searchsorted(r.t, tr["tip envelope"]["x"])
    np.testing.assert_array_equal(tr["tip envelope"]["y"], env[k])
    assert len(tr["tip"]["x"]) <= MAX_POINTS + 1
    assert {t["name"] for t in f["energy"]["data"]} == {"beam", "q", "p", "total"}
    assert f["spectrogram"]["data"][0]["type"] == "heatmap"


def test_the_travel_time_is_bounded_by_the_budget_and_named(tmp_path):
    """Issue #23 item 4: 1e5 was accepted (29 s, 2.5 GB); 1e9 was called a t_end error."""
    from beamcart.apps import explore

    base = load_config(SET2)
    assert explore.travel_limit(base) == 2000.0  # MAX_SAMPLES samples at sample_dt = 0.01
    assert explore.MAX_SAMPLES == 200_000 and explore.MAX_STEPS == 500_000
    budget = explore.budget_text(base)
    assert "200,000 output samples" in budget and "500,000 solver steps" in budget
    assert "cart travel time up to 2000" in budget
    cfg = explore.config_for(base, _values(travel="2000"))
    assert cfg.t_end == 2000.0 and cfg.t_end / cfg.solver.sample_dt <= explore.MAX_SAMPLES
    bound = r"\(0, 2000\] \(the upper bound is the explorer's budget of 200,000 output samples"
    for typed, match in [
        ("1e5", r"^cart travel time = 100000.0 is outside the allowed range " + bound),
        ("1e9", r"^cart travel time = 1000000000.0 is outside the allowed range " + bound),
        ("-1", r"^cart travel time = -1.0 is outside the allowed range \(0, 2000\]"),
        ("inf", r"^cart travel time must be finite"),
        ("abc", r"^cart travel time must be a real number, got 'abc'"),
    ]:
        with pytest.raises(ValueError, match=match):
            explore.config_for(base, _values(travel=typed))


def test_every_run_is_bounded_in_steps_naming_the_field(monkeypatch):
    from beamcart.apps import explore

    base = load_config(SET2)
    # refused before it starts: the step estimate of K_dq = 5000 is over the budget (beamcart
    # run, with its budget of 1e7 steps, would take it: 1.8e6 steps, 5 s)
    cfg = explore.config_for(base, _values(kdq="5000"))
    cfg.check()
    with pytest.raises(ValueError, match=r"^K_dq \(damping of q\) = 5000 needs at least"):
        explore.simulate_bounded(cfg)
    # a run the estimate lets through stops at the budget, within it
    monkeypatch.setattr(explore, "MAX_STEPS", 50_000)
    cfg = explore.config_for(base, _values(kdq="300"))  # 1.1e5 steps
    t0 = time.perf_counter()
    with pytest.raises(RuntimeError, match="the explorer's budget of 50,000 solver steps"):
        explore.simulate_bounded(cfg)
    assert time.perf_counter() - t0 < 2.0
    # within the budget: the run beamcart run makes, under the config's own hash
    monkeypatch.setattr(explore, "MAX_STEPS", 500_000)
    small = explore.config_for(base, _values(travel="50"))
    r = explore.simulate_bounded(small)
    ref = small.simulate()
    assert r.complete and r.config_sha256 == ref.config_sha256 == small.digest()
    np.testing.assert_array_equal(r.tip, ref.tip)


def test_a_new_change_cancels_the_run_in_progress():
    import threading

    from beamcart.apps.explore import _Runner, config_for

    base = load_config(SET2)
    slow = config_for(base, _values(travel="2000", kdq="250"))  # ~4.4e5 steps, ~1.1 s alone
    fast = config_for(base, _values(travel="50"))
    runner = _Runner()
    runner.result(fast)  # compiled and cached
    out = {}

    def first():
        t0 = time.perf_counter()
        out["slow"] = runner.result(slow)
        out["slow_s"] = time.perf_counter() - t0

    th = threading.Thread(target=first)
    th.start()
    time.sleep(0.4)
    t0 = time.perf_counter()
    again = runner.result(fast)  # a newer change (cached): the slow run is cancelled
    th.join(5.0)
    assert not th.is_alive()
    assert again is not None and again.complete
    assert out["slow"] is None  # overtaken: nothing to draw
    assert 0.4 <= out["slow_s"] < 0.4 + 0.5, out  # ran until the change, stopped within 0.5 s
    assert time.perf_counter() - t0 < 0.5
    assert slow.digest() not in runner.cached()  # a cancelled run is not kept


def test_cli_explore_binds_localhost_and_refuses_a_busy_port(capsys):
    args = build_parser().parse_args(["explore"])
    assert args.host == "127.0.0.1"
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["explore", "--port", str(port)]) == 2
    assert "cannot listen on 127.0.0.1" in capsys.readouterr().err
    assert main(["explore", "--port", "0"]) == 2
    assert main(["explore", str(ROOT / "examples" / "stationary.toml"), "--port", "1"]) == 2


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _plotted_envelope(drv):
    return drv.execute_script(
        "var g = document.querySelector('#response .js-plotly-plot');"
        "if (!g || !g.data) { return null; }"
        "var tr = g.data.filter(function (d) { return d.name === 'tip envelope'; })[0];"
        "return tr ? [Array.from(tr.x), Array.from(tr.y)] : null;"
    )


def _wait(fn, timeout=120.0, what="the page"):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        v = fn()
        if v:
            return v
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def _type(drv, field, text):
    from selenium.webdriver.common.keys import Keys

    el = drv.find_element("id", field)
    el.send_keys(Keys.CONTROL, "a")
    el.send_keys(Keys.BACKSPACE)
    el.send_keys(text, Keys.ENTER)


@pytest.mark.system
@pytest.mark.browser
def test_explorer_in_a_real_browser(tmp_path):
    port = _free_port()
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    log = (tmp_path / "server.log").open("w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "beamcart", "explore", str(SET2), "--port", str(port)],
        stdout=log,
        stderr=subprocess.STDOUT,
        env=env,
        # the terminal's SIGINT disposition, even when the suite runs in the background (where
        # a non-interactive shell hands its children SIGINT ignored)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    url = f"http://127.0.0.1:{port}/"
    try:

        def up():
            if proc.poll() is not None:
                raise AssertionError((tmp_path / "server.log").read_text())
            try:
                return urllib.request.urlopen(url, timeout=2).status == 200
            except OSError:
                return False

        _wait(up, 90, "the server")
        with browser() as drv:
            drv.get(url)
            # the page is built by Dash's JavaScript after it loads: wait for the element
            status = _wait(lambda: drv.find_elements("id", "status"), 60, "the page")[0]
            _wait(lambda: "simulated" in status.text, what="the first run")
            first = status.text
            t0, e0 = _wait(lambda: _plotted_envelope(drv), what="the envelope")
            ref0 = _reference().simulate()
            k = np.searchsorted(ref0.t, t0)
            np.testing.assert_allclose(e0, metrics.envelope(ref0.t, ref0.tip)[k], rtol=1e-12)

            # less damping on q: the envelope changes, and it is simulate's for those gains
            _type(drv, "kdq", "0.05")
            _wait(lambda: status.text != first and "simulated" in status.text, what="a redraw")
            t1, e1 = _wait(lambda: _plotted_envelope(drv), what="the new envelope")
            ref1 = _reference(controller__kdq=0.05).simulate()
            k = np.searchsorted(ref1.t, t1)
            np.testing.assert_array_equal(ref1.t[k], t1)
            np.testing.assert_allclose(e1, metrics.envelope(ref1.t, ref1.tip)[k], rtol=1e-12)
            i200 = int(np.searchsorted(t1, 200.0))
            assert e1[i200] > 10 * e0[i200]  # K_dq = 0.05 leaves far more vibration at t = 200

            # a bad value: the CLI's one-line message in the page; the last plot stays
            _type(drv, "m", "-1")
            err = drv.find_element("id", "error")
            _wait(lambda: err.text.startswith("beamcart: error:"), what="the error")
            assert "[system] m = -1.0" in err.text and "\n" not in err.text
            assert _plotted_envelope(drv)[1] == e1
            # and the app keeps working
            _type(drv, "m", "1")
            _type(drv, "kdq", "0.3")
            _wait(lambda: err.text == "" and status.text == first, what="recovery")
            # issue #23 item 4: the page states its budget; a travel time over it is refused at
            # once, naming the field (1e5 ran 29 s and grew the server to 2.5 GB)
            t_typed = time.monotonic()
            _type(drv, "travel", "1e5")
            _wait(lambda: err.text.startswith("beamcart: error: cart travel time = 100000.0"),
                  10, what="the travel-time error")  # fmt: skip
            assert time.monotonic() - t_typed < 5 and "budget" in err.text
            budget = drv.find_element("id", "budget").text
            assert "200,000 output samples" in budget and "500,000 solver steps" in budget
            assert _plotted_envelope(drv)[1] == e0
            # a change while a run is in progress: the newest one is drawn, and stays
            _type(drv, "travel", "2000")
            _type(drv, "travel", "400")
            _wait(lambda: err.text == "" and status.text == first, what="the newest change")
            time.sleep(1.5)  # long enough for the 2000-unit run to have finished
            assert status.text == first and _plotted_envelope(drv)[1] == e0
            with open(f"/proc/{proc.pid}/status") as st:
                peak_kb = int(next(x for x in st if x.startswith("VmHWM")).split()[1])
            assert peak_kb < 1_000_000, f"the server grew to {peak_kb / 1e6:.2f} GB"
            # the animation on demand: a GIF of the plotted run appears in the page
            drv.find_element("id", "animate").click()
            movie = drv.find_element("id", "movie")
            _wait(lambda: (movie.get_attribute("src") or "").startswith("data:image/gif"),
                  what="the animation")  # fmt: skip
            assert "60 frames" in drv.find_element("id", "anim-status").text
            _wait(lambda: drv.execute_script("return arguments[0].naturalWidth;", movie) > 0,
                  what="the GIF to decode")  # fmt: skip
            drv.save_screenshot(str(tmp_path / "explorer.png"))
            keep = ROOT / "out" / "screenshots"
            keep.mkdir(parents=True, exist_ok=True)
            (keep / "explorer.png").write_bytes((tmp_path / "explorer.png").read_bytes())
    finally:
        proc.send_signal(signal.SIGINT)  # Ctrl-C: the explorer stops cleanly
        try:
            rc = proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            rc = None
        log.close()
    assert rc == 0, (tmp_path / "server.log").read_text()
    assert "explorer stopped" in (tmp_path / "server.log").read_text()
    with pytest.raises(OSError):
        urllib.request.urlopen(url, timeout=2)
