"""What a scenario says, resolved once into typed frozen objects (one per scenario section).

The scenario parser (cosim.experiment.scenario) checks every key; the resolver
(cosim.experiment.setup.settings_of) turns the checked values into the objects here, and
every module below reads its settings from them, never from the scenario's keys. This
module imports no scenario code, so the variant registry the parser uses can name these
types.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    from hil_mock.config import CanConfig
    from zts_fmu.motion.limits import HardLimits

__all__ = [
    "RunSettings",
    "PlantSettings",
    "PathSettings",
    "ProfileSettings",
    "ShaperSpec",
    "ZtdSettings",
    "TrackerSettings",
    "ProgramSettings",
    "LogSettings",
    "RobustnessSettings",
    "Settings",
    "Point",
]

Point = tuple[float, float, float]
"""A position [m] (x, y, z)."""


@dataclass(frozen=True)
class RunSettings:
    """[scenario]: the run's name, step h [s], duration [s], its steps and the variants."""

    name: str
    step: float
    duration: float
    n_steps: int  # round(duration / step), the steps of one variant run
    variants: tuple[str, ...]


@dataclass(frozen=True)
class PlantSettings:
    """[plant]: the plant kind and how it is built.

    ``fmu`` is the plant FMU's path as the scenario gives it; ``base_dir`` the folder of
    the scenario file (a relative ``fmu`` is found from there, ``fmu_path``). ``ports``
    is the checked ``[plant.ports]`` map (cosim.experiment.plant_ports.parse_port_map).
    """

    kind: str
    fmu: str
    frequency_scale: float
    damping_scale: float
    absolute: bool
    ports: Mapping[str, Mapping[str, str]]
    base_dir: str | None = None
    compiled: bool | str = "auto"  # the python robot's step in C: True, False or "auto"

    @property
    def fmu_path(self) -> str:
        """The plant FMU's path, a relative one taken from beside the scenario file."""
        if not os.path.isabs(self.fmu) and self.base_dir is not None:
            return os.path.join(self.base_dir, self.fmu)
        return self.fmu


@dataclass(frozen=True)
class PathSettings:
    """[path]: a line, a polyline (corners blended with ``radius`` [m]) or an arc."""

    kind: str
    start: Point
    end: Point
    via: tuple[Point, ...]
    radius: float


@dataclass(frozen=True)
class ProfileSettings:
    """[profile]: the planned profile's kind and its programmed limits along the path."""

    kind: str  # the scenario's name: trapezoid, quintic or jerk_limited
    v_max: float  # [m/s]
    a_max: float  # [m/s^2]
    j_max: float  # [m/s^3]

    @property
    def profiles_kind(self) -> str:
        """The zts_fmu.motion.profiles kind of ``kind`` (jerk_limited is "jerk" there)."""
        return {"jerk_limited": "jerk"}.get(self.kind, self.kind)


@dataclass(frozen=True)
class ShaperSpec:
    """[shaper]: how the scenario's shaper is made (cosim.experiment.setup.shaper_from_spec).

    ``kind`` "paper" (the paper's SI shaper), a design (si, zv, zvd, zvdd, ei at ``freq``
    [Hz], ``zeta``; si over ``band`` [Hz] with residual ``vtol`` and ``impulses``),
    "custom" (``amplitudes`` at ``times`` [s]) or "map" (designs from the mode map file
    ``map``; "" identifies one in the run).
    """

    kind: str
    map: str
    freq: float
    zeta: float
    band: tuple[float, float]
    vtol: float
    impulses: int
    amplitudes: tuple[float, ...]
    times: tuple[float, ...]


@dataclass(frozen=True)
class ZtdSettings:
    """[ztd]: t_acc [s] of the zero-time-delay variants, or "auto" (the largest within the
    hard limits, zts_fmu.blocks.t_acc.largest_t_acc)."""

    t_acc: float | Literal["auto"]

    @property
    def auto(self) -> bool:
        return self.t_acc == "auto"


@dataclass(frozen=True)
class TrackerSettings:
    """[tracker]: the TCP tracker's noise (standard deviation [mm]) and its seed."""

    noise_mm: float
    seed: int


@dataclass(frozen=True)
class ProgramSettings:
    """[program]: moves along lines between ``points`` with ``dwell`` [s] between them."""

    run: bool
    variants: tuple[str, ...]
    points: tuple[Point, ...]
    dwell: tuple[float, ...]  # one per move, or () for none

    @property
    def dwells(self) -> tuple[float, ...]:
        """One dwell per move ([0, ...] where the scenario gives none)."""
        return self.dwell or (0.0,) * (len(self.points) - 1)


@dataclass(frozen=True)
class LogSettings:
    """[log]: the MCAP log's sample rate [Hz], or "full" for every step."""

    rate_hz: float | Literal["full"]


@dataclass(frozen=True)
class RobustnessSettings:
    """[robustness]: the grid ``zts run --robustness`` reruns the shaped variants on
    (factors on the scenario's plant.frequency_scale and plant.damping_scale), and the
    uncertainty the robust settle design holds for ((lo, hi) factors on the identified
    mode's frequency and damping: the grid's ranges unless the scenario states its own)."""

    frequency_scale: tuple[float, ...]
    damping_scale: tuple[float, ...]
    design_frequency: tuple[float, ...] = ()
    design_damping: tuple[float, ...] = ()

    @property
    def design_frequency_range(self) -> tuple[float, float]:
        """(lo, hi) frequency factors settle_robust is designed for."""
        f = self.design_frequency or (min(self.frequency_scale), max(self.frequency_scale))
        return (min(f[0], 1.0), max(f[1], 1.0))

    @property
    def design_damping_range(self) -> tuple[float, float]:
        """(lo, hi) damping factors settle_robust is designed for."""
        d = self.design_damping or (min(self.damping_scale), max(self.damping_scale))
        return (min(d[0], 1.0), max(d[1], 1.0))

    @property
    def points(self) -> int:
        """Plants on the grid."""
        return len(self.frequency_scale) * len(self.damping_scale)


@dataclass(frozen=True)
class Settings:
    """Every section of a scenario, resolved (cosim.experiment.setup.settings_of).

    ``limits`` are the hard limits every variant's command is checked against ([limits],
    with the programmed path limits and the robot file's joint figures as defaults);
    ``can`` the checked bus configuration (None: ``can.enabled`` is false).
    """

    run: RunSettings
    plant: PlantSettings
    path: PathSettings
    profile: ProfileSettings
    shaper: ShaperSpec
    ztd: ZtdSettings
    limits: HardLimits
    tracker: TrackerSettings
    program: ProgramSettings
    can: CanConfig | None
    log: LogSettings
    robustness: RobustnessSettings = RobustnessSettings((0.8, 1.0, 1.2), (0.5, 1.0, 1.5))
