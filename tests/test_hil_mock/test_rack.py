"""Standalone drives (``hil_mock.rack.DriveRack``, ``zts can drives``): canopen's own CiA 402
master (``BaseNode402``) brings them up and streams CSP; our master drives them from
another process over python-can's udp_multicast; a bad interface is one clear line."""

import collections
import json
import os
import random
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import can
import canopen
import pytest

from cosim.cli import main
from hil_mock.bringup import decode_state
from hil_mock.errors import CanConfigError
from hil_mock.od import build_od
from hil_mock.rack import DriveRack

ROOT = Path(__file__).resolve().parents[2]
PERIOD = 0.005  # [s] SYNC period of the tests with canopen's own producer


class FrameTail(can.Listener):
    """The last ``n`` frames on a virtual channel (a bus of its own on it), for a failure to
    show what the drives and canopen's master sent."""

    def __init__(self, channel: str, n: int = 300) -> None:
        self.frames: collections.deque[can.Message] = collections.deque(maxlen=n)
        self.bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self.notifier = can.Notifier(self.bus, [self])

    def on_message_received(self, msg: can.Message) -> None:
        self.frames.append(msg)

    def dump(self) -> str:
        t0 = self.frames[0].timestamp if self.frames else 0.0
        return "\n".join(
            f"{1e3 * (m.timestamp - t0):9.3f} ms  0x{m.arbitration_id:03X}  {m.data.hex(' ')}"
            for m in list(self.frames)
        )

    def close(self) -> None:
        self.notifier.stop()
        self.bus.shutdown()


def basenode402_streams_csp() -> None:
    """canopen's BaseNode402 brings up two of our drives and streams a ramp of CSP targets
    on canopen's own SYNC producer and periodic RPDO; an AssertionError (or canopen's
    error) is re-raised with the last 300 frames on the bus."""
    channel = f"zts-test-{uuid.uuid4().hex}"
    rack = DriveRack(2, interface="virtual", channel=channel).start()
    tail = FrameTail(channel)
    network = canopen.Network()
    network.connect(interface="virtual", channel=channel, receive_own_messages=False)
    nodes: list[canopen.BaseNode402] = []
    try:
        _bring_up_and_stream(network, rack, nodes)
    except Exception as exc:
        states = {d.node_id: (d.state, d.pos_demand, hex(d.error_code)) for d in rack.drives}
        raise AssertionError(
            f"{type(exc).__name__}: {exc}\ndrives (state, demand, error): {states}\n"
            f"the last {len(tail.frames)} frames:\n{tail.dump()}"
        ) from exc
    finally:
        for node in nodes:
            node.rpdo[1].stop()
        network.sync.stop()
        network.disconnect()
        tail.close()
        rack.close()


