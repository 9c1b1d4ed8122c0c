"""Standalone CiA 402 drives on any python-can bus, on the wall clock: a drive rack that any
CANopen master (ours, canopen's ``BaseNode402``, a user's controller) can bring up and
drive in CSP, in this process or from another one.

The drives are the same ``Cia402Drive`` objects the in-process system uses. One thread
serves them: it takes every received frame off the bus and hands it to the drives'
canopen Network (stamped with the rack's clock), so the drives answer a SYNC in the thread
that received it, and between frames it moves the drives' time every millisecond
(heartbeat producer, heartbeat consumer, SYNC supervision, stopping ramps), with the
real-time supervision of ``REALTIME_SUPERVISION``. (One thread, not a Notifier thread and
a tick thread: a frame then never waits for the GIL behind the other.) Frame faults of a
SPEC apply to what the drives send; ``drive_fault`` rules fire at their time after the
start.

Stopping (``close``, or SIGINT/SIGTERM around ``run``): every drive leaves OPERATIONAL for
STOPPED and says so in one last heartbeat, then the threads stop and the bus is shut down.

Example (two processes on one host)::

    zts can drives --axes 6 --interface udp_multicast --channel 239.74.163.2
    zts can demo --realtime --axes 6 --interface udp_multicast --channel 239.74.163.2
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from typing import Any, cast

import can
import canopen

from hil_mock.bus import open_bus
from hil_mock.cia402 import EMCY_DRIVE_FAULT
from hil_mock.drive import REALTIME_SUPERVISION, Cia402Drive
from hil_mock.errors import CanConfigError
from hil_mock.events import EventLog
from hil_mock.faults import (
    FAULT_KINDS,
    DriveFaultSchedule,
    FaultInjector,
    FaultRule,
    parse_faults,
)
from hil_mock.priority import check_priority, realtime_priority
from hil_mock.wire import FrameLog, InjectingBus

__all__ = ["DriveRack"]

NMT_STOPPED_STATE = 0x04  # heartbeat state byte of STOPPED (CiA 301)
TICK_S = 1e-3  # the drives' own time base: a tick every millisecond


class DriveRack:
    """``axes`` CiA 402 drives (node ids first_node_id ..) on one python-can bus.

    Parameters
    ----------
    axes : int in 1..126
    interface : str, a python-can interface name (``virtual``, ``udp_multicast``,
        ``socketcan``, ...); ignored when ``bus`` is given
    channel : str or None, the interface's channel (a virtual channel name, a multicast
        group, ``vcan0``, ...)
    bitrate, fd, data_bitrate : passed to python-can where the interface takes them; the
        bit rate (default 1 Mbit/s) also sets the frame log's bus time
    faults : str (SPEC), list of FaultRule, or None: faults of the frames the drives send,
        and drive faults, at their times after ``start``
    seed : int, seed of the fault decisions
    first_node_id : int, node id of the first drive
    servo_substeps : int >= 1, servo ticks per SYNC period
    initial_positions_counts : sequence of int or None, axis positions at power-on
    bus : can.BusABC or None, an open bus to use instead of opening one (not shut down
        by ``close``)
    priority : int or None, the serving thread under SCHED_FIFO at this priority
        (1..99, ``hil_mock.priority.realtime_priority``); None: normal scheduling
    """

    def __init__(
        self,
        axes: int = 6,
        *,
        interface: str = "virtual",
        channel: str | None = "zts-can",
        bitrate: float | None = None,
        fd: bool = False,
        data_bitrate: float | None = None,
        faults: str | list[FaultRule] | None = None,
        seed: int = 0,
        first_node_id: int = 1,
        servo_substeps: int = 4,
        initial_positions_counts: Sequence[int] | None = None,
        bus: can.BusABC | None = None,
        priority: int | None = None,
    ) -> None:
        if not isinstance(axes, int) or isinstance(axes, bool) or not 1 <= axes <= 126:
            raise CanConfigError(f"axes must be an integer in 1..126, got {axes!r}")
        if not isinstance(first_node_id, int) or not 1 <= first_node_id <= 128 - axes:
            raise CanConfigError(
                f"first_node_id {first_node_id!r}: node ids {first_node_id}.."
                f"{first_node_id + axes - 1} must lie in 1..127"
            )
        if bitrate is not None and not bitrate > 0:
            raise CanConfigError(f"bitrate must be > 0 bit/s, got {bitrate!r}")
        self.priority = check_priority(priority)
        self.rules = (
            parse_faults(faults) if isinstance(faults, str) or faults is None else list(faults)
        )
        ids = range(first_node_id, first_node_id + axes)
        for rule in self.rules:
            if FAULT_KINDS[rule.kind].scope == "drive" and rule.node not in ids:
                raise CanConfigError(
                    f"fault drive_fault:node={rule.node}: no such drive "
                    f"({first_node_id}..{first_node_id + axes - 1})"
                )
        q0 = [0] * axes if initial_positions_counts is None else list(initial_positions_counts)
        if len(q0) != axes:
            raise CanConfigError(f"initial_positions_counts has {len(q0)} entries, expected {axes}")
        self.axes = axes
        self.interface, self.channel = interface, channel
        self._bus_options: dict[str, Any] = {
            "bitrate": bitrate,
            "fd": fd,
            "data_bitrate": data_bitrate,
        }
        self._own_bus = bus is None
        self._given_bus = bus
        self.events = EventLog()
        self.injector = FaultInjector(self.rules, seed=seed, events=self.events)
        self.log = FrameLog(bitrate or 1_000_000, fd=fd, keep_records=False)
        self.lock = threading.RLock()
        self.drives = [
            Cia402Drive(
                nid,
                servo_substeps=servo_substeps,
                initial_position_counts=int(q0[i]),
                events=self.events,
                **REALTIME_SUPERVISION,
            )
            for i, nid in enumerate(ids)
        ]
        self._drive_faults = DriveFaultSchedule(self.rules)
        self.frames_received = 0
        self.bus: can.BusABC | None = None
        self.network: canopen.Network | None = None
        self._server: threading.Thread | None = None
        self._stop = threading.Event()
        self._t0 = time.perf_counter()
        self._started = self._closed = False
        self.uptime_s = 0.0

    def clock(self) -> float:
        """Seconds since ``start``."""
        return time.perf_counter() - self._t0

    def start(self) -> DriveRack:
        """Open the bus, boot every drive (boot-up messages) and start the threads."""
        if self._started:
            return self
        self.bus = self._given_bus or open_bus(self.interface, self.channel, **self._bus_options)
        self._started = True
        self._t0 = time.perf_counter()
        self.network = canopen.Network()
        # canopen sends through any object with send(): the injecting wrapper, not a BusABC
        self.network.bus = InjectingBus(  # type: ignore[assignment]
            self.bus, self.clock, self.log, self.injector
        )
        self.injector.enabled = True
        with self.lock:
            for d in self.drives:
                d.attach(self.network, self.clock())
        ready = threading.Event()
        refused: list[CanConfigError] = []
        self._server = threading.Thread(
            target=self._serve, args=(ready, refused), name="zts-can-rack", daemon=True
        )
        self._server.start()
        ready.wait()
        if refused:
            self._server.join()
            self._server = None
            self.close()
            raise refused[0]
        return self

    def _serve(self, ready: threading.Event, refused: list) -> None:
        """The rack's one thread: frames as they come, a tick every millisecond."""
        try:
            with realtime_priority(self.priority):
                ready.set()
                self._serve_frames()
        except CanConfigError as exc:  # the priority was not granted
            refused.append(exc)
            ready.set()

    def _serve_frames(self) -> None:
        bus = self.bus
        assert bus is not None
        next_tick = self.clock()
        while not self._stop.is_set():
            wait = next_tick - self.clock()
            try:
                msg = bus.recv(max(0.0, wait))
                while msg is not None:
                    self._dispatch(msg)
                    msg = bus.recv(0)
            except can.CanError as exc:
                if self._stop.is_set():
                    break  # the bus went down under a closing rack
                self.events.record(self.clock(), 0, "bus_error", str(exc))
                self._stop.wait(TICK_S)
            t = self.clock()
            if t >= next_tick:
                self._tick(t)
                # the next tick a millisecond on; after a stall, from now (no burst)
                next_tick = max(next_tick + TICK_S, t)

    def _dispatch(self, msg: can.Message) -> None:
        """Stamp the drives' clock and feed a received frame to their Network."""
        if msg.is_error_frame or msg.is_remote_frame:
            return  # as canopen's own listener: neither carries CANopen data
        with self.lock:
            self.frames_received += 1
            t = self.clock()
            for d in self.drives:
                d.clock = t
            assert self.network is not None  # the server starts after the network
            self.network.notify(msg.arbitration_id, msg.data, t)

    def _tick(self, t: float) -> None:
        with self.lock:
            for bus, msg in self.injector.due(t):
                bus.wire(msg, t)
            for rule in self._drive_faults.due(t):
                ids = [d.node_id for d in self.drives]
                drive = self.drives[ids.index(cast(int, rule.node))]  # drive rules name one
                drive.raise_fault(EMCY_DRIVE_FAULT, t, "injected", cause_s=rule.dur or 0)
            for d in self.drives:
                d.tick(t)

    def run(self, duration_s: float | None = None, stop: threading.Event | None = None) -> dict:
        """Start (if not yet), serve until ``duration_s`` passed or ``stop`` is set, close.

        Returns
        -------
        dict: ``summary()``
        """
        self.start()
        waiter = stop or threading.Event()
        try:
            end = None if duration_s is None else time.perf_counter() + float(duration_s)
            while not waiter.is_set():
                left = 0.2 if end is None else min(0.2, end - time.perf_counter())
                if left <= 0:
                    break
                waiter.wait(left)
        finally:
            self.close()
        return self.summary()

    def close(self) -> None:
        """Clean shutdown: NMT STOPPED with a last heartbeat per drive, threads, bus."""
        if self._closed or not self._started:
            self._closed = True
            return
        self._closed = True
        assert self.network is not None  # started
        self.uptime_s = self.clock()
        self._stop.set()
        if self._server is not None:
            self._server.join(timeout=1.0)
        # a last tick: whatever was due by now has happened, however the thread was served
        self._tick(self.uptime_s)
        with self.lock:
            for d in self.drives:
                if d.node.nmt.state != "STOPPED":
                    d.node.nmt.send_command(0x02)
                    self.events.record(self.uptime_s, d.node_id, "nmt", "STOPPED (shutdown)")
                try:
                    self.network.send_message(0x700 + d.node_id, bytes([NMT_STOPPED_STATE]))
                except can.CanError:
                    pass  # the bus is gone already: nothing to tell
        if self._own_bus and self.bus is not None:
            self.bus.shutdown()

    def summary(self) -> dict:
        """Uptime, frames, and per drive its NMT and CiA 402 state, SYNCs (bursts and gaps
        among them), RPDO counts, how often CSP limited its demand, its error code."""
        drives = {}
        for d in self.drives:
            drives[str(d.node_id)] = {
                "nmt": d.node.nmt.state,
                "state": d.state,
                "syncs": d.sync_count,
                "missed_sync": d.missed_sync,
                "missed_rpdo": d.missed_rpdo,
                "discarded_rpdo": sum(d.discarded_rpdo.values()),
                "sync_bursts": d.sync_bursts,
                "sync_gaps": d.sync_gaps,
                "demand_limited": sum(d.demand_limited.values()),
                "error_code": d.error_code,
            }
        return {
            "interface": self.interface,
            "channel": self.channel,
            "uptime_s": self.uptime_s if self._closed else self.clock(),
            "frames_sent": self.log.count,
            "frames_received": self.frames_received,
            "faults_injected": self.injector.summary(),
            "drives": drives,
            "events": self.events.as_list(),
        }

    def __enter__(self) -> DriveRack:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
