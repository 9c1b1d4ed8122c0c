"""zts poses: the shipped pose set, every variant at honoured hard limits, settle statistics.

    zts poses [SCENARIO.toml] [--out DIR] [--map MAP.json] [--pose NAME ...] [--json]

For each pose of the set (cosim/scenarios/poses.toml: seven lines over the workspace and a
long move whose mode changes by more than 25 %) and each variant, the command S(t) along
the tool-down line is made, its hard limits checked (path speed and acceleration from the
scenario's programmed profile, joint speed and acceleration from the robot file, rigid
inverse-dynamics torque; all on the joint setpoints sent, the TCP by forward kinematics,
cosim.experiment.wiring), the flexible robot (python plant, 1 kHz) follows it, and the true
TCP's settle time into 1 mm and 0.1 mm of the end point is measured from the move's start.

Every pose runs through the machinery of ``zts run`` (cosim.experiment.setup,
cosim.experiment.schedule, the variant registry cosim.experiment.variants): the scenario with its
path set to the pose's line, every variant of ``scenario.variants`` (the unshaped run first where
a design needs it, as in a run), then the mode-map variants: ``ztd_zv`` (ZV at the map's
base-joint mode at the scenario's line end: the fixed shaper of the reference figures),
``ztd_local_zv`` (ZV at the map's mode at this line's end, fixed), ``ztd_robust`` (the shortest of
ZV, ZVD, EI whose residual vibration is <= the target at every pose the path crosses) and
``ztd_scheduled`` (impulse times following the local mode, docs/ztd-scheduled.md), each
at the largest t_acc whose command keeps every limit. Settle times are those of the
noise-free TCP (settle_true_s, settle_01mm_true_s of cosim.experiment.metrics). A variant that fails
on a pose (its design raises) is recorded there with its reason ("error"; settle None,
limits_ok false, the pose named in "failed_poses") and the other variants still run. The
mode map is built once (``zts modes map --simulate`` over the set's box) unless --map gives
one; ``--pose`` runs only the named poses.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tomllib
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from cosim.commands.common import CliError, check_out_dir, replace_atomically
from cosim.output import strict_json

if TYPE_CHECKING:
    from cosim.experiment.scenario import Scenario
    from cosim.experiment.setup import Setup
    from cosim.experiment.wiring import VariantRun
    from zts_fmu.modes.mode_map import ModeMap
    from zts_fmu.shaping.shaper import Shaper

__all__ = ["register", "run", "load_pose_set", "pose_scenario", "pose_setup", "run_pose",
           "pose_variants", "POSE_VARIANTS"]

POSE_SET = os.path.join(os.path.dirname(__file__), "..", "scenarios", "poses.toml")
RECORD_S = 2.5  # simulated time after the command ends [s]
SCHEDULE_KNOTS = 21


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "poses",
        help="run the shipped pose set: settle median/p95 per variant at honoured limits",
        description="Run the shipped pose set with the scenario's variants plus ztd_robust "
        "and ztd_scheduled, all at honoured hard limits; report settle statistics.",
    )
    p.add_argument("scenario", nargs="?", metavar="SCENARIO.toml",
                   help="scenario: step, profile, shaper (default: the built-in one)")  # fmt: skip
    p.add_argument("--out", metavar="DIR", help="write poses.json (and the map) into DIR")
    p.add_argument("--map", metavar="MAP.json", help="use this mode map instead of building one")
    p.add_argument("--pose", action="append", metavar="NAME",
                   help="run only this pose of the set (repeatable; default: all)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def load_pose_set(path: str = POSE_SET) -> dict[str, Any]:
    """The pose set: {"map": {...}, "poses": [(name, start, end), ...]}."""
    import numpy as np

    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    poses = []
    for i, p in enumerate(data.get("pose", [])):
        try:
            start = np.array(p["start"], dtype=float).reshape(3)
            end = np.array(p["end"], dtype=float).reshape(3)
            poses.append((str(p["name"]), start, end))
        except (KeyError, ValueError, TypeError) as exc:
            raise CliError(f"pose set {path!r}: pose {i} is malformed ({exc!r})") from None
    if not poses:
        raise CliError(f"pose set {path!r} has no [[pose]]")
    return {"map": data.get("map", {}), "poses": poses}


POSE_VARIANTS = ("ztd_zv", "ztd_local_zv", "ztd_robust", "ztd_scheduled")
"""The mode-map variants every pose runs besides the scenario's (cosim.experiment.variants)."""
MAX_DELAY_S = 0.5  # record room for a shaped move's delay beyond the planned T [s]


