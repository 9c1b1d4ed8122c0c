"""Rest-to-rest profiles: the rule's closed forms, Ruckig cross-check, limits, bad input."""

import math

import numpy as np
import pytest

from zts_fmu.errors import ProfileError, ZtsError
from zts_fmu.motion.profiles import (
    JerkLimitedProfile,
    QuinticProfile,
    TrapezoidProfile,
    make_profile,
)

PROFILES = [
    QuinticProfile(1.7),
    TrapezoidProfile(1.3, 0.3),
    TrapezoidProfile(2.0, 0.5),
    JerkLimitedProfile(1.0, 1.0, 2.0, 10.0),
    JerkLimitedProfile(0.05, 1.0, 2.0, 10.0),  # short: neither v nor a reached
]


@pytest.mark.parametrize("prof", PROFILES, ids=lambda p: type(p).__name__)
def test_rest_to_rest_and_scalar_equals_vector(prof):
    T = prof.duration
    assert prof.eval(-1.0) == (0.0, 0.0, 0.0)
    assert prof.eval(0.0) == (0.0, 0.0, 0.0)
    assert prof.eval(T) == (1.0, 0.0, 0.0)
    assert prof.eval(T + 5.0) == (1.0, 0.0, 0.0)
    t = np.linspace(-0.1, T + 0.1, 2001)
    s, sd, sdd = prof.evaluate(t)
    scalar = np.array([prof.eval(x) for x in t.tolist()])
    np.testing.assert_array_equal(scalar[:, 0], s)
    np.testing.assert_array_equal(scalar[:, 1], sd)
    np.testing.assert_array_equal(scalar[:, 2], sdd)
    assert np.all(np.diff(s) >= 0.0)
    # Continuity of s and ds/dt at the ends (rest to rest).
    eps = 1e-7
    assert prof.eval(eps)[0] < 1e-9 and 1.0 - prof.eval(T - eps)[0] < 1e-9


@pytest.mark.parametrize("prof", PROFILES, ids=lambda p: type(p).__name__)
def test_derivatives_integrate_back(prof):
    # s(t) = int sd, sd(t) = int sdd (trapezoid rule on a fine grid, error O(dt^2)).
    t = np.linspace(0.0, prof.duration, 200001)
    s, sd, sdd = prof.evaluate(t)
    dt = t[1] - t[0]
    s_int = np.concatenate(([0.0], np.cumsum(0.5 * (sd[1:] + sd[:-1]) * dt)))
    sd_int = np.concatenate(([0.0], np.cumsum(0.5 * (sdd[1:] + sdd[:-1]) * dt)))
    np.testing.assert_allclose(s_int, s, atol=1e-8)
    # Jumps of d2s/dt2 (trapezoid knots) cost at most one step's area each.
    np.testing.assert_allclose(sd_int, sd, atol=4.0 * np.max(np.abs(sdd)) * dt + 1e-9)


def test_quintic_closed_form():
    T = 2.0
    p = QuinticProfile(T)
    s, sd, sdd = p.eval(1.0)
    assert s == pytest.approx(0.5, abs=1e-15)
    assert sd == pytest.approx(15.0 / 8.0 / T, abs=1e-15)
    assert sdd == pytest.approx(0.0, abs=1e-15)
    u = 0.3
    assert p.eval(u * T)[0] == pytest.approx(10 * u**3 - 15 * u**4 + 6 * u**5, abs=1e-15)


def test_trapezoid_as_the_rule_defines_it():
    T, r = 1.6, 0.25
    p = TrapezoidProfile(T, r)
    v = 1.0 / (T * (1.0 - r))
    a = v / (r * T)
    assert p.eval(T / 2) == pytest.approx((0.5, v, 0.0), abs=1e-15)
    assert p.eval(0.1) == pytest.approx((0.5 * a * 0.01, a * 0.1, a), abs=1e-15)
    assert p.eval(T - 0.1) == pytest.approx((1 - 0.5 * a * 0.01, a * 0.1, -a), abs=1e-15)
    # Knots are continuous in s and ds/dt.
    for knot in (r * T, T - r * T):
        lo, hi = p.eval(knot - 1e-12), p.eval(knot + 1e-12)
        assert lo[0] == pytest.approx(hi[0], abs=1e-11)
        assert lo[1] == pytest.approx(hi[1], abs=1e-10)


