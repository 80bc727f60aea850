"""The self-contained HTML report of a reproduction (figures embedded, no network).

The page carries a tiny script that, once loaded, counts the images that decoded
(``naturalWidth > 0``) and writes ``data-rendered="K/N"`` on ``#render-check`` (the figures) and
on ``#render-check-all`` (every image of the page: figures and animations); the browser tests
(``tests/test_reproduce.py``, ``tests/test_animate.py``) load the page in headless Chromium and
read those attributes back.

The animations (``summary["animations"]``, GIFs) are shown side by side near the top; the
figures of the gain design and of the robustness study (``study_*``, if the reproduction found
them) get their own section; every figure and animation has a caption saying what to look at,
with numbers from ``summary.json``.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

from ..core.fileio import write_text

__all__ = ["write_report"]

_CSS = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;font-size:13px;margin:1em 0}
td,th{border:1px solid #bbb;padding:3px 7px;text-align:right}
th{background:#eee} td:first-child,th:first-child{text-align:left}
figure{margin:2em 0;border-top:1px solid #ddd;padding-top:1em}
figure img{max-width:100%} figcaption{font-size:14px;color:#444;margin-top:.4em}
.anims{display:flex;gap:12px;flex-wrap:wrap;margin:1em 0}
.anim{flex:1 1 300px;min-width:300px} .anim img{width:100%;border:1px solid #ddd}
.anim p{font-size:13px;color:#444;margin:.3em 0}
code{background:#f4f4f4;padding:1px 4px}
"""

_CHECK = """
<div id="render-check" data-rendered="pending"></div>
<div id="render-check-all" data-rendered="pending"></div>
<script>
window.addEventListener('load', function () {
  var imgs = document.querySelectorAll('figure img');
  var ok = 0;
  imgs.forEach(function (im) { if (im.complete && im.naturalWidth > 0) { ok += 1; } });
  document.getElementById('render-check').setAttribute('data-rendered', ok + '/' + imgs.length);
  var all = document.querySelectorAll('img');
  var okAll = 0;
  all.forEach(function (im) { if (im.complete && im.naturalWidth > 0) { okAll += 1; } });
  document.getElementById('render-check-all')
    .setAttribute('data-rendered', okAll + '/' + all.length);
});
</script>
"""


def _fmt(v: Any) -> str:
    if v is None:
        return "&ndash;"
    if isinstance(v, float):
        return f"{v:.3g}"
    return html.escape(str(v))


def _env(c: dict[str, Any], t: str) -> str:
    """Format a tip envelope, marked when it lies below the run's noise floor."""
    v = c["tip"]["envelope"][t]
    if v is not None and t in c["tip"].get("envelope_below_noise_floor", []):
        floor = c["noise_floor"]["amplitude"]
        return f"<i>{_fmt(v)}</i>&nbsp;(&lt;&nbsp;floor&nbsp;{floor:.0e})"
    return _fmt(v)


def _vib(e: dict[str, Any]) -> str:
    """Format the residual vibration energy ratio, marked at the noise floor."""
    v = e["final_over_initial"]
    if e.get("final_at_noise_floor"):
        return f"<i>{_fmt(v)}</i>&nbsp;(&lt;&nbsp;floor&nbsp;{e['noise_floor_ratio']:.0e})"
    return _fmt(v)


def _cases_table(summary: dict[str, Any]) -> str:
    rows = [
        "<tr><th>case</th><th>formulation</th><th>K_dp</th><th>K_dq</th><th>max |tip|</th>"
        "<th>tip env t=200</th><th>tip env t=400</th><th>tip settling t</th><th>max |q|</th>"
        "<th>max |p|</th><th>E_vib(400)/E_vib(0)</th><th>steps</th></tr>"
    ]
    for name, c in summary["cases"].items():
        ctl = c["config"]["controller"]
        rows.append(
            "<tr>"
            + "".join(
                f"<td>{x}</td>"
                for x in (
                    html.escape(name),
                    html.escape(c["config"]["system"]["formulation"]),
                    _fmt(ctl["kdp"]),
                    _fmt(ctl["kdq"]),
                    _fmt(c["tip"]["max_abs"]),
                    _env(c, "200"),
                    _env(c, "400"),
                    _fmt(c["tip"]["settling_time"]),
                    _fmt(c["q"]["max_abs"]),
                    _fmt(c["p"]["max_abs"]),
                    _vib(c["energy"]),
                    _fmt(c["solver"]["steps"]),
                )
            )
            + "</tr>"
        )
    return "<table>" + "".join(rows) + "</table>"


def _ratio_cell(cmp: dict[str, Any]) -> str:
    """Format a suppression ratio, or its lower bound and floor when the tuned value is noise."""
    if cmp["at_noise_floor"]:
        return (
            f"&ge;&nbsp;{cmp['lower_bound']:.1e} <small>(the tuned envelope is below the noise "
            f"floor {cmp['noise_floor']:.0e} = 10 atol)</small>"
        )
    return _fmt(cmp["ratio"])


