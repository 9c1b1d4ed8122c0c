"""Size bounds of a run, checked from the scenario alone before anything is computed.

A run records every step of every variant, and the shaped profiles are tabulated over the
whole move: a duration of 1e12 s, a shaper for 1e-9 Hz or a path speed of 1e-9 m/s would
end in a memory error deep in a worker. Each check here uses a lower bound of the quantity
(the move is never shorter than its straight-line length at v_max, a positive shaper is
never shorter than half the period of its highest design frequency), so a run that fits
is never refused.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

__all__ = ["MAX_RUN_STEPS", "run_size_problem", "move_problem"]

MAX_RUN_STEPS = 1_000_000
"""Most steps of one variant (1000 s at 1 ms), with or without CAN. A run streams its
recorded traces and CAN frames to files while it goes (cosim.engine.traces) and reads them back
in blocks, so what it holds hardly grows with its length (measured, the ztd variant alone
with the figures, peak resident memory: 204 MB at 60 s, 238 MB at 300 s, 280 MB at 600 s
without CAN; 197 MB at 5 s, 212 MB at 60 s with CAN; benchmarks/bench_memory.py). What
grows is on disk: about 0.4 kB a step of trace files per variant while it runs (plus the
frames with CAN), and the MCAP log (0.024 MB per simulated second of a variant without CAN,
0.38 MB with CAN). The bound keeps those and the run's time within reason."""


def _steps(seconds: float, h: float) -> float:
    return seconds / h


def _path_length_lower_bound(path: Mapping[str, Any]) -> float:
    pts = [path["start"], *path["via"], path["end"]]
    return sum(math.dist(a, b) for a, b in zip(pts[:-1], pts[1:], strict=True))


def _move_time_bounds(length: float, prof: Mapping[str, Any]) -> dict[str, float]:
    # Every run plans a jerk-limited move as well, so each limit bounds the time: no
    # rest-to-rest move covers `length` faster than at v_max, than bang-bang acceleration
    # (T = 2 sqrt(L / a), the rigid bound) or bang-bang jerk (L = j T^3 / 32).
    return {
        "profile.v_max": length / prof["v_max"],
        "profile.a_max": 2.0 * math.sqrt(length / prof["a_max"]),
        "profile.j_max": (32.0 * length / prof["j_max"]) ** (1.0 / 3.0),
    }


def _move_time_lower_bound(length: float, prof: Mapping[str, Any]) -> float:
    return max(_move_time_bounds(length, prof).values())


def _shaper_time_lower_bound(sh: Mapping[str, Any]) -> float:
    kind = sh["kind"]
    if kind == "paper":
        return 0.0
    if kind == "custom":
        return max(sh["times"], default=0.0)
    # A shaper with positive impulses that cancels a mode of frequency f needs at least
    # half its damped period (ZV, the shortest, has t_n = 1 / (2 f_d)); SI and EI cover a
    # band and are longer than ZV at its upper edge.
    f = sh["band"][1] if kind == "si" else sh["freq"]
    return 0.5 / f


def run_size_problem(vals: Mapping[str, Mapping[str, Any]]) -> str | None:
    """A message naming the key that makes the run too large, or None if it fits."""
    h = vals["scenario"]["step"]
    limit = f"more than {MAX_RUN_STEPS} steps of {h:g} s (the bound of one run)"
    n = _steps(vals["scenario"]["duration"], h)
    if n > MAX_RUN_STEPS:
        return f"scenario.duration = {vals['scenario']['duration']!r} s is {n:.3g} steps, {limit}"
    t_n = _shaper_time_lower_bound(vals["shaper"])
    if _steps(t_n, h) > MAX_RUN_STEPS:
        key = "shaper.band" if vals["shaper"]["kind"] == "si" else "shaper.freq"
        if vals["shaper"]["kind"] == "custom":
            key = "shaper.times"
        return f"{key}: the shaper lasts at least {t_n:.3g} s, {limit}"
    prof = vals["profile"]
    length = _path_length_lower_bound(vals["path"])
    bounds = _move_time_bounds(length, prof)
    key, t_move = max(bounds.items(), key=lambda kv: kv[1])
    if _steps(t_move, h) > MAX_RUN_STEPS:
        return (
            f"{key} = {prof[key.split('.')[1]]!r}: the {length:.3g} m move takes at least "
            f"{t_move:.3g} s, {limit}"
        )
    program = vals["program"]
    if program["run"]:
        pts = program["points"]
        t_prog = sum(program["dwell"]) + sum(
            _move_time_lower_bound(math.dist(a, b), prof)
            for a, b in zip(pts[:-1], pts[1:], strict=True)
        )
        if _steps(t_prog, h) > MAX_RUN_STEPS:
            return f"program: its moves and dwells take at least {t_prog:.3g} s, {limit}"
    return None


