"""A mock CiA 402 servo drive on canopen's LocalNode: state machine, CSP, SYNC, PDOs, faults.

canopen's LocalNode gives the object dictionary, the SDO server, NMT command handling and
an EMCY producer. What it lacks is written here: SYNC handling (synchronous RPDO data is
applied at SYNC, synchronous TPDOs are sent on SYNC), the RPDO -> object dictionary
plumbing, a heartbeat producer that runs on the caller's clock (virtual or wall time), the
heartbeat consumer's timeout, and the CiA 402 drive itself.

Motion in cyclic synchronous position mode (CSP, 0x6060 = 8), with T the SYNC period and
K the servo sub-steps per period (the internal servo rate is K / T):

    at SYNC n:  target_n = 0x607A if an RPDO for SYNC n arrived since SYNC n-1,
                else 2 target_{n-1} - target_{n-2} (linear extrapolation, counted lost)
                demand at the servo ticks of (t_{n-1}, t_n]:
                    p_k = target_{n-1} + (k / K) (target_n - target_{n-1}),  k = 1..K

The target carried with SYNC n is the demand for SYNC n (a controller sends it one period
ahead; the mock's bus takes no time inside a cycle), so on a clean bus the demand at the
SYNC instants equals the targets exactly. In quick stop and fault reaction the demand
decelerates at 0x6085 from its last velocity to rest, so neither a fault nor a missing
frame puts a position step on the axis.

No stale target reaches the axis. Three checks, each discarded RPDO an event
("rpdo_discarded") and counted in ``discarded_rpdo`` by reason:

- stale: RPDO1 carries the counter of the SYNC it is meant for (0x2002, mapped by our
  master; CiA 301's SYNC counter 0x1019 > 0). A target whose counter is not ahead of the
  last SYNC received is late and discarded; at SYNC c only the target for c is latched,
  one for a later SYNC (frames reordered around a SYNC) waits for its own. So every latched
  target is the one meant for its SYNC, and the latched targets only ever get newer.
- window: CiA 301's synchronous window 0x1007 (us, 0 = off): a synchronous RPDO received
  later than the window after the last SYNC is discarded.
- implausible: for masters that map no counter, a target that implies more than the max
  acceleration 0x60C5 against the drive's own extrapolation,
  |target_n - 2 target_{n-1} + target_{n-2}| > a_max T^2, is discarded (0xFFFFFFFF, the
  default, switches the check off).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from typing import Any, cast

import canopen
from canopen.nmt import NMT_STATES, NmtSlave
from canopen.sdo import SdoAbortedError

from hil_mock.events import EventLog
from hil_mock.od import (
    MODE_CSP,
    NO_ACCELERATION_LIMIT,
    SYNC_COB_ID,
    TARGET_SYNC_COUNTER,
    build_od,
    check_node_id,
)

__all__ = [
    "Cia402Drive",
    "REALTIME_SUPERVISION",
    "STATES",
    "statusword_for",
    "controlword_command",
    "CONTROLWORD_COMMANDS",
    "TRANSITIONS",
    "EMCY_FOLLOWING_ERROR",
    "EMCY_SYNC_LOSS",
    "EMCY_RPDO_TIMEOUT",
    "EMCY_HEARTBEAT",
    "EMCY_DRIVE_FAULT",
]

# CiA 402 state names, spelt as canopen.profiles.p402.State402 spells them.
NOT_READY = "NOT READY TO SWITCH ON"
SOD = "SWITCH ON DISABLED"
RTSO = "READY TO SWITCH ON"
SO = "SWITCHED ON"
OE = "OPERATION ENABLED"
QSA = "QUICK STOP ACTIVE"
FRA = "FAULT REACTION ACTIVE"
FAULT = "FAULT"
STATES = (NOT_READY, SOD, RTSO, SO, OE, QSA, FRA, FAULT)

# Statusword bits 0-6 per state (CiA 402 table "state coding"); bit 4 voltage enabled.
_SW_STATE = {
    NOT_READY: 0x0000,
    SOD: 0x0040,
    RTSO: 0x0031,
    SO: 0x0033,
    OE: 0x0037,
    QSA: 0x0017,
    FRA: 0x001F,
    FAULT: 0x0008,
}
SW_REMOTE = 1 << 9
SW_TARGET_REACHED = 1 << 10
SW_DRIVE_FOLLOWS = 1 << 12  # CSP: drive follows the command value
SW_FOLLOWING_ERROR = 1 << 13  # CSP: following error

# EMCY error codes (CiA 301 / CiA 402)
EMCY_FOLLOWING_ERROR = 0x8611  # CiA 402: following error
EMCY_SYNC_LOSS = 0x8700  # CiA 402: sync controller error (SYNC lost)
EMCY_RPDO_TIMEOUT = 0x8250  # CiA 301: RPDO timeout
EMCY_HEARTBEAT = 0x8130  # CiA 301: life guard or heartbeat error
EMCY_DRIVE_FAULT = 0x2310  # CiA 402: continuous over current (the injected drive fault)
EMCY_COMMUNICATION = 0x8100  # CiA 301: communication, generic (NMT left OPERATIONAL)

# Modes of operation 0x6060 the drive takes: 0 no mode, 8 CSP (0x6502 bit 7)
SUPPORTED_MODES = (0, MODE_CSP)

# Error register 0x1001 bits: 0 generic, 1 current, 4 communication, 7 manufacturer
_ERR_REG = {EMCY_DRIVE_FAULT: 0x03, EMCY_FOLLOWING_ERROR: 0x81}
_ERR_REG_COMM = 0x11


# Controlword commands (CiA 402 "command coding", bits 7, 3, 2, 1, 0): (name, mask, value),
# tested in this order. Bit 7 is 0 in every command but fault reset (its rising edge), so
# a controlword with bit 7 set is a fault reset, which acts in FAULT only.
CONTROLWORD_COMMANDS = (
    ("fault reset", 0x80, 0x80),
    ("disable voltage", 0x82, 0x00),
    ("quick stop", 0x86, 0x02),
    ("shutdown", 0x87, 0x06),
    ("switch on", 0x8F, 0x07),  # also "disable operation" from OPERATION ENABLED
    ("enable operation", 0x8F, 0x0F),
)

# The CiA 402 state machine: (state, command) -> (next state, transition number).
# Transitions 0, 1, 13 and 14 are automatic, 15 is the fault reset edge; from READY TO
# SWITCH ON, "enable operation" is "switch on" followed by transition 4. Transition 16
# holds only when the quick stop option code 0x605A is 5..8.
TRANSITIONS = {
    (SOD, "shutdown"): (RTSO, 2),
    (RTSO, "switch on"): (SO, 3),
    (RTSO, "enable operation"): (OE, 3),
    (SO, "enable operation"): (OE, 4),
    (OE, "switch on"): (SO, 5),
    (SO, "shutdown"): (RTSO, 6),
    (RTSO, "disable voltage"): (SOD, 7),
    (RTSO, "quick stop"): (SOD, 7),
    (OE, "shutdown"): (RTSO, 8),
    (OE, "disable voltage"): (SOD, 9),
    (SO, "disable voltage"): (SOD, 10),
    (SO, "quick stop"): (SOD, 10),
    (OE, "quick stop"): (QSA, 11),
    (QSA, "disable voltage"): (SOD, 12),
    (QSA, "enable operation"): (OE, 16),
}


def controlword_command(cw: int) -> str | None:
    """The CiA 402 command a controlword codes, or None (e.g. 0x0003: no command)."""
    for name, mask, value in CONTROLWORD_COMMANDS:
        if cw & mask == value:
            return name
    return None


def statusword_for(state: str) -> int:
    """The statusword bits 0-6 of a CiA 402 state (no mode-specific bits)."""
    return _SW_STATE[state]


def _int32(value: float) -> int:
    """Round and saturate to INTEGER32, as a drive's 32-bit registers do."""
    return max(-(2**31), min(2**31 - 1, round(value)))


