"""Master and drives on one python-can virtual channel, stepped in virtual time or real time.

Virtual time (deterministic, no threads): the run's clock is the cycle time n T. Every
frame is delivered synchronously: after each send the channel is drained in a fixed order
(drives first, then the master) until nothing moves, so an SDO request is answered before
canopen waits for the answer, and two runs with the same inputs and seed give identical
frame logs. One cycle at t_n:

    1. delayed frames due by t_n go on the wire; scheduled drive faults fire
    2. master: RPDO to every drive (fixed order), SYNC -> drives apply RPDOs, latch the
       targets, answer with their TPDOs -> master collects them
    3. drives tick (heartbeats, supervision, ramps); master supervises and decides

With ``wire_timing`` the bus takes the time its bits take (``hil_mock.wire.BusWire``):
frames wait in their sender's transmit queue, win the bus by identifier, occupy it for
their worst-case bit time and reach the receivers at their end of frame, which is the
time every receiver and the frame log see. Cycle n then covers the bus period
[t_n, t_n + T):

    1. delayed frames due by t_n are queued; scheduled drive faults fire
    2. the master queues its RPDOs and the SYNC at t_n; the bus runs to the deadline
       t_n + T: each drive latches its target when the SYNC ends and queues its TPDOs
    3. at t_n + T the drives tick and the master supervises: feedback not in by then is
       late (it is counted, and the master reacts as to any late frame), frames still
       queued wait on into the next cycle

Bring-up (NMT, SDO) precedes the run and is delivered at once at t = 0. On a bus that
carries the cycle, the demands are those of the ideal bus; over 100 % load the queues
grow by the excess every cycle. As the rest of virtual time, this is deterministic.

Real time (``hil_mock.realtime.run_realtime``): the same cycle on the wall clock, in one
thread: the drives answer in the master's thread as frames come off the virtual channel
(as a drive's firmware answers SYNC in its own interrupt), stamped with the wall clock.
With ``interface`` (drives elsewhere) a python-can Notifier thread delivers the frames.
"""

from __future__ import annotations

import threading
import time
import uuid
from array import array
from collections.abc import Sequence
from functools import partial
from typing import Any, cast

import can
import canopen
import numpy as np
from numpy.typing import ArrayLike

from hil_mock.bringup import interpolation_period
from hil_mock.bus import open_bus
from hil_mock.busmodel import bus_load
from hil_mock.cia402 import EMCY_DRIVE_FAULT
from hil_mock.drive import Cia402Drive
from hil_mock.errors import CanConfigError
from hil_mock.events import EventLog
from hil_mock.faults import FAULT_KINDS, FaultInjector, FaultRule, parse_faults
from hil_mock.master import Cia402Master
from hil_mock.od import COUNTS_PER_RAD, SYNC_COB_ID, TPDO_MAPPING
from hil_mock.wire import BusWire, CopyingVirtualBus, FrameLog, FrameRecord, InjectingBus
from zts_fmu.checks import finite_positive

__all__ = ["CanServoSystem", "COUNTS_PER_RAD", "MASTER_ID"]

MASTER_ID = 127  # the master's node id (its heartbeat is 0x77F)


class _MasterDispatch(can.Listener):
    """Real time: feeds frames to the master's network, stamped with the run's clock."""

    def __init__(self, system: CanServoSystem) -> None:
        self.system = system

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_error_frame or msg.is_remote_frame:
            return
        s = self.system
        s.master_net.notify(msg.arbitration_id, msg.data, s.clock())


