"""The real-time cycle: the CAN servo system on the wall clock, paced to absolute deadlines.

Cycle n is due at t_start + n T (``time.perf_counter_ns``, integer nanoseconds, so the
deadlines do not drift). The master sleeps until 0.25 ms before the deadline and spins the
rest (``time.sleep`` overshoots by more than that). A cycle that starts more than one period
late is an overrun: the deadlines it missed are skipped, so a run always ends at its
requested duration, ``cycles + skipped_cycles = round(duration / T)``.

With the drives in this process, one cycle runs in one thread, as the virtual-time cycle
does, on the wall clock: RPDOs and SYNC go onto python-can's virtual channel, the drives
take them off it and answer with their TPDOs, the master takes those off; then the drives
tick (heartbeats, supervision, ramps) and the master supervises. No thread hands a frame
to another, so a frame's way costs its work only, not a thread wake-up under the GIL. With
the drives elsewhere (``interface``), the master takes the TPDOs off the bus itself in the
same thread, waiting for them until the feedback timeout (outside the run, for bring-up's
and release's SDO answers, a python-can Notifier thread delivers the frames).

Statistics: achieved rate (cycles - 1 over the span of their starts), period jitter
|period - T| p99 and maximum, SYNC-to-all-feedback latency p99, late cycles (the TPDOs
of all drives not in by the feedback timeout after SYNC), the wall time a cycle's work
takes (p50, p99), overruns and skipped cycles, lost frames.
"""

from __future__ import annotations

import contextlib
import gc
import math
import sys
import time
from collections.abc import Iterable
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from hil_mock.errors import CanConfigError
from hil_mock.od import COUNTS_PER_RAD
from hil_mock.priority import realtime_priority
from hil_mock.system import CanServoSystem
from hil_mock.trajectory import Trajectory, demo_trajectory, demo_velocity
from zts_fmu.checks import finite_positive

__all__ = ["run_realtime", "REALTIME_SWITCH_INTERVAL_S", "SPIN_S"]

# The interpreter's thread switch interval during a run with the drives elsewhere [s].
REALTIME_SWITCH_INTERVAL_S = 5e-4
# The last part of the wait before a deadline is spent spinning [s]: a sleep wakes up late
# by about 0.1 ms on an idle machine, more on a loaded one.
SPIN_S = 2.5e-4
# After a run with the drives elsewhere: TPDOs still missing are lost once none came for [s]
QUIET_S = 0.5


