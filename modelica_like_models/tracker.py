"""Simulated laser-tracker measurements of rest-to-rest moves, for identifying plant modes.

On the 6-axis robot a pose is one move ending there: a straight tool-down line of 0.4 m in
a random direction, jerk-limited (v = 1 m/s, a = 2 m/s^2, j = 10 m/s^3).

A tracker sees the TCP position only, with white noise of a given standard deviation per
coordinate. On the decoupled linear plant, joints are observed three at a time through a
lever-arm map p = p0 + L q (L a 3 x 3 matrix of a random rotation times lever arms of
0.8-1.6 m, drawn per pose): eq. 13 with zero angular velocity can resolve at most three
joints from one position trace, so a "pose" of the six-joint plant is two measurements.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from modelica_like_models.axis import DecoupledPlant, LinearPlantBlock, table_one_plant
from modelica_like_models.components import ModelError

if TYPE_CHECKING:
    from modelica_like_models.flexible_robot import FlexibleJointRobot
    from zts_fmu.motion.kinematics import Kinematics

__all__ = [
    "TrackerTrace",
    "linear_plant_traces",
    "random_lever_map",
    "robot_trace",
    "random_robot_move",
    "WORKSPACE",
]

# the robot figures' workspace for the tool-down poses [m]: x, y, z ranges
WORKSPACE = ((1.3, 2.5), (-1.0, 1.0), (0.3, 1.5))


@dataclass(frozen=True)
class TrackerTrace:
    """One measured move: times, TCP positions and what identification needs.

    t : (m,) [s]; p : (m, 3) measured TCP positions [m]; q : (n,) joint positions at rest
    after the move [rad]; jacobian : callable q -> (6, n); joints : the 1-based joint
    numbers the trace's n columns are; t_move_end : end of the commanded move [s]
    """

    t: np.ndarray
    p: np.ndarray
    q: np.ndarray
    jacobian: Callable[[np.ndarray], np.ndarray]
    joints: tuple[int, ...]
    t_move_end: float


def _constant_jacobian(jac: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """The same matrix at every pose (a linear plant's lever map)."""
    return lambda _q: jac


def random_lever_map(rng: np.random.Generator) -> np.ndarray:
    """A 3 x 3 lever map: a random rotation (scipy) times lever arms of 0.8-1.6 m."""
    from scipy.spatial.transform import Rotation

    rot = Rotation.random(random_state=rng).as_matrix()
    return rot @ np.diag(rng.uniform(0.8, 1.6, 3))


def linear_plant_traces(
    plant: DecoupledPlant | None = None,
    *,
    noise_m: float = 5e-5,
    rng: np.random.Generator | None = None,
    h: float = 1e-3,
    move_rad: float = 0.3,
    move_s: float = 0.5,
    record_s: float = 3.0,
) -> list[TrackerTrace]:
    """Traces of one pose of the decoupled plant: joints 1-3, then 4-6 (and so on).

    Each measurement moves its three joints by +-``move_rad`` (random signs) with a quintic
    s(t) = 10u^3 - 15u^4 + 6u^5 over ``move_s`` and velocity feedforward, and records for
    ``record_s`` more; the plant runs as the exact-ZOH block at step ``h``.

    Parameters
    ----------
    plant : DecoupledPlant, default the Table I plant
    noise_m : float >= 0, tracker noise standard deviation per coordinate [m]
    rng : numpy Generator (seeded by the caller)
    """
    if not (np.isfinite(noise_m) and noise_m >= 0):
        raise ModelError(f"tracker noise must be finite and >= 0 m, got {noise_m!r}")
    plant = plant or table_one_plant()
    rng = rng or np.random.default_rng(0)
    block = LinearPlantBlock(plant, h)
    n_axes = block.n_axes
    n_steps = int(round((move_s + record_s) / h)) + 1
    t = np.arange(n_steps) * h
    u = np.clip(t / move_s, 0.0, 1.0)
    s = u**3 * (10 - 15 * u + 6 * u * u)
    sd = 30 * u**2 * (1 - u) ** 2 / move_s
    traces = []
    for first in range(0, n_axes, 3):
        group = list(range(first, min(first + 3, n_axes)))
        amp = move_rad * rng.choice([-1.0, 1.0], len(group))
        qref = np.zeros(n_axes)
        vff = np.zeros(n_axes)
        q = np.empty((n_steps, len(group)))
        block.reset()
        for k in range(n_steps):
            q[k] = block.outputs["q_link"][group]
            qref[group] = amp * s[k]
            vff[group] = amp * sd[k]
            block.set_input("q_ref", qref)
            block.set_input("v_ff", vff)
            block.step(k, h)
        lever = random_lever_map(rng)[:, : len(group)]
        p0 = np.array([1.8, 0.0, 0.8])
        p = p0 + q @ lever.T + rng.normal(0.0, noise_m, (n_steps, 3))
        jac = np.vstack([lever, np.zeros((3, len(group)))])
        traces.append(
            TrackerTrace(
                t=t,
                p=p,
                q=amp.copy(),
                jacobian=_constant_jacobian(jac),
                joints=tuple(j + 1 for j in group),
                t_move_end=move_s,
            )
        )
    return traces


def random_robot_move(
    rng: np.random.Generator, *, length_m: float = 0.4, tries: int = 50
) -> tuple[np.ndarray, np.ndarray]:
    """Start and end points of a random tool-down line inside the workspace [m]."""
    lo = np.array([w[0] for w in WORKSPACE])
    hi = np.array([w[1] for w in WORKSPACE])
    for _ in range(tries):
        end = rng.uniform(lo, hi)
        d = rng.normal(size=3)
        start = end - length_m * d / np.linalg.norm(d)
        if np.all(start >= lo) and np.all(start <= hi):
            return start, end
    raise ModelError(f"no {length_m} m line fits the workspace after {tries} draws")


def robot_trace(
    start: ArrayLike,
    end: ArrayLike,
    *,
    noise_m: float = 5e-5,
    rng: np.random.Generator | None = None,
    h: float = 1e-3,
    record_s: float = 2.5,
    robot: FlexibleJointRobot | None = None,
    kinematics: Kinematics | None = None,
) -> TrackerTrace:
    """A tracker trace of the flexible robot moving from ``start`` to ``end`` (tool down).

    The robot starts at rest at the line's start, follows the sampled reference with its
    servos (the block at step ``h``) and records ``record_s`` after the move.
    """
    from modelica_like_models.flexible_robot import FlexibleJointRobot, reference_move
    from modelica_like_models.robot import build_model
    from zts_fmu.motion.kinematics import Kinematics

    if not (np.isfinite(noise_m) and noise_m >= 0):
        raise ModelError(f"tracker noise must be finite and >= 0 m, got {noise_m!r}")
    rng = rng or np.random.default_rng(0)
    model = build_model()
    kin = kinematics or Kinematics(model, "tcp")
    move = reference_move(h, start=start, end=end, model=model)
    robot = robot or FlexibleJointRobot(h, model=model)
    robot.q_init = move.q[0].copy()
    robot.reset()
    n = move.t.size + int(round(record_s / h))
    last = move.t.size - 1
    p = np.empty((n, 3))
    for k in range(n):
        p[k] = robot.outputs["tcp_position"]
        i = min(k, last)
        robot.set_input("q_ref", move.q[i])
        robot.set_input("v_ff", move.qd[i] if k <= last else 0.0)
        robot.set_input("a_ff", move.qdd[i] if k <= last else 0.0)
        robot.step(k, h)
    p += rng.normal(0.0, noise_m, p.shape)
    return TrackerTrace(
        t=np.arange(n) * h,
        p=p,
        q=move.q[-1].copy(),
        jacobian=kin.jacobian,
        joints=(1, 2, 3, 4, 5, 6),
        t_move_end=move.duration,
    )
