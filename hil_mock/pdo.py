"""The mock drive's PDOs (CiA 301): the mapping tables, the rules a write keeps, transmission.

A drive reads its PDO tables from its own object dictionary (what the master wrote by SDO)
when NMT starts it, or when a PDO communication parameter is written in OPERATIONAL
(``read_pdo_tables``). The tables say, per RPDO COB-ID, the mapped entries and how each
is written (``rpdo_plan``), and per TPDO how it is packed and when it is sent
(``TpdoMode``). A write to 0x1400-0x1BFF is checked against CiA 301's mapping procedure
first (``check_pdo_write``): a write that breaks it is aborted with the standard's code.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterable
from typing import Any, cast

import canopen
from canopen.sdo import SdoAbortedError

from hil_mock.od import TARGET_SYNC_COUNTER, od_int, od_variable

__all__ = [
    "PdoEntry",
    "PlanEntry",
    "LiveGetter",
    "STORE",
    "CONTROLWORD",
    "GENERIC",
    "TpdoMode",
    "PdoTables",
    "rpdo_plan",
    "check_pdo_write",
    "read_pdo_tables",
    "apply_rpdo",
    "send_sync_tpdos",
    "send_async_tpdos",
]

PdoEntry = tuple[int, int, int]
"""A mapped object: (index, subindex, length [bytes])."""
PlanEntry = tuple[int, int, int, int, int]
"""How an RPDO entry is written: (index, subindex, start byte, end byte, kind)."""
LiveGetter = Callable[[Any], int]
"""The getter of an object the drive computes rather than stores (drive -> value)."""

# How an RPDO entry is written (``apply_rpdo``): stored only, the controlword
# (stored and handed to the state machine), or canopen's set_data with every callback.
STORE, CONTROLWORD, GENERIC = 0, 1, 2
# Objects whose write does more than store the value (the drive's ``_on_write``): the
# interpolation period and the mode (CiA 402), COB-ID SYNC and the heartbeat (CiA 301).
_ACTIVE_OBJECTS = {0x60C2, 0x6060, 0x1005, 0x1016, 0x1017}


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


TpdoPayload = Callable[[int, list[PdoEntry]], bytes]
"""A TPDO's payload now: (COB-ID, its mapped entries) -> bytes."""
TpdoSend = Callable[[int, bytes, TpdoMode, float], None]
"""Send a TPDO: (COB-ID, payload, its TpdoMode, which records what was sent, t [s])."""


class PdoTables:
    """The PDO mapping in force, by COB-ID (empty until NMT start reads it).

    Attributes
    ----------
    rpdo : dict COB-ID -> list of PdoEntry, the valid RPDOs' mapped entries
    rpdo_plan : dict COB-ID -> list of PlanEntry, how each entry is written
    rpdo_async : set of COB-IDs, the RPDOs of type 254/255 (applied on receipt)
    tpdo : list of (COB-ID, struct format, list of PdoEntry), the valid TPDOs
    tpdo_live : dict COB-ID -> (packer, getters or None): the TPDO's packer and the
        getters of its live values (None: some of the mapped objects are stored ones)
    tpdo_mode : dict COB-ID -> TpdoMode, 0x18xx sub 2, 3, 5
    target_cob, feedforward_cob : COB-ID of the RPDO that maps the target position
        0x607A, and of the one that maps the velocity offset 0x60B1 (None: none does)
    tag_offset : int or None, byte of the target SYNC counter 0x2002 in the target RPDO
    acceleration_mapped : bool, the velocity-offset RPDO maps the acceleration offset too
    """

    __slots__ = (
        "rpdo",
        "rpdo_plan",
        "rpdo_async",
        "tpdo",
        "tpdo_live",
        "tpdo_mode",
        "target_cob",
        "feedforward_cob",
        "tag_offset",
        "acceleration_mapped",
    )

    def __init__(self) -> None:
        self.rpdo: dict[int, list[PdoEntry]] = {}
        self.rpdo_plan: dict[int, list[PlanEntry]] = {}
        self.rpdo_async: set[int] = set()
        self.tpdo: list[tuple[int, str, list[PdoEntry]]] = []
        self.tpdo_live: dict[int, tuple[struct.Struct, tuple[LiveGetter, ...] | None]] = {}
        self.tpdo_mode: dict[int, TpdoMode] = {}
        self.target_cob: int | None = None
        self.feedforward_cob: int | None = None
        self.tag_offset: int | None = None
        self.acceleration_mapped = False


