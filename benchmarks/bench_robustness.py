"""What `zts run --robustness` costs and shows: its wall time beside the plain run's.

Runs the built-in scenario (no program, no figures, no log) once plainly and once with
``robustness=True`` (every shaped variant, its design as made on the nominal run, held
fixed on the [robustness] grid: 9 plants by default, so 10 runs of each shaped variant),
each ``--repeats`` times, and prints the median wall time of both, their ratio, the grid's
own share, the machine's load, and per shaped variant the nominal settle and the grid's
p95 and largest settle (1 mm, measured TCP), sorted by grid p95.

    python benchmarks/bench_robustness.py [--repeats R] [--workers W] [--scenario FILE]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from cosim.experiment.scenario import load_scenario
from cosim.runner import run_scenario


def _f(x):
    return f"{'-':>7}" if x is None else f"{x:7.3f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--scenario", default=None)
    args = ap.parse_args()
    sc = load_scenario(args.scenario).replace({"program.run": False})
    plain, robust, grid_walls, s = [], [], [], None
    load = os.getloadavg()[0]
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        run_scenario(sc, None, plots=False, mcap=False, quiet=True, workers=args.workers)
        plain.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        s = run_scenario(sc, None, plots=False, mcap=False, quiet=True, workers=args.workers,
                         robustness=True)  # fmt: skip
        robust.append(time.perf_counter() - t0)
        grid_walls.append(s["robustness"]["wall_s"])
    assert s is not None
    n_shaped = len(s["robustness"]["settle_s"])
    points = len(s["robustness"]["points"])
    print(f"{sc['scenario.name']}: {len(s['variants'])} variants, {n_shaped} shaped, grid "
          f"of {points} plants; load average {load:.1f} at the start, {os.cpu_count()} CPUs")
    mp, mr, mg = (statistics.median(x) for x in (plain, robust, grid_walls))
    print(f"plain run: median {mp:.1f} s; --robustness: median {mr:.1f} s ({mr / mp:.1f}x), "
          f"of which the grid {mg:.1f} s; {len(plain)} repeat(s)")  # fmt: skip
    v = s["variants"]
    rows = sorted(s["robustness"]["variants"], key=lambda n: (v[n]["settle_grid_p95_s"] or 1e9))
    print(f"{'variant':<20}{'nominal':>8}{'grid p95':>9}{'grid max':>9}  limits")
    for n in rows:
        m = v[n]
        print(f"{n:<20} {_f(m['settle_s'])}  {_f(m['settle_grid_p95_s'])}  "
              f"{_f(m['settle_grid_max_s'])}  {m['limits']}")  # fmt: skip
    print(f"fastest nominally: {s['fastest']['settle_s']}; by grid p95: "
          f"{s['fastest']['settle_grid_p95_s']}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
