"""The README's Python example runs as written (examples are tests)."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")


def test_readme_python_example_runs(tmp_path, monkeypatch):
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    (code,) = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)
    r = ns["r"]
    assert r.complete
    assert r.gains["kdq"][r.t < 50].max() == 0.0 and r.gains["kdq"][r.t >= 50].min() == 0.3
    assert (tmp_path / "set2.nc").exists()
