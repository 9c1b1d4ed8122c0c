"""A robustness map like the paper's Fig. 9, measured on the closed loop instead of eq. 7.

Sweeps the robot's joint frequencies (x0.8 .. x1.2) and damping (x0.5 .. x1.5) around the
figures, runs the zero-time-delay variant with the paper's SI shaper at every point on a
local process pool, and writes the residual vibration as a heat map and a table.

Run: python examples/robustness_map.py [OUT_DIR [N_FREQ N_DAMP]]
(default: the current folder, 5 x 3 points; OUT_DIR is made first, so a typo fails at once)
"""

import functools
import os
import sys

from cosim.experiment.scenario import load_scenario
from cosim.runner import sweep_job
from cosim.sweep import parse_vary, print_progress, run_sweep

out = sys.argv[1] if len(sys.argv) > 1 else "."
n_freq, n_damp = (int(sys.argv[2]), int(sys.argv[3])) if len(sys.argv) > 3 else (5, 3)
os.makedirs(out, exist_ok=True)  # before the sweep: its results are written here at the end
sc = load_scenario().replace({"scenario.duration": 3.0, "program.run": False})
axes = [
    parse_vary(f"plant.frequency_scale=0.8:1.2:{n_freq}"),
    parse_vary(f"plant.damping_scale=0.5:1.5:{n_damp}"),
]
job = functools.partial(sweep_job, variants=("unshaped", "ztd"))
res = run_sweep(sc, axes, job, progress=print_progress)
res.to_csv(f"{out}/robustness.csv")
res.heatmap(f"{out}/robustness_ztd.png", "ztd.residual_mm", title="ztd: residual vibration [mm]")
res.heatmap(f"{out}/robustness_unshaped.png", "unshaped.residual_mm", title="unshaped [mm]")
ratio = res.column("ztd.residual_mm") / res.column("unshaped.residual_mm")
for r, q in zip(res.rows, ratio, strict=True):
    p = r["params"]
    print(f"f x{p['plant.frequency_scale']:.1f}  zeta x{p['plant.damping_scale']:.1f}: "
          f"ztd leaves {100 * q:5.1f} % of the unshaped residual vibration")  # fmt: skip
print(f"{len(res.rows)} runs in {res.wall_s:.1f} s on {res.workers} workers; map in {out}")
