"""Your own plant FMU in a run: dotted variable names in degrees, mapped by [plant.ports].

Builds the linear Table I plant (exact zero-order hold at 1 ms) as an FMU the way another
tool would name it, ``axis1.phi_ref`` [deg] in, ``axis1.phi`` [deg] and ``axis1.w``
[deg/s] out, writes a scenario whose ``[plant.ports]`` maps the run's signals to those
variables, prints what ``zts fmu info`` sees, runs the unshaped and the zero-time-delay
variants, and runs the same scenario on the project's own radian FMU: both must settle at
the same times (the degree conversion is exact up to rounding). Then it lists the MCAP
log's topics, the file to open in Foxglove. Every file goes into OUT_DIR.

Run: python examples/own_plant_fmu.py [OUT_DIR]   (docs/tutorial.md walks through it)
"""

import math
import os
import sys

import control as ct

from cosim.commands.fmu_info import fmu_info
from cosim.experiment.scenario import load_scenario
from cosim.output.mcap_log import read_summary
from cosim.runner import run_scenario
from modelica_like_models.axis import table_one_plant
from modelica_like_models.plant_fmu import build_plant_fmu
from zts_fmu import build_lti_fmu

out = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else "own_plant_run")
os.makedirs(out, exist_ok=True)
h = 1e-3
DEG = math.pi / 180.0

# 1. The plant as another tool would export it: its own names, degrees
sys_d = ct.sample_system(table_one_plant().state_space(), h, method="zoh")
n = 6
# inputs j<i>_q_ref then j<i>_v_ff, outputs j<i>_q_link, j<i>_qd_link (and j<i>_q_motor,
# left out here) in rad, rad/s: in degrees the inputs are scaled by pi/180 on the way in,
# the outputs by 180/pi on the way out
B, C, D = sys_d.B * DEG, sys_d.C[: 2 * n] / DEG, sys_d.D[: 2 * n]
fmu = build_lti_fmu(
    sys_d.A, B, C, D, step=h,
    input_names=[f"axis{i}.phi_ref" for i in range(1, n + 1)]
    + [f"axis{i}.w_ff" for i in range(1, n + 1)],
    output_names=[f"axis{i}.phi" for i in range(1, n + 1)]
    + [f"axis{i}.w" for i in range(1, n + 1)],
    input_units=["deg"] * n + ["deg/s"] * n,
    output_units=["deg"] * n + ["deg/s"] * n,
    out_dir=out, model_identifier="my_plant",
    description="Table I axes in degrees, named like a Modelica export",
)  # fmt: skip

# 2. The scenario: the reference move, the FMU mapped by [plant.ports]
scenario = os.path.join(out, "my_plant.toml")
with open(scenario, "w", encoding="utf-8") as f:
    f.write(f"""[scenario]
name = "reference move on my plant FMU"
duration = 3.0
variants = ["unshaped", "ztd"]

[plant]
kind = "fmu"
fmu = "{os.path.basename(fmu)}"   # relative to this file
absolute = false                   # the axes move about the start pose

[plant.ports]
q_ref = {{ name = "axis{{i}}.phi_ref", unit = "deg" }}
v_ff = {{ name = "axis{{i}}.w_ff", unit = "deg/s" }}
a_ff = ""
q_link = {{ name = "axis{{i}}.phi", unit = "deg" }}
qd_link = {{ name = "axis{{i}}.w", unit = "deg/s" }}

[program]
run = false
""")

# 3. What zts sees in the FMU, and the binding it would make
info = fmu_info(str(fmu), scenario)
mapping = info["zts_plant_mapping"]
print(f"{fmu.name}: FMI {info['fmiVersion']}, {len(info['variables'])} variables, "
      f"units {[u['name'] for u in info['unitDefinitions']]}")  # fmt: skip
print("q_ref ->", ", ".join(mapping["ports"]["q_ref"]["variables"]), "| fits:", mapping["fits"])

# 4. The run on it, and the same run on the project's radian FMU
mine = run_scenario(load_scenario(scenario), os.path.join(out, "run_mine"), plots=False)
ref_fmu, _, _ = build_plant_fmu(2, out, h)
reference = load_scenario(scenario).replace({"plant.fmu": os.path.basename(ref_fmu),
                                             "plant.ports": {}})  # fmt: skip
ref = run_scenario(reference, os.path.join(out, "run_reference"), plots=False, mcap=False)
for name in ("unshaped", "ztd"):
    a, b = mine["variants"][name], ref["variants"][name]
    print(f"{name:<9} settled {a['settle_s']:.3f} s (radian FMU {b['settle_s']:.3f} s), "
          f"overshoot {a['overshoot_mm']:.3f} mm ({b['overshoot_mm']:.3f} mm)")  # fmt: skip
    assert a["settle_s"] == b["settle_s"], (a["settle_s"], b["settle_s"])
    assert abs(a["overshoot_mm"] - b["overshoot_mm"]) < 1e-6

# 5. The log to open in Foxglove (File > Open local file): one frame per variant
summary = read_summary(mine["mcap"])
topics = sorted({c["topic"] for c in summary["channels"]})
print(f"{mine['mcap']}: {summary['message_count']} messages on {len(topics)} topics:",
      ", ".join(topics[:8]), "...")  # fmt: skip
