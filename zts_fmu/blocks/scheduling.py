"""Pose-scheduled zero-time-delay shaping: impulse times that follow the local mode.

A base shaper (impulses A_i > 0 at t_i, designed for a reference mode f_ref, zeta_ref) is
stretched in time along the move by r = f_d,ref / f_d(sigma), f_d = f sqrt(1 - zeta^2) the
damped frequency of the mode at the path point sigma (from a mode map): the ZV family's
times are multiples of the damped half period, so r t_i is the local design. The rule at a
fixed step is docs/ztd-scheduled.md; the block here (segment form, exact rule), the offline
``scheduled_shape`` and the C core (ztd_core.c, exact form) follow it.

Guarantees by construction: each S_n is a convex combination of samples of the compressed
unshaped profile (A_i > 0, sum 1: S in [0, 1], the path exact); the delay r_n may grow by
at most h / (2 t_N) per step, so every impulse's read time n h - r_n t_i rises by at least
h / 2 per step and S_n is monotonic; zero delay needs t_acc > t_N max r (the largest t_n
the move can meet).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.blocks.clock import ClockShaper, ClockState
from zts_fmu.blocks.common import TAccPolicy
from zts_fmu.blocks.params import DelayRule, check_positive_shaper
from zts_fmu.blocks.segment import SegmentShaper, SegmentState
from zts_fmu.blocks.t_acc import TAccChoice, largest_t_acc
from zts_fmu.motion.profiles import Profile
from zts_fmu.shaping.shaper import Shaper

if TYPE_CHECKING:
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.limits import CommandMap, HardLimits
    from zts_fmu.motion.paths import Path
from zts_fmu.blocks.ztd import (
    DONE_TOL,
    ZtdError,
    ZtdResult,
    check_step,
    time_scale,
)

__all__ = [
    "TimeSchedule",
    "ScheduledShaper",
    "ScheduledState",
    "ScheduledClockShaper",
    "ScheduledClockState",
    "ratio_step",
    "scheduled_shape",
    "largest_scheduled_t_acc",
    "schedule_from_modes",
    "MAX_SCHEDULE",
    "SCHEDULED_STRETCH",
]

MAX_SCHEDULE = 64
"""Most schedule knots (as ZTD_MAX_SCHEDULE in the C core)."""


def _knot_slopes(s: list[float], r: list[float]) -> tuple[float, ...]:
    """dr/dsigma at the knots of the C1 schedule (docs/ztd-scheduled.md; ztd_core.c makes
    the same at ztd_init, operation for operation): Fritsch and Carlson's monotone slopes,
    the weighted harmonic mean of the neighbouring pieces' slopes where they agree in sign
    (0 where they do not), the first and last piece's own slope at the ends."""
    d = [(r[j + 1] - r[j]) / (s[j + 1] - s[j]) for j in range(len(s) - 1)]
    m = [d[0]]
    for j in range(1, len(s) - 1):
        h0, h1 = s[j] - s[j - 1], s[j + 1] - s[j]
        if d[j - 1] * d[j] <= 0.0:
            m.append(0.0)
        else:
            w1, w2 = 2.0 * h1 + h0, h1 + 2.0 * h0
            m.append((w1 + w2) / (w1 / d[j - 1] + w2 / d[j]))
    m.append(d[-1])
    return tuple(m)


