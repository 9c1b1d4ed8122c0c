"""Settling metrics of a rest-to-rest move, measured on the TCP trace, and the rigid bound.

Definitions (t the sampled times, p the measured TCP positions, p_end the commanded end
point, t_end the move end: the last time the commanded TCP position changes):

- overshoot_mm: the largest distance |p - p_end| for t >= t_end (the peak error once the
  command is at rest, what a weld gun would hit); overshoot_y_mm and overshoot_z_mm the
  same for one coordinate (paper Fig. 11: z, Fig. 12: y);
- settle_s: the first time after which |p - p_end| stays below the tolerance (1 mm, paper
  IV-C: "settled when the residual vibration is less than 1 mm") until the end of the
  record; None if the trace does not settle with at least 0.25 s of record left;
- residual_mm: the largest |p - p_end| from half a second after the move end on (the
  vibration left once the first swings are over, about two periods of a 4.5 Hz mode);
- path_deviation_m: the largest distance of the commanded TCP positions from the
  geometric path (a point set or a callable distance).

settle_true_s, settle_01mm_s, settle_01mm_true_s: the same settle time on the noise-free
TCP (true) and into a 0.1 mm band; overshoot_past_mm: the largest excursion beyond the
target along the final direction of motion (what a weld gun overshoots), rebound_mm: the
largest distance short of it after the TCP first reached it (the swing back);
band_margin_mm: 1 mm minus the largest true error from the true settle (or the move end,
if later) on (how far a settled design stays from the band's edge: one that rides it is
fragile under noise and plant error); band_margin_01mm_mm the same for 0.1 mm.

rigid_band(L, v, a, tol) is the rigid robot's time into a band of tol around the end: the
time-optimal move ends decelerating at a, so it is within tol from T - sqrt(2 tol / a) on.

rigid_bound_s is the time-optimal move of a rigid robot along the same path under the same
path speed and acceleration limits (bang-bang acceleration, a trapezoid or triangle in
speed): the physical floor every settle time is compared with.

rigid_floor is that floor under every hard limit on any path: the rigid robot's
time-optimal move along the path (zts_fmu.motion.time_optimal: the TCP's speed and
acceleration vector, its normal part on arcs and blends included, and joint speed,
acceleration and rigid-body torque), its end and its time into each band. On a line where
the joint limits do not bind it is rigid_bound and rigid_band.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.checks import finite_positive
from zts_fmu.errors import ZtsError

if TYPE_CHECKING:
    from zts_fmu.motion.limits import HardLimits, InverseDynamics, JointMap
    from zts_fmu.motion.paths import Path

__all__ = [
    "MetricsError",
    "SETTLE_TOL_M",
    "RESIDUAL_AFTER_S",
    "MIN_HOLD_S",
    "move_end",
    "settle_time",
    "overshoot",
    "residual",
    "segment_distance",
    "polyline_deviation",
    "rigid_bound",
    "rigid_band",
    "rigid_floor",
    "move_metrics",
    "move_metrics_streamed",
    "FINE_TOL_M",
]

FINE_TOL_M = 1e-4  # the fine settle band: 0.1 mm

SETTLE_TOL_M = 1e-3  # paper IV-C: settled when the vibration is below 1 mm
RESIDUAL_AFTER_S = 0.5
MIN_HOLD_S = 0.25  # a settle time needs this much record inside the band after it


class MetricsError(ZtsError, ValueError):
    """Metric inputs are inconsistent (shapes, empty traces, bad limits)."""


def _trace(t: ArrayLike, p: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float).reshape(-1)
    p = np.asarray(p, dtype=float)
    if p.ndim == 1:
        p = p.reshape(-1, 1)
    if t.size == 0 or p.shape[0] != t.size:
        raise MetricsError(f"trace has {t.size} times and positions of shape {p.shape}")
    return t, p


def move_end(t: ArrayLike, p_cmd: ArrayLike, *, tol: float = 1e-12) -> float:
    """Time [s] from which the commanded positions p_cmd (m, d) no longer change."""
    t, p = _trace(t, p_cmd)
    moving = np.flatnonzero(np.max(np.abs(p - p[-1]), axis=1) > tol)
    if moving.size == 0:
        return float(t[0])
    i = int(moving[-1]) + 1
    return float(t[min(i, t.size - 1)])


def settle_time(
    t: ArrayLike,
    p: ArrayLike,
    p_end: ArrayLike,
    tol_m: float = SETTLE_TOL_M,
    min_hold_s: float = MIN_HOLD_S,
) -> float | None:
    """First time [s] after which |p - p_end| < tol_m for the rest of the record.

    None when the record does not show it: still outside at the end, or inside for less
    than ``min_hold_s`` before the record ends (a trough of a vibration is not settling).
    """
    t, p = _trace(t, p)
    err = np.linalg.norm(p - np.asarray(p_end, dtype=float), axis=1)
    out = np.flatnonzero(err >= tol_m)
    if out.size == 0:
        return float(t[0])
    i = int(out[-1]) + 1
    if i >= t.size or t[-1] - t[i] < min_hold_s:
        return None
    return float(t[i])


def overshoot(
    t: ArrayLike, p: ArrayLike, p_end: ArrayLike, t_end: float, axis: int | None = None
) -> float:
    """Largest |p - p_end| [m] (or of one coordinate) for t >= t_end."""
    t, p = _trace(t, p)
    d = p - np.asarray(p_end, dtype=float)
    d = d[t >= t_end - 1e-12]
    if d.shape[0] == 0:
        raise MetricsError(f"no samples at or after the move end {t_end} s")
    if axis is None:
        return float(np.max(np.linalg.norm(d, axis=1)))
    return float(np.max(np.abs(d[:, axis])))


def residual(
    t: ArrayLike, p: ArrayLike, p_end: ArrayLike, t_end: float, after_s: float = RESIDUAL_AFTER_S
) -> float | None:
    """Largest |p - p_end| [m] from t_end + after_s on (None if the record ends before)."""
    t, p = _trace(t, p)
    sel = t >= t_end + after_s - 1e-12
    if not np.any(sel):
        return None
    return float(np.max(np.linalg.norm(p[sel] - np.asarray(p_end, dtype=float), axis=1)))


def segment_distance(points: ArrayLike, a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """Distance [m] of each point (m, 3) from the segment a-b (closed form)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    a = np.asarray(a, dtype=float)
    ab = np.asarray(b, dtype=float) - a
    L2 = float(ab @ ab)
    if L2 == 0.0:
        return np.linalg.norm(pts - a, axis=1)
    u = np.clip((pts - a) @ ab / L2, 0.0, 1.0)
    return np.linalg.norm(pts - (a + u[:, None] * ab), axis=1)


