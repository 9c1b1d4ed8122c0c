"""`zts run [SCENARIO.toml] [--variants A,B] [--out DIR [--force]] [--json] [--no-plots]
[--robustness]`: the paper's experiment, every variant side by side, and with --robustness
every shaped variant on the grid of plants."""

from __future__ import annotations

import argparse
import os
import time
from typing import TYPE_CHECKING

from cosim.output import strict_json
from cosim.output.report import JSON_METRICS  # the contract's keys, re-exported

if TYPE_CHECKING:
    from cosim.experiment.scenario import Scenario

__all__ = ["register", "run", "JSON_METRICS", "default_variant_names"]


def default_variant_names() -> list[str]:
    """The variants the built-in scenario runs, in its order (the help lists them)."""
    import tomllib

    from cosim.experiment.scenario import default_scenario_text

    return list(tomllib.loads(default_scenario_text())["scenario"]["variants"])


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``run``."""
    names = default_variant_names()
    p = subparsers.add_parser(
        "run",
        help="co-simulate the built-in (or a given) scenario, every variant side by side",
        description=(
            f"Run a scenario: the seed paper's spot-weld experiment by default, with its "
            f"{len(names)} variants ({', '.join(names)}: the run-time designs from measured "
            "trial moves, each with a tracker seed of its own), then a short spot-weld "
            "program. Every value of the scenario is checked before the first variant runs. "
            "Writes a run folder with PNG figures (summary.png answers: which variant, how "
            "fast, within the limits), summary.json and an MCAP log. On a terminal each "
            "variant shows its progress."
        ),
    )
    p.add_argument(
        "scenario", nargs="?", metavar="SCENARIO.toml", help="scenario file (default: built in)"
    )
    p.add_argument(
        "--variants",
        metavar="A,B",
        help="run only these variants (comma-separated, e.g. unshaped,ztd: a quick first run); "
        "the program runs those of them it lists",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        help="run folder, new or empty (default: runs/<date-time>); locked while the run "
        "writes it (.zts-lock): a second run into it exits 2",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="write into a non-empty --out folder: the results zts wrote there are replaced "
        "once the new run is complete (a failed run leaves them); other files stay",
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


def _variants(sc: Scenario, text: str | None) -> Scenario:
    """The scenario restricted to ``--variants`` (each name checked), else as it is."""
    from cosim.commands.common import CliError
    from cosim.experiment.scenario import VARIANTS

    if text is None:
        return sc
    names = [v.strip() for v in text.split(",") if v.strip()]
    if not names:
        raise CliError("--variants: give at least one variant name, e.g. unshaped,ztd")
    for v in names:
        if v not in VARIANTS:
            raise CliError(f"--variants: {v!r} is not one of {', '.join(VARIANTS)}")
    if len(set(names)) != len(names):
        raise CliError(f"--variants {text!r}: a variant is listed twice")
    from cosim.experiment.setup import settings_of

    prog = [v for v in settings_of(sc).program.variants if v in names]
    over: dict[str, object] = {"scenario.variants": names}
    over.update({"program.variants": prog} if prog else {"program.run": False})
    return sc.replace(over)


def _default_out() -> str:
    stem = os.path.join("runs", time.strftime("%Y%m%d-%H%M%S"))
    out, k = stem, 1
    while os.path.exists(out):
        k += 1
        out = f"{stem}-{k}"
    return out


def run(args: argparse.Namespace) -> int:
    """Run the scenario; print the table (or JSON); exit 0."""
    from cosim.commands.common import check_run_dir
    from cosim.experiment.scenario import load_scenario
    from cosim.output.figures.run import ALL_FIGURES
    from cosim.output.run_folder import locked_folder, moved_paths, staged_run
    from cosim.runner import run_scenario

    if args.out is not None:
        check_run_dir("--out", args.out, force=args.force)  # before the co-simulation
    sc = _variants(load_scenario(args.scenario), args.variants)  # every value checked here
    out = args.out if args.out is not None else _default_out()
    if args.out is None:
        os.makedirs("runs", exist_ok=True)
    run_files = ("summary.json", "run.mcap", *ALL_FIGURES)
    kw = {"plots": not args.no_plots, "quiet": False, "robustness": args.robustness}
    with locked_folder(out):
        check_run_dir("--out", out, force=args.force)  # again, now that no one else writes
        old = [n for n in run_files if os.path.exists(os.path.join(out, n))]
        if args.force and old:
            with staged_run(out, run_files) as stage:  # the old run stays until this is done
                summary = run_scenario(sc, stage, **kw)
            summary = moved_paths(summary, os.path.abspath(stage), os.path.abspath(out))
        else:
            summary = run_scenario(sc, out, **kw)
    if args.json:
        result = {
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
            result["robustness"] = {k: grid[k] for k in ("grid", "points", "settle_s", "failed",
                                                         "wall_s", "workers")}  # fmt: skip
        print(strict_json.dumps(result))
        return 0
    from cosim.output.report import format_table

    for line in format_table(summary):
        print(line)
    return 0
