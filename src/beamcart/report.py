"""The self-contained HTML report of a reproduction (figures embedded, no network).

The page carries a tiny script that, once loaded, counts the images that decoded
(``naturalWidth > 0``) and writes ``data-rendered="K/N"`` on ``#render-check``; the browser test
(``tests/test_reproduce.py``, the browser test) loads the page in headless Chromium and reads
that attribute back.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

from .fileio import atomic_write

__all__ = ["write_report"]

_CSS = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;font-size:13px;margin:1em 0}
td,th{border:1px solid #bbb;padding:3px 7px;text-align:right}
th{background:#eee} td:first-child,th:first-child{text-align:left}
figure{margin:2em 0;border-top:1px solid #ddd;padding-top:1em}
figure img{max-width:100%} figcaption{font-size:14px;color:#444;margin-top:.4em}
code{background:#f4f4f4;padding:1px 4px}
"""

_CHECK = """
<div id="render-check" data-rendered="pending"></div>
<script>
window.addEventListener('load', function () {
  var imgs = document.querySelectorAll('figure img');
  var ok = 0;
  imgs.forEach(function (im) { if (im.complete && im.naturalWidth > 0) { ok += 1; } });
  document.getElementById('render-check').setAttribute('data-rendered', ok + '/' + imgs.length);
});
</script>
"""


def _fmt(v: Any) -> str:
    if v is None:
        return "&ndash;"
    if isinstance(v, float):
        return f"{v:.3g}"
    return html.escape(str(v))


def _cases_table(summary: dict[str, Any]) -> str:
    rows = [
        "<tr><th>case</th><th>formulation</th><th>K_dp</th><th>K_dq</th><th>max |tip|</th>"
        "<th>tip env t=200</th><th>tip env t=400</th><th>tip settling t</th><th>max |q|</th>"
        "<th>max |p|</th><th>E(400)/E(0)</th><th>steps</th></tr>"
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
                    _fmt(c["tip"]["envelope"]["200"]),
                    _fmt(c["tip"]["envelope"]["400"]),
                    _fmt(c["tip"]["settling_time"]),
                    _fmt(c["q"]["max_abs"]),
                    _fmt(c["p"]["max_abs"]),
                    _fmt(c["energy"]["final_over_initial"]),
                    _fmt(c["solver"]["steps"]),
                )
            )
            + "</tr>"
        )
    return "<table>" + "".join(rows) + "</table>"


def _suppression_table(summary: dict[str, Any]) -> str:
    rows = [
        "<tr><th>formulation</th><th>env ratio t=200</th><th>env ratio t=400</th>"
        "<th>settling tuned</th><th>settling detuned</th></tr>"
    ]
    for form, s in summary["suppression"].items():
        rows.append(
            "<tr>"
            + "".join(
                f"<td>{x}</td>"
                for x in (
                    html.escape(form),
                    _fmt(s["tip_envelope_ratio_t200"]),
                    _fmt(s["tip_envelope_ratio_t400"]),
                    _fmt(s["settling_time_tuned"]),
                    _fmt(s["settling_time_detuned"]),
                )
            )
            + "</tr>"
        )
    return "<table>" + "".join(rows) + "</table>"


def write_report(out: Path, summary: dict[str, Any]) -> Path:
    """Write ``out/report.html`` from ``summary`` and the PNG figures in ``out``."""
    parts = [
        f"<!doctype html><html><head><meta charset='utf-8'><title>beamcart reproduction"
        f"</title><style>{_CSS}</style></head><body>",
        "<h1>beamcart: reproduction of the thesis, chapters 3 and 4</h1>",
        f"<p>beamcart {html.escape(summary['beamcart_version'])}, mode "
        f"<code>{html.escape(summary['mode'])}</code>, "
        f"{summary['wall_time_s']:.1f} s. Numbers below come from <code>summary.json</code> "
        "in this folder; rerun with <code>beamcart reproduce</code>.</p>",
        "<h2>Cases (Table 4.1 and controls)</h2>",
        _cases_table(summary),
        "<h2>Suppression: tuned + damped against detuned + same damping</h2>",
        "<p>Ratio of tip envelopes, detuned over tuned (above 1: tuning helps).</p>",
        _suppression_table(summary),
        "<h2>Figures</h2>",
    ]
    for name in summary["figures"]:
        png = out / f"{name}.png"
        data = base64.b64encode(png.read_bytes()).decode("ascii")
        cap = html.escape(summary["captions"].get(name, ""))
        parts.append(
            f"<figure id='{name}'><img alt='{name}' src='data:image/png;base64,{data}'>"
            f"<figcaption><b>{name}</b>: {cap}</figcaption></figure>"
        )
    parts.append(_CHECK)
    parts.append("</body></html>")
    text = "\n".join(parts)
    return atomic_write(out / "report.html", lambda tmp: tmp.write_text(text, encoding="utf-8"))
