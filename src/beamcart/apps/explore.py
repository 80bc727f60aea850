"""The interactive explorer: a local Dash web app that re-simulates on every change.

Controls: the mass ratio m, the damping gains K_dp and K_dq, tuning on/off (the internal-
resonance controller or constant gains at the base config's springs), the cart's travel time
(the base trapezoid stretched to it), the initial tip amplitude and the formulation. Every
change builds a config mapping from the base config and the fields, validates it with
:func:`beamcart.config.parse_config` (so a bad value gives the same one-line message as the
CLI, ``beamcart: error: [section] field = ... must be ...``, shown in the page while the last
good result stays on screen), simulates it and redraws the time response with the tip envelope
(:func:`beamcart.metrics.envelope`), the energy partition (springs at controlled stiffness) and
the spectrogram of the tip (:func:`beamcart.spectral.spectrogram`); the button renders a short
GIF of the current run (:func:`beamcart.animate.animate`) on demand.

Why Dash and not Panel: ``docs/visual.md`` (import time, installed size, and a stateless
request per change that a browser test can drive and a failing callback cannot wedge).

The server binds 127.0.0.1 unless another host is given explicitly; nothing is written to disk.
"""

from __future__ import annotations

import base64
import copy
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis import metrics, spectral
from ..io.config import RunConfig, parse_config
from ..model.params import FORMULATIONS

__all__ = ["CONTROLS", "DEFAULT_HOST", "build_app", "config_for", "figures", "run", "serve"]

#: Where the explorer listens unless told otherwise (never the network by default).
DEFAULT_HOST = "127.0.0.1"
#: Points per trace sent to the browser (the run's samples are decimated to about this many).
MAX_POINTS = 4000
#: The text fields: id -> (label, where it goes in the config mapping).
CONTROLS: dict[str, tuple[str, str]] = {
    "m": ("mass ratio m", "system.m"),
    "kdp": ("K_dp (damping of p)", "controller.kdp"),
    "kdq": ("K_dq (damping of q)", "controller.kdq"),
    "travel": ("cart travel time", "motion.t3"),
    "tip": ("initial tip amplitude", "initial.tip"),
}


def _number(text: Any) -> Any:
    """Return a field's text as a number if it is one, else as given (the config check names it)."""
    if isinstance(text, int | float) and not isinstance(text, bool):
        return float(text)
    s = "" if text is None else str(text).strip()
    try:
        return float(s)
    except ValueError:
        return s


def base_values(base: RunConfig) -> dict[str, Any]:
    """Return the fields' starting values from a base config.

    Parameters
    ----------
    base : RunConfig
        The config the explorer starts from.

    Returns
    -------
    dict
        ``m``, ``kdp``, ``kdq``, ``travel``, ``tip`` (numbers), ``tuned`` (bool),
        ``formulation`` (str).
    """
    d = base.to_dict()
    ctl = d["controller"]
    return {
        "m": d["system"]["m"],
        "kdp": ctl.get("kdp", 0.0),
        "kdq": ctl.get("kdq", 0.0),
        "travel": _travel(d["motion"]),
        "tip": d["initial"]["tip"],
        "tuned": ctl["kind"] == "internal_resonance",
        "formulation": d["system"]["formulation"],
    }


def _travel(motion: dict[str, Any]) -> float:
    return float(motion.get("t3", motion.get("T", 400.0)))


