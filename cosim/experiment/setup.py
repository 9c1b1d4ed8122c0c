"""Set-up of a run: the scenario resolved once, and what every variant of it shares.

:func:`settings_of` resolves a checked scenario into typed frozen settings
(cosim.experiment.settings); :func:`build_setup` builds from them the robot model and its
kinematics, the TCP path, the start pose by IK, the planned profile and the jerk-limited
one, the scenario's shaper, the rigid-robot bound and the plant object
(cosim.experiment.plants), as a :class:`~cosim.experiment.resolved.Setup`. This is the one
place that reads the scenario's keys; the variants (cosim.experiment.variants) and
everything below take what they need from the Setup.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from cosim.experiment.errors import ScenarioError
from cosim.experiment.resolved import RunCache, Setup
from cosim.experiment.scenario import Scenario
from cosim.experiment.settings import (
    LogSettings,
    PathSettings,
    PlantSettings,
    ProfileSettings,
    ProgramSettings,
    RobustnessSettings,
    RunSettings,
    Settings,
    ShaperSpec,
    TrackerSettings,
    ZtdSettings,
)

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from hil_mock.config import CanConfig
    from zts_fmu.modes.map_design import MapDesign
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.limits import HardLimits
    from zts_fmu.motion.paths import Path
    from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "Setup",
    "RunCache",
    "settings_of",
    "build_setup",
    "setup_from",
    "shaper_from_spec",
    "shaper_from_scenario",
    "make_path",
    "profile_kind",
    "hard_limits",
]


def _point(v: list[float]) -> tuple[float, float, float]:
    x, y, z = v
    return (x, y, z)


def hard_limits(sc: Scenario) -> HardLimits:
    """The scenario's hard limits ([limits]; defaults: the programmed path limits and the
    robot file's joint figures), as zts_fmu.motion.limits.HardLimits."""
    from modelica_like_models.robot import JOINT_MAX_ACC, JOINT_MAX_SPEED, JOINT_MAX_TORQUE
    from zts_fmu.motion.limits import HardLimits

    def joint(key: str, robot: np.ndarray) -> np.ndarray:
        v = sc[f"limits.{key}"]
        if v == "robot":
            return robot
        return np.broadcast_to(np.asarray(v, dtype=float), robot.shape).copy()

    v, a = sc["limits.path_speed"], sc["limits.path_acc"]
    return HardLimits(
        path_speed=sc["profile.v_max"] if v == "programmed" else v,
        path_acc=sc["profile.a_max"] if a == "programmed" else a,
        joint_speed=joint("joint_speed", JOINT_MAX_SPEED),
        joint_acc=joint("joint_acc", JOINT_MAX_ACC),
        joint_torque=joint("joint_torque", JOINT_MAX_TORQUE),
    )


def _can_config(sc: Scenario) -> CanConfig | None:
    if not sc["can.enabled"]:
        return None
    from hil_mock.config import CanConfig

    return CanConfig.from_mapping(sc.section("can"))


def _profile(sc: Scenario) -> ProfileSettings:
    return ProfileSettings(kind=sc["profile.kind"], v_max=sc["profile.v_max"],
                           a_max=sc["profile.a_max"], j_max=sc["profile.j_max"])  # fmt: skip


def _shaper(sc: Scenario) -> ShaperSpec:
    values = sc.section("shaper")
    for key in ("band", "amplitudes", "times"):
        values[key] = tuple(values[key])
    return ShaperSpec(**values)


def settings_of(sc: Scenario) -> Settings:
    """Every section of a checked scenario as typed frozen settings (the one resolution)."""
    return Settings(
        run=RunSettings(
            name=sc["scenario.name"],
            step=sc["scenario.step"],
            duration=sc["scenario.duration"],
            n_steps=sc.n_steps,
            variants=tuple(sc["scenario.variants"]),
        ),
        plant=PlantSettings(
            kind=sc["plant.kind"],
            fmu=sc["plant.fmu"],
            frequency_scale=sc["plant.frequency_scale"],
            damping_scale=sc["plant.damping_scale"],
            absolute=sc["plant.absolute"],
            ports=sc["plant.ports"],
            compiled=sc["plant.compiled"],
            base_dir=sc.base_dir,
        ),
        path=PathSettings(
            kind=sc["path.kind"],
            start=_point(sc["path.start"]),
            end=_point(sc["path.end"]),
            via=tuple(_point(p) for p in sc["path.via"]),
            radius=sc["path.radius"],
        ),
        profile=_profile(sc),
        shaper=_shaper(sc),
        ztd=ZtdSettings(t_acc=sc["ztd.t_acc"]),
        limits=hard_limits(sc),
        tracker=TrackerSettings(noise_mm=sc["tracker.noise_mm"], seed=sc["tracker.seed"]),
        program=ProgramSettings(
            run=sc["program.run"],
            variants=tuple(sc["program.variants"]),
            points=tuple(_point(p) for p in sc["program.points"]),
            dwell=tuple(sc["program.dwell"]),
        ),
        can=_can_config(sc),
        log=LogSettings(rate_hz=sc["log.rate_hz"]),
        robustness=RobustnessSettings(
            frequency_scale=tuple(sc["robustness.frequency_scale"]),
            damping_scale=tuple(sc["robustness.damping_scale"]),
            design_frequency=tuple(sc["robustness.design_frequency"]),
            design_damping=tuple(sc["robustness.design_damping"]),
        ),
    )


