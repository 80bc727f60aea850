"""The import graph: layers, no cycles, no upward imports, no private names across modules.

Issues #9 and #22. The order is read from ``docs/architecture.md`` (the one place it is
written): the subpackages in layer order, and inside each its modules in order. Every module of
``src/beamcart`` appears there once. A module may import any module of a lower layer and the
modules listed above it in its own subpackage; a subpackage's ``__init__`` may import its own
modules. Imports under ``if TYPE_CHECKING:`` are type hints, not dependencies, and are not
counted; imports inside functions are counted (a call-time import is still a dependency).

No module imports a private (``_``-prefixed) module or name of SciPy or any other package:
those change without notice between releases (issue #22 removed the last ones, SciPy's DOP853
coefficients and ``RungeKutta``).

Both checkers run on the real tree and on a temporary copy with a deliberately bad import, so
that a checker that found nothing would fail here.
"""

from __future__ import annotations

import ast
import re
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "src" / "beamcart"
DOC = ROOT / "docs" / "architecture.md"
#: Files of the package root that sit outside the layers: the public names, ``python -m`` and
#: the old-name import hook.
OUTSIDE = ("__init__", "__main__", "_moved")


def layout(doc: str) -> list[tuple[str, list[str]]]:
    """[(subpackage, [module, ...]), ...] in layer order, from the documented block."""
    block = doc.split("<!-- pipeline-order -->")[1].split("<!-- /pipeline-order -->")[0]
    out: list[tuple[str, list[str]]] = []
    for line in block.splitlines():
        top = re.match(r"^\d+\.\s+`(\w+)/`", line)
        sub = re.match(r"^\s+\d+\.\s+`(\w+)\.py`", line)
        if top:
            out.append((top.group(1), []))
        elif sub:
            out[-1][1].append(sub.group(1))
    return out


def imports(path: Path, pkg: str) -> list[tuple[str, str, list[str]]]:
    """(subpackage, module, imported names) of every beamcart import outside TYPE_CHECKING.

    ``module`` is ``"__init__"`` where the import names the subpackage itself (its re-exports).
    ``pkg`` is the subpackage of ``path`` (``""`` for the package root).
    """
    tree = ast.parse(path.read_text())
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in ast.walk(node):
                skip.add(id(sub))
    out = []
    for node in ast.walk(tree):
        if id(node) in skip or not isinstance(node, ast.ImportFrom):
            continue
        names = [a.name for a in node.names]
        if node.level == 0:
            if not (node.module or "").startswith("beamcart"):
                continue
            parts = (node.module or "").split(".")[1:]
        else:
            base = [pkg] if pkg and node.level == 1 else []
            parts = [*base, *(node.module.split(".") if node.module else [])]
        if len(parts) >= 2:
            out.append((parts[0], parts[1], names))
        elif len(parts) == 1:
            # `from ..analysis import metrics` (modules) or `from ..model import X` (re-exports)
            mods = {p.stem for p in (path.parents[1] / parts[0]).glob("*.py")} if pkg else set()
            if not pkg:
                mods = {p.stem for p in (path.parent / parts[0]).glob("*.py")}
            for n in names:
                out.append((parts[0], n if n in mods else "__init__", [] if n in mods else [n]))
        else:  # `from . import x` at the package root
            out += [(n, "__init__", []) for n in names]
    return out


def modules(pkg_dir: Path) -> dict[str, list[str]]:
    """Subpackage -> its modules (``__init__`` excluded), as found on disk."""
    return {
        d.name: sorted(p.stem for p in d.glob("*.py") if p.stem != "__init__")
        for d in sorted(pkg_dir.iterdir())
        if d.is_dir() and (d / "__init__.py").exists()
    }


def violations(pkg_dir: Path, doc: str) -> list[str]:
    """Everything the layering rule forbids, as readable lines (empty: the tree is sound)."""
    order = layout(doc)
    bad = []
    listed = [p for p, _ in order]
    found = modules(pkg_dir)
    if sorted(listed) != sorted(found) or len(listed) != len(set(listed)):
        bad.append(f"subpackages listed {listed} != on disk {sorted(found)}")
    stray = sorted(p.stem for p in pkg_dir.glob("*.py") if p.stem not in OUTSIDE)
    if stray:
        bad.append(f"modules outside any subpackage: {stray}")
    layer = {p: i for i, p in enumerate(listed)}
    rank = {(p, m): j for p, mods in order for j, m in enumerate(mods)}
    for p, mods in order:
        if sorted(mods) != found.get(p, []) or len(mods) != len(set(mods)):
            bad.append(f"{p}/: modules listed {mods} != on disk {found.get(p, [])}")
    for p, mods in found.items():
        for m in [*mods, "__init__"]:
            for tp, tm, names in imports(pkg_dir / p / f"{m}.py", p):
                where = f"{p}.{m} imports {tp}.{tm}"
                if tp not in layer or p not in layer:
                    bad.append(f"{where}: unknown subpackage")
                elif tp == "apps" and tm == "cli" and (p, m) != ("apps", "cli"):
                    bad.append(f"{where}: library code must not import the CLI")
                elif layer[tp] > layer[p]:
                    bad.append(f"{where}: upward (layer {tp} above {p})")
                elif tp == p and m != "__init__" and tm != m:
                    if tm == "__init__" or rank.get((tp, tm), 1 << 30) >= rank.get((p, m), -1):
                        bad.append(f"{where}: listed below it in {p}/")
                bad += [
                    f"{where}: private name {n}"
                    for n in names
                    if n.startswith("_") and n not in ("__version__", "__all__")
                ]
    return bad


