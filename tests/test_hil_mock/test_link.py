"""The wire in virtual time (hil_mock.link, hil_mock.cycle_timing): frames reach their
receivers at their end of frame; below 100 % load every frame is in its cycle, above it
the queues grow and feedback is late; runs are deterministic."""

import math

import numpy as np
import pytest

from hil_mock.errors import CanConfigError
from hil_mock.od import COUNTS_PER_RAD
from hil_mock.system import CanServoSystem

OE = "OPERATION ENABLED"


def sine(t):
    return [0.3 * (i + 1) / 6 * math.sin(2 * math.pi * 0.5 * t) for i in range(6)]


def kinds(summary, kind):
    return [e for e in summary["events"] if e["kind"] == kind]


# ---------------------------------------------------------------- the wire in virtual time
def run_wire(rate_hz, seconds, faults=None, seed=1, **kw):
    """A wire-timed run of the sine; (summary, demands, frame log, SYNC ends by cycle)."""
    period = 1.0 / rate_hz
    s = CanServoSystem(6, period_s=period, faults=faults, seed=seed, wire_timing=True, **kw)
    syncs = {}
    end_of_frame = s.link._end_of_frame

    def spy(ibus, start, end, msg, tag):
        if tag is not None and tag[0] == "sync":
            syncs[tag[1]] = end
        end_of_frame(ibus, start, end, msg, tag)

    s.link._end_of_frame = spy
    try:
        s.bring_up()
        cycles = round(seconds * rate_hz)
        demands = np.empty((cycles, 6))
        for n in range(1, cycles + 1):
            s.cycle(n, sine(n * period))
            demands[n - 1] = s.demands_rad()
        return s.summary(), demands, s.frame_log(), syncs
    finally:
        s.close()


def test_wire_below_100_percent_every_frame_in_its_cycle():
    # 6 axes at 250 Hz on 1 Mbit/s classic CAN: 58.3 % modelled
    out, demands, frames, syncs = run_wire(250.0, 0.4)
    w = out["wire"]
    assert out["bus_load"]["load_percent"] == pytest.approx(58.3, abs=0.05)
    assert w["late_cycles"] == 0 and out["late_feedback"] == 0 and out["lost_frames"] == 0
    assert w["cycles_without_all_feedback"] == 0 and w["pending"] == 0
    assert w["feedback_latency_max_s"] < 4e-3  # all TPDOs in before the deadline t_n + T
    # the measured load is the model's: the cycle's bits at 250 Hz plus the heartbeats
    # actually sent (7 frames of 65 bits per 100 ms round)
    hb = sum(1 for r in frames if 0x700 < r.id <= 0x77F and r.t > 4e-3)
    cycle_bits = 6 * 125 + 6 * 115 + 6 * 135 + 65
    want = (100 * cycle_bits + hb * 65) / 1e6 / 0.4
    assert w["measured_load"] == pytest.approx(want, rel=1e-9)
    # the SYNC of cycle n ends after the 6 RPDOs before it, and in a heartbeat round after
    # the 7 heartbeats queued at the deadline before (their FIFO head; 0x701.. lose only
    # to lower ids, the master's 0x77F is ahead of its RPDOs)
    rpdo_sync = 6 * 125e-6 + 65e-6
    late = np.array([end - n * 4e-3 for n, end in sorted(syncs.items())])
    assert len(late) == 100 and np.all(late >= rpdo_sync - 1e-12)
    assert np.all(late <= rpdo_sync + 7 * 65e-6 + 1e-12)
    assert np.sum(late > rpdo_sync + 1e-12) == -(-hb // 7)  # one cycle a heartbeat round
    # frames are stamped at their end of frame, in wire order
    times = [r.t for r in frames]
    assert times == sorted(times)
    # ... and the drives' demands are the targets, as on the ideal bus
    want = np.array([sine(n * 4e-3) for n in range(1, 101)])
    np.testing.assert_array_equal(demands, np.round(want * COUNTS_PER_RAD) / COUNTS_PER_RAD)


def test_wire_over_100_percent_queues_and_feedback_is_late():
    # 6 axes at 1 kHz on 1 Mbit/s classic CAN: 232 % modelled, 2.315 ms of frames a cycle
    out, _, frames, syncs = run_wire(1000.0, 0.2)
    w = out["wire"]
    assert out["bus_load"]["load_percent"] == pytest.approx(232.0, abs=0.05)
    # the bus never idles once the first cycle is on it
    assert w["measured_load"] >= 1.0 - 1e-3
    # no cycle's feedback makes its deadline: the first cycle alone needs 2.315 ms; the
    # master's SYNC and RPDO1 (0x080, 0x20n) win over the drives' TPDO2 (0x28n), whose
    # FIFO heads then block their TPDO1 too, so the drives' queues grow
    assert w["late_cycles"] == 200 and w["cycles_without_all_feedback"] >= 199
    assert w["feedback_latency_max_s"] == pytest.approx(2.315e-3, abs=1e-9)  # cycle 1
    assert out["late_feedback"] > 6 * 150
    # the master's reaction: 3 cycles without a drive's TPDOs, then every axis stops
    stops = kinds(out, "quick_stop")
    assert kinds(out, "feedback_lost") and stops[0]["t"] == pytest.approx(4e-3)
    assert all(st != OE for st in out["final_states"].values())
    # queueing: a backlog that only grows, waits of a large part of the run
    assert w["pending"] > 900 and w["max_queue_delay_s"] > 0.1
    # the master's heartbeat (0x77F, queued at 0.1 s) has the lowest identifier on the bus
    # and heads the master's FIFO: behind it no SYNC gets out for the rest of the run
    hb = [r.t for r in frames if r.id == 0x77F]
    assert len(hb) == 1 and max(syncs) <= 100 and len(syncs) < 200


def test_wire_runs_are_deterministic():
    a = run_wire(500.0, 0.2, faults="drop:p=0.02;delay:ms=1.5,p=0.05", seed=4)
    b = run_wire(500.0, 0.2, faults="drop:p=0.02;delay:ms=1.5,p=0.05", seed=4)
    assert a[2] == b[2] and a[3] == b[3]  # frame logs (with wire times) and SYNC ends
    np.testing.assert_array_equal(a[1], b[1])
    assert a[0]["wire"] == b[0]["wire"]


def test_wire_timing_is_virtual_time_only():
    with pytest.raises(CanConfigError, match="wire_timing"):
        CanServoSystem(2, realtime=True, wire_timing=True)
    s = CanServoSystem(2)
    try:
        with pytest.raises(CanConfigError, match="wire_timing"):
            s.wire_summary()
    finally:
        s.close()
