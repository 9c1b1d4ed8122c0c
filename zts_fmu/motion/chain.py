"""A serial chain of revolute joints as plain numbers, and its kinematics over many samples.

Pinocchio evaluates one configuration a call; a trace of thousands of joint rows costs a
Python call (about 1 us plus the loop) each. :class:`SerialChain` holds the same model's
joint placements, axes and one frame as arrays and evaluates whole traces with numpy:
forward kinematics, the frame Jacobian and the frame's classical acceleration at zero joint
acceleration (the drift dJ/dt q' of the chain rule). Pinocchio has no batched call for
these; the tests check every row against pinocchio's (``framesForwardKinematics``,
``computeFrameJacobian``, ``getFrameClassicalAcceleration``) to 1e-13.

Recursion (the one pinocchio uses, joint i in its parent's frame)::

    R_i = R_{i-1} P_i Rot(e_i, q_i),   o_i = o_{i-1} + R_{i-1} t_i,
    frame: R_f = R_n P_f,   p_f = o_n + R_n t_f

with (P_i, t_i) the joint placement and e_i the joint axis in its own frame. World axes
a_i = R_i e_i; Jacobian columns (a_i x (p_f - o_i); a_i), world-aligned at the frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.errors import KinematicsError

if TYPE_CHECKING:
    import pinocchio as pin

__all__ = ["SerialChain", "ChainPoses", "rotation_vectors"]


@dataclass(frozen=True)
class ChainPoses:
    """Forward kinematics of N rows: frame position (N, 3) and rotation (N, 3, 3), and per
    joint its world axis (N, n, 3) and origin (N, n, 3)."""

    position: np.ndarray
    rotation: np.ndarray
    axes: np.ndarray
    origins: np.ndarray


def _rotations(axis: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rot(axis, q) for each angle of q (N,): (N, 3, 3), Rodrigues' formula."""
    c, s = np.cos(q), np.sin(q)
    out = np.empty((q.size, 3, 3))
    k = np.flatnonzero(np.abs(axis) == 1.0)
    if k.size == 1:  # an axis-aligned joint (RX, RY, RZ): the exact rotation pinocchio makes
        i = int(k[0])
        j, m = (i + 1) % 3, (i + 2) % 3
        sign = float(axis[i])
        out[:] = 0.0
        out[:, i, i] = 1.0
        out[:, j, j] = c
        out[:, m, m] = c
        out[:, m, j] = sign * s
        out[:, j, m] = -sign * s
        return out
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    out[:] = np.eye(3)
    out += s[:, None, None] * K
    out += (1.0 - c)[:, None, None] * (K @ K)
    return out


