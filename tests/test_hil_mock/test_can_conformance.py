"""CiA 301 / CiA 402 conformance points of the drive, each against the standard's rule:
the state machine as a table (transition 16, controlword bit 7), unsupported modes, NMT
STOPPED and reset communication, SDO only outside STOPPED, COB-ID SYNC 0x1005, and
SYNCs without a counter."""

import pytest
from canopen.profiles.p402 import State402
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from hil_mock.bringup import decode_state
from hil_mock.cia402 import TRANSITIONS, controlword_command
from hil_mock.system import CanServoSystem

QSA, OE, SOD = "QUICK STOP ACTIVE", "OPERATION ENABLED", "SWITCH ON DISABLED"


@pytest.fixture
def one_drive():
    s = CanServoSystem(1)
    yield s, s.master.nodes[1].sdo, s.drives[0]
    s.close()


def cw(sdo, value):
    sdo[0x6040].raw = value
    return decode_state(sdo[0x6041].raw)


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


def test_nmt_stopped_while_enabled_aborts_the_connection_and_serves_no_sdo(one_drive):
    s, sdo, drive = one_drive
    s.bring_up()
    start = len(s.log)
    s.master.nodes[1].nmt.send_command(0x02)  # STOPPED
    assert drive.node.nmt.state == "STOPPED"
    # 0x6007 = 1 (default): the loss of the connection is a fault; no EMCY in STOPPED
    assert drive.state in ("FAULT REACTION ACTIVE", "FAULT") and drive.error_code == 0x8100
    assert not [r for r in s.frame_log()[start:] if r.id == 0x81]
    sdo.RESPONSE_TIMEOUT = 0.05
    with pytest.raises(SdoCommunicationError):
        sdo[0x6041].raw  # noqa: B018 - CiA 301: no SDO in STOPPED
    s.master.nodes[1].nmt.send_command(0x80)  # PRE-OPERATIONAL: SDO again
    assert decode_state(sdo[0x6041].raw) in ("FAULT REACTION ACTIVE", "FAULT")


@pytest.mark.parametrize("option, after", [(0, OE), (1, "FAULT REACTION ACTIVE")])
def test_reset_communication_resets_the_communication_area_only(one_drive, option, after):
    s, sdo, drive = one_drive
    s.bring_up()
    sdo[0x6065].raw = 1234  # an application object
    sdo[0x6007].raw = option
    assert sdo[0x1017].raw == 100  # the master's heartbeat setting
    start = len(s.log)
    s.master.nodes[1].nmt.send_command(0x82)
    boot = [r for r in s.frame_log()[start:] if r.id == 0x701]
    assert boot and boot[0].data == b"\x00"
    assert drive.node.nmt.state == "PRE-OPERATIONAL"
    assert sdo[0x1017].raw == 0 and sdo[0x6065].raw == 1234 and sdo[0x6007].raw == option
    # the CiA 402 state stays, unless leaving OPERATIONAL aborts the connection (0x6007)
    assert drive.state == after


def test_cob_id_sync_0x1005_moves_the_sync_consumer(one_drive):
    s, sdo, drive = one_drive
    s.bring_up()
    sdo[0x1005].raw = 0x95
    start = len(s.log)
    s.master_net.send_message(0x80, bytes([1]))
    assert not [r for r in s.frame_log()[start:] if r.id == 0x181]  # no longer SYNC
    s.master_net.send_message(0x95, bytes([1]))
    assert len([r for r in s.frame_log()[start:] if r.id == 0x181]) == 1
    with pytest.raises(SdoAbortedError) as info:
        sdo[0x1005].raw = 0x40000080  # "generate SYNC": a drive is no SYNC producer
    assert info.value.code == 0x06090030


def test_every_sync_without_a_counter_is_a_sync(one_drive):
    s, sdo, drive = one_drive
    s.bring_up()
    start = len(s.log)
    # two SYNCs without a counter at the same instant (canopen's sync.start() sends these)
    s.master_net.send_message(0x80, b"")
    s.master_net.send_message(0x80, b"")
    assert len([r for r in s.frame_log()[start:] if r.id == 0x181]) == 2
    assert drive.early_sync == 0