def _bring_up_and_stream(
    network: canopen.Network, rack: DriveRack, nodes: list[canopen.BaseNode402]
) -> None:
    for nid in (1, 2):
        node = canopen.BaseNode402(nid, build_od(nid))
        network.add_node(node)
        node.nmt.state = "PRE-OPERATIONAL"
        # SYNC every 5 ms (canopen's producer, no counter): the drives ride out 10
        # missing periods, 50 ms of a loaded host starving canopen's sender threads
        node.sdo[0x1006].raw = round(PERIOD * 1e6)
        node.sdo[0x60C2][1].raw = round(PERIOD * 1e3)
        node.sdo[0x60C2][2].raw = -3
        node.setup_402_state_machine()
        nodes.append(node)
    network.sync.start(PERIOD)
    for node in nodes:
        node.nmt.state = "OPERATIONAL"
        # canopen's op_mode setter knows no CSP (its SUPPORTED table stops at 7): by SDO
        node.sdo[0x6060].raw = 8
        node.rpdo[1]["Target position"].raw = node.sdo[0x6064].raw
        # RPDO1 is synchronous (type 1): canopen sends it periodically, its data
        # follows every write of a mapped variable
        node.rpdo[1].start(PERIOD)
    for node in nodes:
        node.state = "OPERATION ENABLED"
    for node, drive in zip(nodes, rack.drives, strict=True):
        assert node.state == "OPERATION ENABLED" and drive.state == "OPERATION ENABLED"
    demands = {d.node_id: _record_demands(d) for d in rack.drives}
    # stream a ramp of targets, one per SYNC period, by canopen's RPDO (no counter): the
    # demand leads the last target written by at most 40 of the ramp's steps. The drive
    # dead-reckons for the time since its last real target and at most its RPDO timeout
    # (10 periods), at the slope of its real targets: up to a few times the ramp's where a
    # loaded host bunches canopen's sends (the worst seen at load 20: 23 steps). The
    # runaway after a burst of SYNCs reached 8e7 counts
    for k in range(1, 101):
        for node in nodes:
            node.rpdo[1]["Target position"].raw = 10 * k * node.id
        time.sleep(PERIOD)
        for d in rack.drives:
            demand, nid = d.pos_demand, d.node_id
            assert demand <= 10 * (k + 40) * nid + 1, (k, nid, demand)
    # canopen's periodic RPDO sends the last target at its next period: wait for it
    until = time.perf_counter() + 5.0
    while time.perf_counter() < until and any(
        d.pos_demand != 1000 * d.node_id for d in rack.drives
    ):
        time.sleep(PERIOD)
    for nid, trace in demands.items():
        # every update of the demand (at a SYNC, or between SYNCs once one is overdue):
        # never a step back of more than 1 count along the ramp
        steps = [b - a for a, b in zip(trace, trace[1:], strict=False)]
        worst = min(steps, default=0.0)
        assert worst >= -1.0 - 1e-9, (nid, worst, steps.index(worst), len(trace))
    for node, drive in zip(nodes, rack.drives, strict=True):
        # the last target reached the demand, and the drive still follows
        assert drive.pos_demand == 1000 * node.id
        assert node.sdo[0x6062].raw == 1000 * node.id  # position demand value by SDO
        assert drive.state == "OPERATION ENABLED" and drive.sync_count > 0


def _record_demands(drive) -> list[float]:
    """The drive's position demand after each of its updates, from now on (a wrap of the
    drive's one place that sets it; the rack's serving thread appends)."""
    trace: list[float] = [drive.pos_demand]
    update = drive._make_demand

    def recorded(*args, **kwargs):
        held = update(*args, **kwargs)
        trace.append(drive.pos_demand)
        return held

    drive._make_demand = recorded
    return trace


@pytest.mark.slow
def test_canopen_basenode402_brings_up_our_drives_and_streams_csp():
    # 40 of 40 under two busy loops: benchmarks/bench_can_interop.py
    basenode402_streams_csp()


