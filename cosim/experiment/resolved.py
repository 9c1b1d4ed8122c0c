"""The resolved set-up of a run: what its variants share (Setup), what runs make once (RunCache).

cosim.experiment.setup.build_setup makes a :class:`Setup` from a scenario; the variants,
designs, wiring and scheduler read it and never the scenario. Its settings are the
scenario's sections resolved (cosim.experiment.settings); its pieces are built once (robot
model, kinematics, path, profiles, shaper, plant). What the runs of a set-up compute once
(baselines, run-time designs, identification, joint maps, t_acc searches) goes into its
:class:`RunCache`, typed, one attribute each.

This module imports no scenario code (the variant registry, which the scenario parser
reads, names these types).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np
    import pinocchio as pin

    from cosim.experiment.plants import Plant
    from cosim.experiment.settings import Settings
    from zts_fmu.blocks.path_shaping import Variant as Fig1Command
    from zts_fmu.blocks.t_acc import TAccChoice
    from zts_fmu.modes.identification import IdentificationResult
    from zts_fmu.modes.map_design import MapDesign
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.limits import HardLimits, InverseDynamics, JointMap
    from zts_fmu.motion.paths import Path
    from zts_fmu.motion.profiles import JerkLimitedProfile, Profile
    from zts_fmu.shaping.shaper import Shaper

__all__ = ["Setup", "RunCache"]


@dataclass
class RunCache:
    """What the runs of one set-up compute once, kept for the others.

    Each table keeps the objects its key's ids belong to with the result, so an id is
    never reused while its entry lives.

    Attributes
    ----------
    baselines : id(shaper) -> (shaper, the joint- and Cartesian-shaped commands of paper
        Fig. 1 with that shaper, zts_fmu.blocks.path_shaping.compare_variants)
    designs : run-time design name (Variant.needs_design) -> its summary, with the object
        the variant applies under "obj" (or "shaper_obj")
    identification : the modes identified on the unshaped trial move (None: not yet)
    joint_maps : id(path) -> (path, q(S) on a grid, zts_fmu.motion.limits.path_joint_map)
    t_acc : (id(shaper), id(path), T) -> (shaper, path, the limits search's choice)
    scheduled_t_acc : id(map design) -> (design, the search's choice on its scheduled
        command)
    mode_shapers : variant name -> the shaper it designed for the dominant mode
    trials : the measured trial moves the run-time designs used
        (cosim.experiment.trials; None: none yet)
    """

    baselines: dict[int, tuple[Shaper, dict[str, Fig1Command]]] = field(default_factory=dict)
    designs: dict[str, dict[str, Any]] = field(default_factory=dict)
    identification: IdentificationResult | None = None
    joint_maps: dict[int, tuple[Path, JointMap]] = field(default_factory=dict)
    t_acc: dict[tuple[int, int, float], tuple[Shaper, Path, TAccChoice]] = field(
        default_factory=dict
    )
    scheduled_t_acc: dict[int, tuple[MapDesign, TAccChoice]] = field(default_factory=dict)
    mode_shapers: dict[str, Shaper] = field(default_factory=dict)
    trials: Any = None  # a cosim.experiment.trials.TrialMoves (which runs the wiring above)


@dataclass(frozen=True)
class Setup:
    """What every variant of one scenario shares: settings, robot, path, profiles, shaper,
    plant; and the cache of what its runs compute once.

    A copy made with ``dataclasses.replace`` (another shaper for a design's trial runs,
    the map design of a pose) shares the cache: the tables that depend on the shaper are
    keyed by it.
    """

    settings: Settings
    model: pin.Model
    kinematics: Kinematics
    path: Path
    q_start: np.ndarray
    profile: Profile
    jerk_profile: JerkLimitedProfile
    shaper: Shaper
    rigid_bound_s: float
    plant: Plant
    inverse_dynamics: InverseDynamics
    mode_design: MapDesign | None = None  # shaper.kind = "map" (and the pose set)
    cache: RunCache = field(default_factory=RunCache)

    @property
    def h(self) -> float:
        """The step [s] (scenario.step)."""
        return self.settings.run.step

    @property
    def n_steps(self) -> int:
        """Steps of one variant run."""
        return self.settings.run.n_steps

    @property
    def t_acc(self) -> float | str:
        """The scenario's ztd.t_acc: seconds or "auto"."""
        return self.settings.ztd.t_acc

    @property
    def limits(self) -> HardLimits:
        """The hard limits every command is checked against ([limits])."""
        return self.settings.limits

    @property
    def identified(self) -> dict[str, Any] | None:
        """The identified design's summary (cosim.experiment.designs), once it was made."""
        return self.cache.designs.get("identified")
