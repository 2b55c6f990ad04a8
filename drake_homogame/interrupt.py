"""Ctrl-C as a request to stop a run (issue 19).

A KeyboardInterrupt raised inside a solver's Python callback is lost there (SNOPT catches it
and the run goes on), so while ``sigint_requests_stop()`` is active the first SIGINT only sets
a flag: the Simulator's monitor ends the run at the next step and the homotopy game solves no
further candidate this tick. A second SIGINT raises KeyboardInterrupt at once.
"""

from __future__ import annotations

import contextlib
import signal
import threading

_requested = threading.Event()


def requested() -> bool:
    """True once SIGINT arrived while ``sigint_requests_stop()`` is active."""
    return _requested.is_set()


_depth = 0  # nested sigint_requests_stop blocks: the outermost installs and clears


@contextlib.contextmanager
def sigint_requests_stop():
    """Within the block, SIGINT requests a stop (``requested()``, cleared on leaving the
    outermost block) instead of raising; a no-op off the main thread or where SIGINT is not
    Python's default handler (a sweep's worker that ignores it)."""
    global _depth
    if _depth > 0:  # inside another block: its handler is in place
        yield
        return
    install = (threading.current_thread() is threading.main_thread()
               and signal.getsignal(signal.SIGINT) is signal.default_int_handler)

    def handler(signum, frame):
        if _requested.is_set():
            raise KeyboardInterrupt
        _requested.set()

    _requested.clear()
    previous = signal.signal(signal.SIGINT, handler) if install else None
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        if install:
            signal.signal(signal.SIGINT, previous)
        _requested.clear()


def ignore_sigint() -> None:
    """For worker processes: the terminal's Ctrl-C reaches the whole process group; the
    parent decides and stops its workers."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
