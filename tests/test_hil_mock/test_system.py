"""Virtual-CAN integration: bring-up, CSP cycles, each fault kind's reaction, determinism.

Wiring: CanServoSystem = Cia402Master --RPDO/SYNC--> python-can virtual bus --> 6 drives,
drives --TPDO/EMCY/heartbeat--> master; virtual time, one cycle per millisecond.
"""

import math

import numpy as np
import pytest

from hil_mock.cia301 import EMCY_RPDO_TIMEOUT
from hil_mock.cia402 import EMCY_DRIVE_FAULT, EMCY_FOLLOWING_ERROR, EMCY_SYNC_LOSS
from hil_mock.errors import CanConfigError
from hil_mock.od import COUNTS_PER_RAD
from hil_mock.system import CanServoSystem
from hil_mock.timing import run_virtual
from hil_mock.trajectory import demo_trajectory

OE = "OPERATION ENABLED"


def sine(t):
    return [0.3 * (i + 1) / 6 * math.sin(2 * math.pi * 0.5 * t) for i in range(6)]


def run(faults=None, cycles=600, seed=1, traj=sine, record=None):
    """Run ``cycles`` cycles; return (summary, demands [cycles x 6] in rad, system)."""
    s = CanServoSystem(6, faults=faults, seed=seed)
    s.bring_up()
    demands = np.empty((cycles, 6))
    try:
        for n in range(1, cycles + 1):
            s.cycle(n, traj(n * 1e-3))
            demands[n - 1] = s.demands_rad()
        return s.summary(), demands, s
    finally:
        s.close()


def kinds(summary, kind):
    return [e for e in summary["events"] if e["kind"] == kind]


def max_step(demands):
    return float(np.max(np.abs(np.diff(demands, axis=0))))


# On a clean bus the demand moves by at most this per cycle: the sine's top speed
# (0.3 * 2 pi * 0.5 rad/s = 0.942 rad/s) times 1 ms, plus one count of rounding.
CLEAN_STEP = 0.3 * 2 * math.pi * 0.5 * 1e-3 + 1.0 / COUNTS_PER_RAD


def test_bring_up_six_drives_to_operation_enabled():
    s = CanServoSystem(6)
    try:
        s.bring_up()
        assert s.master.state == {n: OE for n in range(1, 7)}
        assert all(d.state == OE and d.mode == 8 for d in s.drives)
        assert all(d.node.nmt.state == "OPERATIONAL" for d in s.drives)
        configured = [e["node"] for e in s.events.as_list() if e["kind"] == "configured"]
        assert configured == [1, 2, 3, 4, 5, 6]
        # PDO mapping as the master wrote it by SDO, read back from each drive's own OD
        for d in s.drives:
            assert d._pdo.rpdo == {
                0x200 + d.node_id: [(0x6040, 0, 2), (0x607A, 0, 4), (0x2002, 0, 1)]
            }
            assert [c for c, _, _ in d._pdo.tpdo] == [0x180 + d.node_id, 0x280 + d.node_id]
            assert [f for _, f, _ in d._pdo.tpdo] == ["<Hl", "<ll"]
            assert d.period_s == pytest.approx(1e-3, abs=1e-15)
    finally:
        s.close()


def test_two_seconds_of_csp_at_1khz_without_lost_frames():
    s = CanServoSystem(6)
    traj = demo_trajectory(6, 2.0)
    err = []
    try:

        def check(n, sys_):
            q = np.array(traj(n * 1e-3))
            err.append(np.max(np.abs(np.array(sys_.demands_rad()) - q)))

        out = run_virtual(s, 2.0, traj, on_cycle=check)
    finally:
        s.close()
    assert out["cycles"] == 2000
    assert out["lost_frames"] == 0 and out["late_feedback"] == 0
    assert out["final_states"] == {str(n): OE for n in range(1, 7)}
    # 6 RPDO + SYNC + 12 TPDO per cycle, plus heartbeats of 6 drives and the master at 10 Hz
    cyclic = [r for r in s.frame_log() if r.id == 0x80]
    assert len(cyclic) == 2000
    assert max(err) <= 0.5 / COUNTS_PER_RAD + 1e-15  # only the encoder rounding


def test_determinism_frame_logs_identical():
    spec = (
        "drop:p=0.005;duplicate:node=3,p=0.01;reorder:node=1,n=4,t=0.1;"
        "delay:node=5,n=2,t=0.2,ms=1.5"
    )
    a = run(spec, cycles=400, seed=7)[2].frame_log()
    b = run(spec, cycles=400, seed=7)[2].frame_log()
    assert len(a) > 7000 and a == b
    c = run(spec, cycles=400, seed=8)[2].frame_log()
    assert c != a  # the seed changes the decisions