def two_processes(
    capsys, rate=100, duration=1.0, drive_faults=None, interface="udp_multicast", channel=None
):
    """``zts can drives`` in a process of its own and ``zts can demo --realtime`` here, on
    ``interface``/``channel`` (default: a udp_multicast group of their own): (demo status,
    its JSON, its stderr, drives status, their JSON, their stderr)."""
    if channel is None:
        channel = f"239.74.{random.randrange(1, 255)}.{random.randrange(1, 255)}"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    argv = ["--interface", interface, "--channel", channel]
    faults = [] if drive_faults is None else ["--faults", drive_faults]
    drives = subprocess.Popen(
        [sys.executable, "-m", "cosim", "can", "drives", "--axes", "2", *argv, *faults, "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=ROOT,
    )
    try:
        assert "stop with Ctrl-C" in drives.stderr.readline()  # the drives are up
        demo = ["can", "demo", "--realtime", "--axes", "2", "--rate", str(rate)]
        status = main([*demo, "--duration", str(duration), *argv, "--json"])
        shown = capsys.readouterr()
        master = json.loads(shown.out)
        drives.send_signal(signal.SIGTERM)
        out, err = drives.communicate(timeout=20)
    finally:
        if drives.poll() is None:
            drives.kill()
    return status, master, shown.err, drives.returncode, json.loads(out), err


@pytest.mark.slow
def test_drives_and_master_in_two_processes_over_udp_multicast(capsys):
    status, master, _, drives_status, rack, _ = two_processes(capsys)
    assert status == 0 and drives_status == 0
    # the master ran its duration, then released the drives at the next deadline and read
    # their states back: at rest, none in FAULT (how soon after the last cycle, a timing:
    # benchmarks/bench_can_ends.py measures it)
    assert master["cycles"] + master["skipped_cycles"] == 100
    assert master["release_delay_s"] > 0
    assert master["final_states"] == {"1": "READY TO SWITCH ON", "2": "READY TO SWITCH ON"}
    assert master["faulted"] == {} and master["lost_frames"] == 0
    for d in rack["drives"].values():
        # SIGTERM: NMT STOPPED and a clean bus shutdown; every SYNC the master sent
        # (its cycles and the one that applied the shutdown) reached the drives
        assert d["nmt"] == "STOPPED" and d["state"] == "READY TO SWITCH ON"
        assert d["syncs"] == master["cycles"] + 1 and d["error_code"] == 0
        assert d["missed_sync"] == 0 and d["discarded_rpdo"] == 0


def _vcan() -> tuple[str | None, str]:
    """The vcan interface to test socketcan on (``ZTS_VCAN``, default vcan0), or None and
    why not."""
    name = os.environ.get("ZTS_VCAN", "vcan0")
    if not sys.platform.startswith("linux"):
        return None, f"socketcan is Linux only (this is {sys.platform})"
    kind = Path("/sys/class/net", name, "type")
    if not kind.exists():
        return None, (
            f"no network interface {name!r} in this kernel or container (as root: modprobe "
            f"vcan; ip link add dev {name} type vcan; ip link set up {name}; ZTS_VCAN names "
            "another)"
        )
    try:
        can.Bus(interface="socketcan", channel=name).shutdown()
    except (OSError, can.CanError) as exc:
        return None, f"socketcan cannot open {name!r}: {exc}"
    return name, ""


@pytest.mark.slow
def test_drives_and_master_in_two_processes_over_socketcan(capsys):
    vcan, why = _vcan()
    if vcan is None:
        pytest.skip(why)
    # the transport most users have (the kernel delivers a frame to the other sockets,
    # with no per-frame echo to its sender), at the runner's default rate of 500 Hz
    status, master, _, drives_status, rack, _ = two_processes(
        capsys, rate=500, interface="socketcan", channel=vcan
    )
    assert status == 0 and drives_status == 0
    assert master["cycles"] + master["skipped_cycles"] == 500
    assert master["final_states"] == {"1": "READY TO SWITCH ON", "2": "READY TO SWITCH ON"}
    assert master["faulted"] == {} and master["lost_frames"] == 0
    for d in rack["drives"].values():
        assert d["nmt"] == "STOPPED" and d["state"] == "READY TO SWITCH ON"
        assert d["syncs"] == master["cycles"] + 1 and d["error_code"] == 0
        assert d["missed_sync"] == 0 and d["discarded_rpdo"] == 0


@pytest.mark.slow
def test_a_run_whose_drives_end_in_fault_exits_1_and_names_them(capsys):
    # node 2 faults 2.5 s after the drives started (on their clock: after the master's
    # bring-up, however slow a loaded host makes it, and inside its 4 s run) and its cause
    # lasts: the master's fault resets cannot clear it
    status, master, master_err, drives_status, rack, err = two_processes(
        capsys, duration=4.0, drive_faults="drive_fault:node=2,t=2.5,dur=60"
    )
    assert master["final_states"]["2"] == "FAULT" and master["faulted"] == {"2": 0x2310}
    assert status == 1 and drives_status == 1
    line = "the run ended with drives in FAULT: node 2 (error code 0x2310)"
    assert master_err.strip().endswith(f"zts can demo: error: {line}")
    assert err.strip().endswith(f"zts can drives: error: {line}")
    assert rack["drives"]["2"]["state"] == "FAULT" and rack["drives"]["1"]["error_code"] == 0


@pytest.mark.slow
def test_a_generic_master_with_the_sync_counter_enables_the_default_mapping():
    """A standard master (canopen's RemoteNode, nothing of ours): SYNC counter on (0x1019 =
    240), the default PDO mapping as the EDS gives it (RPDO1: controlword and target, no
    manufacturer-specific 0x2002), CSP, SYNC with its counter every 5 ms and RPDO1 before
    each. The drives reach OPERATION ENABLED and follow a ramp with 0 RPDOs discarded (the
    mapping with 0x2002 had every RPDO1 discarded as stale: 3180 discards, then a
    state-change timeout)."""
    channel = f"zts-test-{uuid.uuid4().hex}"
    rack = DriveRack(2, interface="virtual", channel=channel).start()
    network = canopen.Network()
    network.connect(interface="virtual", channel=channel, receive_own_messages=False)
    nodes = []
    try:
        for nid in (1, 2):
            node = network.add_node(nid, build_od(nid))
            node.sdo[0x1019].raw = 240
            node.sdo[0x1006].raw = round(PERIOD * 1e6)
            node.sdo[0x60C2][1].raw = round(PERIOD * 1e3)
            node.sdo[0x60C2][2].raw = -3
            node.sdo[0x6060].raw = 8
            node.rpdo.read()
            node.tpdo.read()
            assert [v.od.index for v in node.rpdo[1].map] == [0x6040, 0x607A]  # the default
            nodes.append(node)
        network.nmt.send_command(0x01)
        counter = 0

        def cycle(cw, targets):
            nonlocal counter
            for node, target in zip(nodes, targets, strict=True):
                node.rpdo[1][0x6040].raw = cw
                node.rpdo[1][0x607A].raw = target
                node.rpdo[1].transmit()
            counter = counter % 240 + 1
            network.sync.transmit(counter)
            time.sleep(PERIOD)

        for cw in (0x06, 0x07, 0x0F):  # shutdown, switch on, enable operation
            cycle(cw, [0, 0])
        for k in range(1, 101):  # a ramp of 10 counts a cycle
            cycle(0x0F, [10 * k, -10 * k])
        # the master holds the last targets (as one does at the end of a move) until the
        # demand is there: a loaded host's stall had the drive dead-reckon past them, and
        # the overshoot comes back a count a SYNC; the repeated targets have the reference
        # stand still, so no SYNC overdue during the checks below moves the demand on
        for _ in range(3):
            cycle(0x0F, [1000, -1000])
        until = time.perf_counter() + 5.0
        while time.perf_counter() < until and [d.pos_demand for d in rack.drives] != [
            1000,
            -1000,
        ]:
            cycle(0x0F, [1000, -1000])
        for node, drive, sign in zip(nodes, rack.drives, (1, -1), strict=True):
            assert decode_state(node.sdo[0x6041].raw) == "OPERATION ENABLED"
            assert drive.pos_demand == sign * 1000
            assert drive.discarded_rpdo == {"stale": 0, "window": 0}
            assert drive.sync_count >= 103 and drive.error_code == 0
    finally:
        network.disconnect()
        rack.close()


def test_a_bad_interface_is_named(capsys):
    with pytest.raises(CanConfigError, match="'no-such-interface'"):
        DriveRack(1, interface="no-such-interface", channel="x").start()
    assert main(["can", "drives", "--interface", "no-such-interface", "--duration", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no-such-interface" in err[0]
    argv = ["can", "demo", "--interface", "virtual", "--channel", "x"]
    assert main(argv) == 2  # drives elsewhere need the wall clock
    assert "--realtime" in capsys.readouterr().err
    # a virtual channel reaches no other process: neither side can meet the other there
    for argv in (
        ["can", "demo", "--realtime", "--interface", "virtual", "--channel", "x"],
        ["can", "drives", "--interface", "virtual", "--duration", "1"],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "virtual bus reaches only this process" in err[0], err


@pytest.mark.slow
def test_a_master_with_no_drives_on_its_bus_says_so_in_one_line(capsys):
    group = f"239.74.{random.randrange(1, 255)}.{random.randrange(1, 255)}"
    argv = ["can", "demo", "--realtime", "--axes", "1", "--duration", "0.1"]
    assert main([*argv, "--interface", "udp_multicast", "--channel", group]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    # the progress line, then one line: no traceback, no canopen log record
    assert len(err) == 2 and err[1].startswith("zts can demo: error: node 1: no answer to SDO")


def test_a_rack_serves_its_duration_and_stops_cleanly():
    channel = f"zts-test-{uuid.uuid4().hex}"
    out = DriveRack(3, interface="virtual", channel=channel).run(0.05)
    assert out["frames_sent"] >= 3  # at least the boot-up messages
    assert {d["nmt"] for d in out["drives"].values()} == {"STOPPED"}
    assert {d["state"] for d in out["drives"].values()} == {"SWITCH ON DISABLED"}
    assert out["uptime_s"] >= 0.05


def test_a_rack_applies_its_fault_spec():
    channel = f"zts-test-{uuid.uuid4().hex}"
    rack = DriveRack(
        2, interface="virtual", channel=channel, faults="silent:node=1;drive_fault:node=2"
    )
    out = rack.run(0.05)
    # node 2 faults at once (not moving: straight to FAULT) with its EMCY, in PRE-OPERATIONAL
    assert out["drives"]["2"]["state"] == "FAULT" and out["drives"]["2"]["error_code"] == 0x2310
    assert out["drives"]["1"]["state"] == "SWITCH ON DISABLED"
    # node 1 is muted: its boot-up and last heartbeat never reach the wire; node 2 sends
    # its boot-up, the EMCY and its last heartbeat
    assert out["faults_injected"]["silent"] == 2 and out["frames_sent"] == 3
    with pytest.raises(CanConfigError, match="drive_fault:node=3"):
        DriveRack(2, faults="drive_fault:node=3")


@pytest.mark.slow
def test_every_sync_of_canopens_own_producer_is_a_sync():
    """canopen's ``network.sync.start(period)`` (SYNC without a counter, python-can's
    periodic sender) drives a rack: every SYNC the producer put on the bus is acted on by
    every drive, answered by both TPDOs, and either latches a fresh target or counts it
    missing. Counted on the bus by a listener of its own; exact, whatever the timing."""
    channel = f"zts-test-{uuid.uuid4().hex}"
    period = PERIOD
    sniffer = can.Bus(interface="virtual", channel=channel, rx_queue_size=0)
    rack = DriveRack(2, interface="virtual", channel=channel).start()
    latched = {d.node_id: 0 for d in rack.drives}
    for d in rack.drives:
        d.on_latch = lambda t, raw, nid=d.node_id: latched.__setitem__(nid, latched[nid] + 1)
    network = canopen.Network()
    network.connect(interface="virtual", channel=channel, receive_own_messages=False)
    nodes = []
    try:
        for nid in (1, 2):
            node = network.add_node(nid, build_od(nid))
            node.sdo[0x1006].raw = round(period * 1e6)
            node.sdo[0x60C2][1].raw = round(period * 1e3)  # value * 10^-3 s
            node.sdo[0x60C2][2].raw = -3
            node.sdo[0x6060].raw = 8  # CSP
            node.rpdo.read()
            node.tpdo.read()  # TPDO1 and TPDO2 are synchronous, type 1: every SYNC
            nodes.append(node)
        network.nmt.send_command(0x01)  # OPERATIONAL
        for node in nodes:
            # RPDO1 keeps the drive enabled and holds it where it is
            node.rpdo[1][0x6040].raw = 0x0F
            node.rpdo[1][0x607A].raw = node.sdo[0x6064].raw
            for value in (0x06, 0x07, 0x0F):  # shutdown, switch on, enable operation
                node.sdo[0x6040].raw = value
            assert decode_state(node.sdo[0x6041].raw) == "OPERATION ENABLED"
        for node in nodes:
            node.rpdo[1].start(period)  # canopen's periodic RPDO, not in step with SYNC
        network.sync.start(period)
        time.sleep(0.6)
        running = [d.state for d in rack.drives]  # (no SYNC any more: a SYNC loss later)
        network.sync.stop()
        for node in nodes:
            node.rpdo[1].stop()
        # wait until the rack has taken every frame off the bus (at most 5 s)
        seen, until = -1, time.perf_counter() + 5.0
        while time.perf_counter() < until and rack.frames_received != seen:
            seen = rack.frames_received
            time.sleep(0.1)
        frames = []
        while (msg := sniffer.recv(0)) is not None:
            frames.append(msg.arbitration_id)
        syncs = frames.count(0x80)
        assert syncs > 10  # 0.6 s at 5 ms, however loaded the machine
        for drive in rack.drives:
            nid = drive.node_id
            # every SYNC is a SYNC: acted on (none dropped as early), both TPDOs sent
            assert drive.sync_count == syncs and drive.early_sync == 0
            assert frames.count(0x180 + nid) == syncs and frames.count(0x280 + nid) == syncs
            # and at each, the target latched or (RPDO and SYNC not in step) counted missed
            assert latched[nid] + drive.missed_rpdo == syncs and latched[nid] > 0
        assert running == ["OPERATION ENABLED"] * 2
    finally:
        for node in nodes:
            node.rpdo[1].stop()
        network.sync.stop()
        network.disconnect()
        rack.close()
        sniffer.shutdown()


def _quick_start() -> str:
    """The python block of docs/can-servo.md's quick start, as it stands there."""
    text = (ROOT / "docs" / "can-servo.md").read_text(encoding="utf-8")
    section = text[text.index("## Quick start") :]
    return section[section.index("```python\n") + 10 : section.index("```\n", 10)]


@pytest.mark.slow
def test_the_docs_quick_start_runs(tmp_path):
    """The quick start's 15 lines against ``zts can drives`` in a process of its own (on a
    group of its own, the EDS of ``zts can eds``): drive 1 enabled by BaseNode402, its
    demand at the ramp's last target, then at rest and the drives' run clean."""
    code = _quick_start()
    lines = [line for line in code.splitlines() if line.strip() and line[0] != "#"]
    assert len(lines) == 15, lines
    group = f"239.74.{random.randrange(1, 255)}.{random.randrange(1, 255)}"
    assert main(["can", "eds", "--out", str(tmp_path)]) == 0
    eds = tmp_path / "zts_cia402_drive.eds"
    assert eds.exists()
    code = code.replace("239.74.163.2", group).replace('"zts_cia402_drive.eds"', repr(str(eds)))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    argv = [sys.executable, "-m", "cosim", "can", "drives", "--axes", "2"]
    drives = subprocess.Popen(
        [*argv, "--interface", "udp_multicast", "--channel", group, "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=ROOT,
    )
    scope: dict = {}
    try:
        assert "stop with Ctrl-C" in drives.stderr.readline()
        try:
            exec(compile(code, "docs/can-servo.md quick start", "exec"), scope)
            node = scope["node"]
            until = time.perf_counter() + 5.0
            target = node.rpdo[1]["Target position"].raw
            while time.perf_counter() < until and node.sdo[0x6062].raw != target:
                time.sleep(0.05)
            assert node.sdo[0x6062].raw == target == 200 * 20  # from 0, 20 counts a SYNC
            assert node.state == "OPERATION ENABLED"
            node.state = "READY TO SWITCH ON"  # at rest before the SYNC stops
        finally:
            if "node" in scope:
                scope["node"].rpdo[1].stop()
            if "network" in scope:
                scope["network"].sync.stop()
                scope["network"].disconnect()
        drives.send_signal(signal.SIGTERM)
        out, err = drives.communicate(timeout=20)
    finally:
        if drives.poll() is None:
            drives.kill()
    assert drives.returncode == 0, err
    d = json.loads(out)["drives"]["1"]
    assert d["state"] == "READY TO SWITCH ON" and d["error_code"] == 0
    assert d["syncs"] >= 200 and d["discarded_rpdo"] == 0
