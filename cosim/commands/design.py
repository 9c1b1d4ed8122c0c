"""`zts design KIND`: design an input shaper, print it, its worst residual vibration, a plot.

The design options (``add_design_options``) and their reading (``shaper_from_args``) are
shared with the other commands that need a shaper (``zts shape``, ``zts fmu build``), so
every command takes the same flags with the same defaults: the paper's case (4.5 Hz,
zeta 0.05, +-20 % band, V0 = 0.15 for SI, 3 impulses).
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING, cast

from cosim.commands.common import (
    KINDS,
    CliError,
    add_design_options,
    check_out_file,
    replace_atomically,
    shaper_from_args,
)
from cosim.output import strict_json
from cosim.output.figures.design import shaper_figure
from zts_fmu.checks import finite_positive

if TYPE_CHECKING:
    pass

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `zts design` to the dispatcher."""
    p = subparsers.add_parser(
        "design",
        help="design an input shaper and report its worst residual vibration",
        description=(
            "Design a shaper (ZV, ZVD, ZVDD, EI, 2-/3-hump EI, or SI by paper eq. 9) and "
            "report its impulses and worst residual vibration on a dense grid over the band."
        ),
    )
    p.add_argument(
        "kind",
        choices=(*KINDS, "settle"),
        metavar="KIND",
        help=f"one of {', '.join(KINDS)}, or settle (the settle-optimal design from an "
        "unshaped move: --band-mm, --trace or --scenario, --polish)",
    )
    add_design_options(p)
    g = p.add_argument_group("settle design (KIND settle)")
    g.add_argument(
        "--band-mm", type=float, metavar="B", help="settle band: TCP within B [mm] of the end (1)"
    )
    g.add_argument(
        "--trace",
        metavar="CSV",
        help="the unshaped move's TCP trace: columns t [s], x, y, z [m] from rest at the move "
        "start (default: a trial move of --scenario's unshaped variant, its measured TCP "
        "denoised)",
    )
    g.add_argument(
        "--target",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="commanded end position [m] for --trace (default its last row)",
    )
    g.add_argument("--scenario", metavar="TOML", help="scenario to co-simulate (the built-in)")
    g.add_argument("--grid-ms", type=float, metavar="D", help="candidate impulse spacing [ms] (2)")
    g.add_argument(
        "--max-duration", type=float, metavar="T", help="longest shaper considered [s] (0.45)"
    )
    g.add_argument(
        "--from-modes",
        action="store_true",
        help="design on a noise-free model of the move from the modes identified on its "
        "measured (noisy) trace, instead of the trace itself (--scenario only)",
    )
    g.add_argument(
        "--any-sign",
        action="store_true",
        help="impulses of any sign within the limits (one HiGHS LP a settle time), every "
        "identified mode at rest, from the --scenario's measured unshaped move; reports the "
        "bound over all commands, the positive shaper on the same LP and the rigid floor",
    )
    g.add_argument(
        "--polish",
        type=int,
        metavar="N",
        help="try the design in a trial move and correct the first-order model N times (0; "
        "--scenario only)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plot", metavar="PNG", help="write the sensitivity curve (and surface)")
    p.set_defaults(func=run)


def _table(info: dict) -> str:
    z = info["zeta"]
    zs = f"{z:g}" if not isinstance(z, list) else f"{z[0]:g} .. {z[1]:g} (worst case)"
    lines = [
        f"shaper      {info['kind']}",
        f"frequency   {info['freq']:g} Hz, band {info['band'][0]:g} .. {info['band'][1]:g} Hz",
        f"damping     {zs}",
    ]
    if info["vtol"] is not None:
        lines.append(f"tolerance   V0 = {info['vtol']:g}")
    lines += [
        f"duration    {info['duration']:.6f} s (centroid {info['centroid']:.6f} s)",
        f"worst V     {100 * info['worst_residual']:.3f} % on {info['verify_points']} points",
        "",
        "   i     t_i [s]         A_i",
    ]
    for i, (t, a) in enumerate(zip(info["times"], info["amplitudes"], strict=True), 1):
        lines.append(f"{i:4d}  {t:10.6f}  {a:10.6f}")
    return "\n".join(lines)


