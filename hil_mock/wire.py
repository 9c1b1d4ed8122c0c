"""The wire between canopen and python-can: fault injection on send, the frame log, and
the bus's timing in virtual time.

canopen's Network sends through ``network.bus.send``; an ``InjectingBus`` stands in for
that bus, decides each frame's fate with the run's FaultInjector, writes what really goes
on the wire into the FrameLog, and forwards it to the python-can virtual bus. Receiving
stays with the python-can bus itself.

The frame log stamps each frame with the run's clock when it goes on the wire (virtual
time: the cycle time t_n; real time: seconds since the start) and keeps them in wire
order. It also sums each frame's worst-case bus time from the busmodel (the virtual bus
has no bit rate), so the load a run really put on the wire can be compared with the
model. Records are ``(t, id, flags, dlc, data)`` after can_msgs/Frame.

``BusWire`` is the wire in virtual time: python-can's virtual bus hands a frame to its
receivers at once, so there each frame instead waits in its sender's transmit queue, wins
the bus by arbitration, occupies it for its worst-case bit time (``busmodel.frame_time``:
the bit count of the bus model, stuffing included, at the nominal and, for CAN FD, the
data bit rate) and reaches the receivers at its end of frame:

    start_k = max(bus free, earliest ready head),  winner = lowest identifier among the
    queue heads ready at start_k (non-preemptive),  end_k = start_k + bits_k / bit rate

Each node's queue is first in, first out (as python-can's and SocketCAN's send queues
are): arbitration is between nodes, so the master's RPDOs keep their place before the
SYNC that latches them. With the frame log's records stamped at end of frame, a frame's
queueing delay is start_k - ready_k. A queue holds at most ``tx_queue_frames`` frames (a
CAN controller's send queue is bounded; python-can then refuses the frame): a frame sent
to a full queue never reaches the wire and is counted as an overflow, so an overloaded
run's memory stays bounded too.
"""

from __future__ import annotations

import itertools
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple, cast

import can
from can.interfaces.virtual import VirtualBus

from hil_mock.busmodel import frame_time
from hil_mock.errors import CanConfigError

if TYPE_CHECKING:
    from hil_mock.faults import FaultInjector

__all__ = [
    "FLAG_EXTENDED",
    "FLAG_RTR",
    "FLAG_ERROR",
    "FLAG_FD",
    "FLAG_BRS",
    "FrameRecord",
    "FrameLog",
    "CAN_FRAME_SCHEMA",
    "frame_message",
    "InjectingBus",
    "CopyingVirtualBus",
    "BusWire",
    "WireStats",
    "TX_QUEUE_FRAMES",
    "arbitration_key",
]

# frames one node's send queue holds in the wire model: 1024 classic 8-byte frames are
# 0.14 s of a 1 Mbit/s bus (SocketCAN's default queue is shorter; a bound is what matters)
TX_QUEUE_FRAMES = 1024

FLAG_EXTENDED = 1
FLAG_RTR = 2
FLAG_ERROR = 4
FLAG_FD = 8
FLAG_BRS = 16


class FrameRecord(NamedTuple):
    """One frame on the wire: t [s], id (COB-ID), flags (FLAG_* bits), dlc, data."""

    t: float
    id: int
    flags: int
    dlc: int
    data: bytes


# JSON Schema of one logged frame, modelled on ROS can_msgs/Frame (header stamp, id,
# is_rtr, is_extended, is_error, dlc, data), for an MCAP channel with JSON encoding.
CAN_FRAME_SCHEMA = {
    "title": "zts.can.Frame",
    "description": "A CAN frame as on the wire, after can_msgs/Frame",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
        },
        "id": {"type": "integer", "description": "arbitration id (COB-ID)"},
        "is_rtr": {"type": "boolean"},
        "is_extended": {"type": "boolean"},
        "is_error": {"type": "boolean"},
        "is_fd": {"type": "boolean"},
        "dlc": {"type": "integer"},
        "data": {"type": "array", "items": {"type": "integer", "minimum": 0, "maximum": 255}},
    },
}


def frame_message(record: FrameRecord) -> dict:
    """One frame record as a dict following ``CAN_FRAME_SCHEMA`` (time split into sec,
    nsec of the run's clock)."""
    ns = round(record.t * 1e9)
    return {
        "timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
        "id": record.id,
        "is_rtr": bool(record.flags & FLAG_RTR),
        "is_extended": bool(record.flags & FLAG_EXTENDED),
        "is_error": bool(record.flags & FLAG_ERROR),
        "is_fd": bool(record.flags & FLAG_FD),
        "dlc": record.dlc,
        "data": list(record.data),
    }


