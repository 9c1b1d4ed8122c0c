"""The offline zero-time-delay function: paper eq. 11-12, the fixed-step rule, bad input."""

import math

import numpy as np
import pytest
from support import PAPER_SI as SI

from zts_fmu.blocks.ztd import ZtdError, delayed_shape, impulse_grid, ztd_shape
from zts_fmu.errors import ZtsError
from zts_fmu.motion.profiles import JerkLimitedProfile, QuinticProfile, TrapezoidProfile
from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper

ZV = Shaper([0.6, 0.4], [0.0, 0.111], name="zv")
H = 1e-3


def _reference_profile():
    return JerkLimitedProfile(1.0, 1.0, 2.0, 10.0)


def _quintic(u):
    u = min(max(u, 0.0), 1.0)
    return 10 * u**3 - 15 * u**4 + 6 * u**5


@pytest.mark.parametrize("rule", ["exact", "streaming"])
@pytest.mark.parametrize("t_acc", [0.18, 0.2, 0.5, 1.2])
def test_end_time_and_no_delay(rule, t_acc):
    prof = _reference_profile()
    res = ztd_shape(prof, SI, t_acc, H, rule)
    T, t_n = prof.duration, SI.duration
    expected = T - t_acc + t_n
    # Exact rule: within one step; the streaming rule waits one more step for its sample.
    assert 0.0 <= res.end_time - expected <= H * (1 if rule == "exact" else 2) + 1e-12
    assert res.end_time < T
    assert res.s[-1] == pytest.approx(1.0, abs=1e-12)
    # Not done earlier: the last impulse reads the moving profile until the step at or
    # just after T - t_acc + t_n, for both rules; the streaming rule raises its done flag
    # one step after the exact rule, so its record is one sample longer at 1.
    first_at_one = int(np.argmax(res.s >= 1.0 - 1e-12))
    assert 0.0 <= first_at_one * H - expected < H + 1e-12
    assert res.s[first_at_one - 1] < 1.0 - 1e-12
    assert len(res.s) - first_at_one == (1 if rule == "exact" else 2)
    assert res.k == pytest.approx((T - t_acc) / T, abs=1e-15)  # paper eq. 11


@pytest.mark.parametrize("rule", ["exact", "streaming"])
@pytest.mark.parametrize(
    "prof",
    [_reference_profile(), QuinticProfile(1.4), TrapezoidProfile(1.2, 0.2)],
    ids=["jerk", "quintic", "trapezoid"],
)
def test_monotonic_inside_unit_interval(rule, prof):
    for shaper in (SI, ZV):
        res = ztd_shape(prof, shaper, 0.25, H, rule)
        assert np.all(np.diff(res.s) >= -1e-15)
        assert res.s.min() >= -1e-15 and res.s.max() <= 1.0 + 1e-12
        # Shaping never exceeds the compressed profile's peak speed (A_i > 0, sum 1).
        t = np.linspace(0, prof.duration, 20001)
        peak = np.max(prof.evaluate(t)[1]) / res.k
        assert res.sd.max() <= peak * (1 + 1e-9)


def test_exact_rule_equals_paper_eq12_by_hand():
    T, t_acc = 1.3, 0.3
    res = ztd_shape(QuinticProfile(T), SI, t_acc, H)
    k = (T - t_acc) / T
    for n in range(0, res.n_done + 1, 37):
        tp = n * H
        S = sum(
            a * _quintic((tp - ti) / k / T) * (1.0 if tp >= ti else 0.0)
            for a, ti in zip(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, strict=True)
        )
        assert res.s[n] == pytest.approx(S, abs=1e-14)


def test_exact_rule_uses_exact_impulse_times():
    # An impulse between steps is not rounded: shift the shaper by half a step.
    off = Shaper([0.5, 0.5], [0.0, 0.1005])
    res = ztd_shape(QuinticProfile(1.0), off, 0.3, H)
    k = 0.7
    n = 400
    S = 0.5 * _quintic(n * H / k) + 0.5 * _quintic((n * H - 0.1005) / k)
    assert res.s[n] == pytest.approx(S, abs=1e-15)


def test_streaming_close_to_exact_on_reference_move():
    prof = _reference_profile()
    ex = ztd_shape(prof, SI, 0.2, H, "exact")
    st = ztd_shape(prof, SI, 0.2, H, "streaming")
    m = ex.s.size
    assert np.max(np.abs(ex.s - st.s[:m])) < 1e-9  # the rule's stated bound
    assert np.max(np.abs(ex.sd - st.sd[:m])) < 1e-6
    assert np.all(st.s[m - 1 :] == pytest.approx(1.0, abs=1e-12))
    q = QuinticProfile(1.7)
    ex = ztd_shape(q, SI, 0.2, H, "exact")
    st = ztd_shape(q, SI, 0.2, H, "streaming")
    assert np.max(np.abs(ex.s - st.s[: ex.s.size])) < 1e-9


def test_streaming_exact_for_piecewise_cubic_on_the_grid():
    # With impulses on the step grid and a quintic sampled densely, Hermite error is O(h^4);
    # with a trapezoid (piecewise quadratic) it is exact except next to its 4 knots.
    grid = Shaper([0.25, 0.5, 0.25], [0.0, 0.05, 0.1])
    prof = TrapezoidProfile(1.0, 0.25)
    ex = ztd_shape(prof, grid, 0.2, H, "exact")
    st = ztd_shape(prof, grid, 0.2, H, "streaming")
    diff = np.abs(ex.s - st.s[: ex.s.size])
    assert np.count_nonzero(diff > 1e-14) <= 4 * 3 * 3
    assert diff.max() < 1e-7


def test_impulse_grid():
    ms, fs = impulse_grid(SI, H)
    assert ms == [0, 89, 176]
    assert fs[0] == 0.0 and fs[1] == pytest.approx(0.1, abs=1e-9)
    assert fs[2] == pytest.approx(0.6, abs=1e-9)
    ms, fs = impulse_grid(Shaper([0.5, 0.5], [0.0, 0.1]), H)
    assert ms == [0, 100] and fs == [0.0, 0.0]


def test_delayed_baseline_ends_late():
    prof = _reference_profile()
    res = delayed_shape(prof, SI, H)
    assert abs(res.end_time - (prof.duration + SI.duration)) <= H
    assert res.s[-1] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize(
    "t_acc, match",
    [
        (0.1766, r"t_acc = 0.1766 s must satisfy t_n < t_acc < T.*t_n = 0.1766.*T = 1.7"),
        (0.1, r"t_acc = 0.1 s must satisfy"),
        (1.7, r"t_acc = 1.7 s must satisfy"),
        (2.5, r"T = 1.7"),
        (float("nan"), r"t_acc = nan s: it must be finite"),
        (float("inf"), r"t_acc = inf"),
    ],
)
def test_bad_t_acc(t_acc, match):
    with pytest.raises(ZtdError, match=match):
        ztd_shape(_reference_profile(), SI, t_acc, H)


def test_bad_step_and_rule():
    prof = _reference_profile()
    for h in (0.0, -1e-3, math.nan, math.inf):
        with pytest.raises(ZtdError, match="step h"):
            ztd_shape(prof, SI, 0.2, h)
    with pytest.raises(ZtdError, match="'fast'"):
        ztd_shape(prof, SI, 0.2, H, "fast")
    assert issubclass(ZtdError, ZtsError) and issubclass(ZtdError, ValueError)