def _struct_code(od: canopen.ObjectDictionary, index: int, subindex: int) -> str:
    var = od_variable(od, index, subindex)
    return cast(str, var.STRUCT_TYPES[var.data_type].format[-1])


def rpdo_plan(entries: Iterable[PdoEntry]) -> list[PlanEntry]:
    """(index, subindex, start byte, end byte, kind) of each mapped entry of an RPDO."""
    plan, pos = [], 0
    for index, subindex, nbytes in entries:
        if index == 0x6040:
            kind = CONTROLWORD
        elif index in _ACTIVE_OBJECTS or 0x1400 <= index <= 0x1BFF:
            kind = GENERIC
        else:
            kind = STORE
        plan.append((index, subindex, pos, pos + nbytes, kind))
        pos += nbytes
    return plan


def check_pdo_write(node: canopen.LocalNode, index: int, subindex: int, data: bytes) -> None:
    """CiA 301's PDO (re)configuration rules; a write that breaks one is aborted.

    COB-ID (sub 1) of a valid PDO: only bit 31 (not valid) may change (0x06090030). The
    inhibit time of a TPDO (0x18xx sub 3) only while it is not valid (0x06090030, as
    CANopenNode answers too). Mapping entries: only while the PDO is not valid and sub 0
    is 0 (0x08000022); each names an existing, mappable object of that length
    (0x06040041). Sub 0: at most 8 entries (0x06090030) of at most 64 bits together
    (0x06040042).

    Raises
    ------
    canopen.SdoAbortedError
        With the abort code of the rule the write breaks.
    """
    base = index & 0xFF00
    com = index - 0x200 if base in (0x1600, 0x1A00) else index
    if com not in node.object_dictionary:
        return
    valid = not od_int(node, com, 1) & 0x80000000
    value = int.from_bytes(data[:4].ljust(4, b"\0"), "little")
    if base in (0x1400, 0x1800) and subindex == 1:
        if (
            valid
            and not value & 0x80000000
            and value & 0x1FFFFFFF != (od_int(node, com, 1) & 0x1FFFFFFF)
        ):
            raise SdoAbortedError(0x06090030)  # the COB-ID of a valid PDO stays
        return
    if base == 0x1800 and subindex == 3 and valid:
        raise SdoAbortedError(0x06090030)  # CiA 301: no new inhibit time while the PDO exists
    if base not in (0x1600, 0x1A00):
        return
    if subindex == 0:
        count = data[0]
        if count > 8:
            raise SdoAbortedError(0x06090030)
        if count and valid:
            raise SdoAbortedError(0x08000022)
        bits = sum(od_int(node, index, k) & 0xFF for k in range(1, count + 1))
        if bits > 64:
            raise SdoAbortedError(0x06040042)  # more than a classic PDO carries
        return
    if valid or od_int(node, index, 0) != 0:
        raise SdoAbortedError(0x08000022)  # invalidate the PDO and clear sub 0 first
    if value == 0:
        return
    target, sub, length = value >> 16, (value >> 8) & 0xFF, value & 0xFF
    od = node.object_dictionary
    var = od.get(target)
    if var is not None and not isinstance(var, canopen.objectdictionary.ODVariable):
        var = var.get(sub) if hasattr(var, "get") else None
    if var is None or not var.pdo_mappable or len(var) != length:
        raise SdoAbortedError(0x06040041)  # no such object, or not mappable so


