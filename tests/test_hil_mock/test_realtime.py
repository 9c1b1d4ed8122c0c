"""Real-time mode: wall-clock cycle on python-can Notifier threads; stops by itself and
reports its statistics (the figures themselves are measured in benchmarks/bench_can.py)."""

import struct
import sys
import threading
import time
import uuid

import can
import numpy as np
import pytest
from can.interfaces.virtual import VirtualBus

from hil_mock.cia402 import EMCY_SYNC_LOSS
from hil_mock.errors import CanConfigError
from hil_mock.od import COUNTS_PER_RAD
from hil_mock.rack import DriveRack
from hil_mock.system import CanServoSystem
from hil_mock.timing import run_realtime
from hil_mock.trajectory import demo_trajectory, demo_velocity
from hil_mock.wire import CopyingVirtualBus


def test_realtime_run_stops_and_reports_statistics():
    before = threading.active_count()
    s = CanServoSystem(6, realtime=True, faults="drive_fault:node=2,t=0.2")
    try:
        out = run_realtime(s, 0.4)
    finally:
        s.close()
    assert threading.active_count() <= before  # notifiers and the drive thread are gone
    # the run ends at its duration: every deadline is a cycle or a skipped one
    assert out["cycles"] + out["skipped_cycles"] == 400 and out["cycles"] >= 2
    assert out["requested_rate_hz"] == 1000.0
    for key in ("rate_hz", "jitter_p99_us", "jitter_max_us", "feedback_p99_us"):
        assert np.isfinite(out[key]), key
    assert out["rate_hz"] > 0 and out["feedback_p99_us"] > 0  # a frame takes time
    assert out["jitter_p99_us"] <= out["jitter_max_us"]  # a percentile is at most the max
    # no frame fault: the virtual bus delivers every frame (late ones are late, not lost)
    assert out["lost_frames"] == 0 and out["discarded_rpdo"] == 0
    assert out["late_feedback"] <= out["cycles"] * 6
    # the warning says exactly what the figures say
    slow = out["rate_hz"] < 0.995 * 1000.0 or out["overruns"] > 0
    assert (out["warning"] is not None) == slow
    # Node 2 reports a fault by EMCY: the injected 0x2310, or, when the shared machine
    # stalled the master for more than 10 periods before that, the SYNC loss 0x8700 that
    # already holds the drive in FAULT (a wall-clock run cannot promise which).
    emcy = [e["detail"][:6] for e in out["events"] if e["kind"] == "emcy" and e["node"] == 2]
    assert {"0x2310", "0x8700"} & set(emcy)
    assert all(set(e) == {"t", "node", "kind", "detail"} for e in out["events"])


def test_realtime_needs_a_realtime_system():
    s, rt = CanServoSystem(1), CanServoSystem(1, realtime=True)
    try:
        with pytest.raises(CanConfigError, match="realtime=True"):
            run_realtime(s, 0.1)
        with pytest.raises(CanConfigError, match="virtual-time"):
            rt.cycle(1)
        with pytest.raises(CanConfigError, match="realtime=True"):
            s.realtime_cycle()
    finally:
        s.close()
        rt.close()


def test_realtime_run_restores_the_thread_switch_interval():
    before = sys.getswitchinterval()
    s = CanServoSystem(2, realtime=True)
    try:
        run_realtime(s, 0.05)
    finally:
        s.close()
    assert sys.getswitchinterval() == before


def test_a_stall_of_the_whole_process_is_no_sync_loss():
    # the real-time allowance, exercised on the clock of a virtual-time system
    s = CanServoSystem(2)
    try:
        s.bring_up()
        for n in range(1, 6):
            s.cycle(n, [0.0, 0.0])
        stalled, starved = s.drives
        for d in s.drives:
            d.sync_loss_periods = 10.0
        stalled.stall_periods = 3.0
        t = 5e-3  # the last SYNC
        # the stalled drive's own ticks stop for 15 ms (the process did not run) ...
        stalled.tick(t + 1e-3)
        stalled.tick(t + 16e-3)
        # ... the starved one ticks on every millisecond and sees no SYNC for 16 ms
        for k in range(1, 17):
            starved.tick(t + k * 1e-3)
        assert stalled.state == "OPERATION ENABLED"
        assert stalled.stalled_s == pytest.approx(14e-3)
        assert starved.state in ("FAULT REACTION ACTIVE", "FAULT")
        assert starved.error_code == EMCY_SYNC_LOSS
    finally:
        s.close()


