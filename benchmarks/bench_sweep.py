"""A fixed-shaper sweep of 9 points x 7 variants: process pool and Dask, 1, 2 and 4 workers.

The default scenario (4.5 s at 1 ms, tracker noise as the default), frequency scale
0.8:1.2:3 x damping scale 0.5:1.5:3, the variants unshaped, ztd, ztd_identified,
zv_identified, jerk_tuned, settle_optimal and settle_optimal_fine, their run-time designs
made once on the nominal plant (``zts sweep --fixed-shaper``: runner.nominal_designs) and
held over the grid. For each backend and worker count: the wall time of the sweep (the
nominal designs apart, timed once), and the CPU time of a point in its worker (the median
over the points), from which the time on a cluster of W workers is estimated as
ceil(points / W) x the point's cost plus the designs. Goals: 2 workers at most 60 s, Dask
on a LocalCluster of 2 workers within 15 % of the process pool. The machine's load
average is printed beside (other jobs on a shared machine lengthen the wall times).

    python benchmarks/bench_sweep.py [--workers 1,2,4] [--no-dask]
"""

from __future__ import annotations

import argparse
import functools
import math
import os
import statistics
import sys
import time

from cosim.experiment.scenario import load_scenario
from cosim.runner import nominal_designs, sweep_job
from cosim.sweep import parse_vary, run_sweep

VARIANTS = ("unshaped", "ztd", "ztd_identified", "zv_identified", "jerk_tuned",
            "settle_optimal", "settle_optimal_fine")  # fmt: skip


def _timed_job(sc, variants, designs):
    """sweep_job with its CPU time in the worker as one more metric."""
    c0 = time.process_time()
    out = sweep_job(sc, variants, designs)
    out["cpu_s"] = time.process_time() - c0
    return out


def _sweep(sc, axes, job, **backend):
    t0 = time.perf_counter()
    res = run_sweep(sc, axes, job, **backend)
    wall = time.perf_counter() - t0
    assert not res.failed, res.failed
    cpu = statistics.median(r["metrics"]["cpu_s"] for r in res.rows)
    return wall, cpu, len(res.rows)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", default="1,2,4")
    ap.add_argument("--no-dask", action="store_true")
    args = ap.parse_args()
    counts = [int(w) for w in args.workers.split(",")]
    sc = load_scenario()
    axes = [parse_vary("plant.frequency_scale=0.8:1.2:3"),
            parse_vary("plant.damping_scale=0.5:1.5:3")]  # fmt: skip
    t0, c0 = time.perf_counter(), time.process_time()
    designs = nominal_designs(sc, VARIANTS)
    d_wall, d_cpu = time.perf_counter() - t0, time.process_time() - c0
    job = functools.partial(_timed_job, variants=VARIANTS, designs=designs)
    load = os.getloadavg()[0]
    print(f"fixed-shaper sweep: 9 points x {len(VARIANTS)} variants, 4.5 s each "
          f"(load average {load:.1f} at the start)")  # fmt: skip
    print(f"  nominal designs (once): wall {d_wall:6.2f} s, CPU {d_cpu:6.2f} s")
    cpu_point = []
    rows = []
    for w in counts:
        wall, cpu, n = _sweep(sc, axes, job, workers=w)
        cpu_point.append(cpu)
        rows.append(("process pool", w, wall, cpu, n))
        print(f"  process pool, {w} worker(s): wall {wall:6.2f} s (+ designs {d_wall:.1f} s), "
              f"a point {cpu:5.2f} s CPU, load {os.getloadavg()[0]:.1f}")  # fmt: skip
    if not args.no_dask:
        from distributed import Client, LocalCluster

        for w in counts:
            cluster = LocalCluster(n_workers=w, threads_per_worker=1, processes=True,
                                   dashboard_address=None)  # fmt: skip
            with cluster, Client(cluster) as client:
                client.wait_for_workers(w)
                wall, cpu, n = _sweep(sc, axes, job, dask_client=client)
            rows.append(("dask LocalCluster", w, wall, cpu, n))
            pool = next(r[2] for r in rows if r[0] == "process pool" and r[1] == w)
            print(f"  Dask LocalCluster, {w} worker(s): wall {wall:6.2f} s "
                  f"({100 * (wall / pool - 1):+.0f} % of the pool), a point {cpu:5.2f} s CPU, "
                  f"load {os.getloadavg()[0]:.1f}")  # fmt: skip
    per_point = statistics.median(cpu_point)
    print(f"  a point costs {per_point:.2f} s of CPU: on a cluster of W idle workers the sweep "
          f"takes about ceil(9 / W) x {per_point:.2f} s + {d_cpu:.1f} s of designs, e.g. "
          + ", ".join(f"W={w}: {math.ceil(9 / w) * per_point + d_cpu:.1f} s" for w in (2, 4, 9)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
