"""A CF-1.8 checker for the rules beamcart's NetCDF files rely on (issue #23 item 6).

Why not the ``cfchecker`` package (4.1.0, the CF community's checker): every run parses three
XML tables it downloads from cfconventions.org (standard names, area types, region names;
``cfchecks.py`` lines 78-80 and 486-509), and the tests run offline; it also needs the netCDF4
and udunits2 C libraries. So this module checks, with the CF 1.8 section of each rule:

* 2.2 variable types: byte, ubyte, short, ushort, int, uint, int64, uint64, float, double,
  char and string (CF 1.8 added the unsigned and 64-bit integers and the string type);
* 2.3 names of variables, dimensions and attributes: a letter, then letters, digits, ``_``
  (a leading ``_`` only for the NUG's reserved ``_FillValue``) -- a warning, as CF says
  "should";
* 2.4 no variable uses a dimension twice;
* 2.5.1 ``_FillValue`` has the variable's own type; coordinate variables hold no missing
  values (NaN or the fill value);
* 2.6.1 ``Conventions`` is a string naming ``CF-1.8``;
* 2.6.2 ``title``, ``history``, ``institution``, ``source``, ``comment``, ``references`` are
  strings when present; ``required`` (default :data:`REQUIRED`) says which must be present
  (beamcart's rule, not CF's: each file says what it is, who wrote it and from what);
* 3 every variable has a ``long_name`` or a ``standard_name`` (strings);
* 3.1 every numeric variable has ``units``, a string that is one of the units udunits-2
  defines and beamcart writes (:data:`UNITS`, combined by products, powers and ``/``);
  ``1`` for nondimensional values;
* 3.3 a ``standard_name`` is one of the CF standard-name table's entries beamcart uses
  (:data:`STANDARD_NAMES`), with units of its canonical dimension;
* 5 coordinate variables (a 1-D variable named like its dimension) are numeric and strictly
  monotonic; a multi-dimensional variable is not named like one of its dimensions; every name
  in a ``coordinates`` attribute is a variable whose dimensions are among the variable's.

Errors are what CF says "must", warnings what it says "should" (as ``cfchecker`` files them).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5netcdf
import h5py
import numpy as np

#: Global attributes every beamcart file must carry (CF 2.6.2 recommends them; beamcart
#: requires them, issue #23).
REQUIRED = ("title", "history", "source", "references")
#: The global attributes CF 2.6.2 describes: strings when present.
STRING_GLOBALS = ("title", "history", "institution", "source", "comment", "references")
#: Unit symbols (udunits-2's SI base and derived units, ``udunits2-base.xml`` and
#: ``udunits2-derived.xml``) beamcart writes, with their dimension as exponents of
#: (kg, m, s). The radian is dimensionless in udunits. The list is short on purpose: ``l``
#: is udunits' litre and ``tau`` no unit at all, the two mistakes an earlier ``slowflow.nc``
#: made, and a whitelist catches both.
UNITS: dict[str, tuple[int, int, int]] = {
    "1": (0, 0, 0),
    "rad": (0, 0, 0),
    "kg": (1, 0, 0),
    "m": (0, 1, 0),
    "s": (0, 0, 1),
    "Hz": (0, 0, -1),
    "N": (1, 1, -2),
    "J": (1, 2, -2),
    "W": (1, 2, -3),
    "Pa": (1, -1, -2),
}
#: The entries of the CF standard-name table (version 79 and every later one) beamcart
#: uses, with the dimension of their canonical units (``time``: s).
STANDARD_NAMES: dict[str, tuple[int, int, int]] = {"time": (0, 0, 1)}
#: CF 1.8 section 2.2 types (numpy kinds and sizes), strings apart.
NUMERIC = {"i1", "u1", "i2", "u2", "i4", "u4", "i8", "u8", "f4", "f8"}

_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
_TERM = re.compile(r"([A-Za-z]+|1)(?:\^|\*\*)?(-?\d+)?\Z")


@dataclass
class Report:
    """What :func:`check` found: ``errors`` and ``warnings``, each ``"(section) where: what"``."""

    path: str
    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def error(self, code: str, where: str, what: str) -> None:
        self.errors.append(f"({code}) {where}: {what}")

    def warn(self, code: str, where: str, what: str) -> None:
        self.warnings.append(f"({code}) {where}: {what}")

    def __str__(self) -> str:
        lines = [f"{self.path}: {len(self.errors)} errors, {len(self.warnings)} warnings"]
        lines += [f"  ERROR {e}" for e in self.errors] + [f"  WARN  {w}" for w in self.warnings]
        return "\n".join(lines)


def unit_dimension(units: str) -> tuple[int, int, int] | None:
    """Return the (kg, m, s) exponents of a units string, or None if it is not one we accept.

    The grammar is udunits-2's, restricted to :data:`UNITS`: terms separated by spaces, ``.``
    or ``*``, each ``symbol``, ``symbol<int>``, ``symbol^<int>`` or ``symbol**<int>``, and
    ``/`` dividing by the next term (udunits reads products and quotients left to right).
    """
    text = units.strip()
    if not text:
        return None
    tokens = re.findall(r"/|[^\s.*/]+(?:\*\*-?\d+)?", text.replace("**", "^"))
    dim = np.zeros(3, dtype=int)
    sign = 1
    expect_term = True
    for tok in tokens:
        if tok == "/":
            if expect_term:
                return None
            sign, expect_term = -1, True
            continue
        m = _TERM.match(tok)
        if m is None or m.group(1) not in UNITS:
            return None
        power = int(m.group(2)) if m.group(2) else 1
        dim += sign * power * np.array(UNITS[m.group(1)])
        sign, expect_term = 1, False
    if expect_term:
        return None
    return (int(dim[0]), int(dim[1]), int(dim[2]))


def _is_string(var: Any) -> bool:
    return var.dtype.kind == "S" or h5py.check_string_dtype(var._h5ds.dtype) is not None


def _is_str(v: Any) -> bool:
    return isinstance(v, str)


def check(path: str | Path, required: tuple[str, ...] = REQUIRED) -> Report:
    """Check a NetCDF-4 file against the CF 1.8 rules of this module's docstring.

    Parameters
    ----------
    path : str or Path
        The file.
    required : tuple of str
        Global attributes that must be present.

    Returns
    -------
    Report
    """
    rep = Report(str(path))
    with h5netcdf.File(path, "r") as f:
        g = dict(f.attrs)
        conv = g.get("Conventions")
        if conv is None:
            rep.error("2.6.1", "global", "no Conventions attribute")
        elif not _is_str(conv) or "CF-1.8" not in re.split(r"[\s,]+", conv):
            rep.error("2.6.1", "global", f"Conventions = {conv!r} does not name CF-1.8")
        for name in STRING_GLOBALS:
            if name in g and not _is_str(g[name]):
                rep.error("2.6.2", "global", f"{name} must be a string, got {type(g[name])}")
        for name in required:
            if name not in g:
                rep.error("2.6.2", "global", f"no {name} attribute")
            elif _is_str(g[name]) and not g[name].strip():
                rep.error("2.6.2", "global", f"{name} is empty")
        for name in g:
            if not _NAME.match(name):
                rep.warn("2.3", "global", f"attribute name {name!r}")
        for name in f.dimensions:
            if not _NAME.match(name):
                rep.warn("2.3", name, "dimension name should start with a letter")
        variables = dict(f.variables)
        for name, var in variables.items():
            _check_variable(rep, name, var, variables)
    return rep


def _check_variable(rep: Report, name: str, var: Any, variables: dict[str, Any]) -> None:
    a = dict(var.attrs)
    dims = tuple(var.dimensions)
    string = _is_string(var)
    kind = f"{var.dtype.kind}{var.dtype.itemsize}"
    if not string and kind not in NUMERIC:
        rep.error("2.2", name, f"type {var.dtype} is not a CF type")
    if not _NAME.match(name):
        rep.warn("2.3", name, "variable name should start with a letter")
    for att in a:
        if not (_NAME.match(att) or att == "_FillValue"):
            rep.warn("2.3", name, f"attribute name {att!r}")
    if len(set(dims)) != len(dims):
        rep.error("2.4", name, f"dimension repeated in {dims}")
    if "_FillValue" in a and not string:
        fv = np.asarray(a["_FillValue"])
        if fv.dtype != var.dtype:
            rep.error("2.5.1", name, f"_FillValue of type {fv.dtype}, variable {var.dtype}")
    if not ("long_name" in a or "standard_name" in a):
        rep.warn("3", name, "no long_name or standard_name")
    for att in ("long_name", "standard_name", "units"):
        if att in a and not _is_str(a[att]):
            rep.error("3", name, f"{att} must be a string, got {type(a[att])}")
    units = a.get("units")
    dim = None
    if units is None:
        if not string:
            rep.warn("3.1", name, "no units (use '1' for a nondimensional value)")
    elif _is_str(units):
        dim = unit_dimension(units)
        if dim is None:
            rep.error("3.1", name, f"units {units!r} are not a udunits string of {list(UNITS)}")
    std = a.get("standard_name")
    if _is_str(std):
        if std not in STANDARD_NAMES:
            rep.error("3.3", name, f"standard_name {std!r} is not in the table used")
        elif dim is not None and dim != STANDARD_NAMES[std]:
            rep.error("3.3", name, f"units {units!r} do not suit standard_name {std!r}")
    if dims == (name,):  # a coordinate variable
        if string:
            rep.error("5", name, "a coordinate variable must be numeric (labels: CF 6.1)")
        else:
            v = np.asarray(var[...], dtype=float)
            missing = ~np.isfinite(v)
            if "_FillValue" in a:
                missing |= v == float(np.asarray(a["_FillValue"]))
            d = np.diff(v)
            if missing.any():
                rep.error("5", name, "a coordinate variable holds missing values")
            elif v.size > 1 and not (np.all(d > 0) or np.all(d < 0)):
                rep.error("5", name, "coordinate variable not strictly monotonic")
    elif len(dims) > 1 and name in dims:
        rep.warn("5", name, "a multi-dimensional variable named like one of its dimensions")
    coords = a.get("coordinates")
    if coords is not None:
        if not _is_str(coords):
            rep.error("5", name, "coordinates must be a string")
        else:
            for c in coords.split():
                if c not in variables:
                    rep.error("5", name, f"coordinates names {c!r}, which is not a variable")
                elif not set(variables[c].dimensions) <= set(dims):
                    rep.error("5", name, f"the dimensions of {c!r} are not among {dims}")
