"""The one t_acc search (zts_fmu.blocks.t_acc): its streaming check, the scheduled search
over it, and the fixed t_acc of a shaper designed at run time."""

import pytest

from zts_fmu.blocks.scheduling import (
    SCHEDULED_STRETCH,
    TimeSchedule,
    largest_scheduled_t_acc,
    scheduled_shape,
)
from zts_fmu.blocks.t_acc import T_ACC_MARGIN_S, largest_t_acc, t_acc_for_shaper
from zts_fmu.blocks.ztd import ztd_shape
from zts_fmu.motion.limits import HardLimits, path_command_report
from zts_fmu.motion.profiles import make_profile
from zts_fmu.shaping.design import zv
from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper

H = 1e-3
SI = Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES)
TRAPEZOID = make_profile("trapezoid", 1.0, 1.0, 2.0, 10.0)


def _streaming_holds(profile, shaper, limits, t_acc):
    r = ztd_shape(profile, shaper, t_acc, H, "streaming")
    return path_command_report(limits, r.s, r.sd, r.sdd, profile.length).limits_ok


def test_streaming_lowers_t_acc_until_the_clock_forms_command_holds_the_limits():
    # the streaming rule (cubic Hermite between planner samples) overshoots the exact one
    # near a trapezoid's acceleration steps: at the exact rule's t_acc it breaks the limit
    sh = zv(4.5, 0.05)
    lim = HardLimits(path_speed=1.2, path_acc=2.6)
    exact = largest_t_acc(TRAPEZOID, sh, H, lim)
    got = largest_t_acc(TRAPEZOID, sh, H, lim, streaming=True)
    assert exact.limits_ok and got.limits_ok and got.zero_delay
    assert sh.duration < got.t_acc < exact.t_acc
    assert got.message.startswith(exact.message) and "lowered to t_acc = " in got.message
    assert not _streaming_holds(TRAPEZOID, sh, lim, exact.t_acc)
    assert _streaming_holds(TRAPEZOID, sh, lim, got.t_acc)
    assert got.delay == 0.0 and got.k == pytest.approx((1.5 - got.t_acc) / 1.5, abs=1e-15)
    assert got.report.limits_ok  # the exact rule's report at the lowered t_acc


def test_streaming_keeps_a_t_acc_whose_streaming_command_holds():
    lim = HardLimits(path_speed=1.25, path_acc=3.1)
    exact = largest_t_acc(TRAPEZOID, SI, H, lim)
    assert _streaming_holds(TRAPEZOID, SI, lim, exact.t_acc)
    assert largest_t_acc(TRAPEZOID, SI, H, lim, streaming=True) == exact


def test_the_scheduled_search_is_the_one_search_on_the_scheduled_command():
    base = zv(2.5, 0.14)
    sched = TimeSchedule((0.0, 0.3, 1.0), (0.8, 1.0, 1.3))
    prof = make_profile("trapezoid", 1.0, 1.0, 2.0, 10.0)
    lim = HardLimits(path_speed=1.25, path_acc=3.1)

    def command(t_acc, h):
        return scheduled_shape(prof, base, sched, t_acc, h, allow_delay=True)

    want = largest_t_acc(prof, base, H, lim, command=command,
                         t_n=base.duration * max(sched.ratio),
                         t_acc_min=-SCHEDULED_STRETCH * prof.duration)  # fmt: skip
    got = largest_scheduled_t_acc(prof, base, sched, H, lim)
    assert got == want and got.limits_ok
    assert got.delay == max(0.0, base.duration * 1.3 - got.t_acc)


def test_a_shaper_designed_at_run_time_gets_its_duration_and_the_margin():
    assert T_ACC_MARGIN_S == 0.02
    assert t_acc_for_shaper(0.5, 0.1766) == 0.5
    assert t_acc_for_shaper(0.2, 0.3) == 0.3 + T_ACC_MARGIN_S


@pytest.mark.parametrize("ratio", [(0.8, 1.0, 1.6), (1.6, 1.3, 1.0)], ids=["rising", "falling"])
def test_the_scheduled_search_on_what_is_sent_holds_the_sent_setpoints_differences(ratio):
    # issue 20: the scheduled command's own s_ddot left out what impulse times growing
    # along the move add to the braking (t_i dr/dt); searched on the setpoints sent (the
    # line's points at h), their differences, recomputed here with numpy, keep the limits,
    # and the block's own s_ddot now carries that term (it agrees with them)
    import numpy as np

    from zts_fmu.motion.limits import CommandMap
    from zts_fmu.motion.paths import LinePath

    base = zv(2.5, 0.14)
    sched = TimeSchedule((0.0, 0.5, 1.0), ratio)
    prof = make_profile("trapezoid", 1.0, 1.0, 2.0, 10.0)
    lim = HardLimits(path_speed=1.0, path_acc=2.0)  # no headroom: the shaper pays a delay
    line = LinePath([1.8, -0.5, 0.8], [1.8, 0.5, 0.8])
    got = largest_scheduled_t_acc(prof, base, sched, H, lim, sent=CommandMap(line))
    assert got.limits_ok
    r = scheduled_shape(prof, base, sched, got.t_acc, H, allow_delay=True)
    p = line.positions(np.concatenate([r.s[:1], r.s, r.s[-1:]]))  # held at rest either side
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) / H
    a = np.linalg.norm(np.diff(p, 2, axis=0), axis=1) / H**2
    assert v.max() <= 1.0 * (1 + 1e-6) and a.max() <= 2.0 * (1 + 1e-6)
    assert a.max() >= 2.0 * (1 - 1e-3)  # the bisection ends at the limit, to its tol
    # the block's own s_ddot (the d t_i/dt terms in it) against the sent differences
    assert np.abs(r.sdd).max() * line.length == pytest.approx(a.max(), rel=2e-3)