@dataclass(frozen=True)
class TimeSchedule:
    """Time scale r(sigma) of the base shaper's impulse times over the path, sigma in [0, 1].

    sigma : knots, strictly increasing from 0 to 1
    ratio : r at the knots (> 0); between knots the monotone cubic Hermite interpolant
        (C1: its slope has no step, so the command's speed has none either; on each piece
        it stays between the knots' values, so max r is the largest knot ratio); with two
        knots the straight line between them
    """

    sigma: tuple[float, ...]
    ratio: tuple[float, ...]
    slopes: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        s = [float(v) for v in self.sigma]
        r = [float(v) for v in self.ratio]
        if not 2 <= len(s) <= MAX_SCHEDULE or len(s) != len(r):
            raise ZtdError(
                f"a schedule needs 2..{MAX_SCHEDULE} knots with one ratio each, got "
                f"{len(s)} knots and {len(r)} ratios"
            )
        if not all(math.isfinite(v) for v in s + r):
            raise ZtdError(f"schedule knots and ratios must be finite, got {s}, {r}")
        if s[0] != 0.0 or s[-1] != 1.0 or any(b <= a for a, b in zip(s, s[1:])):  # noqa: B905
            raise ZtdError(f"schedule knots {s} must rise strictly from 0 to 1")
        if min(r) <= 0.0:
            raise ZtdError(f"schedule ratio {min(r)!r} must be > 0")
        object.__setattr__(self, "sigma", tuple(s))
        object.__setattr__(self, "ratio", tuple(r))
        object.__setattr__(self, "slopes", _knot_slopes(s, r))

    @property
    def max_ratio(self) -> float:
        return max(self.ratio)

    def at(self, sig: float) -> tuple[float, float]:
        """(r, dr/dsigma) at sigma, clamped to the ends (slope 0 outside (0, 1))."""
        r, g, _ = self.at2(sig)
        return r, g

    def at2(self, sig: float) -> tuple[float, float, float]:
        """(r, dr/dsigma, d2r/dsigma2) at sigma (0 slopes outside (0, 1)); the cubic of
        docs/ztd-scheduled.md in ztd_core.c's operation order."""
        s, r, m = self.sigma, self.ratio, self.slopes
        if sig <= s[0]:
            return r[0], 0.0, 0.0
        if sig >= s[-1]:
            return r[-1], 0.0, 0.0
        j = 0
        while s[j + 1] <= sig:  # knots are few: a linear scan is cheap and exact
            j += 1
        hj = s[j + 1] - s[j]
        d = (r[j + 1] - r[j]) / hj
        m0, m1 = m[j], m[j + 1]
        c2 = (3.0 * d - 2.0 * m0 - m1) / hj
        c3 = (m0 + m1 - 2.0 * d) / (hj * hj)
        x = sig - s[j]
        return (r[j] + x * (m0 + x * (c2 + x * c3)), m0 + x * (2.0 * c2 + 3.0 * c3 * x),
                2.0 * c2 + 6.0 * c3 * x)  # fmt: skip

    def at2_from(self, sig: float, j: int) -> tuple[float, float, float, int]:
        """``at2`` with the scan started at knot interval j (the last call's, as a move's
        sigma creeps along): (r, dr/dsigma, d2r/dsigma2, the interval found), the very
        values of ``at2`` (the same interval, the same operations)."""
        s, r = self.sigma, self.ratio
        if sig <= s[0]:
            return r[0], 0.0, 0.0, 0
        last = len(s) - 1
        if sig >= s[last]:
            return r[last], 0.0, 0.0, last - 1
        while s[j] > sig:
            j -= 1
        while s[j + 1] <= sig:
            j += 1
        hj = s[j + 1] - s[j]
        d = (r[j + 1] - r[j]) / hj
        m0, m1 = self.slopes[j], self.slopes[j + 1]
        c2 = (3.0 * d - 2.0 * m0 - m1) / hj
        c3 = (m0 + m1 - 2.0 * d) / (hj * hj)
        x = sig - s[j]
        return (r[j] + x * (m0 + x * (c2 + x * c3)), m0 + x * (2.0 * c2 + 3.0 * c3 * x),
                2.0 * c2 + 6.0 * c3 * x, j)  # fmt: skip


