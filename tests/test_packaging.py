"""Packaging (issue #22): what an installed wheel needs is in it, and the packaging files agree.

The library reads no file of the repository (``docs/architecture.md``, "Data the library
ships"): an AST scan of ``src/beamcart`` fails on a module that names the repository's ``docs/``
folder as a path or walks out of the package from ``__file__`` to find it, and the scan is
itself tested on the code it replaced. ``LICENSE``, ``CHANGELOG.md`` and ``CITATION.cff`` exist
and agree with ``pyproject.toml`` and ``beamcart.__version__``; the extras do not repeat each
other and every requirement has a lower bound.
"""

from __future__ import annotations

import ast
import fnmatch
import re
import tomllib
from pathlib import Path

import pytest

import beamcart

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "beamcart"
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))

#: A string that is a path into docs/ (``"docs"``, ``"docs/data/x.json"``, ``"../docs/img"``),
#: not prose that mentions a page (``"see docs/design.md for ..."``).
DOCS_PATH = re.compile(r"/?(?:\.\./)*docs(?:/[\w.\-*]*)*")


def _docstrings(tree: ast.AST) -> set[int]:
    """``id`` of every docstring constant (module, class, function)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                out.add(id(body[0].value))
    return out


def _uses_file(node: ast.AST) -> bool:
    return any(isinstance(n, ast.Name) and n.id == "__file__" for n in ast.walk(node))


def _parent_chain(node: ast.AST) -> int:
    """How many ``.parent`` steps end at ``node`` (``x.parent.parent`` -> 2)."""
    n = 0
    while isinstance(node, ast.Attribute) and node.attr == "parent":
        n += 1
        node = node.value
    return n


def docs_references(source: str, depth: int) -> list[str]:
    """Where ``source`` refers to the repository's docs/ folder, as ``"line N: what"``.

    ``depth`` is how many folders the module sits below ``beamcart/`` (``apps/reproduce.py``:
    1): from ``__file__``, ``parents[depth]`` (``depth + 1`` steps of ``.parent``) is the
    package, one step more is outside it.
    """
    tree = ast.parse(source)
    skip = _docstrings(tree)
    found = []
    for node in ast.walk(tree):
        line = getattr(node, "lineno", "?")
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in skip:
            if DOCS_PATH.fullmatch(node.value):
                found.append(f"line {line}: path string {node.value!r}")
        elif (
            isinstance(node, ast.Subscript)
            and isinstance(node.value, ast.Attribute)
            and node.value.attr == "parents"
            and isinstance(node.slice, ast.Constant)
            and isinstance(node.slice.value, int)
            and node.slice.value > depth
            and _uses_file(node)
        ):
            found.append(f"line {line}: parents[{node.slice.value}] of __file__ leaves the package")
        elif (
            isinstance(node, ast.Attribute)
            and node.attr == "parent"
            and _parent_chain(node) > depth + 1
            and _uses_file(node)
        ):
            found.append(f"line {line}: {_parent_chain(node)} x .parent of __file__ leaves it")
    return found


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_the_scan_sees_the_package():
    assert len(_modules()) > 30 and PACKAGE / "apps" / "reproduce.py" in _modules()


@pytest.mark.parametrize("path", _modules(), ids=lambda p: p.relative_to(PACKAGE).as_posix())
def test_no_library_module_refers_to_the_repository_docs(path):
    depth = len(path.relative_to(PACKAGE).parts) - 1
    assert docs_references(path.read_text(encoding="utf-8"), depth) == [], (
        f"{path.relative_to(ROOT)} reads the repository's docs/: an installed wheel has none; "
        "ship the file as package data (docs/architecture.md, 'Data the library ships')"
    )


def test_the_scan_finds_the_reader_it_replaced_and_spares_prose():
    old = '''
"""Module docstring: numbers from ``docs/data/design_set2.json``."""
from pathlib import Path


def _docs_dir():
    """Find the repository's docs/ folder beside the package."""
    d = Path(__file__).resolve().parents[3] / "docs"
    return d if (d / "img").is_dir() else None


def _read(docs):
    return (docs / "data" / "design_set2.json").read_text()


