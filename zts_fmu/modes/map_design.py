"""Designs from a mode map along a path: the robust fixed shaper and the scheduled one.

Both read the map at ``knots`` points along the path (``path_band``): the mode of the
TCP's own vibration along the axis that carries most of it, weighted by amplitude
(``tcp_axis_weights``: the path's direction component times the map's TCP vibration
amplitude along that axis), else the mode of the joint that carries most of the motion.
Knots whose map neighbours lack a mode (an identification that found none) are answered
from the neighbours that have one if those carry at least ``MIN_WEIGHT`` of the weight,
else interpolated in S between the answered knots, provided at least half answered.

- robust: the shortest of ZV, ZVD and EI (each at the frequency and damping of the crossed
  band that minimise its worst V, paper eq. 7) whose residual vibration is at most the
  target at every crossed (f, zeta);
- scheduled: ZV at the mode of the path's end (where the residual vibration is measured)
  with the impulse times following the local mode, r_j = f_d,end / f_d(S_j)
  (docs/ztd-scheduled.md); where the other axes' TCP modes carry SECOND_SHARE or more of
  the followed one's weight at the end together (``secondary_mode``: a diagonal), times a ZV
  at their weighted mean mode (the amplitude weighting of
  zts_fmu.modes.identification.tcp_mode_design: a mode that moves the TCP is shaped). Where the
  robust shaper or the shortest ZV that meets the target over the band (``shortest_zv``) is
  shorter than that base's longest delay t_N max r and leaves V <= target at those other
  modes too, the scheduled design runs the shorter of them under the constant schedule
  r = 1 instead (``scheduled_choice``); where the schedule is
  constant anyway (the mode rises toward the end, or stays) the ZV is at the map's own
  mode at the end, not its smoothed fit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.blocks.scheduling import TimeSchedule, schedule_from_modes
from zts_fmu.errors import ZtsError
from zts_fmu.modes.mode_map import ModeMap, ModeMapError
from zts_fmu.shaping.design import ei, zv, zvd
from zts_fmu.shaping.shaper import Shaper

if TYPE_CHECKING:
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.paths import Path

__all__ = ["MapDesign", "map_design", "path_band", "robust_shaper", "tcp_axis_weights",
           "secondary_mode", "scheduled_choice", "shortest_zv", "SECOND_SHARE",
           "MIN_WEIGHT", "KNOTS", "AXIS_SHARE"]

KNOTS = 21
AXIS_SHARE = 0.1  # TCP axes weighted below this share of the largest are not followed
# the other axes' modes are shaped too where together they carry this share of the followed
# one's weight; chosen on the shipped pose set: 20 % on its diagonal (1 mm 1.765 -> 1.722 s),
# 8 % on its long move (shaping that z mode: 1 mm 2.789 -> 2.806 s, 0.1 mm 3.35 -> 3.11 s)
SECOND_SHARE = 0.1
MIN_WEIGHT = 0.5  # a knot's map neighbours with a mode must carry half the weight
DEFAULT_TARGET = 0.05  # residual vibration target of the robust design (5 %)


@dataclass(frozen=True)
class MapDesign:
    """What a mode map gives one path: the band crossed and the two designs.

    source : which mode was followed ("tcp_y (21/21 knots)", "joint_1 (...)")
    sigma, freq_hz, zeta : the mode at the knots along the path
    robust : Shaper, worst_residual : its largest V over the crossed modes
    scheduled : Shaper (the base), schedule : TimeSchedule
    local : Shaper, the scheduled base held fixed (ZV at the path end's mode)
    nominal : Shaper, a fixed shaper for comparison (ZV at a reference position's mode,
        default ``local``)
    secondary : the other TCP modes the scheduled base shapes too (``secondary_mode``)
    base : "followed" (``scheduled`` is the ZV at the end's mode, times following the mode),
        "robust" (``scheduled`` is ``robust``) or "shortest_zv" (the ``shortest_zv``), both
        under the constant schedule r = 1 (``scheduled_choice``)
    """

    source: str
    sigma: np.ndarray
    freq_hz: np.ndarray
    zeta: np.ndarray
    robust: Shaper
    worst_residual: float
    scheduled: Shaper
    schedule: TimeSchedule
    local: Shaper | None = None
    nominal: Shaper | None = None
    secondary: dict | None = None
    base: str = "followed"

    def __post_init__(self) -> None:
        if self.local is None:
            object.__setattr__(self, "local", self.scheduled)
        if self.nominal is None:
            object.__setattr__(self, "nominal", self.local)

    @property
    def mode_change_pct(self) -> float:
        return float(100.0 * (self.freq_hz.max() - self.freq_hz.min()) / self.freq_hz.max())

    def to_dict(self) -> dict:
        return {
            "mode": self.source,
            "freq_hz_range": [float(self.freq_hz.min()), float(self.freq_hz.max())],
            "zeta_range": [float(self.zeta.min()), float(self.zeta.max())],
            "mode_change_pct": self.mode_change_pct,
            "robust": self.robust.to_dict() | {"worst_residual": self.worst_residual},
            "scheduled": self.scheduled.to_dict()
            | {"ratio_range": [min(self.schedule.ratio), max(self.schedule.ratio)],
               "secondary": self.secondary, "base": self.base},
        }


def _dominant_joints(kinematics, path, q_start) -> list[int]:
    """Joints that carry at least 10 % of the TCP motion along the path, most first."""
    p_mid, r_mid = path.pose(0.5)
    q_mid = kinematics.ik(p_mid, r_mid, q_start)
    J = kinematics.jacobian(q_mid)[:3]
    dp = path.pose(1.0)[0] - path.pose(0.0)[0]
    qd = np.linalg.lstsq(J, dp, rcond=None)[0]
    share = np.linalg.norm(J, axis=0) * np.abs(qd)
    return [int(j) + 1 for j in np.argsort(-share) if share[j] >= 0.1 * share.max()]


def tcp_axis_weights(mode_map: ModeMap, path: Path) -> dict[str, float]:
    """How much each axis's TCP mode carries the vibration a move along ``path`` leaves.

    w_a = |d_a| a_a: d the unit direction from the path's start to its end, a_a the map's
    TCP vibration amplitude along a after a move along a, at the path's end (where the
    residual vibration is measured). A map without amplitudes (or without one there for
    every axis) weights by |d_a| alone.
    """
    dp = path.pose(1.0)[0] - path.pose(0.0)[0]
    d = np.abs(dp) / (np.linalg.norm(dp) or 1.0)
    end = path.pose(1.0)[0]
    amp = np.full(3, np.nan)
    if mode_map.tcp_amplitude_m is not None:
        for i, a in enumerate("xyz"):
            try:
                amp[i] = mode_map.tcp_amplitude_at(end, a, min_weight=MIN_WEIGHT)
            except ModeMapError:
                pass
    # an axis without an amplitude there counts with the median of the others (none: 1)
    known = amp[np.isfinite(amp)]
    amp[~np.isfinite(amp)] = float(np.median(known)) if known.size else 1.0
    return {a: float(d[i] * amp[i]) for i, a in enumerate("xyz")}


def secondary_mode(mode_map: ModeMap, path: Path, followed: str) -> dict[str, Any] | None:
    """The TCP modes of the other axes at the path's end as one group, where together they
    carry at least SECOND_SHARE of the followed axis's weight (``tcp_axis_weights``): the
    weighted mean damped frequency and damping, and their share (None: none, or less)."""
    if mode_map.tcp_freq_hz is None:
        return None
    w = tcp_axis_weights(mode_map, path)
    end = path.pose(1.0)[0]
    rows = []
    for a in "xyz":
        if a == followed or w[a] <= 0.0:
            continue
        try:
            f, z = mode_map.tcp_mode_at(end, a, min_weight=MIN_WEIGHT)
        except ModeMapError:
            continue
        rows.append((f * np.sqrt(1.0 - z * z), z, w[a], a))
    ws = np.array([r[2] for r in rows])
    if not rows or ws.sum() < SECOND_SHARE * w[followed]:
        return None
    fd = float(np.dot(ws, [r[0] for r in rows]) / ws.sum())
    z = float(np.dot(ws, [r[1] for r in rows]) / ws.sum())
    return {"axes": [r[3] for r in rows], "freq_hz": float(fd / np.sqrt(1.0 - z * z)), "zeta": z,
            "weight_share": float(ws.sum() / w[followed])}  # fmt: skip


def path_band(
    mode_map: ModeMap,
    path: Path,
    kinematics: Kinematics | None = None,
    q_start: ArrayLike | None = None,
    knots: int = KNOTS,
) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
    """(source, sigma, f [Hz], zeta) of the mode the path leaves behind (module doc).

    Raises
    ------
    ModeMapError
        The map answers at fewer than half of the knots for every candidate mode (or the
        path leaves the map's box).
    """
    sig = np.linspace(0.0, 1.0, int(knots))

    def along(query):
        f = np.full(sig.size, np.nan)
        z = np.full(sig.size, np.nan)
        for i, s_ in enumerate(sig):
            try:
                f[i], z[i] = query(path.pose(float(s_))[0])
            except ModeMapError:
                pass
        ok = np.isfinite(f)
        if ok.sum() < max(2, sig.size // 2):
            return None
        return np.interp(sig, sig[ok], f[ok]), np.interp(sig, sig[ok], z[ok]), int(ok.sum())

    if mode_map.tcp_freq_hz is not None:
        weights = tcp_axis_weights(mode_map, path)
        top = max(weights.values())
        for axis in sorted(weights, key=lambda a: -weights[a]):
            if weights[axis] < AXIS_SHARE * top:
                break
            got = along(lambda p, a=axis: mode_map.tcp_mode_at(p, a, min_weight=MIN_WEIGHT))
            if got is not None:
                return f"tcp_{axis} ({got[2]}/{sig.size} knots)", sig, got[0], got[1]
    joints = (
        _dominant_joints(kinematics, path, q_start)
        if kinematics is not None and q_start is not None
        else list(range(1, mode_map.n_joints + 1))
    )
    for joint in joints:
        got = along(lambda p, j=joint: mode_map.mode_at(p, j, min_weight=MIN_WEIGHT))
        if got is not None:
            return f"joint_{joint} ({got[2]}/{sig.size} knots)", sig, got[0], got[1]
    raise ModeMapError(
        f"the mode map answers at fewer than half of the {sig.size} points along the path "
        f"(from {path.pose(0.0)[0].tolist()} to {path.pose(1.0)[0].tolist()}) for the TCP "
        "and every moving joint"
    )


def robust_shaper(
    f: ArrayLike, z: ArrayLike, target: float = DEFAULT_TARGET
) -> tuple[Shaper, float]:
    """The shortest of ZV, ZVD, EI whose V <= target at every crossed (f, zeta) (module doc).

    Returns (shaper, worst V over the crossed modes); when no family meets the target, the
    one with the smallest worst V.
    """
    from zts_fmu.shaping.analysis import residual_vibration

    f = np.asarray(f, dtype=float)
    z = np.asarray(z, dtype=float)
    if not (0.0 < target < 1.0):
        raise ZtsError(f"residual target {target!r}: it must be in (0, 1)")
    best = None
    fs = np.linspace(f.min(), f.max(), 25) if np.ptp(f) > 0 else f[:1]
    zs = np.unique(np.round([z.min(), float(np.median(z)), z.max()], 6))
    for make in (zv, zvd, ei):
        for fd in fs:
            for zd in zs:
                sh = make(float(fd), float(zd))
                worst = float(np.max(residual_vibration(sh, f, z)))
                key = (worst > target, sh.duration if worst <= target else worst)
                if best is None or key < best[0]:
                    best = (key, sh, worst)
        assert best is not None  # every family makes at least one shaper
        if best[2] <= target:
            break  # the families are in order of duration: a shorter family met it
    assert best is not None
    return best[1], best[2]


def shortest_zv(
    f: ArrayLike, z: ArrayLike, target: float = DEFAULT_TARGET, top: float = 1.5
) -> tuple[Shaper, float] | None:
    """(shaper, its worst V) of the shortest ZV whose V <= target at every crossed
    (f, zeta): design frequency free in [min f, top max f] (not only inside the band as in
    ``robust_shaper``), damping the band's smallest, median or largest; None if no ZV
    meets the target.

    A grid of 200 design frequencies, then the edge between the last that meets the target
    and the next (which misses it) by root finding (scipy brentq, 1e-9 Hz), taken 1e-8 Hz
    on the side that meets it: the worst V over the band is continuous in the design
    frequency.
    """
    from scipy.optimize import brentq

    from zts_fmu.shaping.analysis import residual_vibration

    f = np.asarray(f, dtype=float)
    z = np.asarray(z, dtype=float)

    def excess(fd: float, zd: float) -> float:
        return float(np.max(residual_vibration(zv(fd, zd), f, z))) - target

    best: tuple[Shaper, float] | None = None
    grid = np.linspace(f.min(), top * f.max(), 200)
    for zd in np.unique(np.round([z.min(), float(np.median(z)), z.max()], 6)):
        ok = [excess(float(fd), float(zd)) <= 0.0 for fd in grid]
        if not any(ok):
            continue
        i = max(j for j, v in enumerate(ok) if v)
        fd = float(grid[i])
        if i + 1 < grid.size:
            root = brentq(excess, fd, float(grid[i + 1]), args=(float(zd),), xtol=1e-9)
            if excess(root - 1e-8, float(zd)) <= 0.0:
                fd = root - 1e-8
        sh = zv(fd, float(zd))
        if best is None or sh.duration < best[0].duration:
            best = (sh, excess(fd, float(zd)) + target)
    return best


def map_design(
    mode_map: ModeMap, path: Path, kinematics: Kinematics | None = None,
    q_start: ArrayLike | None = None, *, target: float = DEFAULT_TARGET,
    knots: int = KNOTS, nominal: Shaper | None = None,
) -> MapDesign:  # fmt: skip
    """The robust and the scheduled design for ``path`` from ``mode_map`` (module doc).

    nominal : a fixed shaper the caller compares with (MapDesign.nominal)
    """
    source, sig, f, z = path_band(mode_map, path, kinematics, q_start, knots)
    robust, worst = robust_shaper(f, z, target)
    schedule, f_ref, z_ref = schedule_from_modes(sig, f, z)
    local = zv(float(f[-1]), float(z[-1]))  # the map's own mode at the end, fixed
    if min(schedule.ratio) == max(schedule.ratio) == 1.0:
        # a constant schedule (the mode rises toward the end, or stays): the smoothing only
        # serves the schedule's slope, so the base is ZV at the map's own end mode
        f_ref, z_ref = float(f[-1]), float(z[-1])
    base = zv(f_ref, z_ref)
    second = secondary_mode(mode_map, path, source[4]) if source.startswith("tcp_") else None
    if second is not None:
        from zts_fmu.modes.identification import shaper_product

        base = shaper_product([base, zv(second["freq_hz"], second["zeta"])])
    short = shortest_zv(f, z, target)
    choice = scheduled_choice(base, schedule, robust, worst, second, target, short)
    if choice == "robust":
        base, schedule = robust, TimeSchedule((0.0, 1.0), (1.0, 1.0))
    elif choice == "shortest_zv" and short is not None:
        base, schedule = short[0], TimeSchedule((0.0, 1.0), (1.0, 1.0))
    return MapDesign(source, sig, f, z, robust, worst, base, schedule, local, nominal,
                     second, choice)  # fmt: skip


def scheduled_choice(
    base: Shaper, schedule: TimeSchedule, robust: Shaper, worst: float,
    second: dict[str, Any] | None, target: float = DEFAULT_TARGET,
    short: tuple[Shaper, float] | None = None,
) -> str:  # fmt: skip
    """Which base the scheduled design runs (docs/ztd-scheduled.md, "The base"): "followed"
    (the ZV at the end's mode, times following the mode), or under the constant schedule
    r = 1 "robust" (the robust shaper, worst V ``worst``) or "shortest_zv" (``short``: the
    ``shortest_zv`` and its worst V).

    The followed base leaves no residual at the end's mode (where the residual vibration is
    measured: r = 1 there) and follows the mode where it falls toward the end; the other two
    meet the target (V, paper eq. 7) at every crossed mode. At honoured limits without
    headroom (t_acc about 0) a command ends its delay t_N max r after the planned move, so
    of the bases that meet the target the shortest settles first. A fixed base is taken
    only if it is shorter than t_N max r, meets the target over the band and, where the
    followed base shapes the other axes' modes too (``secondary_mode``), leaves
    V <= target at their mode as well; of two such the shorter (a tie keeps "robust"), and
    a tie with the followed base keeps "followed".
    """
    from zts_fmu.shaping.analysis import residual_vibration

    def qualifies(sh: Shaper | None, v: float) -> bool:
        if sh is None or v > target or sh.duration >= base.duration * schedule.max_ratio:
            return False
        return second is None or float(
            residual_vibration(sh, second["freq_hz"], second["zeta"])) <= target

    fixed = []
    if qualifies(robust, worst):
        fixed.append((robust.duration, 0, "robust"))
    if short is not None and qualifies(short[0], short[1]):
        fixed.append((short[0].duration, 1, "shortest_zv"))
    return min(fixed)[2] if fixed else "followed"