def test_the_virtual_bus_copy_is_the_frame_python_can_delivers():
    buses = []
    got = []
    for cls in (VirtualBus, CopyingVirtualBus):
        ch = f"test-{uuid.uuid4().hex}"
        a, b = cls(channel=ch), cls(channel=ch)
        buses += [a, b]
        msg = can.Message(arbitration_id=0x181, data=[1, 2, 3, 4, 5, 6], is_extended_id=False)
        a.send(msg)
        got.append((b.recv(1.0), ch, msg))
        assert a.recv(0) is None  # no own messages
    try:
        (stock, _, _), (ours, ch, msg) = got
        assert ours.equals(stock, timestamp_delta=None, check_channel=False)
        assert (ours.is_rx, ours.channel) == (stock.is_rx, ch)
        assert ours.data == msg.data and ours.data is not msg.data
    finally:
        for bus in buses:
            bus.shutdown()


def test_an_overloaded_run_warns_skips_and_stops_at_its_duration():
    s = CanServoSystem(2, realtime=True)
    stalls = []

    def slow_trajectory(t):
        if 0.02 < t and not stalls:
            stalls.append(t)
            time.sleep(0.0105)  # this cycle takes more than 10 periods
        return [0.0, 0.0]

    try:
        out = run_realtime(s, 0.1, trajectory=slow_trajectory)
    finally:
        s.close()
    # the stalled cycle started at its deadline d_k; the next starts after d_k + 10.5 ms,
    # at least 9.5 periods after its own deadline d_k + 1 ms: 9 deadlines skipped at least
    assert out["overruns"] >= 1 and out["skipped_cycles"] >= 9
    assert out["cycles"] + out["skipped_cycles"] == 100
    assert "achieved" in out["warning"] and "skipped" in out["warning"]


def test_realtime_velocity_feedforward_sends_the_real_offsets():
    duration = 0.3
    traj, vel = demo_trajectory(2, duration), demo_velocity(2, duration)
    asked = []

    def velocity(t):
        v = vel(t)
        asked.append(round(v[1] * COUNTS_PER_RAD))  # what axis 2 must be sent this cycle
        return v

    s = CanServoSystem(2, realtime=True, velocity_feedforward=True)
    try:
        out = run_realtime(s, duration, trajectory=traj, velocity=velocity)
        frames = s.frame_log()
    finally:
        s.close()
    offsets = [struct.unpack_from("<i", f.data)[0] for f in frames if f.id == 0x302]
    # one RPDO2 per cycle with the velocity of that cycle, in counts/s: exactly
    assert len(asked) == out["cycles"] and offsets == asked
    # demo_velocity of axis 2: 0.4 rad over 0.24 s, peak 1.875 * 0.4 / 0.24 = 3.125 rad/s
    peak = 1.875 * 0.4 / (0.8 * duration) * COUNTS_PER_RAD
    assert 0 < max(offsets) <= round(peak) + 1 and min(offsets) >= 0  # the move, not zeros


def test_in_one_process_every_sync_is_answered_in_its_own_cycle():
    # the drives answer in the master's thread: whatever the host's load, each cycle's
    # feedback is in before the master supervises (late_cycles, a timing figure, may not)
    s = CanServoSystem(3, realtime=True)
    try:
        out = run_realtime(s, 0.2)
        cycles = out["cycles"]
        assert out["late_feedback"] == 0 and out["lost_frames"] == 0
        for d in s.drives:
            assert d.sync_count == cycles and d.missed_sync == 0 and d.missed_rpdo == 0
        assert set(s.master.arrivals.values()) == {cycles}  # both TPDOs of every drive
        assert 0 <= out["late_cycles"] <= cycles
        assert out["cycle_cost_p50_us"] <= out["cycle_cost_p99_us"]
    finally:
        s.close()


def test_a_realtime_priority_is_taken_for_the_run_and_given_back():
    import os

    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    s = CanServoSystem(1, realtime=True)
    try:
        out = run_realtime(s, 0.05, priority=1)
    except CanConfigError as exc:  # a host that does not grant SCHED_FIFO says so
        assert "priority 1 (SCHED_FIFO) not granted" in str(exc)
        assert s.master.cycles == 0  # refused before anything was sent
    else:
        assert out["cycles"] + out["skipped_cycles"] == 50
    finally:
        s.close()
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before
    for bad in (0, 100, 1.5, True):
        rt = CanServoSystem(1, realtime=True)
        try:
            with pytest.raises(CanConfigError, match="real-time priority must be an integer"):
                run_realtime(rt, 0.05, priority=bad)
        finally:
            rt.close()
        with pytest.raises(CanConfigError, match="real-time priority must be an integer"):
            DriveRack(1, priority=bad)