def polyline_deviation(points: ArrayLike, vertices: Sequence[Sequence[float]]) -> float:
    """Largest distance [m] of the points from a polyline through ``vertices``."""
    v = np.asarray(vertices, dtype=float)
    if v.ndim != 2 or v.shape[0] < 2 or v.shape[1] != 3:
        raise MetricsError(f"polyline needs at least two 3-D vertices, got shape {v.shape}")
    d = np.min(
        np.stack([segment_distance(points, v[i], v[i + 1]) for i in range(v.shape[0] - 1)]),
        axis=0,
    )
    return float(np.max(d))


def rigid_bound(length_m: float, v_max: float, a_max: float) -> float:
    """Time-optimal rest-to-rest time [s] of a rigid robot over a path length.

    Bang-bang acceleration under |v| <= v_max, |a| <= a_max: L / v + v / a when the
    cruise speed is reached (L >= v^2 / a), else 2 sqrt(L / a).
    """
    for name, x in (("length", length_m), ("v_max", v_max), ("a_max", a_max)):
        finite_positive(x, name, MetricsError)
    if length_m >= v_max * v_max / a_max:
        return length_m / v_max + v_max / a_max
    return 2.0 * math.sqrt(length_m / a_max)


def rigid_band(length_m: float, v_max: float, a_max: float, tol_m: float) -> float:
    """Time [s] from which a rigid robot's time-optimal move is within tol_m of its end.

    The move (``rigid_bound``) ends with a deceleration at a_max, covering the last d in
    sqrt(2 d / a_max): it is within tol_m from T - sqrt(2 tol_m / a_max) on (tol_m no more
    than the braking distance v^2 / (2 a), or the half length of a triangle move).
    """
    T = rigid_bound(length_m, v_max, a_max)
    if not (isinstance(tol_m, int | float) and math.isfinite(tol_m) and tol_m > 0):
        raise MetricsError(f"tol_m = {tol_m!r}: it must be a finite number > 0")
    brake = min(v_max * v_max / (2.0 * a_max), 0.5 * length_m)
    if tol_m >= brake:
        raise MetricsError(f"tol_m = {tol_m!r} m is not below the braking distance {brake:g} m")
    return T - math.sqrt(2.0 * tol_m / a_max)