# How an RPDO entry is written (``Cia402Drive._apply_rpdo``): stored only, the controlword
# (stored and handed to the state machine), or canopen's set_data with every callback.
_STORE, _CONTROLWORD, _GENERIC = 0, 1, 2
# Objects whose write does more than store the value (``Cia402Drive._on_write``).
_ACTIVE_OBJECTS = {0x60C2, 0x6060, 0x1005, 0x1016, 0x1017}


def _rpdo_plan(entries) -> list[tuple[int, int, int, int, int]]:
    """(index, subindex, start byte, end byte, kind) of each mapped entry of an RPDO."""
    plan, pos = [], 0
    for index, subindex, nbytes in entries:
        if index == 0x6040:
            kind = _CONTROLWORD
        elif index in _ACTIVE_OBJECTS or 0x1400 <= index <= 0x1BFF:
            kind = _GENERIC
        else:
            kind = _STORE
        plan.append((index, subindex, pos, pos + nbytes, kind))
        pos += nbytes
    return plan


# The objects the drive computes rather than stores, each read from the drive's state.
_LIVE = {
    0x6041: lambda d: d.statusword,
    0x6061: lambda d: d.mode,
    0x6062: lambda d: _int32(d.pos_demand),
    0x6064: lambda d: _int32(d.actual_pos),
    0x606C: lambda d: _int32(d.actual_vel),
    0x60F4: lambda d: _int32(d.following_error),
    0x603F: lambda d: d.error_code,
    0x1001: lambda d: d.error_register,
}


class TpdoMode:
    """A TPDO's transmission (CiA 301 0x18xx): type (sub 2), inhibit time (sub 3) [s],
    event timer (sub 5) [s], and what was last sent."""

    __slots__ = ("trans_type", "inhibit_s", "event_timer_s", "syncs", "last_sent", "last_payload")

    def __init__(self, trans_type: int, inhibit_s: float, event_timer_s: float) -> None:
        self.trans_type = trans_type
        self.inhibit_s = inhibit_s
        self.event_timer_s = event_timer_s
        self.syncs = 0
        self.last_sent: float | None = None
        self.last_payload: bytes | None = None


class _DriveNmt(NmtSlave):
    """NmtSlave whose heartbeat runs on the drive's own clock, not a python-can thread;
    it remembers the state before the last NMT command (for what leaving a state means)."""

    state_before = "INITIALISING"

    def on_command(self, can_id, data, timestamp):
        self.state_before = self.state
        super().on_command(can_id, data, timestamp)

    def start_heartbeat(self, heartbeat_time_ms: int) -> None:
        self._heartbeat_time_ms = heartbeat_time_ms

    def stop_heartbeat(self) -> None:
        pass

    def update_heartbeat(self) -> None:
        pass


# Supervision on the wall clock (a drive hosted by a Python process on a shared machine):
# dead-reckon after 1.5 periods without SYNC, fault after 10, ride out 10 missing targets,
# and discount stalls of the whole process (gaps of more than 3 periods between ticks).
REALTIME_SUPERVISION: dict[str, Any] = {
    "sync_late_factor": 1.5,
    "sync_loss_periods": 10.0,
    "max_missed_rpdo": 10,
    "stall_periods": 3.0,
}