def private_imports(pkg_dir: Path) -> list[str]:
    """Imports of a private (``_``-prefixed) module or name of another package (not stdlib).

    ``from scipy.integrate._ivp import rk`` and ``from scipy.integrate import _ivp`` are such
    imports (a private module can change or vanish in any release); beamcart's own relative
    imports are the layering rule's business, and the standard library's ``__future__`` is fine.
    """
    bad = []
    for path in sorted(pkg_dir.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                mods = [(a.name, a.name.split(".")) for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                parts = node.module.split(".")
                mods = [(node.module, parts)]
                mods += [(f"{node.module}.{a.name}", [*parts, a.name]) for a in node.names]
            else:
                continue
            for name, parts in mods:
                top = parts[0]
                if top in ("beamcart", "__future__") or top in sys.stdlib_module_names:
                    continue
                if any(p.startswith("_") for p in parts):
                    rel = path.relative_to(pkg_dir).as_posix()
                    bad.append(f"{rel}:{node.lineno} imports the private {name}")
                    break  # one line per import statement
    return bad


def test_no_module_imports_a_private_module_of_another_package():
    assert private_imports(PKG) == []


@pytest.mark.parametrize(
    "line",
    [
        "from scipy.integrate._ivp import dop853_coefficients",
        "from scipy.integrate._ivp.rk import RungeKutta",
        "import scipy.integrate._ivp.rk",
        "from scipy.integrate import _ivp",
    ],
)
def test_the_private_import_check_finds_a_deliberately_bad_import(tmp_path, line):
    tree = tmp_path / "beamcart"
    shutil.copytree(PKG, tree, ignore=shutil.ignore_patterns("__pycache__"))
    path = tree / "solvers" / "tableaux.py"
    path.write_text(path.read_text() + f"\n\ndef _bad():\n    {line}\n")
    found = private_imports(tree)
    assert len(found) == 1 and found[0].startswith("solvers/tableaux.py:"), found


def test_the_tree_follows_the_documented_layers():
    assert violations(PKG, DOC.read_text()) == []


def test_every_layer_and_module_is_documented_once():
    order = layout(DOC.read_text())
    assert [p for p, _ in order] == [
        "core",
        "model",
        "viz",
        "control",
        "solvers",
        "analysis",
        "io",
        "apps",
    ]
    assert {p: sorted(m) for p, m in order} == modules(PKG)


@pytest.mark.parametrize(
    ("file", "line", "expect"),
    [
        ("model/basis.py", "from ..solvers.result import Result", "upward"),
        ("model/params.py", "from .kernel import make_kernel", "listed below it"),
        ("core/fileio.py", "from ..apps import reproduce", "upward"),
        ("io/sweep.py", "from ..apps import cli", "must not import the CLI"),
        ("analysis/metrics.py", "from ..apps.cli import main", "must not import the CLI"),
        ("control/tuning.py", "from ..model.kernel import _cholesky_solve", "private name"),
        ("viz/plots.py", "from beamcart.io.config import RunConfig", "upward"),
    ],
)
def test_the_checker_finds_a_deliberately_bad_import(tmp_path, file, line, expect):
    tree = tmp_path / "beamcart"
    shutil.copytree(PKG, tree, ignore=shutil.ignore_patterns("__pycache__"))
    path = tree / file
    path.write_text(path.read_text() + f"\n\ndef _bad():\n    {line}\n")
    found = violations(tree, DOC.read_text())
    assert any(file.replace("/", ".").removesuffix(".py") in v and expect in v for v in found), (
        found
    )


def test_the_checker_finds_an_undocumented_module(tmp_path):
    tree = tmp_path / "beamcart"
    shutil.copytree(PKG, tree, ignore=shutil.ignore_patterns("__pycache__"))
    (tree / "analysis" / "newthing.py").write_text('"""x."""\n')
    (tree / "stray.py").write_text('"""x."""\n')
    found = violations(tree, DOC.read_text())
    assert any("analysis/" in v and "newthing" in v for v in found), found
    assert any("outside any subpackage" in v for v in found), found
