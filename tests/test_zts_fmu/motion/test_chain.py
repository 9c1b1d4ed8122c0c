"""The batched serial chain against pinocchio, row by row: FK, Jacobian, drift."""

import numpy as np
import pinocchio as pin
import pytest
from support import cases

from modelica_like_models.robot import JOINT_LOWER, JOINT_UPPER, build_model
from zts_fmu.errors import KinematicsError
from zts_fmu.motion.chain import SerialChain, rotation_vectors


@pytest.fixture(scope="module")
def model():
    return build_model()


def test_poses_jacobians_and_drift_equal_pinocchio(model):
    chain = SerialChain(model, "tcp")
    data = model.createData()
    fid = model.getFrameId("tcp")
    rng = np.random.default_rng(4)
    n = cases(500)
    q = rng.uniform(JOINT_LOWER, JOINT_UPPER, (n, 6))
    qd = rng.normal(0.0, 1.0, (n, 6))
    poses = chain.poses(q)
    J = chain.jacobian_of(poses)
    drift = chain.drift_of(poses, qd)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for i in range(n):
        pin.framesForwardKinematics(model, data, q[i])
        M = data.oMf[fid]
        np.testing.assert_allclose(poses.position[i], M.translation, rtol=0, atol=1e-14)
        np.testing.assert_allclose(poses.rotation[i], M.rotation, rtol=0, atol=1e-14)
        Jp = pin.computeFrameJacobian(model, data, q[i], fid, lwa)
        np.testing.assert_allclose(J[i], Jp, rtol=0, atol=1e-13)
        pin.forwardKinematics(model, data, q[i], qd[i], np.zeros(6))
        a = pin.getFrameClassicalAcceleration(model, data, fid, lwa)
        np.testing.assert_allclose(drift[i], np.r_[a.linear, a.angular], rtol=0, atol=1e-12)
        for j in range(6):  # world axes and origins of the joints
            np.testing.assert_allclose(poses.origins[i, j], data.oMi[j + 1].translation,
                                       atol=1e-14)  # fmt: skip


def test_rotation_vectors_are_log3(model):
    rng = np.random.default_rng(1)
    u = rng.normal(size=(200, 3))
    w = u / np.linalg.norm(u, axis=1, keepdims=True) * rng.uniform(1e-9, 3.0, (200, 1))
    R = np.array([pin.exp3(v) for v in w])
    np.testing.assert_allclose(rotation_vectors(R), w, rtol=1e-9, atol=1e-15)


def test_a_model_that_is_no_chain_is_refused(model):
    with pytest.raises(KinematicsError, match="'nope'"):
        SerialChain(model, "nope")
    free = pin.Model()
    free.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "slide")
    free.addFrame(pin.Frame("tip", 1, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    with pytest.raises(KinematicsError, match="'slide' is not revolute"):
        SerialChain(free, "tip")
    with pytest.raises(KinematicsError, match=r"N x 6"):
        SerialChain(model, "tcp").poses(np.zeros((3, 5)))