SETTLE_ONLY = (
    "band_mm",
    "trace",
    "target",
    "scenario",
    "grid_ms",
    "max_duration",
    "polish",
    "from_modes",
    "any_sign",
)
MAX_POLISH = 10


def _read_xyz_trace(path: str):
    """(t [s], p (N, 3) [m]) from a CSV with a header naming t, x, y, z."""
    import csv

    import numpy as np

    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise CliError(f"--trace {path!r}: {exc}") from None
    if not rows:
        raise CliError(f"--trace {path!r} is empty")
    head = [h.strip().lower() for h in rows[0]]
    try:
        cols = [head.index(c) for c in ("t", "x", "y", "z")]
    except ValueError:
        raise CliError(
            f"--trace {path!r}: the header must name t, x, y, z; got {rows[0]}"
        ) from None
    try:
        data = np.array([[float(r[c]) for c in cols] for r in rows[1:] if r], dtype=float)
    except (ValueError, IndexError) as exc:
        raise CliError(f"--trace {path!r}: a row is not numbers ({exc})") from None
    if data.shape[0] < 8:
        raise CliError(f"--trace {path!r} has {data.shape[0]} rows; at least 8 are needed")
    return data[:, 0], data[:, 1:]


def _scenario_trace(scenario_path, from_modes: bool = False):
    """The scenario's unshaped trial move: (t, TCP, end point, simulate, extra info).

    The trial move is measured by the scenario's tracker with a seed of its own
    (cosim.experiment.trials), as a user measures a move on the robot; the TCP is its
    measured trace with the white noise filtered out, or with ``from_modes`` the model of
    ``modal_trace`` from the modes identified on it. ``simulate(shaper)`` makes a further
    trial move of the shaped command and gives its measured trace, filtered the same way.
    """
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.setup import build_setup
    from cosim.experiment.trials import trials_of
    from zts_fmu.shaping.settle_design import denoise_trace

    sc = load_scenario(scenario_path)
    setup = build_setup(sc)
    trials = trials_of(setup)
    un = trials.unshaped()
    p_end = setup.path.positions([1.0])[0]

    def simulate(shaper):  # conventional shaping of the programmed move: the limits hold
        trial = trials.shaped(shaper, f"polish {len(trials.moves)}")
        return denoise_trace(trial.t, trial.p_meas)

    extra = {"tcp": "measured trial move, denoised", "move_end_s": un.move_end_s,
             "trial_seed": un.seed}  # fmt: skip
    if not from_modes:
        return un.t, denoise_trace(un.t, un.p_meas), p_end, simulate, extra
    from zts_fmu.modes.identification import identify_modes
    from zts_fmu.shaping.settle_design import modal_trace

    t_end = un.move_end_s
    keep = un.t >= t_end - 0.1
    ident = identify_modes(un.t[keep], un.p_meas[keep], un.q_end, setup.kinematics, t_start=t_end)
    modes = sorted({(cast(float, m.freq_hz), cast(float, m.zeta)) for m in ident.modes if m.found})
    if not modes:
        raise CliError("no mode identified on the unshaped run: nothing to model")
    model = modal_trace(un.t, un.p_cmd, un.p_meas, p_end, t_end, modes)
    extra.update(
        tcp="modal model from the measured trace",
        modes=[{"freq_hz": f, "zeta": z} for f, z in modes],
        modal_fit_rms_m=model.fit_rms_m,
    )
    return un.t, model.p, p_end, simulate, extra


MAX_SETTLE_CANDIDATES = 1000  # impulse times of one LP: max_duration / grid
MAX_SETTLE_DURATION_S = 5.0


def _check_settle_sizes(band_mm, grid_ms, max_duration_s, target) -> None:
    """The settle design's sizes, before any work: its LP has max_duration / grid columns."""
    import math

    if band_mm > 100.0:
        raise CliError(f"--band-mm {band_mm!r}: at most 100 mm")
    finite_positive(grid_ms, "--grid-ms", CliError)
    finite_positive(max_duration_s, "--max-duration", CliError)
    if grid_ms < 0.5:
        raise CliError(f"--grid-ms {grid_ms!r}: at least 0.5 ms (the trace's step is 1 ms)")
    if max_duration_s > MAX_SETTLE_DURATION_S:
        raise CliError(
            f"--max-duration {max_duration_s!r}: at most {MAX_SETTLE_DURATION_S:g} s (a shaper "
            "longer than the move it shapes cannot settle it sooner)"
        )
    n = max_duration_s / (grid_ms * 1e-3)
    if n > MAX_SETTLE_CANDIDATES:
        raise CliError(
            f"--max-duration {max_duration_s!r} s over --grid-ms {grid_ms!r} is {n:.0f} "
            f"candidate impulse times: at most {MAX_SETTLE_CANDIDATES}"
        )
    if target is not None and not all(math.isfinite(x) and abs(x) <= 100 for x in target):
        raise CliError(f"--target {' '.join(map(repr, target))}: finite coordinates, |x| <= 100 m")


