"""The drive's CiA 402 state machine (hil_mock.cia402) driven by controlword writes (SDO
over the virtual bus), its statusword decoded by canopen's own State402 table; the state
machine as a table against the standard (transition 16, controlword bit 7), unsupported
modes, the stopping ramps and the fault reset."""

import pytest
from canopen.profiles.p402 import State402
from canopen.sdo import SdoAbortedError

from hil_mock.bringup import decode_state
from hil_mock.cia402 import (
    EMCY_DRIVE_FAULT,
    STATES,
    TRANSITIONS,
    controlword_command,
    statusword_for,
)
from hil_mock.od import COUNTS_PER_RAD
from hil_mock.system import CanServoSystem

QSA, OE = "QUICK STOP ACTIVE", "OPERATION ENABLED"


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


def test_the_state_machine_table_is_cia_402s():
    # CiA 402 numbers the command-driven transitions 2-12 and 16 (0, 1, 13, 14 are
    # automatic, 15 is the fault reset edge)
    assert sorted({n for _, n in TRANSITIONS.values()}) == [2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 16]
    # canopen's State402 controlword codes decode to the commands they name
    assert controlword_command(State402.CW_SHUTDOWN) == "shutdown"
    assert controlword_command(State402.CW_SWITCH_ON) == "switch on"
    assert controlword_command(State402.CW_OPERATION_ENABLED) == "enable operation"
    assert controlword_command(State402.CW_QUICK_STOP) == "quick stop"
    assert controlword_command(State402.CW_DISABLE_VOLTAGE) == "disable voltage"
    assert controlword_command(State402.CW_SWITCH_ON_DISABLED) == "fault reset"
    # canopen's own transition table agrees with ours wherever both name a command
    names = {0x06: "shutdown", 0x07: "switch on", 0x0F: "enable operation", 0x02: "quick stop"}
    for (src, dst), code in State402.TRANSITIONTABLE.items():
        if code in names and (src, names[code]) in TRANSITIONS:
            assert TRANSITIONS[(src, names[code])][0] == dst, (src, dst)


@pytest.mark.parametrize("option, after", [(2, QSA), (6, OE)])
def test_transition_16_needs_quick_stop_option_5_to_8(one_drive, option, after):
    s, sdo, drive = one_drive
    sdo[0x605A].raw = option
    for value in (0x06, 0x0F):
        cw(sdo, value)
    assert cw(sdo, 0x02) == QSA  # 11
    # enable operation in QUICK STOP ACTIVE: transition 16 for options 5..8 only
    assert cw(sdo, 0x0F) == after


@pytest.mark.parametrize(
    "path, command",
    [((0x00,), 0x86), ((0x06,), 0x87), ((0x06, 0x07), 0x8F), ((0x06, 0x0F), 0x80)],
)
def test_a_controlword_with_bit_7_is_a_fault_reset_and_moves_no_other_state(
    one_drive, path, command
):
    s, sdo, drive = one_drive
    for value in path:
        state = cw(sdo, value)
    # bit 7 is 0 in every command but fault reset, which acts in FAULT only
    assert cw(sdo, command) == state


def test_an_unsupported_mode_of_operation_is_aborted(one_drive):
    s, sdo, drive = one_drive
    with pytest.raises(SdoAbortedError) as info:
        sdo[0x6060].raw = 1  # profile position: not in 0x6502 (CSP only)
    assert info.value.code == 0x06090030
    assert sdo[0x6061].raw == 0
    sdo[0x6060].raw = 8
    assert sdo[0x6061].raw == 8
