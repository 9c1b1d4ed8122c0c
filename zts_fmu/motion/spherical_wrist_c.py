"""The C twin of the closed-form IK (zts_fmu/c/ik_spherical.c): its struct, a C initializer
of it for generated code (the SSP joint-map FMU), and a ctypes binding the tests hold to
zts_fmu.motion.spherical_wrist.

The constants are the Python module's (``_Constants`` of the same chain), copied field by
field into the C struct: the numbers are computed once, in Python; the layout is written
twice (ik_spherical.h and :class:`IkRobot`), checked by size at load.
"""

from __future__ import annotations

import ctypes

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.errors import KinematicsError
from zts_fmu.toolchain import (
    C_SOURCE_DIR,
    cached_library,
)

__all__ = ["IkRobot", "robot_struct", "c_initializer", "ik_library", "CSphericalWristIk"]

_D = ctypes.c_double
NJ = 6


class IkChain(ctypes.Structure):
    _fields_ = [("P", (_D * 9) * NJ), ("t", (_D * 3) * NJ), ("e", (_D * 3) * NJ),
                ("Pf", _D * 9), ("tf", _D * 3)]  # fmt: skip


_CONSTANT_FIELDS = (
    ("M", 21), ("a1e", 3), ("o12", 2), ("c0n", 1), ("u", 2), ("w", 2), ("uu", 1), ("ww", 1),
    ("rho3", 1), ("phi3", 1), ("s3", 1), ("A4", 3), ("A5", 3), ("K", 3), ("cos45", 1),
    ("den45", 1), ("kk", 1), ("a56", 1), ("k1", 1), ("k2", 1), ("a46", 1), ("k6", 1),
    ("ref6", 3), ("ref6x", 3), ("pose_vectors", 9), ("o1", 3), ("scale", 1),
)  # fmt: skip


class IkConstants(ctypes.Structure):
    _fields_ = [(name, _D if n == 1 else _D * n) for name, n in _CONSTANT_FIELDS]


class IkRobot(ctypes.Structure):
    """The C ik_robot: the chain and the closed form's constants."""

    _fields_ = [("chain", IkChain), ("k", IkConstants)]


def robot_struct(ik: object) -> IkRobot:
    """The C struct of a SphericalWristIk (its chain and constants)."""
    from zts_fmu.motion.spherical_wrist import SphericalWristIk

    if not isinstance(ik, SphericalWristIk):
        raise KinematicsError(f"robot_struct needs a SphericalWristIk, got {type(ik).__name__}")
    s = IkRobot()
    chain = ik.chain
    for i in range(NJ):
        s.chain.P[i][:] = chain.joint_rotation[i].reshape(9).tolist()
        s.chain.t[i][:] = chain.joint_translation[i].tolist()
        s.chain.e[i][:] = chain.joint_axis[i].tolist()
    s.chain.Pf[:] = chain.frame_rotation.reshape(9).tolist()
    s.chain.tf[:] = chain.frame_translation.tolist()
    K = ik._K
    for name, n in _CONSTANT_FIELDS:
        value = getattr(K, name)
        if name == "M":
            value = np.asarray(value, dtype=float).reshape(21)  # (3, 7) row major
        elif name == "pose_vectors":
            value = np.asarray(value, dtype=float).reshape(9)
        if n == 1:
            setattr(s.k, name, float(value))
        else:
            getattr(s.k, name)[:] = [float(x) for x in np.asarray(value).reshape(n)]
    return s


def c_initializer(value: object) -> str:
    """A ctypes structure, array or double as a C brace initializer (fields in order, each
    number the shortest text that reads back to the same double)."""
    if isinstance(value, ctypes.Structure):
        return "{" + ", ".join(c_initializer(getattr(value, f[0])) for f in value._fields_) + "}"
    if isinstance(value, ctypes.Array):
        return "{" + ", ".join(c_initializer(x) for x in value) + "}"
    x = float(value)  # type: ignore[arg-type]  # a double field
    if not np.isfinite(x):
        raise KinematicsError(f"constant {x!r} is not finite")
    return repr(x)


