"""The demo's joint trajectories: a rest-to-rest quintic move of every axis, and its speed."""

from __future__ import annotations

from collections.abc import Callable

from numpy.typing import ArrayLike

__all__ = ["Trajectory", "demo_trajectory", "demo_velocity"]

Trajectory = Callable[[float], ArrayLike]
"""``t [s] -> one value per joint`` (setpoints [rad], velocities [rad/s], ...)."""


def demo_trajectory(axes: int, duration_s: float) -> Callable[[float], list[float]]:
    """Joint setpoints q(t) [rad] for a demo: a rest-to-rest quintic move of every axis.

    Axis i moves by 0.2 (i + 1) rad over the first 80 % of ``duration_s`` and then rests;
    peak speed 1.875 * 0.2 (i + 1) / (0.8 duration) rad/s.
    """
    move = 0.8 * duration_s

    def q(t: float) -> list[float]:
        u = min(max(t / move, 0.0), 1.0) if move > 0 else 1.0
        s = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
        return [0.2 * (i + 1) * s for i in range(axes)]

    return q


def demo_velocity(axes: int, duration_s: float) -> Callable[[float], list[float]]:
    """The joint velocities dq(t) [rad/s] of ``demo_trajectory`` (its exact derivative)."""
    move = 0.8 * duration_s

    def dq(t: float) -> list[float]:
        if move <= 0 or not 0.0 < t < move:
            return [0.0] * axes
        u = t / move
        ds = 30.0 * u * u * (1.0 - u) ** 2 / move
        return [0.2 * (i + 1) * ds for i in range(axes)]

    return dq
