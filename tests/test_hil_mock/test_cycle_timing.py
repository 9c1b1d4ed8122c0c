"""What the wire measures of the cycles (hil_mock.cycle_timing), on end-of-frame times
it is told: SYNC latency, feedback latency, late cycles.

    master queues SYNC n (tag "sync", n) --end of frame--> drives answer (tag "tpdo", n)
"""

import math

import pytest

from hil_mock.cycle_timing import CycleTiming

T = 1e-3


def test_a_cycle_in_time_and_one_late():
    c = CycleTiming(T, feedback_frames=2, master_id=127)
    c.start(1)
    assert c.tag(127, 0x080) == ("sync", 1) and c.tag(127, 0x201) is None
    assert c.tag(None, 0x181) is None  # no SYNC answered yet
    c.sync_ended(1, 1.2e-3)
    assert c.tag(None, 0x181) == ("tpdo", 1) and c.tag(None, 0x701) is None
    c.answering = None
    c.tpdo_ended(1, 1.5e-3)
    c.tpdo_ended(1, 1.8e-3)  # the last TPDO, before t_1 + T
    c.deadline(1)
    c.start(2)
    c.sync_ended(2, 2.1e-3)
    c.tpdo_ended(2, 3.4e-3)
    c.tpdo_ended(2, 3.5e-3)  # after t_2 + T = 3 ms
    c.deadline(2)
    c.start(3)
    c.deadline(3)  # no feedback at all
    out = c.summary(busy_s=1.5e-3)
    assert out["measured_load"] == pytest.approx(1.5e-3 / (3 * T))
    assert out["sync_latency_max_s"] == pytest.approx(0.2e-3)
    assert out["feedback_latency_max_s"] == pytest.approx(1.5e-3)
    assert out["late_cycles"] == 2 and out["cycles_without_all_feedback"] == 1


def test_no_cycle_no_latency():
    out = CycleTiming(T, feedback_frames=2, master_id=127).summary(busy_s=0.0)
    assert math.isnan(out["sync_latency_max_s"]) and math.isnan(out["feedback_latency_p99_s"])
    assert out["late_cycles"] == 0 and out["cycles_without_all_feedback"] == 0
