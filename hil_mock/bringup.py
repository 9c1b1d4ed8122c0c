"""Bringing a drive up from the master's side by SDO: configuration, PDO mapping, CSP, enable.

What the master writes to each drive (canopen's SDO client): heartbeat producer 0x1017 and
consumer 0x1016, communication cycle period 0x1006, the SYNC counter's overflow 0x1019,
interpolation period 0x60C2, the joint's limits 0x607D, 0x607F, 0x60C5 where it has them,
the PDO mapping of ``hil_mock.od`` (canopen's PdoMap.save), mode of operation 0x6060 = 8
(CSP). After NMT start it sets the target to the actual
position, so that enabling does not move the axis, and steps the drive through shutdown,
switch on and enable operation, each state read back from the statusword.
"""

from __future__ import annotations

import struct
from typing import Any, NamedTuple

import canopen
from canopen.profiles.p402 import State402

from hil_mock.errors import BringUpError, CanConfigError
from hil_mock.od import (
    ACCELERATION_OFFSET,
    DEVICE_TYPE,
    FEEDFORWARD_RPDO,
    MASTER_RPDO_MAPPING,
    MODE_CSP,
    TARGET_SYNC_COUNTER,
    TPDO_MAPPING,
    JointLimits,
)

__all__ = [
    "CW_QUICK_STOP",
    "CW_SHUTDOWN",
    "CW_SWITCH_ON",
    "CW_ENABLE",
    "CW_DISABLE_VOLTAGE",
    "CW_FAULT_RESET",
    "SYNC_COUNTER_OVERFLOW",
    "PdoHandle",
    "DrivePdos",
    "decode_state",
    "interpolation_period",
    "pdo_struct",
    "configure_drive",
    "select_csp",
    "hold_at_actual",
    "enable_operation",
]

# canopen's CiA 402 controlword codes (its CW_SWITCH_ON_DISABLED is the fault reset bit)
CW_QUICK_STOP = State402.CW_QUICK_STOP
CW_SHUTDOWN = State402.CW_SHUTDOWN
CW_SWITCH_ON = State402.CW_SWITCH_ON
CW_ENABLE = State402.CW_OPERATION_ENABLED
CW_DISABLE_VOLTAGE = State402.CW_DISABLE_VOLTAGE
CW_FAULT_RESET = State402.CW_SWITCH_ON_DISABLED
SYNC_COUNTER_OVERFLOW = 240  # SYNC carries a counter 1..240 (CiA 301, 0x1019)


class PdoHandle(NamedTuple):
    """A PDO map of a drive as the master holds it: the map, a struct packing its
    variables (None: canopen's per-variable access) and the variables, in order."""

    pdo: Any  # canopen.pdo.PdoMap
    packer: struct.Struct | None
    variables: tuple[Any, ...]


class DrivePdos(NamedTuple):
    """A configured drive's PDOs: the TPDOs of ``TPDO_MAPPING`` in order, RPDO1
    (controlword, target, target SYNC counter) and RPDO2 (the feedforward offsets)."""

    tpdos: list[PdoHandle]
    rpdo: PdoHandle
    feedforward: PdoHandle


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


def pdo_struct(pdo: Any) -> struct.Struct | None:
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


