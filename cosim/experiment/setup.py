"""Set-up of a run: what every variant of one scenario shares (robot, path, profiles, plant).

:func:`build_setup` reads a checked scenario once: the robot model and its kinematics, the
TCP path, the start pose by IK, the planned profile and the jerk-limited one, the
scenario's shaper, the rigid-robot bound and the plant object (cosim.experiment.plants). Variants
(cosim.experiment.variants) take what they need from the :class:`Setup`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.experiment.scenario import Scenario

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from zts_fmu.modes.map_design import MapDesign
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.limits import HardLimits
    from zts_fmu.motion.paths import Path
    from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "Setup",
    "build_setup",
    "shaper_from_scenario",
    "make_path",
    "profile_kind",
    "hard_limits",
]


@dataclass
class Setup:
    """What every variant of one scenario shares: robot, path, profiles, shapers, plant."""

    scenario: Scenario
    h: float
    n_steps: int
    # the pieces below are duck-typed (a path, profile, shaper or plant of any kind)
    model: Any
    kinematics: Kinematics
    path: Any
    q_start: np.ndarray
    profile: Any
    jerk_profile: Any
    shaper: Any
    t_acc: float | str  # the scenario's ztd.t_acc: seconds or "auto"
    rigid_bound_s: float
    plant: Any
    limits: Any = None  # zts_fmu.motion.limits.HardLimits of the scenario ([limits])
    inverse_dynamics: Any = None  # rigid-body joint torques of a joint command
    baselines: dict = field(default_factory=dict)
    designs: dict = field(default_factory=dict)  # run-time design name -> its summary dict
    cache: dict = field(default_factory=dict)  # joint maps and t_acc searches, made once
    mode_design: MapDesign | None = None  # shaper.kind = "map" (and the pose set)

    @property
    def identified(self) -> dict | None:
        """The identified design's summary (cosim.experiment.designs), once it was made."""
        return self.designs.get("identified")


def shaper_from_scenario(sc: Scenario) -> Shaper:
    """The scenario's shaper: the paper's SI, a design of ``shaper.kind``, or custom."""
    from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper

    kind = sc["shaper.kind"]
    if kind == "paper":
        return Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, name="si (paper)")  # paper IV-B
    if kind == "custom":
        return Shaper(sc["shaper.amplitudes"], sc["shaper.times"], name="custom")
    from zts_fmu.shaping.design import design

    kw = {"freq": sc["shaper.freq"], "zeta": sc["shaper.zeta"]}
    if kind == "si":
        kw.update(band=sc["shaper.band"], vtol=sc["shaper.vtol"], impulses=sc["shaper.impulses"])
    return design(kind, **kw).shaper


def make_path(sc: Scenario, R: ArrayLike) -> Path:
    """The scenario's TCP path, tool orientation R all along (zts_fmu.motion.paths)."""
    from zts_fmu.motion.paths import ArcPath, LinePath, PolylinePath

    kind, a, b, via = sc["path.kind"], sc["path.start"], sc["path.end"], sc["path.via"]
    if kind == "line":
        return LinePath(a, b, R, R)
    if kind == "arc":
        return ArcPath(a, via[0], b, R, R)
    return PolylinePath([a, *via, b], sc["path.radius"], R, R)


def profile_kind(sc: Scenario) -> str:
    """The zts_fmu.motion.profiles kind of the scenario's ``profile.kind``."""
    return {"jerk_limited": "jerk"}.get(sc["profile.kind"], sc["profile.kind"])


def hard_limits(sc: Scenario) -> HardLimits:
    """The scenario's hard limits ([limits]; defaults: the programmed path limits and the
    robot file's joint figures), as zts_fmu.motion.limits.HardLimits."""
    import numpy as np

    from modelica_like_models.robot import JOINT_MAX_ACC, JOINT_MAX_SPEED, JOINT_MAX_TORQUE
    from zts_fmu.motion.limits import HardLimits

    def joint(key, robot):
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


def build_setup(sc: Scenario) -> Setup:
    """Robot, path, profiles, shaper and plant of a scenario (shared by its variants)."""
    from cosim.experiment.metrics import rigid_bound
    from cosim.experiment.plants import make_plant
    from modelica_like_models.robot import Q0, R_TOOL_DOWN, build_model, rigid_inverse_dynamics
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.profiles import JerkLimitedProfile, make_profile

    h = sc["scenario.step"]
    model = build_model()
    kin = Kinematics(model)
    path = make_path(sc, R_TOOL_DOWN)
    p0, _ = path.pose(0.0)
    q_start = kin.ik(p0, R_TOOL_DOWN, np.array(Q0))
    L = path.length
    v, a, j = sc["profile.v_max"], sc["profile.a_max"], sc["profile.j_max"]
    profile = make_profile(profile_kind(sc), L, v, a, j)
    jerk = JerkLimitedProfile(L, v, a, j)
    mode_design = None
    if sc["shaper.kind"] == "map":
        mode_design = map_design_for(sc, path, kin, q_start)
    return Setup(
        scenario=sc,
        h=h,
        n_steps=sc.n_steps,
        model=model,
        kinematics=kin,
        path=path,
        q_start=q_start,
        profile=profile,
        jerk_profile=jerk,
        shaper=mode_design.robust if mode_design is not None else shaper_from_scenario(sc),
        t_acc=sc["ztd.t_acc"],
        rigid_bound_s=rigid_bound(L, v, a),
        plant=make_plant(sc, h, q_start, model),
        limits=hard_limits(sc),
        inverse_dynamics=rigid_inverse_dynamics(model),
        mode_design=mode_design,
    )


MAP_GRID = 2  # points per axis of the map identified in the run (the path's bounding box)


def map_design_for(
    sc: Scenario, path: Path, kin: Kinematics, q_start: ArrayLike
) -> MapDesign:
    """``shaper.kind = "map"``: the designs from the scenario's mode map along the path.

    With ``shaper.map = ""`` the map is identified in the run: simulated tracker traces
    (zts modes map --simulate) at the corners of the path's bounding box, on the
    reference robot. A ScenarioError names a map that cannot be read or does not cover
    the path.
    """
    import numpy as np

    from cosim.experiment.scenario import ScenarioError
    from zts_fmu.modes.map_design import map_design
    from zts_fmu.modes.mode_map import ModeMap, ModeMapError

    try:
        if sc["shaper.map"]:
            mm = ModeMap.load(sc["shaper.map"])
        else:
            from cosim.experiment.mode_survey import simulate_map

            pts = path.positions(np.linspace(0.0, 1.0, 101))
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            box = [float(v) for pair in zip(lo, hi, strict=True) for v in pair]
            mm, _, _ = simulate_map(box, MAP_GRID)
        return map_design(mm, path, kin, q_start)
    except ModeMapError as exc:
        raise ScenarioError(f"shaper.kind = 'map': {exc}") from None
