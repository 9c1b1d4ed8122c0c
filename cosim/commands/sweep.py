"""`zts sweep SCENARIO.toml --vary KEY=LO:HI:N ... [--workers N] [--dask ADDRESS] [--out DIR]`."""

from __future__ import annotations

import json
import os
import sys
import time

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add ``sweep``."""
    p = subparsers.add_parser(
        "sweep",
        help="run a scenario over a grid of parameter values (process pool or Dask)",
        description=(
            "Vary scenario keys over a grid (the Cartesian product of every --vary), run the "
            "chosen variants at every point, and write sweep.csv, sweep.npz and a heat map. "
            "A failed point is reported with its parameters; the others are kept."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO.toml", help="the base scenario")
    p.add_argument(
        "--vary",
        action="append",
        required=True,
        metavar="KEY=LO:HI:N",
        help="a scenario key and N values from LO to HI, e.g. plant.frequency_scale=0.8:1.2:5",
    )
    p.add_argument("--variants", default="ztd", help="comma-separated variants (default ztd)")
    p.add_argument(
        "--metric", help="heat-map metric, 'variant.key' (default: first variant's residual_mm)"
    )
    p.add_argument("--workers", type=int, help="local processes (default: CPU count)")
    p.add_argument("--dask", metavar="ADDRESS", help="Dask scheduler address: run there")
    p.add_argument("--out", metavar="DIR", help="output folder (default sweeps/<date-time>)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run the sweep; exit 0 (also when some points failed: they are in the table)."""
    import functools

    from cosim.cli import CliError, check_out_dir
    from cosim.runner import sweep_job
    from cosim.scenario import VARIANTS, load_scenario
    from cosim.sweep import parse_vary, print_progress, run_sweep

    if args.out is not None:
        check_out_dir("--out", args.out)  # before the runs, not after
    sc = load_scenario(args.scenario)
    axes = [parse_vary(v) for v in args.vary]
    variants = tuple(v.strip() for v in args.variants.split(",") if v.strip())
    for v in variants:
        if v not in VARIANTS:
            raise CliError(f"--variants: {v!r} is not one of {', '.join(VARIANTS)}")
    if not variants:
        raise CliError("--variants: give at least one variant")
    metric = args.metric or f"{variants[0]}.residual_mm"
    if args.workers is not None and args.workers < 1:
        raise CliError(f"--workers {args.workers}: it must be >= 1")
    out = args.out or os.path.join("sweeps", time.strftime("%Y%m%d-%H%M%S"))
    os.makedirs(out, exist_ok=True)
    job = functools.partial(sweep_job, variants=variants)
    res = run_sweep(
        sc, axes, job, workers=args.workers, dask_address=args.dask, progress=print_progress
    )
    if metric not in res.metric_names and res.metric_names:
        raise CliError(f"--metric {metric!r}: the runs give {', '.join(res.metric_names)}")
    paths = {
        "csv": os.path.join(out, "sweep.csv"),
        "npz": os.path.join(out, "sweep.npz"),
        "heatmap": os.path.join(out, "heatmap.png"),
    }
    res.to_csv(paths["csv"])
    res.to_npz(paths["npz"])
    res.heatmap(paths["heatmap"], metric)
    for f in res.failed:
        print(f"sweep: point {f['params']} failed: {f['error']}", file=sys.stderr)
    summary = {
        "points": len(res.rows),
        "failed": res.failed,
        "metric": metric,
        "values": res.column(metric).tolist(),
        "params": [r["params"] for r in res.rows],
        "wall_s": res.wall_s,
        "workers": res.workers,
        "backend": res.backend,
        **{k: os.path.abspath(v) for k, v in paths.items()},
    }
    if args.json:
        print(json.dumps(summary))
        return 0
    keys = [a.key for a in axes]
    print(" ".join(f"{k:>24}" for k in keys) + f" {metric:>24}")
    for r, val in zip(res.rows, res.column(metric), strict=True):
        cells = " ".join(f"{r['params'][k]:>24.6g}" for k in keys)
        print(cells + (f" {val:>24.6g}" if r["ok"] else f" {'failed':>24}"))
    print(
        f"{len(res.rows)} runs ({len(res.failed)} failed) in {res.wall_s:.1f} s on "
        f"{res.workers} {res.backend} worker(s); tables and heat map in {out}"
    )
    return 0
