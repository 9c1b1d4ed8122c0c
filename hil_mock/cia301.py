"""The CANopen side of the mock drive (CiA 301): NMT, SDO, heartbeat, SYNC and PDOs.

canopen's LocalNode gives the object dictionary, the SDO server, NMT command handling and
an EMCY producer. What it lacks is written here, in ``Cia301Node``: SYNC reception (with
CiA 301's SYNC counter 0x1019 and COB-ID SYNC 0x1005), the RPDO -> object dictionary
plumbing (synchronous RPDO data is kept until SYNC, asynchronous data acts on receipt,
the synchronous window 0x1007), TPDO transmission by type, inhibit time and event timer,
a heartbeat producer that runs on the caller's clock (virtual or wall time), the
heartbeat consumer's timeout, SDO served outside STOPPED only, and NMT reset
communication (0x1000-0x1FFF back to their defaults).

A device profile subclasses ``Cia301Node`` (``hil_mock.cia402.Cia402Device``): it says
what SYNC does (``on_sync``, with the steps here), what a write to the application area
means, which objects it computes rather than stores, and how it reacts when the
connection is lost.

The drive's checks that no stale target reaches the axis live here, each discarded RPDO an
event ("rpdo_discarded") counted in ``discarded_rpdo`` by reason:

- stale: RPDO1 carries the counter of the SYNC it is meant for (0x2002, mapped by our
  master; CiA 301's SYNC counter 0x1019 > 0). A target whose counter is not ahead of the
  last SYNC received is late and discarded; at SYNC c only the target for c is latched,
  one for a later SYNC (frames reordered around a SYNC) waits for its own. So every latched
  target is the one meant for its SYNC, and the latched targets only ever get newer.
- window: CiA 301's synchronous window 0x1007 (us, 0 = off): a synchronous RPDO received
  later than the window after the last SYNC is discarded.

Where neither applies (a master that maps no 0x2002), a late target that still gets latched
cannot step the axis back: CSP holds the demand where the reference falls behind it
(``hil_mock.csp``).
"""

from __future__ import annotations

import struct
import threading
import time
from collections.abc import Callable
from typing import Any, ClassVar, cast

import canopen
from canopen.nmt import NMT_STATES, NmtSlave
from canopen.sdo import SdoAbortedError

from hil_mock.events import EventLog
from hil_mock.od import SYNC_COB_ID, od_int, stored_int
from hil_mock.pdo import (
    LiveGetter,
    PdoEntry,
    PdoTables,
    TpdoMode,
    apply_rpdo,
    check_pdo_write,
    read_pdo_tables,
    send_async_tpdos,
    send_sync_tpdos,
)

__all__ = [
    "Cia301Node",
    "DriveNmt",
    "EMCY_RPDO_TIMEOUT",
    "EMCY_HEARTBEAT",
    "EMCY_COMMUNICATION",
]

# EMCY error codes of CiA 301
EMCY_RPDO_TIMEOUT = 0x8250  # RPDO timeout
EMCY_HEARTBEAT = 0x8130  # life guard or heartbeat error
EMCY_COMMUNICATION = 0x8100  # communication, generic (NMT left OPERATIONAL)

FrameHandler = Callable[[int, bytes | bytearray, float], None]  # a canopen subscriber


class DriveNmt(NmtSlave):
    """NmtSlave whose heartbeat runs on the drive's own clock, not a python-can thread;
    it remembers the state before the last NMT command (for what leaving a state means)."""

    state_before = "INITIALISING"

    def on_command(self, can_id: int, data: bytes | bytearray, timestamp: float) -> None:
        """canopen's NMT command handling, the state before it kept."""
        self.state_before = self.state
        super().on_command(can_id, data, timestamp)

    def start_heartbeat(self, heartbeat_time_ms: int) -> None:
        """Keep the period only: the node produces the heartbeat on its own clock."""
        self._heartbeat_time_ms = heartbeat_time_ms

    def stop_heartbeat(self) -> None:
        """Nothing to stop: no heartbeat thread runs."""

    def update_heartbeat(self) -> None:
        """Nothing to update: no heartbeat thread runs."""


