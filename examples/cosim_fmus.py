"""Wire the shaper FMU to the plant FMU under the fixed-step master, record, compare.

Builds the zero-time-delay shaper FMU (the paper's SI shaper, t_acc = 0.2 s, a 1 s quintic
move) and the linear six-axis plant FMU from the project's C sources, connects the shaped
arc length to joint 1's setpoint, and runs 1.5 s at 1 ms in feedthrough order.

Run: python examples/cosim_fmus.py
"""

import tempfile
from pathlib import Path

from cosim.engine.fmu_block import FmuBlock
from cosim.engine.master import Master
from modelica_like_models.plant_fmu import build_plant_fmu
from zts_fmu.blocks.contract import Block, Port, StepStatus
from zts_fmu.fmu import build_shaper_fmu

with tempfile.TemporaryDirectory() as tmp:
    shaper_fmu = build_shaper_fmu(out_dir=Path(tmp), t_acc=0.2, move_duration=1.0).path
    plant_fmu, _, _ = build_plant_fmu(2, tmp, 1e-3)

    m = Master(1e-3)
    shaper = m.add(FmuBlock(shaper_fmu, "shaper"))
    # the plant names its variables j1_q_ref .. j6_q_ref: gather them into vector ports
    plant = m.add(FmuBlock(plant_fmu, "plant", pattern=r"^j(?P<i>\d+)_(?P<base>.+)$"))
    print("shaper ports:", sorted(shaper.input_ports), "->", sorted(shaper.output_ports))
    print("plant ports:", sorted(plant.input_ports), "->", sorted(plant.output_ports))

    # joint 1 follows s (0 -> 1 rad); the other five hold their start values
    class Spread(Block):
        """s (1) -> a 6-vector with s in the first entry: a Python block between FMUs."""

        def __init__(self):
            super().__init__(
                "spread",
                input_ports={"s": Port(1)},
                output_ports={"q_ref": Port(6, unit="rad")},
                feedthrough={"q_ref": ("s",)},
            )

        def compute_outputs(self, n):
            self.outputs["q_ref"][0] = self.inputs["s"][0]

        def reset(self):
            self.outputs["q_ref"][:] = 0.0

        def step(self, n, h):
            return StepStatus.OK

    m.add(Spread())
    m.connect("shaper.s", "spread.s")
    m.connect("spread.q_ref", "plant.q_ref")
    m.record("shaper.s", "plant.q_link")
    res = m.run(1500)
    if not res.ok:
        raise SystemExit(f"the run stopped: {res.error}")
    print("evaluation order:", res.order, f"({res.scheme})")
    q1 = res["plant.q_link"][:, 0]
    print(f"shaped move done: s = {res['shaper.s'][-1, 0]:.6f} at t = {res.t[-1]:.3f} s")
    print(f"joint 1 at the end: {q1[-1]:.6f} rad, peak {q1.max():.6f} rad")
    per_step_us = res.wall_s / 1500 * 1e6
    print(f"{res.t.size - 1} steps in {res.wall_s * 1e3:.1f} ms ({per_step_us:.1f} us a step)")
    for b in m.blocks.values():
        getattr(b, "close", lambda: None)()
