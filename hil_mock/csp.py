"""CSP interpolation (CiA 402 cyclic synchronous position): the demand made of the targets, by time.

In cyclic synchronous position mode (0x6060 = 8) the drive makes its position demand of
the targets it latches at SYNC. The target latched at SYNC n is the demand for that instant
(a controller sends it one period ahead). The drive keeps a reference line through the
last *real* target, the one an RPDO brought, and never through one it made up:

    reference at a real target p latched at t (after the previous real one, p', at t'):
        slope v = the velocity offset 0x60B1 sent with p, else (p - p') / max(t - t', T)
        |v - v_old| <= a_max max(t - t', T) + 2 / max(t - t', T)      (0x60C5)
        |v| <= v_max                                                      (0x607F)
        R(t'') = p + v (t'' - t)        for t'' >= t, where v goes the direction of
                                        motion (below); else R(t'') = p

    demand d at an update at t (every SYNC; between SYNCs once the SYNC is overdue), from
    the demand d_0 of the update before, at t_0:
        wanted = R(t)        dead reckoning by the time since the last real target, never
                             more (a SYNC without a fresh target, however soon after the
                             last, moves the demand by v times the time that passed), and
                             never beyond the horizon H after it: R(min(t, t_ref + H)),
                             H the RPDO timeout (max_missed_rpdo periods; a master silent
                             longer, SYNC and all, gets the demand held, not run on)
        hold:   where R(t) is more than 1 count behind d_0 against the direction of
                motion, wanted = d_0 while the reference moves (a late SYNC behind the
                extrapolation holds the demand until the reference passes it), and d_0 -
                1 count towards it where it stopped (an overshoot is taken back a count an
                update): never a step back of more than 1 count. The direction of
                motion is the sign of the step to the last real target from the one six
                before it (``motion_direction``): a target up to five periods late does
                not turn it
        rate:   |d - d_0| <= v_max (t - t_0), + 1 count at a real target  (0x607F)
        range:  position_min <= d <= position_max, never further out      (0x607D)

T is the interpolation period 0x60C2. On a clean bus with targets inside the limits none
of the limits acts: the demand at SYNC n is target n, exactly. The 2 counts over max(t - t',
T) allow for the rounding of the targets to whole counts (each is off by at most half a
count, so a second difference of three is off by at most 2 counts); the 1 count of the
rate limit for the rounding of that target (dead reckoning between real targets gets no
such allowance, so the demand never leads the last real target by more than v_max times the
time since). A SYNC sooner than ``BURST_FRACTION`` T after the one
before is part of a burst (python-can's periodic sender catching up after a stall); a SYNC
later than ``GAP_FACTOR`` T after it ends a gap. Both are logged and counted by the drive,
and neither moves the demand by more than the time that passed allows.

Between two SYNCs the drive's servo runs ``servo_substeps`` ticks; the demand at them is
interpolated linearly from the demand before to the one the SYNC gave (``servo_demands``).
Positions are counts, velocities counts/s, accelerations counts/s^2, times s.
"""

from __future__ import annotations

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
    "DIRECTION_TARGETS",
    "motion_direction",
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

    Its fields (autodoc lists them; an Attributes section would describe them twice):

    - ``position_min``, ``position_max``: software position limits 0x607D sub 1, 2 [counts]
    - ``velocity`` > 0: max profile velocity 0x607F [counts/s]
    - ``acceleration`` > 0: max acceleration 0x60C5 [counts/s^2]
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


def dead_reckoned(ref: Reference, t: float, direction: int, horizon: float = float("inf")) -> float:
    """R(t) [counts]: the reference at t [s], on from the last real target at its slope for
    the time since it was latched (at most ``horizon`` [s]), where that slope goes the
    settled ``direction`` of motion (-1, 0, 1); else, and before any real target, the
    target itself."""
    if ref.t is None or ref.slope * direction <= 0.0:
        return ref.position
    return ref.position + ref.slope * min(t - ref.t, horizon)


DIRECTION_TARGETS = 6  # the direction of motion: the step from this many real targets back


def motion_direction(direction: int, new: float, earlier: float) -> int:
    """The direction of motion (-1, 0, 1) after the real target ``new`` [counts]: the sign of
    its step from the real target ``DIRECTION_TARGETS`` before it (``earlier``), where that
    is not 0.

    A target that came up to five periods late (latched after newer ones) still points the
    way the motion goes; a real reversal turns it a few targets later (a reversal at 0x60C5,
    1.3 counts a period^2 at 1 kHz, within two periods of its first step of more than a
    count, the demand held up to 5 counts ahead meanwhile; one at a tenth of it before any
    step of more than a count).
    """
    step = new - earlier
    return direction if step == 0.0 else (1 if step > 0.0 else -1)


def limited_demand(
    demand: float,
    t_demand: float,
    wanted: float,
    direction: int,
    slope: float,
    t: float,
    limits: CspLimits,
    allowance: float = 0.0,
) -> tuple[float, str | None]:
    """The demand at t [s] that the drive takes for ``wanted`` [counts], from the demand
    ``demand`` [counts] it took at ``t_demand`` [s], moving in ``direction`` (-1, 0, 1)
    along a reference of ``slope`` [counts/s]; ``allowance`` [counts] on top of the rate
    limit (``RATE_ALLOWANCE_COUNTS`` where a real target was just latched: its rounding).

    Where the reference is more than ``HOLD_COUNTS`` behind the demand against the
    direction of motion, the demand holds while the reference moves (forward, it will pass
    it; backward, the direction has not turned yet), and comes back ``HOLD_COUNTS`` an
    update where it has stopped: never a step back of more than one count.

    Returns
    -------
    (demand, reason): reason "hold", "velocity" or "position" when that rule acted (the
    last to act), else None
    """
    reason = None
    if direction and (demand - wanted) * direction > HOLD_COUNTS:
        reason = "hold"
        wanted = demand - direction * HOLD_COUNTS if slope == 0.0 else demand
    step = limits.velocity * max(t - t_demand, 0.0) + allowance
    rated = _clamp(wanted, demand - step, demand + step)
    if rated != wanted:
        reason = "velocity"
    # never further out of the software position range (a demand outside it, an axis
    # powered on there, is not made to jump in)
    lo, hi = min(limits.position_min, demand), max(limits.position_max, demand)
    out = _clamp(rated, lo, hi)
    if out != rated:
        reason = "position"
    return out, reason


def servo_demands(previous: float, new: float, substeps: int) -> list[float]:
    """The demand at the K = ``substeps`` servo ticks up to the SYNC that gave ``new``
    [counts], straight from the ``previous`` demand: p_k = prev + (k / K) (new - prev)."""
    return [previous + (j / substeps) * (new - previous) for j in range(1, substeps + 1)]
