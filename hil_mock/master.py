"""The controller-side CANopen master: bring-up, the CSP cycle, supervision, fault handling.

Bring-up (``hil_mock.bringup``, all by SDO, canopen's client): the communication
configuration and the PDO mapping of ``hil_mock.od``, CSP, NMT start, then the CiA 402
shutdown / switch on / enable operation sequence with the target set to the actual
position, so that enabling does not move the axis.

Per cycle: one RPDO per drive (controlword, target in encoder counts and the counter of the
SYNC it is for), SYNC, the TPDOs
collected until a timeout. After each cycle the master checks feedback (a TPDO missing at
the deadline is late feedback; one never arriving is lost), heartbeats, EMCY and the
drives' states. On any fault it quick-stops every axis (CiA 402 transition 11), waits for
all to stand still, resets faults (controlword bit 7, rising edge), re-enables and holds
the position it stopped at (the drives' demand, known from position actual value plus
following error): the interrupted motion is not resumed. Every state change,
fault and reaction is an event.
"""

from __future__ import annotations

import contextlib
import struct
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from functools import partial
from typing import Any, cast

import canopen

from hil_mock.bringup import (
    SYNC_COUNTER_OVERFLOW,
    PdoHandle,
    configure_drive,
    decode_state,
    enable_operation,
    hold_at_actual,
    interpolation_period,
    select_csp,
)
from hil_mock.errors import BringUpError, CanConfigError
from hil_mock.events import EventLog
from hil_mock.od import TPDO_MAPPING, JointLimits, build_od
from hil_mock.recovery import Recovery

__all__ = ["Cia402Master"]

SDO_TIMEOUT_S = 2.0  # [s] the SDO client's wait for an answer


def _load(
    pdo: Any, packer: struct.Struct | None, variables: tuple[Any, ...], values: tuple[int, ...]
) -> None:
    """Put ``values`` into the PDO map's data, in place, as setting each variable's raw
    would (a frame held back by fault injection shares that bytearray, as before)."""
    if packer is not None and isinstance(pdo.data, bytearray) and len(pdo.data) == packer.size:
        try:
            pdo.data[:] = packer.pack(*values)
            return
        except struct.error:
            pass  # out of range: canopen's encoder says so
    for var, value in zip(variables, values, strict=True):
        var.raw = value


@contextlib.contextmanager
def _sdo_errors(nid: int, what: str) -> Iterator[None]:
    """canopen's SDO errors of bring-up as one BringUpError naming the node."""
    try:
        yield
    except canopen.SdoCommunicationError as exc:
        raise BringUpError(
            f"node {nid}: no answer to SDO while {what} ({exc}): no drive with node id "
            f"{nid} on this bus, or it is not running"
        ) from None
    except canopen.SdoAbortedError as exc:
        raise BringUpError(f"node {nid}: SDO aborted while {what}: {exc}") from None


