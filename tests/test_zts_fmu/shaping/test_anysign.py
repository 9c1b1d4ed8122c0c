"""The any-sign settle design (zts_fmu.shaping.anysign) and the negative-impulse shapers.

On a one-mode model (the default plant's identified mode, 2.56 Hz, zeta 0.147, its TCP
gain along the path) and the reference trapezoid (1 m, 1 m/s, 2 m/s^2, h = 1 ms):
the any-sign design is at least as fast as the positive one on the same LP (the positive
shapers are a subset), its shaped command keeps the limits as the segment block computes
it, and its predicted error, recomputed here from the ZOH modal recursion by a plain loop,
stays in the band from the settle on.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from zts_fmu.blocks.ztd import ztd_shape
from zts_fmu.errors import ShaperError
from zts_fmu.motion.paths import ArcPath
from zts_fmu.motion.profiles import JerkLimitedProfile, TrapezoidProfile
from zts_fmu.shaping.analysis import residual_vibration
from zts_fmu.shaping.anysign import rigid_floor, settle_any_sign
from zts_fmu.shaping.closed_form import zv
from zts_fmu.shaping.modal_model import ModalModel, _zoh, measured_error
from zts_fmu.shaping.negative import um_zv, um_zvd
from zts_fmu.shaping.settle_lp import CommandLimits

H = 1e-3
PROFILE = TrapezoidProfile.from_limits(1.0, 1.0, 2.0)
MODEL = ModalModel([(2.56, 0.147)], [[0.0, 1.18, 0.0]], [0.0, 1.0, 0.0], 1.0)
LIMITS = CommandLimits(1.0, 2.0)


def test_um_zv_is_a_third_shorter_than_zv_and_less_robust():
    f = np.linspace(3.6, 5.4, 2001)
    neg, pos = um_zv(4.5, 0.05), zv(4.5, 0.05)
    assert neg.duration == pytest.approx(0.0742, abs=1e-4)  # ZV: 0.1113 s
    assert residual_vibration(neg, [4.5], 0.05)[0] < 1e-12
    assert np.max(residual_vibration(neg, f, 0.05)) == pytest.approx(0.358, abs=1e-3)
    assert np.max(residual_vibration(pos, f, 0.05)) == pytest.approx(0.290, abs=1e-3)
    und = um_zv(4.5)
    assert und.times.tolist() == pytest.approx([0.0, 1 / 27, 2 / 27], abs=1e-15)  # T/6, T/3


def test_um_zvd_zeroes_v_and_its_slope():
    s = um_zvd(4.5, 0.05)
    v = residual_vibration(s, [4.5 * (1 - 1e-4), 4.5, 4.5 * (1 + 1e-4)], 0.05)
    assert v[1] < 1e-12 and np.max(v) < 1e-6  # a double zero: V ~ (dw)^2
    assert s.amplitudes.tolist() == [1.0, -1.0, 1.0, -1.0, 1.0]
    assert s.duration < 0.75 * 0.2225  # ZVD lasts 0.2225 s


def test_bad_input_is_named():
    with pytest.raises(ShaperError, match="band_m = -1"):
        settle_any_sign(PROFILE, MODEL, -1.0, LIMITS, H)
    with pytest.raises(ShaperError, match="mode 1: frequency -2"):
        ModalModel([(-2.0, 0.1)], [[1.0]], [1.0], 1.0)
    with pytest.raises(ShaperError, match="t_acc = 2"):
        settle_any_sign(PROFILE, MODEL, 1e-3, LIMITS, H, t_acc=2.0)


def _predicted(shaper, profile=PROFILE, mode=(2.56, 0.147)):
    """TCP error of the model for the shaped command, by a plain loop (ZOH, exact)."""
    r = ztd_shape(profile, shaper, 0.0, H, allow_delay=True, allow_negative=True)
    n = r.s.size + 1500
    t = np.arange(n) * H
    s = np.interp(t, r.t, r.s, right=1.0)
    a_mid = np.zeros(n)
    for ai, ti in zip(shaper.amplitudes, shaper.times, strict=True):
        a_mid += ai * profile.evaluate(t + 0.5 * H - ti)[2]
    phi, gam = _zoh(*mode, H)
    x = np.zeros(2)
    out = np.empty(n)
    for i in range(n):
        out[i] = abs((s[i] - 1.0) + 1.18 * x[0])
        x = phi @ x + gam * (-a_mid[i])
    return t, out, r


@pytest.mark.slow
def test_any_sign_beats_positive_within_the_limits_on_the_same_model():
    band = 1e-3
    neg = settle_any_sign(PROFILE, MODEL, band, LIMITS, H, grid_s=0.004, at_rest=False)
    pos = settle_any_sign(PROFILE, MODEL, band, LIMITS, H, grid_s=0.004, at_rest=False,
                          positive=True)  # fmt: skip
    assert np.all(pos.shaper.amplitudes > 0)
    assert neg.settle_s <= pos.settle_s
    assert neg.settle_s >= rigid_floor(PROFILE, 1.0, band, H)  # 1.469 s: nothing is faster
    for d in (neg, pos):
        t, err, r = _predicted(d.shaper)
        after = t >= d.settle_s - 1e-12
        assert np.max(err[after]) <= band * (1 + 1e-6), d.shaper
        # the command as the segment block computes it: monotone, within 1 m/s, 2 m/s^2
        assert np.min(r.sd) >= -1e-9
        assert np.max(r.sd) <= 1.0 + 1e-6 and np.max(np.abs(r.sdd)) <= 2.0 + 1e-6
    assert math.isclose(sum(neg.shaper.amplitudes), 1.0, abs_tol=1e-12)


def _sent(profile, shaper):
    """The command S_n as the segment block samples it (what is sent, every h)."""
    return ztd_shape(profile, shaper, 0.0, H, allow_delay=True, allow_negative=True).s


@pytest.mark.slow
def test_jerk_rows_hold_the_jerk_of_the_sent_command():
    # base: the jerk-limited profile of the same limits (a trapezoid's corners are steps)
    prof = JerkLimitedProfile(1.0, 1.0, 2.0, 50.0)
    d = settle_any_sign(prof, MODEL, 1e-3, CommandLimits(1.0, 2.0, j_max=50.0), H,
                        grid_s=0.004, at_rest=False)  # fmt: skip
    s = _sent(prof, d.shaper)
    jerk = np.abs(np.diff(s, 3)) / H**3  # third differences of the setpoints [m/s^3]
    assert d.negative_impulses >= 1
    assert np.max(jerk) <= 50.0 * (1 + 1e-3)
    assert np.max(jerk) >= 0.99 * 50.0  # the row binds: the test can fail
    assert np.max(np.abs(np.diff(s, 2))) / H**2 <= 2.0 * (1 + 1e-3)
    t, err, _ = _predicted(d.shaper, prof)
    assert np.max(err[t >= d.settle_s - 1e-12]) <= 1e-3 * (1 + 1e-6)


def _joint_map(s):
    """q(S) = (0.8 S + 0.3 S^2, sin 2S) [rad] and its two derivatives along the path."""
    s = np.asarray(s, dtype=float)
    q = np.column_stack([0.8 * s + 0.3 * s**2, np.sin(2 * s)])
    dq = np.column_stack([0.8 + 0.6 * s, 2 * np.cos(2 * s)])
    ddq = np.column_stack([0.6 + 0 * s, -4 * np.sin(2 * s)])
    return q, dq, ddq


@pytest.mark.slow
def test_joint_rows_hold_the_joint_setpoints_sent():
    # joint 2's acceleration: 4.25 rad/s^2 unshaped, 4.57 for the design without the row
    qd_max, qdd_max = np.array([1.45, 2.5]), np.array([2.9, 4.4])
    lim = CommandLimits(1.0, 2.0, joint_map=_joint_map, joint_speed=qd_max, joint_acc=qdd_max)
    d = settle_any_sign(PROFILE, MODEL, 1e-3, lim, H, grid_s=0.004, at_rest=False)
    q = _joint_map(_sent(PROFILE, d.shaper))[0]
    qd = np.max(np.abs(np.diff(q, axis=0)), axis=0) / H
    qdd = np.max(np.abs(np.diff(q, 2, axis=0)), axis=0) / H**2
    assert np.all(qd <= qd_max * (1 + 1e-3)) and np.all(qdd <= qdd_max * (1 + 1e-3))
    assert d.negative_impulses >= 1
    # the rows are what holds it: the design without them breaks joint 2's acceleration
    free = settle_any_sign(PROFILE, MODEL, 1e-3, LIMITS, H, grid_s=0.004, at_rest=False)
    q_free = _joint_map(_sent(PROFILE, free.shaper))[0]
    assert np.max(np.abs(np.diff(q_free[:, 1], 2))) / H**2 > qdd_max[1] * (1 + 1e-3)
    assert d.settle_s >= free.settle_s


@pytest.mark.slow
def test_arc_rows_hold_the_tcp_acceleration_vector_by_fk():
    r = 0.4
    path = ArcPath([r, 0, 0], [r * math.cos(1.0), r * math.sin(1.0), 0],
                   [r * math.cos(2.0), r * math.sin(2.0), 0])  # fmt: skip
    v = 0.8  # the plan: a_t^2 + (v^2 / r)^2 = 2^2 in the cruise
    prof = TrapezoidProfile.from_limits(path.length, v, math.sqrt(4.0 - (v * v / r) ** 2))
    model = ModalModel([(2.56, 0.147)], [[0.0, 0.0, 1.18]], path.tangent([1.0])[0], path.length)
    lim = CommandLimits(1.0, 2.0, curvature=lambda s: np.full(np.shape(s), 1.0 / r))
    d = settle_any_sign(prof, model, 1e-3, lim, H, grid_s=0.004, at_rest=False)
    p = path.positions(np.clip(_sent(prof, d.shaper), 0.0, 1.0))  # the TCP setpoints
    acc = np.linalg.norm(np.diff(p, 2, axis=0), axis=1) / H**2
    assert np.max(acc) <= 2.0 * (1 + 1e-3)
    assert np.max(acc) >= 0.99 * 2.0
    assert np.max(np.linalg.norm(np.diff(p, axis=0), axis=1)) / H <= 1.0 * (1 + 1e-3)
    assert d.negative_impulses >= 1


@pytest.mark.slow
def test_robust_form_holds_every_widened_model_in_the_band():
    band = 1e-3
    models = (MODEL, *MODEL.widened([0.9, 1.1], [0.5, 1.5]))
    rob = settle_any_sign(PROFILE, models, band, LIMITS, H, grid_s=0.004, at_rest=False)
    nom = settle_any_sign(PROFILE, MODEL, band, LIMITS, H, grid_s=0.004, at_rest=False)
    assert rob.models == 5 and rob.settle_s >= nom.settle_s
    for mdl in models:
        t, err, _ = _predicted(rob.shaper, mode=mdl.modes[0])
        assert np.max(err[t >= rob.settle_s - 1e-12]) <= band * (1 + 1e-6), mdl.modes
    # the nominal design is not robust: some widened model leaves the band after its settle
    runs = [_predicted(nom.shaper, mode=m.modes[0]) for m in models]
    worst = max(np.max(e[t >= nom.settle_s - 1e-12]) for t, e, _ in runs)
    assert worst > band


@pytest.mark.slow
def test_warm_redesign_finds_the_cold_settle_with_fewer_lps():
    prof2 = TrapezoidProfile.from_limits(1.02, 1.0, 2.0)
    model2 = ModalModel([(2.56, 0.147)], [[0.0, 1.18, 0.0]], [0.0, 1.0, 0.0], 1.02)
    first = settle_any_sign(PROFILE, MODEL, 1e-3, LIMITS, H, grid_s=0.004, at_rest=False)
    cold = settle_any_sign(prof2, model2, 1e-3, LIMITS, H, grid_s=0.004, at_rest=False)
    warm = settle_any_sign(prof2, model2, 1e-3, LIMITS, H, grid_s=0.004, at_rest=False,
                           warm=first)  # fmt: skip
    assert warm.settle_s == pytest.approx(cold.settle_s, abs=1e-12)  # r*(n_s) is monotone
    assert warm.lp_solves < cold.lp_solves


def _unshaped_error(n):
    """(t, e (n, 3), x (n, 2)): the model's TCP error and modal state for the unshaped
    reference move, by the plain ZOH loop (the mode along y, gain 1.18)."""
    t = np.arange(n) * H
    s, _, _ = PROFILE.evaluate(t)
    a_mid = PROFILE.evaluate(t + 0.5 * H)[2]
    phi, gam = _zoh(2.56, 0.147, H)
    x = np.zeros(2)
    xs = np.empty((n, 2))
    for i in range(n):
        xs[i] = x
        x = phi @ x + gam * (-a_mid[i])
    e = np.zeros((n, 3))
    e[:, 1] = (s - 1.0) + 1.18 * xs[:, 0]
    return t, e, xs


@pytest.mark.slow
def test_a_measured_trace_is_superposed_exactly_for_a_linear_plant():
    # the trace of the model itself: the design on it is the design on the model
    _, e, _ = _unshaped_error(4000)
    on_model = settle_any_sign(PROFILE, MODEL, 1e-3, LIMITS, H, grid_s=0.004)
    on_trace = settle_any_sign(PROFILE, MODEL, 1e-3, LIMITS, H, grid_s=0.004, trace=e)
    assert on_trace.settle_s == pytest.approx(on_model.settle_s, abs=1e-12)
    with pytest.raises(ShaperError, match="design needs .* record the trial move longer"):
        settle_any_sign(PROFILE, MODEL, 1e-3, LIMITS, H, grid_s=0.004, trace=e[:2000])
    with pytest.raises(ShaperError, match="a measured trace is of the uncompressed move"):
        settle_any_sign(PROFILE, MODEL, 1e-3, LIMITS, H, trace=e, t_acc=0.2)


@pytest.mark.slow
def test_at_rest_rows_hold_the_mode_itself_in_the_band():
    band = 1e-3
    d = settle_any_sign(PROFILE, MODEL, band, LIMITS, H, grid_s=0.004)  # at_rest (default)
    r = ztd_shape(PROFILE, d.shaper, 0.0, H, allow_delay=True, allow_negative=True)
    n = r.s.size + 1500
    t = np.arange(n) * H
    a_mid = np.zeros(n)
    for ai, ti in zip(d.shaper.amplitudes, d.shaper.times, strict=True):
        a_mid += ai * PROFILE.evaluate(t + 0.5 * H - ti)[2]
    phi, gam = _zoh(2.56, 0.147, H)
    w = 2 * math.pi * 2.56
    x = np.zeros(2)
    worst = 0.0
    for i in range(n):
        if t[i] >= d.settle_s - 1e-12:  # position and velocity of the mode, scaled by |g|
            worst = max(worst, 1.18 * abs(x[0]), 1.18 * abs(x[1]) / w)
        x = phi @ x + gam * (-a_mid[i])
    assert worst <= band * (1 + 1e-6)
    loose = settle_any_sign(PROFILE, MODEL, band, LIMITS, H, grid_s=0.004, at_rest=False)
    assert loose.settle_s <= d.settle_s  # the TCP band alone asks less


def test_gains_are_fitted_to_the_measured_free_vibration():
    n = 3500
    t, e, _ = _unshaped_error(n)
    p_end = np.array([0.5, 1.0, 0.8])
    p_meas = p_end + e
    s = PROFILE.evaluate(t)[0]
    p_cmd = p_end + np.outer(s - 1.0, [0.0, 1.0, 0.0])
    m = ModalModel.from_trace(t, p_cmd, p_meas, p_end, PROFILE.duration, [(2.56, 0.147)], 1.0)
    # the fit's free vibration is the continuous mode, the trace here the ZOH-exact one:
    # they differ by O(h) (2.4e-4 relative measured)
    assert m.gains[0] == pytest.approx([0.0, 1.18, 0.0], abs=1.18e-3)
    assert m.direction.tolist() == pytest.approx([0.0, 1.0, 0.0], abs=1e-12)


def test_measured_error_keeps_the_modes_and_drops_the_noise():
    h = 1e-3
    t = np.arange(3000) * h
    mode = 1e-3 * np.sin(2 * math.pi * 2.56 * t) * (t > 0.5)
    noise = 2e-5 * np.sin(2 * math.pi * 200.0 * t)
    p = np.column_stack([mode + noise, np.zeros_like(t), np.full_like(t, 0.3)])
    e = measured_error(p, [0.0, 0.0, 0.3], h)
    inner = slice(700, 2800)  # away from the step at 0.5 s and the record's end
    assert np.max(np.abs(e[inner, 0] - mode[inner])) <= 2e-3 * 1e-3  # 2.56 Hz passes
    assert np.max(np.abs(e[:, 1:])) <= 1e-15  # at rest where the trace rests
    with pytest.raises(ShaperError, match="cutoff_hz = 600"):
        measured_error(p, [0.0, 0.0, 0.3], h, cutoff_hz=600.0)