def _percentile(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if values.size else float("nan")


class _Record:
    """What the paced loop records of the cycles it runs."""

    def __init__(self, cycles: int) -> None:
        self.cycles = cycles  # deadlines in the run
        self.starts = np.empty(cycles)  # each cycle's start [s], perf_counter
        self.feedback = np.full(cycles, np.nan)  # SYNC to the cycle's last TPDO [s]
        self.cost = np.empty(cycles)  # wall time of the cycle's work [s]
        self.done = self.overruns = self.late_cycles = 0
        self.release_delay_s: float | None = None  # last cycle's start to the release SYNC


def run_realtime(
    system: CanServoSystem,
    duration_s: float,
    trajectory: Trajectory | None = None,
    feedback_timeout_s: float | None = None,
    velocity: Trajectory | None = None,
    acceleration: Trajectory | None = None,
    priority: int | None = None,
) -> dict[str, Any]:
    """Bring the system up and run it on the wall clock for ``duration_s``; then stop.

    Parameters
    ----------
    system : CanServoSystem built with ``realtime=True``
    duration_s : float > 0 [s]
    trajectory : callable t [s] -> joint setpoints [rad], default ``demo_trajectory``
    feedback_timeout_s : float or None, how long after SYNC the master waits for all
        TPDOs (default 0.8 T, leaving the rest of the period to supervision); a cycle whose
        feedback is not all in by then is a late cycle
    velocity, acceleration : callables t [s] -> joint velocities [rad/s] and
        accelerations [rad/s^2] or None; sent as offsets when the system runs with
        feedforward (default with the demo trajectory: its exact derivative)
    priority : int or None, run the cycles under SCHED_FIFO at this priority (1..99;
        ``hil_mock.priority.realtime_priority``); None: the thread's own scheduling

    Returns
    -------
    dict: ``system.summary()`` with "rate_hz" the achieved rate (NaN under two cycles) and
    "requested_rate_hz", "jitter_p99_us", "jitter_max_us", "feedback_p99_us" (SYNC to the
    last TPDO of the cycle), "late_cycles", "cycle_cost_p50_us" and "cycle_cost_p99_us"
    (wall time of a cycle's work; with the drives elsewhere the wait for their feedback
    included), "overruns" (cycles that started more than one period
    late), "skipped_cycles", "release_delay_s" (drives elsewhere: the last cycle's start to
    the release's SYNC, sent at the next deadline at the cycle's priority; None with the
    drives here), and "warning" (a sentence, or None) when the achieved rate is
    more than 0.5 % below the requested one or cycles overran
    """
    if not system.realtime:
        raise CanConfigError("run_realtime needs a CanServoSystem built with realtime=True")
    period = system.period_s
    finite_positive(duration_s, "duration", CanConfigError, "s")
    record = _Record(max(1, round(duration_s / period)))
    setpoints = _setpoints(system, duration_s, trajectory, velocity, acceleration)
    timeout = 0.8 * period if feedback_timeout_s is None else float(feedback_timeout_s)
    here = system.rack_bus is not None  # the drives answer in this thread
    # the priority first: a priority not granted fails before anything is sent
    prio = contextlib.ExitStack()
    prio.enter_context(realtime_priority(priority))
    try:
        system.bring_up()
    except BaseException:
        prio.close()
        raise
    switch_interval = sys.getswitchinterval()
    if not here:
        # the master takes its frames off the bus itself, in this thread (no Notifier
        # thread to wake per frame); other threads of the process get the GIL soon
        system.link.receive_in_background(False)
        sys.setswitchinterval(min(switch_interval, REALTIME_SWITCH_INTERVAL_S))
    t_end = float("inf")
    # The objects alive now are no garbage: out of the collector's sight for the run, so
    # a full collection does not walk them in the middle of a cycle.
    gc.collect()
    gc.freeze()
    try:
        next_deadline_ns = _paced_cycles(system, record, setpoints, timeout, here)
        t_end = system.clock()
        if not here:
            # the release at the next deadline, still at the cycle's priority: the drives
            # leave OPERATION ENABLED before their SYNC supervision can miss a SYNC
            record.release_delay_s = _release_elsewhere(system, next_deadline_ns, record)
        system.master.absorb_late_feedback()
    finally:
        prio.close()
        system.link.receive_in_background(True)
        gc.unfreeze()
        sys.setswitchinterval(switch_interval)
    return _statistics(system, record, t_end)


_Setpoints = tuple[Trajectory, Trajectory | None, Trajectory | None]


def _setpoints(
    system: CanServoSystem,
    duration_s: float,
    trajectory: Trajectory | None,
    velocity: Trajectory | None,
    acceleration: Trajectory | None,
) -> _Setpoints:
    """The trajectory and the feedforward offsets the run sends (None: not sent)."""
    traj = trajectory or demo_trajectory(system.axes, duration_s)
    master = system.master
    vel = velocity
    if vel is None and trajectory is None and master.velocity_feedforward:
        vel = demo_velocity(system.axes, duration_s)
    if not master.velocity_feedforward:
        vel = None
    acc = acceleration if master.acceleration_feedforward else None
    return traj, vel, acc


def _counts(ids: list[int], values: ArrayLike | None) -> dict[int, int] | None:
    """Joint values [rad, rad/s, rad/s^2] in encoder counts, by node id."""
    if values is None:
        return None
    joints = cast(Iterable[float], values)  # one value per drive
    return {nid: round(x * COUNTS_PER_RAD) for nid, x in zip(ids, joints, strict=True)}


def _wait_until(deadline_ns: int) -> int:
    """Sleep, then spin, until ``deadline_ns`` (perf_counter_ns); the time it is then."""
    clock_ns = time.perf_counter_ns
    remaining = deadline_ns - clock_ns()
    spin_ns = round(SPIN_S * 1e9)
    if remaining > spin_ns:
        time.sleep((remaining - spin_ns) * 1e-9)
    while (now := clock_ns()) < deadline_ns:
        pass
    return now


def _paced_cycles(
    system: CanServoSystem, record: _Record, setpoints: _Setpoints, timeout: float, here: bool
) -> int:
    """Run the cycles to their absolute deadlines, recording each (see the module
    docstring: sleep, then spin; a cycle more than a period late skips the missed ones).
    Returns the deadline after the last cycle [perf_counter_ns]."""
    traj, vel, acc = setpoints
    master = system.master
    ids = list(master.ids)
    cycles = record.cycles
    period_ns = round(system.period_s * 1e9)
    k = 0  # index of the next deadline
    clock_ns = time.perf_counter_ns
    t_start = clock_ns() + 2 * period_ns
    last_start = t_start
    while k < cycles:
        deadline = t_start + k * period_ns
        now = _wait_until(deadline)
        late = now - deadline
        if late > period_ns:
            record.overruns += 1
            k += late // period_ns  # skip the deadlines already missed
            if k >= cycles:
                break
        done = record.done
        record.starts[done] = now * 1e-9
        last_start = now
        t = (now - t_start) * 1e-9
        q = traj(t)
        v = None if vel is None else vel(t)
        a = None if acc is None else acc(t)
        if here:
            system.realtime_cycle(q, v, a)
            complete = master.feedback_t is not None
        else:
            complete = _cycle_elsewhere(system, ids, q, v, a, timeout)
        if complete and master.feedback_t is not None:
            latency = master.feedback_t - master.sync_sent_t
            record.feedback[done] = latency
            complete = latency <= timeout
        record.late_cycles += not complete
        record.cost[done] = (clock_ns() - now) * 1e-9
        record.done += 1
        k += 1
    # the next deadline after the last cycle that ran (not one already past)
    return max(t_start + k * period_ns, last_start + period_ns)


def _cycle_elsewhere(
    system: CanServoSystem,
    ids: list[int],
    q: ArrayLike,
    v: ArrayLike | None,
    a: ArrayLike | None,
    timeout: float,
) -> bool:
    """One cycle with the drives elsewhere (setpoints ``q``, feedforward ``v``, ``a``),
    their TPDOs taken off the bus in this thread until ``timeout`` [s] after SYNC;
    whether all came."""
    master = system.master
    system.release_and_fire(system.clock())
    system.link.receive(0.0)  # what came since the last cycle (heartbeats, late TPDOs)
    master.send_cycle(_counts(ids, q), _counts(ids, v), _counts(ids, a))
    until = master.sync_sent_t + timeout
    while master.feedback_t is None:
        left = until - time.perf_counter()
        if left <= 0 or not system.link.receive(left):
            break
    complete = master.feedback_t is not None
    master.end_cycle(system.clock())
    return complete


def _release_elsewhere(system: CanServoSystem, deadline_ns: int, record: _Record) -> float:
    """After the run, drives elsewhere: the release cycle at ``deadline_ns`` (the next
    deadline, in this thread, at its priority), then NMT, the heartbeat consumer off and
    the drives' states read back (``Cia402Master.release``), and the feedback still on
    its way waited for. Returns the time from the last cycle's start to the release's
    SYNC [s]."""
    master = system.master
    now = _wait_until(deadline_ns)
    master.release_cycle()
    delay = now * 1e-9 - float(record.starts[record.done - 1]) if record.done else 0.0
    system.link.receive_in_background(True)  # the release's SDO answers
    master.finish_release()
    # feedback may still be on its way (the drives' process may lag on a loaded host):
    # wait until every TPDO is in, or none came for QUIET_S
    seen, quiet_since = -1, time.perf_counter()
    while master.feedback_shortfall() and time.perf_counter() - quiet_since < QUIET_S:
        now_seen = sum(master.arrivals.values())
        if now_seen != seen:
            seen, quiet_since = now_seen, time.perf_counter()
        time.sleep(0.01)
    return delay


def _statistics(system: CanServoSystem, record: _Record, t_end: float) -> dict[str, Any]:
    """``system.summary()`` with the run's figures (see ``run_realtime``)."""
    master = system.master
    period = system.period_s
    cycles, done, overruns = record.cycles, record.done, record.overruns
    starts = record.starts[:done]
    jitter = np.abs(np.diff(starts) - period) * 1e6
    out = system.summary()
    # what the drives did once no SYNC came any more is no part of the run
    out["events"] = [e for e in out["events"] if e["t"] <= t_end + 1e-9]
    if not any(r.kind == "duplicate" for r in system.rules):
        # late frames in real time can lag by several cycles: count what never came
        drives_lost = out["lost_frames"] - master.lost_feedback_frames()
        out["lost_frames"] = drives_lost + master.feedback_shortfall()
    span = starts[-1] - starts[0] if done > 1 else 0.0
    out["requested_rate_hz"] = 1.0 / period
    out["rate_hz"] = float((done - 1) / span) if span > 0 else float("nan")
    out["jitter_p99_us"] = _percentile(jitter, 99)
    out["jitter_max_us"] = float(jitter.max()) if jitter.size else float("nan")
    feedback = record.feedback[:done]
    out["feedback_p99_us"] = _percentile(feedback[np.isfinite(feedback)] * 1e6, 99)
    out["late_cycles"] = record.late_cycles
    out["cycle_cost_p50_us"] = _percentile(record.cost[:done] * 1e6, 50)
    out["cycle_cost_p99_us"] = _percentile(record.cost[:done] * 1e6, 99)
    out["overruns"] = overruns
    out["skipped_cycles"] = cycles - done
    # drives elsewhere: the last cycle's start to the release SYNC [s] (at most a period)
    out["release_delay_s"] = record.release_delay_s
    out["warning"] = None
    achieved = out["rate_hz"]
    if not math.isfinite(achieved) or achieved < 0.995 / period or overruns:
        shown = f"{achieved:.1f} Hz" if math.isfinite(achieved) else "no rate"
        out["warning"] = (
            f"achieved {shown} of the requested {1.0 / period:g} Hz: {overruns} cycles "
            f"started more than one period late, {cycles - done} of {cycles} cycles skipped; "
            "lower the rate or the number of axes"
        )
    return out
