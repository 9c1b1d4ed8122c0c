"""Run the main job from a script: the built-in scenario with overrides, then read the log.

Runs the zero-time-delay variants on a plant whose modes are 10 % lower than the figures
(`plant.frequency_scale = 0.9`), prints the table entries, and lists the MCAP channels.

Run: python examples/run_scenario.py
"""

import tempfile

from cosim.experiment.scenario import load_scenario
from cosim.output.mcap_log import read_summary
from cosim.runner import run_scenario

sc = load_scenario().replace(
    {"plant.frequency_scale": 0.9, "scenario.variants": ["unshaped", "ztd", "ztd_identified"]}
)
with tempfile.TemporaryDirectory() as out:
    summary = run_scenario(sc, out, plots=False)
    for name, m in summary["variants"].items():
        settle = "never" if m["settle_s"] is None else f"{m['settle_s']:.3f} s"
        print(f"{name:<15} move end {m['move_end_s']:.3f} s, settled {settle}, "
              f"overshoot {m['overshoot_mm']:.2f} mm")  # fmt: skip
    log = read_summary(summary["mcap"])
    print(f"MCAP: {log['message_count']} messages on {len(log['channels'])} channels, "
          f"{log['start_s']:.1f} .. {log['end_s']:.1f} s")  # fmt: skip
