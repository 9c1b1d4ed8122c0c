"""Real-time factor of the default scenario (`zts run`): simulated time over wall time.

Runs the built-in scenario (every variant, 4.5 s at 1 ms, and the spot-weld program)
without figures and MCAP, and once with both; prints the median over repeats of the whole
run (set-up, identification and design included) and of each variant's co-simulation
loop, as real-time factors (target: 10x real time or faster), each variant's CPU time and
real-time factor on CPU time (summary.json cost; goal: one at least 30x), and the CPU time of the
one-process run beside its wall time (other jobs on a shared machine inflate the latter).

    python benchmarks/bench_run.py [--repeats R]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

from cosim.experiment.scenario import load_scenario
from cosim.runner import run_scenario


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    sc = load_scenario()
    sim_s = sc["scenario.duration"]
    n_var = len(sc["scenario.variants"])
    walls, serial, serial_cpu, per_variant = [], [], [], {}
    per_cpu: dict[str, list] = {}
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        s = run_scenario(sc, None, plots=False, mcap=False, quiet=True)
        walls.append(time.perf_counter() - t0)
        t0, c0 = time.perf_counter(), time.process_time()
        run_scenario(sc, None, plots=False, mcap=False, quiet=True, workers=1)
        serial.append(time.perf_counter() - t0)
        serial_cpu.append(time.process_time() - c0)
        for k, v in s["timing"].items():
            per_variant.setdefault(k, []).append(v)
        for k, v in s["cost"]["cpu_s"].items():
            per_cpu.setdefault(k, []).append(v)
    # the program's moves, dwells and tail are simulated too
    prog_s = sum(
        pr["moves"][-1]["move_start_s"] + pr["moves"][-1]["move_time_s"] + 1.0
        for pr in s["program"].values()
    )
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_scenario(sc, tmp, plots=True, mcap=True, quiet=True)
        full = time.perf_counter() - t0
    med = statistics.median(walls)
    print(f"default scenario: {n_var} variants x {sim_s:g} s simulated at "
          f"{sc['scenario.step'] * 1e3:g} ms, median of {args.repeats}")  # fmt: skip
    total = n_var * sim_s + prog_s
    ser = statistics.median(serial)
    print(f"  whole run (no figures, no MCAP)  {med:6.2f} s   real-time factor "
          f"{total / med:5.1f}x ({total:.1f} s simulated with the program; 2 workers)")  # fmt: skip
    cpu = statistics.median(serial_cpu)
    print(f"  the same on one process          {ser:6.2f} s   real-time factor "
          f"{total / ser:5.1f}x")  # fmt: skip
    # on a shared machine the wall time counts other jobs' turns too; the CPU time of the
    # one-process run is what that run itself costs
    print(f"    its CPU time                   {cpu:6.2f} s   ({total / cpu:5.1f}x; "
          f"wall/CPU {ser / cpu:4.2f})")  # fmt: skip
    print(f"  whole run with figures and MCAP  {full:6.2f} s   (goal 8 s on 2 idle cores)")
    steps = sim_s / sc["scenario.step"]
    print(f"  per variant: the loop's wall time, and the CPU time of the whole variant (wiring, "
          f"loop, metrics; summary.json cost.cpu_s, plant step in {s['cost']['plant_step']}); "
          f"load {os.getloadavg()[0]:.1f}")  # fmt: skip
    for k, v in per_variant.items():
        m = statistics.median(v)
        c = statistics.median(per_cpu[k]) if k in per_cpu else float("nan")
        print(f"  {k:<20} loop {m:5.2f} s  {sim_s / m:5.1f}x   CPU {c:5.2f} s  "
              f"{sim_s / c:5.1f}x real time  {c / steps * 1e6:6.1f} us CPU/step")  # fmt: skip
    best = max(per_cpu, key=lambda k: sim_s / statistics.median(per_cpu[k]))
    print(f"  fastest variant on CPU time: {best}, "
          f"{sim_s / statistics.median(per_cpu[best]):.1f}x real time (goal 30x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