def shaper_from_spec(spec: ShaperSpec) -> Shaper:
    """The scenario's shaper: the paper's SI, a design of ``spec.kind``, or custom."""
    from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper

    kind = spec.kind
    if kind == "paper":
        return Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, name="si (paper)")  # paper IV-B
    if kind == "custom":
        return Shaper(list(spec.amplitudes), list(spec.times), name="custom")
    from zts_fmu.shaping.design import design

    if kind == "si":
        return design(kind, freq=spec.freq, zeta=spec.zeta, band=list(spec.band),
                      vtol=spec.vtol, impulses=spec.impulses).shaper  # fmt: skip
    return design(kind, freq=spec.freq, zeta=spec.zeta).shaper


def shaper_from_scenario(sc: Scenario) -> Shaper:
    """The scenario's shaper (``shaper_from_spec`` of its [shaper] section)."""
    return shaper_from_spec(_shaper(sc))


def make_path(spec: PathSettings, R: ArrayLike) -> Path:
    """The scenario's TCP path, tool orientation R all along (zts_fmu.motion.paths)."""
    from zts_fmu.motion.paths import ArcPath, LinePath, PolylinePath

    a, b, via = list(spec.start), list(spec.end), [list(p) for p in spec.via]
    if spec.kind == "line":
        return LinePath(a, b, R, R)
    if spec.kind == "arc":
        return ArcPath(a, via[0], b, R, R)
    return PolylinePath([a, *via, b], spec.radius, R, R)


def profile_kind(sc: Scenario) -> str:
    """The zts_fmu.motion.profiles kind of the scenario's ``profile.kind``."""
    return _profile(sc).profiles_kind


def build_setup(sc: Scenario) -> Setup:
    """Robot, path, profiles, shaper and plant of a scenario (shared by its variants)."""
    return setup_from(settings_of(sc))


def setup_from(settings: Settings) -> Setup:
    """The Setup of a scenario's resolved settings (``build_setup`` without the resolution)."""
    from cosim.experiment.plants import make_plant
    from modelica_like_models.robot import Q0, R_TOOL_DOWN, build_model, rigid_inverse_dynamics
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.profiles import JerkLimitedProfile, curve_limits, make_profile

    h = settings.run.step
    model = build_model()
    kin = Kinematics(model)
    path = make_path(settings.path, R_TOOL_DOWN)
    p0, _ = path.pose(0.0)
    q_start = kin.ik(p0, R_TOOL_DOWN, np.array(Q0))
    L = path.length
    prof = settings.profile
    v, a, j = prof.v_max, prof.a_max, prof.j_max
    # on a curve the planner keeps the TCP's acceleration vector within a: both profiles
    # cruise and ramp slower there (zts_fmu.motion.profiles.curve_limits)
    profile = make_profile(prof.profiles_kind, L, v, a, j, radius=path.min_radius)
    jerk = JerkLimitedProfile(L, *curve_limits("jerk", L, v, a, j, path.min_radius), j)
    mode_design = None
    if settings.shaper.kind == "map":
        mode_design = map_design_for(settings.shaper, path, kin, q_start)
    return Setup(
        settings=settings,
        model=model,
        kinematics=kin,
        path=path,
        q_start=q_start,
        profile=profile,
        jerk_profile=jerk,
        shaper=mode_design.robust if mode_design is not None
        else shaper_from_spec(settings.shaper),
        rigid_bound_s=_rigid_bound(path, v, a),
        plant=make_plant(settings.plant, h, q_start, model),
        inverse_dynamics=rigid_inverse_dynamics(model),
        mode_design=mode_design,
        cache=RunCache(),
    )


def _rigid_bound(path: Path, v: float, a: float) -> float:
    """The rigid robot's time-optimal move along the path at the path limits only [s]:
    closed form on a line, the TCP's acceleration vector on a curve (the run's summary
    adds the joint limits, cosim.experiment.metrics.rigid_floor)."""
    import math

    from cosim.experiment.metrics import rigid_bound

    if math.isinf(path.min_radius):
        return rigid_bound(path.length, v, a)
    from zts_fmu.motion.limits import HardLimits
    from zts_fmu.motion.time_optimal import time_optimal_move

    return time_optimal_move(path, HardLimits(path_speed=v, path_acc=a)).duration


MAP_GRID = 2  # points per axis of the map identified in the run (the path's bounding box)


def map_design_for(
    spec: ShaperSpec, path: Path, kin: Kinematics, q_start: ArrayLike
) -> MapDesign:
    """``shaper.kind = "map"``: the designs from the scenario's mode map along the path.

    With ``shaper.map = ""`` the map is identified in the run: simulated tracker traces
    (zts modes map --simulate) at the corners of the path's bounding box, on the
    reference robot. A ScenarioError names a map that cannot be read or does not cover
    the path.
    """
    from zts_fmu.modes.map_design import map_design
    from zts_fmu.modes.mode_map import ModeMap, ModeMapError

    try:
        if spec.map:
            mm = ModeMap.load(spec.map)
        else:
            from cosim.experiment.mode_survey import simulate_map

            pts = path.positions(np.linspace(0.0, 1.0, 101))
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            box = [float(v) for pair in zip(lo, hi, strict=True) for v in pair]
            mm, _, _ = simulate_map(box, MAP_GRID)
        return map_design(mm, path, kin, q_start)
    except ModeMapError as exc:
        raise ScenarioError(f"shaper.kind = 'map': {exc}") from None
