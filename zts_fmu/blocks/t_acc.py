"""The one home for choosing t_acc: the largest compression whose shaped command keeps the limits.

``largest_t_acc`` finds the largest compression whose *shaped* command (not the compressed
one) keeps every hard limit, with t_acc allowed anywhere in [0, T): when the headroom is
not enough for t_acc > t_n, the move keeps the delay max(0, t_n - t_acc). It is the one
search: the segment block, the runner's variants, the mode-map and scheduled variants
(zts_fmu.blocks.scheduling.largest_scheduled_t_acc passes its own command), the pose set,
the SSP export and ``zts shape`` all call it, and the C core repeats it operation for
operation (zts_fmu.blocks.core.AUTO_SEARCH). A fixed t_acc for a shaper designed at run
time is ``t_acc_for_shaper``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from zts_fmu.blocks.ztd import ZtdResult, time_scale, ztd_shape
from zts_fmu.checks import check_step, finite_positive
from zts_fmu.motion.limits import (
    CommandMap,
    HardLimits,
    LimitReport,
    LimitsError,
    path_command_report,
)
from zts_fmu.motion.profiles import Profile
from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "ShapedCommand",
    "TAccChoice",
    "shaped_command_report",
    "largest_t_acc",
    "t_acc_for_shaper",
    "T_ACC_MARGIN_S",
]

_R = TypeVar("_R")

ShapedCommand = Callable[[float, float], ZtdResult]
"""``command(t_acc, h) -> ZtdResult``: a shaped arc-length command at a t_acc, sampled at h
(e.g. the pose-scheduled shaper's, zts_fmu.blocks.scheduling.scheduled_shape)."""


def shaped_command_report(
    limits: HardLimits,
    profile: Profile,
    shaper: Shaper,
    t_acc: float,
    h: float,
    *,
    sent: CommandMap | None = None,
    min_samples: int = 400,
    command: ShapedCommand | None = None,
    rule: str = "exact",
) -> LimitReport:
    """Peaks of the shaped command of paper eq. 11-12 at a t_acc in [0, T).

    The command is ``ztd_shape(profile, shaper, t_acc, h, rule, allow_delay=True)`` (or
    ``command(t_acc, h)`` where given).

    With ``sent`` (the path map and IK of the move, zts_fmu.motion.limits.CommandMap) it is
    checked as it reaches the robot: sampled at the controller's step h, mapped to the
    joint setpoints and the TCP, their differences (``sent_command_report``): joint speed,
    acceleration, torque, and the TCP's acceleration vector with its normal part.

    Without it, only the path limits along the path are checked, on the command's own
    derivatives (length |dS/dt|, length |d2S/dt2|) sampled at h_eval = min(h, k T /
    min_samples), so a short compressed move is sampled finely enough that no peak falls
    between samples: the check the C core repeats operation for operation (it has no
    path geometry and no robot model).
    """
    T = float(profile.duration)
    h = check_step(h)
    k = time_scale(T, float(t_acc))
    if sent is None:
        h_run = min(h, k * T / float(min_samples)) if k > 0 else h
    else:
        h_run = h
    if command is None:
        r = ztd_shape(profile, shaper, t_acc, h_run, rule, allow_delay=True)
    else:
        r = command(float(t_acc), h_run)
    if sent is not None:
        return sent.report(limits, r.s, h_run)
    return path_command_report(limits, r.s, r.sd, r.sdd, profile.length)


@dataclass(frozen=True)
class TAccChoice:
    """The t_acc ``largest_t_acc`` chose and what it costs.

    Attributes
    ----------
    t_acc : float [s], 0 <= t_acc < T
    k : float, time compression (T - t_acc) / T (paper eq. 11)
    delay : float [s], max(0, t_n - t_acc): what the shaped move ends after the unshaped
    end_time : float [s], T - t_acc + t_n, when the shaped move ends
    zero_delay : bool, t_acc >= t_n (the headroom pays for the shaper)
    report : LimitReport of the shaped command at t_acc
    limits_ok : bool, whether that command holds every limit (False only when not even
        t_acc = 0, conventional shaping of the programmed move, holds them)
    message : str, one line saying what was found
    """

    t_acc: float
    k: float
    delay: float
    end_time: float
    zero_delay: bool
    report: LimitReport
    limits_ok: bool
    message: str

    def to_dict(self) -> dict:
        return {
            "t_acc": self.t_acc,
            "k": self.k,
            "delay": self.delay,
            "end_time": self.end_time,
            "zero_delay": self.zero_delay,
            "limits_ok": self.limits_ok,
            "message": self.message,
            **{f"shaped_{k}": v for k, v in self.report.to_dict().items()},
        }


def largest_t_acc(
    profile: Profile,
    shaper: Shaper,
    h: float,
    limits: HardLimits,
    *,
    sent: CommandMap | None = None,
    tol: float = 1e-4,
    scan: int = 32,
    min_compressed_steps: int = 10,
    command: ShapedCommand | None = None,
    t_n: float | None = None,
    t_acc_min: float = 0.0,
    streaming: bool = False,
) -> TAccChoice:
    """The largest t_acc in [0, T) whose shaped command keeps every hard limit.

    Generalises paper eq. 11 to 0 <= t_acc < T: the shaped move ends at T - t_acc + t_n,
    so it is delayed by max(0, t_n - t_acc) and has zero delay once t_acc >= t_n. Each
    candidate is checked on the shaped command itself (``shaped_command_report``): with
    ``sent``, as it reaches the robot (its joint setpoints and TCP at the step h, every
    limit, the TCP's acceleration vector on a curve included); without, on its path limits
    along the path only (the search of the C core, bit for bit).

    Search. A single impulse scales path speed and acceleration by exactly 1/k and 1/k^2,
    which grow with t_acc; a positive shaper averages the compressed profile (its peaks
    are at most the compressed ones), but the average of a narrower profile is not in
    general monotone in k, so feasibility is not proven monotone. The search therefore
    scans ``scan`` equal steps of t_acc from 0 up, stops at the first infeasible one, and
    bisects inside that cell to ``tol``: the result is the end of the feasible interval
    that starts at t_acc = 0, to ``tol`` (and to the scan's resolution for an isolated
    infeasible island narrower than T / scan).

    Parameters
    ----------
    profile : Profile, the programmed move, duration T [s], ``profile.length`` [m]
    shaper : Shaper (t_n = shaper.duration)
    h : float > 0, controller step [s]; the compressed move k T keeps at least
        ``min_compressed_steps`` steps, so t_acc <= T - min_compressed_steps h
    limits : HardLimits
    sent : zts_fmu.motion.limits.CommandMap or None, the path map and IK of the move (needed
        for joint limits; give it wherever the move's path is known)
    tol : float > 0, bisection tolerance [s]
    scan : int >= 1, scan steps over [0, T - min_compressed_steps h]
    command : callable ``command(t_acc, h) -> ZtdResult`` or None, the shaped command to
        check (default: ``ztd_shape`` of profile and shaper, the rule of eq. 11-12); a
        pose-scheduled shaper passes its own (zts_fmu.blocks.scheduling.scheduled_shape)
    t_n : float or None, the longest shaper met along the move [s] (default
        shaper.duration; a scheduled shaper's t_N max r): zero delay needs t_acc >= t_n
    t_acc_min : float in (-T, 0], where even t_acc = 0 breaks a limit, the search goes
        down to this (a stretched move, k > 1, for commands whose shaping itself raises a
        peak, as a time-varying shaper can); 0: no stretching
    streaming : bool, the command runs by the streaming rule above t_n (the clock-driven
        block, zts_fmu.blocks.clock: cubic Hermite between planner samples, which near the
        profile's acceleration steps can overshoot the exact rule by a fraction of a
        percent): a t_acc > t_n found on the exact rule is then checked on the streaming
        command at step h and, where that breaks a limit, bisected down to ``tol``, no
        lower than t_n (where the exact rule is run instead)

    Returns
    -------
    TAccChoice
        With ``limits_ok`` False (and t_acc = t_acc_min) when even conventional shaping of
        the programmed move breaks a limit; its message names the overrun.

    Raises
    ------
    LimitsError
        A non-positive tol or scan, or a move with no room for ``min_compressed_steps``.
    """
    h = check_step(h)
    tol = finite_positive(tol, "tol", LimitsError)
    if int(scan) != scan or scan < 1:
        raise LimitsError(f"scan = {scan!r}: it must be a whole number >= 1")
    T = float(profile.duration)
    t_n = shaper.duration if t_n is None else float(t_n)
    t_acc_min = float(t_acc_min)
    if not (-T < t_acc_min <= 0.0):
        raise LimitsError(f"t_acc_min = {t_acc_min!r} s: it must lie in (-T, 0], T = {T!r} s")
    hi_bound = T - min_compressed_steps * h
    if hi_bound <= 0.0:
        raise LimitsError(
            f"the move T = {T!r} s leaves no room for {min_compressed_steps} steps of "
            f"h = {h!r} s after compression"
        )

    if sent is None and limits.needs_joints:
        raise LimitsError("joint limits are set: give the move's path map and IK (sent) "
                          "to check them")  # fmt: skip

    def raw(t_acc: float) -> LimitReport:
        return shaped_command_report(limits, profile, shaper, t_acc, h, sent=sent,
                                     command=command)  # fmt: skip

    def report(t_acc: float) -> LimitReport | None:
        """The shaped command's report at t_acc where it keeps every limit, else None."""
        rep = raw(t_acc)
        return rep if rep.limits_ok else None

    def choice(t_acc: float, rep: LimitReport, ok: bool, message: str) -> TAccChoice:
        return TAccChoice(t_acc=t_acc, k=time_scale(T, t_acc), delay=max(0.0, t_n - t_acc),
                          end_time=T - t_acc + t_n, zero_delay=t_acc >= t_n, report=rep,
                          limits_ok=ok, message=message)  # fmt: skip

    rep0 = raw(0.0)
    if not rep0.limits_ok:
        return _stretched(raw, report, choice, rep0, T, t_n, t_acc_min, tol)
    lo, lo_rep = 0.0, rep0
    hi = None
    for i in range(1, int(scan) + 1):
        t = hi_bound * i / scan
        rep = report(t)
        if rep is None:
            hi = t
            break
        lo, lo_rep = t, rep
    if hi is not None:
        lo, lo_rep = _bisect(report, lo, hi, tol, lo_rep)
    msg = _found(lo, t_n, T)
    if streaming and lo > t_n:

        def streamed(t_acc: float) -> bool:
            if sent is not None:
                return shaped_command_report(limits, profile, shaper, t_acc, h, sent=sent,
                                             rule="streaming").limits_ok  # fmt: skip
            r = ztd_shape(profile, shaper, t_acc, h, "streaming")
            return path_command_report(limits, r.s, r.sd, r.sdd, profile.length).limits_ok

        if not streamed(lo):
            lo, _ = _bisect(lambda t: True if t > t_n and streamed(t) else None, t_n, lo, tol,
                            True)  # fmt: skip
            msg = (f"{msg}; lowered to t_acc = {lo:.4f} s where the clock-driven block's "
                   "streaming command holds them too")  # fmt: skip
            lo_rep = raw(lo)
        if sent is not None and lo > t_n:  # the command the clock-driven block sends
            lo_rep = shaped_command_report(limits, profile, shaper, lo, h, sent=sent,
                                           rule="streaming")  # fmt: skip
    return choice(lo, lo_rep, True, msg)


def _bisect(
    feasible: Callable[[float], _R | None], lo: float, hi: float, tol: float, lo_value: _R
) -> tuple[float, _R]:
    """Bisect [lo, hi] to ``tol``: lo stays feasible (its value kept), hi not."""
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        value = feasible(mid)
        if value is not None:
            lo, lo_value = mid, value
        else:
            hi = mid
    return lo, lo_value


def _found(t_acc: float, t_n: float, T: float) -> str:
    """The search's one line on a t_acc found within the limits."""
    if t_acc >= t_n:
        return (
            f"t_acc = {t_acc:.4f} s >= t_n = {t_n:.4f} s: zero delay, the move ends at "
            f"{T - t_acc + t_n:.4f} s ({t_acc - t_n:.4f} s before the unshaped {T:.4f} s)"
        )
    return (
        f"t_acc = {t_acc:.4f} s < t_n = {t_n:.4f} s: the headroom leaves a delay of "
        f"{t_n - t_acc:.4f} s (the move ends at {T - t_acc + t_n:.4f} s)"
    )


def _stretched(
    raw: Callable[[float], LimitReport],
    report: Callable[[float], LimitReport | None],
    choice: Callable[[float, LimitReport, bool, str], TAccChoice],
    rep0: LimitReport,
    T: float,
    t_n: float,
    t_acc_min: float,
    tol: float,
) -> TAccChoice:
    """Where even t_acc = 0 breaks a limit: the largest t_acc in [t_acc_min, 0) that keeps
    them (a stretched move), or t_acc_min with limits_ok False."""
    rep_min = raw(t_acc_min) if t_acc_min < 0.0 else rep0
    if not rep_min.limits_ok:
        return choice(
            t_acc_min,
            rep_min,
            False,
            f"even conventional shaping (t_acc = {t_acc_min:g}, delay "
            f"{t_n - t_acc_min:.4g} s) breaks a limit: {rep_min.worst}; plan a slower move",
        )
    lo, lo_rep = _bisect(report, t_acc_min, 0.0, tol, rep_min)
    return choice(
        lo,
        lo_rep,
        True,
        f"t_acc = {lo:.4f} s < 0: the shaped command breaks a limit even uncompressed, "
        f"so it is stretched; delay {t_n - lo:.4f} s (the move ends at {T - lo + t_n:.4f} s)",
    )


T_ACC_MARGIN_S = 0.02
"""t_acc of a shaper designed at run time, at least its duration t_n plus this margin [s]."""


def t_acc_for_shaper(t_acc: float, t_n: float) -> float:
    """A fixed t_acc [s] for a shaper of duration ``t_n`` [s] designed at run time.

    max(t_acc, t_n + T_ACC_MARGIN_S): paper eq. 11 needs t_n < t_acc, and a shaper
    designed for a low mode can outlast the t_acc given for another; with the margin the
    move still ends before the unshaped one (zero delay).
    """
    return max(t_acc, t_n + T_ACC_MARGIN_S)
