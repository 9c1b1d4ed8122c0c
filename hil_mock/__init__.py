"""CiA 402 servo drives and a CANopen master on python-can, with faults and a bus model.

The names most code needs are importable from here (``from hil_mock import CanServoBlock,
CanServoSystem``), loaded on first use. Bottom to top: the bus model, object dictionary and
faults; CiA 301 (``cia301``, ``pdo``), the CiA 402 state machine (``cia402``) and CSP
interpolation (``csp``) put together in ``drive``; the master (``master``, ``bringup``,
``recovery``); the system on one bus (``system``, ``link``), the co-simulation block
(``block``) and the runs in virtual and real time (``timing``, ``realtime``, ``rack``).
"""

from typing import TYPE_CHECKING

from zts_fmu._exports import lazy_exports
from zts_fmu._version import __version__

if TYPE_CHECKING:
    from hil_mock.block import QUANTISATION_RAD, CanServoBlock
    from hil_mock.bus import open_bus
    from hil_mock.busmodel import BusLoad, bus_load
    from hil_mock.config import CanConfig
    from hil_mock.dbc import export_dbc
    from hil_mock.drive import Cia402Drive
    from hil_mock.errors import BringUpError, BusLoadError, CanConfigError, FaultSpecError
    from hil_mock.faults import parse_faults
    from hil_mock.master import Cia402Master
    from hil_mock.od import build_od, export_eds
    from hil_mock.rack import DriveRack
    from hil_mock.system import CanServoSystem
    from hil_mock.timing import run_realtime, run_virtual
    from hil_mock.trajectory import demo_trajectory

__all__ = [
    "__version__",
    "BringUpError",
    "BusLoad",
    "BusLoadError",
    "CanConfig",
    "CanConfigError",
    "CanServoBlock",
    "CanServoSystem",
    "Cia402Drive",
    "Cia402Master",
    "DriveRack",
    "FaultSpecError",
    "QUANTISATION_RAD",
    "build_od",
    "bus_load",
    "demo_trajectory",
    "export_dbc",
    "export_eds",
    "open_bus",
    "parse_faults",
    "run_realtime",
    "run_virtual",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