class _Release:
    """How a run ends: the drives left at rest and their states read back
    (``Cia402Master``'s; apart only to keep the class readable)."""

    # what Cia402Master gives the methods below
    network: canopen.Network
    ids: list[int]
    master_id: int
    nodes: dict[int, canopen.RemoteNode]
    clock: Callable[[], float]
    events: EventLog
    lock: threading.Lock
    recovery: Recovery
    state: dict[int, str]
    error_code: dict[int, int]
    send_cycle: Callable[[], None]

    def release(self) -> None:
        """End of a run: every drive to READY TO SWITCH ON (shutdown, applied at one last
        SYNC), NMT PRE-OPERATIONAL and the heartbeat consumer 0x1016 off, so no drive
        supervises a SYNC or a heartbeat that stops coming; then each drive's state read
        back (``release_cycle``, then ``finish_release``)."""
        self.release_cycle()
        self.finish_release()

    def release_cycle(self) -> None:
        """The release's one cycle: shutdown to every drive, applied at its SYNC (after it
        no drive is in OPERATION ENABLED, so none supervises SYNC any more). Sent in the
        caller's thread: a real-time run sends it at the next deadline, at the cycle's
        priority."""
        with self.lock:
            self.recovery.release()
        self.send_cycle()

    def finish_release(self) -> None:
        """After ``release_cycle``: NMT PRE-OPERATIONAL, heartbeat consumer 0x1016 off, and
        every drive's CiA 402 state and error code read back by SDO into ``state`` and
        ``error_code`` (an SDO that fails is a "release_failed" event; the state stays what
        the TPDOs said). Needs the SDO answers delivered (a Notifier, or the virtual bus)."""
        self.network.nmt.send_command(0x80)
        heartbeat = 0x700 + self.master_id
        for nid in self.ids:
            # the master's heartbeat ends with it: stop the drives consuming it, every one
            # before any state is read, and a heartbeat before each SDO (on a loaded host
            # an SDO round trip can take a good part of the consumer's timeout: the last
            # drives would time out on the master's silence, 0x8130, while it reads states)
            self.network.send_message(heartbeat, bytes([0x05]))
            try:
                self.nodes[nid].sdo[0x1016][1].raw = 0
            except (canopen.SdoCommunicationError, canopen.SdoAbortedError) as exc:
                self.events.record(self.clock(), nid, "release_failed", f"SDO: {exc}")
        for nid in self.ids:
            sdo = self.nodes[nid].sdo
            try:
                state = decode_state(sdo[0x6041].raw)
                code = sdo[0x603F].raw if state in ("FAULT", "FAULT REACTION ACTIVE") else 0
            except (canopen.SdoCommunicationError, canopen.SdoAbortedError) as exc:
                self.events.record(self.clock(), nid, "release_failed", f"SDO: {exc}")
                continue
            with self.lock:
                if state != self.state[nid]:
                    self.events.record(self.clock(), nid, "state", f"{self.state[nid]} -> {state}")
                self.state[nid] = state
                self.error_code[nid] = code
        self.events.record(
            self.clock(), 0, "nmt", "shutdown, PRE-OPERATIONAL, heartbeat consumer off (all)"
        )

    def faulted(self) -> dict[int, int]:
        """The drives the master last saw in FAULT (or FAULT REACTION ACTIVE), node id ->
        error code 0x603F (0 where not read)."""
        with self.lock:
            return {
                nid: self.error_code.get(nid, 0)
                for nid in self.ids
                if self.state[nid] in ("FAULT", "FAULT REACTION ACTIVE")
            }


