"""The import graph: layers, no cycles, no upward imports, no private names across modules.

Issues #9 and #22. The order is read from ``docs/architecture.md`` (the one place it is
written): the subpackages in layer order, inside each its modules in order, and inside a nested
subpackage (``analysis/slowflow/``) its own modules in order, one level deeper. Every module of
``src/beamcart`` appears there once. A module may import any module of a lower layer and, inside
each package that holds it, the units listed above its own: a nested subpackage is one unit of
its parent (its siblings relate to it as to a module), and its modules follow the same rule among
themselves. A package's ``__init__`` may import its own modules (its re-exports); no module may
import the ``__init__`` of a package that holds it. Imports under ``if TYPE_CHECKING:`` are type
hints, not dependencies, and are not counted; imports inside functions are counted (a call-time
import is still a dependency).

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
#: Spaces per level of the documented list (``1. `core/```, ``   1. `version.py```, ...).
INDENT = 3


def layout(doc: str) -> list[tuple[str, list[str]]]:
    """[(package, [unit, ...]), ...] from the documented block, parents before their children.

    ``package`` is a path under ``src/beamcart`` (``"core"``, ``"analysis/slowflow"``); a unit is
    a module or a nested subpackage (listed as ``name/``), in the documented order.
    """
    block = doc.split("<!-- pipeline-order -->")[1].split("<!-- /pipeline-order -->")[0]
    out: dict[str, list[str]] = {}
    stack: list[str] = []  # the packages that hold the current line
    for line in block.splitlines():
        m = re.match(r"^( *)\d+\.\s+`(\w+)(/|\.py)`", line)
        if not m:
            continue
        depth, name, kind = len(m.group(1)) // INDENT, m.group(2), m.group(3)
        del stack[depth:]
        if len(stack) < depth:  # deeper than a package: a list under a module
            raise ValueError(f"{name}{kind} is listed under a module, not a package")
        if stack:
            out["/".join(stack)].append(name)
        elif kind != "/":
            raise ValueError(f"{name}.py is listed as a layer")
        if kind == "/":
            stack.append(name)
            out["/".join(stack)] = []
    return list(out.items())


def resolve(
    pkg_dir: Path, parts: list[str], names: list[str]
) -> list[tuple[tuple[str, ...], list[str]]]:
    """What ``from beamcart.<parts> import <names>`` names: (target, imported names) pairs.

    A target is the module's path under ``src/beamcart`` with ``"__init__"`` last where the
    import names a package itself (``from ..model import X``: its re-exports); importing a
    module or a subpackage by name (``from ..analysis import metrics``) targets that module.
    """
    where = pkg_dir.joinpath(*parts)
    if parts and where.with_suffix(".py").is_file():
        return [(tuple(parts), names)]
    if not (where / "__init__.py").is_file():  # not in the tree: kept as named
        return [(tuple(parts), names)]
    out: list[tuple[tuple[str, ...], list[str]]] = []
    for n in names:
        if (where / f"{n}.py").is_file():
            out.append(((*parts, n), []))
        elif (where / n / "__init__.py").is_file():
            out.append(((*parts, n, "__init__"), []))
        else:
            out.append(((*parts, "__init__"), [n]))
    return out


def imports(path: Path, pkg_dir: Path) -> list[tuple[tuple[str, ...], list[str]]]:
    """(target, imported names) of every beamcart import of ``path`` outside TYPE_CHECKING.

    Relative imports are resolved from the package of ``path`` (``pkg_dir`` is ``src/beamcart``).
    """
    tree = ast.parse(path.read_text())
    here = list(path.relative_to(pkg_dir).parent.parts)  # the package that holds ``path``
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
        mod = node.module.split(".") if node.module else []
        if node.level == 0:
            if not mod or mod[0] != "beamcart":
                continue
            parts = mod[1:]
        else:
            parts = [*here[: max(0, len(here) - (node.level - 1))], *mod]
        out += resolve(pkg_dir, parts, names)
    return out


def modules(pkg_dir: Path) -> dict[str, list[str]]:
    """Package -> its units (modules, ``__init__`` excluded, and nested subpackages), on disk."""
    return {
        d.relative_to(pkg_dir).as_posix(): sorted(
            [p.stem for p in d.glob("*.py") if p.stem != "__init__"]
            + [s.name for s in d.iterdir() if (s / "__init__.py").is_file()]
        )
        for d in sorted(pkg_dir.rglob("*"))
        if d.is_dir() and (d / "__init__.py").exists()
    }


def files(pkg_dir: Path) -> dict[str, list[str]]:
    """Package -> its module files (``__init__`` included, nested subpackages not)."""
    return {p: sorted(f.stem for f in (pkg_dir / p).glob("*.py")) for p in modules(pkg_dir)}


def check(src: tuple[str, ...], dst: tuple[str, ...], layer: dict[str, int], rank: dict) -> str:
    """Why module ``src`` must not import ``dst`` ("" when it may): both paths as ``imports``."""
    if dst[0] not in layer or src[0] not in layer:
        return "unknown subpackage"
    if dst == ("apps", "cli") and src != ("apps", "cli"):
        return "library code must not import the CLI"
    if layer[dst[0]] > layer[src[0]]:
        return f"upward (layer {dst[0]} above {src[0]})"
    if dst[0] != src[0] or dst == src:
        return ""
    if src[-1] == "__init__" and dst[: len(src) - 1] == src[:-1]:
        return ""  # a package's __init__ imports its own modules
    i = next((i for i, (a, b) in enumerate(zip(src, dst, strict=False)) if a != b), None)
    if i is None:
        return ""
    pkg = "/".join(src[:i])
    if dst[i] == "__init__" or rank.get((pkg, dst[i]), 1 << 30) >= rank.get((pkg, src[i]), -1):
        return f"listed below it in {pkg}/"
    return ""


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
    layer = {p: i for i, p in enumerate(p for p in listed if "/" not in p)}
    rank = {(p, m): j for p, mods in order for j, m in enumerate(mods)}
    for p, mods in order:
        if sorted(mods) != found.get(p, []) or len(mods) != len(set(mods)):
            bad.append(f"{p}/: modules listed {mods} != on disk {found.get(p, [])}")
    for p, stems in files(pkg_dir).items():
        for m in stems:
            src = (*p.split("/"), m)
            for dst, names in imports(pkg_dir / p / f"{m}.py", pkg_dir):
                where = f"{'.'.join(src)} imports {'.'.join(dst)}"
                why = check(src, dst, layer, rank)
                if why:
                    bad.append(f"{where}: {why}")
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
    assert [p for p, _ in order if "/" not in p] == [
        "core",
        "model",
        "viz",
        "control",
        "solvers",
        "analysis",
        "io",
        "apps",
    ]
    assert [p for p, _ in order if "/" in p] == ["analysis/slowflow"]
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
        # the nested subpackage: its modules among themselves, against its package's __init__,
        # and as one unit of analysis/ for the modules listed above it there
        ("analysis/slowflow/engine.py", "from .triad import Triad", "listed below it"),
        ("analysis/slowflow/kernel.py", "from . import solve", "listed below it"),
        ("analysis/slowflow/table.py", "from ...io.config import RunConfig", "upward"),
        ("analysis/slowflow/triad.py", "from .coefficients import _PATHS", "private name"),
        ("analysis/metrics.py", "from .slowflow.table import load_table", "listed below it"),
        ("analysis/spectral.py", "from . import slowflow", "listed below it"),
        ("analysis/design.py", "from beamcart.analysis.slowflow import solve", "listed below it"),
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
    (tree / "analysis" / "slowflow" / "nested.py").write_text('"""x."""\n')
    (tree / "model" / "newpkg").mkdir()
    (tree / "model" / "newpkg" / "__init__.py").write_text('"""x."""\n')
    found = violations(tree, DOC.read_text())
    assert any("analysis/" in v and "newthing" in v for v in found), found
    assert any("outside any subpackage" in v for v in found), found
    assert any("analysis/slowflow/" in v and "nested" in v for v in found), found
    assert any("model/newpkg" in v for v in found), found


def test_a_nested_subpackage_is_read_from_the_third_level_of_the_list():
    doc = """<!-- pipeline-order -->
1. `a/` -- a layer.
   1. `m.py` -- a module,
      continued.
   2. `sub/` -- a nested subpackage, one unit of a/.
      1. `x.py` -- its first module.
      2. `y.py` -- its second.
   3. `n.py` -- after it.
2. `b/` -- the next layer.
<!-- /pipeline-order -->"""
    assert layout(doc) == [("a", ["m", "sub", "n"]), ("a/sub", ["x", "y"]), ("b", [])]
