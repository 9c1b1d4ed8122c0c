"""Running the CAN servo system: virtual-time stepping and a real-time wall-clock cycle.

``run_virtual`` steps cycles n = 1..N at t_n = n T with no threads and no wall clock, so
the frame log depends only on the inputs and the seed. ``run_realtime`` (from
``hil_mock.realtime``, importable here) runs the same cycle on the wall clock to absolute
deadlines and stops by itself after the requested duration, with its statistics. Both
move along ``hil_mock.trajectory.demo_trajectory`` unless given a trajectory.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from hil_mock.errors import CanConfigError
from hil_mock.realtime import REALTIME_SWITCH_INTERVAL_S, run_realtime
from hil_mock.system import CanServoSystem
from hil_mock.trajectory import Trajectory, demo_trajectory, demo_velocity
from zts_fmu.checks import finite_positive

__all__ = ["run_virtual", "run_realtime", "REALTIME_SWITCH_INTERVAL_S"]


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
