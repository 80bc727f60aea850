"""Where many independent computations run: serial, a process pool, or Dask; Ctrl-C for all three.

The sweep (:mod:`beamcart.sweep`) and the gain design (:mod:`beamcart.design`) both map a
top-level (picklable) function over a list of items. :func:`run_items` does that in batches on
one of :data:`EXECUTORS` and hands each result to a callback in the calling process as it
arrives, so the caller can record it, count it or update a progress bar.

**Interruptions.** Inside :func:`interruptible` the first SIGINT (Ctrl-C) in the calling process
sets a stop flag and raises ``KeyboardInterrupt``; repeats are ignored while it stops. Process
workers start with SIGINT ignored (no traceback while they import), then install a handler that
stops the batch in flight (never the worker's own loop); on Ctrl-C the caller sends each worker
a SIGINT itself; a watchdog thread ends a worker whose parent died (``kill -9``
runs no cleanup). No handler raises inside llvmlite's cache callbacks or a finalizer, which
would print the exception and lose it (:func:`deliver_interrupt`); the stop flag catches it
there. A computation checks :func:`stop_requested` to tell an interrupted result (which must not
be recorded) from a finished one.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

__all__ = [
    "EXECUTORS",
    "INTERRUPTED_MESSAGE",
    "MAX_WORKERS",
    "check_workers",
    "deferred_interrupt",
    "deliver_interrupt",
    "forward_interrupt",
    "interruptible",
    "run_items",
    "stop_requested",
]

#: Names accepted for ``executor`` (the CLI's ``--executor`` choices derive from this).
EXECUTORS = ("serial", "process", "dask")
#: The most worker processes any executor starts.
MAX_WORKERS = 1024
#: Start of :attr:`SolverStats.message` of a run stopped by Ctrl-C (``simulate`` writes it; a
#: Dask worker, which has no stop flag, recognises an interrupted run by it).
INTERRUPTED_MESSAGE = "interrupted by the user"

#: Seconds the workers get to stop by themselves after Ctrl-C before they are terminated.
STOP_GRACE_S = 0.5

_STOP = threading.Event()
_IN_BATCH = False  # a worker raises KeyboardInterrupt only while it runs a batch


def stop_requested() -> bool:
    """Whether Ctrl-C (in a worker: the caller's SIGINT) asked this process to stop.

    Returns
    -------
    bool
    """
    return _STOP.is_set()


def check_workers(executor: str, workers: Any) -> int:
    """Validate an executor name and a worker count; return the count.

    Parameters
    ----------
    executor : str
        One of :data:`EXECUTORS`.
    workers : int
        Worker processes, 1..:data:`MAX_WORKERS`.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        Naming the bad value and what is allowed.
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor = {executor!r} is not one of {', '.join(EXECUTORS)}")
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise ValueError(f"workers = {workers!r} must be an integer in [1, {MAX_WORKERS}]")
    return workers


#: Python functions that C code calls back and whose exceptions it catches and prints
#: ("Exception ignored on calling ctypes callback function", with a traceback): llvmlite's
#: object-cache callbacks, run while numba stores or loads compiled code. A ``KeyboardInterrupt``
#: raised in them, or in a finalizer (``__del__``), is printed and lost. Numba's compiler itself
#: is ordinary Python and passes the exception on, so a cold compile still stops at once.
_SWALLOWING_CALLBACKS = frozenset({"_raw_object_cache_notify", "_raw_object_cache_getbuffer"})


def _swallows(frame: Any) -> bool:
    """Whether ``frame`` or a caller of it is code that would swallow an exception."""
    while frame is not None:
        code = frame.f_code
        in_llvmlite = f"{os.sep}llvmlite{os.sep}" in code.co_filename
        if code.co_name == "__del__" or (code.co_name in _SWALLOWING_CALLBACKS and in_llvmlite):
            return True
        frame = frame.f_back
    return False


def deliver_interrupt(frame: Any) -> None:
    """Raise ``KeyboardInterrupt`` in a SIGINT handler, unless ``frame`` would swallow it.

    Inside llvmlite's object-cache callbacks or a finalizer the exception would be printed as a
    traceback and lost; there the handler only records the signal, and the computation's
    next check raises (:func:`stop_requested` between items, ``simulate`` between its compiled
    chunks, about every 0.1 s).

    Parameters
    ----------
    frame : frame or None
        The frame the signal interrupted (the handler's second argument).

    Raises
    ------
    KeyboardInterrupt
        Unless ``frame`` is in such code.
    """
    if not _swallows(frame):
        raise KeyboardInterrupt


def forward_interrupt(prev: Any, frame: Any) -> None:
    """Hand a SIGINT to ``prev``, the handler that was installed before one's own.

    A Python handler other than the default is called; Python's default (or ``SIG_DFL``)
    raises ``KeyboardInterrupt`` (:func:`deliver_interrupt`); an ignored signal stays ignored.

    Parameters
    ----------
    prev : callable, int or None
        The previous handler, as :func:`signal.getsignal` returned it.
    frame : frame or None
        The frame the signal interrupted (``None``: deliver it now, wherever that is).

    Raises
    ------
    KeyboardInterrupt
        Where Python's default handler would.
    """
    if callable(prev) and prev is not signal.default_int_handler:
        prev(signal.SIGINT, frame)
    elif prev is not signal.SIG_IGN:
        deliver_interrupt(frame)


@contextmanager
def deferred_interrupt() -> Iterator[None]:
    """Hold a SIGINT that arrives inside the block until the block ends, then deliver it.

    For a short compiled call: a ``KeyboardInterrupt`` raised while numba's dispatcher boxes
    the call's result surfaces as ``SystemError: ... returned a result with an exception
    set``. Inside the block the signal is only recorded; at its end the handler that was in
    place gets it (:func:`forward_interrupt`). Outside the main thread (where handlers cannot
    be set) the block runs as is.

    Yields
    ------
    None
    """
    prev = signal.getsignal(signal.SIGINT) if _in_main_thread() else None
    seen: list[Any] = []
    with _sigint(lambda signum, frame: seen.append(frame)):
        yield
    if seen:
        forward_interrupt(prev, None)


def _main_sigint(signum: int, frame: Any) -> None:
    """SIGINT in the calling process: stop once; repeats are ignored while it stops."""
    if not _STOP.is_set():
        _STOP.set()
        deliver_interrupt(frame)


def _worker_sigint(signum: int, frame: Any) -> None:
    """SIGINT in a process-pool worker: stop the batch in flight, never the worker's own loop."""
    first = not _STOP.is_set()
    _STOP.set()
    if first and _IN_BATCH:
        deliver_interrupt(frame)


def _init_worker() -> None:
    """Process-pool initializer: install the SIGINT handler and the orphan watchdog.

    The caller stops its workers by sending them SIGINT (not through a shared
    ``multiprocessing.Event``: its ``set()`` waits for every waiter to acknowledge, and hung for
    good when a waiting worker could not, about one Ctrl-C in ten in a system test).
    """
    signal.signal(signal.SIGINT, _worker_sigint)
    parent = os.getppid()

    def orphaned() -> None:
        # the caller was killed (kill -9 runs no cleanup): do not go on computing results
        # nobody collects; what was written so far stays
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=orphaned, name="beamcart-orphan", daemon=True).start()


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextmanager
def _sigint(handler: Any) -> Iterator[None]:
    """Install ``handler`` for SIGINT (main thread only; elsewhere SIGINT cannot arrive)."""
    if not _in_main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