def test_the_eds_passes_the_eds_utils_validator_and_round_trips(tmp_path):
    import canopen
    from canopen.objectdictionary import ODVariable
    from canopen.objectdictionary.eds import export_eds as canopen_export
    from eds_utils.core.file_io.read_eds import read_eds

    from hil_mock.od import export_eds

    path = export_eds(tmp_path)
    _, errors = read_eds(str(path))
    assert errors == []  # CiA 306 as eds-utils checks it: mandatory keys, formats, objects
    text = path.read_text()
    # every CiA 301 bit rate is offered; the EMCY COB-ID is there; no "0x-3"
    for rate in (10, 20, 50, 125, 250, 500, 800, 1000):
        assert f"BaudRate_{rate}=1" in text
    assert "0x-" not in text
    od = canopen.import_od(str(path), node_id=3)
    assert od[0x1014].default == 0x83 and od[0x60C2][2].default == -3

    def defaults(o):
        out = {}
        for index in o:
            obj = o[index]
            for var in [obj] if isinstance(obj, ODVariable) else obj.values():
                out[(var.index, var.subindex)] = var.default
        return out

    # canopen import -> export -> import keeps every object and default
    again = tmp_path / "again.eds"
    with open(again, "w") as fh:
        canopen_export(od, fh)
    assert defaults(canopen.import_od(str(again), node_id=3)) == defaults(od)
    # a LocalNode from the EDS serves 0x60C2:2 (canopen dropped "0x-3" before)
    node = canopen.LocalNode(3, od)
    assert node.sdo[0x60C2][2].raw == -3


def test_the_dbc_decodes_every_frame_of_a_bring_up_and_a_run(tmp_path):
    import cantools

    from hil_mock.dbc import export_dbc

    db = cantools.database.load_file(str(export_dbc(tmp_path / "zts.dbc", axes=2)))
    s = CanServoSystem(2)
    try:
        s.bring_up()
        for n in range(1, 11):
            s.cycle(n, [1e-3 * n, -1e-3 * n])
        frames = s.frame_log()
    finally:
        s.close()
    ids = {f.id for f in frames}
    assert {0x000, 0x80, 0x601, 0x581, 0x701, 0x77F} <= ids  # NMT, SYNC, SDO, heartbeats
    for f in frames:
        db.decode_message(f.id, f.data, allow_truncated=True)  # every frame has a message
    nmt = next(f for f in frames if f.id == 0x000)
    assert db.decode_message(0, nmt.data)["Command"] == "StartRemoteNode"
    first_sdo = next(f for f in frames if f.id == 0x601)
    assert db.decode_message(0x601, first_sdo.data)["Index"] == 0x1000  # device type read
    # a SYNC without a counter (canopen's producer) decodes too
    assert db.decode_message(0x80, b"", allow_truncated=True) == {}


def _configure(s, nid, sdo_writes):
    """PDO communication parameters by SDO in PRE-OPERATIONAL, then NMT start."""
    sdo = s.master.nodes[nid].sdo
    for (index, sub), value in sdo_writes.items():
        sdo[index][sub].raw = value
    s.master.nodes[nid].nmt.send_command(0x01)
    return s.drives[nid - 1]


def _frames(s, start, cob):
    return [r for r in s.frame_log()[start:] if r.id == cob]


def test_tpdo_type_4_is_sent_on_every_fourth_sync(one_drive):
    s, sdo, drive = one_drive
    _configure(s, 1, {(0x1800, 2): 4, (0x1801, 2): 1})
    start = len(s.log)
    for _ in range(8):
        s.master_net.send_message(0x80, b"")
    assert len(_frames(s, start, 0x181)) == 2  # SYNC 4 and 8
    assert len(_frames(s, start, 0x281)) == 8  # type 1: every SYNC


def test_tpdo_type_0_is_sent_at_the_sync_after_a_change(one_drive):
    s, sdo, drive = one_drive
    _configure(s, 1, {(0x1800, 2): 0})
    start = len(s.log)
    for _ in range(3):
        s.master_net.send_message(0x80, b"")
    assert len(_frames(s, start, 0x181)) == 1  # the first, then nothing changed
    sdo[0x6040].raw = 0x06  # statusword changes (READY TO SWITCH ON)
    s.master_net.send_message(0x80, b"")
    sent = _frames(s, start, 0x181)
    assert len(sent) == 2 and decode_state(int.from_bytes(sent[-1].data[:2], "little")) == (
        "READY TO SWITCH ON"
    )