def test_drop_counts_lost_frames_and_no_jump():
    out, dem, _ = run("drop:node=2,p=0.02", cycles=600)
    injected = out["faults_injected"]["drop"]
    assert injected > 0
    # every dropped PDO is a lost frame (heartbeats are dropped too but not counted)
    hb = sum(1 for e in kinds(out, "fault_injected") if e["detail"].endswith("0x702"))
    assert out["lost_frames"] == injected - hb
    assert out["final_states"]["2"] == OE  # isolated drops: extrapolated, no fault
    assert max_step(dem) <= CLEAN_STEP * 1.01


def test_delay_is_late_not_lost():
    out, dem, _ = run("delay:node=3,n=3,t=0.3,ms=0.5", cycles=500)
    assert out["faults_injected"]["delay"] == 3
    assert out["lost_frames"] == 0
    assert out["late_feedback"] == 1  # the TPDOs of one cycle came after their deadline
    assert max_step(dem) <= CLEAN_STEP * 1.01


def test_duplicate_frames_are_ignored():
    out, dem, s = run("duplicate:p=0.05", cycles=400)
    assert out["faults_injected"]["duplicate"] > 0
    assert out["lost_frames"] == 0 and out["late_feedback"] == 0
    assert sum(d.early_sync for d in s.drives) > 0  # repeated SYNCs were rejected
    assert max_step(dem) <= CLEAN_STEP * 1.01
    assert set(out["final_states"].values()) == {OE}


def test_reorder_keeps_motion_smooth():
    out, dem, s = run("reorder:p=0.05", cycles=400)
    assert out["faults_injected"]["reorder"] > 0
    assert set(out["final_states"].values()) == {OE}
    # A SYNC held behind the next cycle's first RPDO reaches the drives one cycle late;
    # with this seed two SYNCs in a row are held, so the drives catch up by two cycles'
    # motion in one: at most 2 clean steps, never a stale position.
    assert max_step(dem) <= 2 * CLEAN_STEP
    assert sum(d.early_sync for d in s.drives) == 0  # counters: a late SYNC is no repeat


def test_silent_node_stops_all_axes_and_recovers_when_back():
    out, dem, _ = run("silent:node=4,t=0.2,dur=0.3", cycles=700)
    lost = kinds(out, "feedback_lost")
    assert lost and lost[0]["node"] == 4 and lost[0]["t"] == pytest.approx(0.202)
    stop = kinds(out, "quick_stop")[0]
    assert stop["t"] == pytest.approx(0.202) and "node 4" in stop["detail"]
    hb = kinds(out, "heartbeat_lost")
    assert hb and hb[0]["node"] == 4  # CiA 301 heartbeat consumer: 250 ms timeout
    assert 0.2 + 0.25 - 0.1 <= hb[0]["t"] <= 0.2 + 0.25 + 0.001
    assert kinds(out, "recovered")[0]["t"] > 0.5
    assert set(out["final_states"].values()) == {OE}
    assert max_step(dem) <= CLEAN_STEP * 1.01


def test_drive_fault_emcy_quick_stop_and_fault_reset():
    out, dem, s = run("drive_fault:node=2,t=0.3,dur=0.05", cycles=600)
    emcy = [e for e in kinds(out, "emcy") if e["detail"].startswith(f"0x{EMCY_DRIVE_FAULT:04X}")]
    assert emcy and emcy[0]["node"] == 2 and emcy[0]["t"] == pytest.approx(0.3)
    states = [e["detail"] for e in kinds(out, "state") if e["node"] == 2]
    assert "OPERATION ENABLED -> FAULT REACTION ACTIVE" in states
    assert "FAULT REACTION ACTIVE -> FAULT" in states
    assert "FAULT -> SWITCH ON DISABLED" in states
    others = [e for e in kinds(out, "state") if e["node"] == 1]
    assert others[1]["detail"] == "OPERATION ENABLED -> QUICK STOP ACTIVE"
    reset = kinds(out, "fault_reset")
    assert reset and reset[0]["node"] == 2
    # the reset only takes once the cause is gone (50 ms)
    sod = [e for e in kinds(out, "state") if e["detail"] == "FAULT -> SWITCH ON DISABLED"]
    assert sod[0]["t"] >= 0.35 - 1e-9
    assert [e["detail"] for e in kinds(out, "emcy") if e["node"] == 2][-1] == "error reset"
    assert set(out["final_states"].values()) == {OE}
    assert s.drives[1].error_code == 0
    assert max_step(dem) <= CLEAN_STEP * 1.01
    # the quick stop ramps at 0x6085 = 20 rad/s^2: after the fault no axis accelerates more
    acc = np.abs(np.diff(dem[300:], n=2, axis=0)) / 1e-6
    assert acc.max() <= 20.0 * 1.01 + 2.0 / COUNTS_PER_RAD / 1e-6


