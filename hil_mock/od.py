"""The mock drive's object dictionary (built with canopen), its EDS export, reading values.

The drive runs cyclic synchronous position mode (CSP, 0x6060 = 8) with this PDO mapping
(the master writes the same mapping by SDO at bring-up, so the defaults and the
configured values agree):

- RPDO1 (COB-ID 0x200 + node): controlword 0x6040 (16 bit), target position 0x607A (32 bit),
  CiA 402's own CSP layout, which any CANopen master enables as it is. Our master maps the
  manufacturer-specific target SYNC counter 0x2002 (8 bit) behind them
  (``MASTER_RPDO_MAPPING``): the counter of the SYNC the target is for, so a drive can tell
  a late (stale) target from the current one (CiA 402 gives a PDO no sequence number; the
  SYNC counter is CiA 301's);
- TPDO1 (COB-ID 0x180 + node): statusword 0x6041 (16 bit), position actual value 0x6064 (32);
- TPDO2 (COB-ID 0x280 + node): velocity actual value 0x606C (32), following error actual
  value 0x60F4 (32);
- RPDO2 (COB-ID 0x300 + node, not valid unless the master enables it): velocity offset
  0x60B1 (32), the velocity feedforward of CSP, and optionally the manufacturer-specific
  acceleration offset 0x2001 (32) [inc/s^2] (CiA 402 has no acceleration offset object).

All are synchronous (transmission type 1): RPDO data is applied at the next SYNC,
TPDOs are sent on every SYNC. Positions are encoder counts, velocities counts/s.

The limits CSP clamps the demand to (``hil_mock.csp``) are on by default, with the figures
of joint a6 of the reference robot (``modelica_like_models.robot``: the widest range, the
highest speed and acceleration of its six joints, so every joint's moves fit): software
position limits 0x607D +-6.1087 rad, max profile velocity 0x607F 3.8223 rad/s, max
acceleration 0x60C5 7.6446 rad/s^2 (its rated speed from rest in 0.5 s).
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple, cast

import canopen
from canopen import objectdictionary as cod
from canopen.objectdictionary import datatypes as dt

from hil_mock.errors import CanConfigError

__all__ = [
    "ENCODER_INCREMENTS",
    "COUNTS_PER_RAD",
    "MODE_CSP",
    "SYNC_COB_ID",
    "RPDO_MAPPING",
    "FEEDFORWARD_RPDO",
    "ACCELERATION_OFFSET",
    "TARGET_SYNC_COUNTER",
    "MASTER_RPDO_MAPPING",
    "JointLimits",
    "REFERENCE_JOINT",
    "PDO_NOT_VALID",
    "TPDO_MAPPING",
    "DEVICE_TYPE",
    "build_od",
    "export_eds",
    "check_node_id",
    "od_variable",
    "od_int",
    "stored_int",
]

# A 20-bit absolute encoder per joint revolution: one count is 5.99e-6 rad.
ENCODER_INCREMENTS = 2**20
COUNTS_PER_RAD = ENCODER_INCREMENTS / (2.0 * math.pi)
MODE_CSP = 8  # CiA 402 modes of operation: cyclic synchronous position
SYNC_COB_ID = 0x80
DEVICE_TYPE = 0x00020192  # CiA 402 (0x0192), servo drive (additional information 0x0002)

# (PDO number, COB-ID base, [(index, subindex, bits), ...])
TARGET_SYNC_COUNTER = (0x2002, 0, 8)  # the SYNC counter (0x1019) the target is meant for
RPDO_MAPPING = [(1, 0x200, [(0x6040, 0, 16), (0x607A, 0, 32)])]  # the EDS default
# what our master maps: the target SYNC counter behind the target
MASTER_RPDO_MAPPING = [(1, 0x200, [(0x6040, 0, 16), (0x607A, 0, 32), TARGET_SYNC_COUNTER])]
FEEDFORWARD_RPDO = (2, 0x300, [(0x60B1, 0, 32)])  # optional: velocity offset [inc/s]
ACCELERATION_OFFSET = (0x2001, 0, 32)  # optional second entry of RPDO2 [inc/s^2]
PDO_NOT_VALID = 0x80000000


class JointLimits(NamedTuple):
    """A joint's limits, which a drive in CSP clamps its demand to (``hil_mock.csp``).

    Its fields (autodoc lists them; an Attributes section would describe them twice):

    - ``position_min_rad``, ``position_max_rad``: software position limits 0x607D [rad]
    - ``velocity_rad_s`` > 0: max profile velocity 0x607F [rad/s]
    - ``acceleration_rad_s2`` > 0: max acceleration 0x60C5 [rad/s^2]
    """

    position_min_rad: float
    position_max_rad: float
    velocity_rad_s: float
    acceleration_rad_s2: float

    def counts(self) -> tuple[int, int, int, int]:
        """(0x607D sub 1, 0x607D sub 2, 0x607F, 0x60C5) in encoder counts, /s, /s^2.

        Raises
        ------
        CanConfigError
            Naming the value that is not finite, not in order, not > 0 or does not fit
            the object's 32 bits.
        """
        names = ("position_min_rad", "position_max_rad", "velocity_rad_s", "acceleration_rad_s2")
        for name, value in zip(names, self, strict=True):
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise CanConfigError(f"joint limit {name} = {value!r}: expected a finite number")
        if not self.position_min_rad < self.position_max_rad:
            raise CanConfigError(
                f"joint limits: position_min_rad = {self.position_min_rad!r} must be below "
                f"position_max_rad = {self.position_max_rad!r}"
            )
        out = tuple(round(x * COUNTS_PER_RAD) for x in self)
        for name, value, (lo, hi) in zip(
            names, out, ((-(2**31), 2**31 - 1),) * 2 + ((1, 2**32 - 1),) * 2, strict=True
        ):
            if not lo <= value <= hi:
                raise CanConfigError(
                    f"joint limit {name} = {getattr(self, name)!r} is {value} counts, outside "
                    f"{lo}..{hi} (the object's 32 bits; 1 count = {1 / COUNTS_PER_RAD:.3g} rad)"
                )
        return cast(tuple[int, int, int, int], out)


# The EDS defaults of 0x607D, 0x607F and 0x60C5: joint a6 of the reference robot (+-6.1087
# rad, 3.8223 rad/s, its rated speed from rest in 0.5 s)
REFERENCE_JOINT = JointLimits(-6.1087, 6.1087, 3.8223, 3.8223 / 0.5)
TPDO_MAPPING = [
    (1, 0x180, [(0x6041, 0, 16), (0x6064, 0, 32)]),
    (2, 0x280, [(0x606C, 0, 32), (0x60F4, 0, 32)]),
]


def check_node_id(node_id: int) -> int:
    """Return ``node_id`` if it is a valid CANopen node id (1..127), else raise."""
    if not isinstance(node_id, int) or isinstance(node_id, bool) or not 1 <= node_id <= 127:
        raise CanConfigError(f"CANopen node id must be an integer in 1..127, got {node_id!r}")
    return node_id


def od_variable(od: cod.ObjectDictionary, index: int, subindex: int = 0) -> Any:
    """The ODVariable of ``index``/``subindex`` (a variable, or a member of a record)."""
    var = od[index]
    if not isinstance(var, cod.ODVariable):
        var = var[subindex]
    return var


def od_int(node: canopen.LocalNode, index: int, subindex: int = 0) -> int:
    """An integer object's value as the node serves it (read callbacks included)."""
    var = od_variable(node.object_dictionary, index, subindex)
    return cast(int, var.decode_raw(node.get_data(index, subindex)))  # integer objects


