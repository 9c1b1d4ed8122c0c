"""`zts shape`: zero-time-delay shaping of a Cartesian move on the reference robot.

Compares the registry's offline variants (cosim.experiment.variants, Variant.offline) along one
move: the five commands of the paper's Fig. 1 (unshaped, zero-time-delay: compressed by k, then
shaped, paper eq. 11-12; conventional delayed shaping of s; shaping each joint; shaping
each Cartesian axis) and the paper's experiment ``ztd_paper`` (its SI shaper at its fixed
t_acc = 0.2 s, IV-C, whatever the limits); reports each one's end time, its deviation from
the geometric path and the peaks of what it sends against the hard limits (its joint
setpoints at the step, the TCP by forward kinematics), and draws the paper's
Fig. 1 (paths) and Fig. 3 (arc velocity). Defaults: the reference move (1 m line at
x = 1.8 m, z = 0.8 m, y from -0.5 to 0.5 m, tool down; jerk-limited 1 m/s, 2 m/s^2,
10 m/s^3), the paper's SI shaper, t_acc = auto (the largest whose shaped command keeps
every hard limit), h = 1 ms.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from typing import Any

from cosim.commands.common import (
    CliError,
    add_design_options,
    check_out_file,
    number,
    replace_atomically,
    shaper_from_args,
)
from cosim.experiment.variants import VARIANTS as _REGISTRY
from cosim.experiment.variants import shape_variants
from cosim.output import strict_json
from cosim.output.figures.shape import shape_figures
from zts_fmu.checks import finite_positive

__all__ = ["register", "run", "VARIANTS"]

_COORD = number(-100.0, 100.0, lo_open=False)  # a point [m], as a scenario's path.start
_SPEED, _ACC, _JERK = number(0.0, 100.0), number(0.0, 1e4), number(0.0, 1e6)  # as [profile]

VARIANTS = shape_variants()
"""The variants `zts shape` compares: the registry's offline ones (paper Fig. 1, ztd_paper)."""
REFERENCE_FROM = (1.8, -0.5, 0.8)
REFERENCE_TO = (1.8, 0.5, 0.8)
# Every variant is sampled over the move at the step: bound the samples (memory) and ask
# for at least a few steps per move.
MAX_SAMPLES = 2_000_000
MIN_STEPS_PER_MOVE = 10


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `zts shape` to the dispatcher."""
    p = subparsers.add_parser(
        "shape",
        help="zero-time-delay shaping of a Cartesian move on the reference robot",
        description=(
            "Shape the normalised arc length of a TCP path with zero time delay and compare "
            "with unshaped, delayed, joint-space and Cartesian-axis shaping (paper Fig. 1, 3) "
            "and the paper's fixed t_acc = 0.2 s (ztd_paper), each against the hard limits."
        ),
    )
    p.add_argument("--path", choices=("line", "polyline", "arc"), default="line")
    p.add_argument(
        "--from",
        dest="p_from",
        type=_COORD,
        nargs=3,
        metavar=("X", "Y", "Z"),
        default=list(REFERENCE_FROM),
        help="start point [m] (1.8 -0.5 0.8)",
    )
    p.add_argument(
        "--to",
        dest="p_to",
        type=_COORD,
        nargs=3,
        metavar=("X", "Y", "Z"),
        default=list(REFERENCE_TO),
        help="end point [m] (1.8 0.5 0.8)",
    )
    p.add_argument(
        "--via",
        type=_COORD,
        nargs=3,
        metavar=("X", "Y", "Z"),
        action="append",
        default=[],
        help="via point [m]; repeat for a polyline, once for an arc",
    )
    p.add_argument(
        "--radius",
        type=number(0.0, 100.0, lo_open=False),
        default=0.05,
        metavar="R",
        help="polyline corner blend radius [m] (0.05)",
    )
    p.add_argument("--profile", choices=("jerk", "trapezoid", "quintic"), default="jerk")
    p.add_argument("--vmax", type=_SPEED, default=1.0, metavar="V", help="path speed [m/s] (1)")
    p.add_argument(
        "--amax", type=_ACC, default=2.0, metavar="A", help="path acceleration [m/s^2] (2)"
    )
    p.add_argument("--jmax", type=_JERK, default=10.0, metavar="J", help="path jerk [m/s^3] (10)")
    add_design_options(p, shaper_flag=True)
    p.add_argument(
        "--t-acc",
        dest="t_acc",
        default="auto",
        metavar="T|auto",
        help="compression t_acc [s] of the ztd variant, 0 <= t_acc < T (zero delay for "
        "t_acc > t_n), or auto: the largest t_acc in [0, T) whose shaped command keeps the hard "
        "limits (path --hard-vmax/"
        "--hard-amax, the robot's joint speed, acceleration (or --joint-amax) and torque); "
        "below t_n the move keeps the delay t_n - t_acc (auto; the paper's fixed 0.2 s is "
        "the variant ztd_paper)",
    )
    p.add_argument(
        "--hard-vmax",
        dest="hard_vmax",
        type=_SPEED,
        metavar="V",
        help="hard path speed limit [m/s] (default: --vmax, no headroom)",
    )
    p.add_argument(
        "--hard-amax",
        dest="hard_amax",
        type=_ACC,
        metavar="A",
        help="hard path acceleration limit [m/s^2] (default: --amax)",
    )
    p.add_argument(
        "--joint-amax",
        dest="joint_amax",
        type=float,
        nargs="+",
        metavar="A",
        help="joint acceleration limits [rad/s^2]: one for all joints or one per joint "
        "(default: the robot's JOINT_MAX_ACC)",
    )
    p.add_argument("--step", type=float, default=1e-3, metavar="H", help="step [s] (0.001)")
    p.add_argument(
        "--map",
        metavar="MAP.json",
        help="a mode map (zts modes map): adds ztd_robust and ztd_scheduled, designed from "
        "the map along the path",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument(
        "--plot",
        metavar="PNG",
        help="write paper Fig. 1 (paths) to PNG and Fig. 3 (arc velocity) beside it",
    )
    p.set_defaults(func=run)


def _fig3_path(png: str) -> str:
    stem, ext = os.path.splitext(png)
    return f"{stem}-fig3{ext or '.png'}"


def _build_path(args):
    from modelica_like_models.robot import R_TOOL_DOWN
    from zts_fmu.motion.paths import ArcPath, LinePath, PolylinePath

    if args.path == "line":
        if args.via:
            raise CliError("--via is for --path polyline or arc, not line")
        return LinePath(args.p_from, args.p_to, R_TOOL_DOWN)
    if args.path == "arc":
        if len(args.via) != 1:
            raise CliError(f"--path arc needs exactly one --via point, got {len(args.via)}")
        return ArcPath(args.p_from, args.via[0], args.p_to, R_TOOL_DOWN)
    return PolylinePath([args.p_from, *args.via, args.p_to], args.radius, R_TOOL_DOWN)


def _map_variants(args, path, profile, h, kin, q_start, t_acc, t_acc_arg, limits,
                  sent) -> dict:  # fmt: skip
    """ztd_robust and ztd_scheduled from the mode map along the path (zts_fmu.modes.map_design).

    A number for --t-acc: each at max(t_acc, its largest t_n + 20 ms), zero delay
    (zts_fmu.blocks.t_acc.t_acc_for_shaper); auto: the largest t_acc whose own shaped command
    keeps the hard limits, as ``zts run`` finds it (zts_fmu.blocks.t_acc.largest_t_acc; the
    scheduled one on its scheduled command, zts_fmu.blocks.scheduling.largest_scheduled_t_acc),
    the delay reported where there is no headroom.
    """
    import numpy as np

    from zts_fmu.blocks.scheduling import largest_scheduled_t_acc, scheduled_shape
    from zts_fmu.blocks.t_acc import largest_t_acc, t_acc_for_shaper
    from zts_fmu.blocks.ztd import ztd_shape
    from zts_fmu.modes.map_design import map_design
    from zts_fmu.modes.mode_map import ModeMap, ModeMapError
    from zts_fmu.motion.limits import sent_command_report
    from zts_fmu.motion.paths import path_deviation

    try:
        d = map_design(ModeMap.load(args.map), path, kin, q_start)
    except ModeMapError as exc:
        raise CliError(str(exc)) from None
    out = {}
    for name, shaper, schedule in (("ztd_robust", d.robust, None),
                                   ("ztd_scheduled", d.scheduled, d.schedule)):  # fmt: skip
        t_max = shaper.duration * (1.0 if schedule is None else max(schedule.ratio))
        auto = t_acc_arg == "auto"
        if not auto:
            used = t_acc_for_shaper(float(t_acc), t_max)
        else:
            if schedule is None:
                choice = largest_t_acc(profile, shaper, h, limits, sent=sent)
            else:
                choice = largest_scheduled_t_acc(profile, shaper, schedule, h, limits, sent=sent)
            if not choice.limits_ok:
                raise CliError(f"{name}: {choice.message}")
            used = choice.t_acc
        if schedule is None:
            r = ztd_shape(profile, shaper, used, h, "exact", allow_delay=True)
        else:
            r = scheduled_shape(profile, shaper, schedule, used, h, allow_delay=True)
        q = kin.ik_path(path.positions(r.s), path.rotations(r.s), q_start)
        P = np.array([kin.fk(qi)[0] for qi in q])
        R = np.array([kin.fk(qi)[1] for qi in q])
        rep = sent_command_report(limits, q, h, tcp=P, inverse_dynamics=sent.inverse_dynamics)
        dev = path_deviation(path, P, R)
        out[name] = {
            "end_time": float(r.n_done * h),
            "path_deviation": dev.position,
            "orientation_deviation": dev.orientation,
            "t_acc": used,
            "delay": max(0.0, t_max - used),
            "t_acc_auto": auto,
            "shaper": shaper.to_dict(),
            **rep.to_dict(),
        }
    out["mode_map"] = d.to_dict()
    return out


def _parse_t_acc(text: str):
    if text == "auto":
        return "auto"
    try:
        value = float(text)
    except ValueError:
        raise CliError(f"--t-acc {text!r}: give a time in seconds or 'auto'") from None
    if not math.isfinite(value):
        raise CliError(f"--t-acc {text!r}: it must be finite")
    return value


def _offline_commands(path, profile, shaper, t_acc, h, kin, q_start):
    """The registry's offline variants along the move, and their arc-length commands.

    Returns (variants: name -> zts_fmu.motion.paths.Variant, arcs: name -> ZtdResult of the
    shaped S(t) (None: the planned profile itself), used: zero-time-delay name -> its
    shaper, skipped: name -> why not computed).
    A zero-time-delay variant runs with its registry shaper and t_acc where it fixes them
    (``ztd_paper``: the paper's SI shaper at 0.2 s), else with the command line's.
    """
    import dataclasses

    from cosim.experiment.variants import DelayedVariant, ProfileVariant, ZtdVariant
    from zts_fmu.blocks.path_shaping import compare_variants
    from zts_fmu.blocks.ztd import ZtdError, check_t_acc, delayed_shape, ztd_shape

    T = profile.duration
    fig1 = [n for n in VARIANTS if _REGISTRY[n].fig1]
    variants = compare_variants(
        path, profile, shaper, t_acc, h, kin, q_start, variants=fig1, allow_delay=True
    )
    arcs: dict = {}
    used: dict = {}
    skipped: dict = {}
    for name in VARIANTS:
        v = _REGISTRY[name]
        if isinstance(v, ZtdVariant):
            sh = v.shaper(None) if v.source == "paper" else shaper
            ta = t_acc if v.fixed_t_acc is None else float(v.fixed_t_acc)
            try:
                check_t_acc(ta, sh.duration, T, allow_delay=True)
            except ZtdError as exc:
                skipped[name] = str(exc)
                continue
            if name not in variants:
                one = compare_variants(path, profile, sh, ta, h, kin, q_start,
                                       variants=("ztd",), allow_delay=True)["ztd"]  # fmt: skip
                variants[name] = dataclasses.replace(one, name=name)
            arcs[name] = ztd_shape(profile, sh, ta, h, "exact", allow_delay=True)
            used[name] = sh
        elif isinstance(v, DelayedVariant):
            arcs[name] = delayed_shape(profile, shaper, h)
        elif isinstance(v, ProfileVariant) and v.attr == "profile":
            arcs[name] = None  # the planned profile itself
    order = [n for n in VARIANTS if n in variants]
    return {n: variants[n] for n in order}, arcs, used, skipped


def _limit_reports(variants, h, limits, inv_dyn):
    """Every variant's peaks against the hard limits, on what it sends: its joint
    setpoints at the step and their forward kinematics (zts_fmu.motion.limits.
    sent_command_report: joint speed, acceleration, rigid-body torque; TCP speed and
    acceleration vector, normal part included), the same check for every variant."""
    from zts_fmu.motion.limits import sent_command_report

    return {
        name: sent_command_report(limits, v.q, h, tcp=v.positions, inverse_dynamics=inv_dyn)
        for name, v in variants.items()
    }


def _move(args: argparse.Namespace) -> tuple[float, Any, Any]:
    """The step, the path and the planned profile of the command line, checked for size."""
    from zts_fmu.blocks.ztd import check_step
    from zts_fmu.motion.profiles import make_profile

    h = check_step(args.step)
    path = _build_path(args)
    # on a curve the TCP's acceleration vector (normal part v^2 / r included) within --amax
    profile = make_profile(args.profile, path.length, args.vmax, args.amax, args.jmax,
                           radius=path.min_radius)  # fmt: skip
    T = profile.duration
    if T / h > MAX_SAMPLES:
        raise CliError(
            f"the move takes T = {T:.6g} s: at --step {args.step!r} s that is "
            f"{T / h:.3g} steps, more than {MAX_SAMPLES:g} (raise --step, --vmax or --amax)"
        )
    if h * MIN_STEPS_PER_MOVE > T:
        raise CliError(
            f"--step {args.step!r} s: the {T:.6g} s move needs at least "
            f"{MIN_STEPS_PER_MOVE} steps (h <= {T / MIN_STEPS_PER_MOVE:.6g} s)"
        )
    return h, path, profile


def _hard_limits(args: argparse.Namespace, nq: int) -> Any:
    """The hard limits: the programmed path limits unless --hard-vmax/--hard-amax give
    headroom, the robot's joint figures (joint acceleration from --joint-amax if given)."""
    import numpy as np

    from modelica_like_models.robot import JOINT_MAX_ACC, JOINT_MAX_SPEED, JOINT_MAX_TORQUE
    from zts_fmu.motion.limits import HardLimits

    amax = JOINT_MAX_ACC
    if args.joint_amax is not None:
        vals = list(args.joint_amax)
        if len(vals) == 1:
            vals = vals * nq
        if len(vals) != nq:
            raise CliError(f"--joint-amax takes 1 or {nq} values, got {len(args.joint_amax)}")
        for v in vals:
            if not (math.isfinite(v) and v > 0):
                raise CliError(f"--joint-amax {v!r}: every limit must be a finite number > 0")
        amax = np.array(vals)
    return HardLimits(
        args.vmax if args.hard_vmax is None else args.hard_vmax,
        args.amax if args.hard_amax is None else args.hard_amax,
        JOINT_MAX_SPEED,
        amax,
        JOINT_MAX_TORQUE,
    )


def _print_table(args: argparse.Namespace, path, profile, shaper, info, t_acc: float,
                 result: dict[str, Any], shown: list[str]) -> None:  # fmt: skip
    """The human-readable report: one line a variant, then each one's t_acc and its cost."""
    print(
        f"path {args.path}, {path.length:.6g} m; profile {args.profile}, "
        f"T = {profile.duration:.6g} s; t_acc = {t_acc:.6g} s; shaper {info['kind']} "
        f"(t_n = {shaper.duration:.6g} s)"
    )
    print(
        f"{'variant':<13} {'end [s]':>9} {'path dev [m]':>13} {'orient. dev [rad]':>18} "
        f"{'limits':>12}   (end: the command's last sample on the {args.step * 1e3:g} ms grid)"
    )
    for name in shown:
        r = result[name]
        print(
            f"{name:<13} {r['end_time']:9.4f} {r['path_deviation']:13.4g} "
            f"{r['orientation_deviation']:18.4g} {r.get('limits', '-'):>12}"
        )
    for name in shown:
        r = result[name]
        if "t_acc" not in r:
            continue
        how = "auto, within the hard limits" if r.get("t_acc_auto") else "fixed"
        cost = "zero delay" if r.get("delay", 0.0) == 0.0 else f"delay {r['delay']:.3f} s left"
        held = "within every hard limit" if r.get("limits_ok") else (
            f"over the hard limits ({r.get('limits')})")  # fmt: skip
        print(f"{name}: t_acc = {r['t_acc']:.3f} s ({how}): {cost}, {held}")
    later = [n for n, v in _REGISTRY.items() if not v.offline and n not in shown]
    print("not computed offline (zts run runs them): " + ", ".join(later))


def run(args: argparse.Namespace) -> int:
    """Shape the move, compare the variants, print (table or JSON), optionally plot."""
    t_acc_arg = _parse_t_acc(args.t_acc)
    for name, value in (
        ("vmax", args.vmax),
        ("amax", args.amax),
        ("jmax", args.jmax),
        ("hard-vmax", args.vmax if args.hard_vmax is None else args.hard_vmax),
        ("hard-amax", args.amax if args.hard_amax is None else args.hard_amax),
    ):
        finite_positive(value, name, CliError)  # also where the profile ignores it
    if args.plot is not None:
        check_out_file("--plot", args.plot, ".png")
        check_out_file("--plot", _fig3_path(args.plot), ".png")
    from modelica_like_models.robot import Q0, build_model, rigid_inverse_dynamics
    from zts_fmu.blocks.t_acc import largest_t_acc
    from zts_fmu.blocks.ztd import check_t_acc
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.limits import CommandMap, path_joint_map

    h, path, profile = _move(args)
    shaper, info = shaper_from_args(args)
    if (profile.duration + shaper.duration) / h > MAX_SAMPLES:  # before any array is made
        raise CliError(
            f"the shaper lasts t_n = {shaper.duration:.6g} s: with the {profile.duration:.6g} s "
            f"move at --step {args.step!r} s that is more than {MAX_SAMPLES:g} steps "
            "(raise --freq or --step)"
        )
    if args.map is not None:  # a bad map file is refused before any work
        from zts_fmu.modes.mode_map import ModeMap, ModeMapError

        try:
            ModeMap.load(args.map)
        except ModeMapError as exc:
            raise CliError(f"--map: {exc}") from None
    if t_acc_arg != "auto":
        # eq. 11 generalised: 0 <= t_acc < T, a delay max(0, t_n - t_acc) below t_n
        check_t_acc(t_acc_arg, shaper.duration, profile.duration, allow_delay=True)
    kin = Kinematics(build_model(), "tcp")
    q_start = kin.ik(path.positions([0.0])[0], path.rotations([0.0])[0], Q0)
    limits = _hard_limits(args, kin.nq)
    inverse_dynamics = rigid_inverse_dynamics(kin.model)
    sent = CommandMap(path, path_joint_map(path, kin, q_start), inverse_dynamics)
    auto = None
    if t_acc_arg == "auto":
        auto = largest_t_acc(profile, shaper, h, limits, sent=sent)
        if not auto.limits_ok:
            raise CliError(auto.message)
        t_acc = auto.t_acc
        print(
            f"auto t_acc = {t_acc:.6f} s: {auto.message} (the continuous end T - t_acc + t_n; "
            f"the table's end is the last sample of the command on the {h * 1e3:g} ms grid)",
            file=sys.stderr,
        )
    else:
        t_acc = t_acc_arg
    variants, arcs, used, skipped = _offline_commands(path, profile, shaper, t_acc, h, kin, q_start)
    for name, why in skipped.items():
        print(f"{name}: not computed: {why}", file=sys.stderr)
    reports = _limit_reports(variants, h, limits, inverse_dynamics)
    result: dict[str, Any] = {}
    for name in variants:
        # every peak against its hard limit: path speed and acceleration, per-joint
        # speed, acceleration and rigid-body torque (zts_fmu.motion.limits.LimitReport)
        result[name] = {**variants[name].to_dict(), **reports[name].to_dict()}
        if name in used:
            fixed = getattr(_REGISTRY[name], "fixed_t_acc", None)
            ta = arcs[name].t_acc
            result[name].update(
                t_acc=ta,
                delay=max(0.0, used[name].duration - ta),
                t_acc_auto=fixed is None and t_acc_arg == "auto",
            )
    shown = list(variants)
    if args.map is not None:
        result.update(_map_variants(args, path, profile, h, kin, q_start, t_acc, t_acc_arg,
                                    limits, sent))  # fmt: skip
        shown += ["ztd_robust", "ztd_scheduled"]
    result["t_acc"] = t_acc
    result["delay"] = max(0.0, shaper.duration - t_acc)
    result["hard_limits"] = limits.to_dict()
    if auto is not None:
        result["t_acc_auto"] = auto.to_dict()
    result["shaper"] = info
    result["T"] = profile.duration
    if args.plot is not None:
        fig3 = _fig3_path(args.plot)
        with replace_atomically(args.plot) as tmp1, replace_atomically(fig3) as tmp3:
            shape_figures(tmp1, tmp3, path, variants, profile, arcs)
        print(f"wrote {args.plot}, {fig3}", file=sys.stderr)
    if args.json:
        print(strict_json.dumps(result))
    else:
        _print_table(args, path, profile, shaper, info, t_acc, result, shown)
    return 0
