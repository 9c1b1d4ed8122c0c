"""The reference spot-welding robot: a 6-axis arm with a 120 kg weld gun, built in code.

Kinematics and link inertias follow the KUKA KR210 L150 description of the ROS-Industrial
``kuka_experimental`` repository (package ``kuka_kr210_support``, file
``urdf/kr210l150_macro.xacro``, Apache-2.0 licence). Every link mass and inertia there is
about four times a real arm's, so each is scaled by 0.25 here. A C-type weld gun is added
at the flange and the tool centre point (TCP) sits at the gun's electrode tip.

Two equivalent descriptions are built from the same tables: a ``pinocchio.Model`` made
joint by joint (``build_model``) and URDF text (``urdf_text``) that any URDF tool reads;
the tests check that both give the same kinematics and mass matrix.

Frames (all rpy = 0 unless said): ``flange`` = link_6 + (0.0375, 0, -0.00023924) m;
``weld_gun`` at the flange; ``tcp`` = weld_gun + (0.45, 0, 0.15) m, its x axis is the tool
axis ("tool down" means x_tcp = -z_world); ``tool0`` = flange rotated rpy (0, pi/2, 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    import pinocchio as pin

    from modelica_like_models.compiled_robot import CompiledChain

__all__ = [
    "JOINT_NAMES",
    "JOINT_LOWER",
    "JOINT_UPPER",
    "JOINT_MAX_SPEED",
    "JOINT_ACC_RAMP_S",
    "JOINT_MAX_ACC",
    "JOINT_MAX_TORQUE",
    "Q0",
    "Q0_ROUNDED",
    "TCP_Q0",
    "R_TOOL_DOWN",
    "INERTIA_SCALE",
    "WELD_GUN_MASS",
    "build_model",
    "urdf_text",
    "tool_down_rotation",
    "derive_joint_torque_limits",
    "rigid_inverse_dynamics",
]

JOINT_NAMES = ("a1", "a2", "a3", "a4", "a5", "a6")

# Joint origins in the parent link frame [m] and rotation axes (kr210l150_macro.xacro).
_JOINT_ORIGINS = (
    (-0.00262, 0.00097586, 0.33099),
    (0.35277, -0.037476, 0.4192),
    (-9.8483e-05, -0.1475, 1.2499),
    (0.95795, 0.184, -0.055059),
    (0.542, 0.0, 0.0),
    (0.1925, 0.0, 0.0),
)
_JOINT_AXES = ("z", "y", "y", "x", "y", "x")

JOINT_LOWER = np.array([-3.2289, -0.7854, -3.6652, -6.1087, -2.1817, -6.1087])
"""Lower joint limits [rad]."""
JOINT_UPPER = np.array([3.2289, 1.4835, 1.1345, 6.1087, 2.1817, 6.1087])
"""Upper joint limits [rad]."""
JOINT_MAX_SPEED = np.array([2.1468, 2.0071, 1.9548, 3.1241, 3.0020, 3.8223])
"""Maximum joint speeds [rad/s]."""

# Hard joint limits beyond the speeds, derived from the model (defaults of our choosing, a
# scenario's [limits] section overrides them):
# - acceleration: each joint reaches its rated speed in JOINT_ACC_RAMP_S from rest,
#   a_i = v_i / 0.5 s;
# - torque (joint side, the rigid model's RNEA, rotor inertia not included): the largest
#   gravity torque |g_i(q)| over 4096 scrambled Sobol poses within the joint limits
#   (scipy.stats.qmc.Sobol, seed 0), plus accelerating the joint's own inertia
#   M_ii(Q0) at a_i: the motor can hold the arm anywhere in its range and still give the
#   joint its acceleration limit. ``derive_joint_torque_limits`` recomputes these figures
#   (rounded up to 1 N m here; a test checks them).
JOINT_ACC_RAMP_S = 0.5
"""Time [s] from rest to rated joint speed that defines JOINT_MAX_ACC."""
JOINT_MAX_ACC = JOINT_MAX_SPEED / JOINT_ACC_RAMP_S
"""Maximum joint accelerations [rad/s^2]: JOINT_MAX_SPEED / JOINT_ACC_RAMP_S."""
JOINT_MAX_TORQUE = np.array([2791.0, 11738.0, 5505.0, 657.0, 696.0, 147.0])
"""Maximum joint torques [N m]: max |g_i| over the joint range + M_ii(Q0) JOINT_MAX_ACC_i."""
for _arr in (JOINT_LOWER, JOINT_UPPER, JOINT_MAX_SPEED, JOINT_MAX_ACC, JOINT_MAX_TORQUE):
    _arr.setflags(write=False)

INERTIA_SCALE = 0.25
"""Factor applied to the source's link masses and inertias (they are about 4x a real arm's)."""

# Source link figures, already scaled by INERTIA_SCALE: mass [kg], COM in the link frame [m],
# inertia about the COM (ixx, ixy, ixz, iyy, iyz, izz) [kg m^2].
_BASE_INERTIAL = (
    393.225,
    (-0.027804, 0.00039112, 0.14035),
    (22.3205, -0.119303, 0.213905, 26.8775, 0.0016894, 43.005),
)
_LINK_INERTIALS = (
    (
        346.375,
        (-0.036811, -0.024697, 0.56577),
        (22.7183, 8.45225, 4.28975, 36.7575, 0.0159085, 42.0475),
    ),
    (
        239.655,
        (0.016923, -0.19196, 0.44751),
        (45.105, -0.208655, 0.0813725, 44.42, -5.205, 5.12375),
    ),
    (
        177.507,
        (0.18842, 0.18344, -0.042799),
        (2.97175, -0.030385, -0.3401, 24.7013, -0.0141262, 24.0628),
    ),
    (
        43.4325,
        (0.27146, -0.007326, 5.2775e-05),
        (0.450025, -0.0462875, 0.00012808, 1.3785, 0.000176173, 1.58745),
    ),
    (
        18.0425,
        (0.04379, 0.025984, 3.5491e-07),
        (0.09845, -0.021333, 4.30575e-07, 0.172363, -1.7573e-06, 0.16823),
    ),
    (
        1.57885,
        (-0.017956, -1.5237e-05, 0.00015484),
        (0.0079365, 4.41825e-08, -1.66395e-06, 0.0041715, 3.576e-08, 0.00418075),
    ),
)

WELD_GUN_MASS = 120.0
"""Weld gun mass [kg] (a C-type servo gun)."""
_WELD_GUN_COM = (0.2, 0.0, 0.1)  # in the weld_gun frame [m]
_WELD_GUN_INERTIA = (2.65, 0.0, 0.0, 4.05, 0.0, 2.65)
_FLANGE_OFFSET = (0.0375, 0.0, -0.00023924)  # link_6 -> flange [m]
_TCP_OFFSET = (0.45, 0.0, 0.15)  # weld_gun -> tcp [m]

TCP_Q0 = np.array([1.8, 0.0, 0.8])
"""TCP position at the reference pose [m]."""
TCP_Q0.setflags(write=False)


def tool_down_rotation() -> np.ndarray:
    """Orientation of the tcp frame with the tool pointing down: Ry(pi/2), x_tcp = -z_world."""
    c, s = math.cos(math.pi / 2), math.sin(math.pi / 2)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


R_TOOL_DOWN = tool_down_rotation()
R_TOOL_DOWN.setflags(write=False)

Q0_ROUNDED = np.array([0.0, -0.088, 0.401, 0.0, 1.257, 0.0])
"""The reference pose as the figures print it [rad] (TCP about 1 mm from TCP_Q0)."""
# Q0_ROUNDED refined by Newton steps on the model to TCP_Q0 with the tool down (error < 1e-15).
# The printed diag M(q0) = (649.96, 720.61, 528.75, 20.52, 27.69, 3.85) holds at this pose;
# at the rounded one M_22 would read 720.95.
Q0 = np.array(
    [
        8.470170758138609e-08,
        -0.0877648163964258,
        0.40149589681523196,
        0.0,
        1.25706524637609,
        8.470170758138609e-08,
    ]
)
"""Reference pose [rad]: TCP at (1.8, 0, 0.8) m, tool pointing down."""
for _arr in (Q0_ROUNDED, Q0):
    _arr.setflags(write=False)


def _inertia_matrix(six: tuple[float, ...]) -> np.ndarray:
    ixx, ixy, ixz, iyy, iyz, izz = six
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def build_model(*, with_weld_gun: bool = True) -> pin.Model:
    """The reference robot as a ``pinocchio.Model``.

    Parameters
    ----------
    with_weld_gun : bool, add the 120 kg weld gun's inertia to link_6 (default True)

    Returns
    -------
    pinocchio.Model
        Six revolute joints ``a1`` .. ``a6`` with position and speed limits set, and the
        operational frames ``flange``, ``weld_gun``, ``tcp`` and ``tool0``. Gravity is
        (0, 0, -9.81) m/s^2.

    Examples
    --------
    >>> m = build_model()
    >>> m.nq, m.existFrame("tcp")
    (6, True)
    """
    import pinocchio as pin

    joint_models = {"x": pin.JointModelRX, "y": pin.JointModelRY, "z": pin.JointModelRZ}
    model = pin.Model()
    model.name = "spot_welder"
    parent = 0
    for name, origin, axis, (mass, com, six) in zip(
        JOINT_NAMES, _JOINT_ORIGINS, _JOINT_AXES, _LINK_INERTIALS, strict=True
    ):
        placement = pin.SE3(np.eye(3), np.array(origin))
        parent = model.addJoint(parent, joint_models[axis](), placement, name)
        inertia = pin.Inertia(mass, np.array(com), _inertia_matrix(six))
        model.appendBodyToJoint(parent, inertia, pin.SE3.Identity())
        joint_frame = model.addJointFrame(parent, -1)
        model.addFrame(
            pin.Frame(f"link_{parent}", parent, joint_frame, pin.SE3.Identity(), pin.FrameType.BODY)
        )
    flange = pin.SE3(np.eye(3), np.array(_FLANGE_OFFSET))
    if with_weld_gun:
        gun = pin.Inertia(
            WELD_GUN_MASS, np.array(_WELD_GUN_COM), _inertia_matrix(_WELD_GUN_INERTIA)
        )
        model.appendBodyToJoint(parent, gun, flange)
    link6 = model.getFrameId("link_6")
    model.addFrame(pin.Frame("flange", parent, link6, flange, pin.FrameType.OP_FRAME))
    model.addFrame(
        pin.Frame("weld_gun", parent, model.getFrameId("flange"), flange, pin.FrameType.OP_FRAME)
    )
    tcp = flange * pin.SE3(np.eye(3), np.array(_TCP_OFFSET))
    model.addFrame(
        pin.Frame("tcp", parent, model.getFrameId("weld_gun"), tcp, pin.FrameType.OP_FRAME)
    )
    tool0 = flange * pin.SE3(pin.utils.rpyToMatrix(0.0, math.pi / 2, 0.0), np.zeros(3))
    model.addFrame(
        pin.Frame("tool0", parent, model.getFrameId("flange"), tool0, pin.FrameType.OP_FRAME)
    )
    model.lowerPositionLimit = JOINT_LOWER.copy()
    model.upperPositionLimit = JOINT_UPPER.copy()
    model.velocityLimit = JOINT_MAX_SPEED.copy()
    model.gravity.linear = np.array([0.0, 0.0, -9.81])
    return model


def derive_joint_torque_limits(
    model: pin.Model | None = None, *, poses: int = 4096, seed: int = 0
) -> np.ndarray:
    """The derivation of JOINT_MAX_TORQUE [N m], recomputed on the model.

    max over ``poses`` scrambled Sobol poses within the joint limits of |g_i(q)|, plus
    M_ii(Q0) JOINT_MAX_ACC_i (the reference pose's joint inertia at the acceleration limit).

    Parameters
    ----------
    model : pinocchio.Model or None (the reference robot with its weld gun)
    poses : int, a power of two >= 2
    seed : int, the Sobol scrambling seed
    """
    import pinocchio as pin
    from scipy.stats import qmc

    if poses < 2 or poses & (poses - 1):
        raise ValueError(f"poses = {poses!r}: it must be a power of two >= 2")
    model = model or build_model()
    data = model.createData()
    unit = qmc.Sobol(model.nq, scramble=True, seed=seed).random_base2(int(poses).bit_length() - 1)
    qs = JOINT_LOWER + unit * (JOINT_UPPER - JOINT_LOWER)
    g_max = np.zeros(model.nv)
    for q in qs:
        np.maximum(g_max, np.abs(pin.computeGeneralizedGravity(model, data, q)), out=g_max)
    m_ii = np.diag(pin.crba(model, data, np.array(Q0))).copy()
    return g_max + m_ii * JOINT_MAX_ACC


def rigid_inverse_dynamics(
    model: pin.Model | None = None,
) -> Callable[[ArrayLike, ArrayLike, ArrayLike], np.ndarray]:
    """Joint torques of a commanded trajectory on the rigid robot (no joint elasticity).

    Returns a callable ``tau = f(q, qd, qdd)`` over samples, all (N, 6): per sample
    tau = M(q) qdd + C(q, qd) qd + g(q) by pinocchio's RNEA (gravity (0, 0, -9.81) m/s^2).
    It is the link-side joint torque the drives must give to follow the command if the
    joints were stiff; the rotor inertia of the motors is not included (it is a plant
    parameter of the flexible model, not of the rigid robot). Where the compiled chain
    builds (modelica_like_models.compiled_robot: a C compiler, a 6R serial chain), the rows
    go through its RNEA in one call (pinocchio's to 1e-12, the tests check); else pinocchio
    row by row.

    Parameters
    ----------
    model : pinocchio.Model or None (the reference robot with its weld gun)
    """
    import pinocchio as pin

    model = model or build_model()
    data = model.createData()
    compiled = _compiled_chain(model)

    def inverse_dynamics(q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> np.ndarray:
        q = np.atleast_2d(np.asarray(q, dtype=float))
        qd = np.atleast_2d(np.asarray(qd, dtype=float))
        qdd = np.atleast_2d(np.asarray(qdd, dtype=float))
        if not (q.shape == qd.shape == qdd.shape and q.shape[1] == model.nq):
            raise ValueError(
                f"q, qd, qdd must be samples x {model.nq}, got {q.shape}, {qd.shape}, {qdd.shape}"
            )
        if compiled is not None:
            return compiled.rnea_rows(q, qd, qdd)
        tau = np.empty_like(q)
        for i in range(q.shape[0]):
            tau[i] = pin.rnea(model, data, q[i], qd[i], qdd[i])
        return tau

    return inverse_dynamics


def _compiled_chain(model: pin.Model) -> CompiledChain | None:
    """The compiled chain of the model, or None (no C compiler, or not a 6R chain)."""
    from modelica_like_models.compiled_robot import CompiledChain
    from modelica_like_models.components import ModelError
    from zts_fmu.toolchain import CCompilerError

    try:
        return CompiledChain(model)
    except (CCompilerError, ModelError):
        return None


def _fmt(values: Iterable[float]) -> str:
    return " ".join(repr(float(v)) for v in values)


def _inertial_xml(mass: float, com: Sequence[float], six: Sequence[float]) -> str:
    ixx, ixy, ixz, iyy, iyz, izz = six
    return (
        f'<inertial><origin xyz="{_fmt(com)}" rpy="0 0 0"/><mass value="{mass!r}"/>'
        f'<inertia ixx="{ixx!r}" ixy="{ixy!r}" ixz="{ixz!r}" iyy="{iyy!r}" iyz="{iyz!r}" '
        f'izz="{izz!r}"/></inertial>'
    )


def urdf_text(*, with_weld_gun: bool = True) -> str:
    """URDF text of the same robot as ``build_model`` (links, joints, limits, fixed frames).

    Parameters
    ----------
    with_weld_gun : bool, include the weld gun link with its inertia (default True)

    Returns
    -------
    str
        A complete ``<robot>`` document; ``pinocchio.buildModelFromXML`` reads it.
    """
    axes = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}
    parts = ['<?xml version="1.0"?>', '<robot name="spot_welder">']
    parts.append(f'<link name="base_link">{_inertial_xml(*_BASE_INERTIAL)}</link>')
    parent = "base_link"
    for i, (name, origin, axis, inertial) in enumerate(
        zip(JOINT_NAMES, _JOINT_ORIGINS, _JOINT_AXES, _LINK_INERTIALS, strict=True)
    ):
        child = f"link_{i + 1}"
        parts.append(f'<link name="{child}">{_inertial_xml(*inertial)}</link>')
        parts.append(
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{_fmt(origin)}" rpy="0 0 0"/>'
            f'<axis xyz="{axes[axis]}"/><limit lower="{float(JOINT_LOWER[i])!r}" '
            f'upper="{float(JOINT_UPPER[i])!r}" effort="0" '
            f'velocity="{float(JOINT_MAX_SPEED[i])!r}"/></joint>'
        )
        parent = child

    def fixed(
        name: str,
        parent_link: str,
        xyz: Sequence[float],
        rpy: Sequence[float] = (0.0, 0.0, 0.0),
        inertial: str = "",
    ) -> None:
        parts.append(f'<link name="{name}">{inertial}</link>')
        parts.append(
            f'<joint name="{parent_link}-{name}" type="fixed"><parent link="{parent_link}"/>'
            f'<child link="{name}"/><origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/></joint>'
        )

    fixed("flange", "link_6", _FLANGE_OFFSET)
    gun_inertial = (
        _inertial_xml(WELD_GUN_MASS, _WELD_GUN_COM, _WELD_GUN_INERTIA) if with_weld_gun else ""
    )
    fixed("weld_gun", "flange", (0.0, 0.0, 0.0), inertial=gun_inertial)
    fixed("tcp", "weld_gun", _TCP_OFFSET)
    fixed("tool0", "flange", (0.0, 0.0, 0.0), (0.0, math.pi / 2, 0.0))
    parts.append("</robot>")
    return "\n".join(parts)
