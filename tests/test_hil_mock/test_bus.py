"""Opening a python-can bus by name (hil_mock.bus): the virtual one is the cheap-copy bus,
one python-can cannot open is one clear error naming it."""

import uuid

import can
import pytest

from hil_mock.bus import open_bus
from hil_mock.errors import CanConfigError
from hil_mock.wire import CopyingVirtualBus


def test_virtual_is_the_copying_bus_and_frames_cross_it():
    channel = f"zts-test-{uuid.uuid4().hex}"
    a, b = open_bus("virtual", channel), open_bus("virtual", channel)
    try:
        assert isinstance(a, CopyingVirtualBus)
        a.send(can.Message(arbitration_id=0x181, data=b"\x01\x02", is_extended_id=False))
        got = b.recv(1.0)
        assert got is not None and got.arbitration_id == 0x181 and got.data == b"\x01\x02"
        assert a.recv(0) is None  # a sender does not receive its own frames
    finally:
        a.shutdown()
        b.shutdown()


def test_an_interface_python_can_cannot_open_is_named():
    with pytest.raises(CanConfigError, match="'no-such-interface' channel 'x'"):
        open_bus("no-such-interface", "x")


def test_udp_multicast_without_a_channel_is_python_cans_default_group():
    from can.interfaces.udp_multicast.bus import UdpMulticastBus

    from hil_mock.bus import UDP_MULTICAST_GROUP

    assert UDP_MULTICAST_GROUP == UdpMulticastBus.DEFAULT_GROUP_IPv4
    a, b = open_bus("udp_multicast", None), open_bus("udp_multicast", UDP_MULTICAST_GROUP)
    try:
        a.send(can.Message(arbitration_id=0x7A5, data=b"\x05", is_extended_id=False))
        got = b.recv(2.0)
        while got is not None and got.arbitration_id != 0x7A5:  # another run's frames
            got = b.recv(2.0)
        assert got is not None and got.data == b"\x05"  # the same group
    finally:
        a.shutdown()
        b.shutdown()
