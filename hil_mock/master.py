"""The controller-side CANopen master: bring-up, the CSP cycle, supervision, fault handling.

Bring-up (all by SDO, canopen's client): heartbeat producer 0x1017 and consumer 0x1016,
communication cycle period 0x1006 and interpolation period 0x60C2, the PDO mapping of
``hil_mock.od`` (canopen's PdoMap.save), mode of operation 0x6060 = 8 (CSP), NMT start,
then the CiA 402 shutdown / switch on / enable operation sequence with the target set to
the actual position, so that enabling does not move the axis.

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

import struct
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from functools import partial
from typing import cast

import canopen
from canopen.profiles.p402 import State402

from hil_mock.errors import BringUpError, CanConfigError
from hil_mock.events import EventLog
from hil_mock.od import (
    ACCELERATION_OFFSET,
    DEVICE_TYPE,
    FEEDFORWARD_RPDO,
    MODE_CSP,
    RPDO_MAPPING,
    TARGET_SYNC_COUNTER,
    TPDO_MAPPING,
    build_od,
)

__all__ = ["Cia402Master", "decode_state", "interpolation_period"]

# canopen's CiA 402 controlword codes (its CW_SWITCH_ON_DISABLED is the fault reset bit)
CW_QUICK_STOP = State402.CW_QUICK_STOP
CW_SHUTDOWN = State402.CW_SHUTDOWN
CW_SWITCH_ON = State402.CW_SWITCH_ON
CW_ENABLE = State402.CW_OPERATION_ENABLED
CW_DISABLE_VOLTAGE = State402.CW_DISABLE_VOLTAGE
CW_FAULT_RESET = State402.CW_SWITCH_ON_DISABLED
SDO_TIMEOUT_S = 2.0  # [s] the SDO client's wait for an answer
SYNC_COUNTER_OVERFLOW = 240  # SYNC carries a counter 1..240 (CiA 301, 0x1019)
_STILL = ("SWITCH ON DISABLED", "READY TO SWITCH ON", "SWITCHED ON", "FAULT")


def _pdo_struct(pdo) -> struct.Struct | None:
    """A struct packing a PDO map's variables in order, None if any is not byte-aligned.

    canopen's per-variable ``raw`` access encodes, logs and scans the map for every value;
    the cycle packs and unpacks whole PDOs with this instead (the same bytes).
    """
    fmt, offset = "<", 0
    for var in pdo.map:
        od = var.od
        if var.offset != offset or var.length % 8 or od.data_type not in od.STRUCT_TYPES:
            return None
        code = od.STRUCT_TYPES[od.data_type]
        if code.size * 8 != var.length:
            return None
        fmt += code.format[-1]
        offset += var.length
    return struct.Struct(fmt)


def _load(pdo, packer, variables, values) -> None:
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


def decode_state(statusword: int) -> str:
    """CiA 402 state of a statusword, by canopen's State402 table."""
    state = _DECODED.get(statusword)
    if state is None:
        state = "UNKNOWN"
        for name, (mask, value) in State402.SW_MASK.items():
            if statusword & mask == value:
                state = name
                break
        if len(_DECODED) < 1 << 16:  # a statusword has 16 bits: the table stays small
            _DECODED[statusword] = state
    return state


_DECODED: dict[int, str] = {}  # statusword -> state, filled as statuswords arrive


def interpolation_period(period_s: float) -> tuple[int, int]:
    """0x60C2 (value, index) with value * 10^index = period_s exactly, value <= 255.

    Raises
    ------
    CanConfigError
        If the period is not representable (e.g. 1/3 ms) or not in 1 us .. 255 s.
    """
    for index in range(2, -7, -1):  # the coarsest unit first: 1 ms is (1, -3)
        value = period_s / 10.0**index
        if round(value) <= 255 and abs(value - round(value)) < 1e-6 * max(1.0, value):
            if round(value) >= 1:
                return round(value), index
    raise CanConfigError(
        f"cycle period {period_s!r} s cannot be written to 0x60C2 as value * 10^index "
        "with value 1..255"
    )


