"""The drive's CiA 402 state machine driven by controlword writes (SDO over the virtual
bus), its statusword decoded by canopen's own State402 table, and the object dictionary
with its EDS export."""

import canopen
import pytest
from canopen.profiles.p402 import State402

from hil_mock.bringup import decode_state, interpolation_period
from hil_mock.cia402 import EMCY_DRIVE_FAULT, STATES, statusword_for
from hil_mock.drive import Cia402Drive
from hil_mock.errors import BringUpError, CanConfigError
from hil_mock.od import COUNTS_PER_RAD, DEVICE_TYPE, build_od, export_eds
from hil_mock.system import CanServoSystem

REQUIRED = [
    0x1000, 0x1001, 0x1016, 0x1017, 0x1018, 0x603F, 0x6040, 0x6041, 0x6060, 0x6061,
    0x6064, 0x606C, 0x6065, 0x6066, 0x607A, 0x60C2, 0x6502,
    0x1400, 0x1600, 0x1800, 0x1801, 0x1A00, 0x1A01,
]  # fmt: skip


def test_statusword_coding_agrees_with_canopen_state402():
    for state in STATES:
        mask, value = State402.SW_MASK[state]
        assert statusword_for(state) & mask == value
        assert decode_state(statusword_for(state)) == state


@pytest.fixture
def one_drive():
    s = CanServoSystem(1)
    yield s, s.master.nodes[1].sdo, s.drives[0]
    s.close()


def cw(sdo, value):
    sdo[0x6040].raw = value
    return decode_state(sdo[0x6041].raw)


def test_transitions(one_drive):
    s, sdo, drive = one_drive
    assert decode_state(sdo[0x6041].raw) == "SWITCH ON DISABLED"
    assert cw(sdo, 0x06) == "READY TO SWITCH ON"  # 2
    assert cw(sdo, 0x07) == "SWITCHED ON"  # 3
    assert cw(sdo, 0x0F) == "OPERATION ENABLED"  # 4
    assert cw(sdo, 0x07) == "SWITCHED ON"  # 5
    assert cw(sdo, 0x06) == "READY TO SWITCH ON"  # 6
    assert cw(sdo, 0x00) == "SWITCH ON DISABLED"  # 7
    assert cw(sdo, 0x06) == "READY TO SWITCH ON"
    assert cw(sdo, 0x0F) == "OPERATION ENABLED"  # 3 + 4 in one command
    assert cw(sdo, 0x06) == "READY TO SWITCH ON"  # 8
    assert cw(sdo, 0x0F) == "OPERATION ENABLED"
    assert cw(sdo, 0x00) == "SWITCH ON DISABLED"  # 9
    assert cw(sdo, 0x06) == "READY TO SWITCH ON"
    assert cw(sdo, 0x07) == "SWITCHED ON"
    assert cw(sdo, 0x02) == "SWITCH ON DISABLED"  # 10 (quick stop from switched on)
    for value in (0x06, 0x0F):
        cw(sdo, value)
    assert cw(sdo, 0x02) == "QUICK STOP ACTIVE"  # 11
    assert cw(sdo, 0x00) == "SWITCH ON DISABLED"  # 12
    assert cw(sdo, 0x0F) == "SWITCH ON DISABLED"  # enable is not allowed from here


def test_quick_stop_ramps_to_switch_on_disabled(one_drive):
    s, sdo, drive = one_drive
    s.bring_up()
    for n in range(1, 101):  # 1 rad/s ramp
        s.cycle(n, [1.0 * n * 1e-3])
    # velocity from count differences over 1 ms: resolved to 1 count / ms
    assert drive.vel_demand / COUNTS_PER_RAD == pytest.approx(1.0, abs=1e3 / COUNTS_PER_RAD)
    drive._controlword(0x02)
    assert drive.state == "QUICK STOP ACTIVE"
    t0 = 0.1
    stop_t = None
    for k in range(1, 100):
        drive.tick(t0 + k * 1e-3)
        if k == 20:  # mid-ramp: the acceleration demand is the quick stop deceleration
            assert drive.acc_demand / COUNTS_PER_RAD == pytest.approx(-20.0, rel=1e-5)
        if drive.state == "SWITCH ON DISABLED" and stop_t is None:
            stop_t = k * 1e-3
    # 1 rad/s at 20 rad/s^2 (0x6085): 50 ms and v^2 / (2 a) = 0.025 rad of travel
    assert stop_t == pytest.approx(0.050, abs=1.01e-3)
    travel = drive.pos_demand / COUNTS_PER_RAD - 0.1
    assert travel == pytest.approx(1.0**2 / (2 * 20.0), abs=2e-4)