def rigid_floor(
    path: Path,
    limits: HardLimits,
    *,
    joint_map: JointMap | None = None,
    inverse_dynamics: InverseDynamics | None = None,
    tols_m: Sequence[float] = (SETTLE_TOL_M, FINE_TOL_M),
) -> dict[str, Any]:
    """The rigid robot at the hard limits along ``path``: its move end and its time into
    each band (zts_fmu.motion.time_optimal.time_optimal_move, a floor to about 1e-5 s).

    Returns
    -------
    dict with "move_end_s" [s] and "band_s": {tol_m: time into the band [s]}
    """
    from zts_fmu.motion.time_optimal import time_optimal_move

    move = time_optimal_move(path, limits, joint_map=joint_map,
                             inverse_dynamics=inverse_dynamics)  # fmt: skip
    return {"move_end_s": move.duration,
            "band_s": {float(tol): move.time_into_band(tol) for tol in tols_m}}  # fmt: skip


def _past_and_rebound(
    t: np.ndarray, p: np.ndarray, p_cmd: np.ndarray, t_end: float
) -> tuple[float, float]:
    """Overshoot past the target along the final motion, and the rebound short of it [m]."""
    p_end = p_cmd[-1]
    moving = np.flatnonzero(np.max(np.abs(p_cmd - p_end), axis=1) > 1e-9)
    if moving.size == 0:
        return 0.0, 0.0
    u = p_end - p_cmd[max(0, int(moving[-1]) - 1)]
    n = float(np.linalg.norm(u))
    if n == 0.0:
        return 0.0, 0.0
    along = _along(p[t >= t_end - 1e-12] - p_end, u / n)
    past = float(max(0.0, along.max()))
    reached = np.flatnonzero(along >= 0.0)
    rebound = 0.0 if reached.size == 0 else float(max(0.0, -along[int(reached[0]) :].min()))
    return past, rebound


def _along(d: np.ndarray, w: np.ndarray) -> np.ndarray:
    """d @ w row by row, in a fixed order (a matrix product may round a row differently
    with the number of rows; the streamed metrics must equal the whole-trace ones)."""
    out = d[:, 0] * w[0]
    for k in range(1, d.shape[1]):
        out = out + d[:, k] * w[k]
    return out


