"""`zts sweep SCENARIO.toml --vary KEY=LO:HI:N ... [--out DIR [--force]]`: runs over a grid.

``--workers N`` (local processes) or ``--dask ADDRESS`` choose where the points run. The
``--out`` folder must be new or empty, as for ``zts run``: with ``--force`` the files an
earlier sweep wrote there are replaced and every other file is left alone.

Every check (options, scenario, grid, metric) is made before the output folder is created
or anything runs. Each finished point is recorded in the folder as it finishes; after an
interrupt, ``zts sweep --resume DIR`` runs only the missing points.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from cosim.output import strict_json

__all__ = ["register", "run"]


_TABLES = {"csv": "sweep.csv", "npz": "sweep.npz", "heatmap": "heatmap.png"}  # beside the store


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``sweep``."""
    p = subparsers.add_parser(
        "sweep",
        help="run a scenario over a grid of parameter values (process pool or Dask)",
        description=(
            "Vary scenario keys over a grid (the Cartesian product of every --vary), run the "
            "chosen variants at every point, and write sweep.csv, sweep.npz and a heat map. "
            "A failed point is reported with its parameters; the others are kept. Finished "
            "points are kept on an interrupt: --resume DIR runs the rest."
        ),
    )
    p.add_argument("scenario", nargs="?", metavar="SCENARIO.toml", help="the base scenario")
    p.add_argument(
        "--vary",
        action="append",
        metavar="KEY=LO:HI:N",
        help="a scenario key and N values from LO to HI, e.g. plant.frequency_scale=0.8:1.2:5",
    )
    p.add_argument("--variants", help="comma-separated variants (default ztd)")
    p.add_argument(
        "--metric", help="heat-map metric, 'variant.key' (default: first variant's residual_mm)"
    )
    p.add_argument("--workers", type=int, help="local processes (default: CPU count)")
    p.add_argument("--dask", metavar="ADDRESS", help="Dask scheduler address: run there")
    p.add_argument("--dask-tls-ca", metavar="PEM", help="CA certificate for a tls:// scheduler")
    p.add_argument("--dask-tls-cert", metavar="PEM", help="client certificate (tls://)")
    p.add_argument("--dask-tls-key", metavar="PEM", help="client private key (tls://)")
    p.add_argument("--out", metavar="DIR", help="output folder (default sweeps/<date-time>)")
    p.add_argument(
        "--force",
        action="store_true",
        help="write into a non-empty --out folder, replacing the results zts wrote there",
    )
    p.add_argument(
        "--resume", metavar="DIR", help="finish an interrupted sweep in DIR (its own options)"
    )
    p.add_argument(
        "--fixed-shaper",
        action="store_true",
        help="design the run-time shapers (identified, mode, settle, settle_robust) once on "
        "the nominal scenario, from its trial moves, and hold them over the grid "
        "(robustness, as zts run --robustness does), instead of re-identifying and "
        "re-designing at every point from that point's trial moves (re-tuning)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def _dask_security(args):
    """distributed.Security from the --dask-tls-* options (None: dask's own configuration)."""
    from cosim.commands.common import CliError

    tls = {"ca": args.dask_tls_ca, "cert": args.dask_tls_cert, "key": args.dask_tls_key}
    given = {k: v for k, v in tls.items() if v}
    if not given:
        return None
    if args.dask is None:
        raise CliError("--dask-tls-* need --dask tls://HOST:PORT")
    if not args.dask.startswith("tls://"):
        raise CliError(f"--dask {args.dask!r}: the TLS options need a tls:// address")
    missing = [f"--dask-tls-{k}" for k in tls if k not in given]
    if missing:
        raise CliError(f"TLS to the Dask scheduler needs {', '.join(missing)} as well")
    for k, v in given.items():
        if not os.path.isfile(v):
            raise CliError(f"--dask-tls-{k} {v!r}: no such file")
    from distributed import Security

    return Security(
        tls_ca_file=tls["ca"],
        tls_client_cert=tls["cert"],
        tls_client_key=tls["key"],
        require_encryption=True,
    )


def _plan(args):
    """Everything the sweep needs, checked; nothing written yet."""
    import dataclasses

    from cosim.commands.common import CliError, check_run_dir
    from cosim.experiment.scenario import VARIANTS, load_scenario, parse_scenario
    from cosim.sweep import SweepStore, check_sweep, parse_vary, probe_dask_scheduler

    if args.workers is not None and args.dask is not None:
        raise CliError("--workers and --dask exclude each other: the cluster has its own workers")
    spec = None
    if args.resume is not None:
        clash = [
            flag
            for flag, value in (
                ("SCENARIO.toml", args.scenario),
                ("--vary", args.vary),
                ("--variants", args.variants),
                ("--out", args.out),
                ("--force", args.force or None),
            )
            if value is not None
        ]
        if clash:
            raise CliError(
                f"--resume takes the sweep from {args.resume!r}: do not give {', '.join(clash)}"
            )
        _store, spec = SweepStore.open(args.resume)
        try:
            text, source = spec["scenario_text"], spec["scenario_source"]
            vary, variant_text = spec["vary"], spec["variants"]
        except KeyError as exc:
            raise CliError(f"--resume {args.resume!r}: spec.json lacks {exc}") from None
        sc = parse_scenario(text, source)
        if spec.get("scenario_dir"):  # a relative plant.fmu is the scenario file's
            sc = dataclasses.replace(sc, base_dir=spec["scenario_dir"])
        out = args.resume
    else:
        if args.scenario is None or not args.vary:
            raise CliError("give SCENARIO.toml and at least one --vary KEY=LO:HI:N (or --resume)")
        if args.out is not None:  # before the runs, not after; --resume needs its folder full
            check_run_dir("--out", args.out, force=args.force)
        sc = load_scenario(args.scenario)
        vary, variant_text = list(args.vary), args.variants or "ztd"
        out = args.out or os.path.join("sweeps", time.strftime("%Y%m%d-%H%M%S"))
    axes = [parse_vary(v) for v in vary]
    variants = tuple(v.strip() for v in variant_text.split(",") if v.strip())
    for v in variants:
        if v not in VARIANTS:
            raise CliError(f"--variants: {v!r} is not one of {', '.join(VARIANTS)}")
    if not variants:
        raise CliError("--variants: give at least one variant")
    metric = args.metric or (spec or {}).get("metric") or f"{variants[0]}.residual_mm"
    _check_metric(metric, variants)
    security = _dask_security(args)
    points = check_sweep(sc, axes, workers=args.workers, dask_address=args.dask)
    if args.dask is not None and security is None:
        probe_dask_scheduler(args.dask)  # a wrong address fails before the folder is made
    new_spec = {
        "scenario_text": sc.text,
        "scenario_source": sc.source,
        "scenario_dir": sc.base_dir,
        "vary": vary,
        "variants": ",".join(variants),
        "metric": metric,
        "points": len(points),
        "fixed_shaper": bool(getattr(args, "fixed_shaper", False)),
    }
    if spec is not None:
        new_spec["fixed_shaper"] = bool(spec.get("fixed_shaper", False))
    return sc, axes, variants, metric, out, security, new_spec


def _check_metric(metric: str, variants) -> None:
    from cosim.commands.common import CliError

    if metric == "rigid_bound_s":
        return
    variant, _, key = metric.partition(".")
    if not key or variant not in variants:
        raise CliError(
            f"--metric {metric!r}: expected 'variant.key' with a variant of --variants "
            f"({', '.join(variants)}), e.g. {variants[0]}.residual_mm"
        )
    names = _metric_keys()
    if names and key not in names:
        raise CliError(f"--metric {metric!r}: {key!r} is not one of {', '.join(names)}")


def _metric_keys() -> tuple[str, ...]:
    """The per-variant metric names a sweep point gives: every variant is measured by
    cosim.experiment.metrics.move_metrics, so its keys on a three-sample trace are the names."""
    import numpy as np

    from cosim.experiment.metrics import move_metrics
    from cosim.runner import SWEEP_METRIC_KEYS

    t = np.array([0.0, 0.001, 0.002])
    p = np.zeros((3, 3))
    # and what the runner adds to them (limits, true-TCP settles, t_acc and delay)
    return tuple(dict.fromkeys((*move_metrics(t, p, p, 0.0), *SWEEP_METRIC_KEYS)))


def _p95(values):
    """95th percentile of settle times [s]; a point that never settled counts as infinite
    (None when more than 5 % never did): cosim.output.report.settle_p95, the same figure
    ``zts run --robustness`` reports."""
    from cosim.output.report import settle_p95

    return settle_p95(values)


def run(args: argparse.Namespace) -> int:
    """Run the sweep; exit 0 (also when some points failed: they are in the table)."""
    from cosim.output.run_folder import locked_folder

    plan = _plan(args)
    out = plan[4]
    # one sweep at a time in a folder: a second one (or a --resume beside it) exits 2
    with locked_folder(out, "--resume" if args.resume is not None else "--out"):
        return _sweep(args, *plan)


def _sweep(args, sc, axes, variants, metric, out, security, spec) -> int:
    """The sweep of ``_plan``'s checked plan, in its locked folder."""
    import functools

    from cosim.commands.common import clear_run_dir, replace_atomically
    from cosim.engine.interrupts import Terminated
    from cosim.runner import sweep_job
    from cosim.sweep import SweepStore, print_progress, run_sweep

    if args.resume is not None:
        store, _ = SweepStore.open(out)
    else:
        if args.force and os.path.isdir(out):
            # no table of an earlier sweep beside the new one; every other file stays
            clear_run_dir(out, (SweepStore.SPEC, SweepStore.POINTS, *_TABLES.values()))
        store = SweepStore.create(out, spec)
    designs = None
    if spec.get("fixed_shaper"):
        from cosim.runner import nominal_designs

        designs = nominal_designs(sc, variants)  # once, on the nominal plant
    job = functools.partial(sweep_job, variants=variants, designs=designs)
    from cosim.engine.progress import bar, counting

    try:
        # on a terminal one bar: the steps of the points in flight, the points done
        with counting(), bar(f"zts sweep: 0/{spec['points']} runs"):
            res = run_sweep(
                sc,
                axes,
                job,
                workers=args.workers,
                dask_address=args.dask,
                dask_security=security,
                progress=print_progress,
                store=store,
            )
    except KeyboardInterrupt as exc:
        kept = len(store.finished(_grid(axes)))
        print(
            f"zts sweep: interrupted; {kept} of {spec['points']} points kept in {out}: "
            f"'zts sweep --resume {out}' runs the rest",
            file=sys.stderr,
        )
        return 128 + (exc.signum if isinstance(exc, Terminated) else 2)
    paths = {key: os.path.join(out, name) for key, name in _TABLES.items()}
    with replace_atomically(paths["csv"]) as tmp:
        res.to_csv(tmp)
    with replace_atomically(paths["npz"]) as tmp:
        res.to_npz(tmp)
    with replace_atomically(paths["heatmap"]) as tmp:
        res.heatmap(tmp, metric)
    for f in res.failed:
        print(f"sweep: point {f['params']} failed: {f['error']}", file=sys.stderr)
    values = res.column(metric)
    reasons = {}
    for i, r in enumerate(res.rows):
        if values[i] != values[i]:  # NaN: no number for this point
            reasons[f"values[{i}]"] = (
                f"point failed: {r['error']}" if not r["ok"] else f"the run gives no {metric}"
            )
    summary = {
        "points": len(res.rows),
        "failed": res.failed,
        "metric": metric,
        "values": values.tolist(),
        "params": [r["params"] for r in res.rows],
        "fixed_shaper": bool(spec.get("fixed_shaper")),
        "p95_settle_s": {v: _p95(res.column(f"{v}.settle_s")) for v in variants},
        "p95_settle_true_s": {v: _p95(res.column(f"{v}.settle_true_s")) for v in variants},
        "wall_s": res.wall_s,
        "workers": res.workers,
        "backend": res.backend,
        **{k: os.path.abspath(v) for k, v in paths.items()},
    }
    if args.json:
        print(strict_json.dumps(summary, reasons=reasons))
        return 0
    keys = [a.key for a in axes]
    print(" ".join(f"{k:>24}" for k in keys) + f" {metric:>24}")
    for r, val in zip(res.rows, values, strict=True):
        cells = " ".join(f"{r['params'][k]:>24.6g}" for k in keys)
        print(cells + (f" {val:>24.6g}" if r["ok"] else f" {'failed':>24}"))
    print(
        f"{len(res.rows)} runs ({len(res.failed)} failed) in {res.wall_s:.1f} s on "
        f"{res.workers} {res.backend} worker(s); tables and heat map in {out}"
    )
    return 0


def _grid(axes):
    from cosim.sweep import grid_points

    return grid_points(axes)
