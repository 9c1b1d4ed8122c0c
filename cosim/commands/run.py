"""`zts run [SCENARIO.toml] [--out DIR [--force]] [--json] [--no-plots] [--robustness]`: the
paper's experiment, and with --robustness every shaped variant on the grid of plants."""

from __future__ import annotations

import argparse
import os

from cosim.output import strict_json
from cosim.output.report import JSON_METRICS  # the contract's keys, re-exported

__all__ = ["register", "run", "JSON_METRICS"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``run``."""
    p = subparsers.add_parser(
        "run",
        help="co-simulate the built-in (or a given) scenario, every variant side by side",
        description=(
            "Run a scenario: the seed paper's spot-weld experiment by default, with the "
            "unshaped, joint, Cartesian, delayed SI, zero-time-delay, zero-time-delay with "
            "an identified shaper, jerk-limited, mode-shaped and settle-designed variants "
            "(the run-time designs from measured trial moves, each with a tracker seed of "
            "its own). Writes a run folder with PNG figures, summary.json and an MCAP log."
        ),
    )
    p.add_argument(
        "scenario", nargs="?", metavar="SCENARIO.toml", help="scenario file (default: built in)"
    )
    p.add_argument("--out", metavar="DIR", help="run folder (default: runs/<date-time>)")
    p.add_argument(
        "--force",
        action="store_true",
        help="write into a non-empty --out folder, replacing the results zts wrote there",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument(
        "--robustness",
        action="store_true",
        help="then rerun every shaped variant, its design as made on the nominal run held "
        "fixed, on the scenario's [robustness] grid of plants (frequency x0.8/1.0/1.2, "
        "damping x0.5/1.0/1.5 by default): the table shows the nominal settle and the grid's "
        "p95 side by side, summary.json gets settle_grid_p95_s and settle_grid_max_s (10 runs "
        "of each shaped variant with the default grid)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the scenario; print the table (or JSON); exit 0."""
    from cosim.commands.common import check_run_dir, clear_run_dir
    from cosim.experiment.scenario import load_scenario
    from cosim.output.figures.run import ALL_FIGURES
    from cosim.runner import run_scenario

    if args.out is not None:
        check_run_dir("--out", args.out, force=args.force)  # before the co-simulation
    sc = load_scenario(args.scenario)
    if args.out is not None and args.force and os.path.isdir(args.out):
        clear_run_dir(
            args.out, ("summary.json", "run.mcap", *ALL_FIGURES)
        )  # no figure of an earlier run beside the new ones
    summary = run_scenario(
        sc, args.out, plots=not args.no_plots, quiet=False, robustness=args.robustness
    )
    if args.json:
        out = {
            # every metric of summary.json: JSON_METRICS and what the run adds (t_acc, ...)
            "variants": summary["variants"],
            "rigid_bound_s": summary["rigid_bound_s"],
            "rigid_band_s": summary["rigid_band_s"],
            "rigid_band_01mm_s": summary["rigid_band_01mm_s"],
            "fastest": summary["fastest"],
            "columns": summary["columns"],
            "run_dir": summary["run_dir"],
            "mcap": summary["mcap"],
        }
        if summary.get("robustness") is not None:
            grid = summary["robustness"]
            out["robustness"] = {k: grid[k] for k in ("grid", "points", "settle_s", "failed",
                                                      "wall_s", "workers")}  # fmt: skip
        print(strict_json.dumps(out))
        return 0
    from cosim.output.report import format_table

    for line in format_table(summary):
        print(line)
    return 0