def pose_variants(sc: Scenario) -> list[str]:
    """The scenario's variants, then the mode-map ones (each once, in that order)."""
    from cosim.experiment.setup import settings_of

    names = [v for v in settings_of(sc).run.variants if v not in POSE_VARIANTS]
    return names + list(POSE_VARIANTS)


def pose_scenario(sc: Scenario, start: Sequence[float], end: Sequence[float]) -> Scenario:
    """The scenario on one line of the set: its path, a record long enough for the move.

    The record is the planned move T, room for a delay (MAX_DELAY_S) and RECORD_S after
    it; the program is not run. A scenario whose shaper is ``map`` runs the pose set's
    map instead (its robust design is the scenario's shaper, set in ``pose_setup``).
    """
    from cosim.experiment.setup import settings_of
    from zts_fmu.motion.profiles import make_profile

    settings = settings_of(sc)
    p = settings.profile
    length = float(math.dist(start, end))
    prof = make_profile(p.profiles_kind, length, p.v_max, p.a_max, p.j_max)
    h = settings.run.step
    duration = math.ceil((prof.duration + MAX_DELAY_S + RECORD_S) / h) * h
    over = {"path.kind": "line", "path.start": [float(v) for v in start],
            "path.end": [float(v) for v in end], "path.via": [],
            "scenario.duration": duration, "program.run": False,
            "scenario.variants": ["unshaped"]}  # fmt: skip
    if settings.shaper.kind == "map":
        over["shaper.kind"] = "paper"  # replaced by the map's robust design
    return sc.replace(over)


def pose_setup(
    sc: Scenario,
    mode_map: ModeMap,
    start: Sequence[float],
    end: Sequence[float],
    *,
    nominal: Shaper | None = None,
    target: float = 0.05,
) -> Setup:
    """The run set-up (cosim.experiment.setup) of one pose with the mode map's designs along its
    line (and, for a scenario whose shaper is ``map``, the robust one as its shaper)."""
    import dataclasses

    from cosim.experiment.setup import build_setup, settings_of
    from zts_fmu.modes.map_design import map_design
    from zts_fmu.modes.mode_map import ModeMapError

    setup = build_setup(pose_scenario(sc, start, end))
    try:
        d = map_design(mode_map, setup.path, setup.kinematics, setup.q_start, target=target,
                       knots=SCHEDULE_KNOTS, nominal=nominal)  # fmt: skip
    except ModeMapError as exc:
        raise CliError(str(exc)) from None
    # nothing has run on the set-up yet: its cache is empty, whatever the shaper
    shaper = d.robust if settings_of(sc).shaper.kind == "map" else setup.shaper
    return dataclasses.replace(setup, mode_design=d, shaper=shaper)


def pose_results(setup: Setup, runs: Mapping[str, VariantRun]) -> dict[str, dict[str, Any]]:
    """Per variant of one pose's runs: settle (true TCP) to 1 mm and 0.1 mm and limits."""
    import numpy as np

    out = {}
    for name, r in runs.items():
        mt = r.metrics
        p_end = r.p_cmd[-1]
        after = r.t >= mt["move_end_s"] - 1e-12
        resid = float(np.max(np.linalg.norm(r.p_true[after] - p_end, axis=1)))
        out[name] = {"settle_s": mt["settle_true_s"], "settle01_s": mt["settle_01mm_true_s"],
                     "settle_measured_s": mt["settle_s"], "t_acc": mt.get("t_acc_s"),
                     "residual_after_command_mm": 1e3 * resid,
                     "limits_ok": bool(mt["limits_ok"]), "limit_ratio": mt["limit_ratio"],
                     "limits": mt["limits"], "peak_path_acc": mt.get("peak_path_acc"),
                     "failed": mt.get("failed"), "command_end_s": mt["move_end_s"],
                     "shaper": r.shaper}  # fmt: skip
    return out


