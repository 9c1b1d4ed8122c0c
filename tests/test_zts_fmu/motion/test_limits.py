"""Hard limits: peaks of commands against them, and the largest t_acc within them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from support import PAPER_SI

from zts_fmu.blocks.t_acc import largest_t_acc, shaped_command_report
from zts_fmu.blocks.ztd import ZtdError, delayed_shape, ztd_shape
from zts_fmu.motion.limits import (
    LIMIT_RTOL,
    HardLimits,
    LimitsError,
    command_report,
    joint_command_report,
    path_command_report,
    path_joint_map,
)
from zts_fmu.motion.profiles import TrapezoidProfile
from zts_fmu.shaping.shaper import Shaper

ONE = Shaper([1.0], [0.0])


def _trapezoid():
    # T = 2 s, ramps of 0.5 s, 1.5 m: v = L / (T (1 - r)) = 1 m/s, a = v / (r T) = 2 m/s^2
    return TrapezoidProfile(2.0, 0.25, length=1.5)


def test_trapezoid_peaks_are_its_known_values():
    p = _trapezoid()
    t = np.arange(0, 2001) * 1e-3
    s, sd, sdd = p.evaluate(t)
    rep = path_command_report(HardLimits(path_speed=1.0, path_acc=2.0), s, sd, sdd, p.length)
    assert rep.peak_path_speed == pytest.approx(1.0, rel=1e-12)
    assert rep.peak_path_acc == pytest.approx(2.0, rel=1e-12)
    assert rep.limit_ratio == pytest.approx(1.0, rel=1e-12)
    assert rep.limits_ok and rep.worst == "ok"


@pytest.mark.parametrize("t_acc", [0.2, 0.5, 1.0])
def test_compression_by_k_scales_peaks_by_1_over_k_and_k2(t_acc):
    p = _trapezoid()
    k = (p.duration - t_acc) / p.duration  # paper eq. 11
    # one impulse at 0: the shaped command is the compressed profile itself
    r = ztd_shape(p, ONE, t_acc, 1e-3 * k, "exact")
    lim = HardLimits(path_speed=1.0, path_acc=2.0)
    rep = path_command_report(lim, r.s, r.sd, r.sdd, p.length)
    assert rep.peak_path_speed == pytest.approx(1.0 / k, rel=1e-12)
    assert rep.peak_path_acc == pytest.approx(2.0 / k**2, rel=1e-12)
    assert rep.ratios["path_acc"] == pytest.approx(1.0 / k**2, rel=1e-12)
    assert not rep.limits_ok
    assert rep.worst == f"a +{(1 / k**2 - 1) * 100:.0f} %"


def test_overrun_text_and_worst_limit():
    lim = HardLimits(path_speed=1.0, path_acc=2.0)
    rep = command_report(lim, path_speed=[1.15], path_acc=[2.1])
    assert rep.worst == "v +15 %"
    assert rep.worst_limit == "path_speed"
    assert rep.limit_ratio == pytest.approx(1.15)
    lim = HardLimits(joint_speed=[1.0, 2.0], joint_acc=[10.0, 10.0])
    rep = command_report(lim, qd=[[0.5, 2.064]], qdd=[[1.0, -3.0]])
    assert rep.worst == "qd2 +3.2 %" and rep.worst_limit == "joint_speed[1]"
    assert rep.to_dict()["limits"] == "qd2 +3.2 %"
    ok = command_report(lim, qd=[[0.5, 2.0 * (1 + LIMIT_RTOL / 2)]])
    assert ok.limits_ok


def test_bad_limits_name_the_value():
    with pytest.raises(LimitsError, match=r"path_speed = -1: it must be a finite number > 0"):
        HardLimits(path_speed=-1)
    with pytest.raises(LimitsError, match=r"joint_acc\[2\] = nan"):
        HardLimits(joint_acc=[1.0, 2.0, float("nan")])
    with pytest.raises(LimitsError, match="different lengths"):
        HardLimits(joint_speed=[1.0, 2.0], joint_acc=[1.0])
    with pytest.raises(LimitsError, match="give a joint_map"):
        path_command_report(HardLimits(joint_speed=[1.0]), [0.0], [0.0], [0.0], 1.0)


def test_joint_command_peaks_of_a_sinusoid_by_differences():
    h, w, amp = 1e-3, 2 * math.pi * 1.5, 0.3
    t = np.arange(0, 4001) * h
    q = np.column_stack([amp * np.sin(w * t), np.zeros(t.size)])
    tcp = np.column_stack([amp * np.sin(w * t), np.zeros(t.size), np.zeros(t.size)])
    lim = HardLimits(path_speed=10, path_acc=100, joint_speed=[10, 10], joint_acc=[100, 100])
    rep = joint_command_report(lim, q, h, tcp=tcp)
    # central differences: relative error (w h)^2 / 6 per derivative
    err = (w * h) ** 2
    assert rep.peak_joint_speed[0] == pytest.approx(amp * w, rel=err)
    assert rep.peak_joint_acc[0] == pytest.approx(amp * w * w, rel=2 * err)
    assert rep.peak_path_speed == pytest.approx(amp * w, rel=err)
    assert rep.peak_path_acc == pytest.approx(amp * w * w, rel=2 * err)


def test_allow_delay_generalises_eq_11():
    p = _trapezoid()
    h = 1e-3
    d = delayed_shape(p, PAPER_SI, h)
    z = ztd_shape(p, PAPER_SI, 0.0, h, allow_delay=True)
    np.testing.assert_array_equal(z.s, d.s)
    np.testing.assert_array_equal(z.sd, d.sd)
    z = ztd_shape(p, PAPER_SI, 0.1, h, allow_delay=True)  # t_acc < t_n = 0.1766 s
    assert z.end_time == pytest.approx(p.duration - 0.1 + PAPER_SI.duration, abs=h)
    with pytest.raises(ZtdError, match="t_acc = 0.1 s must satisfy t_n < t_acc < T"):
        ztd_shape(p, PAPER_SI, 0.1, h)
    with pytest.raises(ZtdError, match=r"t_acc = -0.1 s must satisfy 0 <= t_acc < T"):
        ztd_shape(p, PAPER_SI, -0.1, h, allow_delay=True)


def test_largest_t_acc_single_impulse_is_the_closed_form():
    p = _trapezoid()
    lim = HardLimits(path_speed=1.25, path_acc=3.1)
    c = largest_t_acc(p, ONE, 1e-3, lim, tol=1e-6)
    # 1/k <= 1.25 and 1/k^2 <= 3.1 / 2: k >= max(0.8, sqrt(2 / 3.1))
    k_star = max(1 / 1.25, math.sqrt(2 / 3.1))
    assert c.t_acc == pytest.approx(p.duration * (1 - k_star), abs=2e-6)
    assert c.limits_ok and c.zero_delay and c.delay == 0.0
    assert c.report.limit_ratio <= 1 + LIMIT_RTOL


def test_largest_t_acc_without_headroom_leaves_the_shaper_delay():
    p = _trapezoid()
    lim = HardLimits(path_speed=1.0, path_acc=2.0)  # the programmed profile: no headroom
    c = largest_t_acc(p, PAPER_SI, 1e-3, lim, tol=1e-5)
    assert not c.zero_delay
    assert c.t_acc < 2e-3  # shaped cruise speed is 1/k: any compression breaks v
    assert c.delay == pytest.approx(PAPER_SI.duration - c.t_acc)
    assert "delay" in c.message


def test_largest_t_acc_is_the_edge_of_the_feasible_interval():
    p = _trapezoid()
    lim = HardLimits(path_speed=1.25, path_acc=3.1)
    tol = 1e-5
    c = largest_t_acc(p, PAPER_SI, 1e-3, lim, tol=tol)
    assert c.zero_delay and c.limits_ok
    assert c.end_time == pytest.approx(p.duration - c.t_acc + PAPER_SI.duration)
    above = shaped_command_report(lim, p, PAPER_SI, c.t_acc + 2 * tol, 1e-3)
    assert not above.limits_ok
    # the shaped command (an average of the compressed one) has at most its peaks
    k = c.k
    assert c.report.peak_path_speed <= 1.0 / k * (1 + 1e-12)


def test_largest_t_acc_when_not_even_conventional_shaping_holds():
    p = _trapezoid()
    c = largest_t_acc(p, PAPER_SI, 1e-3, HardLimits(path_speed=0.9))
    assert not c.limits_ok and c.t_acc == 0.0
    assert "v +11 %" in c.message


def test_largest_t_acc_on_a_given_command_is_the_default_search_on_the_same_command():
    # the command hook: handing in eq. 11-12's own command changes nothing
    p = _trapezoid()
    lim = HardLimits(path_speed=1.25, path_acc=3.1)

    def command(t_acc, h):
        return ztd_shape(p, PAPER_SI, t_acc, h, "exact", allow_delay=True)

    a = largest_t_acc(p, PAPER_SI, 1e-3, lim, tol=1e-5)
    b = largest_t_acc(p, PAPER_SI, 1e-3, lim, tol=1e-5, command=command)
    assert a.t_acc == b.t_acc and a.report.to_dict() == b.report.to_dict()


def _stretched(p, t_acc, h):
    """One impulse at k = (T - t_acc)/T, t_acc < 0 allowed: s(t) = S(t / k) (eq. 11)."""
    from zts_fmu.blocks.ztd import ZtdResult

    T = p.duration
    k = (T - t_acc) / T
    n = int(math.ceil(k * T / h - 1e-9))
    t = np.arange(n + 1) * h
    s, sd, sdd = p.evaluate(np.minimum(t / k, T))
    return ZtdResult(t, s, sd / k, sdd / k**2, k, t_acc, n, n * h, "stretched")


def test_largest_t_acc_stretches_where_even_t_acc_0_breaks_a_limit():
    # a hard speed of 0.9 m/s below the programmed 1 m/s: 1/k <= 0.9 needs k >= 1/0.9,
    # t_acc = T (1 - k) = -T / 9, the closed form; t_n states the longest shaper met
    p = _trapezoid()
    T = p.duration
    lim = HardLimits(path_speed=0.9)
    c = largest_t_acc(p, ONE, 1e-3, lim, tol=1e-6, t_acc_min=-0.2 * T, t_n=0.05,
                      command=lambda ta, h: _stretched(p, ta, h))  # fmt: skip
    assert c.limits_ok and "stretched" in c.message
    assert c.t_acc == pytest.approx(-T / 9, abs=2e-6)
    assert c.delay == pytest.approx(0.05 + T / 9, abs=2e-6)
    assert c.report.peak_path_speed <= 0.9 * (1 + LIMIT_RTOL)
    # not even the most stretched move holds 0.7 m/s: k would need 1/0.7 > 1.2
    c = largest_t_acc(p, ONE, 1e-3, HardLimits(path_speed=0.7), t_acc_min=-0.2 * T,
                      command=lambda ta, h: _stretched(p, ta, h))  # fmt: skip
    assert not c.limits_ok and c.t_acc == -0.2 * T
    with pytest.raises(LimitsError, match="t_acc_min = 0.5 s"):
        largest_t_acc(p, ONE, 1e-3, lim, t_acc_min=0.5)


@pytest.mark.slow
def test_joint_map_and_sampled_joint_command_agree_on_the_reference_line():
    from modelica_like_models.robot import (
        JOINT_MAX_ACC,
        JOINT_MAX_SPEED,
        JOINT_MAX_TORQUE,
        Q0,
        R_TOOL_DOWN,
        build_model,
        rigid_inverse_dynamics,
    )
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.paths import LinePath

    path = LinePath((1.8, -0.5, 0.8), (1.8, 0.5, 0.8), R_TOOL_DOWN)
    kin = Kinematics(build_model(), "tcp")
    q0 = kin.ik(path.positions([0.0])[0], R_TOOL_DOWN, Q0)
    jm = path_joint_map(path, kin, q0)
    p = TrapezoidProfile.from_limits(1.0, 1.0, 2.0)
    lim = HardLimits(1.0, 2.0, JOINT_MAX_SPEED, JOINT_MAX_ACC, JOINT_MAX_TORQUE)
    idyn = rigid_inverse_dynamics()
    h = 1e-3
    r = ztd_shape(p, PAPER_SI, 0.2, h)
    a = path_command_report(lim, r.s, r.sd, r.sdd, 1.0, joint_map=jm, inverse_dynamics=idyn)
    q = kin.ik_path(path.positions(r.s), path.rotations(r.s), q0)
    tcp = np.array([kin.fk(x)[0] for x in q])
    b = joint_command_report(lim, q, h, tcp=tcp, inverse_dynamics=idyn)
    np.testing.assert_allclose(a.peak_joint_speed, b.peak_joint_speed, rtol=1e-3, atol=1e-6)
    assert a.peak_path_speed == pytest.approx(b.peak_path_speed, rel=1e-3)
    # the chain rule is exact where the differences are not: acceleration to 2 %
    assert a.peak_path_acc == pytest.approx(b.peak_path_acc, rel=0.02)
    np.testing.assert_allclose(a.peak_joint_torque, b.peak_joint_torque, rtol=0.01)
    assert a.worst == b.worst  # the compression breaks the path limits
    assert a.worst_limit == "path_acc"


@pytest.mark.slow
def test_zts_shape_t_acc_auto_checks_the_shaped_command(capsys):
    import json

    from cosim.cli import main

    argv = ["shape", "--t-acc", "auto", "--profile", "trapezoid", "--json"]
    argv += ["--vmax", "0.5", "--amax", "1.0"]  # slow: the joint limits are far
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    auto = out["t_acc_auto"]
    t_n = out["shaper"]["duration"]
    assert out["t_acc"] == auto["t_acc"]
    assert auto["delay"] == pytest.approx(max(0.0, t_n - auto["t_acc"]))
    assert auto["shaped_limits_ok"] and auto["shaped_limit_ratio"] <= 1 + LIMIT_RTOL
    # the programmed trapezoid meets its path limits exactly: no compression fits, so the
    # shaped move keeps the whole shaper delay (what zero delay costs without headroom)
    assert auto["t_acc"] < 1e-3 and not auto["zero_delay"]
    assert out["ztd"]["end_time"] == pytest.approx(out["T"] - auto["t_acc"] + t_n, abs=1e-3)


def test_sampled_peaks_get_the_differencing_margin():
    from zts_fmu.motion.limits import SAMPLED_RTOL

    h = 1e-3
    t = np.arange(0, 1001) * h
    q = (0.5 * (1 + 5e-4) * t**2)[:, None]  # qdd = 1 + 5e-4 against a limit of 1
    lim = HardLimits(joint_acc=[1.0])
    assert joint_command_report(lim, q, h).limits_ok  # within SAMPLED_RTOL = 1e-3
    assert 5e-4 < SAMPLED_RTOL
    tight = joint_command_report(lim, q, h, rtol=LIMIT_RTOL)
    assert not tight.limits_ok and tight.worst == "qdd1 +0.05 %"


# ---------------------------------------------------------------- what is sent
def _circle(h, n, r, v):
    th = v * np.arange(n) * h / r
    return np.column_stack([r * np.cos(th), r * np.sin(th), np.zeros(n)])


def test_sent_check_of_a_circle_at_constant_speed_is_v2_over_r():
    # chords of a circle at speed v: |p_{n+1} - 2 p_n + p_{n-1}| / h^2 = 2 r (1 - cos th) / h^2
    # with th = v h / r, all of it normal to the motion; the speed |dp| / h = 2 r sin(th/2) / h
    from zts_fmu.motion.limits import sent_command_report

    h, r, v = 1e-3, 0.725, 1.0
    p = _circle(h, 4001, r, v)
    rep = sent_command_report(HardLimits(path_speed=2.0, path_acc=1e4), None, h, tcp=p)
    th = v * h / r
    assert rep.peak_path_speed == pytest.approx(2 * r * math.sin(th / 2) / h, rel=1e-12)
    a_n = 2 * r * (1 - math.cos(th)) / h**2
    assert rep.peak_path_acc_normal == pytest.approx(a_n, rel=1e-9)
    # at the ends the command starts and stops from rest: a speed step of v in one step
    assert rep.peak_path_acc == pytest.approx(math.hypot(v / h, 0.0), rel=2e-3)
    # inside, the vector is the normal part only
    inner = sent_command_report(HardLimits(path_acc=1e4), None, h, tcp=p)
    assert inner.peak_path_acc >= a_n


def test_sent_check_holds_an_exactly_sampled_trapezoid_and_names_the_overrun():
    # differences of exact samples are means of the profile's rates: never above its peaks
    from zts_fmu.motion.limits import sent_command_report

    p = TrapezoidProfile.from_limits(1.0, 1.0, 2.0)
    h = 1e-3
    s, _, _ = p.evaluate(np.arange(1601) * h)
    tcp = np.column_stack([np.full(s.size, 1.8), s - 0.5, np.full(s.size, 0.8)])
    rep = sent_command_report(HardLimits(1.0, 2.0), None, h, tcp=tcp)
    assert rep.limits_ok and rep.peak_path_acc <= 2.0 * (1 + 1e-9)
    assert rep.peak_path_speed <= 1.0 * (1 + 1e-12) and rep.peak_path_acc_normal < 1e-6
    fast = sent_command_report(HardLimits(1.0, 1.9), None, h, tcp=tcp)
    assert not fast.limits_ok and fast.worst == "a +5.3 %"


def test_sent_check_in_blocks_is_the_whole_check_bit_for_bit():
    from zts_fmu.motion.limits import SentCommandCheck, sent_command_report

    rng = np.random.default_rng(3)
    h = 1e-3
    q = np.cumsum(np.cumsum(rng.normal(0, 1e-6, (1000, 2)), axis=0), axis=0)
    p = np.column_stack([q, q[:, :1] ** 2])
    lim = HardLimits(path_speed=1.0, path_acc=1.0, joint_speed=[1, 1], joint_acc=[1, 1])

    def idyn(q, qd, qdd):
        return qdd + 0.1 * qd**2 + np.sin(q)

    whole = sent_command_report(lim, q, h, tcp=p, inverse_dynamics=idyn)
    for size in (1, 2, 7, 333, 999):
        check = SentCommandCheck(lim, h, inverse_dynamics=idyn)
        for i in range(0, q.shape[0], size):
            check.add(q[i : i + size], p[i : i + size])
        assert check.report().to_dict() == whole.to_dict(), size


def test_sent_check_rejects_what_it_cannot_check_naming_it():
    from zts_fmu.motion.limits import SentCommandCheck, sent_command_report

    lim = HardLimits(path_speed=1.0, joint_speed=[1.0])
    with pytest.raises(LimitsError, match="joint limits are set"):
        sent_command_report(lim, None, 1e-3, tcp=np.zeros((5, 3)))
    with pytest.raises(LimitsError, match="tcp must be samples x 3"):
        sent_command_report(lim, np.zeros((5, 1)), 1e-3, tcp=np.zeros((5, 2)))
    with pytest.raises(LimitsError, match="q is not finite"):
        sent_command_report(lim, np.full((5, 1), np.nan), 1e-3)
    check = SentCommandCheck(lim, 1e-3)
    check.add(np.zeros((1, 1)))
    with pytest.raises(LimitsError, match="a command of 1 samples has no rates"):
        check.report()
    with pytest.raises(LimitsError, match="same kinds of rows"):
        check.add(np.zeros((1, 1)), np.zeros((1, 3)))


def test_a_command_map_checks_the_path_points_and_the_joint_map_at_the_step():
    from zts_fmu.motion.limits import CommandMap
    from zts_fmu.motion.paths import ArcPath

    arc = ArcPath([1.8, -0.5, 0.8], [2.0, 0.0, 0.8], [1.8, 0.5, 0.8])
    p = TrapezoidProfile.from_limits(arc.length, 1.0, 2.0)  # 2 m/s^2 along the arc
    h = 1e-3
    s, sd, sdd = p.evaluate(np.arange(int(p.duration / h) + 2) * h)
    lim = HardLimits(path_speed=1.0, path_acc=2.0)
    along = path_command_report(lim, s, sd, sdd, arc.length)  # the C core's path-only view
    sent = CommandMap(arc).report(lim, s, h)
    assert along.limits_ok
    # at the end of the ramp the TCP accelerates by 2 along and 1 / r normal: the vector
    assert sent.peak_path_acc_normal == pytest.approx(1.0 / arc.radius, rel=2e-3)
    assert sent.peak_path_acc == pytest.approx(math.hypot(2.0, 1.0 / arc.radius), rel=2e-3)
    assert not sent.limits_ok and sent.worst_limit == "path_acc"
