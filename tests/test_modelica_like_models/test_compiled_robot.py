"""The compiled robot step (C) against the Python model, its reference implementation.

Topology (both alike)::

    q_ref, v_ff, a_ff --> [FlexibleJointRobot: hold, RK4 of ABA + servo] --> x, TCP pose

The rigid-body algorithms of the C step are held to pinocchio's; the whole step to the
Python step, over the reference move and a random excitation, to 1e-12.
"""

import numpy as np
import pinocchio as pin
import pytest
from support import cases

from modelica_like_models.compiled_robot import CompiledRobot
from modelica_like_models.flexible_robot import FlexibleJointRobot, reference_move
from modelica_like_models.robot import JOINT_LOWER, JOINT_UPPER, Q0, build_model
from zts_fmu.blocks.contract import StepStatus

H = 1e-3


@pytest.fixture(scope="module")
def move():
    return reference_move(H)


def _pair(**kw):
    q0 = kw.pop("q_init", Q0)
    return (FlexibleJointRobot(H, q_init=q0, compiled=False, **kw),
            FlexibleJointRobot(H, q_init=q0, compiled=True, **kw))  # fmt: skip


def _drive(robot, inputs):
    """States (n, 30) and TCP poses (n, 7) after each step of the input rows (n, 18)."""
    robot.reset()
    x = np.empty((len(inputs), 30))
    pose = np.empty((len(inputs), 7))
    for k, row in enumerate(inputs):
        robot.set_input("q_ref", row[:6])
        robot.set_input("v_ff", row[6:12])
        robot.set_input("a_ff", row[12:])
        assert robot.step(k, H) == StepStatus.OK, robot.message
        x[k] = robot.state
        pose[k, :3] = robot.outputs["tcp_position"]
        pose[k, 3:] = robot.outputs["tcp_quaternion"]
    return x, pose


def _reference_inputs(move, seconds=3.0):
    n = int(round(seconds / H))
    last = move.t.size - 1
    rows = np.zeros((n, 18))
    for k in range(n):
        i = min(k, last)
        rows[k, :6] = move.q[i]
        if k <= last:
            rows[k, 6:12], rows[k, 12:] = move.qd[i], move.qdd[i]
    return rows


def _scale(x):
    """1e-12 of each state entry's range over the run (angles, rates, integrators)."""
    return np.maximum(np.abs(x).max(axis=0), 1.0)


def test_rigid_body_algorithms_equal_pinocchio():
    model = build_model()
    data = model.createData()
    _, robot = _pair()
    c = robot._c_robot
    rng = np.random.default_rng(12)
    fid = model.getFrameId("tcp")
    for _ in range(cases(300)):
        q = rng.uniform(JOINT_LOWER, JOINT_UPPER)
        v, a, tau = rng.normal(0, 1.0, 6), rng.normal(0, 5.0, 6), rng.normal(0, 500.0, 6)
        ref = pin.aba(model, data, q, v, tau)
        np.testing.assert_allclose(c.aba(q, v, tau), ref, rtol=1e-11,
                                   atol=1e-11 * np.abs(ref).max())  # fmt: skip
        ref = pin.rnea(model, data, q, v, a)
        np.testing.assert_allclose(c.rnea(q, v, a), ref, rtol=1e-12,
                                   atol=1e-12 * np.abs(ref).max())  # fmt: skip
        pin.framesForwardKinematics(model, data, q)
        np.testing.assert_allclose(c.frame_pose(q), pin.SE3ToXYZQUAT(data.oMf[fid]), atol=1e-14)
    q = rng.uniform(JOINT_LOWER, JOINT_UPPER, (50, 6))
    want = []
    for row in q:
        pin.framesForwardKinematics(model, data, row)
        want.append(data.oMf[fid].translation.copy())
    np.testing.assert_allclose(c.frame_positions(q), np.array(want), atol=1e-14)


def test_the_reference_move_equals_the_python_step(move):
    py, cc = _pair()
    rows = _reference_inputs(move)
    x_py, pose_py = _drive(py, rows)
    x_c, pose_c = _drive(cc, rows)
    err = np.abs(x_c - x_py) / _scale(x_py)
    at = np.unravel_index(err.argmax(), err.shape)
    assert err.max() < 1e-12, f"state error {err.max():.3g} at {at}"
    assert np.abs(pose_c - pose_py).max() < 1e-12


@pytest.mark.parametrize(
    "options",
    [{}, {"substeps": 3}, {"torque_feedforward": "gravity", "velocity_feedforward": False}],
)
def test_a_random_excitation_equals_the_python_step(options):
    rng = np.random.default_rng(21)
    n = 1500
    # a random walk of the reference about Q0 with random rates: the servo, the springs
    # and the coupled dynamics all move
    rows = np.zeros((n, 18))
    rows[:, :6] = Q0 + np.cumsum(rng.normal(0, 2e-3, (n, 6)), axis=0)
    rows[:, 6:12] = rng.normal(0, 0.3, (n, 6))
    rows[:, 12:] = rng.normal(0, 3.0, (n, 6))
    py, cc = _pair(**options)
    x_py, pose_py = _drive(py, rows)
    x_c, pose_c = _drive(cc, rows)
    err = np.abs(x_c - x_py) / _scale(x_py)
    assert err.max() < 1e-12, f"state error {err.max():.3g}"
    assert np.abs(pose_c - pose_py).max() < 1e-12


def test_the_compiled_state_is_the_block_state_and_a_blow_up_is_an_error():
    _, cc = _pair()
    cc.reset()
    py, _ = _pair()
    py.reset()
    np.testing.assert_allclose(cc.state, py.state, atol=1e-15)  # the same equilibrium
    assert cc.outputs["q_link"].base is not None  # views of the C struct, no copies
    cc.set_input("q_ref", np.full(6, 1e300))
    status = StepStatus.OK
    for k in range(5):
        status = cc.step(k, H)
        if status != StepStatus.OK:
            break
    assert status == StepStatus.ERROR and "non-finite" in cc.message


def test_compiled_robot_checks_its_parameters():
    from modelica_like_models.components import ModelError

    model = build_model()
    ones = np.ones(6)
    with pytest.raises(ModelError, match="substeps = 0"):
        CompiledRobot(model, K=ones, D=ones, B=ones, kp=ones, kv=ones, a_rows=np.ones((5, 6)),
                      h=H, substeps=0, torque_ff="gravity", velocity_ff=True)  # fmt: skip
    with pytest.raises(ModelError, match="joint 3: K = -1"):
        CompiledRobot(model, K=np.r_[1, 1, -1, 1, 1, 1], D=ones, B=ones, kp=ones, kv=ones,
                      a_rows=np.ones((5, 6)), h=H, substeps=1, torque_ff="gravity",
                      velocity_ff=True)  # fmt: skip


def test_rigid_inverse_dynamics_rows_in_c_equal_pinocchio():
    """modelica_like_models.robot.rigid_inverse_dynamics runs the rows through the compiled
    RNEA; row by row pinocchio gives the same torques (1e-12 of each joint's peak)."""
    from modelica_like_models.robot import rigid_inverse_dynamics

    model = build_model()
    data = model.createData()
    f = rigid_inverse_dynamics(model)
    rng = np.random.default_rng(8)
    n = cases(2000)
    q = rng.uniform(JOINT_LOWER, JOINT_UPPER, (n, 6))
    qd, qdd = rng.normal(0, 1.0, (n, 6)), rng.normal(0, 5.0, (n, 6))
    want = np.array([pin.rnea(model, data, q[i], qd[i], qdd[i]) for i in range(n)])
    got = f(q, qd, qdd)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
