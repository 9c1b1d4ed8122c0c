"""The Spong flexible-joint robot on pinocchio: equilibrium, modes, linearisation, accuracy."""

import math

import numpy as np
import pinocchio as pin
import pytest
from support import refused_by_master

from cosim.experiment.metrics import overshoot, settle_time
from modelica_like_models.components import ModelError
from modelica_like_models.flexible_robot import (
    FlexibleJointRobot,
    RobotParameters,
    default_parameters,
    linearized_modes,
    reference_move,
)
from modelica_like_models.robot import Q0, TCP_Q0, build_model
from zts_fmu.blocks.contract import StepStatus


@pytest.fixture(scope="module")
def move():
    return reference_move()


def _run(robot, move, seconds):
    robot.reset()
    n = int(round(seconds / robot.h))
    tcp = np.empty((n, 3))
    last = move.t.size - 1
    for k in range(n):
        tcp[k] = robot.outputs["tcp_position"]
        i = min(k, last)
        robot.set_input("q_ref", move.q[i])
        robot.set_input("v_ff", move.qd[i] if k <= last else 0.0)
        robot.set_input("a_ff", move.qdd[i] if k <= last else 0.0)
        assert robot.step(k, robot.h) == StepStatus.OK, robot.message
    return np.arange(n) * robot.h, tcp


def test_stiffness_and_damping_follow_the_robot_figures():
    p = default_parameters()
    # figures: K = (3.51e5, 6.28e5, 7.27e5, 1.50e4, 2.12e4, 2.94e3), D = (3324, ... 29.8)
    k_fig = [3.51e5, 6.28e5, 7.27e5, 1.50e4, 2.12e4, 2.94e3]
    d_fig = [3324, 5107, 2744, 155, 352, 29.8]
    assert p.K == pytest.approx(k_fig, rel=3e-3)
    assert p.D == pytest.approx(d_fig, rel=3e-3)
    # motors locked, springs plus gravity stiffness: the figures' coupled modes
    # (2.84 ... 10.46 Hz, measured by the figures' authors; we get 2.840, 3.794, 4.666,
    # 5.415, 7.360, 10.549 Hz, so within 2 %)
    model = build_model()
    data = model.createData()
    m = pin.crba(model, data, np.array(Q0))
    m = np.triu(m) + np.triu(m, 1).T
    dg = pin.computeGeneralizedGravityDerivatives(model, data, np.array(Q0))
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(m, np.diag(p.K) + dg)).real)
    f = np.sqrt(w2) / (2 * math.pi)
    assert f == pytest.approx([2.84, 3.86, 4.63, 5.42, 7.36, 10.46], rel=0.02)


def test_rest_at_q0_is_an_equilibrium():
    robot = FlexibleJointRobot(1e-3)
    robot.reset()
    assert robot.outputs["tcp_position"] == pytest.approx(TCP_Q0, abs=1e-9)
    for n in range(500):
        robot.set_input("q_ref", Q0)
        assert robot.step(n, 1e-3) == StepStatus.OK
    assert robot.outputs["q_link"] == pytest.approx(Q0, abs=1e-10)
    assert robot.outputs["tcp_position"] == pytest.approx(TCP_Q0, abs=1e-9)
    quat = robot.outputs["tcp_quaternion"]
    assert np.linalg.norm(quat) == pytest.approx(1.0, abs=1e-12)


def test_linearised_link_rows_match_crba_and_gravity_derivatives():
    # finite differences of the ABA right-hand side against CRBA and analytic dg/dq
    robot = FlexibleJointRobot(1e-3)
    a = linearized_modes(robot)["A"]
    model = robot.model
    data = model.createData()
    q = np.array(Q0)
    m = pin.crba(model, data, q)
    m = np.triu(m) + np.triu(m, 1).T
    dg = pin.computeGeneralizedGravityDerivatives(model, data, q)
    k, d = np.diag(robot.params.K), np.diag(robot.params.D)
    minv = np.linalg.inv(m)
    expect = np.hstack([-minv @ (k + dg), -minv @ d, minv @ k, minv @ d, np.zeros((6, 6))])
    # at rest theta - q = K^-1 g, so the spring term needs no further correction
    assert np.max(np.abs(a[6:12] - expect)) < 1e-4 * np.max(np.abs(expect))


