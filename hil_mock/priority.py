"""The real-time (SCHED_FIFO) priority of a thread that runs a wall-clock CAN cycle."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from hil_mock.errors import CanConfigError

__all__ = ["check_priority", "realtime_priority"]


def check_priority(priority: int | None) -> int | None:
    """A real-time priority for SCHED_FIFO (1..99 on Linux), or None.

    Raises
    ------
    CanConfigError
        Naming the value when it is no such priority or the platform has no SCHED_FIFO.
    """
    if priority is None:
        return None
    if not hasattr(os, "SCHED_FIFO"):
        raise CanConfigError(f"real-time priority {priority!r}: this platform has no SCHED_FIFO")
    low, high = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
    if not isinstance(priority, int) or isinstance(priority, bool) or not low <= priority <= high:
        raise CanConfigError(
            f"real-time priority must be an integer in {low}..{high}, got {priority!r}"
        )
    return priority


@contextlib.contextmanager
def realtime_priority(priority: int | None) -> Iterator[None]:
    """The calling thread under SCHED_FIFO at ``priority`` while the block runs (None: as
    it is), its scheduling restored after.

    On a host whose cores other jobs keep busy, the kernel's fair scheduler shares a core
    among all of them; the wall-clock cycle then loses whole time slices (milliseconds)
    to them, however little work it has. A real-time priority lets the cycle take the
    core when its deadline comes (the kernel still keeps 5 % for the others by default).

    Raises
    ------
    CanConfigError
        When the priority is invalid or not granted (it needs CAP_SYS_NICE or an
        RLIMIT_RTPRIO allowance), naming the priority and the reason.
    """
    if priority is None or check_priority(priority) is None:
        yield
        return
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        raise CanConfigError(
            f"real-time priority {priority} (SCHED_FIFO) not granted: {exc.strerror}; it "
            "needs CAP_SYS_NICE or an RLIMIT_RTPRIO allowance"
        ) from None
    try:
        yield
    finally:
        os.sched_setscheduler(0, policy, param)