class Cia402Master(_Release):
    """Master of ``node_ids`` on a canopen Network.

    Parameters
    ----------
    network : canopen.Network whose bus is already set
    node_ids : sequence of int, the drives, in the fixed order frames are sent
    period_s : float > 0, SYNC period [s]
    clock : callable returning the run's time [s]
    events : EventLog
    master_id : int, node id of the master's own heartbeat (CiA 301 allows 1..127)
    heartbeat_ms : int > 0, heartbeat period of drives and master [ms]
    heartbeat_timeout_factor : float > 1, consumer timeout in heartbeat periods
    max_missed_feedback : int >= 1, consecutive cycles without a drive's TPDOs before the
        master treats the drive as lost and stops all axes
    auto_recover : bool, after a stop reset faults and re-enable holding position
    velocity_feedforward : bool, also send the velocity offset 0x60B1 (RPDO2) each cycle
    acceleration_feedforward : bool, RPDO2 also carries the acceleration offset 0x2001
        (needs velocity_feedforward)
    joint_limits : mapping node id -> JointLimits, or None: the limits written to each
        drive at bring-up (0x607D, 0x607F, 0x60C5); a drive not named keeps its own
    """

    def __init__(
        self,
        network: canopen.Network,
        node_ids: Iterable[int],
        *,
        period_s: float,
        clock: Callable[[], float],
        events: EventLog,
        master_id: int = 127,
        heartbeat_ms: int = 100,
        heartbeat_timeout_factor: float = 2.5,
        max_missed_feedback: int = 3,
        auto_recover: bool = True,
        velocity_feedforward: bool = False,
        acceleration_feedforward: bool = False,
        joint_limits: Mapping[int, JointLimits] | None = None,
    ) -> None:
        if acceleration_feedforward and not velocity_feedforward:
            raise CanConfigError(
                "acceleration_feedforward=True needs velocity_feedforward=True: both offsets "
                "travel in RPDO2"
            )
        self.velocity_feedforward = velocity_feedforward
        self.acceleration_feedforward = acceleration_feedforward
        self.network = network
        self.ids = list(node_ids)
        self.joint_limits = dict(joint_limits or {})
        self.period_s = float(period_s)
        self.ip_value, self.ip_index = interpolation_period(self.period_s)
        self.clock = clock
        self.events = events
        self.master_id = master_id
        self.heartbeat_ms = int(heartbeat_ms)
        self.hb_timeout_s = heartbeat_timeout_factor * heartbeat_ms * 1e-3
        self.max_missed_feedback = int(max_missed_feedback)
        self.recovery = Recovery(self.ids, events, auto_recover)
        self.lock = threading.Lock()
        self.nodes: dict[int, canopen.RemoteNode] = {}
        self.state = {nid: "UNKNOWN" for nid in self.ids}
        self.statusword = {nid: 0 for nid in self.ids}
        self.position = {nid: 0 for nid in self.ids}  # counts
        self.velocity = {nid: 0 for nid in self.ids}  # counts/s
        self.following_error = {nid: 0 for nid in self.ids}  # counts
        self.error_code = {nid: 0 for nid in self.ids}  # 0x603F as read at the release
        self._got: dict[tuple[int, int], int] = {}
        self._outstanding: dict[tuple[int, int], int] = {}
        self._consecutive_missing = {nid: 0 for nid in self.ids}
        self._lost_node = {nid: False for nid in self.ids}
        self._last_hb: dict[int, float | None] = {nid: None for nid in self.ids}
        self._hb_lost = {nid: False for nid in self.ids}
        self._next_hb: float | None = None
        self._n_got = 0
        self._tpdo_vars: dict[tuple[int, int], tuple] = {}
        self._tpdo_struct: dict[tuple[int, int], struct.Struct | None] = {}
        self._rpdo_vars: dict[int, PdoHandle] = {}
        self._ff_vars: dict[int, PdoHandle] = {}
        self._sync_count = 0
        self.late_feedback = 0
        self.arrivals: dict[tuple[int, int], int] = {}  # every TPDO received, per stream
        self.duplicate_feedback = 0
        self.emcy_count = 0
        self.cycles = 0
        self.feedback_event = threading.Event()
        # perf_counter [s] of the last SYNC sent and of the last TPDO of its cycle (None
        # until all are in): SYNC-to-all-feedback latency in real time
        self.sync_sent_t = 0.0
        self.feedback_t: float | None = None
        self._streams = [(nid, k) for nid in self.ids for k in range(len(TPDO_MAPPING))]
        # subscribe last: in real time a notifier thread may call back at once
        for nid in self.ids:
            node = network.add_node(nid, build_od(nid))
            # a drive in another process on a loaded host may answer later than canopen's
            # 0.3 s (on the virtual bus here the answer comes before the wait begins)
            node.sdo.RESPONSE_TIMEOUT = max(node.sdo.RESPONSE_TIMEOUT, SDO_TIMEOUT_S)
            self.nodes[nid] = node
            node.emcy.add_callback(partial(self._on_emcy, nid))
            network.subscribe(0x700 + nid, self._on_heartbeat)

    # ------------------------------------------------------------------ callbacks
    def _on_emcy(self, nid: int, entry: Any) -> None:
        t = self.clock()
        with self.lock:
            if entry.code == 0:
                self.events.record(t, nid, "emcy", "error reset")
                return
            self.emcy_count += 1
            self.error_code[nid] = entry.code
            self.events.record(
                t,
                nid,
                "emcy",
                f"0x{entry.code:04X} {entry.get_desc()}, register 0x{entry.register:02X}",
            )
            self._stop_all(t, f"EMCY 0x{entry.code:04X} from node {nid}")

    def _on_heartbeat(self, can_id: int, data: bytes | bytearray, timestamp: float) -> None:
        nid = can_id - 0x700
        t = self.clock()
        with self.lock:
            self._last_hb[nid] = t
            if self._hb_lost[nid]:
                self._hb_lost[nid] = False
                self.events.record(t, nid, "heartbeat_resumed", f"NMT state byte {data[0]}")

    def _on_tpdo_frame(
        self,
        nid: int,
        k: int,
        pdo_map: Any,
        can_id: int,
        data: bytes | bytearray,
        timestamp: float,
    ) -> None:
        pdo_map.data = data
        pdo_map.timestamp = timestamp
        self._on_tpdo(nid, k, pdo_map)

    def _on_tpdo(self, nid: int, k: int, pdo_map: Any) -> None:
        with self.lock:
            key = (nid, k)
            self.arrivals[key] = self.arrivals.get(key, 0) + 1
            if self._got.get(key, 0):
                if self._outstanding.get(key, 0) > 0:
                    self._outstanding[key] -= 1  # arrived, but after its cycle's deadline
                else:
                    self.duplicate_feedback += 1
                    return
            if not self._got.get(key, 0):
                self._n_got += 1
            self._got[key] = self._got.get(key, 0) + 1
            packer = self._tpdo_struct[key]
            data = pdo_map.data
            if packer is not None and len(data) == packer.size:
                a, b = packer.unpack(data)
            else:
                a, b = (var.raw for var in self._tpdo_vars[key])
            if k == 0:
                sw = a
                self.statusword[nid] = sw
                self.position[nid] = b
                new = decode_state(sw)
                if new != self.state[nid]:
                    self.events.record(self.clock(), nid, "state", f"{self.state[nid]} -> {new}")
                    self.state[nid] = new
            else:
                self.velocity[nid] = a
                self.following_error[nid] = b
            if self._n_got == len(self._streams):
                self.feedback_t = time.perf_counter()
                self.feedback_event.set()

    # ------------------------------------------------------------------ bring-up
    def _configure(self, nid: int) -> None:
        node = self.nodes[nid]
        pdos = configure_drive(
            node,
            heartbeat_ms=self.heartbeat_ms,
            consumer_heartbeat=(self.master_id << 16) | round(self.hb_timeout_s * 1e3),
            cycle_period_us=round(self.period_s * 1e6),
            interpolation=(self.ip_value, self.ip_index),
            velocity_feedforward=self.velocity_feedforward,
            acceleration_feedforward=self.acceleration_feedforward,
            limits=self.joint_limits.get(nid),
        )
        for k, tpdo in enumerate(pdos.tpdos):
            pdo = tpdo.pdo
            self._tpdo_vars[(nid, k)] = tpdo.variables
            self._tpdo_struct[(nid, k)] = tpdo.packer
            # the frame straight to the master: canopen's PdoMap.on_message (a condition
            # variable notified for every frame, then the callbacks) costs more than the
            # master's own handling; the map's data is still set, as it would set it
            if pdo.on_message in self.network.subscribers.get(pdo.cob_id, ()):
                self.network.unsubscribe(pdo.cob_id, pdo.on_message)
            self.network.subscribe(pdo.cob_id, partial(self._on_tpdo_frame, nid, k, pdo))
        self._rpdo_vars[nid] = pdos.rpdo
        self._ff_vars[nid] = pdos.feedforward
        select_csp(node)

    def bring_up(self) -> None:
        """Configure every drive, start NMT and enable all axes in CSP.

        Raises
        ------
        BringUpError
            Naming the node and the state it stopped in, or the SDO it got no answer to
            (no drive with that node id on the bus) or that it aborted.
        """
        for nid in self.ids:
            with _sdo_errors(nid, "configuring"):
                self._configure(nid)
            self.events.record(self.clock(), nid, "configured", "PDO mapping, 0x60C2, CSP")
        self.network.nmt.send_command(0x01)  # NMT start, all nodes
        self.events.record(self.clock(), 0, "nmt", "start remote node (all)")
        for nid in self.ids:
            node = self.nodes[nid]
            with _sdo_errors(nid, "enabling"):
                actual = hold_at_actual(node)
                self.recovery.hold[nid] = actual
                self.position[nid] = actual
                state = enable_operation(node)
            with self.lock:
                self.events.record(self.clock(), nid, "state", f"{self.state[nid]} -> {state}")
                self.state[nid] = state
                self._last_hb[nid] = self.clock()
        self.recovery.mode = "run"
        self._next_hb = self.clock()
        with self.lock:
            self._got = {}
            self._n_got = 0
            self.feedback_event.clear()

    # ------------------------------------------------------------------ the cycle
    def send_cycle(
        self,
        targets_counts: Mapping[int, int] | None = None,
        velocities_counts_s: Mapping[int, int] | None = None,
        accelerations_counts_s2: Mapping[int, int] | None = None,
    ) -> None:
        """Send every drive its RPDO (controlword, target [counts]) and then SYNC.

        Parameters
        ----------
        targets_counts : mapping node id -> int, or None to hold; used only while the
            master runs normally (after a fault it holds where the axes stopped)
        velocities_counts_s : mapping node id -> int or None, velocity offsets [counts/s]
            sent in RPDO2 when the master runs with velocity feedforward (0 when holding)
        accelerations_counts_s2 : mapping node id -> int or None, acceleration offsets
            [counts/s^2], sent with acceleration feedforward (0 when holding)
        """
        with self.lock:
            recovery = self.recovery
            cws = dict(recovery.controlword)
            run = recovery.mode == "run"
            targets = {
                nid: int(targets_counts[nid])
                if run and targets_counts is not None
                else recovery.hold[nid]
                for nid in self.ids
            }
            if run:
                recovery.hold.update(targets)
            feed = run and velocities_counts_s is not None
            feed_acc = run and accelerations_counts_s2 is not None
        # the counter of the SYNC that follows: the drive latches the target at that SYNC
        # only, so a late frame cannot pass for a current one
        tag = self._sync_count % SYNC_COUNTER_OVERFLOW + 1
        vel_ff = cast(Mapping[int, int], velocities_counts_s)  # read only where feed
        acc_ff = cast(Mapping[int, int], accelerations_counts_s2)  # only where feed_acc
        for nid in self.ids:
            pdo, packer, variables = self._rpdo_vars[nid]
            _load(pdo, packer, variables, (cws[nid], targets[nid], tag))
            pdo.transmit()
            if self.velocity_feedforward:
                ff, packer, variables = self._ff_vars[nid]
                values: tuple[int, ...] = (int(vel_ff[nid]) if feed else 0,)
                if len(variables) > 1:
                    values += (int(acc_ff[nid]) if feed_acc else 0,)
                _load(ff, packer, variables, values)
                ff.transmit()
        self._sync_count = tag
        self.feedback_t = None
        self.sync_sent_t = time.perf_counter()
        self.network.sync.transmit(self._sync_count)

    def end_cycle(self, t: float) -> None:
        """Supervise after the feedback deadline at t [s]; decide the next controlwords."""
        with self.lock:
            self.cycles += 1
            for nid in self.ids:
                missing = [k for k in range(len(TPDO_MAPPING)) if not self._got.get((nid, k), 0)]
                for k in missing:
                    self._outstanding[(nid, k)] = self._outstanding.get((nid, k), 0) + 1
                if missing:
                    self.late_feedback += 1
                    self._consecutive_missing[nid] += 1
                    if (
                        self._consecutive_missing[nid] >= self.max_missed_feedback
                        and not self._lost_node[nid]
                    ):
                        self._lost_node[nid] = True
                        self.events.record(
                            t,
                            nid,
                            "feedback_lost",
                            f"no TPDO for {self.max_missed_feedback} cycles",
                        )
                        self._stop_all(t, f"feedback lost from node {nid}")
                else:
                    if self._lost_node[nid]:
                        self.events.record(t, nid, "feedback_resumed", "TPDOs back")
                    self._lost_node[nid] = False
                    self._consecutive_missing[nid] = 0
                last = self._last_hb[nid]
                if last is not None and not self._hb_lost[nid] and t - last > self.hb_timeout_s:
                    self._hb_lost[nid] = True
                    self.events.record(
                        t, nid, "heartbeat_lost", f"no heartbeat for {1e3 * (t - last):.0f} ms"
                    )
                    self._stop_all(t, f"heartbeat lost from node {nid}")
            if self.recovery.mode == "run":
                bad = [nid for nid in self.ids if self.state[nid] != "OPERATION ENABLED"]
                if bad:
                    self._stop_all(
                        t, f"node {bad[0]} left OPERATION ENABLED ({self.state[bad[0]]})"
                    )
            self.recovery.advance(t, self.state, self._reachable, self._demand)
            # frames from now on count for the next cycle (late ones fill their gap there)
            self._got = {}
            self._n_got = 0
            self.feedback_event.clear()
            next_hb = self._next_hb
            send_hb = next_hb is not None and t >= next_hb - 1e-9
            if next_hb is not None and send_hb:
                self._next_hb = next_hb + self.heartbeat_ms * 1e-3
        if send_hb:
            self.network.send_message(0x700 + self.master_id, bytes([0x05]))

    def _stop_all(self, t: float, reason: str) -> None:
        self.recovery.stop_all(t, reason, self._demand)

    def _demand(self, nid: int) -> int:
        """The drive's position demand [counts]: actual position + following error (TPDOs)."""
        return self.position[nid] + self.following_error[nid]

    def _reachable(self, nid: int) -> bool:
        return not self._lost_node[nid] and not self._hb_lost[nid]

    # ------------------------------------------------------------------ figures
    def absorb_late_feedback(self) -> None:
        """After the last cycle: TPDOs that arrived since its deadline were late, not lost."""
        with self.lock:
            for key, count in self._got.items():
                if count and self._outstanding.get(key, 0) > 0:
                    self._outstanding[key] -= 1

    def feedback_shortfall(self) -> int:
        """TPDOs never received: per stream, cycles run less TPDOs received (at least 0).

        Exact once the bus is quiet, however late the frames came (real time); an injected
        duplicate makes up for a lost frame here, so with duplicate faults use
        ``lost_feedback_frames``.
        """
        with self.lock:
            return sum(max(0, self.cycles - self.arrivals.get(key, 0)) for key in self._streams)

    def lost_feedback_frames(self) -> int:
        """TPDOs that missed their deadline and never arrived afterwards."""
        with self.lock:
            return sum(self._outstanding.values())