def test_tpdo_type_255_event_timer_and_inhibit_time(one_drive):
    s, sdo, drive = one_drive
    # TPDO1: event timer 5 ms; TPDO2: event timer 1 ms held back by an inhibit time of 3 ms
    _configure(s, 1, {(0x1800, 2): 255, (0x1800, 5): 5, (0x1801, 2): 255, (0x1801, 5): 1,
                      (0x1801, 3): 30})  # fmt: skip
    start = len(s.log)
    for k in range(21):  # the drive's own ticks, 1 ms apart, no SYNC at all
        s.t = k * 1e-3
        drive.tick(s.t)
    times1 = [round(r.t * 1e3) for r in _frames(s, start, 0x181)]
    times2 = [round(r.t * 1e3) for r in _frames(s, start, 0x281)]
    assert times1 == [0, 5, 10, 15, 20]
    assert times2 == [0, 3, 6, 9, 12, 15, 18]
    start = len(s.log)
    s.master_net.send_message(0x80, b"")
    assert not _frames(s, start, 0x181)  # asynchronous: not on SYNC


def test_an_asynchronous_rpdo_acts_on_receipt(one_drive):
    s, sdo, drive = one_drive
    _configure(s, 1, {(0x1400, 2): 255})
    rpdo = s.master.nodes[1].rpdo
    rpdo.read()
    rpdo[1]["Controlword"].raw = 0x06
    rpdo[1].transmit()  # no SYNC follows
    assert drive.state == "READY TO SWITCH ON"


def _abort_code(action):
    with pytest.raises(SdoAbortedError) as info:
        action()
    return info.value.code


def test_pdo_mapping_follows_the_cia_301_procedure_and_abort_codes(one_drive):
    s, sdo, drive = one_drive
    com, mp = sdo[0x1800], sdo[0x1A00]
    entry = (0x6064 << 16) | 32

    def write(var, value):
        return lambda: setattr(var, "raw", value)

    # a valid PDO keeps its COB-ID and its mapping
    assert _abort_code(write(com[1], 0x190)) == 0x06090030
    assert _abort_code(write(mp[1], entry)) == 0x08000022
    com[1].raw = 0x80000181  # 1. not valid
    assert _abort_code(write(mp[1], entry)) == 0x08000022  # 2. sub 0 must be 0 first
    mp[0].raw = 0
    assert _abort_code(write(mp[1], (0x6041 << 16) | 32)) == 0x06040041  # wrong length
    assert _abort_code(write(mp[1], (0x5FFF << 16) | 16)) == 0x06040041  # no such object
    assert _abort_code(write(mp[1], (0x6065 << 16) | 32)) == 0x06040041  # not mappable
    for k in range(1, 4):
        mp[k].raw = (0x6064 << 16) | 32  # 3. entries
    assert _abort_code(write(mp[0], 9)) == 0x06090030  # at most 8 entries
    mp[3].raw = (0x60F4 << 16) | 32
    assert _abort_code(write(mp[0], 3)) == 0x06040042  # 96 bits > 64
    mp[0].raw = 2  # 4. the number of entries
    com[1].raw = 0x191  # 5. valid again, with a new COB-ID
    s.master.nodes[1].nmt.send_command(0x01)
    start = len(s.log)
    s.master_net.send_message(0x80, b"")
    assert [len(r.data) for r in _frames(s, start, 0x191)] == [8]


def test_a_remap_in_operational_takes_effect_when_the_pdo_is_valid_again(one_drive):
    s, sdo, drive = one_drive
    s.bring_up()
    com, mp = sdo[0x1801], sdo[0x1A01]
    com[1].raw = 0x80000281
    mp[0].raw = 0
    mp[1].raw = (0x6064 << 16) | 32  # TPDO2: position actual value only
    mp[0].raw = 1
    com[1].raw = 0x2A1  # a COB-ID the master does not decode with the old mapping
    start = len(s.log)
    s.master_net.send_message(0x80, bytes([s.master._sync_count % 240 + 1]))
    assert not _frames(s, start, 0x281)
    sent = _frames(s, start, 0x2A1)
    assert len(sent) == 1 and len(sent[0].data) == 4  # the new mapping, without NMT start
