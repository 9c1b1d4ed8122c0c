"""Closed-form IK of the spherical wrist against the numeric IK, its branches and its errors.

Topology: pose (p, R) --[SphericalWristIk]--> q --[pinocchio FK]--> pose again; the numeric
(damped least squares) IK of zts_fmu.motion.kinematics is the reference.
"""

import math

import numpy as np
import pytest
from support import cases

from modelica_like_models.robot import JOINT_LOWER, JOINT_UPPER, Q0, R_TOOL_DOWN, build_model
from zts_fmu.errors import KinematicsError
from zts_fmu.motion.chain import SerialChain
from zts_fmu.motion.kinematics import Kinematics, rotation_error
from zts_fmu.motion.paths import ArcPath, LinePath
from zts_fmu.motion.spherical_wrist import (
    JUMP_RAD,
    SphericalWristIk,
    candidates,
    wrist_geometry,
)


@pytest.fixture(scope="module")
def robot():
    model = build_model()
    chain = SerialChain(model, "tcp")
    return model, chain, SphericalWristIk(chain)


def _well_conditioned_poses(chain, rng, n, sigma_min=0.05):
    """n random joint rows within the limits whose Jacobian's smallest singular value is
    above sigma_min (away from every singularity), and their poses."""
    rows = []
    while sum(len(r) for r in rows) < n:
        q = rng.uniform(JOINT_LOWER, JOINT_UPPER, (2 * n, 6))
        smin = np.linalg.svd(chain.jacobians(q), compute_uv=False)[:, -1]
        rows.append(q[smin > sigma_min])
    q = np.concatenate(rows)[:n]
    poses = chain.poses(q)
    return q, poses.position, poses.rotation


def test_the_reference_robot_has_an_exact_spherical_wrist(robot):
    _, chain, ik = robot
    geo = ik.geometry
    assert geo.exact and geo.wrist_offset_m == 0.0 and geo.parallel_angle == 0.0
    # the wrist centre is joint a5's origin at q = 0 (a4 -> a5 along x, a5 -> a6 along x)
    np.testing.assert_allclose(geo.c0, chain.poses(np.zeros((1, 6))).origins[0, 4], atol=1e-15)