def _settle(args) -> dict:

    import numpy as np

    from zts_fmu.shaping.settle_design import (
        DEFAULT_GRID_S,
        DEFAULT_MAX_DURATION_S,
        polish_settle,
        settle_optimal,
    )

    design_flags = ("freq", "band", "zeta", "zeta_range", "vtol", "impulses", "samples")
    for name in design_flags:
        if getattr(args, name, None) is not None:
            raise CliError(f"--{name.replace('_', '-')} applies to the shaper kinds, not settle")
    band_mm = 1.0 if args.band_mm is None else args.band_mm
    finite_positive(band_mm, "--band-mm", CliError)
    polish = 0 if args.polish is None else args.polish
    if not 0 <= polish <= MAX_POLISH:
        raise CliError(f"--polish {polish}: it must be in 0..{MAX_POLISH}")
    if args.trace is not None and args.scenario is not None:
        raise CliError("give --trace or --scenario, not both")
    if args.trace is None and args.target is not None:
        raise CliError("--target applies to --trace")
    if args.trace is not None and polish:
        raise CliError("--polish co-simulates a --scenario; a --trace has no plant to run")
    if args.trace is not None and args.from_modes:
        raise CliError("--from-modes identifies a --scenario's run, not a --trace")
    opts = {
        "grid_s": DEFAULT_GRID_S if args.grid_ms is None else args.grid_ms * 1e-3,
        "max_duration_s": DEFAULT_MAX_DURATION_S
        if args.max_duration is None
        else args.max_duration,
    }
    _check_settle_sizes(
        band_mm, opts["grid_s"] * 1e3 if args.grid_ms is None else args.grid_ms,
        opts["max_duration_s"], args.target,
    )
    if args.trace is not None:
        t, p = _read_xyz_trace(args.trace)
        p_end = p[-1] if args.target is None else np.asarray(args.target, dtype=float)
        source = {"trace": args.trace}
        simulate = None
    else:
        t, p, p_end, simulate, extra = _scenario_trace(args.scenario, args.from_modes)
        source = {"scenario": args.scenario or "built-in", **extra}
        opts["move_end_s"] = extra["move_end_s"]  # the command ends <= 0.15 s after the settle
    band = band_mm * 1e-3
    if polish:
        assert simulate is not None  # a --scenario's (a --trace with --polish is refused)
        best, steps = polish_settle(t, p, p_end, band, simulate, rounds=polish, **opts)
        d = best.design
        info = d.to_dict()
        info["simulated_settle_s"] = best.simulated_settle_s
        info["rounds"] = [
            {
                "predicted_settle_s": s.design.settle_s,
                "simulated_settle_s": s.simulated_settle_s,
                "max_model_error_m": s.max_model_error_m,
                "impulses": s.design.shaper.n,
            }
            for s in steps
        ]
    else:
        d = settle_optimal(t, p, p_end, band, **opts)
        info = d.to_dict()
    info.update(source)
    return info