def _suppression_table(summary: dict[str, Any]) -> str:
    rows = [
        "<tr><th>formulation</th><th>env ratio t=200</th><th>env ratio t=400</th>"
        "<th>noise floor</th><th>settling tuned</th><th>settling detuned</th></tr>"
    ]
    for form, s in summary["suppression"].items():
        rows.append(
            "<tr>"
            + "".join(
                f"<td>{x}</td>"
                for x in (
                    html.escape(form),
                    _ratio_cell(s["tip_envelope"]["200"]),
                    _ratio_cell(s["tip_envelope"]["400"]),
                    f"{s['noise_floor']:.0e}",
                    _fmt(s["settling_time_tuned"]),
                    _fmt(s["settling_time_detuned"]),
                )
            )
            + "</tr>"
        )
    return "<table>" + "".join(rows) + "</table>"


def _b64(path: Path) -> str:
    return base64.b64encode(path.read_bytes()).decode("ascii")


def _figure(out: Path, name: str, summary: dict[str, Any]) -> str:
    cap = html.escape(summary["captions"].get(name, ""))
    return (
        f"<figure id='{name}'><img alt='{name}' src='data:image/png;base64,"
        f"{_b64(out / f'{name}.png')}'><figcaption><b>{name}</b>: {cap}</figcaption></figure>"
    )


def _animations(out: Path, summary: dict[str, Any]) -> list[str]:
    anims = summary.get("animations") or {}
    if not anims:
        return []
    parts = [
        "<h2>See it move: energy exchange, suppression, and the detuned control</h2>",
        "<p>The beam v(x, t) drawn from the modal coordinates, the cart at s(t) on it and the "
        "mass at its offset (p along, q across), all displacements exaggerated by the factor "
        "shown on each frame (the same for the three); below, the tip, p and q with a cursor. "
        "The three have the same frames (frame k shows the same time t in each; each starts "
        "when the page has loaded it, so compare the times in their captions).</p>"
        "<div class='anims'>",
    ]
    for name, a in anims.items():
        parts.append(
            f"<div class='anim' id='anim-{html.escape(name)}'><img alt='animation {name}' "
            f"src='data:image/gif;base64,{_b64(out / a['path'])}'>"
            f"<p><b>{html.escape(name)}</b>: {html.escape(a['caption'])}</p></div>"
        )
    parts.append("</div>")
    return parts


def _studies(out: Path, summary: dict[str, Any]) -> list[str]:
    st = summary.get("studies") or {}
    names = [n for n in summary["figures"] if n.startswith("study_")]
    parts = ["<h2>Gain design and response-based tuning</h2>"]
    if not names:
        why = st.get("why", "not part of this reproduction")
        return [*parts, f"<p>Not included: {html.escape(why)}.</p>"]
    parts.append(
        "<p>From the studies of <code>docs/design.md</code> (optimal damping gains under stroke "
        "limits, <code>beamcart design</code>) and <code>docs/response_tuning.md</code> (tuning "
        'from the measured tip frequency, <code>kind = "response_tuned"</code>): their stored '
        "figures and results, shipped with beamcart (<code>beamcart/apps/studies</code>; the "
        "numbers quoted are in <code>summary.json</code>, <code>studies</code>).</p>"
    )
    return parts + [_figure(out, n, summary) for n in names]


def write_report(out: Path, summary: dict[str, Any]) -> Path:
    """Write ``out/report.html`` from ``summary`` and the figures and animations in ``out``.

    Parameters
    ----------
    out : Path
        The reproduction folder (``<name>.png`` for every name of ``summary["figures"]``, the
        GIFs of ``summary["animations"]``).
    summary : dict
        The reproduction's ``summary.json``.

    Returns
    -------
    Path
        ``out / "report.html"``.
    """
    parts = [
        f"<!doctype html><html><head><meta charset='utf-8'><title>beamcart reproduction"
        f"</title><style>{_CSS}</style></head><body>",
        "<h1>beamcart: reproduction of the thesis, chapters 3 and 4</h1>",
        f"<p>beamcart {html.escape(summary['beamcart_version'])}, mode "
        f"<code>{html.escape(summary['mode'])}</code>, "
        f"{summary['wall_time_s']:.1f} s. Numbers below come from <code>summary.json</code> "
        "in this folder; rerun with <code>beamcart reproduce</code>.</p>",
        "<h2>Cases (Table 4.1 and controls)</h2>",
        "<p>E_vib is the residual vibration energy, measured about the quasi-static equilibrium "
        "(the mass's static offset under the cart's acceleration is not vibration; "
        "<code>beamcart.metrics.vibration_energy</code>). Values in <i>italics</i> are below the "
        "run's noise floor (tip envelope 10 atol; energy ratio (10 atol / initial amplitude)"
        "<sup>2</sup>) and are integration noise, not measurements.</p>",
        _cases_table(summary),
        "<h2>Suppression: tuned + damped against detuned + same damping</h2>",
        "<p>Ratio of tip envelopes, detuned over tuned (above 1: tuning helps). Where the tuned "
        "envelope is below the noise floor (10 x atol) the ratio is not a measurement; only the "
        "lower bound detuned / floor is given.</p>",
        _suppression_table(summary),
        *_animations(out, summary),
        "<h2>Figures</h2>",
    ]
    parts += [_figure(out, n, summary) for n in summary["figures"] if not n.startswith("study_")]
    if "studies" in summary:
        parts += _studies(out, summary)
    parts.append(_CHECK)
    parts.append("</body></html>")
    text = "\n".join(parts)
    return write_text(out / "report.html", text)
