"""Sweep throughput with 1 and 2 local workers (process pool), same grid, side by side.

A 2 x 3 grid over plant frequency scale and damping scale of a 2 s scenario, the ztd
variant per point. Prints the median over repeats of runs per second.

    python benchmarks/bench_sweep.py [--repeats R]
"""

from __future__ import annotations

import argparse
import functools
import statistics
import sys

from cosim.experiment.scenario import load_scenario
from cosim.runner import sweep_job
from cosim.sweep import parse_vary, run_sweep


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    sc = load_scenario().replace({"scenario.duration": 2.0, "tracker.noise_mm": 0.0})
    axes = [
        parse_vary("plant.frequency_scale=0.9:1.1:2"),
        parse_vary("plant.damping_scale=0.5:1.5:3"),
    ]
    job = functools.partial(sweep_job, variants=("ztd",))
    print("sweep of 6 runs (2 s simulated each, ztd variant), median of", args.repeats)
    for workers in (1, 2):
        rates = []
        for _ in range(args.repeats):
            res = run_sweep(sc, axes, job, workers=workers)
            assert not res.failed, res.failed
            rates.append(len(res.rows) / res.wall_s)
        print(f"  {workers} worker(s): {statistics.median(rates):5.2f} runs/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