def _any_sign(args) -> dict:
    """`zts design settle --any-sign`: the any-sign design from the scenario's measured
    unshaped move, beside the positive shaper on the same LP, the bound over every command
    within the limits and the rigid floor (cosim.experiment.designs.any_sign_design, the
    settle_anysign variant's design)."""
    from cosim.experiment.designs import ANY_SIGN_MAX_DURATION_S, any_sign_design
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.setup import build_setup
    from zts_fmu.errors import ZtsError

    for name in ("trace", "target", "polish", "from_modes", "grid_ms"):
        if getattr(args, name, None) not in (None, False):
            raise CliError(f"--{name.replace('_', '-')} does not apply to --any-sign")
    band_mm = 1.0 if args.band_mm is None else args.band_mm
    band = finite_positive(band_mm, "--band-mm", CliError) * 1e-3
    t_max = ANY_SIGN_MAX_DURATION_S if args.max_duration is None else args.max_duration
    t_max = finite_positive(t_max, "--max-duration", CliError)
    from zts_fmu.shaping.anysign import DEFAULT_GRID_S as ANY_GRID_S

    # its LP has max_duration / grid columns: bounded before any work, as settle's
    _check_settle_sizes(band_mm, ANY_GRID_S * 1e3, t_max, None)
    setup = build_setup(load_scenario(args.scenario))
    try:
        info = any_sign_design(setup, band, max_duration_s=t_max)
    except ZtsError as exc:
        raise CliError(f"any-sign design: {exc}") from None
    info.pop("obj")
    info["scenario"] = args.scenario or "built-in"
    return info


def _any_sign_table(info: dict) -> str:
    b = info["bounds"]
    lines = [
        f"shaper      {info['kind']}, made for the band {info['band_m'] * 1e3:g} mm, "
        f"{info['negative_impulses']} negative of {info['impulses']} impulses",
        f"settle      predicted {info['predicted_settle_s']:.4f} s (command ends "
        f"{info['command_end_s']:.4f} s; design {info['design_cost_s']:.2f} s, "
        f"{info['lp_solves']} LPs)",
        f"bounds      all commands {b['all_commands_s']:.4f} s, positive shaper "
        f"{b['positive_shaper_s']:.4f} s, rigid floor {b['rigid_floor_s']:.4f} s",
        "",
        "   i     t_i [s]         A_i",
    ]
    for i, (t, a) in enumerate(zip(info["times"], info["amplitudes"], strict=True), 1):
        lines.append(f"{i:4d}  {t:10.6f}  {a:10.6f}")
    return "\n".join(lines)


def _settle_table(info: dict) -> str:
    lines = [
        f"shaper      {info['kind']}, made for the band {info['band_m'] * 1e3:g} mm",
        f"settle      predicted {info['predicted_settle_s']:.4f} s (unshaped "
        + (
            "does not settle"
            if info["unshaped_settle_s"] is None
            else f"{info['unshaped_settle_s']:.4f} s"
        )
        + ")",
        f"margin      {info['margin_m'] * 1e3:.4f} mm inside the band after the settle "
        "(predicted; the optimum touches the band)",
    ]
    for k, r in enumerate(info.get("rounds", [])):
        sim = r["simulated_settle_s"]
        lines.append(
            f"round {k}     predicted {r['predicted_settle_s']:.4f} s, co-simulated "
            + ("no settle" if sim is None else f"{sim:.4f} s")
            + f", model error {r['max_model_error_m'] * 1e3:.4f} mm"
        )
    lines += [
        f"duration    {info['duration']:.6f} s, grid {info['grid_s'] * 1e3:g} ms, "
        f"{info['lp_solves']} linear programs",
        "",
        "   i     t_i [s]         A_i",
    ]
    for i, (t, a) in enumerate(zip(info["times"], info["amplitudes"], strict=True), 1):
        lines.append(f"{i:4d}  {t:10.6f}  {a:10.6f}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Design, print (table or JSON), optionally plot. Returns the exit status."""
    if args.kind == "settle":
        if args.plot is not None:
            raise CliError("--plot applies to the shaper kinds, not settle")
        if args.any_sign:
            info = _any_sign(args)
            print(strict_json.dumps(info) if args.json else _any_sign_table(info))
            return 0
        info = _settle(args)
        print(strict_json.dumps(info) if args.json else _settle_table(info))
        return 0
    for name in SETTLE_ONLY:
        if getattr(args, name, None) not in (None, False):
            raise CliError(f"--{name.replace('_', '-')} applies to settle, not {args.kind}")
    if args.plot is not None:
        check_out_file("--plot", args.plot, ".png")
    shaper, info = shaper_from_args(args, args.kind)
    if args.plot is not None:
        with replace_atomically(args.plot) as tmp:
            shaper_figure(shaper, info, tmp)
        print(f"wrote {args.plot}", file=sys.stderr)
    if args.json:
        print(strict_json.dumps(info))
    else:
        print(_table(info))
    return 0
