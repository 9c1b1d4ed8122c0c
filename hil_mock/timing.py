"""Running the CAN servo system: virtual-time stepping and a real-time wall-clock cycle.

``run_virtual`` steps cycles n = 1..N at t_n = n T with no threads and no wall clock, so
the frame log depends only on the inputs and the seed. ``run_realtime`` (from
``hil_mock.realtime``, importable here) runs the same cycle on the wall clock to absolute
deadlines and stops by itself after the requested duration, with its statistics.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from numpy.typing import ArrayLike

from hil_mock.errors import CanConfigError
from hil_mock.realtime import REALTIME_SWITCH_INTERVAL_S, run_realtime
from hil_mock.system import CanServoSystem
from zts_fmu.checks import finite_positive

Trajectory = Callable[[float], ArrayLike]
"""``t [s] -> one value per joint`` (setpoints [rad], velocities [rad/s], ...)."""

__all__ = [
    "demo_trajectory",
    "demo_velocity",
    "run_virtual",
    "run_realtime",
    "REALTIME_SWITCH_INTERVAL_S",
]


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


def _check_duration(duration_s: float, period_s: float) -> int:
    finite_positive(duration_s, "duration", CanConfigError, "s")
    return max(1, round(duration_s / period_s))


def run_virtual(
    system: CanServoSystem,
    duration_s: float,
    trajectory: Trajectory | None = None,
    on_cycle: Callable[[int, CanServoSystem], object] | None = None,
    velocity: Trajectory | None = None,
) -> dict[str, Any]:
    """Bring the system up and step it in virtual time for ``duration_s``.

    Parameters
    ----------
    system : CanServoSystem in virtual-time mode, not yet brought up
    duration_s : float > 0 [s]
    trajectory : callable t [s] -> joint setpoints [rad], default ``demo_trajectory``
    on_cycle : callable (n, system) or None, called after every cycle
    velocity : callable t [s] -> joint velocities [rad/s] or None; sent as velocity
        offsets when the system runs with velocity feedforward (default: the demo's)

    Returns
    -------
    dict: ``system.summary()`` plus "wall_s" and "cost_per_cycle_us" (wall time per cycle)
    """
    cycles = _check_duration(duration_s, system.period_s)
    traj = trajectory or demo_trajectory(system.axes, duration_s)
    vel = velocity
    if vel is None and trajectory is None and system.master.velocity_feedforward:
        vel = demo_velocity(system.axes, duration_s)
    system.bring_up()
    t0 = time.perf_counter()
    for n in range(1, cycles + 1):
        t = n * system.period_s
        system.cycle(n, traj(t), None if vel is None else vel(t))
        if on_cycle is not None:
            on_cycle(n, system)
    wall = time.perf_counter() - t0
    out = system.summary()
    out["wall_s"] = wall
    out["cost_per_cycle_us"] = 1e6 * wall / cycles
    return out
