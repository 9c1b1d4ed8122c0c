"""A cantools DBC of the CANopen frames the mock puts on the bus, so logged frames decode.

Messages per drive n: RPDO1 (0x200 + n: controlword, target position, target
SYNC counter), RPDO2 (0x300 + n:
velocity offset, sent with velocity feedforward only), TPDO1 (0x180 + n:
statusword, position actual value), TPDO2 (0x280 + n: velocity actual value, following
error actual value), expedited SDO request and response (0x600 + n, 0x580 + n), EMCY
(0x80 + n) and heartbeat (0x700 + n); plus SYNC (0x80, with its counter), NMT (0x000) and
the master's heartbeat. Positions are scaled from encoder counts to rad (factor
1 / COUNTS_PER_RAD), velocities to rad/s; the layout follows ``hil_mock.od``. With
``fd`` every message is a CAN FD frame (the DBC's BusType "CAN FD", each message's
VFrameFormat StandardCAN_FD, bit-rate switch on), as the mock sends them with ``fd=True``.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path

from cantools.database.can import Database, Message, Node, Signal
from cantools.database.can.formats.dbc.dbc_attribute import DbcAttribute
from cantools.database.can.formats.dbc.dbc_attribute_definition import DbcAttributeDefinition
from cantools.database.can.formats.dbc.dbc_specifics import DbcSpecifics
from cantools.database.conversion import BaseConversion
from cantools.database.namedsignalvalue import NamedSignalValue

from hil_mock.errors import CanConfigError
from hil_mock.od import (
    ACCELERATION_OFFSET,
    COUNTS_PER_RAD,
    FEEDFORWARD_RPDO,
    MASTER_RPDO_MAPPING,
    SYNC_COB_ID,
    TPDO_MAPPING,
)

__all__ = ["SIGNALS", "build_dbc", "export_dbc"]

# OD index -> (signal name, signed, scale, unit)
SIGNALS = {
    0x6040: ("Controlword", False, 1.0, ""),
    0x607A: ("TargetPosition", True, 1.0 / COUNTS_PER_RAD, "rad"),
    0x2002: ("TargetSyncCounter", False, 1.0, ""),
    0x60B1: ("VelocityOffset", True, 1.0 / COUNTS_PER_RAD, "rad/s"),
    0x2001: ("AccelerationOffset", True, 1.0 / COUNTS_PER_RAD, "rad/s^2"),
    0x6041: ("Statusword", False, 1.0, ""),
    0x6064: ("PositionActual", True, 1.0 / COUNTS_PER_RAD, "rad"),
    0x606C: ("VelocityActual", True, 1.0 / COUNTS_PER_RAD, "rad/s"),
    0x60F4: ("FollowingError", True, 1.0 / COUNTS_PER_RAD, "rad"),
}
_Choices = OrderedDict[int, str | NamedSignalValue]  # what cantools takes as choices
_NMT_COMMANDS: _Choices = OrderedDict(
    [
        (1, "StartRemoteNode"),
        (2, "StopRemoteNode"),
        (128, "EnterPreOperational"),
        (129, "ResetNode"),
        (130, "ResetCommunication"),
    ]
)
_NMT_CHOICES: _Choices = OrderedDict(
    [(0, "BootUp"), (4, "Stopped"), (5, "Operational"), (127, "PreOperational")]
)


def _signal(
    name: str,
    start: int,
    length: int,
    signed: bool = False,
    scale: float = 1.0,
    unit: str = "",
    choices: _Choices | None = None,
) -> Signal:
    return Signal(
        name,
        start,
        length,
        byte_order="little_endian",
        is_signed=signed,
        conversion=BaseConversion.factory(scale=scale, offset=0, choices=choices),
        unit=unit or None,
    )


def _pdo_message(
    prefix: str,
    number: int,
    cob: int,
    entries: Sequence[tuple[int, int, int]],
    sender: str,
    receiver: str,
) -> Message:
    signals, bit = [], 0
    for index, _subindex, bits in entries:
        name, signed, scale, unit = SIGNALS[index]
        sig = _signal(name, bit, bits, signed, scale, unit)
        sig.receivers.append(receiver)
        signals.append(sig)
        bit += bits
    node = cob & 0x7F
    return Message(
        cob,
        f"{prefix}{number}_node{node}",
        bit // 8,
        signals,
        senders=[sender],
        send_type="Cyclic",
    )


def _can_fd() -> DbcSpecifics:
    """The DBC attribute that makes a database CAN FD: cantools then writes each message's
    VFrameFormat from its ``is_fd`` (and the CANFD_BRS definition, default 1)."""
    bus_type = DbcAttributeDefinition("BusType", default_value="CAN", type_name="STRING")
    return DbcSpecifics(
        attributes=OrderedDict(BusType=DbcAttribute("CAN FD", bus_type)),
        attribute_definitions=OrderedDict(BusType=bus_type),
    )


def build_dbc(
    axes: int = 6,
    master_id: int = 127,
    acceleration_feedforward: bool = False,
    fd: bool = False,
) -> Database:
    """The cantools database of ``axes`` drives (node ids 1..axes) and the master.

    ``acceleration_feedforward`` describes RPDO2 with the acceleration offset (8 bytes)
    instead of the velocity offset alone (4 bytes); ``fd`` makes every message a CAN FD
    frame (what the mock sends with ``fd=True``).

    Raises
    ------
    CanConfigError
        If ``axes`` is not in 1..126 or the master id collides with a drive.
    """
    if not isinstance(axes, int) or not 1 <= axes <= 126:
        raise CanConfigError(f"axes must be an integer in 1..126, got {axes!r}")
    if not axes < master_id <= 127:
        raise CanConfigError(f"master id {master_id} must be in {axes + 1}..127")
    # SYNC: a 1-byte counter when 0x1019 > 0; a SYNC without one (0 bytes) decodes with
    # cantools' allow_truncated=True (no signal)
    messages = [
        Message(SYNC_COB_ID, "SYNC", 1, [_signal("Counter", 0, 8)], senders=["master"]),
        Message(
            0x000,
            "NMT",
            2,
            [
                _signal("Command", 0, 8, choices=_NMT_COMMANDS),
                _signal("NodeId", 8, 8),  # 0: all nodes
            ],
            senders=["master"],
        ),
    ]
    nodes = [Node("master")]
    for n in range(1, axes + 1):
        drive = f"drive{n}"
        nodes.append(Node(drive))
        ff_number, ff_base, ff_entries = FEEDFORWARD_RPDO
        extra = [ACCELERATION_OFFSET] if acceleration_feedforward else []
        rpdos = MASTER_RPDO_MAPPING + [(ff_number, ff_base, ff_entries + extra)]
        for number, base, entries in rpdos:
            messages.append(_pdo_message("RPDO", number, base + n, entries, "master", drive))
        for number, base, entries in TPDO_MAPPING:
            messages.append(_pdo_message("TPDO", number, base + n, entries, drive, "master"))
        for cob, name, sender in ((0x600 + n, "SDO_rx", "master"), (0x580 + n, "SDO_tx", drive)):
            # expedited SDO: command specifier, index, subindex, up to 4 data bytes
            messages.append(
                Message(
                    cob,
                    f"{name}_node{n}",
                    8,
                    [
                        _signal("Command", 0, 8),
                        _signal("Index", 8, 16),
                        _signal("Subindex", 24, 8),
                        _signal("Data", 32, 32),
                    ],
                    senders=[sender],
                )
            )
        messages.append(
            Message(
                0x80 + n,
                f"EMCY_node{n}",
                8,
                [
                    _signal("ErrorCode", 0, 16),
                    _signal("ErrorRegister", 16, 8),
                    _signal("VendorError", 24, 40),
                ],
                senders=[drive],
            )
        )
        messages.append(
            Message(
                0x700 + n,
                f"Heartbeat_node{n}",
                1,
                [_signal("NmtState", 0, 7, choices=_NMT_CHOICES)],
                senders=[drive],
            )
        )
    messages.append(
        Message(
            0x700 + master_id,
            "Heartbeat_master",
            1,
            [_signal("NmtState", 0, 7, choices=_NMT_CHOICES)],
            senders=["master"],
        )
    )
    if not fd:
        return Database(messages=messages, nodes=nodes)
    for message in messages:
        message.is_fd = True
    return Database(messages=messages, nodes=nodes, dbc_specifics=_can_fd())


def export_dbc(
    out: str | Path, axes: int = 6, acceleration_feedforward: bool = False, fd: bool = False
) -> Path:
    """Write the DBC to ``out`` (a file path) and return it."""
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    db = build_dbc(axes, acceleration_feedforward=acceleration_feedforward, fd=fd)
    path.write_text(db.as_dbc_string(), encoding="ascii")
    return path