class Cia402Drive:
    """One servo axis: a CiA 402 drive in CSP on a canopen LocalNode.

    Parameters
    ----------
    node_id : int in 1..127
    servo_substeps : int >= 1, internal servo ticks per SYNC period (K above)
    initial_position_counts : int, the axis' position at power-on [counts]
    events : EventLog or None, where the drive records its own fault causes
    sync_late_factor : float > 0, a SYNC later than this many periods makes the drive
        dead-reckon on the commanded slope (0.5 in virtual time, where ticks land exactly
        on the cycle instants; 1.5 in real time, to ride out jitter)
    sync_loss_periods : float > 0, no SYNC for this many periods in OPERATION ENABLED is
        a SYNC-loss fault (EMCY 0x8700); 2.5 means the third missing SYNC
    max_missed_rpdo : int >= 1, consecutive SYNCs without a fresh target before the drive
        faults with an RPDO timeout (EMCY 0x8250)
    stall_periods : float > 1 or None, real time only: a gap of more than this many
        periods between two of the drive's own ticks means the drive itself was not
        running (the host or the interpreter stalled the whole process, master and drives
        alike); that time, less one period, does not count against the SYNC producer in
        SYNC-loss supervision. None (virtual time, where ticks come every period): all
        time counts

    Notes
    -----
    The axis position comes from outside (``set_actual``, e.g. a co-simulated plant) or,
    if never set, from an ideal servo that follows the demand exactly.
    """

    def __init__(
        self,
        node_id: int,
        *,
        servo_substeps: int = 4,
        initial_position_counts: int = 0,
        events: EventLog | None = None,
        sync_late_factor: float = 0.5,
        sync_loss_periods: float = 2.5,
        max_missed_rpdo: int = 3,
        stall_periods: float | None = None,
    ) -> None:
        check_node_id(node_id)
        self.node_id = node_id
        self.node = canopen.LocalNode(node_id, build_od(node_id))
        # The stock NmtSlave starts heartbeats on a python-can periodic thread: replace it
        # before the node joins a network, and take 0x1017 writes ourselves.
        self.node._write_callbacks.remove(self.node.nmt.on_write)
        self.node.nmt = _DriveNmt(node_id, self.node)
        self.node.add_write_callback(self._on_write)
        self._remap_after_write = False
        self._node_set_data = self.node.set_data
        self.node.set_data = self._set_data  # type: ignore[method-assign]  # wraps canopen's
        # the SDO server is subscribed when the node joins a network: wrap it first
        self._sdo_on_request = self.node.sdo.on_request
        self.node.sdo.on_request = self._serve_sdo  # type: ignore[method-assign]  # as above
        self._sync_cob: int | None = None
        self.node.add_read_callback(self._on_read)
        self.events = events if events is not None else EventLog()
        self.servo_substeps = int(servo_substeps)
        self.sync_late_factor = float(sync_late_factor)
        self.sync_loss_periods = float(sync_loss_periods)
        self.max_missed_rpdo = int(max_missed_rpdo)
        self.stall_periods = None if stall_periods is None else float(stall_periods)
        self._initial_position = int(initial_position_counts)
        self.network: canopen.Network | None = None
        self.clock = 0.0  # the run's time [s] as last seen (frames carry no time)
        self._reset_state()

    # ------------------------------------------------------------------ state
    def _reset_state(self) -> None:
        self.state = NOT_READY
        self.controlword = 0
        self.mode = 0
        self.error_code = 0
        self.error_register = 0
        p = float(self._initial_position)
        self.pos_demand = p  # counts
        self.vel_demand = 0.0  # counts/s
        self.acc_demand = 0.0  # counts/s^2, the acceleration offset (feedforward) or ramp
        self.target = [int(p), int(p)]  # target_{n-1}, target_{n-2}
        self.actual_pos = p
        self.actual_vel = 0.0
        self._external_actual = False
        self.following_error = 0.0
        self._fe_since: float | None = None
        self.last_sync: float | None = None
        self._last_tick: float | None = None
        self.stalled_s = 0.0  # time since the last SYNC the drive itself was not running
        self._sync_counter: int | None = None
        self._t_motion: float | None = None
        self._rpdo_pending: dict[int, bytes] = {}
        self.missed_rpdo = 0  # RPDOs not there at their SYNC and never arriving later
        self._missed_outstanding = 0
        self._consecutive_missed = 0
        self.duplicate_rpdo = 0
        self.discarded_rpdo = {"stale": 0, "window": 0, "implausible": 0}
        self._targets_ahead: dict[int, bytes] = {}  # tagged targets by their SYNC counter
        self._tag_offset: int | None = None  # byte of 0x2002 in the target RPDO, if mapped
        self.on_latch = None  # callable (t, raw RPDO bytes) on every latched target, or None
        self.early_sync = 0
        self.sync_count = 0  # SYNCs acted on
        self.missed_sync = 0
        self._next_hb: float | None = None
        self._hb_consumer_last: float | None = None
        self._hb_consumer_lost = False
        self.fault_cause_until: float | None = None
        self.servo_trace: list[float] = []  # demand at the servo ticks of the last period
        self._params: dict[tuple[int, int], int] = {}
        self._decoders: dict[tuple[int, int], Callable[[bytes], Any]] = {}
        self._rpdo_table: dict[int, list[tuple[int, int, int]]] = {}
        # per RPDO COB-ID: (index, subindex, start, end, kind) of its entries
        self._rpdo_plan: dict[int, list[tuple[int, int, int, int, int]]] = {}
        self._tpdo_table: list[tuple[int, str, list[tuple[int, int, int]]]] = []
        # per TPDO COB-ID its packer and the getters of its live values (None: some of
        # the mapped objects are stored ones)
        self._tpdo_live: dict[int, tuple[struct.Struct, tuple | None]] = {}
        self._tpdo_mode: dict[int, TpdoMode] = {}  # per TPDO COB-ID: 0x18xx sub 2, 3, 5
        self._rpdo_async: set[int] = set()  # RPDOs of type 254/255
        self._period: float | None = None

    # ------------------------------------------------------------------ wiring
    @property
    def _net(self) -> canopen.Network:
        """The network ``attach`` joined (every frame this drive sends comes after it)."""
        assert self.network is not None
        return self.network

    def attach(self, network: canopen.Network, t: float) -> None:
        """Join ``network`` (canopen Network over a python-can bus) and boot at time t [s]."""
        self.network = network
        network.add_node(self.node)
        self._sync_cob = None
        self._subscribe_sync(SYNC_COB_ID)
        network.subscribe(0, self._on_nmt_after)
        self._boot(t)

    def _subscribe_sync(self, cob_id: int) -> None:
        """Consume SYNC on ``cob_id`` (0x1005 bits 0-10) instead of the present one."""
        if self._sync_cob == cob_id:
            return
        if self._sync_cob is not None:
            self._net.unsubscribe(self._sync_cob, self._on_sync_frame)
        self._sync_cob = cob_id
        self._net.subscribe(cob_id, self._on_sync_frame)

    def _serve_sdo(self, can_id: int, data: bytes, timestamp: float) -> None:
        # CiA 301: in STOPPED only NMT and error control (heartbeat) are served
        if self.node.nmt.state != "STOPPED":
            self._sdo_on_request(can_id, data, timestamp)

    def _boot(self, t: float) -> None:
        """Power-on / reset: boot-up message, PRE-OPERATIONAL, CiA 402 to SWITCH ON DISABLED."""
        # a reset clears the OD and the drive's state but does not move the axis
        keep_pos, actual, ext = self.pos_demand, self.actual_pos, self._external_actual
        self.node.data_store.clear()
        self._reset_state()
        self.pos_demand = keep_pos
        self.target = [round(keep_pos)] * 2
        self.actual_pos, self._external_actual = actual, ext
        self.clock = t
        self.node.nmt.send_command(0x80)  # INITIALISING -> PRE-OPERATIONAL, sends nothing
        self._net.send_message(0x700 + self.node_id, bytes([0]))  # boot-up
        self.state = SOD  # transition 1 is automatic once the drive has initialised

    def set_actual(self, pos_counts: float, vel_counts_s: float) -> None:
        """Feed the axis' measured position [counts] and velocity [counts/s] (encoder)."""
        self.actual_pos = float(pos_counts)
        self.actual_vel = float(vel_counts_s)
        self._external_actual = True

    # ------------------------------------------------------------------ OD callbacks
    def _live_value(self, index: int):
        """Values the drive computes (statusword, actual values, ...), None for stored ones."""
        getter = _LIVE.get(index)
        return None if getter is None else getter(self)

    def _on_read(self, index: int, subindex: int, od):
        return self._live_value(index)

    def _set_data(self, index, subindex, data, check_writable=False) -> None:
        # LocalNode stores a value after the write callbacks: a PDO communication parameter
        # written in OPERATIONAL re-reads the PDO tables once it is stored
        self._node_set_data(index, subindex, data, check_writable=check_writable)
        if self._remap_after_write:
            self._remap_after_write = False
            self._read_pdo_config()

    def _check_pdo_write(self, index: int, subindex: int, data: bytes) -> None:
        """CiA 301's PDO (re)configuration rules; a write that breaks one is aborted.

        COB-ID (sub 1) of a valid PDO: only bit 31 (not valid) may change (0x06090030).
        Mapping entries: only while the PDO is not valid and sub 0 is 0 (0x08000022); each
        names an existing, mappable object of that length (0x06040041). Sub 0: at most 8
        entries (0x06090030) of at most 64 bits together (0x06040042).
        """
        base = index & 0xFF00
        com = index - 0x200 if base in (0x1600, 0x1A00) else index
        if com not in self.node.object_dictionary:
            return
        valid = not self._od_int(com, 1) & 0x80000000
        value = int.from_bytes(data[:4].ljust(4, b"\0"), "little")
        if base in (0x1400, 0x1800) and subindex == 1:
            if (
                valid
                and not value & 0x80000000
                and value & 0x1FFFFFFF != (self._od_int(com, 1) & 0x1FFFFFFF)
            ):
                raise SdoAbortedError(0x06090030)  # the COB-ID of a valid PDO stays
            return
        if base not in (0x1600, 0x1A00):
            return
        if subindex == 0:
            count = data[0]
            if count > 8:
                raise SdoAbortedError(0x06090030)
            if count and valid:
                raise SdoAbortedError(0x08000022)
            bits = sum(self._od_int(index, k) & 0xFF for k in range(1, count + 1))
            if bits > 64:
                raise SdoAbortedError(0x06040042)  # more than a classic PDO carries
            return
        if valid or self._od_int(index, 0) != 0:
            raise SdoAbortedError(0x08000022)  # invalidate the PDO and clear sub 0 first
        if value == 0:
            return
        target, sub, length = value >> 16, (value >> 8) & 0xFF, value & 0xFF
        od = self.node.object_dictionary
        var = od.get(target)
        if var is not None and not isinstance(var, canopen.objectdictionary.ODVariable):
            var = var.get(sub) if hasattr(var, "get") else None
        if var is None or not var.pdo_mappable or len(var) != length:
            raise SdoAbortedError(0x06040041)  # no such object, or not mappable so

    def _on_write(self, index: int, subindex: int, od, data: bytes) -> None:
        # the value is stored after the callbacks run: drop the cache, read it when needed
        if 0x1400 <= index <= 0x1BFF:
            self._check_pdo_write(index, subindex, data)
            if index & 0xFF00 in (0x1400, 0x1800) and self.node.nmt.state == "OPERATIONAL":
                self._remap_after_write = True  # takes effect now, not at the next NMT start
        self._params.pop((index, subindex), None)
        if index == 0x60C2:
            self._period = None
        if index == 0x6040:
            self._controlword(struct.unpack_from("<H", data)[0])
        elif index == 0x6060:
            mode = struct.unpack_from("<b", data)[0]
            if mode not in SUPPORTED_MODES:
                # CiA 402: a mode the drive does not support (0x6502) is an invalid value
                raise SdoAbortedError(0x06090030)
            self.mode = mode
        elif index == 0x1005:
            cob = struct.unpack_from("<I", data)[0]
            if cob & 0x40000000 or cob & 0x20000000:
                raise SdoAbortedError(0x06090030)  # a drive does not produce SYNC; 11-bit only
            if self.network is not None:
                self._subscribe_sync(cob & 0x7FF)
        elif index == 0x1017:
            self._next_hb = None  # restart the producer at the next tick
        elif index == 0x1016 and subindex == 1 and self.network is not None:
            producer = (struct.unpack_from("<I", data)[0] >> 16) & 0x7F
            if producer:
                self.network.subscribe(0x700 + producer, self._on_hb_frame)

    def _on_hb_frame(self, can_id: int, data: bytes | bytearray, timestamp: float) -> None:
        self.on_heartbeat(can_id - 0x700, self.clock)

    def _param(self, index: int, subindex: int = 0) -> int:
        """A configuration value, cached until the object is written again."""
        key = (index, subindex)
        value = self._params.get(key)
        if value is None:
            value = self._params[key] = self._od_int(index, subindex)
        return value

    def _stored_int(self, index: int, subindex: int = 0) -> int:
        """A stored (not live) value, as ``_od_int`` reads it, straight from the data store.

        For objects the drive does not compute (the RPDO-mapped targets and offsets),
        LocalNode.get_data finds nothing in the read callback and returns the stored
        bytes; this reads them without the lookups in between.
        """
        try:
            raw = self.node.data_store[index][subindex]
        except KeyError:
            return self._od_int(index, subindex)
        decode = self._decoders.get((index, subindex))
        if decode is None:
            var = self.node.object_dictionary[index]
            if not isinstance(var, canopen.objectdictionary.ODVariable):
                var = var[subindex]
            decode = self._decoders[(index, subindex)] = var.decode_raw
        return cast(int, decode(raw))  # the parameters read here are integer objects

    def _od_int(self, index: int, subindex: int = 0) -> int:
        var = self.node.object_dictionary[index]
        if not isinstance(var, canopen.objectdictionary.ODVariable):
            var = var[subindex]
        return cast(int, var.decode_raw(self.node.get_data(index, subindex)))  # integer objects

    @property
    def period_s(self) -> float:
        """The SYNC / interpolation period from 0x60C2 (value * 10^index s)."""
        period = self._period
        if period is None:
            period = self._period = self._param(0x60C2, 1) * 10.0 ** self._param(0x60C2, 2)
        return period

    @property
    def statusword(self) -> int:
        sw = _SW_STATE[self.state] | SW_REMOTE
        if self.state == OE and self.mode == MODE_CSP:
            sw |= SW_DRIVE_FOLLOWS
        if self._fe_since is not None or self.error_code == EMCY_FOLLOWING_ERROR:
            sw |= SW_FOLLOWING_ERROR
        if abs(self.vel_demand) < 1e-9 and self.state in (OE, QSA):
            sw |= SW_TARGET_REACHED
        return sw

    # ------------------------------------------------------------------ CiA 402 machine
    def _may_emcy(self) -> bool:
        """CiA 301: EMCY is sent in PRE-OPERATIONAL and OPERATIONAL only."""
        return self.node.nmt.state in ("PRE-OPERATIONAL", "OPERATIONAL")

    def _set_state(self, new: str) -> None:
        self.state = new

    def _controlword(self, cw: int) -> None:
        old = self.controlword
        self.controlword = cw
        s = self.state
        if s == FAULT:
            if cw & 0x80 and not old & 0x80:  # transition 15 on the rising edge
                if self.fault_cause_until is None or self.clock >= self.fault_cause_until:
                    self.error_code = 0
                    self.error_register = 0
                    self.fault_cause_until = None
                    self._fe_since = None
                    self._set_state(SOD)
                    if self.network is not None and self._may_emcy():
                        self.node.emcy.reset(0)  # CiA 301: EMCY "error reset / no error"
            return
        command = controlword_command(cw)
        step = None if command is None else TRANSITIONS.get((s, command))
        if step is None:
            return  # no transition for this command in this state (CiA 402: no change)
        new, number = step
        if number == 16 and self._param(0x605A) not in (5, 6, 7, 8):
            return  # quick stop options 0-4 leave QUICK STOP ACTIVE only to SWITCH ON DISABLED
        if new == OE:
            if s == RTSO:
                self._set_state(SO)  # transition 3, then 4
            self._enter_oe()
            return
        if s == OE:
            self.vel_demand = 0.0 if new != QSA else self.vel_demand
            self.acc_demand = 0.0 if new != QSA else self.acc_demand
        if s == QSA and new == SOD:
            self.vel_demand = 0.0
            self.acc_demand = 0.0
        self._set_state(new)
        if new == QSA:
            self._t_motion = self.clock

    def _enter_oe(self) -> None:
        # CSP starts from the demand the axis has been held at (the plant saw it all
        # along, so no step); the master reads it back as actual + following error.
        p = round(self.pos_demand)
        self.pos_demand = float(p)
        self.vel_demand = 0.0
        self.acc_demand = 0.0
        self.target = [p, p]
        self._consecutive_missed = 0
        self._fe_since = None
        self._set_state(OE)

    def raise_fault(self, code: int, t: float, detail: str = "", cause_s: float = 0.0) -> None:
        """Enter FAULT REACTION ACTIVE with an EMCY, 0x603F and 0x1001 set (CiA 402 / 301).

        Parameters
        ----------
        code : EMCY error code
        t : time of the fault [s]
        detail : text for the event log
        cause_s : float >= 0, how long the cause persists [s]; a fault reset before then
            leaves the drive in FAULT
        """
        if self.state in (FRA, FAULT):
            return
        self.clock = t
        self.error_code = code
        self.error_register = _ERR_REG.get(code, _ERR_REG_COMM)
        self.fault_cause_until = t + cause_s if cause_s > 0 else None
        self.events.record(t, self.node_id, "drive_fault", f"0x{code:04X} {detail}".strip())
        moving = self.state in (OE, QSA)
        self._set_state(FRA)
        self._t_motion = t
        if self.network is not None and self._may_emcy():
            self.node.emcy.send(code, self.error_register)
        if not moving:
            self._set_state(FAULT)

    # ------------------------------------------------------------------ frames
    def _on_nmt_after(self, can_id: int, data: bytes | bytearray, timestamp: float) -> None:
        cmd, target = data[0], data[1]
        if target not in (0, self.node_id):
            return
        before = cast(_DriveNmt, self.node.nmt).state_before
        if cmd == 0x81:  # reset node (application): everything boots again
            self._boot(self.clock)
        elif cmd == 0x82:  # reset communication: the communication area only
            self._reset_communication(self.clock, before)
        elif cmd == 0x01:
            self._read_pdo_config()
        elif cmd in (0x02, 0x80) and before == "OPERATIONAL":
            self._left_operational(self.clock, "STOPPED" if cmd == 0x02 else "PRE-OPERATIONAL")

    def _left_operational(self, t: float, nmt: str) -> None:
        """Leaving OPERATIONAL with the power stage on is a loss of the connection."""
        self.last_sync = None  # SYNC supervision runs in OPERATIONAL only
        if self.state in (OE, QSA):  # the power stage drives the axis
            self.events.record(t, self.node_id, "nmt", f"OPERATIONAL -> {nmt} in {self.state}")
            self._abort_connection(t, EMCY_COMMUNICATION, f"NMT {nmt} while {self.state}")

    def _reset_communication(self, t: float, before: str) -> None:
        """NMT reset communication: 0x1000-0x1FFF back to their defaults, boot-up, PRE-OP.

        The application area (0x2000-0x9FFF) and the CiA 402 state stay as they were;
        leaving OPERATIONAL with the power stage on is handled by 0x6007.
        """
        for index in [i for i in self.node.data_store if i < 0x2000]:
            del self.node.data_store[index]
        self._params.clear()
        self._period = None
        self._subscribe_sync(SYNC_COB_ID)
        for cob in list(self._rpdo_table):
            self._net.unsubscribe(cob, self._on_rpdo)
        self._rpdo_table, self._tpdo_table, self._tpdo_live = {}, [], {}
        self._rpdo_plan = {}
        self._tpdo_mode, self._rpdo_async = {}, set()
        self._target_cob: int | None = None  # the RPDO that maps the target position
        self._feedforward_cob: int | None = None  # the one that maps the velocity offset
        self._tag_offset = None
        self._rpdo_pending.clear()
        self._targets_ahead.clear()
        self._sync_counter = None
        self._next_hb = None
        self._hb_consumer_last = None
        self._hb_consumer_lost = False
        self.clock = t
        self.node.nmt.send_command(0x80)
        self._net.send_message(0x700 + self.node_id, bytes([0]))  # boot-up
        if before == "OPERATIONAL":
            self._left_operational(t, "reset communication")
        else:
            self.last_sync = None

    def _read_pdo_config(self) -> None:
        """Read the PDO tables from the own OD (what the master wrote by SDO)."""
        for cob, _ in list(self._rpdo_table.items()):
            self._net.unsubscribe(cob, self._on_rpdo)
        self._rpdo_table = {}
        self._rpdo_plan = {}
        self._tpdo_table = []
        self._tpdo_live = {}
        self._target_cob = self._feedforward_cob = None
        self._tag_offset = None
        self._acceleration_mapped = False
        self._rpdo_async = set()
        self._tpdo_mode = {}
        for com, mp, receive in ((0x1400, 0x1600, True), (0x1800, 0x1A00, False)):
            for k in range(4):
                if com + k not in self.node.object_dictionary:
                    continue
                cob = self._od_int(com + k, 1)
                if cob & 0x80000000:
                    continue  # PDO not valid
                entries = []
                for sub in range(1, self._od_int(mp + k, 0) + 1):
                    m = self._od_int(mp + k, sub)
                    entries.append((m >> 16, (m >> 8) & 0xFF, (m & 0xFF) // 8))
                trans = self._od_int(com + k, 2)
                if receive:
                    if trans >= 254:
                        self._rpdo_async.add(cob & 0x7FF)  # applied on receipt
                    self._rpdo_table[cob & 0x7FF] = entries
                    self._rpdo_plan[cob & 0x7FF] = _rpdo_plan(entries)
                    self._net.subscribe(cob & 0x7FF, self._on_rpdo)
                    mapped = {i for i, _, _ in entries}
                    if 0x607A in mapped:
                        self._target_cob = cob & 0x7FF
                        self._tag_offset = None
                        offset = 0
                        for index, subindex, nbytes in entries:
                            if (index, subindex) == TARGET_SYNC_COUNTER[:2] and nbytes == 1:
                                self._tag_offset = offset
                            offset += nbytes
                    if 0x60B1 in mapped:
                        self._feedforward_cob = cob & 0x7FF
                        self._acceleration_mapped = 0x2001 in mapped
                else:
                    fmt = "<" + "".join(self._struct_code(i, s) for i, s, _ in entries)
                    getters = tuple(_LIVE.get(i) for i, _, _ in entries)
                    live = getters if None not in getters else None
                    self._tpdo_table.append((cob & 0x7FF, fmt, entries))
                    self._tpdo_live[cob & 0x7FF] = (struct.Struct(fmt), live)
                    self._tpdo_mode[cob & 0x7FF] = TpdoMode(
                        trans,
                        self._od_int(com + k, 3) * 1e-4,  # inhibit time [100 us]
                        self._od_int(com + k, 5) * 1e-3,  # event timer [ms]
                    )

    def _struct_code(self, index: int, subindex: int) -> str:
        var = self.node.object_dictionary[index]
        if not isinstance(var, canopen.objectdictionary.ODVariable):
            var = var[subindex]
        return var.STRUCT_TYPES[cast(int, var.data_type)].format[-1]

    def _discard(self, reason: str, detail: str) -> None:
        self.discarded_rpdo[reason] += 1
        self.events.record(self.clock, self.node_id, "rpdo_discarded", f"{reason}: {detail}")

    def _late_arrival(self) -> None:
        if self._missed_outstanding > 0:
            self._missed_outstanding -= 1  # a late frame: lost for its cycle only

    def _ahead(self, a: int, b: int) -> bool:
        """SYNC counter a is after b (modulo the overflow value 0x1019)."""
        overflow = self._param(0x1019) or 256
        return 0 < (a - b) % overflow <= overflow // 2

    def _apply_rpdo(self, cob: int, raw: bytes | bytearray) -> None:
        """Write an RPDO's mapped values into the object dictionary, as
        ``LocalNode.set_data`` per entry would (write callback, then store).

        The mapping was checked when it was written (existing, mappable, of its length):
        entries whose write means nothing but storing are stored directly, the
        controlword goes to the state machine; any other entry, or a node with write
        callbacks besides the drive's own, takes canopen's path. This runs for every
        drive at every SYNC, where the generic path costs a third of the drive's work.
        """
        plan = self._rpdo_plan.get(cob)
        node = self.node
        if plan is None or len(node._write_callbacks) != 1:
            pos = 0
            for index, subindex, nbytes in self._rpdo_table.get(cob, ()):
                chunk = cast(bytes, raw[pos : pos + nbytes])  # canopen stores bytearrays too
                node.set_data(index, subindex, chunk)
                pos += nbytes
            return
        store = node.data_store
        params = self._params
        for index, subindex, start, end, kind in plan:
            value = bytes(raw[start:end])
            if kind == _GENERIC:
                node.set_data(index, subindex, value)
                continue
            params.pop((index, subindex), None)
            if kind == _CONTROLWORD:
                self._controlword(int.from_bytes(value, "little"))
            entry = store.get(index)
            if entry is None:
                entry = store[index] = {}
            entry[subindex] = value

    def _on_rpdo(self, can_id: int, data: bytes | bytearray, timestamp: float) -> None:
        if self.node.nmt.state != "OPERATIONAL":
            return
        window_us = self._param(0x1007)
        if window_us and self.last_sync is not None:
            if self.clock - self.last_sync > window_us * 1e-6 + 1e-12:
                self._late_arrival()
                late_us = (self.clock - self.last_sync) * 1e6
                self._discard(
                    "window", f"0x{can_id:03X} {late_us:.0f} us after SYNC, window {window_us} us"
                )
                return
        tag_at = self._tag_offset
        # the counter means something only where SYNC carries one (0x1019 > 0, CiA 301)
        tagged = tag_at is not None and self._param(0x1019) > 0
        if tag_at is not None and can_id == self._target_cob and tagged and len(data) > tag_at:
            tag = data[tag_at]
            last = self._sync_counter
            if last is not None and not self._ahead(tag, last):
                self._late_arrival()
                self._discard("stale", f"target for SYNC {tag} after SYNC {last}")
                return
            if tag in self._targets_ahead:
                self.duplicate_rpdo += 1
                return
            # kept by the SYNC it is for: a later one may come first when frames reorder
            self._targets_ahead[tag] = bytes(data)
            return
        if can_id in self._rpdo_async:
            # asynchronous RPDO (type 254/255): its data acts on receipt; a target in it
            # is still latched at the next SYNC in CSP
            self._apply_rpdo(can_id, data)
        pending = self._rpdo_pending.get(can_id)
        if pending is not None:
            if self._missed_outstanding > 0:
                self._missed_outstanding -= 1  # a late frame: lost for its cycle only
            else:
                self.duplicate_rpdo += 1
        self._rpdo_pending[can_id] = bytes(data)

    def _on_sync_frame(self, can_id: int, data: bytes | bytearray, timestamp: float) -> None:
        self.on_sync(self.clock, data[0] if len(data) else None)

    def on_sync(self, t: float, counter: int | None = None) -> None:
        """SYNC at time t [s]: apply RPDO data, latch the CSP target, send the TPDOs.

        ``counter`` is the SYNC counter (CiA 301, 0x1019 > 0) or None. A SYNC with the
        counter of the last one (a repeat) or an older one (late) is ignored; without a
        counter every SYNC is a SYNC (CiA 301 gives no way to tell a repeat).
        """
        if self.node.nmt.state != "OPERATIONAL":
            return
        period = self.period_s
        if self.last_sync is not None:
            gap = t - self.last_sync
            if counter is not None and self._sync_counter is not None:
                overflow = self._param(0x1019) or 256
                ahead = (counter - self._sync_counter) % overflow
                if ahead == 0 or ahead > overflow // 2:
                    # a repeat, or an older SYNC arriving late: acting on it would move
                    # the axis on stale data
                    self.early_sync += 1
                    return
                self.missed_sync += ahead - 1
            else:
                self.missed_sync += max(0, round(gap / period) - 1)
        self._sync_counter = counter
        self.sync_count += 1
        self.clock = t
        self._advance(t)
        pending = self._rpdo_pending
        target_cob = self._target_cob  # None: no RPDO maps the target (none is tagged then)
        if self._targets_ahead:
            if counter is None:
                # no counter to match: the newest tagged target is the current one
                newest = list(self._targets_ahead.values())[-1]
                self._targets_ahead.clear()
                if target_cob is not None:
                    pending[target_cob] = newest
            else:
                for tag in list(self._targets_ahead):
                    if tag == counter:
                        tagged_target = self._targets_ahead.pop(tag)
                        if target_cob is not None:
                            pending[target_cob] = tagged_target
                    elif not self._ahead(tag, counter):
                        del self._targets_ahead[tag]
                        self._discard("stale", f"target for SYNC {tag} at SYNC {counter}")
        csp = self.state == OE and self.mode == MODE_CSP
        target_raw = None
        if target_cob is not None:
            target_raw = pending.get(target_cob)
            if target_raw is not None and csp and self._implausible(target_raw, target_cob, t):
                del pending[target_cob]
                target_raw = None
        for cob, raw in pending.items():
            self._apply_rpdo(cob, raw)
        fresh = target_raw is not None
        # the velocity offset belongs to the target it came with: without it, the slope
        fresh_ff = fresh and self._feedforward_cob is not None and self._feedforward_cob in pending
        if csp:
            for cob in self._rpdo_table:
                if cob not in pending:
                    self.missed_rpdo += 1
                    self._missed_outstanding += 1
        pending.clear()
        if self.state == OE and self.mode == MODE_CSP:
            prev = self.pos_demand
            if fresh:
                new = self._stored_int(0x607A)
                self._consecutive_missed = 0
                if self.on_latch is not None:
                    self.on_latch(t, target_raw)
            else:
                # no fresh target for this SYNC: continue the last segment's slope
                new = 2 * self.target[0] - self.target[1]
                self._consecutive_missed += 1
            # over the time since the last SYNC: after missed SYNCs the target moved by
            # several periods' worth
            elapsed = period if self.last_sync is None else max(t - self.last_sync, period)
            slope = (new - self.target[0]) / elapsed
            self.target = [new, self.target[0]]
            k = self.servo_substeps
            self.servo_trace = [prev + (j / k) * (new - prev) for j in range(1, k + 1)]
            self.pos_demand = float(new)
            # the velocity offset 0x60B1 if the master sends it, else the commanded slope
            # (not the demand's last step: after dead reckoning the demand catches up in
            # one step, and that step is no velocity to go on with)
            self.vel_demand = float(self._stored_int(0x60B1)) if fresh_ff else slope
            ff_acc = fresh_ff and self._acceleration_mapped
            self.acc_demand = float(self._stored_int(0x2001)) if ff_acc else 0.0
            if not self._external_actual:
                self.actual_pos, self.actual_vel = self.pos_demand, self.vel_demand
            if self._consecutive_missed > self.max_missed_rpdo:
                self.raise_fault(EMCY_RPDO_TIMEOUT, t, "no target for several SYNCs")
        elif not self._external_actual:
            self.actual_pos, self.actual_vel = self.pos_demand, self.vel_demand
        self.last_sync = t
        self.stalled_s = 0.0
        self._t_motion = t
        self._check_following_error(t)
        for cob, _, entries in self._tpdo_table:
            mode = self._tpdo_mode[cob]
            if mode.trans_type > 240:
                continue  # asynchronous: sent on its events (tick), not on SYNC
            mode.syncs += 1
            if mode.trans_type == 0:
                # synchronous acyclic: at the SYNC after the mapped values changed
                payload = self._tpdo_payload(cob, entries)
                if payload != mode.last_payload:
                    self._send_tpdo(cob, payload, mode, t)
            elif mode.syncs % mode.trans_type == 0:  # every n-th SYNC (CiA 301 types 1-240)
                self._send_tpdo(cob, self._tpdo_payload(cob, entries), mode, t)

    def _tpdo_payload(self, cob: int, entries) -> bytes:
        packer, live = self._tpdo_live[cob]
        # packed here rather than by LocalNode.get_data per entry: this runs for every
        # drive at every SYNC and the generic path costs more than the rest of the cycle
        if live is None:
            return b"".join(self.node.get_data(i, s) for i, s, _ in entries)
        return packer.pack(*[get(self) for get in live])

    def _send_tpdo(self, cob: int, payload: bytes, mode: TpdoMode, t: float) -> None:
        mode.last_payload = payload
        mode.last_sent = t
        self._net.send_message(cob, payload)

    def _async_tpdos(self, t: float) -> None:
        """TPDOs of type 254/255: on a change of the mapped values and on the event timer,
        never sooner than the inhibit time after the last one (CiA 301)."""
        for cob, _, entries in self._tpdo_table:
            mode = self._tpdo_mode[cob]
            if mode.trans_type <= 240:
                continue
            since = math.inf if mode.last_sent is None else t - mode.last_sent
            if since < mode.inhibit_s - 1e-9:
                continue
            payload = self._tpdo_payload(cob, entries)
            timer_due = mode.event_timer_s > 0 and since >= mode.event_timer_s - 1e-9
            if timer_due or payload != mode.last_payload:
                self._send_tpdo(cob, payload, mode, t)

    def _implausible(self, raw: bytes, target_cob: int, t: float) -> bool:
        """The plausibility check of a target against the max acceleration 0x60C5."""
        a_max = self._param(0x60C5)
        if a_max >= NO_ACCELERATION_LIMIT or self.last_sync is None:
            return False
        pos = 0
        for index, subindex, nbytes in self._rpdo_table.get(target_cob, ()):
            if (index, subindex) == (0x607A, 0):
                new = struct.unpack_from("<i", raw, pos)[0]
                break
            pos += nbytes
        else:
            return False
        dt = max(t - self.last_sync, self.period_s)
        curvature = abs(new - 2 * self.target[0] + self.target[1])
        if curvature <= a_max * dt * dt:
            return False
        self._discard(
            "implausible",
            f"target {new} implies {curvature / (dt * dt):.3g} inc/s^2 > 0x60C5 = {a_max}",
        )
        return True

    def on_heartbeat(self, producer_id: int, t: float) -> None:
        """A heartbeat of ``producer_id`` was received at t [s] (consumer 0x1016)."""
        entry = self._param(0x1016, 1)
        if entry and (entry >> 16) & 0x7F == producer_id:
            self._hb_consumer_last = t
            self._hb_consumer_lost = False

    # ------------------------------------------------------------------ time
    def _check_following_error(self, t: float) -> None:
        self.following_error = self.pos_demand - self.actual_pos
        if self.state != OE:
            self._fe_since = None
            return
        if abs(self.following_error) > self._param(0x6065):
            if self._fe_since is None:
                self._fe_since = t
            elif t - self._fe_since >= self._param(0x6066) * 1e-3 - 1e-9:
                self.raise_fault(
                    EMCY_FOLLOWING_ERROR, t, f"following error {self.following_error:.0f} counts"
                )
        else:
            self._fe_since = None

    def _advance(self, t: float) -> None:
        """Move the demand to time t [s] in quick stop / fault reaction (ramp to rest)."""
        if self._t_motion is None:
            self._t_motion = t
        if self.state in (QSA, FRA):
            decel = float(self._param(0x6085))
            dt_servo = self.period_s / self.servo_substeps
            trace = []
            while self._t_motion < t - 1e-12:
                dt = min(dt_servo, t - self._t_motion)
                v = self.vel_demand
                dv = math.copysign(min(abs(v), decel * dt), v)
                # trapezoidal integration of a velocity ramp: the position has no kink
                self.pos_demand += (v - 0.5 * dv) * dt
                self.vel_demand = v - dv
                self.acc_demand = -dv / dt
                self._t_motion += dt
                trace.append(self.pos_demand)
            if trace:
                self.servo_trace = trace
            if not self._external_actual:
                self.actual_pos, self.actual_vel = self.pos_demand, self.vel_demand
            if self.vel_demand == 0.0:
                self.acc_demand = 0.0  # at rest
                if self.state == QSA and self._param(0x605A) in (0, 1, 2, 3, 4):
                    self._set_state(SOD)  # options 0-4 end in SWITCH ON DISABLED, 5-8 stay
                elif self.state == FRA:
                    self._set_state(FAULT)  # transition 14
        self._t_motion = t

    def tick(self, t: float) -> None:
        """Time passes to t [s]: heartbeat producer and consumer, SYNC supervision, ramps."""
        self.clock = t
        if self.stall_periods is not None:
            last, self._last_tick = self._last_tick, t
            if last is not None and t - last > self.stall_periods * self.period_s:
                self.stalled_s += t - last - self.period_s
        nmt = self.node.nmt.state
        hb_ms = self._param(0x1017)
        if hb_ms > 0 and nmt != "INITIALISING":
            if self._next_hb is None or t >= self._next_hb - 1e-9:
                code = {v: k for k, v in NMT_STATES.items()}[nmt]
                self._net.send_message(0x700 + self.node_id, bytes([code]))
                self._next_hb = (t if self._next_hb is None else self._next_hb) + hb_ms * 1e-3
        entry = self._param(0x1016, 1)
        timeout = (entry & 0xFFFF) * 1e-3
        if (
            timeout > 0
            and self._hb_consumer_last is not None
            and not self._hb_consumer_lost
            and t - self._hb_consumer_last > timeout
        ):
            self._hb_consumer_lost = True
            self.events.record(t, self.node_id, "heartbeat_lost", "master heartbeat timed out")
            self._abort_connection(t, EMCY_HEARTBEAT, "master heartbeat lost")
        if nmt == "OPERATIONAL" and self.state == OE and self.last_sync is not None:
            period = self.period_s
            late = t - self.last_sync
            if late > self.sync_late_factor * period:
                # no SYNC this period: dead-reckon on the commanded slope, no step
                self.pos_demand = self.target[0] + self.vel_demand * late
                if not self._external_actual:
                    self.actual_pos = self.pos_demand
            # SYNC supervision over the communication cycle period 0x1006 (CiA 301), the
            # interpolation period where it is 0
            sync_period = self._param(0x1006) * 1e-6 or period
            if late - self.stalled_s > self.sync_loss_periods * sync_period:
                self.raise_fault(EMCY_SYNC_LOSS, t, f"no SYNC for {late * 1e3:.1f} ms")
        self._advance(t)
        if self.state == OE:
            self._check_following_error(t)
        if nmt == "OPERATIONAL" and self._tpdo_mode:
            self._async_tpdos(t)

    def _abort_connection(self, t: float, code: int, detail: str) -> None:
        """CiA 402 0x6007: 0 nothing, 1 fault, 2 disable voltage, 3 quick stop."""
        option = self._param(0x6007)
        if option == 1:
            self.raise_fault(code, t, detail)
        elif option == 2 and self.state in (OE, QSA, SO, RTSO):
            self._set_state(SOD)
            self.vel_demand = 0.0
            self.acc_demand = 0.0
        elif option == 3 and self.state == OE:
            self._set_state(QSA)
            self._t_motion = t
