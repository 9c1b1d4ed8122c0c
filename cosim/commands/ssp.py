"""`zts ssp export` and `zts ssp run`: systems of FMUs as SSP 1.0 archives.

    zts ssp export SCENARIO.toml --out FILE.ssp [--fmi 2|3] [--samples N] [--json]
    zts ssp run FILE.ssp [--step H] [--stop T] [--scheme gauss-seidel|jacobi]
                         [--record PATTERN ...] [--no-fmu-validation] [--csv FILE] [--json]

``export`` writes the FMU form of a scenario (shaper FMU, joint-map FMU, plant FMU, their
connections and the scenario's values as parameter bindings), validated against the SSP
1.0 schema. ``run`` runs an SSP archive (1.0, or 2.0 where it uses only what 1.0 has;
nested systems flattened, cosim.engine.ssp_read) with the master: its connections (linear
transformations, unit conversions), parameter bindings and mappings, and units; it
records the outputs that match ``--record`` (shell-style patterns on "component.variable",
nested components "sub/component", the top-level system's outputs "system.connector";
default every output) and prints what ended the run and the last value of each (--json:
one object with "components", "connections", "step", "steps", "stop_reason", "order",
"final", "recorded", "unused"; --csv: every recorded signal at every step).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from cosim.commands.common import CliError, check_out_file
from cosim.output import strict_json

__all__ = ["register", "run_export", "run_ssp", "record_outputs"]


def _outputs(m: Any) -> list[str]:
    """Every output of the system: each component's outputs, the top-level system's own
    outputs (inputs of its connectors block); conversion blocks are wiring, not outputs."""
    from cosim.engine.ssp import SystemConnectors

    names = []
    for bname, b in m.blocks.items():
        if isinstance(b, SystemConnectors):
            names += [f"{bname}.{p}" for p in b.input_ports]
        elif not bname.startswith("ssp_conversion_"):
            names += [f"{bname}.{p}" for p in b.output_ports]
    return names


def record_outputs(m: Any, patterns: list[str]) -> list[str]:
    """Record every output of ``m`` (a Master from an SSP) whose "block.port" matches one
    of the shell-style ``patterns``; returns them in block order."""
    import fnmatch

    chosen = [s for s in _outputs(m) if any(fnmatch.fnmatchcase(s, p) for p in patterns)]
    m.record(*chosen)
    return chosen


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `zts ssp export` and `zts ssp run` to the dispatcher."""
    p = subparsers.add_parser(
        "export",
        help="write a scenario's FMU form as an SSP 1.0 archive",
        description="Build the shaper, joint-map and plant FMUs of a scenario and write them "
        "with their connections and parameter values as an SSP 1.0 archive.",
    )
    p.add_argument("scenario", metavar="SCENARIO.toml", help="the scenario file")
    p.add_argument("--out", required=True, metavar="FILE.ssp", help="the archive to write")
    p.add_argument(
        "--fmi", type=int, choices=(2, 3), default=2,
        help="FMI version of the FMUs (2: fmpy and libcosim read SSPs of FMI 2)",
    )  # fmt: skip
    p.add_argument("--samples", type=int, default=2001, metavar="N",
                   help="poses along the path the IK is checked on before the export; the "
                        "joint-map FMU computes the IK itself (2001)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run_export)
    r = subparsers.add_parser(
        "run",
        help="run an SSP 1.0 archive with the master",
        description="Run the FMUs of an SSP 1.0 archive with its connections, parameter "
        "bindings and units.",
    )
    r.add_argument("ssp", metavar="FILE.ssp", help="the archive")
    r.add_argument("--step", type=float, default=None, metavar="H",
                   help="communication step [s] (default: the SSD's, else the FMUs')")  # fmt: skip
    r.add_argument("--stop", type=float, default=None, metavar="T",
                   help="stop time [s] (default: the SSD's DefaultExperiment)")  # fmt: skip
    r.add_argument("--scheme", choices=("gauss-seidel", "jacobi"), default="gauss-seidel")
    r.add_argument("--record", action="append", default=None, metavar="PATTERN",
                   help="record the outputs matching this pattern, e.g. 'plant.*' or "
                   "'*.y' (repeatable, or comma-separated; default: every output)")  # fmt: skip
    r.add_argument("--no-fmu-validation", action="store_true",
                   help="run FMUs whose modelDescription fails fmpy's validation (warned)")
    r.add_argument("--csv", default=None, metavar="FILE",
                   help="write every recorded signal as CSV")  # fmt: skip
    r.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    r.set_defaults(func=run_ssp)


def run_export(args: argparse.Namespace) -> int:
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.setup import settings_of
    from cosim.experiment.ssp_export import check_exportable, export_ssp

    check_out_file("--out", args.out, ".ssp")
    if args.samples < 3 or args.samples > 100_000:
        raise CliError(f"--samples {args.samples}: it must be in 3..100000")
    sc = load_scenario(args.scenario)
    check_exportable(settings_of(sc))  # before the message: nothing is built
    print(f"building the FMUs of {args.scenario} (FMI {args.fmi})", file=sys.stderr)
    info = export_ssp(sc, args.out, fmi_version=args.fmi, n_samples=args.samples)
    if args.json:
        print(strict_json.dumps(info))
    else:
        print(info["ssp"])
    return 0


def run_ssp(args: argparse.Namespace) -> int:
    import os

    import numpy as np

    from cosim.engine.master import Master

    for flag, v in (("--step", args.step), ("--stop", args.stop)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise CliError(f"{flag} {v!r}: it must be a number > 0 [s]")
    if not os.path.isfile(args.ssp):
        raise CliError(f"{args.ssp!r}: no such file")
    if args.csv:
        check_out_file("--csv", args.csv)
    patterns = [p.strip() for arg in (args.record or ["*"]) for p in arg.split(",")]
    if not all(patterns):
        raise CliError(f"--record {','.join(args.record)!r}: an empty pattern")
    with Master.from_ssp(args.ssp, h=args.step, scheme=args.scheme,
                         validate_fmus=not args.no_fmu_validation) as m:
        recorded = record_outputs(m, patterns)
        if not m.ssp.components:  # e.g. a parameter-only system (OMSimulator writes them)
            raise CliError(f"{args.ssp}: the system {m.ssp.system_name!r} holds no FMU "
                           "component: there is nothing to run")  # fmt: skip
        if not recorded and args.record is None:
            raise CliError(f"{args.ssp}: the system {m.ssp.system_name!r} has no output to "
                           "record")  # fmt: skip
        if not recorded:
            raise CliError(f"--record {','.join(patterns)!r} matches no output of "
                           f"{args.ssp} (outputs: {', '.join(_outputs(m)[:8])} ...)")  # fmt: skip
        stop = args.stop if args.stop is not None else m.stop_time
        if stop is None:
            raise CliError(f"{args.ssp}: the SSD has no stop time: give --stop")
        n = int(round(stop / m.h))
        if n < 1 or n > 10_000_000:
            raise CliError(f"--stop {stop!r} s at a {m.h:g} s step is {n} steps: 1..10^7")
        res = m.run(n)
    final = {k: v[-1].tolist() for k, v in res.signals.items() if v.size}
    if args.csv:
        cols = [("time", res.t)] + [
            (f"{k}[{i}]" if v.shape[1] > 1 else k, v[:, i])
            for k, v in res.signals.items() for i in range(v.shape[1])
            if v.dtype.kind in "fiub"
        ]  # fmt: skip
        data = np.column_stack([c[1].astype(float) for c in cols])
        np.savetxt(args.csv, data, delimiter=",", header=",".join(c[0] for c in cols),
                   comments="")  # fmt: skip
    out: dict[str, Any] = {
        "components": sorted(m.ssp.components),
        "connections": len(m.ssp.connections),
        "step": m.h,
        "steps": len(res.t) - 1,
        "stop_reason": res.stop_reason,
        "order": res.order,
        "final": {k: (v if not isinstance(v, list) or len(v) > 1 else v[0])
                  for k, v in final.items()},  # fmt: skip
        "recorded": len(recorded),
        "unused": list(m.ssp.unused),
    }
    if args.json:
        print(strict_json.dumps(out, default=str))
    else:
        print(f"{args.ssp}: {len(out['components'])} FMUs, {out['connections']} connections, "
              f"{out['steps']} steps of {m.h:g} s ({res.scheme}, order {', '.join(res.order)})")
        print(res.stop_reason)
        for k, v in out["final"].items():
            print(f"  {k} = {v}")
    if not res.ok:
        print(f"zts ssp run: error: {res.error}", file=sys.stderr)
        return 1
    return 0