def test_trapezoid_from_limits():
    p = TrapezoidProfile.from_limits(1.0, 1.0, 2.0)
    assert p.duration == pytest.approx(1.5, abs=1e-15)  # L/v + v/a
    assert p.v_peak * p.length == pytest.approx(1.0, rel=1e-14)
    assert p.a_max * p.length == pytest.approx(2.0, rel=1e-14)
    tri = TrapezoidProfile.from_limits(0.1, 1.0, 2.0)  # v^2/a > L: triangle
    assert tri.ramp_fraction == 0.5
    assert tri.duration == pytest.approx(2 * math.sqrt(0.05), abs=1e-15)
    assert tri.a_max * tri.length == pytest.approx(2.0, rel=1e-14)


def test_jerk_limited_reference_move():
    p = JerkLimitedProfile(1.0, 1.0, 2.0, 10.0)
    # Both limits reached: T = L/v + v/a + a/j.
    assert p.duration == pytest.approx(1.0 + 0.5 + 0.2, abs=1e-12)
    t = np.linspace(0.0, p.duration, 3001)
    s, sd, sdd = p.evaluate(t)
    assert np.max(sd) == pytest.approx(1.0, abs=1e-12)
    assert np.max(np.abs(sdd)) == pytest.approx(2.0, abs=1e-12)
    rng = np.random.default_rng(1)
    for x in rng.uniform(0.0, p.duration, 500).tolist():
        np.testing.assert_allclose(p.eval(x), p.ruckig_at_time(x), atol=1e-12)


def test_jerk_limited_short_move_respects_limits():
    p = JerkLimitedProfile(0.05, 1.0, 2.0, 10.0)
    t = np.linspace(0.0, p.duration, 20001)
    s, sd, sdd = p.evaluate(t)
    assert np.max(sd) * 0.05 <= 1.0 + 1e-12
    assert np.max(np.abs(sdd)) * 0.05 <= 2.0 + 1e-12
    jerk = np.diff(sdd) / np.diff(t) * 0.05
    assert np.max(np.abs(jerk)) <= 10.0 * (1 + 1e-6)


def test_make_profile_kinds():
    assert make_profile("jerk", 1.0, 1.0, 2.0, 10.0).duration == pytest.approx(1.7)
    assert make_profile("trapezoid", 1.0, 1.0, 2.0).duration == pytest.approx(1.5)
    q = make_profile("quintic", 1.0, 1.0, 2.0)
    t = np.linspace(0, q.duration, 10001)
    s, sd, sdd = q.evaluate(t)
    assert np.max(sd) <= 1.0 + 1e-12 and np.max(np.abs(sdd)) <= 2.0 + 1e-9
    assert max(np.max(sd), np.max(np.abs(sdd)) / 2.0) == pytest.approx(1.0, rel=1e-6)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: QuinticProfile(0.0), "duration = 0.0"),
        (lambda: QuinticProfile(float("nan")), "duration = nan"),
        (lambda: TrapezoidProfile(1.0, 0.6), "ramp_fraction = 0.6"),
        (lambda: TrapezoidProfile.from_limits(1.0, -1.0, 2.0), "vmax = -1.0"),
        (lambda: JerkLimitedProfile(0.0, 1.0, 2.0, 10.0), "length = 0.0"),
        (lambda: JerkLimitedProfile(1.0, 1.0, 2.0, float("inf")), "jmax = inf"),
        (lambda: make_profile("cubic", 1.0, 1.0, 1.0), "'cubic'"),
        (lambda: make_profile("jerk", 1.0, 1.0, 1.0), "needs jmax"),
    ],
)
def test_bad_input(make, match):
    with pytest.raises(ProfileError, match=match) as info:
        make()
    assert isinstance(info.value, ZtsError) and isinstance(info.value, ValueError)


