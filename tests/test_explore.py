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