@pytest.mark.slow
def test_random_poses_against_the_numeric_ik(robot):
    """Over 10,000 random poses within the joint limits and away from singularities: the
    closed form's pose error is below 1e-10 m and rad, it returns the joint row the pose came
    from (seeded 0.01 rad away), and it agrees with the numeric IK (tolerance 1e-13) from
    the same seed to 1e-10 rad."""
    model, chain, ik = robot
    rng = np.random.default_rng(2026)
    n = cases(10_000)
    q_true, p, R = _well_conditioned_poses(chain, rng, n)
    seeds = q_true + rng.normal(0.0, 0.01, q_true.shape)
    q = ik.solve_each(p, R, seeds)
    err = ik.pose_errors(q, p, R)
    assert np.abs(err[:, :3]).max() < 1e-10, "position error"
    assert np.abs(err[:, 3:]).max() < 1e-10, "rotation error"
    worst = int(np.argmax(np.abs(q - q_true).max(axis=1)))
    assert np.abs(q - q_true).max() < 1e-10, f"joint error at pose {worst}: {q_true[worst]}"
    numeric = Kinematics(model, "tcp", method="numeric", tol_position=1e-13, tol_rotation=1e-13)
    for i in range(n):
        q_num = numeric.ik(p[i], R[i], seeds[i], check_limits=False)
        assert np.abs(q_num - q[i]).max() < 1e-10, f"pose {i}: q = {q_true[i].tolist()}"
    # pinocchio's own forward kinematics of the closed-form rows
    kin = Kinematics(model, "tcp")
    for i in range(0, n, max(1, n // 200)):
        pf, Rf = kin.fk(q[i])
        assert np.linalg.norm(pf - p[i]) < 1e-10 and rotation_error(Rf, R[i]) < 1e-10


def test_one_pose_and_a_path_give_the_same_rows(robot):
    """solve_one (floats, the loop's), solve (a path at once) and solve_each agree."""
    _, _, ik = robot
    line = LinePath([1.8, -0.5, 0.8], [1.8, 0.5, 0.8], R_TOOL_DOWN)
    s = np.linspace(0.0, 1.0, 1501)
    P, R = line.positions(s), line.rotations(s)
    q_path = ik.solve(P, R, Q0)
    q = np.array(Q0)
    rows = []
    for k in range(s.size):
        q = ik.solve_one(P[k], R[k], q)
        rows.append(q)
    np.testing.assert_allclose(np.array(rows), q_path, rtol=0, atol=1e-14)
    q_each = ik.solve_each(P, R, np.r_[[Q0], q_path[:-1]])
    np.testing.assert_allclose(q_each, q_path, rtol=0, atol=1e-14)
    assert np.abs(np.diff(q_path, axis=0)).max() < 0.01  # one branch all along


def test_every_candidate_solves_the_pose(robot):
    """The eight branches (shoulder, elbow, wrist) are eight solutions of one pose."""
    _, chain, ik = robot
    rng = np.random.default_rng(5)
    q_true, p, R = _well_conditioned_poses(chain, rng, cases(50), sigma_min=0.1)
    cand = candidates(ik._K, p, R)
    for j in range(8):
        ok = cand.problem[:, j] == 0
        err = ik.pose_errors(cand.q[ok, j], p[ok], R[ok])
        assert np.abs(err).max() < 1e-10, f"branch {j}"
    # the branches differ from one another: eight distinct rows per pose
    for k in range(p.shape[0]):
        rows = cand.q[k][cand.problem[k] == 0]
        d = np.abs(np.angle(np.exp(1j * (rows[:, None, :] - rows[None, :, :])))).max(axis=2)
        assert (d + np.eye(len(rows)) * 10).min() > 1e-6


def test_the_branch_nearest_the_seed_and_whole_turns(robot):
    """A seed one turn away on joint 4 or 6 gets the solution a turn away (within limits)."""
    _, chain, ik = robot
    q0 = np.array([0.3, 0.2, -0.4, 0.5, 1.0, -0.7])
    pose = chain.poses(q0[None])
    for joint in (3, 5):
        seed = q0.copy()
        seed[joint] += 2 * math.pi
        q = ik.solve_one(pose.position[0], pose.rotation[0], seed)
        np.testing.assert_allclose(q, seed - np.r_[0, 0, 0, 0, 0, 0] * 0, atol=1e-12)
    # the wrist-flipped branch is the nearest from a seed near it
    flipped = q0 + np.array([0, 0, 0, math.pi, 0, math.pi])
    flipped[4] = -q0[4]
    q = ik.solve_one(pose.position[0], pose.rotation[0], flipped + 0.01)
    np.testing.assert_allclose(q, flipped, atol=1e-12)


def test_unreachable_and_singular_poses_name_the_pose(robot):
    _, chain, ik = robot
    with pytest.raises(KinematicsError, match=r"pose p = \[6.0, 0.0, 0.8\].*out of reach"):
        ik.solve_one([6.0, 0.0, 0.8], R_TOOL_DOWN, Q0)
    with pytest.raises(KinematicsError, match=r"pose p = \[6.0, 0.0, 0.8\].*out of reach"):
        ik.solve([[1.8, 0.0, 0.8], [6.0, 0.0, 0.8]], [R_TOOL_DOWN] * 2, Q0)
    # the wrist singularity: q5 = 0, axes a4 and a6 aligned
    q = np.array([0.2, 0.3, -0.5, 0.4, 0.0, -0.3])
    pose = chain.poses(q[None])
    with pytest.raises(KinematicsError, match=r"wrist singularity.*'a4'.*'a6'"):
        ik.solve_one(pose.position[0], pose.rotation[0], q + 0.05)
    with pytest.raises(KinematicsError, match=r"'a2' in the arm's plane, the arm reaches"):
        ik.solve_one([1.8, 0.0, 3.2], R_TOOL_DOWN, Q0)
    # the wrist centre on the axis of a1: this arm's joints 2-4 sit 0.976 mm off the plane
    # of a1, so it keeps the wrist centre at least that far from the axis (out of reach)
    geo = ik.geometry
    c = np.array([geo.o[0][0], geo.o[0][1], 1.9])
    p = c + (geo.frame_position - geo.c0)  # R = R_f(0): Rg = 1, the wrist centre at c
    with pytest.raises(KinematicsError, match=r"from the axis of joint 'a1'.*offset 0.000976 m"):
        ik.solve_one(p, geo.frame_rotation, Q0)


def test_the_shoulder_singularity_of_an_arm_without_lateral_offset():
    import pinocchio as pin

    model = build_model()
    pl = model.jointPlacements[4]  # a4's origin moved so that joints 2-4 lie in a1's plane
    model.jointPlacements[4] = pin.SE3(pl.rotation, pl.translation + [0.0, 0.000976, 0.0])
    ik = SphericalWristIk(SerialChain(model, "tcp"))
    assert abs(ik._K.c0n) < 1e-15
    geo = ik.geometry
    c = np.array([geo.o[0][0], geo.o[0][1], 1.9])
    p = c + (geo.frame_position - geo.c0)
    with pytest.raises(KinematicsError, match="shoulder singularity.*'a1'.*not determined"):
        ik.solve_one(p, geo.frame_rotation, Q0)


def test_a_path_through_the_wrist_singularity_is_an_error(robot):
    """q5 crossing zero between two samples: the branch's q4, q6 jump by about pi."""
    _, chain, ik = robot
    q = np.tile([0.2, 0.3, -0.5, 0.4, 0.0, -0.3], (41, 1))
    q[:, 4] = np.linspace(0.2, -0.2, 41) + 0.005  # never exactly 0
    poses = chain.poses(q)
    with pytest.raises(KinematicsError, match="jump by .* rad .* singularity") as exc:
        ik.solve(poses.position, poses.rotation, q[0])
    assert JUMP_RAD < 1.0 and "p = [" in str(exc.value)


def test_kinematics_uses_the_closed_form_and_ik_path_is_vectorised(kin):
    assert kin.method == "closed_form"
    arc = ArcPath([1.8, -0.4, 0.8], [1.9, 0.0, 0.9], [1.8, 0.4, 0.8], R_TOOL_DOWN)
    s = np.linspace(0.0, 1.0, 401)
    P, R = arc.positions(s), arc.rotations(s)
    q = kin.ik_path(P, R, Q0)
    numeric = Kinematics(build_model(), "tcp", method="numeric")
    q_num = numeric.ik_path(P, R, Q0)
    np.testing.assert_allclose(q, q_num, atol=1e-9)  # the numeric one to its 1e-10 tolerance
    np.testing.assert_allclose(kin.positions(q), P, atol=1e-12)
    with pytest.raises(KinematicsError, match="'a3'.*outside its limits"):
        kin.ik_path([[0.0, 0.0, 0.0], [0.001, 0.0, 0.0]], [R_TOOL_DOWN] * 2, Q0)
    # along a path the branch stays: a pose only the other shoulder branch reaches is out
    with pytest.raises(KinematicsError, match=r"p = \[0.0, 0.0, 0.0\].*out of reach"):
        kin.ik_path([[1.8, 0.0, 0.8], [0.0, 0.0, 0.0]], [R_TOOL_DOWN] * 2, Q0)


def _perturbed_model(wrist_offset_m: float, tilt_rad: float):
    """The reference robot with a5's origin moved off the a4 axis and a3's frame tilted."""
    import pinocchio as pin

    model = build_model()
    pl = model.jointPlacements[5]
    model.jointPlacements[5] = pin.SE3(pl.rotation, pl.translation + [0.0, wrist_offset_m, 0.0])
    pl = model.jointPlacements[3]
    tilt = pin.utils.rpyToMatrix(tilt_rad, 0.0, 0.0)
    model.jointPlacements[3] = pin.SE3(pl.rotation @ tilt, pl.translation)
    return model


def test_a_robot_file_off_the_ideal_geometry_gets_newton_steps():
    model = _perturbed_model(2e-4, 3e-5)
    chain = SerialChain(model, "tcp")
    geo = wrist_geometry(chain)
    assert geo is not None and not geo.exact
    assert 1e-4 < geo.wrist_offset_m < 3e-4 and abs(geo.parallel_angle - 3e-5) < 1e-9
    ik = SphericalWristIk(chain)
    rng = np.random.default_rng(9)
    q_true, p, R = _well_conditioned_poses(chain, rng, cases(500))
    q = ik.solve_each(p, R, q_true + rng.normal(0, 0.01, q_true.shape))
    assert 1 <= ik.newton_steps <= 3
    err = ik.pose_errors(q, p, R)
    assert np.abs(err).max() < 1e-10
    np.testing.assert_allclose(q, q_true, atol=1e-9)
    kin = Kinematics(model, "tcp")
    assert kin.method == "closed_form"
    q1 = kin.ik(p[0], R[0], q_true[0] + 0.01, check_limits=False)
    p1, R1 = kin.fk(q1)
    assert np.linalg.norm(p1 - p[0]) < 1e-10 and rotation_error(R1, R[0]) < 1e-10


def test_a_robot_without_a_spherical_wrist_keeps_the_numeric_ik():
    model = _perturbed_model(0.05, 0.0)  # 5 cm off: not a spherical wrist
    assert wrist_geometry(SerialChain(model, "tcp")) is None
    kin = Kinematics(model, "tcp")
    assert kin.method == "numeric" and kin.closed_form is None
    with pytest.raises(KinematicsError, match="no spherical wrist"):
        Kinematics(model, "tcp", method="closed_form")
    with pytest.raises(KinematicsError, match="method = 'fast'"):
        Kinematics(model, "tcp", method="fast")
