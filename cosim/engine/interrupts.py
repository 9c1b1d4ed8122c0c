"""Interrupts: SIGTERM handled like Ctrl-C, and process pools whose workers die with the run.

``concurrent.futures.ProcessPoolExecutor`` waits for every running task when it is left
by an exception, and its workers take Ctrl-C themselves (a traceback each) or, on SIGTERM
to the parent, stay blocked in pipe reads. :func:`worker_pool` gives a pool whose workers
ignore SIGINT (the parent decides), die with their parent (Linux ``PR_SET_PDEATHSIG``), and
are terminated, then killed, when the ``with`` block is left by an exception.
"""

from __future__ import annotations

import contextlib
import ctypes
import signal
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from multiprocessing.context import BaseContext
from types import FrameType
from typing import NoReturn

__all__ = ["Terminated", "sigterm_as_interrupt", "worker_pool", "stop_workers", "STOP_WITHIN_S"]

STOP_WITHIN_S = 1.0  # SIGTERM, then this long, then SIGKILL


class Terminated(KeyboardInterrupt):
    """SIGTERM (or SIGHUP) arrived: unwinds like Ctrl-C; ``signum`` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"signal {signum}")
        self.signum = signum


def _raise_terminated(signum: int, _frame: FrameType | None) -> NoReturn:
    raise Terminated(signum)


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block SIGTERM and SIGHUP raise :class:`Terminated` (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    names = ("SIGTERM", "SIGHUP")
    old = {}
    for name in names:
        sig = getattr(signal, name, None)
        if sig is not None:
            old[sig] = signal.signal(sig, _raise_terminated)
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _worker_init() -> None:
    # Ctrl-C reaches the whole process group: the parent stops the workers, they must not
    # each print a traceback. SIGTERM keeps its default (die).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG: orphan = dead


def stop_workers(pool: ProcessPoolExecutor, within_s: float = STOP_WITHIN_S) -> None:
    """Cancel what has not started, terminate the workers, kill those still alive."""
    # The executor has no public way to end running tasks before Python 3.14
    # (terminate_workers); its process table is the only handle on them.
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    deadline = time.monotonic() + within_s
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(max(0.0, deadline - time.monotonic()))
    for p in procs:
        with contextlib.suppress(Exception):
            if p.is_alive():
                p.kill()
                p.join(0.5)
    # Python < 3.12 races at exit: its atexit hook wakes the executor's manager thread
    # through a pipe that thread may be closing at that moment ("Bad file descriptor" in an
    # ignored-exception traceback). With the workers gone the thread ends promptly; wait
    # for it here so that the hook finds the pipe closed.
    manager = getattr(pool, "_executor_manager_thread", None)
    with contextlib.suppress(Exception):
        if manager is not None:
            manager.join(max(0.5, deadline - time.monotonic()))


@contextlib.contextmanager
def worker_pool(
    max_workers: int, mp_context: BaseContext | None = None
) -> Iterator[ProcessPoolExecutor]:
    """A ProcessPoolExecutor that is stopped at once (not drained) if the block raises."""
    pool = ProcessPoolExecutor(
        max_workers=max_workers, mp_context=mp_context, initializer=_worker_init
    )
    try:
        yield pool
    except BaseException:
        stop_workers(pool)
        raise
    pool.shutdown(wait=True)
