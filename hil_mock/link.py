"""The CAN link of master and drives: their canopen Networks on python-can, frame delivery.

Every send goes through an ``InjectingBus`` (fault decision, frame log). With the drives in
this process both sides sit on one python-can virtual channel and frames are delivered
synchronously: after each master send (outside a cycle) or at the cycle's fixed points,
the channel is drained in a fixed order, drives first, then the master, until nothing
moves (``CanLink.pump``), each frame stamped with the run's clock. With the wire model
(virtual time) a frame instead joins its sender's transmit queue on the ``BusWire`` and
reaches its receivers at its end of frame, which becomes the run's time. With the drives
elsewhere (``interface``) the master is alone on that bus: a python-can Notifier thread
delivers its frames, or the real-time cycle takes them itself (``receive``).
"""

from __future__ import annotations

import time
from functools import partial
from typing import Any, cast

import can
import canopen

from hil_mock.bus import open_bus
from hil_mock.cycle_timing import CycleTiming, Tag
from hil_mock.drive import Cia402Drive
from hil_mock.faults import FaultInjector
from hil_mock.wire import BusWire, CopyingVirtualBus, FrameLog, InjectingBus

__all__ = ["CanLink"]


class _MasterDispatch(can.Listener):
    """Real time: feeds frames to the master's network, stamped with the run's clock."""

    def __init__(self, link: CanLink) -> None:
        self.link = link

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_error_frame or msg.is_remote_frame:
            return
        link = self.link
        link.master_net.notify(msg.arbitration_id, msg.data, link.clock())


class CanLink:
    """The master's and the drives' canopen Networks and the delivery of their frames.

    Parameters
    ----------
    log : FrameLog, every frame put on the wire
    injector : FaultInjector, the fate of every frame sent
    master_id : int, node id of the master (the sender of the master's frames)
    realtime : bool, the run's clock is the wall clock since now (else the virtual ``t``)
    channel : str, the python-can virtual channel of master and drives
    interface : str or None, a python-can interface: the master alone on it, the drives
        elsewhere (``bus_channel``, ``bitrate``, ``fd``, ``data_bitrate`` are its)
    wire : BusWire or None, virtual time: frames take their bit time on it
    timing : CycleTiming, what the wire measures of the cycles (tags, latencies)

    Attributes
    ----------
    t : float, the run's virtual time [s]
    master_net, rack_net : canopen.Network of the master and of the drives
    master_bus, rack_bus : their python-can buses (``rack_bus`` None: drives elsewhere)
    drives : list of Cia402Drive, the drives here (a frame delivered to them stamps their
        clocks)
    auto : bool, deliver after every master send (outside the cycles: canopen's blocking
        SDO client then finds its answer); False inside a cycle, which pumps itself
    """

    def __init__(
        self,
        log: FrameLog,
        injector: FaultInjector,
        master_id: int,
        *,
        realtime: bool,
        channel: str,
        interface: str | None,
        bus_channel: str | None,
        bitrate: float,
        fd: bool,
        data_bitrate: float | None,
        wire: BusWire | None,
        timing: CycleTiming,
    ) -> None:
        self.log = log
        self.master_id = master_id
        self.realtime = realtime
        self.interface = interface
        self.wire = wire
        self.timing = timing
        self.t = 0.0
        self._t0_wall = time.perf_counter()
        self.drives: list[Cia402Drive] = []
        self._pumping = False
        self._delivered = 0
        self.auto = True
        kw: dict[str, Any] = {"channel": channel, "receive_own_messages": False}
        self.master_bus: can.BusABC
        self.rack_bus: CopyingVirtualBus | None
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
        transmit = self._transmit if wire is not None else None
        self.master_net = canopen.Network()
        # canopen sends through any object with send(): the injecting wrapper, not a BusABC
        self.master_net.bus = InjectingBus(  # type: ignore[assignment]
            self.master_bus,
            self.clock,
            log,
            injector,
            after,
            sender=master_id,
            transmit=transmit,
        )
        self.rack_net = canopen.Network()
        # no rack bus where the drives are elsewhere: no drive here sends then
        self.rack_net.bus = InjectingBus(  # type: ignore[assignment]  # as above
            cast(can.BusABC, self.rack_bus),
            self.clock,
            log,
            injector,
            None,
            transmit=transmit,
        )
        self._notifiers: list[can.Notifier] = []
        if interface is not None:
            self._notifiers = [can.Notifier(self.master_bus, [_MasterDispatch(self)], timeout=0.05)]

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
        if self.auto:
            self.pump()

    def pump(self) -> None:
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
        if self.auto or self.wire is None:
            ibus.deliver(msg, t)
            return
        cob = msg.arbitration_id
        node = ibus.sender if ibus.sender is not None else cob & 0x7F
        tag = self.timing.tag(ibus.sender, cob)
        self.wire.queue(node, t, msg, partial(self._end_of_frame, ibus), tag)

    def _end_of_frame(
        self, ibus: InjectingBus, start: float, end: float, msg: can.Message, tag: Tag | None
    ) -> None:
        """Wire model: ``msg`` has left the bus at ``end`` [s]: its receivers get it now."""
        self.t = end
        kind, n = tag if tag is not None else (None, 0)
        if kind == "sync":
            self.timing.sync_ended(n, end)
        # the wire hands the frame to the receiving side itself: python-can's virtual bus
        # would deliver at once, which is what the wire replaces (and a queue round trip
        # per frame costs a third of the run)
        self.log.append(end, msg)
        self._delivered += 1  # as pump counts the frames python-can delivers
        try:
            if not (msg.is_error_frame or msg.is_remote_frame):
                if ibus.sender == self.master_id:
                    for d in self.drives:
                        d.clock = end
                    self.rack_net.notify(msg.arbitration_id, msg.data, end)
                else:
                    self.master_net.notify(msg.arbitration_id, msg.data, end)
        finally:
            self.timing.answering = None
        if kind == "tpdo":
            self.timing.tpdo_ended(n, end)

    def close(self) -> None:
        """Stop the Notifier thread, shut the buses down."""
        for n in self._notifiers:
            n.stop(timeout=1.0)
        self.master_bus.shutdown()
        if self.rack_bus is not None:
            self.rack_bus.shutdown()