@pytest.mark.parametrize("kind", ["trapezoid", "jerk", "quintic"])
def test_on_a_curve_the_planned_acceleration_vector_stays_within_the_limit(kind):
    # a_t^2 + (v^2 / r)^2 <= a^2 at every instant (the speed through the curve at most
    # sqrt(a r)), and the peak is reached: no slower than it must be
    import math

    import numpy as np

    from zts_fmu.motion.profiles import curve_limits, make_profile

    L, r, vmax, amax = 1.103, 0.725, 1.0, 2.0
    prof = make_profile(kind, L, vmax, amax, 10.0, radius=r)
    t = np.linspace(0.0, prof.duration, 40001)
    _, sd, sdd = prof.evaluate(t)
    v, a_t = L * sd, L * sdd
    vec = np.hypot(a_t, v * v / r)
    assert vec.max() <= amax * (1 + 1e-6)
    if kind == "trapezoid":  # the ramp ends at v_c with a_c: the vector at its limit (the
        # jerk-limited ramp is past its peak by then, the quintic is timed by its speed here)
        assert vec.max() >= amax * (1 - 2e-3)
    assert v.max() <= min(vmax, math.sqrt(amax * r)) * (1 + 1e-9)
    straight = make_profile(kind, L, vmax, amax, 10.0)
    assert prof.duration >= straight.duration  # the quintic here is timed by its speed
    if kind != "quintic":
        assert prof.duration > straight.duration
    if kind != "quintic":
        vc, ac = curve_limits(kind, L, vmax, amax, 10.0, r)
        assert ac**2 + (vc * vc / r) ** 2 == pytest.approx(amax**2, rel=1e-12)
    assert curve_limits(kind, L, vmax, amax, 10.0, math.inf) == (vmax, amax)


def test_a_jerk_tuned_to_a_mode_is_derated_on_a_curve_with_its_own_jerk():
    # jerk_tuned's ramp lasts one period of the mode (j = a f): derated for the vector with
    # that jerk, not the jerk_limited variant's j_max, it keeps |a| <= a_max and is the
    # fastest such profile (the held-out arc: r = 0.725 m, L = 1.103 m, f = 2.5 Hz)
    import numpy as np

    from zts_fmu.motion.profiles import JerkLimitedProfile, ProfileError, curve_limits

    L, r, vmax, amax, f = 1.103, 0.725, 1.0, 2.0, 2.5
    vc, ac = curve_limits("jerk", L, vmax, amax, None, r, jerk_per_acc=f)
    tuned = JerkLimitedProfile(L, vc, ac, ac * f)
    t = np.linspace(0.0, tuned.duration, 40001)
    _, sd, sdd = tuned.evaluate(t)
    vec = np.hypot(L * sdd, (L * sd) ** 2 / r)
    assert ac**2 + (vc * vc / r) ** 2 == pytest.approx(amax**2, rel=1e-12)
    assert vec.max() <= amax * (1 + 1e-6)
    # the pair planned for j_max = 10 m/s^3, then tuned, is slower
    v10, a10 = curve_limits("jerk", L, vmax, amax, 10.0, r)
    assert (v10, a10) != (vc, ac)
    assert tuned.duration < JerkLimitedProfile(L, v10, a10, a10 * f).duration
    for x in (0.99, 1.01):  # a minimum over the cruise speed (its neighbours are slower)
        v = vc * x
        a = float(np.sqrt(amax**2 - (v * v / r) ** 2))
        assert JerkLimitedProfile(L, v, a, a * f).duration >= tuned.duration - 1e-9
    assert curve_limits("jerk", L, vmax, amax, None, np.inf, jerk_per_acc=f) == (vmax, amax)
    with pytest.raises(ProfileError, match="jerk_per_acc"):
        curve_limits("jerk", L, vmax, amax, None, r, jerk_per_acc=-1.0)


def test_a_sharp_corner_is_refused_by_the_planner():
    from zts_fmu.motion.profiles import ProfileError, make_profile

    with pytest.raises(ProfileError, match=r"sharp corner \(radius 0.0 m\)"):
        make_profile("trapezoid", 1.0, 1.0, 2.0, radius=0.0)