@contextmanager
def interruptible() -> Iterator[None]:
    """Run a block with the stop flag cleared and the one-shot Ctrl-C handler installed.

    Yields
    ------
    None
    """
    _STOP.clear()
    with _sigint(_main_sigint):
        yield


def _run_batch(fn: Callable[..., Any], batch: list[Any], kwargs: dict[str, Any]) -> list[Any]:
    global _IN_BATCH
    _IN_BATCH = True
    try:
        out = []
        for item in batch:
            if _STOP.is_set():
                raise KeyboardInterrupt
            out.append(fn(item, **kwargs))
        return out
    finally:
        _IN_BATCH = False


def _reap(children: list[Any], grace: float | None = None) -> None:
    """Give the pool's workers :data:`STOP_GRACE_S` to stop by themselves, then terminate them.

    A worker that is computing stops at its next chunk (~0.1 s); one still importing (a spawned
    interpreter takes 1-3 s to import numba and beamcart, longer on a loaded machine) would
    otherwise hold the caller until its imports end. Terminating it loses nothing: it holds no
    result, and every file a worker writes is written atomically.
    """
    deadline = time.monotonic() + (STOP_GRACE_S if grace is None else grace)
    for c in children:
        c.join(max(0.0, deadline - time.monotonic()))
    for c in children:
        if c.is_alive():
            c.terminate()
    for c in children:
        c.join(1.0)


