"""The demo trajectories (hil_mock.trajectory): a rest-to-rest quintic move of every axis
over the first 80 % of the run, and its exact derivative."""

import pytest

from hil_mock.trajectory import demo_trajectory, demo_velocity


def test_the_move_rests_at_both_ends_and_its_velocity_is_its_derivative():
    q, dq = demo_trajectory(3, 1.0), demo_velocity(3, 1.0)
    assert q(0.0) == [0.0, 0.0, 0.0] and dq(0.0) == [0.0, 0.0, 0.0]
    assert q(0.8) == pytest.approx([0.2, 0.4, 0.6]) and q(1.0) == q(0.8)
    assert dq(0.9) == [0.0, 0.0, 0.0]
    h = 1e-6
    for t in (0.1, 0.4, 0.7):
        slope = [(b - a) / (2 * h) for a, b in zip(q(t - h), q(t + h), strict=True)]
        assert dq(t) == pytest.approx(slope, rel=1e-6)
    # the peak speed the docstring gives: 1.875 * 0.2 (i + 1) / (0.8 duration)
    assert dq(0.4) == pytest.approx([1.875 * 0.2 * (i + 1) / 0.8 for i in range(3)])