def move_metrics(
    t: ArrayLike,
    p_meas: ArrayLike,
    p_cmd: ArrayLike,
    path_deviation_m: float,
    *,
    tol_m: float = SETTLE_TOL_M,
    p_true: ArrayLike | None = None,
) -> dict[str, float | None]:
    """The run summary of one variant, in the units of the ``zts run`` contract.

    Parameters
    ----------
    t : (m,) [s]; p_meas : (m, 3) measured TCP [m]; p_cmd : (m, 3) commanded TCP [m]
    path_deviation_m : float, from ``polyline_deviation`` or the path's own distance

    Returns
    -------
    dict with move_end_s, settle_s, overshoot_mm, overshoot_z_mm, overshoot_y_mm,
    residual_mm, path_deviation_m (None where undefined, e.g. never settled); with
    ``p_true`` (noise-free TCP) also settle_true_s, settle_01mm_s, settle_01mm_true_s,
    overshoot_past_mm, rebound_mm, band_margin_mm
    """
    t, p_meas = _trace(t, p_meas)
    _, p_cmd = _trace(t, p_cmd)
    p_end = p_cmd[-1]
    t_end = move_end(t, p_cmd)
    res = residual(t, p_meas, p_end, t_end)
    out = {
        "move_end_s": t_end,
        "settle_s": settle_time(t, p_meas, p_end, tol_m),
        "overshoot_mm": 1e3 * overshoot(t, p_meas, p_end, t_end),
        "overshoot_z_mm": 1e3 * overshoot(t, p_meas, p_end, t_end, axis=2),
        "overshoot_y_mm": 1e3 * overshoot(t, p_meas, p_end, t_end, axis=1),
        "residual_mm": None if res is None else 1e3 * res,
        "path_deviation_m": float(path_deviation_m),
    }
    if p_true is not None:
        _, p_true = _trace(t, p_true)
        settle_true = settle_time(t, p_true, p_end, tol_m)
        settle_fine = settle_time(t, p_true, p_end, FINE_TOL_M)
        past, rebound = _past_and_rebound(t, p_true, p_cmd, t_end)
        out.update(
            settle_true_s=settle_true,
            settle_01mm_s=settle_time(t, p_meas, p_end, FINE_TOL_M),
            settle_01mm_true_s=settle_fine,
            overshoot_past_mm=1e3 * past,
            rebound_mm=1e3 * rebound,
            band_margin_mm=_band_margin(t, p_true, p_end, t_end, settle_true, tol_m),
            band_margin_01mm_mm=_band_margin(t, p_true, p_end, t_end, settle_fine, FINE_TOL_M),
        )
    return out


def _band_margin(
    t: np.ndarray,
    p_true: np.ndarray,
    p_end: np.ndarray,
    t_end: float,
    settle: float | None,
    tol_m: float,
) -> float | None:
    """tol_m less the largest true error from the later of the settle and the move end
    on [mm] (None: not settled). A command still moving enters the band from outside:
    its edge then is no margin to judge."""
    if settle is None:
        return None
    since = max(settle, t_end) - 1e-12
    err = np.linalg.norm(p_true[t >= since] - p_end, axis=1)
    return 1e3 * (tol_m - float(err.max()))


Blocks = Callable[[Sequence[str]], Iterator[tuple[int, int, dict[str, np.ndarray]]]]
"""``blocks(names)``: (lo, hi, {name: rows lo .. hi}) over every row in order
(cosim.engine.traces' ``Trace.blocks``)."""


class _Settle:
    """The last row at which an error reached its band: what ``settle_time`` finds."""

    def __init__(self, tol_m: float) -> None:
        self.tol_m, self.last = tol_m, -1

    def add(self, lo: int, err: np.ndarray) -> None:
        out = np.flatnonzero(err >= self.tol_m)
        if out.size:
            self.last = lo + int(out[-1])

    def time(self, t: np.ndarray, min_hold_s: float = MIN_HOLD_S) -> float | None:
        if self.last < 0:
            return float(t[0])
        i = self.last + 1
        if i >= t.size or t[-1] - t[i] < min_hold_s:
            return None
        return float(t[i])


def _command_end(t: np.ndarray, blocks: Blocks) -> tuple[np.ndarray, float, np.ndarray | None]:
    """(p_end, t_end, the final direction of motion u or None) from the commanded TCP."""
    p_end = None
    for _lo, _hi, b in blocks(["p_cmd"]):
        p_end = np.asarray(b["p_cmd"][-1], dtype=float).copy()
    if p_end is None:
        raise MetricsError("trace has no rows")
    last12 = last9 = -1
    before9 = prev_last = None  # the row before the last one moving by 1e-9, the block's end
    for lo, _hi, b in blocks(["p_cmd"]):
        p = np.asarray(b["p_cmd"], dtype=float)
        off = np.max(np.abs(p - p_end), axis=1)
        m12, m9 = np.flatnonzero(off > 1e-12), np.flatnonzero(off > 1e-9)
        if m12.size:
            last12 = lo + int(m12[-1])
        if m9.size:
            j = int(m9[-1])
            last9 = lo + j
            before9 = p[j - 1].copy() if j >= 1 else (p[0].copy() if prev_last is None
                                                         else prev_last)  # fmt: skip
        prev_last = p[-1].copy()
    t_end = float(t[0]) if last12 < 0 else float(t[min(last12 + 1, t.size - 1)])
    u = None if last9 < 0 or before9 is None else p_end - before9
    return p_end, t_end, u