def read_pdo_tables(node: canopen.LocalNode, live: dict[int, LiveGetter]) -> PdoTables:
    """The PDO tables of the node's own object dictionary (what the master wrote by SDO).

    Parameters
    ----------
    node : the drive's LocalNode
    live : index -> getter of the objects the drive computes (a TPDO of only those is
        packed from the getters, not read entry by entry)

    Returns
    -------
    PdoTables
    """
    tables = PdoTables()
    for com, mp, receive in ((0x1400, 0x1600, True), (0x1800, 0x1A00, False)):
        for k in range(4):
            if com + k not in node.object_dictionary:
                continue
            cob = od_int(node, com + k, 1)
            if cob & 0x80000000:
                continue  # PDO not valid
            entries = []
            for sub in range(1, od_int(node, mp + k, 0) + 1):
                m = od_int(node, mp + k, sub)
                entries.append((m >> 16, (m >> 8) & 0xFF, (m & 0xFF) // 8))
            trans = od_int(node, com + k, 2)
            if receive:
                _add_rpdo(tables, cob & 0x7FF, entries, trans)
            else:
                od = node.object_dictionary
                fmt = "<" + "".join(_struct_code(od, i, s) for i, s, _ in entries)
                getters = tuple(live.get(i) for i, _, _ in entries)
                packed = cast(tuple[LiveGetter, ...], getters) if None not in getters else None
                tables.tpdo.append((cob & 0x7FF, fmt, entries))
                tables.tpdo_live[cob & 0x7FF] = (struct.Struct(fmt), packed)
                tables.tpdo_mode[cob & 0x7FF] = TpdoMode(
                    trans,
                    od_int(node, com + k, 3) * 1e-4,  # inhibit time [100 us]
                    od_int(node, com + k, 5) * 1e-3,  # event timer [ms]
                )
    return tables


def _add_rpdo(tables: PdoTables, cob: int, entries: list[PdoEntry], trans: int) -> None:
    if trans >= 254:
        tables.rpdo_async.add(cob)  # applied on receipt
    tables.rpdo[cob] = entries
    tables.rpdo_plan[cob] = rpdo_plan(entries)
    mapped = {i for i, _, _ in entries}
    if 0x607A in mapped:
        tables.target_cob = cob
        tables.tag_offset = None
        offset = 0
        for index, subindex, nbytes in entries:
            if (index, subindex) == TARGET_SYNC_COUNTER[:2] and nbytes == 1:
                tables.tag_offset = offset
            offset += nbytes
    if 0x60B1 in mapped:
        tables.feedforward_cob = cob
        tables.acceleration_mapped = 0x2001 in mapped


def apply_rpdo(
    node: canopen.LocalNode,
    tables: PdoTables,
    params: dict[tuple[int, int], int],
    cob: int,
    raw: bytes | bytearray,
    controlword: Callable[[int], None],
) -> None:
    """Write an RPDO's mapped values into the object dictionary, as
    ``LocalNode.set_data`` per entry would (write callback, then store).

    The mapping was checked when it was written (existing, mappable, of its length):
    entries whose write means nothing but storing are stored directly (their entry in
    the ``params`` cache dropped), the controlword goes to ``controlword`` (the state
    machine); any other entry, or a node with write callbacks besides the drive's own,
    takes canopen's path. This runs for every drive at every SYNC, where the generic path
    costs a third of the drive's work.
    """
    plan = tables.rpdo_plan.get(cob)
    if plan is None or len(node._write_callbacks) != 1:
        pos = 0
        for index, subindex, nbytes in tables.rpdo.get(cob, ()):
            chunk = cast(bytes, raw[pos : pos + nbytes])  # canopen stores bytearrays too
            node.set_data(index, subindex, chunk)
            pos += nbytes
        return
    store = node.data_store
    for index, subindex, start, end, kind in plan:
        value = bytes(raw[start:end])
        if kind == GENERIC:
            node.set_data(index, subindex, value)
            continue
        params.pop((index, subindex), None)
        if kind == CONTROLWORD:
            controlword(int.from_bytes(value, "little"))
        entry = store.get(index)
        if entry is None:
            entry = store[index] = {}
        entry[subindex] = value


def send_sync_tpdos(tables: PdoTables, t: float, payload: TpdoPayload, send: TpdoSend) -> None:
    """At the SYNC at t [s]: send the synchronous TPDOs due (CiA 301 types 0 and 1-240)."""
    for cob, _, entries in tables.tpdo:
        mode = tables.tpdo_mode[cob]
        if mode.trans_type > 240:
            continue  # asynchronous: sent on its events (tick), not on SYNC
        mode.syncs += 1
        if mode.trans_type == 0:
            # synchronous acyclic: at the SYNC after the mapped values changed
            data = payload(cob, entries)
            if data != mode.last_payload:
                send(cob, data, mode, t)
        elif mode.syncs % mode.trans_type == 0:  # every n-th SYNC (CiA 301 types 1-240)
            send(cob, payload(cob, entries), mode, t)


def send_async_tpdos(tables: PdoTables, t: float, payload: TpdoPayload, send: TpdoSend) -> None:
    """At t [s]: send the TPDOs of type 254/255 due, on a change of the mapped values and
    on the event timer, never sooner than the inhibit time after the last one (CiA 301)."""
    for cob, _, entries in tables.tpdo:
        mode = tables.tpdo_mode[cob]
        if mode.trans_type <= 240:
            continue
        since = math.inf if mode.last_sent is None else t - mode.last_sent
        if since < mode.inhibit_s - 1e-9:
            continue
        data = payload(cob, entries)
        timer_due = mode.event_timer_s > 0 and since >= mode.event_timer_s - 1e-9
        if timer_due or data != mode.last_payload:
            send(cob, data, mode, t)