_PROFILE_KINDS = {"jerk_limited": "jerk"}


def _profiles(length: float, prof: Mapping[str, Any]) -> list[Any]:
    """The scenario's profile and the jerk-limited one over ``length`` (as setup builds them)."""
    from zts_fmu.motion.profiles import JerkLimitedProfile, make_profile

    kind = _PROFILE_KINDS.get(prof["kind"], prof["kind"])
    planned = make_profile(kind, length, prof["v_max"], prof["a_max"], prof["j_max"])
    return [planned, JerkLimitedProfile(length, prof["v_max"], prof["a_max"], prof["j_max"])]


def _path_length(path: Mapping[str, Any]) -> float:
    """The arc length [m] of the scenario's path (zts_fmu.motion.paths, as setup builds it)."""
    import numpy as np

    from zts_fmu.motion.paths import ArcPath, LinePath, PolylinePath

    a, b, via, eye = path["start"], path["end"], path["via"], np.eye(3)
    if path["kind"] == "line":
        return LinePath(a, b, eye, eye).length
    if path["kind"] == "arc":
        return ArcPath(a, via[0], b, eye, eye).length
    return PolylinePath([a, *via, b], path["radius"], eye, eye).length


def move_problem(vals: Mapping[str, Mapping[str, Any]]) -> str | None:
    """A message naming the key that makes the move impossible, or None.

    Builds what the run would build first from these keys alone (the path, the planned
    and the jerk-limited profiles of the line and of every program move: milliseconds) and
    checks a fixed ``ztd.t_acc`` against each move's duration T (0 <= t_acc < T, paper
    eq. 11), so a bad value is refused before the first variant runs, not minutes into it.
    """
    from zts_fmu.errors import ZtsError

    try:
        length = _path_length(vals["path"])
    except ZtsError as exc:
        return f"path ({vals['path']['kind']}): {exc}"
    moves = [("the line", length)]
    program = vals["program"]
    if program["run"]:
        pts = program["points"]
        moves += [
            (f"program move {k + 1}", math.dist(a, b))
            for k, (a, b) in enumerate(zip(pts[:-1], pts[1:], strict=True))
        ]
    t_acc = vals["ztd"]["t_acc"]
    for what, dist in moves:
        if dist <= 1e-9:
            return f"program.points: {what} has zero length (two equal points in a row)"
        try:
            profiles = _profiles(dist, vals["profile"])
        except (ZtsError, ValueError, RuntimeError, ArithmeticError) as exc:
            prof = vals["profile"]
            return (
                f"profile (kind {prof['kind']!r}, v_max = {prof['v_max']!r}, a_max = "
                f"{prof['a_max']!r}, j_max = {prof['j_max']!r}): no profile for {what} "
                f"({dist:.4g} m): {' '.join(str(exc).split())}"
            )
        T = profiles[0].duration
        if not (math.isfinite(T) and T > 0):
            return f"profile: {what} ({dist:.4g} m) has no finite duration (T = {T!r} s)"
        if t_acc != "auto" and not t_acc < T:
            return (
                f"ztd.t_acc = {t_acc!r} s must satisfy 0 <= t_acc < T, with T = {T:.4g} s the "
                f"unshaped duration of {what} ({dist:.4g} m at the [profile] limits)"
            )
    return None