def test_sync_loss_faults_every_drive_with_emcy_0x8700():
    out, dem, _ = run("sync_loss:t=0.3,dur=0.05", cycles=600)
    faults = kinds(out, "drive_fault")
    assert [e["node"] for e in faults] == [1, 2, 3, 4, 5, 6]
    assert all(e["detail"].startswith(f"0x{EMCY_SYNC_LOSS:04X}") for e in faults)
    assert faults[0]["t"] == pytest.approx(0.302)  # the third missing SYNC
    assert out["faults_injected"]["sync_loss"] == 50
    assert set(out["final_states"].values()) == {OE}  # reset and re-enabled afterwards
    assert max_step(dem) <= CLEAN_STEP * 1.01


def test_master_silent_is_sync_loss_for_the_drives():
    out, _, _ = run("silent:node=127,t=0.2,dur=0.05", cycles=400)
    faults = kinds(out, "drive_fault")
    assert len(faults) == 6 and all(f"0x{EMCY_SYNC_LOSS:04X}" in e["detail"] for e in faults)


def test_long_rpdo_loss_is_an_rpdo_timeout_fault():
    out, _, _ = run("drop:node=5,t=0.2,dur=0.01", cycles=300)
    codes = [e["detail"][:6] for e in kinds(out, "drive_fault") if e["node"] == 5]
    assert codes[0] == f"0x{EMCY_RPDO_TIMEOUT:04X}"


def test_following_error_fault_when_axis_does_not_follow():
    s = CanServoSystem(2)
    try:
        s.set_actual([0.0, 0.0], [0.0, 0.0])  # the plant is stuck at 0
        s.bring_up()
        for n in range(1, 300):
            s.cycle(n, [2.5 * n * 1e-3, 0.0])  # 2.5 rad/s ramp on axis 1
            if [e for e in s.events.as_list() if e["kind"] == "drive_fault"]:
                break  # look at the drive before the master resets the fault
        faults = [e for e in s.events.as_list() if e["kind"] == "drive_fault"]
        assert faults and faults[0]["node"] == 1
        assert faults[0]["detail"].startswith(f"0x{EMCY_FOLLOWING_ERROR:04X}")
        # window 0.5 rad is passed at 0.2 s, then the 10 ms timeout
        assert faults[0]["t"] == pytest.approx(0.201 + 0.010, abs=1.5e-3)
        assert s.drives[0].node.sdo[0x603F].raw == EMCY_FOLLOWING_ERROR
        assert s.drives[0].statusword & (1 << 13)
    finally:
        s.close()


def test_bad_parameters_name_the_value():
    with pytest.raises(CanConfigError, match="axes"):
        CanServoSystem(0)
    with pytest.raises(CanConfigError, match="0x60C2"):
        CanServoSystem(2, period_s=1 / 333)
    s = CanServoSystem(2, faults="drive_fault:node=5,t=0.1")
    try:
        with pytest.raises(CanConfigError, match="node=5"):
            s.bring_up()
    finally:
        s.close()


def test_repeated_short_sync_gaps_stay_bounded():
    """Two SYNCs missing, again and again (below the 3-SYNC fault limit): the drives
    dead-reckon on the commanded slope, so the velocity demand never runs away."""
    spec = ";".join(f"sync_loss:t={0.05 + 0.02 * k:.3f},dur=0.0015" for k in range(20))
    s = CanServoSystem(6, faults=spec)
    try:
        s.bring_up()
        vmax, dem = 0.0, []
        for n in range(1, 500):
            s.cycle(n, sine(n * 1e-3))
            dem.append(s.demands_rad())
            vmax = max(vmax, max(abs(v) for v in s.demand_velocities_rad_s()))
        out = s.summary()
    finally:
        s.close()
    assert out["faults_injected"]["sync_loss"] == 40
    assert not kinds(out, "drive_fault")
    top_speed = 0.3 * 2 * math.pi * 0.5
    assert vmax <= top_speed * 1.01 + 1e3 / COUNTS_PER_RAD
    assert max_step(np.array(dem)) <= 2 * CLEAN_STEP


def test_a_delayed_rpdo_carries_the_target_it_was_sent_with():
    # canopen transmits from its own PDO buffer: a frame held back by a delay must keep its
    # bytes, not go out with the next cycle's target (on a ramp every cycle's target differs)
    import struct

    s = CanServoSystem(6, faults="delay:node=3,n=3,t=0.05,ms=1.5", seed=1)
    s.bring_up()
    start = len(s.frame_log())
    try:
        for n in range(1, 120):
            s.cycle(n, [0.5 * n * 1e-3] * 6)
        log = s.frame_log()[start:]
    finally:
        s.close()
    targets = [struct.unpack_from("<i", bytes(r[4]), 2)[0] for r in log if r[1] == 0x203]
    assert len(targets) == 119
    assert len(set(targets)) == len(targets)  # no cycle's target lost, none sent twice
    assert int(np.sum(np.diff(targets) < 0)) >= 1  # a late frame arrives after a newer one