def _turn(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """R t for rotations R (N, 3, 3) and one vector t (3,), by columns (zero entries skipped)."""
    out = np.zeros((R.shape[0], 3))
    for k in range(3):
        if t[k] != 0.0:
            out += R[:, :, k] * t[k]
    return out


def rotation_vectors(R: np.ndarray) -> np.ndarray:
    """log3 of rotation matrices (N, 3, 3): rotation vectors (N, 3), angle in [0, pi).

    Exact for every angle short of pi (the IK's errors are tiny; the angle comes from
    atan2 of the skew part's norm and the trace, so small angles keep their digits).
    """
    w = np.stack(
        [R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1
    )
    s2 = np.linalg.norm(w, axis=1)  # 2 sin(theta)
    c2 = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0  # 2 cos(theta)
    theta = np.arctan2(s2, c2)
    # theta / (2 sin theta) -> 1/2 as theta -> 0
    small = s2 < 1e-12
    factor = np.where(small, 0.5, theta / np.where(small, 1.0, s2))
    return w * factor[:, None]


class SerialChain:
    """The revolute chain from the root to one frame of a pinocchio model, as arrays.

    Parameters
    ----------
    model : pinocchio.Model whose joints are all revolute (RX, RY, RZ or unaligned) and
        form one chain 1, 2, ..., n from the root to the frame (nq = nv = n)
    frame : str, the frame whose pose the chain evaluates

    Raises
    ------
    KinematicsError
        The frame is missing, or the model is not such a chain (naming the joint).
    """

    def __init__(self, model: pin.Model, frame: str = "tcp") -> None:
        import pinocchio as pin

        if not model.existFrame(frame):
            raise KinematicsError(f"frame {frame!r} is not in the model")
        fid = model.getFrameId(frame)
        n = int(model.njoints) - 1
        if model.nq != n or model.nv != n:
            raise KinematicsError(
                f"model has {n} joints but nq = {model.nq}, nv = {model.nv}: a serial chain "
                "needs one revolute coordinate per joint"
            )
        if model.frames[fid].parentJoint != n:
            raise KinematicsError(f"frame {frame!r} is not on the last joint of the chain")
        data = model.createData()
        q0 = np.zeros(n)
        pin.computeJointJacobians(model, data, q0)
        rot, trans, axes = [], [], []
        for i in range(1, n + 1):
            if model.parents[i] != i - 1:
                raise KinematicsError(
                    f"joint {model.names[i]!r} hangs on joint {model.parents[i]}, not on "
                    f"{i - 1}: not a serial chain"
                )
            col = np.array(data.J).reshape(6, n)[:, i - 1]
            if np.linalg.norm(col[3:]) < 0.5:
                raise KinematicsError(f"joint {model.names[i]!r} is not revolute")
            # the axis in the joint's own frame, from its world axis at q = 0
            e = data.oMi[i].rotation.T @ col[3:]
            e = np.where(np.abs(e) > 1.0 - 1e-15, np.sign(e), e)  # exact RX, RY, RZ axes
            axes.append(e / np.linalg.norm(e))
            placement = model.jointPlacements[i]
            rot.append(np.array(placement.rotation))
            trans.append(np.array(placement.translation))
        self.n = n
        self.names = tuple(model.names[i] for i in range(1, n + 1))
        self.frame = frame
        self.joint_rotation = np.array(rot)  # P_i (n, 3, 3)
        self.joint_translation = np.array(trans)  # t_i (n, 3)
        self.joint_axis = np.array(axes)  # e_i (n, 3)
        self._identity = [bool(np.array_equal(P, np.eye(3))) for P in rot]
        self._aligned = [
            int(np.flatnonzero(e != 0.0)[0]) if np.count_nonzero(e) == 1 else None for e in axes
        ]
        placement = model.frames[fid].placement
        self.frame_rotation = np.array(placement.rotation)  # P_f
        self.frame_translation = np.array(placement.translation)  # t_f
        self._frame_identity = bool(np.array_equal(self.frame_rotation, np.eye(3)))
        for arr in (self.joint_rotation, self.joint_translation, self.joint_axis,
                    self.frame_rotation, self.frame_translation):  # fmt: skip
            arr.setflags(write=False)

    def _rows(self, q: ArrayLike) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.ndim == 1:
            q = q.reshape(1, -1)
        if q.ndim != 2 or q.shape[1] != self.n:
            raise KinematicsError(f"joint rows must be N x {self.n}, got shape {q.shape}")
        return q

    def poses(self, q: ArrayLike) -> ChainPoses:
        """Forward kinematics of joint rows q (N, n): the frame and every joint axis."""
        q = self._rows(q)
        N = q.shape[0]
        R = np.empty((N, 3, 3))
        R[:] = np.eye(3)
        o = np.zeros((N, 3))
        axes = np.empty((N, self.n, 3))
        origins = np.empty((N, self.n, 3))
        for i in range(self.n):
            if i:
                o += _turn(R, self.joint_translation[i])
            else:
                o += self.joint_translation[i]
            if not self._identity[i]:
                R = (R.reshape(-1, 3) @ self.joint_rotation[i]).reshape(N, 3, 3)
            e = self.joint_axis[i]
            k = self._aligned[i]
            if k is not None:  # R Rot(e, q): two columns turn, the exact product pinocchio makes
                j, m = (k + 1) % 3, (k + 2) % 3
                c, s = np.cos(q[:, i])[:, None], np.sin(q[:, i])[:, None] * e[k]
                cj, cm = R[:, :, j].copy(), R[:, :, m]
                R[:, :, j] = cj * c + cm * s
                R[:, :, m] = cm * c - cj * s
                axes[:, i] = R[:, :, k] * e[k]
            else:
                R = R @ _rotations(e, q[:, i])
                axes[:, i] = R @ e
            origins[:, i] = o
        p = o + _turn(R, self.frame_translation)
        if not self._frame_identity:
            R = (R.reshape(-1, 3) @ self.frame_rotation).reshape(N, 3, 3)
        Rf = R
        return ChainPoses(p, Rf, axes, origins)

    def positions(self, q: ArrayLike) -> np.ndarray:
        """Frame positions (N, 3) [m] of joint rows q (N, n)."""
        return self.poses(q).position

    @staticmethod
    def jacobian_of(poses: ChainPoses) -> np.ndarray:
        """Frame Jacobians (N, 6, n) of computed poses, world-aligned at the frame origin."""
        lever = poses.position[:, None, :] - poses.origins
        J = np.empty((poses.axes.shape[0], 6, poses.axes.shape[1]))
        J[:, :3, :] = np.cross(poses.axes, lever).transpose(0, 2, 1)
        J[:, 3:, :] = poses.axes.transpose(0, 2, 1)
        return J

    def jacobians(self, q: ArrayLike) -> np.ndarray:
        """Frame Jacobians (N, 6, n) at joint rows q, rows (v; w) in world axes."""
        return self.jacobian_of(self.poses(q))

    @staticmethod
    def drift_of(poses: ChainPoses, qd: np.ndarray) -> np.ndarray:
        """dJ/dt q' (N, 6): the frame's classical acceleration (linear; angular) in world
        axes at joint speeds qd (N, n) and zero joint acceleration."""
        axes, origins, p = poses.axes, poses.origins, poses.position
        N, n = qd.shape
        w = np.zeros((N, 3))  # angular velocity of the link before joint i
        v_o = np.zeros((N, 3))  # velocity of joint i's origin
        v_f = np.einsum("nij,nj->ni", np.cross(axes, p[:, None, :] - origins).transpose(0, 2, 1),
                        qd)  # fmt: skip
        lin = np.zeros((N, 3))
        ang = np.zeros((N, 3))
        for i in range(n):
            if i:
                v_o = v_o + np.cross(w, origins[:, i] - origins[:, i - 1])
            a = axes[:, i]
            a_dot = np.cross(w, a)
            qi = qd[:, i : i + 1]
            lin += qi * (np.cross(a_dot, p - origins[:, i]) + np.cross(a, v_f - v_o))
            ang += qi * a_dot
            w = w + a * qi
        return np.concatenate([lin, ang], axis=1)