_LIB: ctypes.CDLL | None = None


def ik_library() -> ctypes.CDLL:
    """The compiled C IK, built into the cache on first use and loaded once per process.

    Raises
    ------
    CCompilerError
        No C compiler, or the sources failed to compile.
    """
    global _LIB
    if _LIB is not None:
        return _LIB
    src = C_SOURCE_DIR / "ik_spherical.c"
    lib = cached_library("ik_spherical", src, src.with_suffix(".h"))
    dp = ctypes.POINTER(_D)
    robot_p = ctypes.POINTER(IkRobot)
    chain_p = ctypes.POINTER(IkChain)
    lib.ik_sw_solve.argtypes = [robot_p, dp, dp, dp, dp, dp]
    lib.ik_sw_solve.restype = ctypes.c_int
    lib.ik_chain_pose.argtypes = [chain_p, dp, dp, dp]
    lib.ik_chain_pose.restype = None
    lib.ik_chain_jacobian.argtypes = [chain_p, dp, dp]
    lib.ik_chain_jacobian.restype = None
    lib.ik_solve6.argtypes = [dp, dp, dp]
    lib.ik_solve6.restype = ctypes.c_int
    _LIB = lib
    return lib


def _ptr(a: np.ndarray) -> ctypes._Pointer:
    return a.ctypes.data_as(ctypes.POINTER(_D))


_WHY = {1: "out of reach", 2: "at a shoulder singularity", 3: "at a wrist singularity"}


class CSphericalWristIk:
    """The C IK of a SphericalWristIk's robot, one pose a call (as ``solve_one``).

    Raises
    ------
    CCompilerError
        No C compiler (the caller decides whether that is an error).
    """

    def __init__(self, ik: object) -> None:
        self._lib = ik_library()
        self.robot = robot_struct(ik)
        self._ref = ctypes.byref(self.robot)
        self._chain = ctypes.byref(self.robot.chain)
        self.labels = np.ones(3)
        """The branch (shoulder, elbow, wrist labels) of the last solution."""

    def solve_one(self, p: ArrayLike, R: ArrayLike, seed: ArrayLike) -> np.ndarray:
        """Joint positions (6,) of the pose, from seed; KinematicsError naming the pose."""
        p = np.ascontiguousarray(p, dtype=float).reshape(3)
        R = np.ascontiguousarray(R, dtype=float).reshape(9)
        seed = np.ascontiguousarray(seed, dtype=float).reshape(NJ)
        q = np.empty(NJ)
        code = self._lib.ik_sw_solve(self._ref, _ptr(p), _ptr(R), _ptr(seed), _ptr(self.labels),
                                     _ptr(q))  # fmt: skip
        if code:
            raise KinematicsError(f"pose p = {p.tolist()} m is {_WHY.get(code, code)} (C IK)")
        return q

    def pose(self, q: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """The frame's position (3,) and rotation (3, 3) at q."""
        q = np.ascontiguousarray(q, dtype=float).reshape(NJ)
        p, R = np.empty(3), np.empty(9)
        self._lib.ik_chain_pose(self._chain, _ptr(q), _ptr(p), _ptr(R))
        return p, R.reshape(3, 3)

    def jacobian(self, q: ArrayLike) -> np.ndarray:
        """The frame Jacobian (6, 6) at q (world-aligned, rows v; w)."""
        q = np.ascontiguousarray(q, dtype=float).reshape(NJ)
        J = np.empty(36)
        self._lib.ik_chain_jacobian(self._chain, _ptr(q), _ptr(J))
        return J.reshape(6, 6)

    def solve6(self, A: ArrayLike, b: ArrayLike) -> np.ndarray:
        """A^-1 b for a 6 x 6 A (the C solve the joint map uses)."""
        A = np.array(A, dtype=float).reshape(36)
        b = np.array(b, dtype=float).reshape(6)
        x = np.empty(6)
        if self._lib.ik_solve6(_ptr(A), _ptr(b), _ptr(x)):
            raise KinematicsError("the 6 x 6 matrix is singular")
        return x