class _Wiring:
    """How a node joins and leaves a canopen Network, on an owner's clock or its own
    (``Cia301Node``'s; apart only to keep the class readable)."""

    # what Cia301Node gives the methods below
    node_id: int
    node: canopen.LocalNode
    network: canopen.Network | None
    clock: float
    lock: threading.RLock
    _own_clock: Callable[[], float] | None
    _ticker: threading.Thread | None
    _ticker_stop: threading.Event
    _sync_cob: int | None
    _hb_cob: int | None
    _pdo: PdoTables
    _boot: Callable[[float], None]
    tick: Callable[[float], None]
    _on_nmt_after: FrameHandler
    _on_rpdo: FrameHandler
    _on_sync_frame: FrameHandler
    _on_hb_frame: FrameHandler

    @property
    def _net(self) -> canopen.Network:
        """The network ``attach`` joined (every frame this node sends comes after it)."""
        assert self.network is not None
        return self.network

    def attach(self, network: canopen.Network, t: float | None = None) -> None:
        """Join ``network`` (a canopen Network over a python-can bus) and boot.

        Parameters
        ----------
        network : canopen.Network whose bus is set (``network.connect(...)``)
        t : float or None, the time of the boot [s] on the clock of an owner that stamps
            ``clock`` before it hands the node a frame and calls ``tick`` itself
            (``DriveRack``, ``CanServoSystem``). None, on a network of your own: the node
            keeps its own time, the wall clock since now; every frame is stamped with it
            as it arrives, and a daemon thread calls ``tick`` every millisecond (heartbeat,
            SYNC supervision, ramps), both under ``lock``, until ``detach``
        """
        own = t is None
        if own:
            t0 = time.perf_counter()
            self._own_clock = lambda: time.perf_counter() - t0
        with self.lock:
            self.network = network
            network.add_node(self.node)
            self._sync_cob = None
            self._subscribe_sync(SYNC_COB_ID)
            network.subscribe(0, self._on_nmt_after)
            self._boot(0.0 if t is None else t)
        if own:
            self._ticker_stop.clear()
            self._ticker = threading.Thread(
                target=self._run_own_clock, name=f"zts-drive-{self.node_id}", daemon=True
            )
            self._ticker.start()

    def _run_own_clock(self) -> None:
        """The own clock's thread: a tick every millisecond until ``detach``."""
        clock = cast(Callable[[], float], self._own_clock)
        while not self._ticker_stop.wait(1e-3):
            with self.lock:
                self.tick(clock())

    def detach(self) -> None:
        """Leave the network ``attach`` joined: the own clock's thread stops, the node's
        subscriptions end. Idempotent."""
        if self._ticker is not None:
            self._ticker_stop.set()
            self._ticker.join(timeout=1.0)
            self._ticker = None
        with self.lock:
            network = self.network
            if network is None:
                return
            for cob in list(self._pdo.rpdo):
                network.unsubscribe(cob, self._on_rpdo)
            if self._sync_cob is not None:
                network.unsubscribe(self._sync_cob, self._on_sync_frame)
            if self._hb_cob is not None:
                network.unsubscribe(self._hb_cob, self._on_hb_frame)
            network.unsubscribe(0, self._on_nmt_after)
            del network[self.node_id]
            self.network = None
            self._sync_cob = self._hb_cob = None
            self._own_clock = None

    def _stamp(self) -> None:
        """A frame has arrived: on the own clock, it is now (an owner stamped ``clock``)."""
        own = self._own_clock
        if own is not None:
            self.clock = own()

    def _subscribe_sync(self, cob_id: int) -> None:
        """Consume SYNC on ``cob_id`` (0x1005 bits 0-10) instead of the present one."""
        if self._sync_cob == cob_id:
            return
        if self._sync_cob is not None:
            self._net.unsubscribe(self._sync_cob, self._on_sync_frame)
        self._sync_cob = cob_id
        self._net.subscribe(cob_id, self._on_sync_frame)


