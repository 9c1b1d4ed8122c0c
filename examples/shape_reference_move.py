"""Shape the reference spot-welding move with zero time delay and drive the block by hand.

The 1 m TCP line of the reference robot (x = 1.8 m, z = 0.8 m, y from -0.5 to 0.5 m, tool
down), timed by a jerk-limited profile (1 m/s, 2 m/s^2, 10 m/s^3), shaped with the paper's
SI shaper. It runs the fixed-step block at 1 kHz in both forms, maps s to the pose and to
joint setpoints, and prints how early the move ends and how far it strays from the line.

    python examples/shape_reference_move.py
"""

import numpy as np

from modelica_like_models import JOINT_MAX_SPEED, Q0, R_TOOL_DOWN, build_model
from zts_fmu import (
    PAPER_SI_AMPLITUDES,
    PAPER_SI_TIMES,
    HardLimits,
    JerkLimitedProfile,
    Kinematics,
    LinePath,
    Shaper,
    ZeroDelayShaper,
    path_deviation,
)

H = 1e-3  # controller step [s]

kin = Kinematics(build_model(), "tcp")
line = LinePath([1.8, -0.5, 0.8], [1.8, 0.5, 0.8], R_TOOL_DOWN)
profile = JerkLimitedProfile(line.length, vmax=1.0, amax=2.0, jmax=10.0)
shaper = Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, name="si")
q_start = kin.ik(line.positions([0.0])[0], R_TOOL_DOWN, Q0)

# Segment form: the block gets the whole planned move and yields pose and joint setpoints.
block = ZeroDelayShaper(shaper, H, 0.2, path=line, kinematics=kin, q_warm=q_start)
block.load(profile)
tcp = []
done = False
while not done:
    done = block.advance()
    tcp.append(kin.fk(block.outputs["q_ref"])[0])
dev = path_deviation(line, np.array(tcp))
print(f"unshaped move ends at {profile.duration:.3f} s")
print(f"ZTD move ends at      {block.n_done * H:.3f} s (k = {block.k:.4f}, t_acc = 0.2 s)")
print(f"TCP distance from the line: at most {dev.position:.2e} m")

# Clock-driven form: the block tells the planner which time to evaluate (speed override 1/k).
clock = ZeroDelayShaper(shaper, H, 0.2, form="clock")
clock.begin(profile.duration)
s_clock = []
done = False
while not done:
    s, ds_dtau, _ = profile.eval(clock.tau_next())
    done = clock.push(s, ds_dtau)
    s_clock.append(clock.s)
print(f"clock-driven form ends at {(len(s_clock) - 1) * H:.3f} s, one step after the segment form")

# Automatic t_acc: the largest compression whose shaped command keeps the hard limits
# (zts_fmu.largest_t_acc, the search zts run uses). With no headroom (hard limits = the
# programmed 1 m/s and 2 m/s^2) it is 0: conventional shaping, late by the shaper's delay;
# with headroom (1.25 m/s, 3.1 m/s^2) the shaped move ends before the unshaped one.
for v_hard, a_hard in ((1.0, 2.0), (1.25, 3.1)):
    limits = HardLimits(path_speed=v_hard, path_acc=a_hard, joint_speed=JOINT_MAX_SPEED)
    auto = ZeroDelayShaper(
        shaper, H, "auto", limits=limits, path=line, kinematics=kin, q_warm=q_start
    )
    auto.load(profile)
    print(
        f"hard limits {v_hard} m/s, {a_hard} m/s^2: auto t_acc = {auto.t_acc:.3f} s, "
        f"the move ends at {auto.n_done * H:.3f} s (delay {auto.delay:.3f} s)"
    )