class FrameLog:
    """Frames in wire order, with the summed worst-case bus time they take [s].

    Parameters
    ----------
    bitrate : float > 0 [bit/s]
    fd : bool, frames are CAN FD with bit-rate switch
    data_bitrate : float or None, FD data-phase rate [bit/s]
    keep_records : bool, keep every frame (False: a long-running rack counts them only)
    """

    def __init__(
        self,
        bitrate: float,
        fd: bool = False,
        data_bitrate: float | None = None,
        keep_records: bool = True,
    ):
        self.keep_records = keep_records  # False: count frames and bus time only
        self.bitrate = float(bitrate)
        self.fd = fd
        self.data_bitrate = data_bitrate
        self.records: list[FrameRecord] = []
        self.count = 0  # frames wired since the start, drained ones included
        self._lock = threading.Lock()
        self.bus_busy_s = 0.0
        self._durations: dict[tuple[int, bool], float] = {}

    def append(self, t: float, msg: can.Message) -> None:
        """Log ``msg`` sent at t [s]."""
        data = bytes(msg.data)
        key = (len(data), msg.is_extended_id)
        duration = self._durations.get(key)
        if duration is None:
            duration = self._durations[key] = frame_time(
                len(data),
                self.bitrate,
                fd=self.fd,
                data_bitrate=self.data_bitrate,
                extended=msg.is_extended_id,
            )
        flags = (
            (FLAG_EXTENDED if msg.is_extended_id else 0)
            | (FLAG_RTR if msg.is_remote_frame else 0)
            | (FLAG_ERROR if msg.is_error_frame else 0)
            | ((FLAG_FD | FLAG_BRS) if self.fd else 0)
        )
        with self._lock:
            self.bus_busy_s += duration
            self.count += 1
            if self.keep_records:
                self.records.append(
                    FrameRecord(round(t, 9), msg.arbitration_id, flags, len(data), data)
                )

    def drain(self) -> list[FrameRecord]:
        """Hand over the records kept so far and forget them (bounded memory on long runs)."""
        with self._lock:
            out, self.records = self.records, []
        return out

    def __len__(self) -> int:
        return self.count


