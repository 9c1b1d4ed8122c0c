"""Progress of a long run: steps counted where the co-simulations step, one bar where it is read.

A run's variants step in this process or in forked workers. :func:`counting` makes two
shared counters (multiprocessing.Value, inherited by the forks): the steps every
co-simulation in flight has announced, and those it has taken. A master loop asks
:func:`step_callback` for a callback (None when no run counts: no cost) and reports to it
every STEP_EVERY steps. :func:`bar` draws the counters as one tqdm bar on a terminal,
redrawn every 0.5 s by a thread (so the elapsed time moves during a design or a t_acc
search too); lines written meanwhile go through :func:`write`, above the bar.

tqdm draws the bar (a well-kept library; a hand-drawn bar would redo its rate and ETA).
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any

__all__ = [
    "counting", "step_callback", "finish", "bar", "describe", "write", "STEP_EVERY", "REFRESH_S",
]

STEP_EVERY = 250  # a report every 250 steps: 0.25 s of simulated time at 1 ms
REFRESH_S = 0.5

_counters: tuple[Any, Any] | None = None  # (announced, taken), shared with forked workers
_bar: Any = None  # the tqdm bar drawn in this process, if any


@contextlib.contextmanager
def counting() -> Iterator[None]:
    """Count the steps of every master loop started in the block (and in its forks)."""
    global _counters
    import multiprocessing

    ctx = multiprocessing.get_context("fork" if sys.platform != "win32" else "spawn")
    old = _counters
    _counters = (ctx.Value("q", 0), ctx.Value("q", 0))
    try:
        yield
    finally:
        _counters = old


def _add(value: Any, n: int) -> None:
    with value.get_lock():
        value.value += n


def step_callback(n_steps: int) -> tuple[Callable[[int, int], None] | None, int]:
    """(callback, every) for a master loop of ``n_steps`` steps: (None, 0) when nothing counts.

    The loop's steps are announced at once; the callback adds the steps taken since its
    last call.
    """
    counters = _counters
    if counters is None:
        return None, 0
    announced, taken = counters
    _add(announced, int(n_steps))
    last = [0]

    def report(n: int, _total: int) -> None:
        _add(taken, n - last[0])
        last[0] = n

    return report, STEP_EVERY


def finish(n_steps: int, n_done: int) -> None:
    """A loop of ``n_steps`` ended after ``n_done`` reported: count the rest as taken."""
    if _counters is not None:
        _add(_counters[1], max(0, int(n_steps) - int(n_done)))


@contextlib.contextmanager
def bar(desc: str, enabled: bool = True) -> Iterator[None]:
    """Draw the counters of :func:`counting` as one bar on stderr, if it is a terminal."""
    global _bar
    if not enabled or _counters is None or not sys.stderr.isatty():
        yield
        return
    from tqdm import tqdm

    announced, taken = _counters
    stop = threading.Event()
    try:  # a terminal that reports no size (a bare pty, `script`): 100 x 24 (tqdm hides
        # a bar below the last of 0 rows)
        size = os.get_terminal_size(sys.stderr.fileno())
        sized = size.columns > 0 and size.lines > 0
    except (OSError, ValueError, AttributeError):
        sized = False
    fixed = {} if sized else {"ncols": 100, "nrows": 24}
    pbar = tqdm(total=0, desc=desc, unit="step", unit_scale=True, file=sys.stderr,
                dynamic_ncols=sized, leave=False, mininterval=0.0, **fixed)  # fmt: skip

    def draw() -> None:
        while not stop.wait(REFRESH_S):
            pbar.total = max(announced.value, 1)
            pbar.n = min(taken.value, pbar.total)
            pbar.refresh()

    thread = threading.Thread(target=draw, name="zts-progress", daemon=True)
    _bar = pbar
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(2 * REFRESH_S)
        _bar = None
        pbar.close()


def describe(desc: str) -> bool:
    """Change the bar's description (e.g. points done); False when no bar is drawn."""
    if _bar is None:
        return False
    _bar.set_description_str(desc, refresh=False)
    return True


def write(msg: str) -> None:
    """A line on stderr, above the bar while one is drawn."""
    if _bar is not None:
        _bar.write(msg, file=sys.stderr)
    else:
        print(msg, file=sys.stderr, flush=True)