def ratio_step(schedule: TimeSchedule, r_prev: float, rho: float, h: float, sigma: float,
               ds: float, dds: float) -> tuple[float, float, float]:  # fmt: skip
    """(r_n, r'_n, r''_n) for n > 0 (docs/ztd-scheduled.md): the schedule at the commanded
    point sigma = S_{n-1} (with dS_{n-1}, ddS_{n-1}), rising at most rho per step."""
    r_star, g, g2 = schedule.at2(sigma)
    cap = r_prev + rho
    if r_star > cap:
        return cap, rho / h, 0.0
    return r_star, g * ds, g * dds + g2 * ds * ds


@dataclass(frozen=True)
class ScheduledState(SegmentState):
    """A snapshot of the scheduled form: the segment state plus the delay scale r_n."""

    r: float = 1.0


def _scheduled_args(shaper: Shaper, schedule: TimeSchedule, t_acc: TAccPolicy) -> float:
    """t_N max r of a checked schedule and shaper, for both scheduled forms (their t_acc is
    checked against it with the rest of the parameters, zts_fmu.blocks.params)."""
    if not isinstance(schedule, TimeSchedule):
        raise ZtdError(f"schedule must be a TimeSchedule, got {type(schedule).__name__}")
    if isinstance(t_acc, str):
        raise ZtdError(
            f"t_acc = {t_acc!r}: the scheduled forms take a number [s] or a policy "
            "(largest_scheduled_t_acc finds the largest within hard limits)"
        )
    return check_positive_shaper(shaper).duration * schedule.max_ratio


class _ScheduledParams:
    """What both scheduled forms change in the parameter checks (zts_fmu.blocks.params):
    the longest shaper a move meets is t_N max r, and t_acc lies in t_N max r < t_acc < T
    (zero delay over the whole move), or with ``allow_delay`` in -T < t_acc < T (delayed,
    even stretched, for commands that must keep hard limits without headroom)."""

    schedule: TimeSchedule

    def _longest_t_n(self, shaper: Shaper) -> float | None:
        return shaper.duration * self.schedule.max_ratio

    @staticmethod
    def _rule(allow_delay: bool) -> DelayRule:
        return "stretch" if allow_delay else "zero"


class _ScheduledEnd:
    """The end and delay of a scheduled move, for both scheduled forms."""

    shaper: Shaper
    t_acc: float
    duration: float
    done: bool
    t_n_max: float
    _r: float

    @property
    def delay(self) -> float:
        """max(0, end_time - T) [s]: the scheduled move's delay past the unshaped end (the
        bound t_N max r - t_acc until the move has ended); NaN before a move is loaded."""
        if math.isnan(self.t_acc):
            return math.nan
        return max(0.0, self.end_time - self.duration)

    @property
    def end_time(self) -> float:
        """T - t_acc + t_N r [s]: the scheduled move ends when n h - t_N r_n >= k T, with r
        the delay scale at that step; until then the bound with t_N max r."""
        t_n = self.shaper.duration * self._r if self.done else self.t_n_max
        return self.duration - self.t_acc + t_n