def _batches(items: Sequence[Any], size: int) -> list[list[Any]]:
    return [list(items[i : i + size]) for i in range(0, len(items), size)]


def run_items(
    fn: Callable[..., Any],
    items: Sequence[Any],
    *,
    executor: str = "serial",
    workers: int = 1,
    batch_size: int = 1,
    scheduler: str | None = None,
    on_done: Callable[[Any], None] = lambda _r: None,
    kwargs: dict[str, Any] | None = None,
) -> None:
    """Compute ``fn(item, **kwargs)`` for every item and pass each result to ``on_done``.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled for the process and Dask executors).
    items : sequence
        Its first arguments (picklable).
    executor : {"serial", "process", "dask"}
        ``serial`` runs in this process; ``process`` on a spawn-started process pool;
        ``dask`` on a local Dask cluster (or ``scheduler``).
    workers : int
        Processes for ``process`` and a local ``dask`` cluster.
    batch_size : int
        Items per task (amortises the per-task overhead of short computations).
    scheduler : str, optional
        Address of a running Dask scheduler.
    on_done : callable
        Called in this process with each result, in completion order (not item order).
    kwargs : dict, optional
        Keyword arguments for every call.

    Raises
    ------
    KeyboardInterrupt
        On Ctrl-C (inside :func:`interruptible`): the computations in flight are stopped and
        their results dropped; those already passed to ``on_done`` stay.
    ValueError
        For an unknown executor.
    """
    check_workers(executor, workers)
    kw = dict(kwargs or {})
    batches = _batches(items, max(1, int(batch_size)))
    if executor == "serial":
        for b in batches:
            for rec in _run_batch(fn, b, kw):
                on_done(rec)
        return
    if executor == "process":
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        workers = min(workers, len(batches)) or 1  # no more processes than tasks
        ctx = mp.get_context("spawn")  # no fork of a process holding threads/numba state
        # workers start with SIGINT ignored (inherited through exec) until _init_worker installs
        # their handler: a Ctrl-C while they import prints no traceback
        before = {c.pid for c in mp.active_children()}
        with _sigint(signal.SIG_IGN):
            pool = ProcessPoolExecutor(
                max_workers=workers, mp_context=ctx, initializer=_init_worker
            )
            futs = [pool.submit(_run_batch, fn, b, kw) for b in batches]
        try:
            for f in as_completed(futs):
                for rec in f.result():
                    on_done(rec)
            pool.shutdown(wait=True)
        except BaseException:  # Ctrl-C (or a worker's error): stop quietly, then re-raise
            pool.shutdown(wait=False, cancel_futures=True)
            ours = [c for c in mp.active_children() if c.pid not in before]
            for c in ours:  # the computations in flight stop at their next chunk, unrecorded
                if c.pid is not None:
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(c.pid, signal.SIGINT)
            _reap(ours)
            raise
        return
    # dask
    from dask.distributed import Client, LocalCluster
    from dask.distributed import as_completed as das_completed

    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = Client(cluster)
    dfuts = []
    try:
        dfuts = client.map(_run_batch, [fn] * len(batches), batches, kwargs=kw, pure=False)
        for f in das_completed(dfuts):
            for rec in f.result():
                on_done(rec)
    except BaseException:
        client.cancel(dfuts)
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
