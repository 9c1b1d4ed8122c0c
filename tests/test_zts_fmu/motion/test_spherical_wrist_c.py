"""The C closed-form IK (zts_fmu/c/ik_spherical.c) against the Python one, pose by pose.

Topology: pose --[SphericalWristIk.solve_one (Python floats)]--> q
          pose --[ik_sw_solve (C, ctypes)]--------------------> q    (the same branch rule)
"""

import ctypes

import numpy as np
import pytest
from support import cases

from modelica_like_models.robot import JOINT_LOWER, JOINT_UPPER, Q0, R_TOOL_DOWN, build_model
from zts_fmu.errors import KinematicsError
from zts_fmu.motion.chain import SerialChain
from zts_fmu.motion.paths import LinePath
from zts_fmu.motion.spherical_wrist import SphericalWristIk
from zts_fmu.motion.spherical_wrist_c import (
    CSphericalWristIk,
    IkRobot,
    c_initializer,
    robot_struct,
)


@pytest.fixture(scope="module")
def pair():
    chain = SerialChain(build_model(), "tcp")
    ik = SphericalWristIk(chain)
    return chain, ik, CSphericalWristIk(ik)


@pytest.mark.slow
def test_c_and_python_give_the_same_joints(pair):
    chain, ik, cik = pair
    rng = np.random.default_rng(17)
    n = cases(5000)
    q = rng.uniform(JOINT_LOWER, JOINT_UPPER, (3 * n, 6))
    smin = np.linalg.svd(chain.jacobians(q), compute_uv=False)[:, -1]
    q = q[smin > 0.05][:n]  # away from singularities, where rounding is not amplified
    poses = chain.poses(q)
    seeds = q + rng.normal(0, 0.05, q.shape)
    for i in range(q.shape[0]):
        p, R = poses.position[i], poses.rotation[i]
        got = cik.solve_one(p, R, seeds[i])
        want = ik.solve_one(p, R, seeds[i])
        assert np.abs(got - want).max() < 1e-13, f"pose {i}: q = {q[i].tolist()}"
        np.testing.assert_array_equal(cik.labels, ik.labels)


def test_c_follows_a_path_on_one_branch_and_refuses_what_python_refuses(pair):
    chain, ik, cik = pair
    line = LinePath([1.8, -0.5, 0.8], [1.8, 0.5, 0.8], R_TOOL_DOWN)
    s = np.linspace(0.0, 1.0, 1001)
    P, R = line.positions(s), line.rotations(s)
    want = ik.solve(P, R, Q0)
    q = np.array(Q0)
    for k in range(s.size):
        q = cik.solve_one(P[k], R[k], q)
        assert np.abs(q - want[k]).max() < 1e-13
    with pytest.raises(KinematicsError, match=r"\[6.0, 0.0, 0.8\] m is out of reach"):
        cik.solve_one([6.0, 0.0, 0.8], R_TOOL_DOWN, Q0)
    qs = np.array([0.2, 0.3, -0.5, 0.4, 0.0, -0.3])  # q5 = 0: axes a4 and a6 aligned
    pose = chain.poses(qs[None])
    with pytest.raises(KinematicsError, match="wrist singularity"):
        cik.solve_one(pose.position[0], pose.rotation[0], qs + 0.05)


def test_c_chain_jacobian_and_solve(pair):
    chain, _, cik = pair
    rng = np.random.default_rng(2)
    for q in rng.uniform(JOINT_LOWER, JOINT_UPPER, (50, 6)):
        p, R = cik.pose(q)
        want = chain.poses(q[None])
        np.testing.assert_allclose(p, want.position[0], atol=1e-14)
        np.testing.assert_allclose(R, want.rotation[0], atol=1e-14)
        J = cik.jacobian(q)
        np.testing.assert_allclose(J, chain.jacobians(q[None])[0], atol=1e-13)
        b = rng.normal(size=6)
        np.testing.assert_allclose(cik.solve6(J, b), np.linalg.solve(J, b), rtol=1e-9,
                                   atol=1e-9 * np.abs(np.linalg.solve(J, b)).max())  # fmt: skip
    with pytest.raises(KinematicsError, match="singular"):
        cik.solve6(np.zeros((6, 6)), np.ones(6))


def test_the_c_initializer_carries_every_number(pair):
    _, ik, _ = pair
    text = c_initializer(robot_struct(ik))
    assert text.count("{") == text.count("}")
    numbers = text.replace("{", " ").replace("}", " ").replace(",", " ").split()
    # the chain (6 x (9 + 3 + 3) + 9 + 3 numbers) and the constants (72): the whole struct
    assert len(numbers) == 6 * 15 + 12 + 72 == ctypes.sizeof(IkRobot) // 8
    assert all(float(x) == float(x) for x in numbers)
    assert repr(float(ik._K.rho3)) in numbers  # shortest round-trip text