class Cia402Master:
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
        self.period_s = float(period_s)
        self.ip_value, self.ip_index = interpolation_period(self.period_s)
        self.clock = clock
        self.events = events
        self.master_id = master_id
        self.heartbeat_ms = int(heartbeat_ms)
        self.hb_timeout_s = heartbeat_timeout_factor * heartbeat_ms * 1e-3
        self.max_missed_feedback = int(max_missed_feedback)
        self.auto_recover = auto_recover
        self.lock = threading.Lock()
        self.nodes: dict[int, canopen.RemoteNode] = {}
        self.state = {nid: "UNKNOWN" for nid in self.ids}
        self.statusword = {nid: 0 for nid in self.ids}
        self.position = {nid: 0 for nid in self.ids}  # counts
        self.velocity = {nid: 0 for nid in self.ids}  # counts/s
        self.following_error = {nid: 0 for nid in self.ids}  # counts
        self.hold = {nid: 0 for nid in self.ids}
        self._cw = {nid: CW_ENABLE for nid in self.ids}
        self._got: dict[tuple[int, int], int] = {}
        self._outstanding: dict[tuple[int, int], int] = {}
        self._consecutive_missing = {nid: 0 for nid in self.ids}
        self._lost_node = {nid: False for nid in self.ids}
        self._last_hb: dict[int, float | None] = {nid: None for nid in self.ids}
        self._hb_lost = {nid: False for nid in self.ids}
        self._next_hb: float | None = None
        self.mode = "idle"
        self._n_got = 0
        self._tpdo_vars: dict[tuple[int, int], tuple] = {}
        self._tpdo_struct: dict[tuple[int, int], struct.Struct | None] = {}
        self._rpdo_vars: dict[int, tuple] = {}
        self._ff_vars: dict[int, tuple] = {}
        self._sync_count = 0
        self._reset_sent: set[int] = set()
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
    def _on_emcy(self, nid: int, entry) -> None:
        t = self.clock()
        with self.lock:
            if entry.code == 0:
                self.events.record(t, nid, "emcy", "error reset")
                return
            self.emcy_count += 1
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

    def _on_tpdo_frame(self, nid: int, k: int, pdo_map, can_id: int, data, timestamp) -> None:
        pdo_map.data = data
        pdo_map.timestamp = timestamp
        self._on_tpdo(nid, k, pdo_map)

    def _on_tpdo(self, nid: int, k: int, pdo_map) -> None:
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
        sdo = node.sdo
        device_type = sdo[0x1000].raw
        if device_type != DEVICE_TYPE:
            raise BringUpError(
                f"node {nid}: device type 0x{device_type:08X} is not a CiA 402 servo drive"
            )
        if not sdo[0x6502].raw & (1 << 7):
            raise BringUpError(f"node {nid}: supported drive modes 0x6502 lack CSP (bit 7)")
        sdo[0x1017].raw = self.heartbeat_ms
        sdo[0x1016][1].raw = (self.master_id << 16) | round(self.hb_timeout_s * 1e3)
        sdo[0x1006].raw = round(self.period_s * 1e6)
        sdo[0x1019].raw = SYNC_COUNTER_OVERFLOW
        sdo[0x60C2][1].raw = self.ip_value
        sdo[0x60C2][2].raw = self.ip_index
        node.rpdo.read()
        node.tpdo.read()
        rpdos = RPDO_MAPPING + [FEEDFORWARD_RPDO]
        for maps, table in ((node.rpdo, rpdos), (node.tpdo, TPDO_MAPPING)):
            for number, base, entries in table:
                pdo = maps[number]
                pdo.clear()
                optional = (number, base, entries) == FEEDFORWARD_RPDO
                if optional and self.acceleration_feedforward:
                    entries = entries + [ACCELERATION_OFFSET]
                for index, subindex, _ in entries:
                    pdo.add_variable(index, subindex)
                pdo.trans_type = 1  # synchronous, every SYNC
                pdo.enabled = self.velocity_feedforward if optional else True
            maps.save()
        for k, (number, _, entries) in enumerate(TPDO_MAPPING):
            pdo = node.tpdo[number]
            # the two mapped variables of each TPDO, looked up once (lookups scan the map)
            self._tpdo_vars[(nid, k)] = tuple(pdo[index] for index, _, _ in entries)
            self._tpdo_struct[(nid, k)] = _pdo_struct(pdo)
            # the frame straight to the master: canopen's PdoMap.on_message (a condition
            # variable notified for every frame, then the callbacks) costs more than the
            # master's own handling; the map's data is still set, as it would set it
            if pdo.on_message in self.network.subscribers.get(pdo.cob_id, ()):
                self.network.unsubscribe(pdo.cob_id, pdo.on_message)
            self.network.subscribe(pdo.cob_id, partial(self._on_tpdo_frame, nid, k, pdo))
        rpdo = node.rpdo[RPDO_MAPPING[0][0]]
        self._rpdo_vars[nid] = (
            rpdo,
            _pdo_struct(rpdo),
            (rpdo[0x6040], rpdo[0x607A], rpdo[TARGET_SYNC_COUNTER[0]]),
        )
        ff = node.rpdo[FEEDFORWARD_RPDO[0]]
        ff_vars: tuple = (ff[0x60B1],)
        if self.acceleration_feedforward:
            ff_vars += (ff[ACCELERATION_OFFSET[0]],)
        self._ff_vars[nid] = (ff, _pdo_struct(ff), ff_vars)
        sdo[0x6060].raw = MODE_CSP
        if sdo[0x6061].raw != MODE_CSP:
            raise BringUpError(f"node {nid}: modes of operation display is not CSP (8)")

    def bring_up(self) -> None:
        """Configure every drive, start NMT and enable all axes in CSP.

        Raises
        ------
        BringUpError
            Naming the node and the state it stopped in.
        """
        for nid in self.ids:
            self._configure(nid)
            self.events.record(self.clock(), nid, "configured", "PDO mapping, 0x60C2, CSP")
        self.network.nmt.send_command(0x01)  # NMT start, all nodes
        self.events.record(self.clock(), 0, "nmt", "start remote node (all)")
        for nid in self.ids:
            sdo = self.nodes[nid].sdo
            actual = sdo[0x6064].raw
            sdo[0x607A].raw = actual
            self.hold[nid] = actual
            self.position[nid] = actual
            for cw, expected in (
                (CW_SHUTDOWN, "READY TO SWITCH ON"),
                (CW_SWITCH_ON, "SWITCHED ON"),
                (CW_ENABLE, "OPERATION ENABLED"),
            ):
                sdo[0x6040].raw = cw
                state = decode_state(sdo[0x6041].raw)
                if state != expected:
                    raise BringUpError(
                        f"node {nid}: controlword 0x{cw:04X} gave {state}, expected {expected}"
                    )
            with self.lock:
                self.events.record(self.clock(), nid, "state", f"{self.state[nid]} -> {state}")
                self.state[nid] = state
                self._last_hb[nid] = self.clock()
        self.mode = "run"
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
            cws = dict(self._cw)
            run = self.mode == "run"
            targets = {
                nid: int(targets_counts[nid])
                if run and targets_counts is not None
                else self.hold[nid]
                for nid in self.ids
            }
            if run:
                self.hold.update(targets)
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
            if self.mode == "run":
                bad = [nid for nid in self.ids if self.state[nid] != "OPERATION ENABLED"]
                if bad:
                    self._stop_all(
                        t, f"node {bad[0]} left OPERATION ENABLED ({self.state[bad[0]]})"
                    )
            self._advance_recovery(t)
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

    def release(self) -> None:
        """End of a run: every drive to READY TO SWITCH ON (shutdown, applied at one last
        SYNC), NMT PRE-OPERATIONAL and the heartbeat consumer 0x1016 off, so no drive
        supervises a SYNC or a heartbeat that stops coming."""
        with self.lock:
            self.mode = "released"
            for nid in self.ids:
                self._cw[nid] = CW_SHUTDOWN
        self.send_cycle()
        self.network.nmt.send_command(0x80)
        for nid in self.ids:
            # the master's heartbeat ends with it: stop the drives consuming it
            try:
                self.nodes[nid].sdo[0x1016][1].raw = 0
            except (canopen.SdoCommunicationError, canopen.SdoAbortedError) as exc:
                self.events.record(self.clock(), nid, "release_failed", f"0x1016: {exc}")
        self.events.record(
            self.clock(), 0, "nmt", "shutdown, PRE-OPERATIONAL, heartbeat consumer off (all)"
        )

    def _stop_all(self, t: float, reason: str) -> None:
        if self.mode in ("run", "hold", "enabling"):
            self.events.record(t, 0, "quick_stop", f"all axes: {reason}")
            self.mode = "stopping"
            for nid in self.ids:
                self._cw[nid] = CW_QUICK_STOP
                self.hold[nid] = self._demand(nid)

    def _demand(self, nid: int) -> int:
        """The drive's position demand [counts]: actual position + following error (TPDOs)."""
        return self.position[nid] + self.following_error[nid]

    def _reachable(self, nid: int) -> bool:
        return not self._lost_node[nid] and not self._hb_lost[nid]

    def _advance_recovery(self, t: float) -> None:
        if self.mode == "stopping":
            if all(self._reachable(n) and self.state[n] in _STILL for n in self.ids):
                for nid in self.ids:
                    self.hold[nid] = self._demand(nid)
                if self.auto_recover:
                    self.mode = "resetting"
                    self.events.record(t, 0, "stopped", "all axes at rest")
        elif self.mode == "resetting":
            faulted = [n for n in self.ids if self.state[n] == "FAULT"]
            for nid in self.ids:
                if nid in faulted:
                    # bit 7 acts on its rising edge: alternate 0x00 / 0x80 until it takes
                    reset = self._cw[nid] & CW_FAULT_RESET
                    self._cw[nid] = CW_DISABLE_VOLTAGE if reset else CW_FAULT_RESET
                    if self._cw[nid] & CW_FAULT_RESET and nid not in self._reset_sent:
                        self._reset_sent.add(nid)  # the first attempt; retries are silent
                        self.events.record(t, nid, "fault_reset", "controlword bit 7")
                else:
                    self._cw[nid] = CW_QUICK_STOP
            if not faulted and all(self.state[n] == "SWITCH ON DISABLED" for n in self.ids):
                self._reset_sent.clear()
                self.mode = "enabling"
                for nid in self.ids:
                    self.hold[nid] = self._demand(nid)
                    self._cw[nid] = CW_SHUTDOWN
        elif self.mode == "enabling":
            for nid in self.ids:
                if self.state[nid] == "READY TO SWITCH ON":
                    self.hold[nid] = self._demand(nid)
                    self._cw[nid] = CW_ENABLE
            if all(self.state[n] == "OPERATION ENABLED" for n in self.ids):
                self.mode = "hold"
                self.events.record(t, 0, "recovered", "all axes enabled, holding position")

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
