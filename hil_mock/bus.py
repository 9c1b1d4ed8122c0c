"""Opening the python-can bus a master or a drive rack talks on (any interface, by name)."""

from __future__ import annotations

from typing import Any

import can

from hil_mock.errors import CanConfigError
from hil_mock.wire import CopyingVirtualBus

__all__ = ["open_bus", "UDP_MULTICAST_GROUP"]

UDP_MULTICAST_GROUP = "239.74.163.2"  # python-can's UdpMulticastBus.DEFAULT_GROUP_IPv4


def open_bus(
    interface: str,
    channel: str | None,
    *,
    bitrate: float | None = None,
    fd: bool = False,
    data_bitrate: float | None = None,
) -> can.BusABC:
    """A python-can bus on ``interface``/``channel`` (virtual, udp_multicast, socketcan, ...).

    ``channel`` None on udp_multicast is python-can's default group (239.74.163.2).

    Raises
    ------
    CanConfigError
        Naming the interface and channel when python-can cannot open them.
    """
    if interface == "udp_multicast" and channel is None:
        channel = UDP_MULTICAST_GROUP
    kwargs: dict[str, Any] = {"interface": interface, "channel": channel}
    if bitrate is not None:
        kwargs["bitrate"] = int(bitrate)
    if fd:
        kwargs["fd"] = True
        if data_bitrate is not None:
            kwargs["data_bitrate"] = int(data_bitrate)
    if interface == "virtual":
        # python-can's virtual bus with the cheap per-receiver copy, unbounded queues
        return CopyingVirtualBus(
            channel=channel,  # type: ignore[arg-type]  # None too: python-can keys channels by it
            receive_own_messages=False,
            rx_queue_size=0,
        )
    try:
        return can.Bus(**kwargs)
    except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
        raise CanConfigError(
            f"cannot open CAN interface {interface!r} channel {channel!r}: {exc}"
        ) from None