def stored_int(
    node: canopen.LocalNode,
    decoders: dict[tuple[int, int], Callable[[bytes], Any]],
    index: int,
    subindex: int = 0,
) -> int:
    """A stored (not live) value, as ``od_int`` reads it, straight from the data store.

    For objects the drive does not compute (the RPDO-mapped targets and offsets),
    LocalNode.get_data finds nothing in the read callback and returns the stored bytes;
    this reads them without the lookups in between, each object's decoder kept in
    ``decoders``.
    """
    try:
        raw = node.data_store[index][subindex]
    except KeyError:
        return od_int(node, index, subindex)
    decode = decoders.get((index, subindex))
    if decode is None:
        decode = decoders[(index, subindex)] = od_variable(
            node.object_dictionary, index, subindex
        ).decode_raw
    return cast(int, decode(raw))  # the parameters read here are integer objects


def _var(
    name: str,
    index: int,
    subindex: int,
    data_type: int,
    access: str,
    default: int | None,
    *,
    pdo: bool = False,
    unit: str = "",
    relative_base: int | None = None,
    node_id: int = 1,
    not_valid: bool = False,
) -> cod.ODVariable:
    var = cod.ODVariable(name, index, subindex)
    var.data_type = data_type
    var.access_type = access
    var.pdo_mappable = pdo
    var.unit = unit
    if relative_base is not None:
        # COB-IDs are relative to the node id: the EDS says $NODEID+base, the live OD holds
        # the resolved value.
        var.relative = True
        base = relative_base | (PDO_NOT_VALID if not_valid else 0)
        var.default_raw = f"$NODEID+0x{base:X}"  # type: ignore[attr-defined]  # read by the EDS export
        var.default = base + node_id
    else:
        var.default = default
        if isinstance(default, int) and default < 0:
            # canopen writes a negative default in hex as "0x-3", which no EDS reader takes
            var.default_raw = str(default)  # type: ignore[attr-defined]
    return var


