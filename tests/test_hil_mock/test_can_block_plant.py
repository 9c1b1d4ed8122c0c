"""The CAN servo interface in front of the project's flexible-joint plant (Table I modes):
runs with and without CAN agree within the encoder quantisation times the plant's gain.

    q_ref --> CanServoBlock --q_ref--> LinearPlantBlock(table_one_plant) --q_link--> metrics
                 ^---- q_motor (drive encoder), qd_link ----+
"""

import numpy as np
import pytest

from hil_mock.block import QUANTISATION_RAD, CanServoBlock
from hil_mock.trajectory import demo_trajectory, demo_velocity
from modelica_like_models.axis import LinearPlantBlock, table_one_plant

H = 1e-3
STEPS = 1500
MOVE = 1.0  # demo move: 0.8 s of motion, then rest


def l1_gains(plant_block, port="q_ref", steps=6000):
    """Per axis sum_k |g_k| of the pulse response port -> q_link (u = 1 for one step)."""
    n = plant_block.n_axes
    plant_block.reset()
    total = np.zeros(n)
    for k in range(steps):
        plant_block.set_input("q_ref", np.zeros(n))
        plant_block.set_input("v_ff", np.zeros(n))
        plant_block.set_input(port, np.ones(n) if k == 0 else np.zeros(n))
        plant_block.step(k, H)
        total += np.abs(plant_block.outputs["q_link"])
    return total


def run(use_can, feedforward=False):
    traj, vel = demo_trajectory(6, MOVE), demo_velocity(6, MOVE)
    plant = LinearPlantBlock(table_one_plant(), H)
    plant.reset()
    blk = CanServoBlock(axes=6, h=H, velocity_feedforward=feedforward) if use_can else None
    if blk:
        blk.reset()
    q_link = np.empty((STEPS, 6))
    try:
        for n in range(STEPS):
            q_d, dq_d = np.array(traj(n * H)), np.array(vel(n * H))
            v_ff = dq_d
            if blk:
                blk.set_input("q_ref", q_d)
                blk.set_input("v_ff", dq_d)
                blk.set_input("q_actual", plant.outputs["q_motor"])
                blk.set_input("qd_actual", plant.outputs["qd_link"])
                blk.compute_outputs(n)
                assert blk.step(n, H) == 0
                q_ref = blk.outputs["q_ref"]
                v_ff = blk.outputs["v_ff"]
            else:
                q_ref = q_d
            plant.set_input("q_ref", q_ref)
            if feedforward:
                plant.set_input("v_ff", v_ff)
            plant.step(n, H)
            q_link[n] = plant.outputs["q_link"]
        states = [d.state for d in blk.system.drives] if blk else None
    finally:
        if blk:
            blk.close()
    return q_link, states, plant


@pytest.mark.slow
def test_with_and_without_can_agree_within_quantisation():
    q_can, states, plant = run(True)
    q_ref, _, _ = run(False)
    assert states == ["OPERATION ENABLED"] * 6  # no following-error fault on the way
    bound = QUANTISATION_RAD * l1_gains(plant)  # |dy| <= ||g||_1 max|du| per axis
    diff = np.max(np.abs(q_can - q_ref), axis=0)
    assert np.all(diff <= bound)
    # the run's metrics: residual vibration after the move, and the final error
    final = np.array(demo_trajectory(6, MOVE)(MOVE))
    after = slice(round(0.8 * MOVE / H), STEPS)
    resid_can = np.max(np.abs(q_can[after] - final), axis=0)
    resid_ref = np.max(np.abs(q_ref[after] - final), axis=0)
    assert np.all(np.abs(resid_can - resid_ref) <= bound)
    assert np.all(np.abs(q_can[-1] - q_ref[-1]) <= bound)


@pytest.mark.slow
def test_with_velocity_feedforward_over_the_bus_too():
    """v_ff crosses the bus as 0x60B1: both setpoints are rounded, position to 1 count,
    velocity to 1 count/s, and the bound adds the two paths' gains."""
    q_can, states, plant = run(True, feedforward=True)
    q_ref, _, _ = run(False, feedforward=True)
    assert states == ["OPERATION ENABLED"] * 6
    bound = QUANTISATION_RAD * (l1_gains(plant, "q_ref") + l1_gains(plant, "v_ff"))
    diff = np.max(np.abs(q_can - q_ref), axis=0)
    assert np.all(diff <= bound)
