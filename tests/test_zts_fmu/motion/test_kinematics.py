"""FK, Jacobian and IK (closed form and damped least squares) on the reference robot."""

import math

import numpy as np
import pytest

from modelica_like_models.robot import JOINT_LOWER, JOINT_UPPER, Q0, R_TOOL_DOWN, build_model
from zts_fmu.errors import KinematicsError, ZtsError
from zts_fmu.motion.kinematics import Kinematics, rotation_error


def _rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def test_jacobian_matches_finite_differences(kin):
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.uniform(0.6 * JOINT_LOWER, 0.6 * JOINT_UPPER)
        J = kin.jacobian(q)
        p0, R0 = kin.fk(q)
        eps = 1e-6
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = eps
            p1, R1 = kin.fk(q + dq)
            p_1, R_1 = kin.fk(q - dq)
            np.testing.assert_allclose((p1 - p_1) / (2 * eps), J[:3, j], atol=1e-8)
            # World angular velocity: skew part of dR R^T.
            W = (R1 - R_1) / (2 * eps) @ R0.T
            w = np.array([W[2, 1], W[0, 2], W[1, 0]])
            np.testing.assert_allclose(w, J[3:, j], atol=1e-8)


def test_ik_round_trip_random(kin):
    rng = np.random.default_rng(11)
    for _ in range(20):
        q_true = rng.uniform(0.5 * JOINT_LOWER, 0.5 * JOINT_UPPER)
        p, R = kin.fk(q_true)
        q_warm = q_true + rng.normal(0, 0.05, 6)
        q = kin.ik(p, R, q_warm)
        p2, R2 = kin.fk(q)
        assert np.linalg.norm(p2 - p) < 1e-10
        assert rotation_error(R2, R) < 1e-10


def test_ik_line_warm_started(kin):
    q = Q0.copy()
    for y in np.linspace(0.0, 0.5, 51):
        target = np.array([1.8, y, 0.8])
        q = kin.ik(target, R_TOOL_DOWN, q)
        p, R = kin.fk(q)
        assert np.linalg.norm(p - target) < 1e-10
        assert kin.last_iterations <= 4


def test_rotation_error_small_angles():
    for angle in (1e-12, 1e-6, 0.3, 3.0):
        assert rotation_error(np.eye(3), _rot([1, 2, 3], angle)) == pytest.approx(angle, rel=1e-9)


def test_unreachable_pose_is_clear(kin):
    with pytest.raises(KinematicsError, match="out of reach"):
        kin.ik([6.0, 0.0, 0.8], R_TOOL_DOWN, Q0)
    with pytest.raises(KinematicsError, match="out of reach"):
        kin.ik([1.8, 0.0, 3.2], R_TOOL_DOWN, Q0)


def test_joint_limit_is_named(kin):
    with pytest.raises(KinematicsError, match="'a3'.*outside its limits"):
        kin.ik([0.0, 0.0, 0.0], R_TOOL_DOWN, Q0)


def test_not_converged(kin):
    short = Kinematics(build_model(), "tcp", max_iterations=1, method="numeric")
    with pytest.raises(KinematicsError, match="did not converge in 1 iterations"):
        short.ik([1.5, 0.5, 1.2], R_TOOL_DOWN, Q0)


def test_bad_arguments():
    model = build_model()
    with pytest.raises(KinematicsError, match="'nope'"):
        Kinematics(model, "nope")
    with pytest.raises(KinematicsError, match="tol_position = nan"):
        Kinematics(model, tol_position=float("nan"))
    kin = Kinematics(model)
    with pytest.raises(KinematicsError, match="not finite"):
        kin.ik([1.8, float("inf"), 0.8], R_TOOL_DOWN, Q0)
    with pytest.raises(KinematicsError, match="5 entries"):
        kin.fk(np.zeros(5))
    assert issubclass(KinematicsError, ZtsError)