def _record(
    name: str, index: int, members: list[cod.ODVariable], array: bool = False
) -> cod.ODArray | cod.ODRecord:
    obj = cod.ODArray(name, index) if array else cod.ODRecord(name, index)
    for member in members:
        obj.add_member(member)
    return obj


def _pdo_objects(od: cod.ObjectDictionary, node_id: int, *, receive: bool) -> None:
    table = RPDO_MAPPING + [FEEDFORWARD_RPDO] if receive else TPDO_MAPPING
    com_base, map_base = (0x1400, 0x1600) if receive else (0x1800, 0x1A00)
    label = "RPDO" if receive else "TPDO"
    for number, cob_base, entries in table:
        optional = (number, cob_base, entries) == FEEDFORWARD_RPDO
        com = com_base + number - 1
        od.add_object(
            _record(
                f"{label}{number} communication parameter",
                com,
                [
                    _var("Highest sub-index supported", com, 0, dt.UNSIGNED8, "const", 5),
                    _var(
                        "COB-ID",
                        com,
                        1,
                        dt.UNSIGNED32,
                        "rw",
                        None,
                        relative_base=cob_base,
                        node_id=node_id,
                        not_valid=optional,
                    ),
                    _var("Transmission type", com, 2, dt.UNSIGNED8, "rw", 1),
                    _var("Inhibit time", com, 3, dt.UNSIGNED16, "rw", 0, unit="100 us"),
                    _var("Event timer", com, 5, dt.UNSIGNED16, "rw", 0, unit="ms"),
                ],
            )
        )
        mp = map_base + number - 1
        members = [_var("Number of mapped objects", mp, 0, dt.UNSIGNED8, "rw", len(entries))]
        for sub in range(1, 9):
            value = 0
            if sub <= len(entries):
                idx, subidx, bits = entries[sub - 1]
                value = (idx << 16) | (subidx << 8) | bits
            members.append(_var(f"Mapped object {sub}", mp, sub, dt.UNSIGNED32, "rw", value))
        od.add_object(_record(f"{label}{number} mapping parameter", mp, members))