class ScheduledShaper(_ScheduledEnd, _ScheduledParams, SegmentShaper):
    """Pose-scheduled zero-time-delay shaper of a planned segment (docs/ztd-scheduled.md).

    Parameters
    ----------
    shaper : Shaper, the base impulses A_i > 0 at t_i [s] (designed for the reference mode)
    schedule : TimeSchedule, r(sigma): impulse times r t_i at path point sigma
    h, t_acc, path, kinematics, q_warm, name : as SegmentShaper; t_acc must exceed
        t_N max r (zero delay over the whole move)

    Raises
    ------
    ZtdError, ShaperError
        As SegmentShaper, and t_acc <= t_N max r.
    """

    form = "scheduled"

    def __init__(
        self,
        shaper: Shaper,
        schedule: TimeSchedule,
        h: float,
        t_acc: TAccPolicy,
        *,
        path: Path | None = None,
        kinematics: Kinematics | None = None,
        q_warm: ArrayLike | None = None,
        name: str = "ztd_shaper",
        allow_delay: bool = False,
    ) -> None:
        t_max = _scheduled_args(shaper, schedule, t_acc)
        self.schedule = schedule  # read by the parameter checks in the base's constructor
        self.allow_delay = bool(allow_delay)
        self.delay_rule = self._rule(self.allow_delay)
        super().__init__(
            shaper, h, t_acc, path=path, kinematics=kinematics, q_warm=q_warm, name=name
        )
        self.t_n_max = t_max
        self._rho = self.h / (2.0 * shaper.duration) if shaper.duration > 0 else math.inf
        self._r = schedule.ratio[0]

    def _begin(self, T: float, t_acc: float) -> None:
        super()._begin(T, t_acc)
        self.n_done = -1  # found while stepping: the end depends on the delay reached

    def _compute(self, n: int) -> None:
        k = self.k
        kk = k * k
        h = self.h
        sched = self.schedule
        if n == 0:
            s0 = self._eval(0.0)[0]
            r, _ = sched.at(s0)
            rd = 0.0
            rdd = 0.0
        else:  # sigma_n = S_{n-1}: the commanded path point
            r, rd, rdd = ratio_step(sched, self._r, self._rho, h, self.s, self.sd, self.sdd)
        x0 = n * h
        ev = self._eval
        S = 0.0
        dS = 0.0
        ddS = 0.0
        for a_i, t_i in zip(self._a, self._ti):  # noqa: B905 - equal lengths by construction
            s, sd, sdd = ev((x0 - t_i * r) / k)  # paper eq. 12 at the scheduled time
            c = 1.0 - t_i * rd
            S += a_i * s
            dS += a_i * (sd / k) * c
            ddS += a_i * ((sdd / kk) * c * c - (sd / k) * t_i * rdd)
        self._r = r
        self.s = S
        self.sd = dS
        self.sdd = ddS
        done = n - self.shaper.duration * r / h >= k * self.duration / h - DONE_TOL
        if done and not self.done:
            self.n_done = n
        self.done = done

    @property
    def ratio(self) -> float:
        """r_n of the latest sample."""
        return self._r

    def get_state(self) -> ScheduledState:
        q = None if self._q is None else self._q.copy()
        return ScheduledState(self.n, self.s, self.sd, self.sdd, self.done, q, self._r)

    def set_state(self, state: ScheduledState) -> None:  # type: ignore[override]  # own snapshots only
        super().set_state(state)
        self._r = state.r


@dataclass(frozen=True)
class ScheduledClockState(ClockState):
    """A snapshot of the scheduled clock form: the clock state plus the delay scale r_n
    and the previous step's (r, S, dS, ddS) that step n reads."""

    r: float = 1.0
    prev: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)


