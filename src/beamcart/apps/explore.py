"""The interactive explorer: a local Dash web app that re-simulates on every change.

Controls: the mass ratio m, the damping gains K_dp and K_dq, tuning on/off (the internal-
resonance controller or constant gains at the base config's springs), the cart's travel time
(the base trapezoid stretched to it), the initial tip amplitude and the formulation. Every
change builds a config mapping from the base config and the fields, validates it with
:func:`beamcart.config.parse_config` (so a bad value gives the same one-line message as the
CLI, ``beamcart: error: [section] field = ... must be ...``, shown in the page while the last
good result stays on screen), simulates it within the explorer's budget (:data:`MAX_SAMPLES`
output samples, :data:`MAX_STEPS` solver steps: :func:`simulate_bounded`; a newer change
cancels the run in progress) and redraws the time response with the tip envelope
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
import dataclasses
import tempfile
import threading
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis import metrics, spectral
from ..io.config import RunConfig, parse_config
from ..model.params import FORMULATIONS, check_real
from ..solvers.checks import REFUSE_FACTOR

__all__ = [
    "CONTROLS",
    "DEFAULT_HOST",
    "MAX_SAMPLES",
    "MAX_STEPS",
    "budget_text",
    "build_app",
    "config_for",
    "figures",
    "run",
    "serve",
    "simulate_bounded",
    "travel_limit",
]

#: Where the explorer listens unless told otherwise (never the network by default).
DEFAULT_HOST = "127.0.0.1"
#: Points per trace sent to the browser (the run's samples are decimated to about this many).
MAX_POINTS = 4000
#: The explorer's budget per run, so that a change is answered within about two seconds and
#: the server stays small (``beamcart run`` has its own, larger limits): output sample
#: intervals (t_end / sample_dt; 200,000 samples take ~70 MB and 0.3 s on Set 2) ...
MAX_SAMPLES = 200_000
#: ... and solver steps (about 3.5 us each on Set 2: 500,000 steps ~1.8 s). Runs whose step
#: estimate exceeds it are refused before they start (:func:`beamcart.solvers.checks.
#: step_estimate`, as ``check_feasible`` does for ``max_steps``); a run that reaches it stops.
MAX_STEPS = 500_000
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


def travel_limit(base: RunConfig) -> float:
    """Return the longest cart travel time the explorer runs from ``base``.

    The run lasts ``base.t_end`` scaled with the travel time, sampled at ``base``'s
    ``sample_dt``: the longest travel gives :data:`MAX_SAMPLES` sample intervals.

    Parameters
    ----------
    base : RunConfig
        The starting config (a trapezoid traverse).

    Returns
    -------
    float
    """
    t3 = _travel(base.to_dict()["motion"])
    return t3 * MAX_SAMPLES * base.solver.sample_dt / base.t_end


def budget_text(base: RunConfig) -> str:
    """Return the line in which the page states its budget.

    Parameters
    ----------
    base : RunConfig
        The starting config.

    Returns
    -------
    str
    """
    return (
        f"Each run is bounded: at most {MAX_SAMPLES:,} output samples (a cart travel time up to "
        f"{travel_limit(base):g} at sample_dt = {base.solver.sample_dt:g}) and {MAX_STEPS:,} "
        "solver steps (about 2 s); a new change cancels the run in progress. beamcart run has "
        "no such budget."
    )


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
    ValueError
        A :class:`beamcart.config.ConfigError` naming the section and field, as
        ``beamcart run`` would for the same value in a config file; for the travel time, a
        message naming that field and its range, up to :func:`travel_limit`.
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
    mot = d["motion"]
    if mot.get("kind") == "trapezoid":
        budget = (
            f"the explorer's budget of {MAX_SAMPLES:,} output samples per run, at sample_dt = "
            f"{base.solver.sample_dt:g}"
        )
        label = CONTROLS["travel"][0]  # the field as the page names it, not [motion] t3
        travel = check_real(
            label, _number(values["travel"]), lo=0.0, lo_open=True, hi=travel_limit(base),
            hi_from=budget,
        )  # fmt: skip
        f = travel / float(mot["t3"])
        mot.update(t1=mot["t1"] * f, t2=mot["t2"] * f, t3=travel)
        d["solver"]["t_end"] = base.t_end * f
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


#: The fields a step estimate can blame (``stiffest_rate``'s names), by key of :data:`CONTROLS`.
_RATE_FIELDS = {"the damping gain kdp": "kdp", "the damping gain kdq": "kdq"}


def simulate_bounded(cfg: RunConfig, cancel: threading.Event | None = None) -> Any:
    """Simulate a config within the explorer's budget (:data:`MAX_SAMPLES`, :data:`MAX_STEPS`).

    The run is the one ``beamcart run`` makes (same checks, samples and hash), except that it
    is refused when its step estimate is over :data:`MAX_STEPS` and stops if it reaches it.

    Parameters
    ----------
    cfg : RunConfig
        The run.
    cancel : threading.Event, optional
        Set it to stop the run at its next check (between compiled calls, about every 0.1 s):
        the result is then incomplete, ``interrupted by the user``.

    Returns
    -------
    Result

    Raises
    ------
    ValueError
        For a run over the budget, naming the field to change (and whatever ``beamcart run``
        refuses, with its message).
    RuntimeError
        If the run stopped at the step budget or failed (not when cancelled).
    """
    from ..solvers.checks import step_estimate
    from ..solvers.simulate import finish, integrate_prepared, prepare

    t_end, dt = cfg.t_end, cfg.solver.sample_dt
    if t_end / dt > MAX_SAMPLES * (1 + 1e-12):
        raise ValueError(
            f"t_end = {t_end:g} at sample_dt = {dt:g} gives {t_end / dt:.3g} output samples, "
            f"more than the explorer's budget of {MAX_SAMPLES:,} per run"
        )
    ctl = cfg.bound_controller
    prep = prepare(cfg.plant_system, cfg.motion, cfg.initial, None, ctl, solver=cfg.solver)
    opts = dataclasses.replace(prep.options, max_steps=min(prep.options.max_steps, MAX_STEPS))
    stab, acc, rate, what = step_estimate(prep.kernel, t_end, opts, prep.sampled)
    if stab > MAX_STEPS or acc > REFUSE_FACTOR * MAX_STEPS:
        key = _RATE_FIELDS.get(what)
        who = "this run" if key is None else f"{CONTROLS[key][0]} = {getattr(ctl, key):g}"
        fix = "shorten the cart travel time" if key is None else "lower it"
        raise ValueError(
            f"{who} needs at least {stab:.3g} solver steps for stability and about {acc:.3g} "
            f"for rtol = {opts.rtol:g} over t = 0..{t_end:g} ({what} has rate {rate:.3g} per "
            f"unit time), over the explorer's budget of {MAX_STEPS:,} steps per run; {fix}"
        )
    wall = integrate_prepared(
        dataclasses.replace(prep, options=opts), interrupted=cancel or threading.Event()
    )
    r = finish(prep, wall, cfg.scales)  # under the config's own options: its own hash
    if not r.complete and not (cancel is not None and cancel.is_set()):
        if r.stats.steps >= opts.max_steps:
            raise RuntimeError(
                f"the run used the explorer's budget of {MAX_STEPS:,} solver steps by t = "
                f"{float(r.t[-1]):g} of {t_end:g}; lower "
                "the damping gains or shorten the cart travel time"
            )
        raise RuntimeError(f"the run stopped early: {r.stats.message}")
    return r


class _Runner:
    """The explorer's simulations: one at a time, bounded, the newest change first.

    Every change takes a new generation and cancels the run in progress (its ``cancel`` event,
    which :func:`simulate_bounded` checks about every 0.1 s); a request overtaken by a newer
    one gets None (nothing to draw). Finished runs are kept by config hash (the last ``size``),
    so the animation button re-uses the plotted run.
    """

    def __init__(self, size: int = 4) -> None:
        self._done: OrderedDict[str, Any] = OrderedDict()
        self._size = size
        self._lock = threading.Lock()  # guards the fields
        self._one = threading.Lock()  # one simulation at a time (memory, cores)
        self._generation = 0
        self._cancel: threading.Event | None = None

    def cached(self) -> list[str]:
        """Return the config hashes of the kept runs, oldest first."""
        with self._lock:
            return list(self._done)

    def supersede(self) -> int:
        """Start a new generation: cancel the run in progress; return the generation."""
        with self._lock:
            self._generation += 1
            if self._cancel is not None:
                self._cancel.set()
            return self._generation

    def result(self, cfg: RunConfig, newest: bool = True) -> Any:
        """Return the run of ``cfg``, or None if a newer change overtook it.

        Parameters
        ----------
        cfg : RunConfig
            The run.
        newest : bool
            A change of the fields (it cancels the run in progress); False for a request that
            only needs a run (the animation), which a newer change cancels in turn.

        Returns
        -------
        Result or None
        """
        key = cfg.digest()
        if newest:
            gen = self.supersede()
        else:
            with self._lock:
                gen = self._generation
        with self._lock:
            if key in self._done:
                self._done.move_to_end(key)
                return self._done[key]
        with self._one:
            with self._lock:
                if key in self._done:
                    return self._done[key]
                if gen != self._generation:
                    return None
                cancel = self._cancel = threading.Event()
            try:
                r = simulate_bounded(cfg, cancel)
            finally:
                with self._lock:
                    if self._cancel is cancel:
                        self._cancel = None
        if cancel.is_set():
            return None
        with self._lock:
            self._done[key] = r
            while len(self._done) > self._size:
                self._done.popitem(last=False)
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
    runner = _Runner()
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
                budget_text(base),
                id="budget",
                style={"fontSize": "12px", "color": "#555", "marginTop": "0.4em"},
            ),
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
        nu = dash.no_update
        try:
            cfg = config_for(base, values(*args))
        except ValueError as exc:
            runner.supersede()  # a change all the same: the run in progress is not wanted
            return nu, nu, nu, nu, _error_text(exc)
        try:
            r = runner.result(cfg)
        except (ValueError, RuntimeError) as exc:
            return nu, nu, nu, nu, _error_text(exc)
        if r is None:  # overtaken by a newer change, whose request draws
            return nu, nu, nu, nu, nu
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
            r = runner.result(config_for(base, values(*args)), newest=False)
        except (ValueError, RuntimeError) as exc:
            return dash.no_update, _error_text(exc)
        if r is None:
            return dash.no_update, "cancelled by a newer change"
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
