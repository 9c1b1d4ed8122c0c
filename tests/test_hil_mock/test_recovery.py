"""The master's fault reaction (hil_mock.recovery) step by step, on the states it is told:
quick stop all, at rest, fault reset on bit 7's edges, shutdown, enable, hold.

    states, reachable, demand --> Recovery.advance --> mode, controlword, hold
"""

from hil_mock.bringup import (
    CW_DISABLE_VOLTAGE,
    CW_ENABLE,
    CW_FAULT_RESET,
    CW_QUICK_STOP,
    CW_SHUTDOWN,
)
from hil_mock.events import EventLog
from hil_mock.recovery import Recovery

SOD, RTSO, OE = "SWITCH ON DISABLED", "READY TO SWITCH ON", "OPERATION ENABLED"


def demand(nid):
    return 100 * nid


def test_a_fault_walks_every_mode_back_to_holding():
    events = EventLog()
    r = Recovery([1, 2], events, auto_recover=True)
    r.stop_all(0.0, "before the run", demand)
    assert r.mode == "idle"  # nothing to stop yet
    r.mode = "run"
    r.stop_all(0.1, "EMCY", demand)
    assert r.mode == "stopping" and set(r.controlword.values()) == {CW_QUICK_STOP}
    assert r.hold == {1: 100, 2: 200}
    r.advance(0.2, {1: "QUICK STOP ACTIVE", 2: SOD}, lambda n: True, demand)
    assert r.mode == "stopping"  # axis 1 still moving
    r.advance(0.3, {1: "FAULT", 2: SOD}, lambda n: True, demand)
    assert r.mode == "resetting"
    r.advance(0.4, {1: "FAULT", 2: SOD}, lambda n: True, demand)
    assert r.controlword == {1: CW_FAULT_RESET, 2: CW_QUICK_STOP}
    r.advance(0.5, {1: "FAULT", 2: SOD}, lambda n: True, demand)
    assert r.controlword[1] == CW_DISABLE_VOLTAGE  # bit 7 again only after a 0
    r.advance(0.6, {1: SOD, 2: SOD}, lambda n: True, demand)
    assert r.mode == "enabling" and set(r.controlword.values()) == {CW_SHUTDOWN}
    r.advance(0.7, {1: RTSO, 2: RTSO}, lambda n: True, demand)
    assert set(r.controlword.values()) == {CW_ENABLE}
    r.advance(0.8, {1: OE, 2: OE}, lambda n: True, demand)
    assert r.mode == "hold"
    kinds = [e["kind"] for e in events.as_list()]
    assert kinds == ["quick_stop", "stopped", "fault_reset", "recovered"]


def test_an_unreachable_drive_keeps_all_stopped_and_without_auto_recover_they_stay():
    r = Recovery([1, 2], EventLog(), auto_recover=True)
    r.mode = "run"
    r.stop_all(0.0, "feedback lost", demand)
    r.advance(0.1, {1: SOD, 2: SOD}, lambda n: n != 2, demand)
    assert r.mode == "stopping"
    manual = Recovery([1], EventLog(), auto_recover=False)
    manual.mode = "hold"
    manual.stop_all(0.0, "heartbeat lost", demand)
    manual.advance(0.1, {1: SOD}, lambda n: True, demand)
    assert manual.mode == "stopping" and manual.controlword[1] == CW_QUICK_STOP
    manual.release()
    assert manual.mode == "released" and manual.controlword[1] == CW_SHUTDOWN