ROOT = Path(__file__).parent.parent.parent
IMG = "docs/img/robustness.png"
NOTE = "Gain design for Set 2 (docs/design.md): the beam-energy integral"
PACKAGE = Path(__file__).resolve().parents[1]
'''
    found = docs_references(old, depth=1)
    assert any("parents[3]" in f for f in found)
    assert any("'docs'" in f for f in found)
    assert any("'docs/img/robustness.png'" in f for f in found)
    assert any("3 x .parent" in f for f in found)
    assert not any("design.md" in f or "design_set2" in f for f in found)  # prose, docstrings
    assert not any("parents[1]" in f for f in found)  # the package itself (core/jit.py does it)


# --------------------------------------------------------------------------- package data
def _package_data_globs() -> list[str]:
    return PYPROJECT["tool"]["setuptools"]["package-data"]["beamcart"]


def test_the_stored_studies_are_package_data():
    from beamcart.apps.reproduce import STUDIES, STUDY_FIGURES

    assert STUDIES.resolve().is_relative_to(Path(beamcart.__file__).resolve().parent)
    files = {n for pair in STUDY_FIGURES.values() for n in pair}
    for name in files:
        assert (STUDIES / name).is_file(), name
    if STUDIES.resolve().is_relative_to(PACKAGE.resolve()):  # the source tree: check the globs
        for name in files:
            rel = (STUDIES / name).resolve().relative_to(PACKAGE.resolve()).as_posix()
            assert any(fnmatch.fnmatch(rel, g) for g in _package_data_globs()), rel


def test_the_docs_keep_no_second_copy_of_the_stored_studies():
    from beamcart.apps.reproduce import STUDIES

    for f in STUDIES.iterdir():
        assert not (ROOT / "docs" / "data" / f.name).exists(), f.name
        assert not (ROOT / "docs" / "img" / f.name).exists(), f.name


# --------------------------------------------------------------------------- packaging files
def test_license_changelog_and_citation_exist():
    for name in ("LICENSE", "CHANGELOG.md", "CITATION.cff"):
        assert (ROOT / name).is_file(), name


def test_the_license_text_is_the_one_pyproject_declares():
    project = PYPROJECT["project"]
    lines = (ROOT / "LICENSE").read_text(encoding="utf-8").splitlines()
    assert lines[0] == f"{project['license']} License"
    assert "the beamcart developers" in lines[2]
    assert project["license-files"] == ["LICENSE"]
    # the SPDX string needs setuptools 77 (PEP 639)
    assert "setuptools>=77" in PYPROJECT["build-system"]["requires"]


def _cff_field(text: str, key: str) -> str:
    m = re.search(rf'^{key}:\s*"?([^"\n]*?)"?\s*$', text, re.M)
    assert m, key
    return m.group(1)


def test_citation_names_this_version_and_the_thesis():
    text = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    assert _cff_field(text, "cff-version") == "1.2.0"
    assert _cff_field(text, "version") == beamcart.__version__
    assert _cff_field(text, "license") == PYPROJECT["project"]["license"]
    assert _cff_field(text, "title") == PYPROJECT["project"]["name"]
    refs = text[text.index("\nreferences:") :]
    assert "type: thesis" in refs
    assert "Vibration Suppression in a Traversing Mass Cantilever Beam System" in refs


def test_the_changelog_has_a_section_for_this_version():
    text = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert f"## [{beamcart.__version__}]" in text


# --------------------------------------------------------------------------- requirements
def _name(req: str) -> str:
    return re.split(r"[\[<>=!~; ]", req, maxsplit=1)[0].lower()


def test_every_requirement_has_a_lower_bound():
    project = PYPROJECT["project"]
    reqs = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        reqs += [r for r in extra if _name(r) != "beamcart"]
    reqs += PYPROJECT["build-system"]["requires"]
    for r in reqs:
        assert ">=" in r, r


def test_the_test_extra_names_the_other_extras_instead_of_repeating_them():
    extras = PYPROJECT["project"]["optional-dependencies"]
    test = extras["test"]
    (self_ref,) = [r for r in test if _name(r) == "beamcart"]
    others = set(extras) - {"test"}
    assert set(re.search(r"\[(.*)\]", self_ref).group(1).split(",")) == others
    repeated = {_name(r) for r in test} & {_name(r) for e in others for r in extras[e]}
    assert not repeated, repeated
    assert {"sympy", "mpmath"} == {_name(r) for r in extras["derive"]}
