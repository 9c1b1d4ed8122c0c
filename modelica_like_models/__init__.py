"""Flexible-joint plants from Modelica-like lumped components, and the reference robot.

The names most code needs are importable from here (``from modelica_like_models import
FlexibleJointRobot, build_model``), loaded on first use; each lives in its module:
``components``, ``axis``, ``robot``, ``flexible_robot``, ``tracker``, ``plant_fmu``.
"""

from typing import TYPE_CHECKING

from zts_fmu._exports import lazy_exports
from zts_fmu._version import __version__

if TYPE_CHECKING:
    from modelica_like_models.axis import (
        TABLE_I_FREQ_HZ,
        TABLE_I_ZETA,
        DecoupledPlant,
        LinearPlantBlock,
        table_one_plant,
    )
    from modelica_like_models.components import ModelError
    from modelica_like_models.flexible_robot import FlexibleJointRobot, linearized_modes
    from modelica_like_models.plant_fmu import build_plant_fmu
    from modelica_like_models.robot import (
        JOINT_MAX_ACC,
        JOINT_MAX_SPEED,
        JOINT_MAX_TORQUE,
        Q0,
        R_TOOL_DOWN,
        build_model,
    )
    from modelica_like_models.tracker import TrackerTrace, robot_trace

__all__ = [
    "__version__",
    "DecoupledPlant",
    "FlexibleJointRobot",
    "JOINT_MAX_ACC",
    "JOINT_MAX_SPEED",
    "JOINT_MAX_TORQUE",
    "LinearPlantBlock",
    "ModelError",
    "Q0",
    "R_TOOL_DOWN",
    "TABLE_I_FREQ_HZ",
    "TABLE_I_ZETA",
    "TrackerTrace",
    "build_model",
    "build_plant_fmu",
    "linearized_modes",
    "robot_trace",
    "table_one_plant",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
