"""CSP interpolation (CiA 402 cyclic synchronous position): the demand made of the targets, by time.

In cyclic synchronous position mode (0x6060 = 8) the drive makes its position demand of
the targets it latches at SYNC. The target latched at SYNC n is the demand for that instant
(a controller sends it one period ahead). The drive keeps a reference line through the
last *real* target, the one an RPDO brought, and never through one it made up:

    reference at a real target p latched at t (after the previous real one, p', at t'):
        slope v = the velocity offset 0x60B1 sent with p, else (p - p') / max(t - t', T)
        |v - v_old| <= a_max max(t - t', T) + 2 / max(t - t', T)      (0x60C5)
        |v| <= v_max                                                      (0x607F)
        R(t'') = p + v (t'' - t)        for t'' >= t

    demand d at an update at t (every SYNC; between SYNCs once the SYNC is overdue), from
    the demand d_0 of the update before, at t_0:
        wanted = R(t)        dead reckoning by the time since the last real target, never
                             more (a SYNC without a fresh target, however soon after the
                             last, moves the demand by v times the time that passed)
        hold:   wanted = d_0 where R(t) is more than 1 count behind d_0 against the
                motion (v): a late SYNC behind the extrapolation holds the demand until
                the reference passes it, so the demand never steps back
        rate:   |d - d_0| <= v_max (t - t_0) + 1 count                   (0x607F)
        range:  position_min <= d <= position_max                         (0x607D)

T is the interpolation period 0x60C2. On a clean bus with targets inside the limits none
of the limits acts: the demand at SYNC n is target n, exactly. The 2 counts over max(t - t',
T) allow for the rounding of the targets to whole counts (each is off by at most half a
count, so a second difference of three is off by at most 2 counts); the 1 count of the
rate limit for the rounding of one. A SYNC sooner than ``BURST_FRACTION`` T after the one
before is part of a burst (python-can's periodic sender catching up after a stall); a SYNC
later than ``GAP_FACTOR`` T after it ends a gap. Both are logged and counted by the drive,
and neither moves the demand by more than the time that passed allows.

Between two SYNCs the drive's servo runs ``servo_substeps`` ticks; the demand at them is
interpolated linearly from the demand before to the one the SYNC gave (``servo_demands``).
Positions are counts, velocities counts/s, accelerations counts/s^2, times s.
"""

from __future__ import annotations

import math
from typing import NamedTuple

__all__ = [
    "BURST_FRACTION",
    "GAP_FACTOR",
    "HOLD_COUNTS",
    "RATE_ALLOWANCE_COUNTS",
    "ROUNDING_COUNTS",
    "CspLimits",
    "Reference",
    "reference_slope",
    "dead_reckoned",
    "limited_demand",
    "servo_demands",
]

BURST_FRACTION = 0.5  # a SYNC sooner than this many periods after the last: a burst
GAP_FACTOR = 1.5  # a SYNC later than this many periods after the last: a gap
HOLD_COUNTS = 1.0  # a reference further behind the demand than this (against v) holds it
RATE_ALLOWANCE_COUNTS = 1.0  # the rounding of one target to whole counts
ROUNDING_COUNTS = 2.0  # the rounding of a second difference of three targets


class CspLimits(NamedTuple):
    """The limits the demand is clamped to, from the object dictionary.

    Attributes
    ----------
    position_min, position_max : float, software position limits 0x607D sub 1, 2 [counts]
    velocity : float > 0, max profile velocity 0x607F [counts/s]
    acceleration : float > 0, max acceleration 0x60C5 [counts/s^2]
    """

    position_min: float
    position_max: float
    velocity: float
    acceleration: float


class Reference:
    """The line through the last real target: ``position`` [counts] latched at ``t`` [s]
    (None: not yet one since OPERATION ENABLED), on at ``slope`` [counts/s]."""

    __slots__ = ("position", "t", "slope")

    def __init__(self, position: float, t: float | None = None, slope: float = 0.0) -> None:
        self.position = float(position)
        self.t = t
        self.slope = float(slope)


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def reference_slope(
    new: float,
    ref: Reference,
    t: float,
    period: float,
    limits: CspLimits,
    offset: float | None = None,
) -> tuple[float, str | None]:
    """The slope [counts/s] of the reference through the real target ``new`` latched at t [s].

    The velocity offset ``offset`` [counts/s] where the master sent one with the target,
    else the slope from the last real target (``ref``) over the time between them, never
    less than one ``period`` [s] (a burst of SYNCs does not make a small step steep); then
    limited against the reference's slope by the max acceleration and by the max velocity.

    Returns
    -------
    (slope, reason): reason "acceleration" or "velocity" when that limit acted, else None
    """
    dt = period if ref.t is None else max(t - ref.t, period)
    slope = (new - ref.position) / dt if offset is None else float(offset)
    reason = None
    dv = limits.acceleration * dt + ROUNDING_COUNTS / dt
    limited = _clamp(slope, ref.slope - dv, ref.slope + dv)
    if limited != slope:
        reason = "acceleration"
    slope = _clamp(limited, -limits.velocity, limits.velocity)
    if slope != limited:
        reason = "velocity"
    return slope, reason


def dead_reckoned(ref: Reference, t: float) -> float:
    """R(t) [counts]: the reference at t [s], on from the last real target at its slope for
    the time since it was latched (the target itself before any was latched)."""
    if ref.t is None:
        return ref.position
    return ref.position + ref.slope * (t - ref.t)


def limited_demand(
    demand: float,
    t_demand: float,
    wanted: float,
    slope: float,
    t: float,
    limits: CspLimits,
) -> tuple[float, str | None]:
    """The demand at t [s] that the drive takes for ``wanted`` [counts], from the demand
    ``demand`` [counts] it took at ``t_demand`` [s], the reference moving at ``slope``.

    Returns
    -------
    (demand, reason): reason "hold", "velocity" or "position" when that rule acted (the
    last to act), else None
    """
    reason = None
    if slope != 0.0 and (demand - wanted) * math.copysign(1.0, slope) > HOLD_COUNTS:
        wanted = demand  # the reference fell behind the demand: hold, never step back
        reason = "hold"
    step = limits.velocity * max(t - t_demand, 0.0) + RATE_ALLOWANCE_COUNTS
    rated = _clamp(wanted, demand - step, demand + step)
    if rated != wanted:
        reason = "velocity"
    out = _clamp(rated, limits.position_min, limits.position_max)
    if out != rated:
        reason = "position"
    return out, reason


def servo_demands(previous: float, new: float, substeps: int) -> list[float]:
    """The demand at the K = ``substeps`` servo ticks up to the SYNC that gave ``new``
    [counts], straight from the ``previous`` demand: p_k = prev + (k / K) (new - prev)."""
    return [previous + (j / substeps) * (new - previous) for j in range(1, substeps + 1)]
