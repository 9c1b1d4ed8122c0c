"""CSP interpolation (CiA 402 cyclic synchronous position): the demand made of the targets.

In cyclic synchronous position mode (0x6060 = 8) the drive makes its demand of the targets
it latches at SYNC. With T the SYNC period and K the servo sub-steps per period (the
internal servo rate is K / T):

    at SYNC n:  target_n = 0x607A if an RPDO for SYNC n arrived since SYNC n-1,
                else 2 target_{n-1} - target_{n-2} (linear extrapolation, counted lost)
                demand at the servo ticks of (t_{n-1}, t_n]:
                    p_k = target_{n-1} + (k / K) (target_n - target_{n-1}),  k = 1..K
                velocity demand: the velocity offset 0x60B1 that came with the target,
                else the commanded slope (target_n - target_{n-1}) / (t_n - t_{n-1})

The target carried with SYNC n is the demand for SYNC n (a controller sends it one period
ahead; the mock's bus takes no time inside a cycle), so on a clean bus the demand at the
SYNC instants equals the targets exactly. A SYNC that is late makes the drive dead-reckon
on the commanded slope, so a missing frame puts no position step on the axis. For masters
that map no SYNC counter, a target that implies more than the max acceleration 0x60C5
against the drive's own extrapolation,
|target_n - 2 target_{n-1} + target_{n-2}| > a_max T^2, is implausible and discarded
(0xFFFFFFFF, the default, switches the check off).

``target`` below is the drive's last two latched targets [target_{n-1}, target_{n-2}]
[counts].
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = [
    "extrapolated_target",
    "commanded_slope",
    "servo_demands",
    "dead_reckoned",
    "target_curvature",
]


def extrapolated_target(target: Sequence[int]) -> int:
    """The target of a SYNC without a fresh one [counts]: the last segment's slope
    continued, 2 target_{n-1} - target_{n-2}."""
    return 2 * target[0] - target[1]


def commanded_slope(new: int, target: Sequence[int], elapsed_s: float) -> float:
    """The slope from the last latched target to ``new`` over ``elapsed_s`` [counts/s]
    (after missed SYNCs the target moved by several periods' worth)."""
    return (new - target[0]) / elapsed_s


def servo_demands(previous: float, new: int, substeps: int) -> list[float]:
    """The demand at the K = ``substeps`` servo ticks up to the SYNC that latched ``new``
    [counts], straight from the ``previous`` demand: p_k = prev + (k / K) (new - prev)."""
    return [previous + (j / substeps) * (new - previous) for j in range(1, substeps + 1)]


def dead_reckoned(target: Sequence[int], velocity: float, late_s: float) -> float:
    """The demand ``late_s`` [s] after the last SYNC with no SYNC since [counts]: on from
    the last target at the velocity demand [counts/s], so no step."""
    return target[0] + velocity * late_s


def target_curvature(new: int, target: Sequence[int]) -> int:
    """|new - 2 target_{n-1} + target_{n-2}| [counts]: ``new`` against the extrapolation;
    over a_max dt^2 (0x60C5) the target is implausible."""
    return abs(new - 2 * target[0] + target[1])
