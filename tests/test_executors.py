"""Executors: where a SIGINT handler may raise (``executors.deliver_interrupt``).

The process-pool Ctrl-C system tests are in ``test_sweep.py`` and ``test_design.py``; this file
checks the rule behind them. A ``KeyboardInterrupt`` raised inside llvmlite's ctypes callbacks
(numba storing or loading its cache) or inside a finalizer is printed as "Exception ignored
... Traceback" and lost: a design's worker did this about one Ctrl-C in twenty while it loaded
compiled code (stress run of the CI's failing test, 2026-12-22).
"""

from __future__ import annotations

import os
import signal
import sys

import pytest

from beamcart.core import executors


def _frame_in(filename: str, name: str = "callback"):
    """A live frame whose code claims ``filename`` (as a frame of that package would)."""
    ns: dict = {"sys": sys}
    exec(compile(f"def {name}():\n    return sys._getframe()\n", filename, "exec"), ns)
    return ns[name]()


def test_a_plain_frame_gets_the_keyboard_interrupt():
    with pytest.raises(KeyboardInterrupt):
        executors.deliver_interrupt(sys._getframe())


_LLVMLITE_EE = os.path.join(os.sep, "site-packages", "llvmlite", "binding", "executionengine.py")


@pytest.mark.parametrize("name", ["_raw_object_cache_getbuffer", "_raw_object_cache_notify"])
def test_no_keyboard_interrupt_inside_llvmlite_s_cache_callbacks(name):
    executors.deliver_interrupt(_frame_in(_LLVMLITE_EE, name))  # flagged by the caller, not raised


def test_numba_s_compiler_passes_the_interrupt_on_so_a_cold_compile_stops_at_once():
    f = _frame_in(os.path.join(os.sep, "x", "numba", "core", "compiler.py"), "compile_extra")
    with pytest.raises(KeyboardInterrupt):
        executors.deliver_interrupt(f)


def test_no_keyboard_interrupt_inside_a_finalizer():
    executors.deliver_interrupt(_frame_in(__file__, "__del__"))


def test_a_caller_inside_a_cache_callback_counts_too():
    outer = _frame_in(_LLVMLITE_EE, "_raw_object_cache_getbuffer")

    class Inner:  # numba's buffer function, called back from llvmlite's
        f_code = sys._getframe().f_code
        f_back = outer

    executors.deliver_interrupt(Inner())


def test_the_main_handler_sets_the_flag_even_where_it_does_not_raise():
    f = _frame_in(_LLVMLITE_EE, "_raw_object_cache_notify")
    executors._STOP.clear()
    try:
        with executors.interruptible():
            executors._main_sigint(signal.SIGINT, f)  # no raise
            assert executors.stop_requested()
            executors._main_sigint(signal.SIGINT, sys._getframe())  # a repeat: ignored
    finally:
        executors._STOP.clear()


def test_simulate_records_a_sigint_that_lands_in_a_cache_callback_and_stops_at_its_next_check():
    import importlib

    sim = importlib.import_module("beamcart.solvers.simulate")
    backends = importlib.import_module("beamcart.solvers.backends")

    f = _frame_in(_LLVMLITE_EE, "_raw_object_cache_getbuffer")
    with sim.sigint_seen() as seen:  # Python's default handler underneath
        handler = signal.getsignal(signal.SIGINT)
        assert callable(handler)
        handler(signal.SIGINT, f)  # no raise inside the callback ...
        assert seen.is_set()
        with pytest.raises(KeyboardInterrupt):  # ... the run's next check raises
            backends.Progress(False, 1.0, seen).update(0.5)
        with pytest.raises(KeyboardInterrupt):  # elsewhere it raises at once
            handler(signal.SIGINT, sys._getframe())


def test_deferred_interrupt_holds_a_sigint_until_the_block_ends():
    import time

    reached = []
    with pytest.raises(KeyboardInterrupt):
        with executors.deferred_interrupt():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # the handler has run by now: it only recorded the signal
            reached.append(True)
    assert reached == [True]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    with executors.deferred_interrupt():  # no signal: nothing happens
        pass
    prev = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:  # an ignored signal stays ignored
        with executors.deferred_interrupt():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
    finally:
        signal.signal(signal.SIGINT, prev)
