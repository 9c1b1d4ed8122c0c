"""The drive's CANopen side (hil_mock.cia301) against CiA 301: NMT reset node and reset
communication, STOPPED (no SDO, the connection aborted by 0x6007), the heartbeat
consumer's timeout, COB-ID SYNC 0x1005, and SYNCs without a counter."""

import pytest
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from hil_mock.bringup import decode_state
from hil_mock.system import CanServoSystem

OE = "OPERATION ENABLED"


@pytest.fixture
def one_drive():
    s = CanServoSystem(1)
    yield s, s.master.nodes[1].sdo, s.drives[0]
    s.close()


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
            e
            for e in s.events.as_list()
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


@pytest.mark.slow
def test_a_drive_attached_to_a_users_own_network_keeps_its_own_clock():
    """``Cia402Drive.attach(network)`` on a canopen Network of the user's (no t): the
    drive's clock is the wall clock, so its heartbeat comes at 0x1017, it follows CSP
    targets on SYNC, and its SYNC supervision faults it (0x8700) when the SYNCs stop.
    (Before, such a drive's clock never moved: no heartbeat, no supervision.)"""
    import struct
    import time
    import uuid

    import canopen

    from hil_mock.drive import REALTIME_SUPERVISION, Cia402Drive

    channel = f"zts-test-{uuid.uuid4().hex}"
    mine = canopen.Network().connect(interface="virtual", channel=channel)
    drive = Cia402Drive(1, **REALTIME_SUPERVISION)  # a rack's: a loaded host's stalls
    drive.attach(mine)
    master = canopen.Network().connect(interface="virtual", channel=channel)
    heartbeats: list[float] = []
    master.subscribe(0x701, lambda cob, data, ts: heartbeats.append(time.perf_counter()))
    try:
        node = master.add_node(1, drive.node.object_dictionary)
        node.sdo[0x1017].raw = 20  # heartbeat every 20 ms
        node.sdo[0x6060].raw = 8
        node.sdo[0x1006].raw = 5000  # SYNC every 5 ms, supervised
        node.sdo[0x60C2][1].raw = 5
        master.nmt.send_command(0x01)
        t0 = time.perf_counter()

        def cycle(cw: int, target: int) -> None:
            master.send_message(0x201, struct.pack("<Hi", cw, target))
            master.send_message(0x080, b"")
            time.sleep(0.005)

        for cw in (0x06, 0x07, 0x0F):
            cycle(cw, 0)
        for k in range(1, 41):
            cycle(0x0F, 10 * k)
        elapsed = time.perf_counter() - t0
        assert drive.state == "OPERATION ENABLED", hex(drive.error_code)
        # the drive's clock ran with the wall clock (its last frame's stamp, at most a
        # loaded host's lag behind), and its heartbeat came at 20 ms
        assert 0.5 * elapsed <= drive.clock <= elapsed + 0.5
        gaps = [b - a for a, b in zip(heartbeats, heartbeats[1:], strict=False)]
        assert len(gaps) >= 3 and sorted(gaps)[len(gaps) // 2] == pytest.approx(0.02, abs=0.01)
        until = time.perf_counter() + 2.0
        while time.perf_counter() < until and drive.pos_demand != 400:
            time.sleep(0.005)
        assert drive.pos_demand == 400  # the ramp's last target
        # the SYNCs stop: the drive's own ticks notice it (no frame comes to stamp a time)
        until = time.perf_counter() + 2.0
        while time.perf_counter() < until and drive.state == "OPERATION ENABLED":
            time.sleep(0.01)
        assert drive.error_code == 0x8700 and drive.state in ("FAULT", "FAULT REACTION ACTIVE")
    finally:
        drive.detach()
        master.disconnect()
        mine.disconnect()