def test_closed_loop_modes_are_stable_and_near_the_locked_modes():
    modes = linearized_modes(FlexibleJointRobot(1e-3))
    f = np.array(modes["freq_hz"][:6])
    assert np.all(np.array(modes["zeta"]) > 0)
    # the servo lowers the locked-motor modes (2.84 ... 10.46 Hz) somewhat
    locked = np.array([2.84, 3.86, 4.63, 5.42, 7.36, 10.46])
    assert np.all(f < locked) and np.all(f > 0.8 * locked)


@pytest.mark.slow
def test_one_and_ten_kilohertz_agree_on_the_reference_move(move):
    t, tcp1 = _run(FlexibleJointRobot(1e-3, q_init=move.q[0]), move, 3.0)
    _, tcp10 = _run(FlexibleJointRobot(1e-3, q_init=move.q[0], substeps=10), move, 3.0)
    assert np.max(np.linalg.norm(tcp1 - tcp10, axis=1)) < 1e-6
    # the robot figures: about 4.4 mm overshoot, within 1 mm from about 2.44 s
    # (we get 4.42 mm and 2.447 s; 10 % bands guard against regressions)
    end = move.tcp[-1]
    assert overshoot(t, tcp1, end, move.duration) == pytest.approx(4.4e-3, rel=0.1)
    assert settle_time(t, tcp1, end, 1e-3) == pytest.approx(2.44, abs=0.1)
    assert np.linalg.norm(tcp1[-1] - end) < 1e-3


def test_gravity_feedforward_holds_the_pose_too():
    # at rest the two feedforward choices are the same torque g(q)
    robot = FlexibleJointRobot(1e-3, torque_feedforward="gravity", velocity_feedforward=False)
    robot.reset()
    for n in range(200):
        assert robot.step(n, 1e-3) == StepStatus.OK
    assert robot.outputs["q_link"] == pytest.approx(Q0, abs=1e-10)


def test_reference_move_reaches_the_line(move):
    assert move.duration == pytest.approx(1.7, abs=1e-9)
    kin_tcp = move.tcp
    assert kin_tcp[0] == pytest.approx([1.8, -0.5, 0.8])
    assert kin_tcp[-1] == pytest.approx([1.8, 0.5, 0.8])
    assert np.all(move.qd[0] == 0) and np.max(np.abs(move.qd[-1])) < 1e-9


def test_bad_values():
    with pytest.raises(ModelError, match=r"step h = 0.0 s: it must be a finite number > 0"):
        FlexibleJointRobot(0.0)
    with pytest.raises(ModelError, match="substeps"):
        FlexibleJointRobot(1e-3, substeps=0)
    p = default_parameters()
    with pytest.raises(ModelError, match="K ="):
        RobotParameters(K=-p.K, D=p.D, B=p.B, kp=p.kp, kv=p.kv, Ti=p.Ti)
    with pytest.raises(ModelError, match="'pid'"):
        FlexibleJointRobot(1e-3, torque_feedforward="pid")
    robot = FlexibleJointRobot(1e-3)
    robot.reset()
    assert "the run's step is h = 0.0001 s" in refused_by_master(robot, 1e-4)


def test_servo_rows_match_the_blocks_cascade_controller():
    # the robot's inline servo against the Modelica.Blocks-like CascadeController
    from modelica_like_models.components import CascadeController

    robot = FlexibleJointRobot(1e-3)
    a = linearized_modes(robot)["A"]
    p = robot.params
    for i in range(6):
        ctrl = CascadeController("s", p.kp[i], p.kv[i], p.Ti[i]).state_space()
        d = np.asarray(ctrl.D)[0]  # tau per (q_ref, v_ff, tau_ff, q_meas, w_meas)
        c = float(np.asarray(ctrl.C)[0, 0])  # tau per integrator state
        b = p.B[i]
        # theta'' = (tau_m - K (theta - q) - D (theta' - q')) / B
        assert a[18 + i, 12 + i] == pytest.approx((d[3] - p.K[i]) / b, rel=1e-6)
        assert a[18 + i, 18 + i] == pytest.approx((d[4] - p.D[i]) / b, rel=1e-6)
        assert a[18 + i, 24 + i] == pytest.approx(c / b, rel=1e-6)
        assert a[18 + i, 0 + i] == pytest.approx(p.K[i] / b, rel=1e-6)
