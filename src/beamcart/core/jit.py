"""Where numba keeps beamcart's compiled code: one per-user cache for every entry point.

numba caches a compiled function next to its source (``__pycache__``) or in
``NUMBA_CACHE_DIR``, and keys it on that one source file. Two things go wrong with that for
beamcart (issue #22): the compiled loop of ``solvers/loop.py`` inlines the right-hand side
of ``model/kernel.py``, so after an edit of the kernel alone a stale loop would be loaded (found
in issue #17's work: the step size collapsed); and a cache set only by the Makefile is not the
one a new shell uses, so the first ``beamcart run`` after ``make demo`` compiled everything
again (36 s).

:func:`install` adds one cache locator to numba that answers for beamcart's own source files
only (other packages' cached functions are untouched, and no numba setting changes). It puts
beamcart's compiled code in::

    <base>/numba-<version>-<sha256 of the compiled code's sources, 16 hex>/<subpackage>/

where ``<base>`` is, in this order, ``$BEAMCART_CACHE_DIR``, ``$NUMBA_CACHE_DIR``,
``$XDG_CACHE_HOME/beamcart``, ``~/.cache/beamcart``. The hash covers every module compiled code
can depend on (:func:`compiled_sources`), so an edit of any of them gives a new folder and
stale code is never loaded; an edit of the CLI or of the docs keeps the compiled code. When the
folder cannot be written, numba's own locators apply.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
import warnings
from pathlib import Path
from typing import Any

__all__ = ["cache_dir", "cache_root", "compiled_sources", "install", "source_hash"]

#: The package folder (``src/beamcart``): the locator answers for files under it only.
PACKAGE = Path(__file__).resolve().parents[1]


_IMPORT = re.compile(r"^\s*from (\.+)([\w.]*) import (?:\(([^)]*)\)|([\w, ]+))", re.M)
_USES_NUMBA = re.compile(r"^\s*(?:import numba|from numba)", re.M)


def compiled_sources(package: Path = PACKAGE) -> list[Path]:
    """Return the modules compiled code can depend on: those using numba, and what they import.

    numba freezes the global values a compiled function reads and inlines the compiled
    functions it calls, so its code depends on every beamcart module reachable through the
    imports of a module that compiles (relative imports, followed to a fixed point). An edit
    elsewhere (the CLI, the docs) keeps the compiled code.
    """
    files = sorted(package.rglob("*.py"))
    todo = [f for f in files if _USES_NUMBA.search(f.read_text())]
    seen: set[Path] = set()
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        for dots, mod, grouped, plain in _IMPORT.findall(f.read_text()):
            names = grouped or plain
            base = f.parent
            for _ in range(len(dots) - 1):
                base = base.parent
            target = base.joinpath(*mod.split(".")) if mod else base
            cands = [target.with_suffix(".py"), target / "__init__.py"]
            cands += [target / f"{n.strip().split(' as ')[0]}.py" for n in names.split(",")]
            todo += [c for c in cands if c.is_file() and c not in seen]
    return sorted(seen)


def source_hash(package: Path = PACKAGE) -> str:
    """Return the SHA-256 (16 hex) of :func:`compiled_sources`, their names included."""
    h = hashlib.sha256()
    for f in compiled_sources(package):
        h.update(f.relative_to(package).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def cache_root(environ: Any = None) -> Path:
    """Return the base folder of the cache (see the module docstring for the order)."""
    env = os.environ if environ is None else environ
    for var in ("BEAMCART_CACHE_DIR", "NUMBA_CACHE_DIR"):
        if env.get(var):
            return Path(env[var]).expanduser()
    xdg = env.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "beamcart"


def cache_dir(environ: Any = None) -> Path:
    """Return the folder of this version of the sources' compiled code."""
    from .version import __version__

    return cache_root(environ) / f"numba-{__version__}-{source_hash()}"


def install() -> None:
    """Give numba the locator for beamcart's files (once per process; before any ``@njit``)."""
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # type: ignore[attr-defined]
    classes = impl._locator_classes
    if any(getattr(c, "_beamcart", False) for c in classes):
        return
    folder = cache_dir()
    try:  # say once, not on every compile, when the cache cannot be written
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError as exc:
        warnings.warn(
            f"cannot write the compiled-code cache {folder} ({exc.strerror or exc}): numba's "
            "own cache places apply, or every run compiles afresh; set BEAMCART_CACHE_DIR to a "
            "writable folder",
            RuntimeWarning,
            stacklevel=2,
        )

    class BeamcartCacheLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
        """numba cache locator: beamcart's files, in :func:`cache_dir`."""

        _beamcart = True

        def __init__(self, py_func: Any, py_file: str) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            rel = Path(py_file).resolve().parent.relative_to(PACKAGE)
            self._cache_path = str(folder / rel)

        def get_cache_path(self) -> str:
            return self._cache_path

        def ensure_cache_path(self) -> None:
            os.makedirs(self._cache_path, exist_ok=True)
            tempfile.TemporaryFile(dir=self._cache_path).close()

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            try:
                Path(py_file).resolve().relative_to(PACKAGE)
            except ValueError:
                return None  # not beamcart's: numba's own locators decide
            return super().from_function(py_func, py_file)

    classes.insert(0, BeamcartCacheLocator)