def config_for(base: RunConfig, values: dict[str, Any]) -> RunConfig:
    """Build the run config of the explorer's fields on top of ``base`` (validated).

    Parameters
    ----------
    base : RunConfig
        The starting config; a trapezoid traverse (its ``t1``, ``t2``, ``t3`` are scaled to the
        travel time; the run lasts ``base.t_end`` scaled alike).
    values : dict
        Field values as typed (text or numbers): keys of :data:`CONTROLS`, ``tuned`` and
        ``formulation``.

    Returns
    -------
    RunConfig

    Raises
    ------
    beamcart.config.ConfigError
        (a ValueError) naming the section and field, as ``beamcart run`` would for the same
        value in a config file.
    """
    d = copy.deepcopy(base.to_dict())
    d["system"]["m"] = _number(values["m"])
    d["system"]["formulation"] = values["formulation"]
    d["initial"]["tip"] = _number(values["tip"])
    ctl = d["controller"]
    kind = "internal_resonance" if values["tuned"] else "constant"
    if ctl["kind"] != kind:
        ctl = {"kind": kind}
        if kind == "constant":  # the base springs, no position gains: the detuned control
            ctl.update(kp=0.0, kq=0.0)
    ctl["kdp"] = _number(values["kdp"])
    ctl["kdq"] = _number(values["kdq"])
    d["controller"] = ctl
    travel = _number(values["travel"])
    mot = d["motion"]
    if mot.get("kind") == "trapezoid":
        t3 = float(mot["t3"])
        if isinstance(travel, float) and travel > 0:
            f = travel / t3
            mot.update(t1=mot["t1"] * f, t2=mot["t2"] * f, t3=travel)
            d["solver"]["t_end"] = base.t_end * f
        else:
            mot["t3"] = travel  # let the motion's own check name the bad value
    return parse_config(d)


