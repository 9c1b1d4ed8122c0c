"""Forward kinematics, the frame Jacobian and inverse kinematics (closed form or numeric).

Works on any ``pinocchio.Model`` with a named frame (the reference robot's ``tcp``). Where
the model is a 6R chain with a spherical wrist (the reference robot), the inverse
kinematics is the closed form of zts_fmu.motion.spherical_wrist (the branch nearest the
warm start, the pose error then checked on pinocchio's model); elsewhere, or with
``method="numeric"``, a warm-started Levenberg-Marquardt (damped least squares) iteration
on the pose error. Both raise ``KinematicsError`` saying whether the pose is out of reach
(or singular, for the closed form), the iteration did not converge, or the solution would
cross a joint limit. ``ik_path`` solves a whole path at once (vectorised with the closed
form), ``positions`` gives the frame positions of many joint rows (zts_fmu.motion.chain).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.checks import finite_positive
from zts_fmu.errors import KinematicsError

if TYPE_CHECKING:
    import pinocchio as pin

    from zts_fmu.motion.chain import SerialChain
    from zts_fmu.motion.spherical_wrist import SphericalWristIk

__all__ = ["Kinematics", "KinematicsError", "rotation_error", "reach_bound"]


def rotation_error(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle [rad] of the rotation R_a^T R_b (0 when the orientations agree)."""
    c = (float(np.trace(R_a.T @ R_b)) - 1.0) * 0.5
    # acos loses precision near 0; the norm of the skew part keeps small angles exact.
    w = R_a.T @ R_b
    s = 0.5 * math.sqrt(
        (w[2, 1] - w[1, 2]) ** 2 + (w[0, 2] - w[2, 0]) ** 2 + (w[1, 0] - w[0, 1]) ** 2
    )
    return math.atan2(s, max(-1.0, min(1.0, c)))


def reach_bound(model: pin.Model, frame_id: int) -> tuple[int, float]:
    """An upper bound on the frame's distance from the first joint's origin [m].

    The sum of the lengths of the joint offsets after the first joint and of the frame's
    offset: no joint configuration puts the frame further away (triangle inequality).

    Returns
    -------
    (joint, bound) : the first joint's index on the chain and the bound [m]
    """
    frame = model.frames[frame_id]
    chain = []
    j = frame.parentJoint
    while j > 0:
        chain.append(j)
        j = model.parents[j]
    chain.reverse()
    if not chain:
        raise KinematicsError(f"frame {frame.name!r} is fixed to the world: nothing to solve")
    bound = float(np.linalg.norm(frame.placement.translation))
    for jj in chain[1:]:
        bound += float(np.linalg.norm(model.jointPlacements[jj].translation))
    return chain[0], bound


