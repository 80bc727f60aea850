"""The generated blocks of the docs pages: one reader and one writer for every example script.

A page holds blocks between ``<!-- generated:NAME -->`` and ``<!-- /generated:NAME -->``; a
script renders each block's body and either rewrites it in the page (``--write``) or compares
it with the page (``--check``, and the tests). Used by ``validation_tables.py``,
``design_set2.py``, ``classical_limits.py``, ``robustness_study.py``, ``slowflow_study.py``,
``benchmarks.py``, ``estimator_study.py``, ``large_amplitude_study.py`` and
``frame_speed_study.py`` (the last two through :func:`stored_study_main`).
"""

from __future__ import annotations

import argparse
import itertools
import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any


def marker(name: str) -> re.Pattern[str]:
    """The block ``name``: opening marker, body, closing marker (groups 1, 2, 3)."""
    return re.compile(
        rf"(<!-- generated:{name} -->\n)(.*?)(\n<!-- /generated:{name} -->)", re.DOTALL
    )


def read_block(doc: Path, name: str, text: str | None = None) -> str:
    """The body of block ``name`` of page ``doc`` (or of ``text``, the page already read)."""
    text = doc.read_text(encoding="utf-8") if text is None else text
    m = marker(name).search(text)
    if m is None:
        raise KeyError(f"{doc.name} has no block {name!r}")
    return m.group(2)


def replace_block(doc: Path, name: str, body: str, text: str) -> str:
    """``text`` with the body of its one block ``name`` replaced by ``body``."""
    new, n = marker(name).subn(lambda m: m.group(1) + body + m.group(3), text)
    if n != 1:
        raise KeyError(f"{doc.name} has {n} blocks {name!r}")
    return new


def write_block(doc: Path, name: str, body: str) -> None:
    """Replace the body of block ``name`` of page ``doc`` with ``body``."""
    doc.write_text(replace_block(doc, name, body, doc.read_text(encoding="utf-8")), "utf-8")


def stored_study_main(
    argv: list[str] | None,
    description: str,
    *,
    doc: Path,
    block: str,
    data: Path,
    study: Callable[[], Any],
    table: Callable[[Any], str],
) -> None:
    """Command line of a study whose data is stored as JSON and rendered into one block.

    Without ``--write``: print ``table`` of the stored ``data``. With it: rerun ``study()``,
    store its result in ``data`` and rewrite block ``block`` of page ``doc``, then print.
    """
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--write", action="store_true", help="rerun, store JSON, rewrite the doc")
    args = p.parse_args(argv)
    if args.write:
        result = study()
        data.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
        write_block(doc, block, table(result))
    else:
        result = json.loads(data.read_text(encoding="utf-8"))
    print(table(result))


#: A number as the blocks print it (``12``, ``-0.5``, ``3.1e-08``, ``inf``), not part of a word.
NUMBER = re.compile(
    r"(?<![\w.])[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:e[-+]?\d+)?(?![\w.])|[-+]?inf\b", re.IGNORECASE
)


def last_digit(token: str) -> float:
    """One unit in the last printed digit of ``token`` (``"3.25e-02"`` -> 1e-4)."""
    mant, _, exp = token.lower().partition("e")
    decimals = len(mant.split(".")[1]) if "." in mant else 0
    return 10.0 ** (int(exp or 0) - decimals)


def compare(doc: str, fresh: str, integers_exact: bool = True) -> list[str]:
    """Differences between a block as quoted and as freshly generated.

    The text around the numbers must be identical; each number may differ from the fresh one by
    at most one unit in its last printed digit (a rounding flip: a value computed to ~1e-10
    that sits on a rounding boundary prints either way, and does on different platforms);
    integers must match exactly unless ``integers_exact`` is false; ``inf`` only matches
    ``inf``. Returns the problems (empty: the block agrees).
    """
    marked_doc, marked_fresh = NUMBER.sub("#", doc), NUMBER.sub("#", fresh)
    if marked_doc != marked_fresh:
        a, b = marked_doc.splitlines(), marked_fresh.splitlines()
        for la, lb in itertools.zip_longest(a, b, fillvalue="<missing>"):
            if la != lb:
                return [f"text differs:\n  doc:   {la}\n  fresh: {lb}"]
        return ["text differs"]
    problems = []
    for qd, qf in zip(NUMBER.findall(doc), NUMBER.findall(fresh), strict=True):
        if qd == qf:
            continue
        if "inf" in (qd + qf).lower():
            problems.append(f"doc quotes {qd}, a fresh run gives {qf}")
            continue
        exact = integers_exact and not any(ch in qd.lower() for ch in ".e")
        tol = 0.0 if exact else 1.0000001 * last_digit(qd)
        if abs(float(qd) - float(qf)) > tol:
            problems.append(f"doc quotes {qd}, a fresh run gives {qf}")
    return problems