def _each_on_its_own(setup, names, failed: dict) -> dict:
    """Run variants one by one (the unshaped run first, the designs from it); a variant
    that raises ZtsError is left out and its one-line reason kept in ``failed``."""
    from cosim.experiment.schedule import design_for
    from cosim.experiment.variants import VARIANTS
    from cosim.experiment.wiring import run_variant
    from zts_fmu.errors import ZtsError

    runs: dict = {}
    order = [n for n in names if n == "unshaped"] + [n for n in names if n != "unshaped"]
    if "unshaped" not in order and any(VARIANTS[n].needs_design for n in names):
        order.insert(0, "unshaped")
    for n in order:
        try:
            runs[n] = run_variant(setup, n, design_for(setup, n))
        except ZtsError as exc:
            failed[n] = str(exc)
    return runs


def run_pose(
    sc: Scenario,
    mode_map: ModeMap,
    start: Sequence[float],
    end: Sequence[float],
    names: Sequence[str],
    *,
    nominal: Shaper | None = None,
    target: float = 0.05,
    workers: int | None = None,
    progress: Callable[[str], object] | None = None,
) -> dict[str, Any]:
    """Every variant on one pose through the run machinery of ``zts run``
    (cosim.experiment.schedule).

    Returns {"info": the mode the path carries, "variants": {name: pose_results}}.
    """
    from cosim.experiment.schedule import execute, workers_for
    from zts_fmu.errors import ZtsError

    try:
        setup = pose_setup(sc, mode_map, start, end, nominal=nominal, target=target)
    except ZtsError as exc:
        raise CliError(str(exc)) from None
    failed: dict[str, str] = {}
    try:
        runs, _ = execute(setup, names, [], workers_for(workers), quiet=True)
    except ZtsError:
        # a variant (or the design it needs) failed on this pose: run each on its own, so
        # that one failure is recorded for it and the others are still measured
        runs = _each_on_its_own(setup, names, failed)
    d = setup.mode_design
    assert d is not None  # set by pose_setup
    info = d.to_dict()
    per = pose_results(setup, {n: runs[n] for n in names if n in runs})
    for n, why in failed.items():
        per[n] = {"settle_s": None, "settle01_s": None, "limits_ok": False, "error": why}
    per = {n: per[n] for n in names}
    if progress:
        for n in names:
            v = per[n]
            if "error" in v or v.get("failed"):
                progress(f"  {n:<20} failed: {v.get('error') or v['failed']}")
                continue
            ok = "ok" if v["limits_ok"] else "over"
            progress(f"  {n:<20} settles to 1 mm {_secs(v['settle_s'])}, 0.1 mm "
                     f"{_secs(v['settle01_s'])} (limits {ok})")  # fmt: skip
    return {"info": info, "variants": per}


def _secs(t: float | None) -> str:
    """A settle time as a person reads it: "at 1.784 s", or that the record does not show one."""
    return "not within the record" if t is None else f"at {t:.3f} s"


def _stats(values):
    import numpy as np

    vals = np.array([math.inf if v is None else v for v in values], dtype=float)
    if vals.size == 0:
        return None, None
    with np.errstate(invalid="ignore"):  # a pose that never settled counts as infinite
        med = float(np.median(vals))
        p95 = float(np.percentile(vals, 95))
    return (med if math.isfinite(med) else None), (p95 if math.isfinite(p95) else None)