def build_od(node_id: int = 1) -> cod.ObjectDictionary:
    """Build the object dictionary of one mock CiA 402 drive.

    Parameters
    ----------
    node_id : int in 1..127, the drive's CANopen node id (COB-IDs are relative to it)

    Returns
    -------
    canopen.objectdictionary.ObjectDictionary
        With the CiA 301 communication objects (0x1000-0x1A01) and the CiA 402 objects
        the drive uses; defaults are the values the drive starts with.

    Raises
    ------
    CanConfigError
        If ``node_id`` is not in 1..127.
    """
    check_node_id(node_id)
    od = cod.ObjectDictionary()
    od.node_id = node_id
    od.bitrate = 1_000_000
    _device_information(od)
    _communication_objects(od, node_id)
    _pdo_objects(od, node_id, receive=True)
    _pdo_objects(od, node_id, receive=False)
    _cia402_objects(od)
    return od


def _device_information(od: cod.ObjectDictionary) -> None:
    """The EDS's [DeviceInfo]: names, PDO counts and the keys CiA 306 makes mandatory."""
    od.device_information.vendor_name = "zts"
    od.device_information.product_name = "zts mock CiA 402 servo drive"
    od.device_information.nr_of_RXPDO = len(RPDO_MAPPING) + 1
    od.device_information.nr_of_TXPDO = len(TPDO_MAPPING)
    info = od.device_information  # the [DeviceInfo] keys CiA 306 makes mandatory
    info.vendor_number = 0
    info.product_number = 0x402
    info.revision_number = 0x00010000
    info.order_code = "zts-cia402"
    info.simple_boot_up_master = False
    info.simple_boot_up_slave = True
    info.granularity = 8
    info.dynamic_channels_supported = False
    info.group_messaging = False
    info.LSS_supported = False
    # a mock on a python-can bus takes every CiA 301 bit rate
    info.allowed_baudrates = {r * 1000 for r in (10, 20, 50, 125, 250, 500, 800, 1000)}


def _communication_objects(od: cod.ObjectDictionary, node_id: int) -> None:
    """The CiA 301 communication area 0x1000-0x1019 (the PDO objects come apart)."""
    add = od.add_object
    add(_var("Device type", 0x1000, 0, dt.UNSIGNED32, "ro", DEVICE_TYPE))
    add(_var("Error register", 0x1001, 0, dt.UNSIGNED8, "ro", 0))
    add(_var("COB-ID SYNC", 0x1005, 0, dt.UNSIGNED32, "rw", SYNC_COB_ID))
    add(_var("Communication cycle period", 0x1006, 0, dt.UNSIGNED32, "rw", 1000, unit="us"))
    # the drive sends EMCY on 0x80 + node id (canopen's producer)
    add(
        _var(
            "COB-ID EMCY",
            0x1014,
            0,
            dt.UNSIGNED32,
            "const",
            None,
            relative_base=0x80,
            node_id=node_id,
        )
    )
    # CiA 301: synchronous RPDOs received later than this after SYNC are discarded (0: off)
    add(_var("Synchronous window length", 0x1007, 0, dt.UNSIGNED32, "rw", 0, unit="us"))
    # SYNC with a counter 1..overflow lets a drive tell a late SYNC from a repeated one
    add(_var("Synchronous counter overflow value", 0x1019, 0, dt.UNSIGNED8, "rw", 0))
    add(
        _record(
            "Consumer heartbeat time",
            0x1016,
            [
                _var("Number of entries", 0x1016, 0, dt.UNSIGNED8, "ro", 1),
                # bits 16..23 node id of the producer, bits 0..15 time [ms]; 0 = unused
                _var("Consumer heartbeat time 1", 0x1016, 1, dt.UNSIGNED32, "rw", 0),
            ],
            array=True,
        )
    )
    add(_var("Producer heartbeat time", 0x1017, 0, dt.UNSIGNED16, "rw", 0, unit="ms"))
    add(
        _record(
            "Identity object",
            0x1018,
            [
                _var("Number of entries", 0x1018, 0, dt.UNSIGNED8, "ro", 4),
                _var("Vendor-ID", 0x1018, 1, dt.UNSIGNED32, "ro", 0),
                _var("Product code", 0x1018, 2, dt.UNSIGNED32, "ro", 0x402),
                _var("Revision number", 0x1018, 3, dt.UNSIGNED32, "ro", 0x00010000),
                _var("Serial number", 0x1018, 4, dt.UNSIGNED32, "ro", node_id),
            ],
        )
    )