def configure_drive(
    node: canopen.RemoteNode,
    *,
    heartbeat_ms: int,
    consumer_heartbeat: int,
    cycle_period_us: int,
    interpolation: tuple[int, int],
    velocity_feedforward: bool,
    acceleration_feedforward: bool,
    limits: JointLimits | None = None,
) -> DrivePdos:
    """Check that ``node`` is a CiA 402 servo drive with CSP, write its communication
    configuration and its PDO mapping (all synchronous, every SYNC) by SDO.

    Parameters
    ----------
    node : the drive as the master's canopen RemoteNode
    heartbeat_ms : int > 0, the drive's heartbeat period 0x1017 [ms]
    consumer_heartbeat : int, 0x1016 sub 1: the master's node id << 16 | timeout [ms]
    cycle_period_us : int, communication cycle period 0x1006 [us]
    interpolation : (value, index) of the interpolation period 0x60C2
    velocity_feedforward : bool, RPDO2 (velocity offset 0x60B1) valid
    acceleration_feedforward : bool, RPDO2 carries the acceleration offset 0x2001 too
    limits : JointLimits or None, written to 0x607D, 0x607F and 0x60C5 (None: the drive's
        own, its EDS defaults)

    Returns
    -------
    DrivePdos, the PDO maps the cycle sends and receives

    Raises
    ------
    BringUpError
        Naming the node when it is no servo drive or lacks CSP.
    """
    nid, sdo = node.id, node.sdo
    device_type = sdo[0x1000].raw
    if device_type != DEVICE_TYPE:
        raise BringUpError(
            f"node {nid}: device type 0x{device_type:08X} is not a CiA 402 servo drive"
        )
    if not sdo[0x6502].raw & (1 << 7):
        raise BringUpError(f"node {nid}: supported drive modes 0x6502 lack CSP (bit 7)")
    sdo[0x1017].raw = heartbeat_ms
    sdo[0x1016][1].raw = consumer_heartbeat
    sdo[0x1006].raw = cycle_period_us
    sdo[0x1019].raw = SYNC_COUNTER_OVERFLOW
    sdo[0x60C2][1].raw = interpolation[0]
    sdo[0x60C2][2].raw = interpolation[1]
    if limits is not None:
        lo, hi, speed, acceleration = limits.counts()
        sdo[0x607D][1].raw = lo
        sdo[0x607D][2].raw = hi
        sdo[0x607F].raw = speed
        sdo[0x60C5].raw = acceleration
    node.rpdo.read()
    node.tpdo.read()
    rpdos = MASTER_RPDO_MAPPING + [FEEDFORWARD_RPDO]
    for maps, table in ((node.rpdo, rpdos), (node.tpdo, TPDO_MAPPING)):
        for number, base, entries in table:
            pdo = maps[number]
            pdo.clear()
            optional = (number, base, entries) == FEEDFORWARD_RPDO
            if optional and acceleration_feedforward:
                entries = entries + [ACCELERATION_OFFSET]
            for index, subindex, _ in entries:
                pdo.add_variable(index, subindex)
            pdo.trans_type = 1  # synchronous, every SYNC
            pdo.enabled = velocity_feedforward if optional else True
        maps.save()
    tpdos = []
    for number, _, entries in TPDO_MAPPING:
        pdo = node.tpdo[number]
        # the mapped variables of each TPDO, looked up once (lookups scan the map)
        tpdos.append(PdoHandle(pdo, pdo_struct(pdo), tuple(pdo[i] for i, _, _ in entries)))
    rpdo = node.rpdo[MASTER_RPDO_MAPPING[0][0]]
    variables = (rpdo[0x6040], rpdo[0x607A], rpdo[TARGET_SYNC_COUNTER[0]])
    ff = node.rpdo[FEEDFORWARD_RPDO[0]]
    ff_vars: tuple[Any, ...] = (ff[0x60B1],)
    if acceleration_feedforward:
        ff_vars += (ff[ACCELERATION_OFFSET[0]],)
    return DrivePdos(
        tpdos, PdoHandle(rpdo, pdo_struct(rpdo), variables), PdoHandle(ff, pdo_struct(ff), ff_vars)
    )


def select_csp(node: canopen.RemoteNode) -> None:
    """Mode of operation 0x6060 = CSP, read back from 0x6061.

    Raises
    ------
    BringUpError
        When the drive does not display CSP.
    """
    node.sdo[0x6060].raw = MODE_CSP
    if node.sdo[0x6061].raw != MODE_CSP:
        raise BringUpError(f"node {node.id}: modes of operation display is not CSP (8)")


def hold_at_actual(node: canopen.RemoteNode) -> int:
    """Set the target 0x607A to the position actual value 0x6064; return it [counts]."""
    actual: int = node.sdo[0x6064].raw
    node.sdo[0x607A].raw = actual
    return actual


def enable_operation(node: canopen.RemoteNode) -> str:
    """Shutdown, switch on, enable operation by controlword 0x6040, each state read back
    from the statusword 0x6041; return the state reached (OPERATION ENABLED).

    Raises
    ------
    BringUpError
        Naming the node, the controlword and the state it gave instead.
    """
    sdo = node.sdo
    state = "UNKNOWN"
    for cw, expected in (
        (CW_SHUTDOWN, "READY TO SWITCH ON"),
        (CW_SWITCH_ON, "SWITCHED ON"),
        (CW_ENABLE, "OPERATION ENABLED"),
    ):
        sdo[0x6040].raw = cw
        state = decode_state(sdo[0x6041].raw)
        if state != expected:
            raise BringUpError(
                f"node {node.id}: controlword 0x{cw:04X} gave {state}, expected {expected}"
            )
    return state
