"""Six CiA 402 drives in CSP on a virtual CAN bus: a clean run, a faulted run, the bus load.

Run: python examples/can_demo.py
"""

from hil_mock.block import QUANTISATION_RAD, CanServoBlock
from hil_mock.busmodel import bus_load
from hil_mock.system import CanServoSystem
from hil_mock.timing import run_virtual
from hil_mock.trajectory import demo_trajectory

# 1. What a 1 kHz CSP cycle of 6 axes costs on a classic 1 Mbit/s bus
load = bus_load(6, 1000.0, 1_000_000)
print(f"bus load {100 * load.load:.0f} %, fits up to {load.max_rate_hz:.0f} Hz")

# 2. One second in virtual time with a drive fault on axis 2 at 0.4 s
with CanServoSystem(6, faults="drive_fault:node=2,t=0.4,dur=0.05", seed=1) as system:
    out = run_virtual(system, 1.0)
for e in out["events"]:
    if e["kind"] in ("emcy", "quick_stop", "fault_reset", "recovered"):
        print(f"t={e['t']:.3f} node {e['node']}: {e['kind']} {e['detail']}")
print("final states:", out["final_states"])

# 3. The co-simulation block: setpoints in, delivered setpoints out
traj = demo_trajectory(6, 1.0)
blk = CanServoBlock(axes=6, h=1e-3)
blk.reset()
worst = 0.0
for n in range(1000):
    q_d = traj(n * 1e-3)
    blk.set_input("q_ref", q_d)
    blk.set_input("q_actual", q_d)  # an ideal plant: actual = setpoint
    blk.compute_outputs(n)
    blk.step(n, 1e-3)
    worst = max(worst, max(abs(a - b) for a, b in zip(blk.outputs["q_ref"], q_d, strict=True)))
frames = blk.frame_log()
blk.close()
print(
    f"block: {len(frames)} frames, worst |q_cmd - q_d| = {worst:.2e} rad "
    f"(bound {QUANTISATION_RAD:.2e} rad)"
)
