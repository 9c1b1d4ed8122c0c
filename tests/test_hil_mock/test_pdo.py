"""The drive's PDOs (hil_mock.pdo) against CiA 301: TPDO transmission types 0, 1-240 and
254/255 with event timer and inhibit time, an asynchronous RPDO, the mapping procedure
with its abort codes, and a remap in OPERATIONAL."""

import pytest
from canopen.sdo import SdoAbortedError

from hil_mock.bringup import decode_state
from hil_mock.system import CanServoSystem


@pytest.fixture
def one_drive():
    s = CanServoSystem(1)
    yield s, s.master.nodes[1].sdo, s.drives[0]
    s.close()


def _configure(s, nid, sdo_writes):
    """PDO communication parameters by SDO in PRE-OPERATIONAL (a dict, or (index, sub),
    value pairs in order), then NMT start."""
    sdo = s.master.nodes[nid].sdo
    writes = sdo_writes.items() if isinstance(sdo_writes, dict) else sdo_writes
    for (index, sub), value in writes:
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
    # (the inhibit time is written while TPDO2 is not valid: CiA 301 refuses it otherwise)
    writes = [((0x1800, 2), 255), ((0x1800, 5), 5), ((0x1801, 2), 255), ((0x1801, 5), 1),
              ((0x1801, 1), 0x80000281), ((0x1801, 3), 30), ((0x1801, 1), 0x281)]  # fmt: skip
    _configure(s, 1, writes)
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

    # a valid PDO keeps its COB-ID, its inhibit time and its mapping
    assert _abort_code(write(com[1], 0x190)) == 0x06090030
    assert _abort_code(write(com[3], 10)) == 0x06090030  # 0x1800:3 while TPDO1 is valid
    assert _abort_code(write(mp[1], entry)) == 0x08000022
    com[1].raw = 0x80000181  # 1. not valid
    com[3].raw = 10  # the inhibit time may change now (1 ms)
    assert sdo[0x1800][3].raw == 10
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