class CopyingVirtualBus(VirtualBus):
    """python-can's virtual bus, each receiver's copy of a frame made field by field.

    ``VirtualBus.send`` hands every other bus on the channel a ``copy.deepcopy`` of the
    message, which goes through the generic deepcopy machinery for the data bytearray and
    costs about as much as the rest of the frame's way through the mock. This copy is the
    same message (fields, fresh data bytearray, receive time, channel, is_rx) made directly.
    """

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        all_sent = True
        for bus_queue in self.channel:
            if bus_queue is self.queue and not self.receive_own_messages:
                continue
            copy = can.Message(
                timestamp=timestamp,
                arbitration_id=msg.arbitration_id,
                is_extended_id=msg.is_extended_id,
                is_remote_frame=msg.is_remote_frame,
                is_error_frame=msg.is_error_frame,
                channel=self.channel_id,
                dlc=msg.dlc,
                data=bytearray(msg.data),
                is_fd=msg.is_fd,
                is_rx=bus_queue is not self.queue,
                bitrate_switch=msg.bitrate_switch,
                error_state_indicator=msg.error_state_indicator,
            )
            try:
                bus_queue.put(copy, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")

    def take(self) -> can.Message | None:
        """The next received frame, or None at once if there is none: the in-process
        pump's poll, without ``recv``'s timeout loop, filters (none are set here) and
        debug log, which cost more than taking the frame."""
        if not self.queue.queue:  # the queue's deque: nothing there, no lock to take
            return None
        try:
            return self.queue.get_nowait()
        except queue.Empty:
            return None


class InjectingBus:
    """The bus object a canopen Network sends through.

    Parameters
    ----------
    bus : can.BusABC, the python-can bus frames go out on
    clock : callable returning the run's time [s]
    log : FrameLog
    injector : FaultInjector or None
    after_send : callable or None, called after every send (virtual time uses it to
        deliver frames synchronously, so an SDO request is answered before canopen waits)
    sender : int or None, node id of the one node sending here (the master); None when
        the sender is the drive named by each frame's COB-ID
    transmit : callable (bus, msg, t) or None, where a frame goes instead of straight onto
        python-can (virtual time with the wire model: into a ``BusWire`` queue, which calls
        ``deliver`` at its end of frame)
    """

    def __init__(
        self,
        bus: can.BusABC,
        clock: Callable[[], float],
        log: FrameLog,
        injector: FaultInjector | None = None,
        after_send: Callable[[], object] | None = None,
        sender: int | None = None,
        transmit: Callable[[InjectingBus, can.Message, float], None] | None = None,
    ) -> None:
        self.transmit = transmit
        self.bus = bus
        self.sender = sender
        self.clock = clock
        self.log = log
        self.injector = injector
        self.after_send = after_send
        self._held: can.Message | None = None
        self.channel_info = getattr(bus, "channel_info", "virtual")

    def wire(self, msg: can.Message, t: float) -> None:
        """Put ``msg`` on the wire at t [s]: log it and hand it to python-can (with a
        ``transmit`` hook: hand it to that, a copy of its bytes, to be delivered later)."""
        if self.transmit is not None:
            self.transmit(self, _snapshot(msg), t)
            return
        self.deliver(msg, t)

    def deliver(self, msg: can.Message, t: float) -> None:
        """Log ``msg`` at t [s] and hand it to python-can's bus (its receivers get it now)."""
        self.log.append(t, msg)
        self.bus.send(msg)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """canopen's send: apply the fault decision, then wire the frame(s)."""
        t = self.clock()
        action, delay = ("pass", 0.0)
        if self.injector is not None and self.injector.active:
            action, delay = self.injector.decide(t, msg.arbitration_id, self.sender)
        if action == "drop":
            pass
        elif action == "delay":  # decided by the injector
            cast("FaultInjector", self.injector).hold(t + delay, (self, _snapshot(msg)))
        elif action == "reorder" and self._held is None:
            self._held = _snapshot(msg)  # goes out right after the next frame from this sender
        else:
            self.wire(msg, t)
            if action == "duplicate":
                self.wire(msg, t)
            if self._held is not None:
                held, self._held = self._held, None
                self.wire(held, t)
        if self.after_send is not None:
            self.after_send()

    def shutdown(self) -> None:
        self.bus.shutdown()


def _snapshot(msg: can.Message) -> can.Message:
    """A frame held back by a fault keeps the bytes it was sent with.

    canopen transmits a PDO from its own data buffer and python-can keeps a bytearray it is
    given, so a held frame would otherwise go out with the values written after it was sent.
    """
    return can.Message(
        timestamp=msg.timestamp,
        arbitration_id=msg.arbitration_id,
        is_extended_id=msg.is_extended_id,
        is_remote_frame=msg.is_remote_frame,
        is_error_frame=msg.is_error_frame,
        channel=msg.channel,
        dlc=msg.dlc,
        data=bytes(msg.data),
        is_fd=msg.is_fd,
        bitrate_switch=msg.bitrate_switch,
        error_state_indicator=msg.error_state_indicator,
    )


def arbitration_key(can_id: int, extended: bool = False, remote: bool = False) -> tuple:
    """The order in which frames win arbitration (lower wins), bit by bit as on the wire.

    The 11 base identifier bits first; then a standard frame (RTR / IDE dominant) before
    an extended one with the same base (SRR / IDE recessive); then the 18 extension bits;
    a data frame before a remote frame of the same identifier (RTR recessive).

    >>> sorted([0x181, 0x080, 0x701, 0x201], key=arbitration_key)
    [128, 385, 513, 1793]
    """
    if extended:
        return (can_id >> 18, 1, can_id & 0x3FFFF, int(remote))
    return (can_id, 0, 0, int(remote))


class WireStats(NamedTuple):
    """What the wire did: frames sent, bus time busy [s], queueing delay (start of frame
    minus ready time) largest and summed [s], most frames waiting at once, frames still
    waiting or on the wire, frames refused by a full send queue."""

    frames: int
    busy_s: float
    max_queue_delay_s: float
    total_queue_delay_s: float
    max_backlog: int
    pending: int
    tx_overflow: int

    def to_dict(self) -> dict:
        d = self._asdict()
        d["mean_queue_delay_s"] = self.total_queue_delay_s / self.frames if self.frames else 0.0
        return d


class BusWire:
    """A CAN bus in virtual time: transmit queues, arbitration, bit time, end-of-frame
    delivery (see the module docstring for the rule).

    Parameters
    ----------
    bitrate : float > 0, nominal bit rate [bit/s]
    fd : bool, CAN FD frames with bit-rate switch
    data_bitrate : float >= bitrate or None, FD data-phase bit rate [bit/s]
    tx_queue_frames : int >= 1, the most frames one node's send queue holds

    Examples
    --------
    Three frames ready at once go out in identifier order, each after the one before:

    >>> import can
    >>> w, got = BusWire(1e6), []
    >>> for node, cob in ((1, 0x181), (127, 0x080), (2, 0x182)):
    ...     w.queue(node, 0.0, can.Message(arbitration_id=cob, data=b"\\0" * 8,
    ...                                    is_extended_id=False),
    ...             lambda s, e, m, tag: got.append((hex(m.arbitration_id), round(e * 1e6))))
    >>> w.run_until(1.0); got
    [('0x80', 135), ('0x181', 270), ('0x182', 405)]
    """

    def __init__(
        self,
        bitrate: float,
        fd: bool = False,
        data_bitrate: float | None = None,
        tx_queue_frames: int = TX_QUEUE_FRAMES,
    ):
        frame_time(0, bitrate, fd=fd, data_bitrate=data_bitrate)  # checks the rates
        if not isinstance(tx_queue_frames, int) or tx_queue_frames < 1:
            raise CanConfigError(
                f"tx_queue_frames must be an integer >= 1, got {tx_queue_frames!r}"
            )
        self.tx_queue_frames = tx_queue_frames
        self.tx_overflow = 0
        self.bitrate = float(bitrate)
        self.fd = fd
        self.data_bitrate = data_bitrate
        self._queues: dict[int, deque] = {}
        self._durations: dict[tuple[int, bool], float] = {}
        self._seq = itertools.count()
        self._free_at = 0.0  # the bus is idle from here on
        self._on_wire: tuple | None = None  # (start, end, item): started, not yet ended
        self._waiting = 0
        self._frames = 0
        self._busy = 0.0
        self._max_delay = 0.0
        self._total_delay = 0.0
        self._max_backlog = 0

    def duration(self, msg: can.Message) -> float:
        """The time ``msg`` occupies the bus [s] (the bus model's worst-case bits)."""
        key = (len(msg.data), msg.is_extended_id)
        d = self._durations.get(key)
        if d is None:
            d = self._durations[key] = frame_time(
                len(msg.data),
                self.bitrate,
                fd=self.fd,
                data_bitrate=self.data_bitrate,
                extended=msg.is_extended_id,
            )
        return d

    def queue(
        self,
        node: int,
        ready: float,
        msg: can.Message,
        deliver: Callable[[float, float, can.Message, object], None],
        tag: object = None,
    ) -> bool:
        """Put ``msg`` into ``node``'s transmit queue, ready at ``ready`` [s]; at its end of
        frame ``deliver(start, end, msg, tag)`` is called. Returns False (and counts an
        overflow) where the queue is full: the frame never goes out."""
        q = self._queues.get(node)
        if q is None:
            q = self._queues[node] = deque()
        if len(q) >= self.tx_queue_frames:
            self.tx_overflow += 1
            return False
        q.append((ready, next(self._seq), msg, deliver, tag))
        self._waiting += 1
        self._max_backlog = max(self._max_backlog, self._waiting)
        return True

    def pending(self) -> int:
        """Frames waiting in a queue or on the wire."""
        return self._waiting + (self._on_wire is not None)

    def _arbitrate(self) -> tuple[float, deque] | None:
        """The next start of frame and the queue whose head wins it, None if all are empty."""
        heads = [q for q in self._queues.values() if q]
        if not heads:
            return None
        start = max(self._free_at, min(q[0][0] for q in heads))
        ready = [q for q in heads if q[0][0] <= start + 1e-12]
        winner = min(
            ready,
            key=lambda q: (
                arbitration_key(
                    q[0][2].arbitration_id, q[0][2].is_extended_id, q[0][2].is_remote_frame
                ),
                q[0][1],
            ),
        )
        return start, winner

    def run_until(self, limit: float) -> None:
        """Let the bus run to time ``limit`` [s]: every frame whose end of frame is at or
        before it is delivered, in wire order; a frame started before ``limit`` and still
        on the wire finishes in a later call (no frame is preempted)."""
        while True:
            if self._on_wire is None:
                nxt = self._arbitrate()
                if nxt is None or nxt[0] >= limit - 1e-12:
                    return  # a frame starting at the limit competes with frames queued then
                start, q = nxt
                item = q.popleft()
                self._waiting -= 1
                end = start + self.duration(item[2])
                self._on_wire = (start, end, item)
                delay = start - item[0]
                self._total_delay += delay
                self._max_delay = max(self._max_delay, delay)
            start, end, item = self._on_wire
            if end > limit + 1e-12:
                return
            self._on_wire = None
            self._free_at = end
            self._frames += 1
            self._busy += end - start
            item[3](start, end, item[2], item[4])

    def stats(self) -> WireStats:
        """The figures so far."""
        return WireStats(
            self._frames,
            self._busy,
            self._max_delay,
            self._total_delay,
            self._max_backlog,
            self.pending(),
            self.tx_overflow,
        )