class Cia301Node(_Wiring):
    """A CANopen device on canopen's LocalNode, on the run's clock, for a device profile.

    Parameters
    ----------
    node_id : int in 1..127 (checked by the caller)
    od : the device's object dictionary
    events : EventLog, where the node records discarded RPDOs and a lost heartbeat

    Notes
    -----
    The subclass calls ``_reset_state`` once its own parameters are set (it resets the
    profile's state too) and implements ``on_sync``. Frames carry no time: whoever hands
    the node a frame sets ``clock`` first.
    """

    # Objects the device computes rather than stores: index -> getter (the profile's).
    _LIVE: ClassVar[dict[int, LiveGetter]] = {}

    def __init__(self, node_id: int, od: canopen.ObjectDictionary, events: EventLog) -> None:
        self.node_id = node_id
        self.node = canopen.LocalNode(node_id, od)
        # The stock NmtSlave starts heartbeats on a python-can periodic thread: replace it
        # before the node joins a network, and take 0x1017 writes ourselves.
        self.node._write_callbacks.remove(self.node.nmt.on_write)
        self.node.nmt = DriveNmt(node_id, self.node)
        self.node.add_write_callback(self._on_write)
        self._remap_after_write = False
        self._node_set_data = self.node.set_data
        self.node.set_data = self._set_data  # type: ignore[method-assign]  # wraps canopen's
        # the SDO server is subscribed when the node joins a network: wrap it first
        self._sdo_on_request = self.node.sdo.on_request
        self.node.sdo.on_request = self._serve_sdo  # type: ignore[method-assign]  # as above
        self._sync_cob: int | None = None
        self.node.add_read_callback(self._on_read)
        self.events = events
        self.network: canopen.Network | None = None
        self.clock = 0.0  # the run's time [s] as last seen (frames carry no time)
        # frames and ticks from different threads (a user's Notifier, the own clock) take
        # turns: every frame handler and tick holds it
        self.lock = threading.RLock()
        self._own_clock: Callable[[], float] | None = None  # set by attach(network) alone
        self._ticker: threading.Thread | None = None
        self._ticker_stop = threading.Event()
        self._hb_cob: int | None = None

    # ------------------------------------------------------------------ state
    def _reset_state(self) -> None:
        """The communication state at power-on (a subclass extends it with its own)."""
        self.last_sync: float | None = None
        self._sync_counter: int | None = None
        self._rpdo_pending: dict[int, bytes] = {}
        self.missed_rpdo = 0  # RPDOs not there at their SYNC and never arriving later
        self._missed_outstanding = 0
        self.duplicate_rpdo = 0
        self.discarded_rpdo = {"stale": 0, "window": 0}
        self._targets_ahead: dict[int, bytes] = {}  # tagged targets by their SYNC counter
        self.early_sync = 0
        self.sync_count = 0  # SYNCs acted on
        self.missed_sync = 0
        self._next_hb: float | None = None
        self._hb_consumer_last: float | None = None
        self._hb_consumer_lost = False
        self._params: dict[tuple[int, int], int] = {}
        self._decoders: dict[tuple[int, int], Callable[[bytes], Any]] = {}
        self._pdo = PdoTables()

    def tick(self, t: float) -> None:
        """Time passes to t [s] (the profile's: heartbeat, supervision, its own motion)."""
        raise NotImplementedError

    def _serve_sdo(self, can_id: int, data: bytes, timestamp: float) -> None:
        # CiA 301: in STOPPED only NMT and error control (heartbeat) are served
        with self.lock:
            self._stamp()
            if self.node.nmt.state != "STOPPED":
                self._sdo_on_request(can_id, data, timestamp)

    def _boot(self, t: float) -> None:
        """Power-on / reset node: the OD back to its defaults, the state reset, boot-up
        message, PRE-OPERATIONAL."""
        self.node.data_store.clear()
        self._reset_state()
        self.clock = t
        self.node.nmt.send_command(0x80)  # INITIALISING -> PRE-OPERATIONAL, sends nothing
        self._net.send_message(0x700 + self.node_id, bytes([0]))  # boot-up

    # ------------------------------------------------------------------ OD callbacks
    def _on_read(self, index: int, subindex: int, od: Any) -> int | None:
        getter = self._LIVE.get(index)  # the values the device computes, None: stored ones
        return None if getter is None else getter(self)

    def _set_data(
        self, index: int, subindex: int, data: bytes, check_writable: bool = False
    ) -> None:
        # LocalNode stores a value after the write callbacks: a PDO communication parameter
        # written in OPERATIONAL re-reads the PDO tables once it is stored
        self._node_set_data(index, subindex, data, check_writable=check_writable)
        if self._remap_after_write:
            self._remap_after_write = False
            self._read_pdo_config()

    def _on_write(self, index: int, subindex: int, od: Any, data: bytes) -> None:
        # the value is stored after the callbacks run: drop the cache, read it when needed
        if 0x1400 <= index <= 0x1BFF:
            check_pdo_write(self.node, index, subindex, data)
            if index & 0xFF00 in (0x1400, 0x1800) and self.node.nmt.state == "OPERATIONAL":
                self._remap_after_write = True  # takes effect now, not at the next NMT start
        self._params.pop((index, subindex), None)
        if index == 0x1005:
            cob = struct.unpack_from("<I", data)[0]
            if cob & 0x40000000 or cob & 0x20000000:
                raise SdoAbortedError(0x06090030)  # a drive does not produce SYNC; 11-bit only
            if self.network is not None:
                self._subscribe_sync(cob & 0x7FF)
        elif index == 0x1017:
            self._next_hb = None  # restart the producer at the next tick
        elif index == 0x1016:
            if subindex == 1 and self.network is not None:
                producer = (struct.unpack_from("<I", data)[0] >> 16) & 0x7F
                if self._hb_cob is not None:
                    self.network.unsubscribe(self._hb_cob, self._on_hb_frame)
                    self._hb_cob = None
                if producer:
                    self._hb_cob = 0x700 + producer
                    self.network.subscribe(self._hb_cob, self._on_hb_frame)
        else:
            self._on_application_write(index, subindex, data)

    def _on_application_write(self, index: int, subindex: int, data: bytes) -> None:
        """A write outside the communication objects above (the profile's to act on)."""

    def _param(self, index: int, subindex: int = 0) -> int:
        """A configuration value, cached until the object is written again."""
        key = (index, subindex)
        value = self._params.get(key)
        if value is None:
            value = self._params[key] = od_int(self.node, index, subindex)
        return value

    def _stored_int(self, index: int, subindex: int = 0) -> int:
        """A stored (not live) value, straight from the data store (``od.stored_int``)."""
        return stored_int(self.node, self._decoders, index, subindex)

    # ------------------------------------------------------------------ NMT
    def _on_nmt_after(self, can_id: int, data: bytes | bytearray, timestamp: float) -> None:
        with self.lock:
            self._stamp()
            self._nmt_command(data)

    def _nmt_command(self, data: bytes | bytearray) -> None:
        """What an NMT command means beyond the state canopen's NmtSlave set."""
        cmd, target = data[0], data[1]
        if target not in (0, self.node_id):
            return
        before = cast(DriveNmt, self.node.nmt).state_before
        if cmd == 0x81:  # reset node (application): everything boots again
            self._boot(self.clock)
        elif cmd == 0x82:  # reset communication: the communication area only
            self._reset_communication(self.clock, before)
        elif cmd == 0x01:
            self._read_pdo_config()
        elif cmd in (0x02, 0x80) and before == "OPERATIONAL":
            self._left_operational(self.clock, "STOPPED" if cmd == 0x02 else "PRE-OPERATIONAL")

    def _left_operational(self, t: float, nmt: str) -> None:
        """Leaving OPERATIONAL (for ``nmt``) at t [s]: no SYNC is supervised any more (a
        profile extends it: with the power stage on it is a loss of the connection)."""
        self.last_sync = None  # SYNC supervision runs in OPERATIONAL only

    def _abort_connection(self, t: float, code: int, detail: str) -> None:
        """The profile's reaction to a lost connection (CiA 402: 0x6007)."""

    def _reset_communication(self, t: float, before: str) -> None:
        """NMT reset communication: 0x1000-0x1FFF back to their defaults, boot-up, PRE-OP.

        The application area (0x2000-0x9FFF) and the profile's state stay as they were;
        leaving OPERATIONAL is ``_left_operational``'s.
        """
        for index in [i for i in self.node.data_store if i < 0x2000]:
            del self.node.data_store[index]
        self._params.clear()
        self._subscribe_sync(SYNC_COB_ID)
        for cob in list(self._pdo.rpdo):
            self._net.unsubscribe(cob, self._on_rpdo)
        self._pdo = PdoTables()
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

    # ------------------------------------------------------------------ PDOs
    def _read_pdo_config(self) -> None:
        """Read the PDO tables from the own OD (what the master wrote by SDO)."""
        for cob in list(self._pdo.rpdo):
            self._net.unsubscribe(cob, self._on_rpdo)
        self._pdo = read_pdo_tables(self.node, self._LIVE)
        for cob in self._pdo.rpdo:
            self._net.subscribe(cob, self._on_rpdo)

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

    def _controlword(self, cw: int) -> None:
        """A controlword 0x6040 written by RPDO, for the profile's state machine."""

    def _apply_rpdo(self, cob: int, raw: bytes | bytearray) -> None:
        apply_rpdo(self.node, self._pdo, self._params, cob, raw, self._controlword)

    def _on_rpdo(self, can_id: int, data: bytes | bytearray, timestamp: float) -> None:
        with self.lock:
            self._stamp()
            if self.node.nmt.state == "OPERATIONAL":
                self._rpdo_received(can_id, data)

    def _rpdo_received(self, can_id: int, data: bytes | bytearray) -> None:
        """An RPDO in OPERATIONAL: the window, the stale check, kept until its SYNC."""
        window_us = self._param(0x1007)
        if window_us and self.last_sync is not None:
            if self.clock - self.last_sync > window_us * 1e-6 + 1e-12:
                self._late_arrival()
                late_us = (self.clock - self.last_sync) * 1e6
                self._discard(
                    "window", f"0x{can_id:03X} {late_us:.0f} us after SYNC, window {window_us} us"
                )
                return
        tag_at = self._pdo.tag_offset
        # the counter means something only where SYNC carries one (0x1019 > 0, CiA 301)
        tagged = tag_at is not None and self._param(0x1019) > 0
        if tag_at is not None and can_id == self._pdo.target_cob and tagged and len(data) > tag_at:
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
        if can_id in self._pdo.rpdo_async:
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

    # ------------------------------------------------------------------ SYNC
    def _on_sync_frame(self, can_id: int, data: bytes | bytearray, timestamp: float) -> None:
        with self.lock:
            self._stamp()
            self.on_sync(self.clock, data[0] if len(data) else None)

    def on_sync(self, t: float, counter: int | None = None) -> None:
        """SYNC at time t [s] with CiA 301's counter (or None): the profile's to implement
        with the steps below (``_accept_sync``, ``_pending_at_sync``, ``_apply_pending``,
        ``_send_sync_tpdos``)."""
        raise NotImplementedError

    def _accept_sync(self, t: float, counter: int | None, period: float) -> bool:
        """Count a SYNC at t [s] (``period`` [s] apart): False for one to ignore.

        A SYNC with the counter of the last one (a repeat) or an older one (late) is
        ignored; without a counter every SYNC is a SYNC (CiA 301 gives no way to tell a
        repeat), and missed ones are counted by the gap.
        """
        if self.last_sync is not None:
            gap = t - self.last_sync
            if counter is not None and self._sync_counter is not None:
                overflow = self._param(0x1019) or 256
                ahead = (counter - self._sync_counter) % overflow
                if ahead == 0 or ahead > overflow // 2:
                    # a repeat, or an older SYNC arriving late: acting on it would move
                    # the axis on stale data
                    self.early_sync += 1
                    return False
                self.missed_sync += ahead - 1
            else:
                self.missed_sync += max(0, round(gap / period) - 1)
        self._sync_counter = counter
        self.sync_count += 1
        self.clock = t
        return True

    def _pending_at_sync(self, counter: int | None) -> dict[int, bytes]:
        """The RPDOs pending at the SYNC with ``counter``: the tagged target meant for it
        joins them, older tagged ones are discarded as stale."""
        pending = self._rpdo_pending
        target_cob = self._pdo.target_cob  # None: no RPDO maps the target (none is tagged)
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
        return pending

    def _apply_pending(self, pending: dict[int, bytes]) -> None:
        """Apply the pending RPDOs' data (at SYNC, in the order they came)."""
        for cob, raw in pending.items():
            self._apply_rpdo(cob, raw)

    def _count_missing_rpdos(self, pending: dict[int, bytes]) -> None:
        """Every RPDO of the mapping not in ``pending`` is missing at this SYNC."""
        for cob in self._pdo.rpdo:
            if cob not in pending:
                self.missed_rpdo += 1
                self._missed_outstanding += 1

    def _send_sync_tpdos(self, t: float) -> None:
        """The synchronous TPDOs due at this SYNC (CiA 301 types 0 and 1-240)."""
        send_sync_tpdos(self._pdo, t, self._tpdo_payload, self._send_tpdo)

    def _async_tpdos(self, t: float) -> None:
        """The asynchronous TPDOs due at t [s] (CiA 301 types 254, 255)."""
        send_async_tpdos(self._pdo, t, self._tpdo_payload, self._send_tpdo)

    def _tpdo_payload(self, cob: int, entries: list[PdoEntry]) -> bytes:
        packer, live = self._pdo.tpdo_live[cob]
        # packed here rather than by LocalNode.get_data per entry: this runs for every
        # drive at every SYNC and the generic path costs more than the rest of the cycle
        if live is None:
            return b"".join(self.node.get_data(i, s) for i, s, _ in entries)
        return packer.pack(*[get(self) for get in live])

    def _send_tpdo(self, cob: int, payload: bytes, mode: TpdoMode, t: float) -> None:
        mode.last_payload = payload
        mode.last_sent = t
        self._net.send_message(cob, payload)

    # ------------------------------------------------------------------ heartbeat
    def _on_hb_frame(self, can_id: int, data: bytes | bytearray, timestamp: float) -> None:
        with self.lock:
            self._stamp()
            self.on_heartbeat(can_id - 0x700, self.clock)

    def on_heartbeat(self, producer_id: int, t: float) -> None:
        """A heartbeat of ``producer_id`` was received at t [s] (consumer 0x1016)."""
        entry = self._param(0x1016, 1)
        if entry and (entry >> 16) & 0x7F == producer_id:
            self._hb_consumer_last = t
            self._hb_consumer_lost = False

    def _heartbeat(self, t: float, nmt: str) -> None:
        """Time passes to t [s] in NMT state ``nmt``: the heartbeat producer 0x1017 sends
        when due, the consumer 0x1016 times out (a lost connection)."""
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