def _decimate(n: int) -> slice:
    return slice(None, None, max(1, -(-n // MAX_POINTS)))


def figures(result: Any) -> dict[str, Any]:
    """Draw the explorer's three figures of a run (plotly figure dicts) and its status line.

    Parameters
    ----------
    result : Result
        A run.

    Returns
    -------
    dict
        ``response`` (tip with its envelope, p, q), ``energy`` (beam, q, p and total, springs at
        controlled stiffness, log scale), ``spectrogram`` (tip, log10 power, grey: dark = high),
        ``status`` (str) and ``envelope`` (the plotted ``t`` and tip envelope, numpy arrays).
    """
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    t = np.asarray(result.t)
    k = _decimate(t.size)
    env = metrics.envelope(t, result.tip)
    resp = make_subplots(rows=3, cols=1, shared_xaxes=True, vertical_spacing=0.04)
    line = {"width": 1}
    resp.add_trace(
        go.Scatter(
            x=t[k].tolist(), y=result.tip[k].tolist(), name="tip", line={**line, "color": "black"}
        ),
        row=1,
        col=1,
    )
    resp.add_trace(
        go.Scatter(
            x=t[k].tolist(),
            y=env[k].tolist(),
            name="tip envelope",
            line={"width": 2, "color": "crimson"},
        ),
        row=1,
        col=1,
    )
    resp.add_trace(
        go.Scatter(
            x=t[k].tolist(), y=result.p[k].tolist(), name="p", line={**line, "color": "firebrick"}
        ),
        row=2,
        col=1,
    )
    resp.add_trace(
        go.Scatter(
            x=t[k].tolist(), y=result.q[k].tolist(), name="q", line={**line, "color": "royalblue"}
        ),
        row=3,
        col=1,
    )
    resp.update_yaxes(title_text="tip v(1,t)", row=1, col=1)
    resp.update_yaxes(title_text="p", row=2, col=1)
    resp.update_yaxes(title_text="q", row=3, col=1)
    resp.update_xaxes(title_text="t", row=3, col=1)
    resp.update_layout(
        height=520,
        margin={"l": 60, "r": 10, "t": 30, "b": 40},
        title="time response (envelope: 10-unit moving max of |tip|)",
    )
    parts = result.energy_parts_effective
    en = go.Figure()
    floor = 1e-16
    for name, color in (("beam", "black"), ("q", "royalblue"), ("p", "firebrick")):
        y = np.maximum(parts[name][k], floor)
        en.add_trace(
            go.Scatter(x=t[k].tolist(), y=y.tolist(), name=name, line={"width": 1, "color": color})
        )
    en.add_trace(
        go.Scatter(
            x=t[k].tolist(),
            y=np.maximum(result.energy_effective[k], floor).tolist(),
            name="total",
            line={"width": 2, "color": "grey"},
        )
    )
    en.update_yaxes(type="log", title_text="energy")
    en.update_xaxes(title_text="t")
    en.update_layout(
        height=300,
        margin={"l": 60, "r": 10, "t": 30, "b": 40},
        title="energy partition (springs at controlled stiffness)",
    )
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    nper = int(min(max(64, round(20.0 / dt)), max(8, t.size // 4)))
    sg = spectral.spectrogram(t, result.tip, nperseg=nper).band(0.0, 12.0)
    p = np.log10(np.maximum(sg.power, float(np.max(sg.power)) * 1e-8 + 1e-300))
    sp = go.Figure(
        go.Heatmap(
            x=sg.t.tolist(),
            y=sg.omega.tolist(),
            z=p.tolist(),
            colorscale="gray",
            reversescale=True,
            colorbar={"title": "log10 power"},
        )
    )
    sp.update_xaxes(title_text="t (segment centre)")
    sp.update_yaxes(title_text="omega (rad / unit time)")
    sp.update_layout(
        height=300,
        margin={"l": 60, "r": 10, "t": 30, "b": 40},
        title=f"spectrogram of the tip ({sg.nperseg}-sample Hann segments)",
    )
    t_e = min(200.0, float(t[-1]))
    e200 = float(env[min(int(np.searchsorted(t, t_e)), t.size - 1)])
    status = (
        f"simulated t = 0..{t[-1]:g} in {result.stats.wall_time:.2f} s "
        f"({result.stats.steps} steps): max |tip| {np.max(np.abs(result.tip)):.3g}, tip "
        f"envelope at t = {t_e:g}: {e200:.3g}; config sha256 "
        f"{result.config_sha256[:12]}"
    )
    return {
        "response": resp.to_dict(),
        "energy": en.to_dict(),
        "spectrogram": sp.to_dict(),
        "status": status,
        "envelope": (t[k], env[k]),
    }


def _error_text(exc: BaseException) -> str:
    """Format an error as the one line the CLI prints for it (``beamcart: error: ...``)."""
    return f"beamcart: error: {exc}"


class _Cache:
    """The last few runs by config hash (the animation button re-uses the plotted run)."""

    def __init__(self, size: int = 4) -> None:
        self._data: dict[str, Any] = {}
        self._size = size
        self._lock = threading.Lock()

    def get(self, cfg: RunConfig) -> Any:
        key = cfg.digest()
        with self._lock:
            if key in self._data:
                return self._data[key]
        r = cfg.simulate()
        if not r.complete:
            raise RuntimeError(f"the run stopped early: {r.stats.message}")
        with self._lock:
            self._data[key] = r
            while len(self._data) > self._size:
                self._data.pop(next(iter(self._data)))
        return r


def build_app(base: RunConfig | None = None, title: str = "beamcart explorer") -> Any:
    """Build the Dash app (not started: :func:`run` serves it).

    Parameters
    ----------
    base : RunConfig, optional
        The starting config (default ``examples/set2.toml``'s case: Set 2 of Table 4.1, the
        reproduction's ``set2``).
    title : str
        Page title.

    Returns
    -------
    dash.Dash
    """
    import dash
    from dash import Input, Output, State, dcc, html

    if base is None:
        from ..solvers.options import SolverOptions
        from .reproduce import CASES

        base = next(c for c in CASES if c.name == "set2").config(
            SolverOptions(t_end=400.0, rtol=1e-8, atol=1e-11, sample_dt=0.01)
        )
    start = base_values(base)
    cache = _Cache()
    app = dash.Dash(__name__, title=title, serve_locally=True)
    field_style = {"width": "7em", "marginRight": "1.2em"}
    fields: list[Any] = []
    for key, (label, where) in CONTROLS.items():
        fields.append(
            html.Label(
                [
                    html.Span(label, title=f"[{where.split('.')[0]}] {where.split('.')[1]}"),
                    html.Br(),
                    dcc.Input(
                        id=key,
                        type="text",
                        value=f"{start[key]:g}",
                        debounce=True,
                        style=field_style,
                    ),
                ],
                style={"display": "inline-block", "fontSize": "13px", "marginRight": "0.8em"},
            )
        )
    fields.append(
        html.Label(
            [
                "formulation",
                html.Br(),
                dcc.Dropdown(
                    id="formulation",
                    options=list(FORMULATIONS),
                    value=start["formulation"],
                    clearable=False,
                    style={"width": "10em"},
                ),
            ],
            style={"display": "inline-block", "fontSize": "13px", "marginRight": "1.2em"},
        )
    )
    fields.append(
        dcc.Checklist(
            id="tuned",
            options=[{"label": " tuning on (internal resonance)", "value": "on"}],
            value=["on"] if start["tuned"] else [],
            style={"display": "inline-block", "fontSize": "13px"},
        )
    )
    app.layout = html.Div(
        [
            html.H3("beamcart explorer: cantilever with a traversing spring-mass cart"),
            html.Div(fields, style={"display": "flex", "alignItems": "end", "flexWrap": "wrap"}),
            html.Div(
                id="error",
                role="alert",
                style={
                    "color": "#b00",
                    "fontFamily": "monospace",
                    "minHeight": "1.4em",
                    "margin": "0.6em 0",
                },
            ),
            html.Div(id="status", style={"fontSize": "13px", "color": "#333"}),
            dcc.Graph(id="response"),
            html.Div(
                [
                    html.Div(dcc.Graph(id="energy"), style={"flex": "1 1 420px"}),
                    html.Div(dcc.Graph(id="spectrogram"), style={"flex": "1 1 420px"}),
                ],
                style={"display": "flex", "flexWrap": "wrap"},
            ),
            html.Button("render animation (GIF, 60 frames)", id="animate", n_clicks=0),
            html.Span(id="anim-status", style={"marginLeft": "1em", "fontSize": "13px"}),
            html.Div(html.Img(id="movie", style={"maxWidth": "100%"})),
        ],
        style={"fontFamily": "system-ui, sans-serif", "maxWidth": "1100px", "margin": "1em auto"},
    )
    inputs = [Input(k, "value") for k in CONTROLS] + [
        Input("tuned", "value"),
        Input("formulation", "value"),
    ]

    def values(*args: Any) -> dict[str, Any]:
        v = dict(zip(CONTROLS, args[: len(CONTROLS)], strict=True))
        v["tuned"] = "on" in (args[len(CONTROLS)] or [])
        v["formulation"] = args[len(CONTROLS) + 1]
        return v

    @app.callback(
        Output("response", "figure"),
        Output("energy", "figure"),
        Output("spectrogram", "figure"),
        Output("status", "children"),
        Output("error", "children"),
        inputs,
    )
    def _redraw(*args: Any) -> Any:
        try:
            cfg = config_for(base, values(*args))
            r = cache.get(cfg)
        except (ValueError, RuntimeError) as exc:
            nu = dash.no_update
            return nu, nu, nu, nu, _error_text(exc)
        f = figures(r)
        return f["response"], f["energy"], f["spectrogram"], f["status"], ""

    @app.callback(
        Output("movie", "src"),
        Output("anim-status", "children"),
        Input("animate", "n_clicks"),
        [State(k, "value") for k in CONTROLS]
        + [State("tuned", "value"), State("formulation", "value")],
        prevent_initial_call=True,
    )
    def _movie(_clicks: int, *args: Any) -> Any:
        from ..viz.animate import animate

        try:
            r = cache.get(config_for(base, values(*args)))
        except (ValueError, RuntimeError) as exc:
            return dash.no_update, _error_text(exc)
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "movie.gif"
            m = animate(r, path, frames=60, fps=10.0, size=(6.4, 5.12), dpi=75.0)
            data = base64.b64encode(path.read_bytes()).decode("ascii")
        return (
            f"data:image/gif;base64,{data}",
            f"{m.frames} frames, displacements x {m.exaggeration:g}, rendered in "
            f"{time.perf_counter() - t0:.1f} s",
        )

    return app


def run(
    base: RunConfig | None = None,
    host: str = DEFAULT_HOST,
    port: int = 8050,
    log: Any = None,
) -> None:
    """Serve the explorer until interrupted (Ctrl-C).

    Parameters
    ----------
    base : RunConfig, optional
        The starting config (:func:`build_app`).
    host : str
        Interface to bind (default 127.0.0.1: this machine only).
    port : int
        TCP port, 1..65535.
    log : callable, optional
        Called with the address once the app is built.
    """
    import logging

    app = build_app(base)
    logging.getLogger("werkzeug").setLevel(logging.WARNING)  # no line per request
    if log is not None:
        log(f"beamcart explorer on http://{host}:{port}/ (Ctrl-C stops it)")
    # werkzeug's server directly (what Dash's app.run starts), so that Ctrl-C ends it at once:
    # request threads are daemons (a callback still simulating does not hold the exit), and the
    # KeyboardInterrupt of the accept loop is the normal way out
    from werkzeug.serving import make_server

    srv = make_server(host, port, app.server, threaded=True)
    srv.daemon_threads = True  # type: ignore[attr-defined]  # ThreadedWSGIServer (threaded=True)
    try:
        srv.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        srv.server_close()


def serve(
    config: RunConfig | str | Path | None = None,
    host: str = DEFAULT_HOST,
    port: int = 8050,
    log: Any = None,
) -> None:
    """Check the inputs of ``beamcart explore``, then serve the explorer until Ctrl-C.

    Parameters
    ----------
    config : RunConfig, str or Path, optional
        The starting config, or its TOML file (default Set 2, :func:`build_app`); its motion
        must be a trapezoid (the explorer stretches it).
    host : str
        Interface to bind (anything but this machine exposes the app to the network: said to
        ``log``).
    port : int
        TCP port, 1..65535; it must be free.
    log : callable, optional
        Receives one-line messages.

    Raises
    ------
    ValueError
        For a bad port or host, a port in use, a config that is not a trapezoid traverse, or
        Dash not installed; before the app is built.
    """
    import socket

    from ..io.config import load_config

    say = log or (lambda _m: None)
    if not 1 <= port <= 65535:
        raise ValueError(f"--port = {port} must be in [1, 65535]")
    if host.strip() == "":
        raise ValueError("--host must not be empty")
    try:
        import dash  # noqa: F401
    except ImportError:
        raise ValueError("the explorer needs Dash (pip install 'beamcart[explore]')") from None
    cfg = config if config is None or isinstance(config, RunConfig) else load_config(config)
    if cfg is not None and cfg.motion.kind != "trapezoid":
        where = "the config" if isinstance(config, RunConfig) else config
        raise ValueError(
            f"{where}: the explorer stretches a trapezoid traverse; [motion] kind = "
            f"{cfg.motion.kind!r}"
        )
    try:  # the port must be free before the app is built
        with socket.create_server((host, port)):
            pass
    except OSError as exc:
        raise ValueError(
            f"cannot listen on {host}:{port} ({exc.strerror or exc}); choose another --port"
        ) from None
    if host not in ("127.0.0.1", "localhost", "::1"):
        say(f"note: --host {host} makes the explorer reachable from the network")
    try:  # Ctrl-C stops the server (werkzeug returns from it, or it raises here)
        run(cfg, host=host, port=port, log=log)
    except KeyboardInterrupt:
        pass