class ScheduledClockShaper(_ScheduledEnd, _ScheduledParams, ClockShaper):
    """Pose-scheduled zero-time-delay shaper that drives its planner's clock.

    The clock form of docs/ztd-scheduled.md: the planner is asked for s and ds/dtau at
    tau_n = n h / k as in ClockShaper (docs/ztd-discrete.md, streaming rule), the samples
    kept in a ring long enough for the longest delay t_N max r; impulse i reads the cubic
    Hermite interpolant of the samples at n h - t_i r_n, r_n by the same rule as the
    segment form (``ratio_step``: read at S_{n-1}, rising at most h / (2 t_N) a step).

    Parameters
    ----------
    shaper, schedule, h, t_acc, allow_delay : as ScheduledShaper
    planner_latency, name : as ClockShaper

    Raises
    ------
    ZtdError, ShaperError
        As ClockShaper, and t_acc <= t_N max r (without ``allow_delay``).
    """

    form = "scheduled clock"

    def __init__(
        self,
        shaper: Shaper,
        schedule: TimeSchedule,
        h: float,
        t_acc: TAccPolicy,
        *,
        planner_latency: int = 0,
        name: str = "ztd_shaper",
        allow_delay: bool = False,
    ) -> None:
        t_max = _scheduled_args(shaper, schedule, t_acc)
        self.schedule = schedule  # read by the parameter checks in the base's constructor
        self.allow_delay = bool(allow_delay)
        self.delay_rule = self._rule(self.allow_delay)
        super().__init__(shaper, h, t_acc, planner_latency=planner_latency, name=name)
        self.t_n_max = t_max
        self._rho = self.h / (2.0 * shaper.duration) if shaper.duration > 0 else math.inf
        # the ring holds the longest delay met: samples n - ceil(t_N max r / h) - 1 .. n
        self._len = int(math.ceil(t_max / self.h - 1e-9)) + 3
        self._y = [0.0] * self._len
        self._hd = [0.0] * self._len
        self._r = schedule.ratio[0]
        self._prev = (self._r, 0.0, 0.0, 0.0)
        self._sched_j = 0  # the knot interval of the last schedule read
        self._inv_h, self._inv_hh = 1.0 / self.h, 1.0 / (self.h * self.h)

    def _begin(self, T: float, t_acc: float) -> None:
        super()._begin(T, t_acc)
        self.n_done = -1  # found while stepping: the end depends on the delay reached
        self._end_step = self.k * self.duration / self.h + 1.0 - DONE_TOL
        self._tn_over_h = self.shaper.duration / self.h
        self._r = self.schedule.ratio[0]
        self._prev = (self._r, 0.0, 0.0, 0.0)

    def _shape_sample(self, n: int, s_tau: float, sd_tau: float) -> None:
        self._store_sample(n, s_tau, sd_tau)
        L = self._len
        y = self._y
        hd = self._hd
        h = self.h
        if n == 0:
            self._sched_j = 0
            r, rd, rdd = self.schedule.at(y[0])[0], 0.0, 0.0  # sigma_0 = s_acc(0)
        else:
            # ratio_step, its schedule read from the last knot interval (the same values)
            r_prev, s_prev, sd_prev, sdd_prev = self._prev
            r, g, g2, self._sched_j = self.schedule.at2_from(s_prev, self._sched_j)
            cap = r_prev + self._rho
            if r > cap:
                r, rd, rdd = cap, self._rho / h, 0.0
            else:
                rd, rdd = g * sd_prev, g * sdd_prev + g2 * sd_prev * sd_prev
        inv_h, inv_hh = self._inv_h, self._inv_hh
        floor = math.floor
        S = 0.0
        dS = 0.0
        ddS = 0.0
        for a_i, t_i in zip(self._a, self._ti):  # noqa: B905 - equal lengths by construction
            q = (t_i * r) / h  # impulse i's delay in steps, split as impulse_grid does
            m = floor(q)
            frac = q - m
            if frac < 1e-9:  # on the step grid (|q - round(q)| < 1e-9): the sample itself
                u = 1.0
            elif frac > 1.0 - 1e-9:
                m += 1
                u = 1.0
            else:
                u = 1.0 - frac
            j = n - m - 1
            ja = j % L
            jb = (j + 1) % L
            yj, dj, yk, dk = y[ja], hd[ja], y[jb], hd[jb]
            # the cubic Hermite on (y_j, h d_j, y_j+1, h d_j+1) at u and its derivatives
            # (ztd._hermite_weights factored: w0 = (1 - a, u t^2, a, u^2 t), a = u^2 (3 - 2 u),
            # t = u - 1; w1 = (6 u t, (3 u - 1) t, -6 u t, u (3 u - 2)); w2 = (12 u - 6,
            # 6 u - 4, 6 - 12 u, 6 u - 2))
            t = u - 1.0
            ut = u * t
            dy = yj - yk
            p = yj - u * u * (3.0 - 2.0 * u) * dy + ut * (t * dj + u * dk)
            p1 = (6.0 * ut * dy + (3.0 * u - 1.0) * t * dj + u * (3.0 * u - 2.0) * dk) * inv_h
            p2 = ((12.0 * u - 6.0) * dy + (6.0 * u - 4.0) * dj + (6.0 * u - 2.0) * dk) * inv_hh
            c = 1.0 - t_i * rd
            S += a_i * p
            dS += a_i * p1 * c
            ddS += a_i * (p2 * c * c - p1 * t_i * rdd)
        self._r = r
        self.s = S
        self.sd = dS
        self.sdd = ddS
        # one step later than the exact rule: the last interpolation interval ends past k T
        done = n - self._tn_over_h * r >= self._end_step
        if done and not self.done:
            self.n_done = n
        self.done = done

    def _commit(self) -> None:
        """Step n's outputs become what step n + 1 reads (r_{n-1}, S_{n-1}, ...)."""
        self._prev = (self._r, self.s, self.sd, self.sdd)

    def push(self, s_tau: float, sd_tau: float) -> bool:
        """As ClockShaper.push, by the scheduled rule."""
        self._shape_sample(self.n, s_tau, sd_tau)
        self.status = self._clock_status()
        self._commit()
        self.n += 1
        return self.done

    def reset(self) -> None:
        super().reset()
        self._r = self.schedule.ratio[0]
        self._prev = (self._r, 0.0, 0.0, 0.0)

    def step(self, n: int, h: float) -> int:
        self._commit()
        return super().step(n, h)

    @property
    def ratio(self) -> float:
        """r_n of the latest sample."""
        return self._r

    def get_state(self) -> ScheduledClockState:
        base = super().get_state()
        return ScheduledClockState(**base.__dict__, r=self._r, prev=self._prev)

    def set_state(self, state: ScheduledClockState) -> None:  # type: ignore[override]  # own snapshots only
        super().set_state(state)
        self._r = state.r
        self._prev = state.prev


