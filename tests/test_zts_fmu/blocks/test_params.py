"""ZtdParams.validate(): one parameter set, checked in one place, one wording per range.

Every form that takes the zero-time-delay parameters (segment, clock and scheduled blocks,
the offline ztd_shape, the shaper FMU's table) refuses a bad value with the message of
ZtdParams.validate() itself.
"""

import pytest

from zts_fmu.blocks.block import ZeroDelayShaper
from zts_fmu.blocks.params import ZtdParams
from zts_fmu.blocks.scheduling import ScheduledClockShaper, ScheduledShaper, TimeSchedule
from zts_fmu.blocks.ztd import ztd_shape
from zts_fmu.errors import ShaperError, ZtdError
from zts_fmu.fmu.shaper import shaper_spec
from zts_fmu.fmu.table import FmuBuildError
from zts_fmu.motion.profiles import QuinticProfile
from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper

SI = Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES)
H = 1e-3
T = 1.0
PROFILE = QuinticProfile(T)
SCHEDULE = TimeSchedule((0.0, 1.0), (1.0, 1.5))
FMU_PREFIX = "shaper FMU start values: "


def _message(call) -> str:
    with pytest.raises((ZtdError, ShaperError, FmuBuildError)) as info:
        call()
    return str(info.value).removeprefix(FMU_PREFIX)


def test_a_t_acc_outside_0_T_reads_the_same_in_every_form():
    # T known: a segment's load, a clock's begin, ztd_shape, the FMU's table
    want = _message(lambda: ZtdParams(SI, H, 1.5, T).validate())
    assert "must satisfy 0 <= t_acc < T, with the move duration T = 1.0 s" in want
    for form in (
        lambda: ZeroDelayShaper(SI, H, 1.5).load(PROFILE),
        lambda: ZeroDelayShaper(SI, H, 1.5, form="clock").begin(T),
        lambda: ztd_shape(PROFILE, SI, 1.5, H, allow_delay=True),
        lambda: shaper_spec(SI, step=H, t_acc=1.5, move_duration=T),
    ):
        assert _message(form) == want
    # refused at construction, before T is known: the same words without T
    for t_acc in (-0.1, float("nan"), "fast"):
        bare = _message(lambda t=t_acc: ZtdParams(SI, H, t).validate())
        assert _message(lambda t=t_acc: ZeroDelayShaper(SI, H, t)) == bare
        assert _message(lambda t=t_acc: ZeroDelayShaper(SI, H, t, form="clock")) == bare
        known = _message(lambda t=t_acc: ZtdParams(SI, H, t, T).validate())
        assert _message(lambda t=t_acc: ztd_shape(PROFILE, SI, t, H, allow_delay=True)) == known
        assert _message(lambda t=t_acc: shaper_spec(SI, step=H, t_acc=t)) == known


def test_a_zero_delay_t_acc_names_t_n_and_T_alike():
    want = _message(lambda: ZtdParams(SI, H, 0.1, T, delay="zero").validate())
    assert "t_n < t_acc < T, with the shaper duration t_n = " in want
    assert _message(lambda: ztd_shape(PROFILE, SI, 0.1, H)) == want


def test_the_scheduled_forms_check_against_t_N_max_r_in_the_same_words():
    t_max = SI.duration * SCHEDULE.max_ratio
    bare = _message(lambda: ZtdParams(SI, H, 0.2, t_n=t_max, delay="zero").validate())
    assert "the largest t_n met along the move, t_N max r = " in bare
    assert _message(lambda: ScheduledShaper(SI, SCHEDULE, H, 0.2)) == bare
    assert _message(lambda: ScheduledClockShaper(SI, SCHEDULE, H, 0.2)) == bare
    with_T = _message(lambda: ZtdParams(SI, H, 0.2, T, t_n=t_max, delay="zero").validate())
    assert _message(lambda: ScheduledShaper(SI, SCHEDULE, H, lambda p: 0.2).load(PROFILE)) == with_T
    assert _message(
        lambda: shaper_spec(SI, step=H, t_acc=0.2, move_duration=T, profile="trapezoid",
                            schedule=SCHEDULE)
    ) == with_T  # fmt: skip
    stretched = _message(lambda: ZtdParams(SI, H, -1.5, T, t_n=t_max, delay="stretch").validate())
    blk = ScheduledShaper(SI, SCHEDULE, H, -1.5, allow_delay=True)  # T not known yet: fine
    assert _message(lambda: blk.load(PROFILE)) == stretched


def test_shaper_step_and_latency_read_the_same_in_every_form():
    neg = Shaper([1.5, -0.5], [0.0, 0.1], allow_negative=True)
    cases = {
        "shaper": (
            lambda: ZtdParams(neg, H, 0.2).validate(),
            [lambda: ztd_shape(PROFILE, neg, 0.2, H),
             lambda: ScheduledShaper(neg, SCHEDULE, H, 0.5)],
        ),
        "step": (
            lambda: ZtdParams(SI, 0.0, 0.2).validate(),
            [lambda: ZeroDelayShaper(SI, 0.0, 0.2), lambda: ztd_shape(PROFILE, SI, 0.2, 0.0),
             lambda: ZeroDelayShaper(SI, 0.0, 0.2, form="clock"),
             lambda: shaper_spec(SI, step=0.0, t_acc=0.2)],
        ),
        "latency": (
            lambda: ZtdParams(SI, H, 0.2, planner_latency=-1).validate(),
            [lambda: ZeroDelayShaper(SI, H, 0.2, form="clock", planner_latency=-1),
             lambda: ztd_shape(PROFILE, SI, 0.2, H, "streaming", planner_latency=-1),
             lambda: shaper_spec(SI, step=H, t_acc=0.2, planner_latency=-1)],
        ),
    }  # fmt: skip
    for what, (reference, forms) in cases.items():
        want = _message(reference)
        for form in forms:
            assert _message(form) == want, what
    # the forms that can prove a negative impulse (issue 21) say what the proof needs, in
    # the one wording of zts_fmu.blocks.sign_proof
    head = "impulse 2 (A_2 = -0.5 at t_2 = 0.1 s; 1 negative) is refused: a negative impulse needs"
    for form in (lambda: ZeroDelayShaper(neg, H, 0.2), lambda: shaper_spec(neg, step=H, t_acc=0.2),
                 lambda: ZeroDelayShaper(neg, H, 0.2, form="clock")):  # fmt: skip
        assert head in _message(form)


def test_validate_returns_the_checked_set():
    p = ZtdParams(SI, 1e-3, 0, 1, 0).validate()
    assert (p.h, p.t_acc, p.T, p.planner_latency) == (1e-3, 0.0, 1.0, 0)
    assert type(p.t_acc) is float and type(p.T) is float
    assert p.longest_t_n == SI.duration
