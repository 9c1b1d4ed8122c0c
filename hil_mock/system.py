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
import uuid
from collections.abc import Iterable, Sequence
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from hil_mock.bringup import interpolation_period
from hil_mock.busmodel import BusLoad, bus_load
from hil_mock.cia402 import EMCY_DRIVE_FAULT
from hil_mock.cycle_timing import CycleTiming
from hil_mock.drive import Cia402Drive
from hil_mock.errors import CanConfigError
from hil_mock.events import EventLog
from hil_mock.faults import (
    FAULT_KINDS,
    DriveFaultSchedule,
    FaultInjector,
    FaultRule,
    parse_faults,
)
from hil_mock.link import CanLink
from hil_mock.master import Cia402Master
from hil_mock.od import COUNTS_PER_RAD, TPDO_MAPPING, JointLimits
from hil_mock.wire import BusWire, FrameLog, FrameRecord
from zts_fmu.checks import finite_positive

__all__ = ["CanServoSystem", "COUNTS_PER_RAD", "MASTER_ID"]

MASTER_ID = 127  # the master's node id (its heartbeat is 0x77F)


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
    drive_limits : JointLimits, a sequence of one per axis, or None: the limits the master
        writes to the drives at bring-up (0x607D, 0x607F, 0x60C5), which CSP clamps the
        demand to; None keeps the drives' own (``hil_mock.od.REFERENCE_JOINT``)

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
        drive_limits: JointLimits | Sequence[JointLimits] | None = None,
    ) -> None:
        limits = _limits(axes, drive_limits)
        self.load, self.rules, q0 = _checked(
            axes,
            period_s,
            servo_substeps,
            bitrate,
            fd,
            data_bitrate,
            faults,
            realtime,
            initial_positions,
            velocity_feedforward,
            acceleration_feedforward,
            interface,
            wire_timing,
        )
        self.axes = axes
        self.period_s = float(period_s)
        self.realtime = realtime
        data_rate = self.load.data_bitrate if fd else None
        self.wire = BusWire(bitrate, fd=fd, data_bitrate=data_rate) if wire_timing else None
        self.timing = CycleTiming(self.period_s, axes * len(TPDO_MAPPING), MASTER_ID)
        self.interface = interface
        self.events = EventLog()
        self.injector = FaultInjector(self.rules, seed=seed, events=self.events)
        self.log = FrameLog(bitrate, fd=fd, data_bitrate=data_rate)
        self.channel = channel or f"zts-can-{uuid.uuid4().hex}"
        self.rack_lock = threading.RLock()
        self._closed = False
        self.link = CanLink(
            self.log,
            self.injector,
            MASTER_ID,
            realtime=realtime,
            channel=self.channel,
            interface=interface,
            bus_channel=bus_channel,
            bitrate=bitrate,
            fd=fd,
            data_bitrate=data_bitrate,
            wire=self.wire,
            timing=self.timing,
        )
        self.master_bus, self.rack_bus = self.link.master_bus, self.link.rack_bus
        self.master_net, self.rack_net = self.link.master_net, self.link.rack_net
        here = 0 if interface is not None else axes
        self.drives = _drives(q0[:here], servo_substeps, self.events, realtime, wire_timing)
        self.link.drives = self.drives
        self._drive_faults = DriveFaultSchedule(self.rules, slack_s=1e-12)
        with self.rack_lock:
            for d in self.drives:
                d.attach(self.rack_net, self.link.clock())
        self.master = Cia402Master(
            self.master_net,
            list(range(1, axes + 1)),
            period_s=self.period_s,
            clock=self.link.clock,
            events=self.events,
            heartbeat_ms=heartbeat_ms,
            auto_recover=auto_recover,
            velocity_feedforward=velocity_feedforward,
            acceleration_feedforward=acceleration_feedforward,
            master_id=MASTER_ID,
            max_missed_feedback=10 if realtime else 3,
            joint_limits=limits,
        )
        self.link.pump()

    # ------------------------------------------------------------------ plumbing
    @property
    def t(self) -> float:
        """The run's virtual time [s] (the link's)."""
        return self.link.t

    @t.setter
    def t(self, value: float) -> None:
        self.link.t = value

    def clock(self) -> float:
        """The run's time [s]: the cycle time in virtual mode, wall time since start else."""
        return self.link.clock()

    def release_and_fire(self, t: float) -> None:
        """Put delayed frames due by t [s] on the wire and fire scheduled drive faults."""
        for bus, msg in self.injector.due(t):
            bus.wire(msg, t)
        for rule in self._drive_faults.due(t):
            node = cast(int, rule.node)  # a drive_fault names its node (a required key)
            drive = self.drives[node - 1] if node <= self.axes else None
            if drive is None:
                raise CanConfigError(
                    f"fault drive_fault:node={rule.node}: no such drive (axes 1..{self.axes})"
                )
            with self.rack_lock:
                drive.raise_fault(EMCY_DRIVE_FAULT, t, "injected", cause_s=rule.dur or 0.0)
        self.link.pump()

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
        for rule in self._drive_faults.rules:
            if cast(int, rule.node) > self.axes:  # required for drive faults
                raise CanConfigError(
                    f"fault drive_fault:node={rule.node}: no such drive (axes 1..{self.axes})"
                )
        self.master.bring_up()
        self.link.pump()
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
        self.timing.start(n)
        self.link.auto = False
        try:
            self._cycle(targets_rad, velocities_rad_s, accelerations_rad_s2)
        finally:
            self.link.auto = True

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
        self.link.auto = False
        try:
            self._cycle(targets_rad, velocities_rad_s, accelerations_rad_s2)
        finally:
            self.link.auto = True

    def _counts(self, values: ArrayLike | None) -> dict[int, int] | None:
        """Joint values [rad, rad/s, rad/s^2] in encoder counts, by the drives' node ids."""
        if values is None:
            return None
        joints = cast(Iterable[float], values)  # one value per drive
        return {
            d.node_id: round(x * COUNTS_PER_RAD) for d, x in zip(self.drives, joints, strict=True)
        }

    def _cycle(
        self,
        targets_rad: ArrayLike | None,
        velocities_rad_s: ArrayLike | None,
        accelerations_rad_s2: ArrayLike | None,
    ) -> None:
        self.release_and_fire(self.t)
        targets = self._counts(targets_rad)
        velocities = self._counts(velocities_rad_s)
        accelerations = self._counts(accelerations_rad_s2)
        self.master.send_cycle(targets, velocities, accelerations)
        if self.wire is not None:
            n = self.timing.cycle
            deadline = (n + 1) * self.period_s
            self.wire.run_until(deadline)
            self.t = deadline
            self.timing.deadline(n)
            for d in self.drives:
                d.tick(deadline)
            self.master.end_cycle(deadline)
            return
        self.link.pump()
        t = self.clock()
        for d in self.drives:
            d.tick(t)
        self.link.pump()
        self.master.end_cycle(self.clock())
        self.link.pump()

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

    def faulted(self) -> dict[str, int]:
        """The drives in FAULT (or FAULT REACTION ACTIVE) at the end, node id -> error code
        0x603F (drives elsewhere: as the master saw them last, read back at the release)."""
        if self.rack_bus is None:
            return {str(nid): code for nid, code in self.master.faulted().items()}
        return {
            str(d.node_id): d.error_code
            for d in self.drives
            if d.state in ("FAULT", "FAULT REACTION ACTIVE")
        }

    def summary(self) -> dict:
        """Run figures: cycles, lost frames, late feedback, bus load, events, final states
        and the drives that ended in FAULT ("faulted": node id -> error code)."""
        return {
            "rate_hz": 1.0 / self.period_s,
            "cycles": self.master.cycles,
            "lost_frames": self.lost_frames(),
            "late_feedback": self.master.late_feedback,
            "duplicate_feedback": self.master.duplicate_feedback,
            # targets a drive refused to latch (stale, outside 0x1007)
            "discarded_rpdo": sum(sum(d.discarded_rpdo.values()) for d in self.drives),
            "emcy": self.master.emcy_count,
            "bus_load": self.load.to_dict(),
            "wire": None if self.wire is None else self.wire_summary(),
            "frames": len(self.log),
            "faults_injected": self.injector.summary(),
            "events": self.events.as_list(),
            "final_states": self.final_states(),
            "faulted": self.faulted(),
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
        out.update(self.timing.summary(out["busy_s"]))
        return out

    def close(self) -> None:
        """Stop threads and release the buses (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self.link.close()

    def __enter__(self) -> CanServoSystem:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _checked(
    axes: int,
    period_s: float,
    servo_substeps: int,
    bitrate: float,
    fd: bool,
    data_bitrate: float | None,
    faults: str | list[FaultRule] | None,
    realtime: bool,
    initial_positions: Sequence[float] | None,
    velocity_feedforward: bool,
    acceleration_feedforward: bool,
    interface: str | None,
    wire_timing: bool,
) -> tuple[BusLoad, list[FaultRule], list[float]]:
    """``CanServoSystem``'s parameters checked, before any bus exists: the bus load, the
    fault rules and the initial positions [rad]."""
    if not isinstance(axes, int) or isinstance(axes, bool) or not 1 <= axes <= 126:
        raise CanConfigError(f"axes must be an integer in 1..126, got {axes!r}")
    finite_positive(period_s, "cycle period", CanConfigError, "s")
    if not isinstance(servo_substeps, int) or servo_substeps < 1:
        raise CanConfigError(f"servo_substeps must be an integer >= 1, got {servo_substeps!r}")
    interpolation_period(period_s)  # fail before any bus exists if 0x60C2 cannot hold it
    load = bus_load(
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
    rules = parse_faults(faults) if isinstance(faults, str) or faults is None else list(faults)
    q0 = [0.0] * axes if initial_positions is None else [float(x) for x in initial_positions]
    if len(q0) != axes:
        raise CanConfigError(f"initial_positions has {len(q0)} entries, expected {axes}")
    if interface is not None and any(FAULT_KINDS[r.kind].scope == "drive" for r in rules):
        raise CanConfigError(
            f"drive_fault: the drives on {interface!r} are not in this process "
            "(give the fault to the drives' process)"
        )
    return load, rules, q0


def _limits(
    axes: int, drive_limits: JointLimits | Sequence[JointLimits] | None
) -> dict[int, JointLimits]:
    """The joint limits by node id (1..axes), each checked (``JointLimits.counts``)."""
    if drive_limits is None:
        return {}
    if isinstance(drive_limits, JointLimits):
        per_axis = [drive_limits] * axes if isinstance(axes, int) else []
    else:
        per_axis = [JointLimits(*x) for x in drive_limits]
        if len(per_axis) != axes:
            raise CanConfigError(f"drive_limits has {len(per_axis)} entries, expected {axes}")
    for limits in per_axis:
        limits.counts()  # a bad value fails before any bus exists
    return {i + 1: x for i, x in enumerate(per_axis)}


def _drives(
    q0: Sequence[float],
    servo_substeps: int,
    events: EventLog,
    realtime: bool,
    wire_timing: bool,
) -> list[Cia402Drive]:
    """The drives (node ids 1.., at the initial positions ``q0`` [rad]), supervising SYNC
    as the run's clock needs."""
    return [
        Cia402Drive(
            i + 1,
            servo_substeps=servo_substeps,
            initial_position_counts=round(q * COUNTS_PER_RAD),
            events=events,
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
        for i, q in enumerate(q0)
    ]
