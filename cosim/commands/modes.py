"""zts modes: a mode map over the workspace (identify over poses) and its picture.

    zts modes map [--simulate] [--box X0 X1 Y0 Y1 Z0 Z1] [--grid N] [TRACE.csv ...]
                  --out MAP.json [--json] [--noise M] [--seed S]
    zts modes show MAP.json [--plot PNG] [--json]

``map --simulate`` identifies the flexible robot's modes (paper eq. 13-16) at every point of
an N x N x N grid over the box (a flat axis of the box gets one point): at each point three
simulated tracker traces end there, 0.4 m lines along x, y and z; each joint keeps the mode
of the trace in which it vibrates most, and each line gives the mode of the TCP's own
vibration along it (the mode a move in that direction leaves behind, eq. 16 on the TCP
speed). With TRACE.csv files instead, each trace is one pose (its residual
vibration at the end of its move). The map is checked against the plant's own linearised
modes at poses off the grid (grid cell centres, or for traces the trace poses themselves):
the reported error is the interpolated map frequency against the nearest linearised mode.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from typing import TYPE_CHECKING

from cosim.commands.common import CliError, check_out_file, replace_atomically
from cosim.experiment.mode_survey import (
    check_against_linearised,
    check_poses,
    map_from,
    pose_for_vibration,
    read_trace,
    robot_and_kinematics,
    simulate_map,
)
from cosim.output import strict_json
from cosim.output.figures.modes import plot_map

if TYPE_CHECKING:

    pass

__all__ = ["register", "run_map", "run_show"]

DEFAULT_BOX = (1.4, 2.2, -0.5, 0.5, 0.4, 1.3)  # the pose set's span [m]
DEFAULT_GRID = 3
_BOX_TEXT = " ".join(map(str, DEFAULT_BOX))


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "map",
        help="identify the modes over a grid of poses (or one trace per pose): a mode map",
        description="Identify per joint frequency and damping over poses and keep them as a "
        "JSON mode map that answers f(q), zeta(q) between its points.",
    )
    p.add_argument("traces", nargs="*", metavar="TRACE.csv", help="one measured trace per pose")
    p.add_argument("--simulate", action="store_true", help="identify on the simulated robot")
    p.add_argument("--box", nargs=6, type=float, metavar=("X0", "X1", "Y0", "Y1", "Z0", "Z1"),
                   default=None, help=f"workspace box [m] (default {_BOX_TEXT})")  # fmt: skip
    p.add_argument("--grid", type=int, default=None, metavar="N",
                   help=f"points per axis (default {DEFAULT_GRID})")  # fmt: skip
    p.add_argument("--noise", type=float, default=5e-5, metavar="M",
                   help="simulated tracker noise [m] (5e-5)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, metavar="S", help="noise seed (0)")
    p.add_argument("--out", required=True, metavar="MAP.json", help="the map file to write")
    p.add_argument("--json", action="store_true", help="print the map as one JSON object")
    p.set_defaults(func=run_map)
    s = subparsers.add_parser(
        "show",
        help="print a mode map and plot it over its box (paper Fig. 8 as a picture)",
        description="Print a mode map's points and its check; --plot draws f per joint.",
    )
    s.add_argument("map", metavar="MAP.json")
    s.add_argument("--plot", metavar="PNG", help="write the map's picture to this PNG file")
    s.add_argument("--json", action="store_true", help="print the map as one JSON object")
    s.set_defaults(func=run_show)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _print_map(mm) -> None:
    print(f"mode map: {mm.positions.shape[0]} poses, {mm.interpolation}, {mm.box_text()}")
    for p in range(mm.positions.shape[0]):
        cells = []
        for j in range(mm.n_joints):
            f = mm.freq_hz[p, j]
            if math.isfinite(f):
                sd = mm.freq_std_hz[p, j]
                cells.append(f"j{j + 1} {f:.3f} Hz z {mm.zeta[p, j]:.3f} (+-{sd:.3f})")
        pos = " ".join(f"{v:.3f}" for v in mm.positions[p])
        print(f"  ({pos}) m: " + ("; ".join(cells) or "no mode"))
    if mm.check:
        print(
            f"check against linearised modes at {len(mm.check['poses'])} poses off the points: "
            f"max |f error| {mm.check['max_abs_freq_error_pct']:.2f} %, "
            f"max |zeta error| {mm.check['max_abs_zeta_error']:.4f}"
        )


def run_map(args: argparse.Namespace) -> int:
    from zts_fmu.modes.mode_map import ModeMapError, grid_axes

    if args.simulate and args.traces:
        raise CliError("give TRACE.csv files or --simulate, not both")
    if not args.simulate and not args.traces:
        raise CliError("give TRACE.csv files (one per pose) or --simulate")
    if not args.simulate and (args.box is not None or args.grid is not None):
        raise CliError("--box and --grid apply to --simulate; traces bring their own poses")
    if not (math.isfinite(args.noise) and args.noise >= 0):
        raise CliError(f"--noise {args.noise!r}: it must be a finite number >= 0 m")
    if args.seed < 0:
        raise CliError(f"--seed {args.seed}: it must be >= 0")
    check_out_file("--out", args.out, ".json")
    box = DEFAULT_BOX if args.box is None else tuple(args.box)
    n = DEFAULT_GRID if args.grid is None else args.grid
    try:
        if args.simulate:
            grid_axes(box, n)  # bad box or N: one line before any simulation
            mm, robot, kin = simulate_map(box, n, noise_m=args.noise, seed=args.seed,
                                          progress=_log)  # fmt: skip
        else:
            from zts_fmu.modes.identification import identify_modes

            points, qs, modes = [], [], []
            for path in args.traces:
                t, p, q_start = read_trace(path)
                kin, q = pose_for_vibration(t, p, q_start)
                res = identify_modes(t, p, q, kin)
                points.append(kin.fk(q)[0])
                qs.append(q)
                modes.append(list(res.modes))
                _log(f"{path}: {sum(m.found for m in res.modes)} joints with a mode")
            robot, kin = robot_and_kinematics()
            mm = map_from(points, qs, modes, source="traces", rotation=kin.fk(qs[0])[1])
        mm.check = check_against_linearised(mm, robot, kin, check_poses(mm))
    except ModeMapError as exc:
        raise CliError(str(exc)) from None
    with replace_atomically(args.out) as tmp:
        mm.save(tmp)
    _log(f"wrote {args.out}")
    if args.json:
        print(strict_json.dumps(mm.as_json()))
    else:
        _print_map(mm)
    return 0


def run_show(args: argparse.Namespace) -> int:
    from zts_fmu.modes.mode_map import ModeMap, ModeMapError

    if not os.path.isfile(args.map):
        raise CliError(f"mode map {args.map!r} does not exist")
    if args.plot:
        check_out_file("--plot", args.plot, ".png")
    try:
        mm = ModeMap.load(args.map)
    except ModeMapError as exc:
        raise CliError(str(exc)) from None
    if args.plot:
        with replace_atomically(args.plot) as tmp:
            plot_map(mm, tmp)
        _log(f"wrote {args.plot}")
    if args.json:
        print(strict_json.dumps(mm.as_json()))
    else:
        _print_map(mm)
    return 0
