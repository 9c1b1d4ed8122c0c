"""Identify each joint's vibration mode from simulated laser-tracker traces (paper IV-A).

Measures rest-to-rest moves of the decoupled plant whose joints ring at the paper's Table I
modes (tracker noise 0.05 mm), fits eq. 16 per joint and compares with the design values;
then does the same for one move of the 6-axis flexible robot, whose coupled modes the
linearised model gives.
"""

import numpy as np

from modelica_like_models.axis import TABLE_I_FREQ_HZ, TABLE_I_ZETA, table_one_plant
from modelica_like_models.flexible_robot import FlexibleJointRobot, linearized_modes
from modelica_like_models.tracker import linear_plant_traces, random_robot_move, robot_trace
from zts_fmu.modes.identification import identify_modes

rng = np.random.default_rng(0)
print("decoupled plant: joint, identified (Hz, zeta), Table I (Hz, zeta)")
for tr in linear_plant_traces(table_one_plant(), noise_m=5e-5, rng=rng):
    res = identify_modes(tr.t, tr.p, tr.q, tr.jacobian, t_start=tr.t_move_end)
    for j, m in zip(tr.joints, res.modes, strict=True):
        print(
            f"  J{j}: {m.freq_hz:.3f} +- {m.freq_std_hz:.3f} Hz, zeta {m.zeta:.3f}   "
            f"({TABLE_I_FREQ_HZ[j - 1]} Hz, {TABLE_I_ZETA[j - 1]})"
        )

start, end = random_robot_move(rng)
tr = robot_trace(start, end, noise_m=5e-5, rng=rng)
res = identify_modes(tr.t, tr.p, tr.q, tr.jacobian, t_start=tr.t_move_end)
lin = linearized_modes(FlexibleJointRobot(1e-3), tr.q)
print(f"robot, move ending at {np.round(end, 3)} m:")
for m in res.modes:
    text = f"{m.freq_hz:.3f} Hz, zeta {m.zeta:.3f}" if m.found else f"no mode ({m.reason})"
    print(f"  J{m.joint}: {text}")
print("  linearised coupled modes there [Hz]:", np.round(lin["freq_hz"][:6], 3))
