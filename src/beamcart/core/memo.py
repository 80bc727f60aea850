"""The one memo utility: bounded, least-recently-used tables of computed values.

Every in-process cache of beamcart is a :class:`Memo` (issue #22: there were seven hand-made
ones with three eviction rules). Each memo has a name and a bound; :func:`clear_caches`
(``beamcart.clear_caches()``) empties all of them, and :func:`memo_stats` says how full each is.
Values are computed from immutable inputs (frozen dataclasses, tuples of floats), so a memo
never changes a result, only its cost: a test runs the same call cold and warm and compares
the results bit for bit. The memos are the only module-level state of the package.

A value that is an array should be made read-only by the caller before it is stored, since the
same object is handed to every later caller.
"""

from __future__ import annotations

import functools
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Any, TypeVar

__all__ = ["Memo", "clear_caches", "memo_stats", "memoize"]

F = TypeVar("F", bound=Callable[..., Any])

#: Every memo made, by name (the registry :func:`clear_caches` walks).
_MEMOS: dict[str, Memo] = {}
_MISSING = object()


class Memo:
    """A bounded mapping ``key -> value`` that forgets its least recently used entry.

    Parameters
    ----------
    name : str
        Unique name (``"control.targets"``), shown by :func:`memo_stats`.
    maxsize : int
        Entries kept; the least recently used one is dropped beyond it.
    """

    def __init__(self, name: str, maxsize: int = 64) -> None:
        if name in _MEMOS:
            raise ValueError(f"a memo named {name!r} exists already")
        if not isinstance(maxsize, int) or maxsize < 1:
            raise ValueError(f"maxsize must be a positive integer, got {maxsize!r}")
        self.name = name
        self.maxsize = maxsize
        self._data: OrderedDict[Hashable, Any] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0
        _MEMOS[name] = self

    def get(self, key: Hashable, default: Any = None) -> Any:
        """Return the value stored under ``key`` (marking it recently used), else ``default``."""
        with self._lock:
            value = self._data.get(key, _MISSING)
            if value is _MISSING:
                self.misses += 1
                return default
            self.hits += 1
            self._data.move_to_end(key)
            return value

    def put(self, key: Hashable, value: Any) -> Any:
        """Store ``value`` under ``key`` and return it; drop the oldest entry beyond the bound."""
        with self._lock:
            self._data[key] = value
            self._data.move_to_end(key)
            while len(self._data) > self.maxsize:
                self._data.popitem(last=False)
        return value

    def get_or_compute(self, key: Hashable, compute: Callable[[], Any]) -> Any:
        """Return the stored value of ``key``, computing and storing it on a miss.

        ``compute`` runs outside the lock (it may be long, and may use other memos); two
        threads that miss together both compute, and the later one's value is kept.
        """
        value = self.get(key, _MISSING)
        if value is _MISSING:
            value = self.put(key, compute())
        return value

    def clear(self) -> None:
        """Forget every entry (the counters too)."""
        with self._lock:
            self._data.clear()
            self.hits = self.misses = 0

    def snapshot(self) -> dict[Hashable, Any]:
        """Return a copy of the table (oldest first), without marking anything used."""
        with self._lock:
            return dict(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __contains__(self, key: Hashable) -> bool:
        return key in self._data

    def __repr__(self) -> str:
        return f"Memo({self.name!r}, {len(self)}/{self.maxsize})"


def memoize(name: str, maxsize: int = 64) -> Callable[[F], F]:
    """Decorate a function of hashable arguments with a :class:`Memo` of its own.

    Parameters
    ----------
    name : str
        The memo's name.
    maxsize : int
        Entries kept.

    Returns
    -------
    callable
        The decorator; the decorated function has the memo as ``.memo``.
    """

    def wrap(fn: F) -> F:
        table = Memo(name, maxsize)

        @functools.wraps(fn)
        def call(*args: Any, **kwargs: Any) -> Any:
            key = (args, tuple(sorted(kwargs.items()))) if kwargs else args
            return table.get_or_compute(key, lambda: fn(*args, **kwargs))

        call.memo = table  # type: ignore[attr-defined]
        return call  # type: ignore[return-value]

    return wrap


def clear_caches() -> None:
    """Empty every memo of beamcart (results do not change; the next calls are cold)."""
    for table in _MEMOS.values():
        table.clear()


def memo_stats() -> dict[str, dict[str, int]]:
    """Return ``{name: {"size", "maxsize", "hits", "misses"}}`` of every memo."""
    return {
        name: {"size": len(t), "maxsize": t.maxsize, "hits": t.hits, "misses": t.misses}
        for name, t in _MEMOS.items()
    }