class Kinematics:
    """Kinematics of one frame of a pinocchio model.

    Parameters
    ----------
    model : pinocchio.Model, revolute or prismatic joints with nq == nv
    frame : str, name of the frame to control (default "tcp")
    tol_position : float > 0, IK convergence tolerance on position [m] (default 1e-10)
    tol_rotation : float > 0, IK convergence tolerance on orientation [rad] (default 1e-10)
    max_iterations : int >= 1, IK iteration limit (default 100)
    damping : float >= 0, initial Levenberg-Marquardt damping [-] (default 1e-6)
    max_step : float > 0, largest joint change of one IK iteration [rad] (default 0.5)
    method : "auto" (the closed form where the model has a spherical wrist, else the
        numeric iteration), "closed_form" (an error where it has none) or "numeric"

    Raises
    ------
    KinematicsError
        If the frame does not exist, or nq != nv, or a tolerance is not a positive number.
    """

    def __init__(
        self,
        model: pin.Model,
        frame: str = "tcp",
        *,
        tol_position: float = 1e-10,
        tol_rotation: float = 1e-10,
        max_iterations: int = 100,
        damping: float = 1e-6,
        max_step: float = 0.5,
        method: str = "auto",
    ) -> None:
        import pinocchio as pin

        self._pin = pin
        if not model.existFrame(frame):
            names = [f.name for f in model.frames]
            raise KinematicsError(f"frame {frame!r} is not in the model (frames: {names})")
        if model.nq != model.nv:
            raise KinematicsError(
                f"model has nq = {model.nq} but nv = {model.nv}: only joints with nq == nv "
                "(revolute, prismatic) are supported"
            )
        for label, value in (
            ("tol_position", tol_position),
            ("tol_rotation", tol_rotation),
            ("max_step", max_step),
        ):
            finite_positive(value, label, KinematicsError)
        if not (math.isfinite(damping) and damping >= 0.0):
            raise KinematicsError(f"damping = {damping!r}: it must be a finite number >= 0")
        if int(max_iterations) < 1:
            raise KinematicsError(f"max_iterations = {max_iterations!r}: it must be >= 1")
        self.model = model
        self.data = model.createData()
        self.frame = frame
        self.frame_id = model.getFrameId(frame)
        self.tol_position = float(tol_position)
        self.tol_rotation = float(tol_rotation)
        self.max_iterations = int(max_iterations)
        self.damping = float(damping)
        self.max_step = float(max_step)
        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)
        self._first_joint, self._reach = reach_bound(model, self.frame_id)
        self._lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        # Views into self.data: pinocchio updates them in place, so reading a pose makes no
        # SE3 object and no copy.
        placement = self.data.oMf[self.frame_id]
        self._p_f, self._R_f = placement.translation, placement.rotation
        self._origin = self.data.oMi[self._first_joint].translation
        nv = model.nv
        self._A = np.empty((6, 6))  # J J^T + lam^2 I
        self._dq = np.empty(nv)
        self._err_new = np.empty(6)
        self._R_tmp = np.empty((3, 3))
        self._lower_list = self.lower.tolist()
        self._upper_list = self.upper.tolist()
        from scipy.linalg.lapack import dgesv

        self._dgesv = dgesv
        self.last_iterations = 0
        """IK iterations of the last successful ``ik`` call (0: the closed form met the
        tolerances)."""
        self.chain, self.closed_form = self._closed_form(method)
        self.method = "closed_form" if self.closed_form is not None else "numeric"
        """The inverse kinematics in use: "closed_form" or "numeric"."""

    def _closed_form(self, method: str) -> tuple[SerialChain | None, SphericalWristIk | None]:
        """The serial chain (None if the model is none) and the closed-form IK (None: the
        numeric iteration), as ``method`` asks."""
        from zts_fmu.motion.chain import SerialChain
        from zts_fmu.motion.spherical_wrist import SphericalWristIk, wrist_geometry

        if method not in ("auto", "closed_form", "numeric"):
            raise KinematicsError(
                f"method = {method!r}: it must be 'auto', 'closed_form' or 'numeric'"
            )
        try:
            chain = SerialChain(self.model, self.frame)
        except KinematicsError as exc:
            if method == "closed_form":
                raise KinematicsError(f"method = 'closed_form': {exc}") from None
            return None, None
        geo = wrist_geometry(chain) if method != "numeric" else None
        if geo is None:
            if method == "closed_form":
                raise KinematicsError(
                    f"method = 'closed_form': the chain to {self.frame!r} has no spherical wrist"
                )
            return chain, None
        ik = SphericalWristIk(
            chain, geo, tol_position=self.tol_position, tol_rotation=self.tol_rotation
        )
        return chain, ik

    @property
    def nq(self) -> int:
        """Number of joint coordinates."""
        return int(self.model.nq)

    def _check_q(self, q: ArrayLike, label: str) -> np.ndarray:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.size != self.model.nq:
            raise KinematicsError(f"{label} has {q.size} entries, the model has {self.model.nq}")
        # one dot product in the common case (it overflows only if an entry is huge)
        if not math.isfinite(q.dot(q)) and not np.isfinite(q).all():
            raise KinematicsError(f"{label} = {q.tolist()} is not finite")
        return q

    def fk(self, q: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Frame pose at joint position q.

        Parameters
        ----------
        q : array (nq,), joint positions [rad or m]

        Returns
        -------
        (p, R) : position (3,) [m] and rotation matrix (3, 3) of the frame in the world
        """
        q = self._check_q(q, "q")
        pin = self._pin
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        return self._p_f.copy(), self._R_f.copy()

    def position(self, q: ArrayLike, out: np.ndarray | None = None) -> np.ndarray:
        """Frame position (3,) [m] at joint position q, written into ``out`` if given."""
        q = self._check_q(q, "q")
        pin = self._pin
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        if out is None:
            return self._p_f.copy()
        out[:] = self._p_f
        return out

    def jacobian(self, q: ArrayLike) -> np.ndarray:
        """Frame Jacobian (6, nv) at q, LOCAL_WORLD_ALIGNED: rows (v_x, v_y, v_z, w_x, w_y, w_z).

        Linear rows give the frame origin's velocity [m/s per rad/s], angular rows its
        angular velocity [rad/s per rad/s], both in world axes.
        """
        q = self._check_q(q, "q")
        pin = self._pin
        return pin.computeFrameJacobian(self.model, self.data, q, self.frame_id, self._lwa)

    def last_jacobian(self) -> np.ndarray:
        """Frame Jacobian (6, nv) at the solution of the last successful ``ik`` call.

        The same matrix as ``jacobian(q)`` of that solution, without recomputing it (valid
        until the next call of any method of this object).
        """
        return self._pin.getFrameJacobian(self.model, self.data, self.frame_id, self._lwa)

    def _pose_error(
        self, q: np.ndarray, p: np.ndarray, R: np.ndarray, err: np.ndarray
    ) -> float:
        pin = self._pin
        # One pass gives the placements and the joint Jacobians the next iteration needs.
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        np.subtract(p, self._p_f, out=err[:3])
        # World-axes rotation vector taking the current orientation to the target.
        np.matmul(R, self._R_f.T, out=self._R_tmp)
        err[3:] = pin.log3(self._R_tmp)
        e0, e1, e2, e3, e4, e5 = err.tolist()  # Python floats: cheaper than six indexings
        ep2 = e0 * e0 + e1 * e1 + e2 * e2
        er2 = e3 * e3 + e4 * e4 + e5 * e5
        return max(math.sqrt(ep2) / self.tol_position, math.sqrt(er2) / self.tol_rotation)

    def ik(
        self, p: ArrayLike, R: ArrayLike, q_warm: ArrayLike, *, check_limits: bool = True
    ) -> np.ndarray:
        """Joint positions that put the frame at pose (p, R), starting from q_warm.

        Parameters
        ----------
        p : array (3,), target position [m]
        R : array (3, 3), target rotation matrix
        q_warm : array (nq,), start of the iteration (the previous sample's solution)
        check_limits : bool, raise if the solution is outside the joint limits

        Returns
        -------
        q : array (nq,) [rad or m], pose error below tol_position and tol_rotation

        Raises
        ------
        KinematicsError
            The pose is out of reach (beyond the arm's reach bound, or the iteration stalls
            away from it), the iteration did not converge in max_iterations, or the solution
            crosses a joint limit (naming the joint, value and limit).
        """
        pin = self._pin
        p = np.asarray(p, dtype=float).reshape(3)
        R = np.asarray(R, dtype=float).reshape(3, 3)
        r = R.reshape(9)
        if not math.isfinite(p.dot(p) + r.dot(r)) and not (
            np.isfinite(p).all() and np.isfinite(R).all()
        ):
            raise KinematicsError(f"target pose p = {p.tolist()}, R = {R.tolist()} is not finite")
        q = self._check_q(q_warm, "q_warm").copy()
        err = np.empty(6)
        if self.closed_form is not None:
            # KinematicsError names an unreachable or singular pose
            q = self.closed_form.solve_one(p, R, q)
            if self._pose_error(q, p, R, err) <= 1.0:  # the exact model agrees
                self.last_iterations = 0
                if check_limits:
                    self.check_limits(q)
                return q
        # The first pose error's pass also places the first joint for the reach test.
        cost = self._pose_error(q, p, R, err)
        d = p - self._origin
        dist = math.sqrt(float(d @ d))
        if dist > self._reach:
            raise KinematicsError(
                f"pose p = {p.tolist()} m is out of reach: {dist:.4g} m from joint "
                f"{self.model.names[self._first_joint]!r}, the arm reaches at most "
                f"{self._reach:.4g} m"
            )
        lam = self.damping
        stalls = 0
        data_at_q = True  # self.data holds the kinematics of q (not of a rejected step)
        lwa = self._lwa
        model, data, fid = self.model, self.data, self.frame_id
        A, dq, err_new = self._A, self._dq, self._err_new
        diag = A.reshape(-1)[:: A.shape[0] + 1]  # view of the diagonal of J J^T + lam^2 I
        dgesv = self._dgesv
        for it in range(self.max_iterations):
            if cost <= 1.0:
                self.last_iterations = it
                break
            if data_at_q:
                J = pin.getFrameJacobian(model, data, fid, lwa)
            else:
                J = pin.computeFrameJacobian(model, data, q, fid, lwa)
            # Damped least squares dq = J^T (J J^T + lam^2 I)^-1 e (well posed at
            # singularities): one LU factorisation and solve of the 6 x 6 system (LAPACK
            # gesv, as numpy.linalg.solve), called directly to skip the wrapper's checks.
            np.matmul(J, J.T, out=A)
            diag += lam * lam
            _lu, _piv, x, info = dgesv(A, err)
            if info != 0:  # exactly singular: numpy's solve raises LinAlgError
                x = np.linalg.solve(A, err)
            np.matmul(J.T, x, out=dq)
            big = max(map(abs, dq.tolist()))  # a NaN step is rejected below either way
            if big > self.max_step:
                dq *= self.max_step / big
            q_new = q + dq
            cost_new = self._pose_error(q_new, p, R, err_new)
            if cost_new < cost:
                q, cost = q_new, cost_new
                err, err_new = err_new, err
                lam = max(lam * 0.1, self.damping)
                stalls = 0
                data_at_q = True
            else:
                data_at_q = False
                lam = max(lam * 10.0, 1e-6)
                stalls += 1
                if stalls >= 12:  # damping grew 1e12-fold without progress: a local minimum
                    break
        else:
            self.last_iterations = self.max_iterations
        self._err_new = err_new
        if cost > 1.0:
            ep = float(np.linalg.norm(err[:3]))
            er = float(np.linalg.norm(err[3:]))
            J = pin.computeFrameJacobian(model, data, q, fid, lwa)
            sigma = float(np.linalg.svd(J, compute_uv=False)[-1])
            if sigma < 1e-2:  # stretched or folded at the workspace boundary
                raise KinematicsError(
                    f"pose p = {p.tolist()} m is out of reach: the iteration ends at the "
                    f"workspace boundary (smallest Jacobian singular value {sigma:.2g}), "
                    f"{ep:.3g} m and {er:.3g} rad away"
                )
            if stalls >= 12:
                raise KinematicsError(
                    f"pose p = {p.tolist()} m is out of reach from q_warm: the iteration "
                    f"stalls {ep:.3g} m and {er:.3g} rad away"
                )
            raise KinematicsError(
                f"inverse kinematics did not converge in {self.max_iterations} iterations for "
                f"p = {p.tolist()} m: error {ep:.3g} m and {er:.3g} rad"
            )
        if not data_at_q:  # leave the kinematics of the solution for last_jacobian()
            pin.computeJointJacobians(model, data, q)
        if check_limits:
            self.check_limits(q)
        return q

    def check_limits(self, q: ArrayLike) -> None:
        """Raise KinematicsError naming the first joint outside its limits."""
        q = np.asarray(q, dtype=float)
        # six comparisons on Python floats cost less than two array comparisons
        for i, (v, lo, hi) in enumerate(
            zip(q.tolist(), self._lower_list, self._upper_list, strict=True)
        ):
            if v < lo or v > hi:
                raise KinematicsError(
                    f"joint {self.model.names[i + 1]!r} would reach {q[i]:.6g} rad, outside "
                    f"its limits [{self.lower[i]:.6g}, {self.upper[i]:.6g}] rad"
                )

    def ik_path(
        self, positions: ArrayLike, rotations: ArrayLike, q_warm: ArrayLike
    ) -> np.ndarray:
        """IK for a sequence of poses, each on the branch of the one before (the first the
        branch nearest q_warm).

        With the closed form the whole path is solved at once (vectorised, then checked on
        the exact chain); else each pose by ``ik``, warm-started from the previous solution.
        Every solution is checked against the joint limits.

        Parameters
        ----------
        positions : array (N, 3) [m]
        rotations : array (N, 3, 3)
        q_warm : array (nq,), start for the first pose

        Returns
        -------
        q : array (N, nq)
        """
        positions = np.asarray(positions, dtype=float)
        rotations = np.asarray(rotations, dtype=float)
        q = self._check_q(q_warm, "q_warm")
        if self.closed_form is not None and positions.shape[0] > 1:
            if not (np.isfinite(positions).all() and np.isfinite(rotations).all()):
                raise KinematicsError("target poses of the path are not finite")
            out = self.closed_form.solve(positions, rotations, q)
            self.check_limits_rows(out)
            return out
        out = np.empty((positions.shape[0], self.model.nq))
        for k in range(positions.shape[0]):
            q = self.ik(positions[k], rotations[k], q)
            out[k] = q
        return out

    def check_limits_rows(self, q: np.ndarray) -> None:
        """check_limits on joint rows (N, nq): raises naming the first row outside."""
        out = (q < self.lower) | (q > self.upper)
        if out.any():
            self.check_limits(q[int(np.flatnonzero(out.any(axis=1))[0])])

    def positions(self, q: ArrayLike) -> np.ndarray:
        """Frame positions (N, 3) [m] of joint rows q (N, nq), one vectorised pass where
        the model is a serial chain (zts_fmu.motion.chain), else row by row."""
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.model.nq:
            raise KinematicsError(f"joint rows must be N x {self.model.nq}, got {q.shape}")
        if not np.isfinite(q).all():
            raise KinematicsError("joint rows are not finite")
        if self.chain is not None:
            return self.chain.positions(q)
        out = np.empty((q.shape[0], 3))
        for k in range(q.shape[0]):
            self.position(q[k], out[k])
        return out