def move_metrics_streamed(
    t: ArrayLike,
    blocks: Blocks,
    path_deviation_m: float,
    *,
    tol_m: float = SETTLE_TOL_M,
    with_true: bool = True,
) -> dict[str, float | None]:
    """:func:`move_metrics` of a trace read in blocks: the same dict, value for value.

    ``blocks`` reads ``p_cmd``, ``p_meas`` (and ``p_true`` with ``with_true``) a block at
    a time, so a long run holds the times, one error column and a block, never the whole
    position traces (tests/test_cosim/experiment/test_metrics_streamed.py checks the two
    against each other on random traces and block sizes). Every figure is a peak, a first
    or a last crossing, which the blocks give in row order.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    p_end, t_end, u = _command_end(t, blocks)
    meas, meas_fine = _Settle(tol_m), _Settle(FINE_TOL_M)
    true, true_fine = _Settle(tol_m), _Settle(FINE_TOL_M)
    over = over_y = over_z = -np.inf
    res = -np.inf
    e_true = np.empty(t.size) if with_true else None
    n = 0.0 if u is None else float(np.linalg.norm(u))
    past, rebound, reached = 0.0, 0.0, False
    names = ["p_meas", "p_true"] if with_true else ["p_meas"]
    for lo, hi, b in blocks(names):
        tb = t[lo:hi]
        d = np.asarray(b["p_meas"], dtype=float) - p_end
        err = np.linalg.norm(d, axis=1)
        meas.add(lo, err)
        meas_fine.add(lo, err)
        after = tb >= t_end - 1e-12
        if after.any():
            over = max(over, float(np.max(err[after])))
            over_y = max(over_y, float(np.max(np.abs(d[after, 1]))))
            over_z = max(over_z, float(np.max(np.abs(d[after, 2]))))
        late = tb >= t_end + RESIDUAL_AFTER_S - 1e-12
        if late.any():
            res = max(res, float(np.max(err[late])))
        if e_true is None:
            continue
        pt = np.asarray(b["p_true"], dtype=float)
        et = np.linalg.norm(pt - p_end, axis=1)
        e_true[lo:hi] = et
        true.add(lo, et)
        true_fine.add(lo, et)
        if n > 0.0 and after.any():
            assert u is not None  # n > 0
            along = _along(pt[after] - p_end, u / n)
            past = max(past, float(max(0.0, along.max())))
            if not reached:
                hit = np.flatnonzero(along >= 0.0)
                if hit.size:
                    reached = True
                    rebound = max(rebound, float(max(0.0, -along[int(hit[0]) :].min())))
            else:
                rebound = max(rebound, float(max(0.0, -along.min())))
    if over == -np.inf:
        raise MetricsError(f"no samples at or after the move end {t_end} s")
    out: dict[str, float | None] = {
        "move_end_s": t_end,
        "settle_s": meas.time(t),
        "overshoot_mm": 1e3 * over,
        "overshoot_z_mm": 1e3 * over_z,
        "overshoot_y_mm": 1e3 * over_y,
        "residual_mm": None if res == -np.inf else 1e3 * res,
        "path_deviation_m": float(path_deviation_m),
    }
    if e_true is not None:
        settle_true, settle_fine = true.time(t), true_fine.time(t)

        def margin(settle: float | None, tol: float) -> float | None:
            if settle is None:
                return None
            return 1e3 * (tol - float(e_true[t >= max(settle, t_end) - 1e-12].max()))

        out.update(
            settle_true_s=settle_true,
            settle_01mm_s=meas_fine.time(t),
            settle_01mm_true_s=settle_fine,
            overshoot_past_mm=1e3 * past,
            rebound_mm=1e3 * rebound,
            band_margin_mm=margin(settle_true, tol_m),
            band_margin_01mm_mm=margin(settle_fine, FINE_TOL_M),
        )
    return out