def summarise(
    names: Sequence[str], per_pose: Mapping[str, dict[str, Any]]
) -> dict[str, dict[str, Any]]:
    variants = {}
    for v in per_pose[names[0]]["variants"]:
        st = [per_pose[n]["variants"][v]["settle_s"] for n in names]
        st01 = [per_pose[n]["variants"][v]["settle01_s"] for n in names]
        med, p95 = _stats(st)
        _, p95_01 = _stats(st01)
        variants[v] = {
            "settle_median_s": med,
            "settle_p95_s": p95,
            "settle01_median_s": _stats(st01)[0],
            "settle01_p95_s": p95_01,
            "limits_ok": all(per_pose[n]["variants"][v]["limits_ok"] for n in names),
            "per_pose": dict(zip(names, st, strict=True)),
            "per_pose01": dict(zip(names, st01, strict=True)),
        }
        failed = [n for n in names if "error" in per_pose[n]["variants"][v]
                  or per_pose[n]["variants"][v].get("failed")]  # fmt: skip
        if failed:
            variants[v]["failed_poses"] = failed  # never settled there: it failed to run
    return variants


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from cosim.experiment.mode_survey import check_against_linearised, check_poses, simulate_map
    from cosim.experiment.scenario import ScenarioError, load_scenario
    from cosim.experiment.setup import settings_of
    from zts_fmu.modes.mode_map import ModeMap, ModeMapError
    from zts_fmu.shaping.design import zv

    if args.out:
        check_out_dir("--out", args.out)
    try:
        sc = load_scenario(args.scenario)
    except (ScenarioError, OSError) as exc:
        raise CliError(str(exc)) from None
    pose_set = load_pose_set()
    cfg = pose_set["map"]
    if args.pose:
        known = [p[0] for p in pose_set["poses"]]
        bad = [n for n in args.pose if n not in known]
        if bad:
            raise CliError(f"--pose {bad[0]!r} is not a pose of the set ({', '.join(known)})")
        pose_set["poses"] = [p for p in pose_set["poses"] if p[0] in args.pose]
    try:
        if args.map:
            mm = ModeMap.load(args.map)
        else:
            _log("building the mode map over the pose set's box")
            mm, robot, kin = simulate_map(cfg["box"], int(cfg["grid"]), noise_m=cfg["noise_m"],
                                          seed=int(cfg["seed"]), progress=_log)  # fmt: skip
            mm.check = check_against_linearised(mm, robot, kin, check_poses(mm))
    except ModeMapError as exc:
        raise CliError(str(exc)) from None
    target = float(cfg.get("residual_target", 0.05))
    # the fixed shaper of the reference figures: ZV at the map's base-joint mode at the
    # scenario's line end
    try:
        f_nom, z_nom = mm.mode_at(np.asarray(settings_of(sc).path.end, dtype=float), 1)
    except ModeMapError as exc:
        raise CliError(f"the scenario's path end: {exc}") from None
    nominal = zv(f_nom, z_nom)
    variants = pose_variants(sc)
    names = [p[0] for p in pose_set["poses"]]
    per_pose = {}
    for name, start, end in pose_set["poses"]:
        _log(f"pose {name}: {len(variants)} variants")
        per_pose[name] = run_pose(sc, mm, start, end, variants, nominal=nominal, target=target,
                                  progress=_log)  # fmt: skip
    set_names = [n for n in names if n != "long"] or names
    result: dict[str, Any] = {
        "poses": names,
        "variants": summarise(set_names, per_pose),
        "long_move": {v: per_pose["long"]["variants"][v] for v in variants}
        if "long" in per_pose else None,
        "pose_info": {n: per_pose[n]["info"] for n in names},
        "nominal_mode": {"freq_hz": f_nom, "zeta": z_nom},
        "map_check": mm.check,
        "statistics_over": set_names,
    }  # fmt: skip
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with replace_atomically(os.path.join(args.out, "poses.json")) as tmp:
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write(strict_json.dumps(result | {"per_pose": per_pose}, indent=1))
        if not args.map:
            mm.save(os.path.join(args.out, "mode_map.json"))
    if args.json:
        print(strict_json.dumps(result))
    else:
        print(f"{'variant':20s} {'1 mm median':>11s} {'p95':>7s} {'0.1 mm p95':>10s} limits")
        for v, d in result["variants"].items():
            def fmt(x):
                return "  never" if x is None else f"{x:7.3f}"

            ok = "failed" if d.get("failed_poses") else ("ok" if d["limits_ok"] else "over")
            print(f"{v:20s} {fmt(d['settle_median_s']):>11s} {fmt(d['settle_p95_s'])} "
                  f"{fmt(d['settle01_p95_s']):>10s} {ok}")  # fmt: skip
    return 0
