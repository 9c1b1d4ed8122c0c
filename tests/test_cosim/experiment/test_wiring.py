"""How a run's limits are measured and when a run is no move to measure (cosim.experiment.wiring).

    variant --q_ref--> [CAN drives --q_ref (latched)-->] plant --> tracker
       limits: the setpoints sent (and what the drives latched), by differences at h
       failed: the drives stopped (fault, quick stop, EMCY), not enabled at the end, or the
               TCP never moved / stopped short of the end
"""

from __future__ import annotations

import os
import types

import numpy as np
import pytest

from cosim.engine.traces import MemoryTrace
from cosim.experiment.wiring import _drive_targets, run_failure

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
SETUP = types.SimpleNamespace(path=types.SimpleNamespace(length=1.0))


def _trace(p_true, p_cmd, enabled=None):
    arrays = {"p_true": np.asarray(p_true, float), "p_cmd": np.asarray(p_cmd, float)}
    if enabled is not None:
        arrays["drive_enabled"] = np.asarray(enabled, float)
    return MemoryTrace(arrays, len(p_true), 1e-3)


def _line(n=100, reach=1.0):
    y = np.linspace(0.0, reach, n)
    return np.column_stack([np.zeros(n), y, np.zeros(n)])


def test_a_run_that_reached_the_end_has_not_failed():
    assert run_failure(SETUP, _trace(_line(), _line()), []) is None
    # a CAN event that is not a stop (a late frame, a warning) is no failure either
    events = [{"kind": "late_feedback", "t": 0.1, "node": 2, "detail": "x"}]
    assert run_failure(SETUP, _trace(_line(), _line(), np.ones((100, 6))), events) is None


def test_drive_stops_are_failures_naming_the_first_and_counting_the_rest():
    events = [{"kind": "quick_stop", "t": 0.003, "node": 0, "detail": "all axes: feedback lost"},
              {"kind": "drive_fault", "t": 0.005, "node": 1, "detail": "0x8700 no SYNC"}]
    why = run_failure(SETUP, _trace(_line(), _line()), events)
    assert why == ("the drives stopped: quick_stop at t = 0.003 s, node 0: all axes: feedback "
                   "lost (and 1 more)")  # fmt: skip


def test_a_disabled_drive_a_still_tcp_and_a_short_stop_are_failures():
    enabled = np.ones((100, 6))
    enabled[-1, [1, 4]] = 0.0
    why = run_failure(SETUP, _trace(_line(), _line(), enabled), [])
    assert why == "drive(s) 2, 5 not in OPERATION ENABLED at the end of the run"
    still = np.zeros((100, 3)) + 1e-4 * np.arange(100)[:, None] / 100
    assert run_failure(SETUP, _trace(still, _line()), []).startswith("the TCP never moved: ")
    why = run_failure(SETUP, _trace(_line(reach=0.5), _line()), [])
    assert why == "the TCP stopped 500 mm short of the end point"


def test_the_drives_latched_targets_are_read_at_the_setpoints_resolution():
    from hil_mock.block import QUANTISATION_RAD

    q = np.linspace(0.0, 1.0, 7)[:, None]
    rounded = q + np.array([0.5, -0.5, 1.0, -1.0, 0.9, 0.0, 0.3])[:, None] * QUANTISATION_RAD
    np.testing.assert_array_equal(_drive_targets(q, rounded), q)  # within a count: the same
    stale = rounded.copy()
    stale[3] = q[2]  # the target of the step before, latched again
    got = _drive_targets(q, stale)
    assert got[3, 0] == q[2, 0] and np.array_equal(np.delete(got, 3), np.delete(q, 3))


@pytest.mark.slow
def test_an_overloaded_bus_is_reported_as_failed_not_within_the_limits(tmp_path, capsys):
    # examples/scenarios/can_overloaded.toml: the master quick-stops every axis at 3 ms;
    # the table said "overshoot 1000.06 mm ... limits ok"
    import json

    from cosim.cli import main

    path = os.path.join(ROOT, "examples", "scenarios", "can_overloaded.toml")
    assert main(["run", path, "--json", "--no-plots", "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr()
    v = json.loads(out.out)["variants"]
    for name in ("unshaped", "ztd"):
        m = v[name]
        assert m["failed"].startswith("the drives stopped: quick_stop at t = 0.003 s")
        assert m["limits_ok"] is False and m["settle_s"] is None and m["overshoot_mm"] is None
    assert "FAILED" in out.err