def scheduled_shape(
    profile: Profile,
    shaper: Shaper,
    schedule: TimeSchedule,
    t_acc: float,
    h: float,
    *,
    allow_delay: bool = False,
    rule: str = "exact",
) -> ZtdResult:
    """Scheduled ZTD shaping of a whole move at step h (the rule of docs/ztd-scheduled.md).

    rule : "exact" (the segment form: the profile at the exact read times) or "streaming"
        (the clock form: one planner sample per step at tau_n = n h / k, cubic Hermite
        between samples)

    Returns
    -------
    ZtdResult with samples n = 0 .. n_done (rule "scheduled" or "scheduled streaming").
    """
    h = check_step(h)
    if rule not in ("exact", "streaming"):
        raise ZtdError(f"rule {rule!r} is not 'exact' or 'streaming'")
    blk: ScheduledShaper | ScheduledClockShaper
    if rule == "exact":
        blk = ScheduledShaper(shaper, schedule, h, t_acc, allow_delay=allow_delay)
        blk.load(profile)
        step = blk.advance
    else:
        blk = ScheduledClockShaper(shaper, schedule, h, t_acc, allow_delay=allow_delay)
        blk.begin(profile.duration)
        ev = profile.eval
        clock = blk

        def step() -> bool:
            s_tau, sd_tau, _ = ev(clock.tau_next())
            return clock.push(s_tau, sd_tau)

    rows = []
    cap = int(math.ceil((blk.k * profile.duration + blk.t_n_max) / h)) * 4 + 10
    while True:
        done = step()
        rows.append((blk.s, blk.sd, blk.sdd))
        if done or len(rows) > cap:
            break
    if not done:  # pragma: no cover - r rises at a bounded rate, so the end is reached
        raise ZtdError("the scheduled move did not end")
    arr = np.array(rows)
    n_done = len(rows) - 1
    return ZtdResult(
        t=np.arange(n_done + 1) * h,
        s=arr[:, 0],
        sd=arr[:, 1],
        sdd=arr[:, 2],
        k=time_scale(profile.duration, t_acc),
        t_acc=float(t_acc),
        n_done=n_done,
        end_time=n_done * h,
        rule="scheduled" if rule == "exact" else "scheduled streaming",
    )