class CanServoSystem:
    """A CANopen master and ``axes`` CiA 402 drives (node ids 1..axes) on a virtual bus.

    Parameters
    ----------
    axes : int in 1..126
    period_s : float > 0, SYNC period [s] (default 1 ms)
    bitrate : float > 0, modelled nominal bit rate [bit/s] (frame log times, bus load)
    fd : bool, model CAN FD with bit-rate switch
    data_bitrate : float or None, FD data-phase rate [bit/s]
    faults : str (SPEC), list of FaultRule, or None
    seed : int, seed of the fault decisions
    realtime : bool, wall-clock mode (threads) instead of virtual time
    initial_positions : sequence of float [rad] or None (zeros), axis positions at power-on
    servo_substeps : int >= 1, drive servo ticks per SYNC period
    heartbeat_ms : int > 0, heartbeat period of drives and master [ms]
    auto_recover : bool, the master resets faults and re-enables (holding) after a stop
    velocity_feedforward : bool, send the joint velocities as velocity offset 0x60B1 in a
        second RPDO per drive (6 more frames a cycle); the drives' velocity demand is then
        that offset instead of the slope between targets
    acceleration_feedforward : bool, the second RPDO also carries the joint accelerations
        (manufacturer-specific acceleration offset 0x2001); needs velocity_feedforward
    channel : str or None, virtual channel name (default: a fresh unique name)
    interface : str or None, a python-can interface (``udp_multicast``, ``socketcan``,
        ``virtual``, ...): the master alone on that bus, driving drives that live
        elsewhere (``zts can drives``, a user's rack) with node ids 1..axes; real time
        only, and no drive_fault rules (those drives are not here)
    bus_channel : str or None, that interface's channel
    wire_timing : bool, virtual time only: the bus takes each frame's bit time, frames
        queue and arbitrate (see the module docstring); False: every frame at once

    Raises
    ------
    CanConfigError, FaultSpecError
        For bad parameters or a bad fault SPEC (naming the bad part).
    """

    def __init__(
        self,
        axes: int = 6,
        *,
        period_s: float = 1e-3,
        bitrate: float = 1_000_000,
        fd: bool = False,
        data_bitrate: float | None = None,
        faults: str | list[FaultRule] | None = None,
        seed: int = 0,
        realtime: bool = False,
        initial_positions: Sequence[float] | None = None,
        servo_substeps: int = 4,
        heartbeat_ms: int = 100,
        auto_recover: bool = True,
        velocity_feedforward: bool = False,
        acceleration_feedforward: bool = False,
        channel: str | None = None,
        interface: str | None = None,
        bus_channel: str | None = None,
        wire_timing: bool = False,
    ) -> None:
        if not isinstance(axes, int) or isinstance(axes, bool) or not 1 <= axes <= 126:
            raise CanConfigError(f"axes must be an integer in 1..126, got {axes!r}")
        finite_positive(period_s, "cycle period", CanConfigError, "s")
        if not isinstance(servo_substeps, int) or servo_substeps < 1:
            raise CanConfigError(f"servo_substeps must be an integer >= 1, got {servo_substeps!r}")
        interpolation_period(period_s)  # fail before any bus exists if 0x60C2 cannot hold it
        self.load = bus_load(
            axes,
            1.0 / period_s,
            bitrate,
            fd=fd,
            data_bitrate=data_bitrate,
            feedforward=velocity_feedforward,
            acceleration_feedforward=acceleration_feedforward,
        )
        if acceleration_feedforward and not velocity_feedforward:
            raise CanConfigError(
                "acceleration_feedforward=True needs velocity_feedforward=True: both offsets "
                "travel in RPDO2"
            )
        if interface is not None and not realtime:
            raise CanConfigError(
                f"interface {interface!r}: drives on another bus run on the wall clock, "
                "give realtime=True"
            )
        if wire_timing and realtime:
            raise CanConfigError(
                "wire_timing models the bus in virtual time; a real-time run has its own bus"
            )
        self.axes = axes
        self.period_s = float(period_s)
        self.realtime = realtime
        self.wire = (
            BusWire(bitrate, fd=fd, data_bitrate=self.load.data_bitrate if fd else None)
            if wire_timing
            else None
        )
        self._cycle_n = 0
        self._cycles_run = 0
        self._answering: int | None = None  # the cycle whose SYNC the drives answer now
        self._feedback_in: dict[int, list] = {}  # cycle -> [TPDOs in, last end of frame]
        self._feedback_latency = array("d")  # per cycle with all TPDOs in: last end - t_n [s]
        self._sync_latency = array("d")  # per SYNC: its end of frame - t_n [s]
        self._complete: set[int] = set()  # cycles whose TPDOs were all in by t_n + T
        self.late_cycles = 0  # cycles whose TPDOs were not all in by t_n + T
        self.interface = interface
        self.rules = (
            parse_faults(faults) if isinstance(faults, str) or faults is None else list(faults)
        )
        q0 = [0.0] * axes if initial_positions is None else [float(x) for x in initial_positions]
        if len(q0) != axes:
            raise CanConfigError(f"initial_positions has {len(q0)} entries, expected {axes}")
        self.events = EventLog()
        self.injector = FaultInjector(self.rules, seed=seed, events=self.events)
        self.log = FrameLog(bitrate, fd=fd, data_bitrate=self.load.data_bitrate if fd else None)
        self.channel = channel or f"zts-can-{uuid.uuid4().hex}"
        self.t = 0.0
        self._t0_wall = time.perf_counter()
        self.rack_lock = threading.RLock()
        self._pumping = False
        self._delivered = 0
        # outside cycle() frames are delivered after every master send, so canopen's
        # blocking SDO client finds its answer; inside, the cycle pumps at fixed points
        self._auto = True
        self._closed = False
        if interface is not None and any(FAULT_KINDS[r.kind].scope == "drive" for r in self.rules):
            raise CanConfigError(
                f"drive_fault: the drives on {interface!r} are not in this process "
                "(give the fault to the drives' process)"
            )
        kw: dict[str, Any] = {"channel": self.channel, "receive_own_messages": False}
        if interface is not None:
            self.master_bus = open_bus(
                interface,
                bus_channel,
                bitrate=bitrate if interface != "virtual" else None,
                fd=fd and interface != "virtual",
                data_bitrate=data_bitrate if interface != "virtual" else None,
            )
            self.rack_bus = None
        else:
            # unbounded receive queues: a bounded virtual queue blocks its sender when full
            self.master_bus = CopyingVirtualBus(rx_queue_size=0, **kw)
            self.rack_bus = CopyingVirtualBus(rx_queue_size=0, **kw)
        # drives here: every send is delivered at once (virtual and real time alike)
        after = None if interface is not None else self._auto_pump
        transmit = self._transmit if wire_timing else None
        self.master_net = canopen.Network()
        # canopen sends through any object with send(): the injecting wrapper, not a BusABC
        self.master_net.bus = InjectingBus(  # type: ignore[assignment]
            self.master_bus,
            self.clock,
            self.log,
            self.injector,
            after,
            sender=MASTER_ID,
            transmit=transmit,
        )
        self.rack_net = canopen.Network()
        # no rack bus where the drives are elsewhere: no drive here sends then
        self.rack_net.bus = InjectingBus(  # type: ignore[assignment]  # as above
            cast(can.BusABC, self.rack_bus),
            self.clock,
            self.log,
            self.injector,
            None,
            transmit=transmit,
        )
        drive_count = 0 if interface is not None else axes
        self.drives = [
            Cia402Drive(
                i + 1,
                servo_substeps=servo_substeps,
                initial_position_counts=round(q0[i] * COUNTS_PER_RAD),
                events=self.events,
                # virtual time ticks the drives right after SYNC; with the wire at the
                # cycle's deadline, up to one period after it
                sync_late_factor=1.5 if realtime else (1.0 if wire_timing else 0.5),
                # a Python process on a shared machine stalls for milliseconds now and
                # then: in real time, supervise over 10 periods instead of 2.5
                sync_loss_periods=10.0 if realtime else 2.5,
                max_missed_rpdo=10 if realtime else 3,
                # ... and when the drive's own ticks stop too, the whole process stalled:
                # that is no SYNC loss (virtual time: no such allowance)
                stall_periods=3.0 if realtime else None,
            )
            for i in range(drive_count)
        ]
        self._drive_faults = [r for r in self.rules if FAULT_KINDS[r.kind].scope == "drive"]
        self._fired: set[int] = set()
        self._notifiers: list[can.Notifier] = []
        if interface is not None:
            self._notifiers = [can.Notifier(self.master_bus, [_MasterDispatch(self)], timeout=0.05)]
        with self.rack_lock:
            for d in self.drives:
                d.attach(self.rack_net, self.clock())
        self.master = Cia402Master(
            self.master_net,
            list(range(1, axes + 1)),
            period_s=self.period_s,
            clock=self.clock,
            events=self.events,
            heartbeat_ms=heartbeat_ms,
            auto_recover=auto_recover,
            velocity_feedforward=velocity_feedforward,
            acceleration_feedforward=acceleration_feedforward,
            master_id=MASTER_ID,
            max_missed_feedback=10 if realtime else 3,
        )
        self._pump()

    # ------------------------------------------------------------------ plumbing
    def clock(self) -> float:
        """The run's time [s]: the cycle time in virtual mode, wall time since start else."""
        if self.realtime:
            return time.perf_counter() - self._t0_wall
        return self.t

    def receive_in_background(self, on: bool) -> None:
        """Drives elsewhere: a Notifier thread delivers the master's frames (on), or the
        caller does, with ``receive`` (off: the real-time cycle, one thread)."""
        if self.interface is None or bool(self._notifiers) == on:
            return
        if on:
            self._notifiers = [can.Notifier(self.master_bus, [_MasterDispatch(self)], timeout=0.05)]
        else:
            for n in self._notifiers:
                n.stop(timeout=1.0)
            self._notifiers = []

    def receive(self, timeout: float) -> bool:
        """Drives elsewhere, no Notifier: deliver the frames that came, waiting up to
        ``timeout`` [s] for the first; False if none came."""
        msg = self.master_bus.recv(max(0.0, timeout))
        if msg is None:
            return False
        while msg is not None:
            if not (msg.is_error_frame or msg.is_remote_frame):
                self.master_net.notify(msg.arbitration_id, msg.data, self.clock())
            msg = self.master_bus.recv(0)
        return True

    def _auto_pump(self) -> None:
        if self._auto:
            self._pump()

    def _pump(self) -> None:
        """Deliver every pending frame, drives first, until none is left (drives here);
        each is stamped with the run's clock as it is handed over."""
        if self.rack_bus is None or self._pumping:
            return
        self._pumping = True
        # both buses are CopyingVirtualBus here (the pump runs only with the drives here)
        rack_take = self.rack_bus.take
        master_take = cast(CopyingVirtualBus, self.master_bus).take
        try:
            # Each wired frame reaches exactly one of the channel's two buses: poll only
            # while some are still in flight (an empty poll costs as much as a frame).
            while self.log.count > self._delivered:
                while (msg := rack_take()) is not None:
                    self._delivered += 1
                    if not (msg.is_error_frame or msg.is_remote_frame):
                        t = self.clock()
                        for d in self.drives:
                            d.clock = t
                        self.rack_net.notify(msg.arbitration_id, msg.data, t)
                while (msg := master_take()) is not None:
                    self._delivered += 1
                    if not (msg.is_error_frame or msg.is_remote_frame):
                        self.master_net.notify(msg.arbitration_id, msg.data, self.clock())
        finally:
            self._pumping = False

    def _transmit(self, ibus: InjectingBus, msg: can.Message, t: float) -> None:
        """Wire model: a frame sent at t [s] joins its sender's transmit queue (bring-up,
        outside the cycles, is delivered at once)."""
        if self._auto or self.wire is None:
            ibus.deliver(msg, t)
            return
        cob = msg.arbitration_id
        node = ibus.sender if ibus.sender is not None else cob & 0x7F
        tag = None
        if ibus.sender == MASTER_ID and cob == SYNC_COB_ID:
            tag = ("sync", self._cycle_n)
        elif ibus.sender is None and self._answering is not None and 0x180 <= cob < 0x500:
            tag = ("tpdo", self._answering)
        self.wire.queue(node, t, msg, partial(self._end_of_frame, ibus), tag)

    def _end_of_frame(self, ibus: InjectingBus, start: float, end: float, msg, tag) -> None:
        """Wire model: ``msg`` has left the bus at ``end`` [s]: its receivers get it now."""
        self.t = end
        kind, n = tag if tag is not None else (None, 0)
        if kind == "sync":
            self._sync_latency.append(end - n * self.period_s)
            self._answering = n
        # the wire hands the frame to the receiving side itself: python-can's virtual bus
        # would deliver at once, which is what the wire replaces (and a queue round trip
        # per frame costs a third of the run)
        self.log.append(end, msg)
        self._delivered += 1  # as _pump counts the frames python-can delivers
        try:
            if not (msg.is_error_frame or msg.is_remote_frame):
                if ibus.sender == MASTER_ID:
                    for d in self.drives:
                        d.clock = end
                    self.rack_net.notify(msg.arbitration_id, msg.data, end)
                else:
                    self.master_net.notify(msg.arbitration_id, msg.data, end)
        finally:
            self._answering = None
        if kind == "tpdo":
            got = self._feedback_in.setdefault(n, [0, end])
            got[0] += 1
            got[1] = end
            if got[0] == self.axes * len(TPDO_MAPPING):
                del self._feedback_in[n]
                self._feedback_latency.append(end - n * self.period_s)
                if end <= (n + 1) * self.period_s + 1e-12:
                    self._complete.add(n)  # in by its deadline

    def release_and_fire(self, t: float) -> None:
        """Put delayed frames due by t [s] on the wire and fire scheduled drive faults."""
        for bus, msg in self.injector.due(t):
            bus.wire(msg, t)
        for i, rule in enumerate(self._drive_faults):
            if i not in self._fired and t >= rule.t - 1e-12:
                self._fired.add(i)
                node = cast(int, rule.node)  # a drive_fault names its node (a required key)
                drive = self.drives[node - 1] if node <= self.axes else None
                if drive is None:
                    raise CanConfigError(
                        f"fault drive_fault:node={rule.node}: no such drive (axes 1..{self.axes})"
                    )
                with self.rack_lock:
                    drive.raise_fault(EMCY_DRIVE_FAULT, t, "injected", cause_s=rule.dur or 0.0)
        self._pump()

    # ------------------------------------------------------------------ use
    def bring_up(self) -> None:
        """NMT, SDO configuration and CiA 402 enable of every drive (see Cia402Master)."""
        for rule in self.rules:
            if (
                rule.node is not None
                and FAULT_KINDS[rule.kind].scope != "drive"
                and rule.node > self.axes
            ):
                if rule.node != self.master.master_id:
                    raise CanConfigError(
                        f"fault {rule.kind}:node={rule.node}: no such node "
                        f"(drives 1..{self.axes}, master {self.master.master_id})"
                    )
        for rule in self._drive_faults:
            if cast(int, rule.node) > self.axes:  # required for drive faults
                raise CanConfigError(
                    f"fault drive_fault:node={rule.node}: no such drive (axes 1..{self.axes})"
                )
        self.master.bring_up()
        self._pump()
        self.injector.enabled = True

    def set_actual(
        self,
        positions_rad: Sequence[float] | np.ndarray,
        velocities_rad_s: Sequence[float] | np.ndarray,
    ) -> None:
        """Feed the plant's joint positions [rad] and velocities [rad/s] to the encoders."""
        with self.rack_lock:
            for d, q, dq in zip(self.drives, positions_rad, velocities_rad_s, strict=True):
                d.set_actual(q * COUNTS_PER_RAD, dq * COUNTS_PER_RAD)

    def cycle(
        self,
        n: int,
        targets_rad: ArrayLike | None = None,
        velocities_rad_s: ArrayLike | None = None,
        accelerations_rad_s2: ArrayLike | None = None,
    ) -> None:
        """Virtual time: run cycle n at t_n = n T with joint setpoints [rad] (None: hold)
        and, with feedforward, joint velocities [rad/s] and accelerations [rad/s^2]."""
        if self.realtime:
            raise CanConfigError(
                "cycle() is the virtual-time step; use hil_mock.timing.run_realtime"
            )
        self.t = n * self.period_s
        self._cycle_n = n
        self._cycles_run += 1
        self._auto = False
        try:
            self._cycle(targets_rad, velocities_rad_s, accelerations_rad_s2)
        finally:
            self._auto = True

    def realtime_cycle(
        self,
        targets_rad: ArrayLike | None = None,
        velocities_rad_s: ArrayLike | None = None,
        accelerations_rad_s2: ArrayLike | None = None,
    ) -> None:
        """Real time with the drives here: one cycle now, as ``cycle`` does it, on the wall
        clock (frames and ticks stamped with the time they happen)."""
        if not self.realtime or self.rack_bus is None:
            raise CanConfigError(
                "realtime_cycle() needs realtime=True and the drives in this process"
            )
        self.t = self.clock()
        self._auto = False
        try:
            self._cycle(targets_rad, velocities_rad_s, accelerations_rad_s2)
        finally:
            self._auto = True

    def _cycle(self, targets_rad, velocities_rad_s, accelerations_rad_s2) -> None:
        self.release_and_fire(self.t)
        targets = None
        if targets_rad is not None:
            targets = {
                d.node_id: round(q * COUNTS_PER_RAD)
                for d, q in zip(self.drives, targets_rad, strict=True)
            }
        velocities = accelerations = None
        if velocities_rad_s is not None:
            velocities = {
                d.node_id: round(v * COUNTS_PER_RAD)
                for d, v in zip(self.drives, velocities_rad_s, strict=True)
            }
        if accelerations_rad_s2 is not None:
            accelerations = {
                d.node_id: round(a * COUNTS_PER_RAD)
                for d, a in zip(self.drives, accelerations_rad_s2, strict=True)
            }
        self.master.send_cycle(targets, velocities, accelerations)
        if self.wire is not None:
            n = self._cycle_n
            deadline = (n + 1) * self.period_s
            self.wire.run_until(deadline)
            self.t = deadline
            if n in self._complete:
                self._complete.discard(n)
            else:
                self.late_cycles += 1
            for d in self.drives:
                d.tick(deadline)
            self.master.end_cycle(deadline)
            return
        self._pump()
        t = self.clock()
        for d in self.drives:
            d.tick(t)
        self._pump()
        self.master.end_cycle(self.clock())
        self._pump()

    def demands_rad(self) -> list[float]:
        """Each drive's position demand as delivered to its axis [rad]."""
        return [d.pos_demand / COUNTS_PER_RAD for d in self.drives]

    def demand_velocities_rad_s(self) -> list[float]:
        """Each drive's velocity demand [rad/s]."""
        return [d.vel_demand / COUNTS_PER_RAD for d in self.drives]

    def demand_accelerations_rad_s2(self) -> list[float]:
        """Each drive's acceleration demand [rad/s^2] (feedforward, or its stopping ramp)."""
        return [d.acc_demand / COUNTS_PER_RAD for d in self.drives]

    def frame_log(self) -> list[FrameRecord]:
        """The frames on the wire so far (not yet drained) as (t [s], id, flags, dlc, data)."""
        return list(self.log.records)

    def drain_frames(self) -> list[FrameRecord]:
        """The frames since the last drain, forgotten here afterwards (for streaming logs)."""
        return self.log.drain()

    def lost_frames(self) -> int:
        """PDO and SYNC frames that never reached their receiver (late ones excluded)."""
        rpdo = sum(d._missed_outstanding for d in self.drives)
        sync = max((d.missed_sync for d in self.drives), default=0)
        return self.master.lost_feedback_frames() + rpdo + sync

    def final_states(self) -> dict[str, str]:
        """CiA 402 state of every drive, by node id (drives elsewhere: as the master saw
        them last)."""
        if self.rack_bus is None:
            with self.master.lock:
                return {str(nid): st for nid, st in self.master.state.items()}
        return {str(d.node_id): d.state for d in self.drives}

    def summary(self) -> dict:
        """Run figures: cycles, lost frames, late feedback, bus load, events, final states."""
        return {
            "rate_hz": 1.0 / self.period_s,
            "cycles": self.master.cycles,
            "lost_frames": self.lost_frames(),
            "late_feedback": self.master.late_feedback,
            "duplicate_feedback": self.master.duplicate_feedback,
            # targets a drive refused to latch (stale, outside 0x1007, implausible)
            "discarded_rpdo": sum(sum(d.discarded_rpdo.values()) for d in self.drives),
            "emcy": self.master.emcy_count,
            "bus_load": self.load.to_dict(),
            "wire": None if self.wire is None else self.wire_summary(),
            "frames": len(self.log),
            "faults_injected": self.injector.summary(),
            "events": self.events.as_list(),
            "final_states": self.final_states(),
        }

    def wire_summary(self) -> dict:
        """Wire model figures: the bus's own (frames, busy time, queueing delay, backlog,
        frames still pending), the measured load over the cycles run, SYNC latency (its end
        of frame after the cycle start) and feedback latency (the last TPDO answering a
        SYNC, after that cycle's start) [s], and the cycles whose feedback missed t_n + T.

        Raises
        ------
        CanConfigError
            Without ``wire_timing``.
        """
        if self.wire is None:
            raise CanConfigError("wire_summary needs a CanServoSystem with wire_timing=True")
        out = self.wire.stats().to_dict()
        cycles = self._cycles_run
        out["measured_load"] = out["busy_s"] / (max(cycles, 1) * self.period_s)
        for name, values in (
            ("sync_latency", self._sync_latency),
            ("feedback_latency", self._feedback_latency),
        ):
            v = np.frombuffer(values, dtype=float) if len(values) else np.zeros(0)
            out[f"{name}_max_s"] = float(v.max()) if v.size else float("nan")
            out[f"{name}_p99_s"] = float(np.percentile(v, 99)) if v.size else float("nan")
        out["late_cycles"] = self.late_cycles
        out["cycles_without_all_feedback"] = cycles - len(self._feedback_latency)
        return out

    def close(self) -> None:
        """Stop threads and release the buses (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for n in self._notifiers:
            n.stop(timeout=1.0)
        self.master_bus.shutdown()
        if self.rack_bus is not None:
            self.rack_bus.shutdown()

    def __enter__(self) -> CanServoSystem:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
