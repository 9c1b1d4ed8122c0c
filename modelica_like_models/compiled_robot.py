"""ctypes binding of the compiled robot step (modelica_like_models/c/flexible_robot.c).

The C step is the twin of :class:`modelica_like_models.flexible_robot.FlexibleJointRobot`'s
Python step (the reference implementation): the same Spong model, servo and RK4, the rigid
body algorithms (ABA, RNEA) on the numbers of the same pinocchio model, copied into the C
struct at construction. Compiled on first use with the machine's C compiler into the
private cache (zts_fmu.toolchain, as the C core), loaded once per process. Pinocchio's own
C++ ABA would need its headers, Eigen and Boost and a C++ build of tens of seconds per
change; the serial 6R chain's ABA and RNEA are a hundred lines of C, held to pinocchio's
results in the tests.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from modelica_like_models.components import ModelError
from zts_fmu.toolchain import (
    CCompilerError,
    cached_library,
)

if TYPE_CHECKING:
    import pinocchio as pin

__all__ = ["C_DIR", "plant_library", "model_struct", "CompiledRobot", "NJ", "CompiledChain"]

C_DIR = Path(__file__).resolve().parent / "c"
NJ = 6  # FR_NJ
_D6 = ctypes.c_double * NJ


class FrModel(ctypes.Structure):
    _fields_ = [
        ("P", (ctypes.c_double * 9) * NJ),
        ("t", (ctypes.c_double * 3) * NJ),
        ("e", (ctypes.c_double * 3) * NJ),
        ("mass", ctypes.c_double * NJ),
        ("com", (ctypes.c_double * 3) * NJ),
        ("Ic", (ctypes.c_double * 9) * NJ),
        ("Pf", ctypes.c_double * 9),
        ("tf", ctypes.c_double * 3),
        ("gravity", ctypes.c_double * 3),
    ]


class FrParams(ctypes.Structure):
    _fields_ = [
        ("m", FrModel),
        *((name, _D6) for name in ("K", "D", "B", "kp", "kv", "a_th", "a_thd", "a_q", "a_qd",
                                   "a_xi")),
        ("h", ctypes.c_double),
        ("substeps", ctypes.c_int),
        ("torque_ff", ctypes.c_int),
        ("velocity_ff", ctypes.c_int),
    ]  # fmt: skip


class FrRobot(ctypes.Structure):
    _fields_ = [
        ("p", FrParams),
        ("x", ctypes.c_double * (5 * NJ)),
        ("c", ctypes.c_double * (5 * NJ)),
        ("held", ctypes.c_double * (3 * NJ)),
        ("have_held", ctypes.c_int),
        ("pose", ctypes.c_double * 7),
    ]


_LIB: ctypes.CDLL | None = None


def plant_library() -> ctypes.CDLL:
    """The compiled robot step, built into the cache on first use and loaded once.

    Raises
    ------
    CCompilerError
        No C compiler, or the sources failed to compile.
    """
    global _LIB
    if _LIB is not None:
        return _LIB
    lib = cached_library("flexible_robot", C_DIR / "flexible_robot.c", C_DIR / "flexible_robot.h")
    robot_p = ctypes.POINTER(FrRobot)
    model_p = ctypes.POINTER(FrModel)
    dp = ctypes.POINTER(ctypes.c_double)
    lib.fr_init.argtypes = [robot_p, ctypes.POINTER(FrParams), ctypes.c_char_p, ctypes.c_size_t]
    lib.fr_init.restype = ctypes.c_int
    lib.fr_reset.argtypes = [robot_p, dp]
    lib.fr_reset.restype = None
    lib.fr_step.argtypes = [robot_p, dp, dp, dp]
    lib.fr_step.restype = ctypes.c_int
    lib.fr_robot_sizeof.argtypes = []
    lib.fr_robot_sizeof.restype = ctypes.c_size_t
    for name in ("fr_aba", "fr_rnea"):
        getattr(lib, name).argtypes = [model_p, dp, dp, dp, dp]
        getattr(lib, name).restype = None
    lib.fr_frame_pose.argtypes = [model_p, dp, dp]
    lib.fr_frame_pose.restype = None
    lib.fr_frame_positions.argtypes = [model_p, dp, ctypes.c_long, dp]
    lib.fr_frame_positions.restype = None
    lib.fr_rnea_rows.argtypes = [model_p, dp, dp, dp, ctypes.c_long, dp]
    lib.fr_rnea_rows.restype = None
    if lib.fr_robot_sizeof() != ctypes.sizeof(FrRobot):
        raise CCompilerError(
            f"fr_robot is {lib.fr_robot_sizeof()} bytes in C but {ctypes.sizeof(FrRobot)} in "
            "the ctypes mirror: update modelica_like_models/compiled_robot.py"
        )
    _LIB = lib
    return lib


def model_struct(model: pin.Model, frame: str = "tcp") -> FrModel:
    """The C chain of a pinocchio model's six revolute joints and one frame.

    Raises
    ------
    ModelError
        The model is not a serial chain of six revolute joints to the frame.
    """
    from zts_fmu.errors import KinematicsError
    from zts_fmu.motion.chain import SerialChain

    try:
        chain = SerialChain(model, frame)
    except KinematicsError as exc:
        raise ModelError(f"the compiled robot step needs a serial revolute chain: {exc}") from None
    if chain.n != NJ:
        raise ModelError(f"the compiled robot step has {NJ} joints, the model {chain.n}")
    s = FrModel()
    for i in range(NJ):
        inertia = model.inertias[i + 1]
        s.P[i][:] = chain.joint_rotation[i].reshape(9).tolist()
        s.t[i][:] = chain.joint_translation[i].tolist()
        s.e[i][:] = chain.joint_axis[i].tolist()
        s.mass[i] = float(inertia.mass)
        s.com[i][:] = np.asarray(inertia.lever, dtype=float).tolist()
        s.Ic[i][:] = np.asarray(inertia.inertia, dtype=float).reshape(9).tolist()
    s.Pf[:] = chain.frame_rotation.reshape(9).tolist()
    s.tf[:] = chain.frame_translation.tolist()
    s.gravity[:] = np.asarray(model.gravity.linear, dtype=float).tolist()
    return s


def _ptr(a: np.ndarray) -> ctypes._Pointer:
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


class CompiledChain:
    """The rigid chain's algorithms in C over many rows (no plant): inverse dynamics.

    Parameters
    ----------
    model : pinocchio.Model, six revolute joints in a chain to ``frame``

    Raises
    ------
    CCompilerError, ModelError
        No C compiler, or the model is not such a chain.
    """

    def __init__(self, model: pin.Model, frame: str = "tcp") -> None:
        self._lib = plant_library()
        self._model = model_struct(model, frame)
        self._ref = ctypes.byref(self._model)

    def rnea_rows(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """tau = M(q) qdd + C(q, qd) qd + g(q) of N rows, each (N, 6)."""
        rows = [np.ascontiguousarray(x, dtype=float) for x in (q, qd, qdd)]
        out = np.empty_like(rows[0])
        self._lib.fr_rnea_rows(self._ref, *map(_ptr, rows), rows[0].shape[0], _ptr(out))
        return out


class CompiledRobot:
    """One C robot: its state and TCP pose are numpy views of the C struct.

    Parameters
    ----------
    model : pinocchio.Model, six revolute joints in a chain to ``frame``
    K, D, B, kp, kv : (6,) joint stiffness, damping, motor inertia, position and velocity
        gains (link units)
    a_rows : (5, 6) the motor acceleration's coefficients on theta, theta', q, q', xi
    h : float > 0, step [s]; substeps : int >= 1
    torque_ff : "inverse_dynamics" or "gravity"; velocity_ff : bool
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        K: np.ndarray,
        D: np.ndarray,
        B: np.ndarray,
        kp: np.ndarray,
        kv: np.ndarray,
        a_rows: np.ndarray,
        h: float,
        substeps: int,
        torque_ff: str,
        velocity_ff: bool,
        frame: str = "tcp",
    ) -> None:
        self._lib = plant_library()
        p = FrParams()
        p.m = model_struct(model, frame)
        for name, v in (("K", K), ("D", D), ("B", B), ("kp", kp), ("kv", kv)):
            getattr(p, name)[:] = np.asarray(v, dtype=float).tolist()
        for name, row in zip(("a_th", "a_thd", "a_q", "a_qd", "a_xi"), a_rows, strict=True):
            getattr(p, name)[:] = np.asarray(row, dtype=float).tolist()
        p.h, p.substeps = float(h), int(substeps)
        p.torque_ff = {"inverse_dynamics": 0, "gravity": 1}[torque_ff]
        p.velocity_ff = int(bool(velocity_ff))
        self._robot = FrRobot()
        self._ref = ctypes.byref(self._robot)
        msg = ctypes.create_string_buffer(256)
        if self._lib.fr_init(self._ref, ctypes.byref(p), msg, 256) != 0:
            raise ModelError(f"compiled robot: {msg.value.decode()}")
        self.x = np.ctypeslib.as_array(self._robot.x)
        """The state (30,), a view of the C struct."""
        self.pose = np.ctypeslib.as_array(self._robot.pose)
        """TCP position and quaternion (x, y, z, w) (7,), a view of the C struct."""
        self._model_ref = ctypes.byref(self._robot.p.m)

    def bind(
        self, q_ref: np.ndarray, v_ff: np.ndarray, a_ff: np.ndarray
    ) -> Callable[[], int]:
        """A step function of no arguments on these input arrays (read at each call):
        returns 0 (ok) or 2 (the state became non-finite)."""
        args = (self._ref, _ptr(q_ref), _ptr(v_ff), _ptr(a_ff))
        step = self._lib.fr_step

        def step_bound() -> int:
            return step(*args)

        step_bound.keep = (q_ref, v_ff, a_ff)  # type: ignore[attr-defined]  # the buffers stay
        return step_bound

    def reset(self, q: np.ndarray) -> None:
        """At rest in static equilibrium at q."""
        q = np.ascontiguousarray(q, dtype=float)
        self._lib.fr_reset(self._ref, _ptr(q))

    # the rigid-body algorithms on their own (the tests compare them with pinocchio)
    def aba(self, q: ArrayLike, v: ArrayLike, tau: ArrayLike) -> np.ndarray:
        out = np.empty(NJ)
        args = [np.ascontiguousarray(x, dtype=float) for x in (q, v, tau)]
        self._lib.fr_aba(self._model_ref, *map(_ptr, args), _ptr(out))
        return out

    def rnea(self, q: ArrayLike, v: ArrayLike, a: ArrayLike) -> np.ndarray:
        out = np.empty(NJ)
        args = [np.ascontiguousarray(x, dtype=float) for x in (q, v, a)]
        self._lib.fr_rnea(self._model_ref, *map(_ptr, args), _ptr(out))
        return out

    def frame_pose(self, q: ArrayLike) -> np.ndarray:
        out = np.empty(7)
        self._lib.fr_frame_pose(self._model_ref, _ptr(np.ascontiguousarray(q, dtype=float)),
                                _ptr(out))  # fmt: skip
        return out

    def frame_positions(self, q: np.ndarray) -> np.ndarray:
        """Frame positions (N, 3) of joint rows q (N, 6)."""
        q = np.ascontiguousarray(q, dtype=float).reshape(-1, NJ)
        out = np.empty((q.shape[0], 3))
        self._lib.fr_frame_positions(self._model_ref, _ptr(q), q.shape[0], _ptr(out))
        return out