def _cia402_objects(od: cod.ObjectDictionary) -> None:
    """The CiA 402 objects of a CSP servo drive (and the manufacturer-specific 0x2001,
    0x2002 that CSP here uses)."""
    add = od.add_object
    add(_var("Abort connection option code", 0x6007, 0, dt.INTEGER16, "rw", 1))
    add(_var("Error code", 0x603F, 0, dt.UNSIGNED16, "ro", 0, pdo=True))
    add(_var("Controlword", 0x6040, 0, dt.UNSIGNED16, "rw", 0, pdo=True))
    add(_var("Statusword", 0x6041, 0, dt.UNSIGNED16, "ro", 0, pdo=True))
    add(_var("Quick stop option code", 0x605A, 0, dt.INTEGER16, "rw", 2))
    add(_var("Fault reaction option code", 0x605E, 0, dt.INTEGER16, "rw", 2))
    add(_var("Modes of operation", 0x6060, 0, dt.INTEGER8, "rw", 0, pdo=True))
    add(_var("Modes of operation display", 0x6061, 0, dt.INTEGER8, "ro", 0, pdo=True))
    add(_var("Position demand value", 0x6062, 0, dt.INTEGER32, "ro", 0, pdo=True, unit="inc"))
    add(_var("Position actual value", 0x6064, 0, dt.INTEGER32, "ro", 0, pdo=True, unit="inc"))
    # 0.5 rad of following error for 10 ms is a fault: a gross error, well above the lag
    # of a plant-side servo (position gain 15 1/s at 3.8 rad/s lags 0.25 rad)
    add(
        _var(
            "Following error window",
            0x6065,
            0,
            dt.UNSIGNED32,
            "rw",
            round(0.5 * COUNTS_PER_RAD),
            unit="inc",
        )
    )
    add(_var("Following error time out", 0x6066, 0, dt.UNSIGNED16, "rw", 10, unit="ms"))
    add(_var("Velocity actual value", 0x606C, 0, dt.INTEGER32, "ro", 0, pdo=True, unit="inc/s"))
    add(_var("Target position", 0x607A, 0, dt.INTEGER32, "rw", 0, pdo=True, unit="inc"))
    add(_var("Velocity offset", 0x60B1, 0, dt.INTEGER32, "rw", 0, pdo=True, unit="inc/s"))
    add(_var("Acceleration offset", 0x2001, 0, dt.INTEGER32, "rw", 0, pdo=True, unit="inc/s^2"))
    add(_var("Target SYNC counter", 0x2002, 0, dt.UNSIGNED8, "rw", 0, pdo=True))
    # the limits CSP clamps the demand to (hil_mock.csp), joint a6 of the reference robot
    lo, hi, speed, acceleration = REFERENCE_JOINT.counts()
    add(
        _record(
            "Software position limit",
            0x607D,
            [
                _var("Highest sub-index supported", 0x607D, 0, dt.UNSIGNED8, "const", 2),
                _var("Min position limit", 0x607D, 1, dt.INTEGER32, "rw", lo, unit="inc"),
                _var("Max position limit", 0x607D, 2, dt.INTEGER32, "rw", hi, unit="inc"),
            ],
            array=True,
        )
    )
    add(_var("Max profile velocity", 0x607F, 0, dt.UNSIGNED32, "rw", speed, unit="inc/s"))
    add(_var("Max acceleration", 0x60C5, 0, dt.UNSIGNED32, "rw", acceleration, unit="inc/s^2"))
    # 20 rad/s^2: a stop from the reference robot's top joint speed (3.8 rad/s) in 0.19 s
    add(
        _var(
            "Quick stop deceleration",
            0x6085,
            0,
            dt.UNSIGNED32,
            "rw",
            round(20.0 * COUNTS_PER_RAD),
            unit="inc/s^2",
        )
    )
    add(
        _record(
            "Position encoder resolution",
            0x608F,
            [
                _var("Highest sub-index supported", 0x608F, 0, dt.UNSIGNED8, "const", 2),
                _var("Encoder increments", 0x608F, 1, dt.UNSIGNED32, "ro", ENCODER_INCREMENTS),
                _var("Motor revolutions", 0x608F, 2, dt.UNSIGNED32, "ro", 1),
            ],
        )
    )
    add(
        _record(
            "Interpolation time period",
            0x60C2,
            [
                _var("Highest sub-index supported", 0x60C2, 0, dt.UNSIGNED8, "const", 2),
                # period = value * 10^index s
                _var("Interpolation time period value", 0x60C2, 1, dt.UNSIGNED8, "rw", 1),
                _var("Interpolation time index", 0x60C2, 2, dt.INTEGER8, "rw", -3),
            ],
        )
    )
    add(
        _var("Following error actual value", 0x60F4, 0, dt.INTEGER32, "ro", 0, pdo=True, unit="inc")
    )
    add(_var("Supported drive modes", 0x6502, 0, dt.UNSIGNED32, "ro", 1 << 7))  # bit 7: CSP