def test_fault_needs_a_rising_edge_of_bit_7_and_a_gone_cause(one_drive):
    s, sdo, drive = one_drive
    s.bring_up()
    drive.raise_fault(EMCY_DRIVE_FAULT, 0.0, "test", cause_s=0.02)
    s.link.pump()
    drive.tick(0.001)
    assert decode_state(sdo[0x6041].raw) == "FAULT"
    assert sdo[0x603F].raw == EMCY_DRIVE_FAULT and sdo[0x1001].raw & 0x01
    assert s.master.nodes[1].emcy.active[0].code == EMCY_DRIVE_FAULT
    s.t = 0.01  # the virtual clock the frames are delivered at
    assert cw(sdo, 0x80) == "FAULT"  # cause still there (20 ms)
    s.t = 0.03
    assert cw(sdo, 0x80) == "FAULT"  # bit 7 stays set: no new edge
    assert cw(sdo, 0x00) == "FAULT"
    assert cw(sdo, 0x80) == "SWITCH ON DISABLED"  # 15
    assert sdo[0x603F].raw == 0
    assert s.master.nodes[1].emcy.active == []  # EMCY error reset received


def test_od_holds_the_issue_objects_and_eds_round_trips(tmp_path):
    od = build_od(5)
    assert all(index in od for index in REQUIRED)
    assert od[0x1800][1].default == 0x185 and od[0x1000].default == DEVICE_TYPE
    path = export_eds(tmp_path)
    again = export_eds(tmp_path / "copy")
    assert path.read_bytes() == again.read_bytes()  # reproducible
    imported = canopen.import_od(str(path), node_id=5)
    for index in REQUIRED:
        assert index in imported
    assert imported[0x1800][1].default == 0x185  # $NODEID+0x180
    assert imported[0x1400][1].default == 0x205
    assert imported[0x1A01][1].default == (0x606C << 16) | 32
    assert imported[0x6502].default == 1 << 7
    assert imported[0x1401][1].default == 0x80000305  # RPDO2 (velocity offset): not valid
    assert imported[0x1601][1].default == (0x60B1 << 16) | 32


def test_a_drive_from_the_exported_eds_serves_the_master(tmp_path):
    """The EDS is complete enough to stand in for the built OD on the master's side."""
    path = export_eds(tmp_path)
    s = CanServoSystem(2)
    try:
        for nid in (1, 2):
            s.master.nodes[nid].object_dictionary = canopen.import_od(str(path), node_id=nid)
        s.bring_up()
        assert set(s.master.state.values()) == {"OPERATION ENABLED"}
    finally:
        s.close()


def test_bad_ids_and_periods():
    with pytest.raises(CanConfigError, match="128"):
        build_od(128)
    with pytest.raises(CanConfigError, match="0"):
        Cia402Drive(0)
    assert interpolation_period(1e-3) == (1, -3)
    assert interpolation_period(250e-6) == (25, -5)
    assert interpolation_period(4e-3) == (4, -3)
    with pytest.raises(CanConfigError, match="0x60C2"):
        interpolation_period(1 / 3000)


def test_csp_interpolates_to_the_servo_rate(one_drive):
    s, sdo, drive = one_drive
    s.bring_up()
    targets = [0, 400, 1000, 1000]
    for n, target in enumerate(targets, start=1):
        s.cycle(n, [target / COUNTS_PER_RAD])
        prev = targets[n - 2] if n > 1 else 0
        k = drive.servo_substeps
        expected = [prev + (j / k) * (target - prev) for j in range(1, k + 1)]
        assert drive.servo_trace == pytest.approx(expected, abs=1e-9)
        assert drive.pos_demand == target  # the servo ticks end on the latched target


def test_heartbeat_consumer_timeout_faults_the_drives():
    # only the master's heartbeat 0x77F carries node id 127: drop it, keep SYNC and PDOs
    s = CanServoSystem(2, faults="drop:node=127,t=0.1")
    try:
        s.bring_up()
        for n in range(1, 500):
            s.cycle(n, [0.0, 0.0])
        lost = [e for e in s.events.as_list() if e["kind"] == "heartbeat_lost"]
        assert [e["node"] for e in lost] == [1, 2]
        # the master's heartbeats go out at the end of cycle 1 (0.001 s) and then every
        # 100 ms; from 0.1 s they are dropped: timeout when t - 0.001 > 0.25, at 0.252 s
        assert lost[0]["t"] == pytest.approx(0.252, abs=1e-9)
        emcy = [
            e for e in s.events.as_list()
            if e["kind"] == "emcy" and e["detail"].startswith("0x8130")
        ]
        assert [e["node"] for e in emcy] == [1, 2]  # 0x6007 = 1: abort connection -> fault
    finally:
        s.close()


def test_nmt_reset_boots_the_drive_again(one_drive):
    s, sdo, drive = one_drive
    s.bring_up()
    start = len(s.log)
    s.master.nodes[1].nmt.send_command(0x81)  # reset node
    boot = [r for r in s.frame_log()[start:] if r.id == 0x701]
    assert boot and boot[0].data == b"\x00"  # boot-up message
    assert drive.node.nmt.state == "PRE-OPERATIONAL" and drive.state == "SWITCH ON DISABLED"
    assert sdo[0x1017].raw == 0  # communication parameters back to their defaults


def test_bring_up_refuses_a_node_that_is_no_servo_drive():
    s = CanServoSystem(2)
    try:
        s.drives[1].node.object_dictionary[0x1000].default = 0x00010191  # a CiA 401 device
        with pytest.raises(BringUpError, match="node 2: device type 0x00010191"):
            s.bring_up()
    finally:
        s.close()
