"""`zts fmu build`: the zero-time-delay shaper as an FMI 2.0 or 3.0 co-simulation FMU.

    zts fmu build [--fmi 2|3] [--out DIR] [--step H] [--t-acc T|auto] [--path-length L]
                  [--v-path-max V] [--a-path-max A] [design options] [--json]

The shaper is designed with the options of ``zts design`` (``--shaper KIND``, default the
paper's SI case) and written into the FMU as the start values of ``A``/``t`` (``A_1`` ..
in FMI 2) and ``n_impulses``; ``--profile``, ``--move-duration`` and ``--ramp-fraction``
set the built-in move; ``--t-acc auto`` with path limits sets t_acc_mode = 1 (the FMU finds
t_acc at initialisation, docs/fmu.md). The FMU is compiled with the machine's C compiler. Prints the
FMU's path, or with --json one object: "fmu" (path), "fmi_version" ("2.0" or "3.0"),
"model_identifier", "variables" (name, causality, value_reference), "instantiation_token"
and "sha256" (of the archive this build wrote: builds into one folder rename atomically,
so the folder holds one whole build, the last to finish), plus "shaper".
"""

from __future__ import annotations

import argparse
import sys

from cosim.commands.common import CliError, add_design_options, check_out_dir, shaper_from_args
from cosim.output import strict_json
from zts_fmu.checks import finite_positive

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `zts fmu build` to the dispatcher."""
    p = subparsers.add_parser(
        "build",
        help="build the shaper FMU (FMI 2.0 or 3.0 co-simulation)",
        description=(
            "Design a shaper and compile the zero-time-delay shaper FMU over the C core, "
            "with the design as start values."
        ),
    )
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (2)")
    p.add_argument("--out", default=".", metavar="DIR", help="output folder (.)")
    p.add_argument("--step", type=float, default=1e-3, metavar="H", help="fixed step [s] (1e-3)")
    p.add_argument(
        "--t-acc",
        default="0.2",
        metavar="T",
        help="compression time t_acc [s], 0 <= t_acc < move duration (0.2; paper eq. 11: "
        "zero delay for t_acc >= t_n, else the move ends t_n - t_acc late), or auto: the "
        "FMU finds at initialisation the largest t_acc whose shaped command keeps "
        "--v-path-max and --a-path-max (t_acc_mode = 1, built-in profiles)",
    )
    p.add_argument("--path-length", type=float, default=1.0, metavar="L",
                   help="path length [m] of the shaped move, for --t-acc auto (1.0)")  # fmt: skip
    p.add_argument("--v-path-max", type=float, default=None, metavar="V",
                   help="path speed limit [m/s] of --t-acc auto (not limited)")  # fmt: skip
    p.add_argument("--a-path-max", type=float, default=None, metavar="A",
                   help="path acceleration limit [m/s^2], --t-acc auto (not limited)")  # fmt: skip
    p.add_argument(
        "--profile",
        choices=("quintic", "trapezoid", "external"),
        default="quintic",
        help="built-in move, or external for a planner driven through tau_request (quintic)",
    )
    p.add_argument(
        "--move-duration", type=float, default=1.0, metavar="T", help="move duration [s] (1.0)"
    )
    p.add_argument(
        "--ramp-fraction",
        type=float,
        default=0.25,
        metavar="R",
        help="trapezoid ramp time over the move duration, in (0, 0.5] (0.25)",
    )
    p.add_argument(
        "--planner-latency",
        type=int,
        default=0,
        metavar="L",
        help="external planner: steps from a tau_request to its answer (0 under a "
        "Gauss-Seidel master, 1 under a Jacobi importer such as libcosim) (0)",
    )
    add_design_options(p, shaper_flag=True)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Design, check, build; print the path or the JSON object. Returns the exit status."""

    from zts_fmu.blocks.ztd import MAX_PLANNER_LATENCY, check_step, check_t_acc
    from zts_fmu.fmu import MAX_IMPULSES, build_shaper_fmu

    step = check_step(args.step)
    T = finite_positive(args.move_duration, "--move-duration", CliError, "s")
    r = float(args.ramp_fraction)
    if not (0.0 < r <= 0.5):
        raise CliError(f"--ramp-fraction {args.ramp_fraction!r}: it must be in (0, 0.5]")
    if not 0 <= args.planner_latency <= MAX_PLANNER_LATENCY:
        raise CliError(
            f"--planner-latency {args.planner_latency}: it must be in 0..{MAX_PLANNER_LATENCY}"
        )
    check_out_dir("--out", args.out)
    if step * 10 > T:
        raise CliError(
            f"--step {args.step!r} s: the {T:g} s move needs at least 10 steps (h <= {T / 10:g} s)"
        )
    shaper, info = shaper_from_args(args)
    if shaper.n > MAX_IMPULSES:
        raise CliError(f"the shaper has {shaper.n} impulses; the FMU holds at most {MAX_IMPULSES}")
    t_acc: float | str = "auto"
    if args.t_acc != "auto":
        # 0 <= t_acc < T (paper eq. 11 generalised); names t_acc and T when it fails
        t_acc = check_t_acc(args.t_acc, shaper.duration, T, allow_delay=True)
    for flag in ("v_path_max", "a_path_max"):
        value = getattr(args, flag)
        if value is not None:
            finite_positive(value, "--" + flag.replace("_", "-"), CliError, "")
    finite_positive(args.path_length, "--path-length", CliError, "m")
    # The C core's own checks (buffer length of the external form, step count, the auto
    # search) run at the FMU's initialisation; run them now, so that a set the FMU would
    # refuse is not built.
    from zts_fmu.blocks.core import CCore

    core = CCore(
        shaper,
        step=step,
        t_acc=t_acc,
        move_duration=T,
        profile=args.profile,
        ramp_fraction=r,
        planner_latency=args.planner_latency,
        path_length=args.path_length,
        v_path_max=args.v_path_max,
        a_path_max=args.a_path_max,
    )
    if core.delay > 0.0:
        print(
            f"t_acc = {core.t_acc:.4f} s < t_n = {shaper.duration:.4f} s: the shaped move "
            f"ends {core.delay:.4f} s after the unshaped one (no headroom for zero delay)",
            file=sys.stderr,
        )
    print(f"building the shaper FMU (FMI {args.fmi}) in {args.out}", file=sys.stderr)
    built = build_shaper_fmu(
        shaper,
        fmi_version=args.fmi,
        out_dir=args.out,
        step=step,
        t_acc=t_acc,
        move_duration=T,
        profile=args.profile,
        ramp_fraction=r,
        planner_latency=args.planner_latency,
        path_length=args.path_length,
        v_path_max=args.v_path_max,
        a_path_max=args.a_path_max,
    )
    if args.json:
        out = built.to_dict()
        out["shaper"] = info
        print(strict_json.dumps(out))
    else:
        print(built.path)
    return 0
