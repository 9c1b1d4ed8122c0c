"""A fixed-shaper sweep of 9 points x 7 variants: process pool and Dask, 1, 2 and 4 workers.

The default scenario (4.5 s at 1 ms, tracker noise as the default), frequency scale
0.8:1.2:3 x damping scale 0.5:1.5:3, the variants unshaped, ztd, ztd_identified,
zv_identified, jerk_tuned, settle_optimal and settle_optimal_fine, their run-time designs
made once on the nominal plant (``zts sweep --fixed-shaper``: runner.nominal_designs) and
held over the grid. For each worker count the pool and Dask in turns (``--repeats``): the
wall time of the sweep (the nominal designs apart, timed once), and the CPU time of a point
(the median over the points) in the thread that ran it, beside its process's (a Dask
worker's own threads, heartbeats and statistical profiler, count there), from which the
time on a cluster of W workers is estimated as ceil(points / W) x the point's cost plus
the designs. Goals: 2 workers at most 60 s, Dask
on a LocalCluster of 2 workers within 15 % of the process pool. The machine's load
average is printed beside (other jobs on a shared machine lengthen the wall times).

    python benchmarks/bench_sweep.py [--workers 1,2,4] [--repeats R] [--no-dask] [--tuned]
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
    """sweep_job with its CPU time as two more metrics: the thread's that ran it (the
    point's own cost) and the process's (with a Dask worker's own threads beside)."""
    c0, p0 = time.thread_time(), time.process_time()
    out = sweep_job(sc, variants, designs)
    out["cpu_s"] = time.thread_time() - c0
    out["process_cpu_s"] = time.process_time() - p0
    return out


def _sweep(sc, axes, job, **backend):
    t0 = time.perf_counter()
    res = run_sweep(sc, axes, job, **backend)
    wall = time.perf_counter() - t0
    assert not res.failed, res.failed
    cpu = statistics.median(r["metrics"]["cpu_s"] for r in res.rows)
    proc = statistics.median(r["metrics"]["process_cpu_s"] for r in res.rows)
    return wall, cpu, proc


TUNED = {
    # a batch sweep reads no worker profile: the statistical profiler's 10 ms stack walks
    # (and their GIL turns) go; and the workers allocate as the pool's processes do (the
    # nanny's MALLOC_TRIM_THRESHOLD_ of 64 KiB costs a point about 15 % more CPU, measured)
    "distributed.worker.profile.enabled": False,
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": str(32 * 2**20),
}


def _dask_sweep(sc, axes, job, w, tuned=False):
    import dask
    from distributed import Client, LocalCluster

    if tuned:
        with dask.config.set(TUNED):
            return _dask_sweep(sc, axes, job, w)
    cluster = LocalCluster(n_workers=w, threads_per_worker=1, processes=True,
                           dashboard_address=None)  # fmt: skip
    with cluster, Client(cluster) as client:
        client.wait_for_workers(w)
        client.run(lambda: None)  # the workers are up and have imported what a task needs
        return _sweep(sc, axes, job, dask_client=client)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", default="1,2,4")
    ap.add_argument("--repeats", type=int, default=1, help="pool and Dask in turns, R times")
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--tuned", action="store_true",
                    help="Dask workers without the profiler, malloc as the pool's (TUNED)")
    args = ap.parse_args()
    counts = [int(w) for w in args.workers.split(",")]
    sc = load_scenario()
    axes = [parse_vary("plant.frequency_scale=0.8:1.2:3"),
            parse_vary("plant.damping_scale=0.5:1.5:3")]  # fmt: skip
    t0, c0 = time.perf_counter(), time.process_time()
    designs = nominal_designs(sc, VARIANTS)
    d_wall, d_cpu = time.perf_counter() - t0, time.process_time() - c0
    job = functools.partial(_timed_job, variants=VARIANTS, designs=designs)
    print(f"fixed-shaper sweep: 9 points x {len(VARIANTS)} variants, 4.5 s each "
          f"(load {os.getloadavg()[0]:.1f} at the start, {os.cpu_count()} cores)")  # fmt: skip
    print(f"  nominal designs (once): wall {d_wall:6.2f} s, CPU {d_cpu:6.2f} s")
    cpu_point = []
    for w in counts:
        got: dict[str, list] = {"pool": [], "dask": []}
        for _ in range(args.repeats):  # in turns: a drifting load weighs on both alike
            got["pool"].append((*_sweep(sc, axes, job, workers=w), os.getloadavg()[0]))
            if not args.no_dask:
                got["dask"].append((*_dask_sweep(sc, axes, job, w, args.tuned),
                                    os.getloadavg()[0]))  # fmt: skip
        for kind, runs in got.items():
            if not runs:
                continue
            wall = statistics.median(r[0] for r in runs)
            cpu = statistics.median(r[1] for r in runs)
            proc = statistics.median(r[2] for r in runs)
            load = statistics.median(r[3] for r in runs)
            cpu_point.append(cpu)
            rel = ""
            if kind == "dask":
                pool = statistics.median(r[0] for r in got["pool"])
                rel = f" ({100 * (wall / pool - 1):+.0f} % of the pool)"
            name = "process pool" if kind == "pool" else "Dask LocalCluster" + (
                " (tuned)" if args.tuned else "")  # fmt: skip
            print(f"  {name}, {w} worker(s): wall {wall:6.2f} s{rel} (+ designs "
                  f"{d_wall:.1f} s), a point {cpu:5.2f} s CPU ({proc:5.2f} s its process), "
                  f"load {load:.1f}")  # fmt: skip
    per_point = statistics.median(cpu_point)
    print(f"  a point costs {per_point:.2f} s of CPU: on a cluster of W idle workers the sweep "
          f"takes about ceil(9 / W) x {per_point:.2f} s + {d_cpu:.1f} s of designs, e.g. "
          + ", ".join(f"W={w}: {math.ceil(9 / w) * per_point + d_cpu:.1f} s" for w in (2, 4, 9)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
