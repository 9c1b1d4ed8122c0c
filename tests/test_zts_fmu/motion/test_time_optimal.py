"""The rigid robot's time-optimal move along a path (the floor of every settle time)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from zts_fmu.motion.limits import HardLimits, LimitsError
from zts_fmu.motion.paths import ArcPath, LinePath
from zts_fmu.motion.time_optimal import time_optimal_move

LINE = LinePath([1.8, -0.5, 0.8], [1.8, 0.5, 0.8])
ARC = ArcPath([1.8, -0.5, 0.8], [2.0, 0.0, 0.8], [1.8, 0.5, 0.8])


def test_on_a_line_it_is_the_bang_bang_trapezoid():
    # L / v + v / a = 1.5 s; within tol of the end from T - sqrt(2 tol / a) on
    m = time_optimal_move(LINE, HardLimits(path_speed=1.0, path_acc=2.0))
    assert m.duration == pytest.approx(1.5, abs=1e-12)
    for tol in (1e-3, 1e-4):
        assert m.time_into_band(tol) == pytest.approx(1.5 - math.sqrt(2 * tol / 2.0), abs=1e-12)
    tri = time_optimal_move(LINE, HardLimits(path_speed=5.0, path_acc=2.0))  # 2 sqrt(L / a)
    assert tri.duration == pytest.approx(2 * math.sqrt(0.5), abs=1e-9)


def test_on_an_arc_the_acceleration_vector_is_the_friction_circle():
    # |a|^2 = a_t^2 + (v^2 / r)^2 <= a^2: from rest v^2(l) = (a r) sin(2 l / r) up to the
    # speed limit (1 m/s, reached where sin(2 l / r) = 1 / (a r)), then cruise; the
    # integral of dl / v, the analytic optimum, bounds the grid's time from above
    a, r, L = 2.0, ARC.radius, ARC.length
    l1 = 0.5 * r * math.asin(1.0 / (a * r))
    ramp = quad(lambda ell: 1.0 / math.sqrt(a * r * math.sin(2 * ell / r)), 0.0, l1)[0]
    exact = 2 * ramp + (L - 2 * l1) / 1.0
    m = time_optimal_move(ARC, HardLimits(path_speed=1.0, path_acc=2.0))
    assert exact - 1e-4 < m.duration <= exact + 1e-9  # a floor, to the grid's resolution
    # through the arc at most sqrt(a r): with no speed limit the cruise is that speed
    free = time_optimal_move(ARC, HardLimits(path_speed=10.0, path_acc=2.0))
    v = ARC.length * np.sqrt(free.x)
    assert v.max() <= math.sqrt(a * r) * (1 + 1e-9)
    assert v.max() == pytest.approx(math.sqrt(a * r), rel=1e-3)


def test_a_binding_joint_limit_slows_the_floor():
    # a joint map q(S) = S (one joint, 1 rad over the path) with qd <= 0.5 rad/s: the
    # cruise is 0.5 m/s along the 1 m line instead of 1 m/s
    def joint_map(s):
        s = np.asarray(s, dtype=float)
        return s[:, None], np.ones((s.size, 1)), np.zeros((s.size, 1))

    lim = HardLimits(path_speed=1.0, path_acc=2.0, joint_speed=[0.5])
    m = time_optimal_move(LINE, lim, joint_map=joint_map)
    assert m.duration == pytest.approx(1.0 / 0.5 + 0.5 / 2.0, abs=1e-9)
    with pytest.raises(LimitsError, match="joint limits are set"):
        time_optimal_move(LINE, lim)
    with pytest.raises(LimitsError, match="no acceleration or torque limit"):
        time_optimal_move(LINE, HardLimits(path_speed=1.0))


@pytest.mark.slow
def test_the_reference_robot_floor_on_the_line_is_the_closed_form():
    # the reference robot's joint limits do not bind on the reference line: the floor of
    # zts run is the closed form rigid_band there (1.468 s into 1 mm)
    from cosim.experiment.metrics import rigid_band
    from modelica_like_models.robot import (
        JOINT_MAX_ACC,
        JOINT_MAX_SPEED,
        JOINT_MAX_TORQUE,
        Q0,
        R_TOOL_DOWN,
        build_model,
        rigid_inverse_dynamics,
    )
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.limits import path_joint_map

    line = LinePath([1.8, -0.5, 0.8], [1.8, 0.5, 0.8], R_TOOL_DOWN, R_TOOL_DOWN)
    kin = Kinematics(build_model())
    jm = path_joint_map(line, kin, kin.ik(line.positions([0.0])[0], R_TOOL_DOWN, Q0))
    lim = HardLimits(1.0, 2.0, JOINT_MAX_SPEED, JOINT_MAX_ACC, JOINT_MAX_TORQUE)
    m = time_optimal_move(line, lim, joint_map=jm, inverse_dynamics=rigid_inverse_dynamics())
    assert m.time_into_band(1e-3) == pytest.approx(rigid_band(1.0, 1.0, 2.0, 1e-3), abs=1e-9)