def export_eds(out: str | Path) -> Path:
    """Write the drive's EDS (node-id relative COB-IDs) and return its path.

    Parameters
    ----------
    out : path of a directory (the file is ``zts_cia402_drive.eds`` inside) or of a file

    Returns
    -------
    pathlib.Path of the written file
    """
    from canopen.objectdictionary.eds import export_eds as _export

    path = Path(out)
    if path.suffix.lower() != ".eds":
        path.mkdir(parents=True, exist_ok=True)
        path = path / "zts_cia402_drive.eds"
    else:
        path.parent.mkdir(parents=True, exist_ok=True)
    # fixed dates make the exported file reproducible byte for byte
    info = {
        "FileName": path.name,
        "FileVersion": "1",
        "FileRevision": "0",
        "CreatedBy": "zts",
        "ModifiedBy": "zts",
        "CreationDate": "01-01-2026",
        "CreationTime": "12:00AM",
        "ModificationDate": "01-01-2026",
        "ModificationTime": "12:00AM",
        "EdsVersion": "4.2",
        "Description": "zts mock CiA 402 servo drive, cyclic synchronous position",
    }
    od = build_od(1)
    text = io.StringIO()
    _export(od, text, file_info=info)
    with open(path, "w", encoding="ascii") as fh:
        fh.write(_cia306(text.getvalue()))
    return path


def _cia306(text: str) -> str:
    """canopen's EDS made CiA 306 as the eds-utils validator reads it: PDOMapping as 0/1
    (canopen writes hex), mapping entries as 32-bit hex, no canopen-only "Unit" entries."""
    out = []
    section = ""
    for line in text.splitlines():
        if line.startswith("["):
            section = line.strip("[] ").upper()
        key, sep, value = line.partition("=")
        mapping_entry = section[:2] in ("16", "1A") and "SUB" in section and section[-1] != "0"
        if sep and key.strip() == "DefaultValue" and mapping_entry:
            line = f"DefaultValue=0x{int(value.strip(), 0):08X}"  # index, subindex, length
        elif sep and key.strip() == "PDOMapping":
            line = f"PDOMapping={int(value.strip(), 0)}"
        elif sep and key.strip() == "Unit":
            continue
        out.append(line)
    return "\n".join(out) + "\n"
