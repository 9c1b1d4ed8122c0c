"""zts_fmu: the product.

Shaper design, the zero-time-delay algorithm, the fixed-step block, identification, the C
core and its FMUs. The names most code needs are importable from here (``from zts_fmu import
ZeroDelayShaper, Shaper, design``); each lives in its topic's sub-package: ``shaping``,
``motion``, ``blocks``, ``modes``, ``fmu``. They are loaded on first use.
"""

from typing import TYPE_CHECKING

from zts_fmu._exports import lazy_exports
from zts_fmu._version import __version__

if TYPE_CHECKING:
    from zts_fmu.blocks.block import ClockShaper, SegmentShaper, ZeroDelayShaper
    from zts_fmu.blocks.contract import Block, Port, StepStatus
    from zts_fmu.blocks.core import CCore
    from zts_fmu.blocks.path_shaping import compare_variants
    from zts_fmu.blocks.scheduling import ScheduledClockShaper, ScheduledShaper, TimeSchedule
    from zts_fmu.blocks.t_acc import TAccChoice, largest_t_acc
    from zts_fmu.blocks.ztd import ZtdResult, delayed_shape, ztd_shape
    from zts_fmu.errors import (
        KinematicsError,
        PathError,
        ProfileError,
        ShaperError,
        ZtdError,
        ZtsError,
    )
    from zts_fmu.fmu import build_lti_fmu, build_shaper_fmu
    from zts_fmu.modes.identification import identify_modes
    from zts_fmu.modes.map_design import map_design
    from zts_fmu.modes.mode_map import ModeMap
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.limits import HardLimits, LimitReport
    from zts_fmu.motion.paths import ArcPath, LinePath, PolylinePath, path_deviation
    from zts_fmu.motion.profiles import (
        JerkLimitedProfile,
        QuinticProfile,
        TrapezoidProfile,
        make_profile,
    )
    from zts_fmu.shaping.analysis import residual_vibration, sensitivity_curve, worst_residual
    from zts_fmu.shaping.design import design
    from zts_fmu.shaping.settle_design import settle_optimal
    from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper

__all__ = [
    "__version__",
    "ArcPath",
    "Block",
    "CCore",
    "ClockShaper",
    "HardLimits",
    "JerkLimitedProfile",
    "Kinematics",
    "KinematicsError",
    "LimitReport",
    "LinePath",
    "ModeMap",
    "PAPER_SI_AMPLITUDES",
    "PAPER_SI_TIMES",
    "PathError",
    "PolylinePath",
    "Port",
    "ProfileError",
    "QuinticProfile",
    "ScheduledClockShaper",
    "ScheduledShaper",
    "SegmentShaper",
    "Shaper",
    "ShaperError",
    "StepStatus",
    "TAccChoice",
    "TimeSchedule",
    "TrapezoidProfile",
    "ZeroDelayShaper",
    "ZtdError",
    "ZtdResult",
    "ZtsError",
    "build_lti_fmu",
    "build_shaper_fmu",
    "compare_variants",
    "delayed_shape",
    "design",
    "identify_modes",
    "largest_t_acc",
    "make_profile",
    "map_design",
    "path_deviation",
    "residual_vibration",
    "sensitivity_curve",
    "settle_optimal",
    "worst_residual",
    "ztd_shape",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
