"""Real-time mode: wall-clock cycle on python-can Notifier threads; stops by itself and
reports its statistics (the figures themselves are measured in benchmarks/bench_can.py)."""

import threading

import numpy as np
import pytest

from hil_mock.errors import CanConfigError
from hil_mock.system import CanServoSystem
from hil_mock.timing import run_realtime


def test_realtime_run_stops_and_reports_statistics():
    before = threading.active_count()
    s = CanServoSystem(6, realtime=True, faults="drive_fault:node=2,t=0.2")
    try:
        out = run_realtime(s, 0.4)
    finally:
        s.close()
    assert threading.active_count() <= before  # notifiers and the drive thread are gone
    assert out["cycles"] == 400
    for key in ("rate_hz", "jitter_p99_us", "jitter_max_us", "feedback_p99_us", "overruns"):
        assert np.isfinite(out[key]) and out[key] >= 0
    assert out["lost_frames"] >= 0 and out["late_feedback"] >= 0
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
    finally:
        s.close()
        rt.close()