SCHEDULED_STRETCH = 0.2
"""A scheduled command may be stretched down to t_acc = -0.2 T (largest_scheduled_t_acc)."""


def largest_scheduled_t_acc(
    profile: Profile,
    shaper: Shaper,
    schedule: TimeSchedule,
    h: float,
    limits: HardLimits,
    *,
    sent: CommandMap | None = None,
    stretch: float = SCHEDULED_STRETCH,
) -> TAccChoice:
    """The largest t_acc whose pose-scheduled command keeps every hard limit.

    The one search (zts_fmu.blocks.t_acc.largest_t_acc) on the scheduled command itself
    (``scheduled_shape`` with allow_delay, sampled at the step h as the block sends it),
    t_n = t_N max r; with ``sent`` (the move's path map and IK) it is checked as it reaches
    the robot, by differences of its setpoints: what the time-varying impulse times add to
    the braking (t_i dr/dt reads the profile faster or slower than its clock) is in them,
    whatever the block's own s_ddot says. Where even t_acc = 0 breaks a limit the move is
    stretched, down to t_acc = -stretch T. The choice's delay is max(0, t_N max r - t_acc);
    ``limits_ok`` is False where not even the most stretched command keeps the limits.
    """

    def command(t_acc: float, h: float) -> ZtdResult:
        return scheduled_shape(profile, shaper, schedule, t_acc, h, allow_delay=True)

    return largest_t_acc(
        profile, shaper, h, limits, sent=sent, command=command,
        t_n=shaper.duration * max(schedule.ratio), t_acc_min=-stretch * float(profile.duration),
    )  # fmt: skip


SMOOTH_DEGREE = 3
"""Degree of the least-squares polynomial in sigma that smooths the damped frequency."""


def schedule_from_modes(
    sigma: ArrayLike,
    freq_hz: ArrayLike,
    zeta: ArrayLike,
    ref: int = -1,
    *,
    degree: int | None = SMOOTH_DEGREE,
    rising: bool = True,
) -> tuple[TimeSchedule, float, float]:
    """The schedule r_j = f_d,ref / f_d(sigma_j) and the reference mode (f_ref, zeta_ref).

    ref : index of the reference point (default the end of the move, where the residual
        vibration is measured).
    degree : the damped frequency f_d = f sqrt(1 - zeta^2) and zeta are first replaced by
        their least-squares polynomials of this degree in sigma (numpy Polynomial.fit;
        None: taken as given). A map read along a line is piecewise linear (its grid
        cells) and noisy; the schedule's cubic between knots (TimeSchedule) is C1 whatever
        the knots, and a smooth fit keeps its curvature, and so the command's jerk, small.
    rising : r is replaced by its largest non-decreasing minorant toward the end,
        r~_j = min_{l >= j} r_l (so r~ = 1 at the reference end and never above r): the
        delay never shrinks along the move. A shrinking delay reads the profile faster
        than its clock (speed times 1 - t_i dr/dt > 1), which at limits without headroom
        must be paid for by stretching the whole move (t_acc < 0); with r~ the move needs
        no more than the fixed shaper at the end's mode, and follows the mode wherever it
        falls toward the end.
    """
    sig = np.asarray(sigma, dtype=float)
    f = np.asarray(freq_hz, dtype=float)
    z = np.asarray(zeta, dtype=float)
    fd = f * np.sqrt(1.0 - z * z)
    if degree is not None and sig.size > degree + 1:
        from numpy.polynomial import Polynomial

        fd = Polynomial.fit(sig, fd, int(degree))(sig)
        z = Polynomial.fit(sig, z, int(degree))(sig)
        f = fd / np.sqrt(1.0 - z * z)
    r = fd[ref] / fd
    if rising:
        r = np.minimum.accumulate(r[::-1])[::-1]
    return TimeSchedule(tuple(sig), tuple(r)), float(f[ref]), float(z[ref])
