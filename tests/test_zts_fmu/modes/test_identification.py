"""Mode identification (paper eq. 13-16): synthetic free vibrations and the Table I plant."""

import math

import numpy as np
import pytest
from support import cases

from modelica_like_models.axis import TABLE_I_FREQ_HZ, TABLE_I_ZETA, table_one_plant
from modelica_like_models.tracker import linear_plant_traces
from zts_fmu.modes.free_vibration import _free_vibration_basis
from zts_fmu.modes.identification import (
    IdentificationError,
    Mode,
    _savgol_derivative,
    fit_free_vibration,
    free_vibration_velocity,
    identify_modes,
    joint_velocities_from_tcp,
    mode_spread,
)

H = 1e-3


def _decay(f=4.4, z=0.1, c1=0.002, c2=-0.001, dur=2.0):
    t = np.arange(0.0, dur, H)
    return t, free_vibration_velocity(t, 2 * math.pi * f, z, c1, c2)


def test_eq16_is_the_derivative_of_eq14():
    t = np.linspace(0.0, 1.0, 20001)
    w0, z, c1, c2 = 2 * math.pi * 3.7, 0.11, 0.3, -0.2
    wd = w0 * math.sqrt(1 - z * z)
    eta = np.exp(-z * w0 * t) * (c1 * np.cos(wd * t) + c2 * np.sin(wd * t))
    v = free_vibration_velocity(t, w0, z, c1, c2)
    assert np.max(np.abs(np.gradient(eta, t)[1:-1] - v[1:-1])) < 1e-5 * np.max(np.abs(v))


def test_noise_free_fit_recovers_parameters():
    t, v = _decay(5.9, 0.07)
    m = fit_free_vibration(t, v, joint=3)
    assert m.found and m.joint == 3
    assert m.freq_hz == pytest.approx(5.9, rel=1e-8)
    assert m.zeta == pytest.approx(0.07, rel=1e-7)
    assert m.c1_c2 == pytest.approx((0.002, -0.001), rel=1e-6)
    assert abs(m.fft_freq_hz - 5.9) < 0.3


def test_reported_uncertainty_matches_scatter_over_noise_draws():
    t, v = _decay(4.4, 0.14, dur=1.5)
    sigma = 0.05 * np.max(np.abs(v))
    rng = np.random.default_rng(7)
    est, rep = [], []
    for _ in range(40):
        m = fit_free_vibration(t, v + rng.normal(0.0, sigma, t.size))
        est.append(m.freq_hz)
        rep.append(m.freq_std_hz)
    ratio = np.std(est, ddof=1) / np.mean(rep)
    # 40 draws: the sample std is within about +-25 % of the truth (2 sigma)
    assert 0.65 < ratio < 1.5, ratio


@pytest.mark.parametrize("given_start", [True, False])
@pytest.mark.slow
def test_table_one_plant_recovered_within_the_readme_0_5_percent_and_5_percent(given_start):
    plant = table_one_plant()
    rng = np.random.default_rng(2026)
    for _pose in range(2):
        for tr in linear_plant_traces(plant, noise_m=5e-5, rng=rng):
            res = identify_modes(
                tr.t, tr.p, tr.q, tr.jacobian, t_start=tr.t_move_end if given_start else None
            )
            for j, m in zip(tr.joints, res.modes, strict=True):
                assert m.found, m
                assert m.freq_hz == pytest.approx(TABLE_I_FREQ_HZ[j - 1], rel=0.005)
                assert m.zeta == pytest.approx(TABLE_I_ZETA[j - 1], rel=0.05)
                assert 0 < m.freq_std_hz < 0.02 * m.freq_hz


def test_eq13_joint_velocities_through_a_linear_map():
    # p = L q with q cubic in t: Savitzky-Golay (cubic) differentiates it exactly
    t = np.arange(0.0, 0.5, H)
    lever = np.array([[1.0, 0.2, 0.0], [0.0, 1.3, 0.4], [0.1, 0.0, 0.9]])
    qd_true = np.column_stack([np.ones_like(t), 2 * t, 3 * t**2])
    q = np.column_stack([t, t**2, t**3])
    jac = np.vstack([lever, np.zeros((3, 3))])
    qd = joint_velocities_from_tcp(t, q @ lever.T, q[0], lambda _q: jac)
    assert np.max(np.abs(qd - qd_true)) < 1e-9


def test_fit_basis_equals_eq16_with_unit_coefficients():
    t = np.arange(0.0, 2.5, H)
    for w0, zeta in ((2 * math.pi * 4.5, 0.05), (60.0, 0.6), (10.0, 0.0)):
        basis = _free_vibration_basis(t, w0, zeta)
        np.testing.assert_array_equal(basis[:, 0], free_vibration_velocity(t, w0, zeta, 1, 0))
        np.testing.assert_array_equal(basis[:, 1], free_vibration_velocity(t, w0, zeta, 0, 1))


def test_savitzky_golay_derivative_equals_scipy():
    from scipy.signal import savgol_filter

    rng = np.random.default_rng(5)
    for window, m in ((31, 4500), (31, 31), (5, 40), (7, 8)):
        x = 1.8 + np.cumsum(rng.normal(0, 1e-3, (m, 3)), axis=0)
        ref = savgol_filter(x, window, 3, deriv=1, delta=H, axis=0)
        got = _savgol_derivative(x, window, H)
        assert np.max(np.abs(got - ref)) <= 1e-11 * np.max(np.abs(ref)), (window, m)


def test_per_sample_jacobians_equal_one_lstsq_per_sample():
    # the stacked solve of eq. 13 against numpy's lstsq row by row: a square, a tall
    # (6 x 3, least squares) and a rank-deficient Jacobian (minimum-norm solution)
    rng = np.random.default_rng(6)
    t = np.arange(0.0, 0.3, H)
    p = np.cumsum(rng.normal(0, 1e-4, (t.size, 3)), axis=0)
    q = rng.normal(size=(t.size, 3))
    v = _savgol_derivative(p, 31, H)
    twist = np.column_stack([v, np.zeros_like(v)])

    def square(qi):
        diag = np.diag(np.r_[2.0 + np.cos(qi), 1.0, 1.0, 1.0])
        return diag + 0.1 * np.outer(np.r_[qi, qi], np.ones(6))

    def tall(qi):
        return np.vstack([np.diag(1.0 + qi**2), np.outer(np.ones(3), qi)])

    def flat(qi):
        return np.column_stack([tall(qi)[:, :2], tall(qi)[:, :1]])

    for jac in (square, tall, flat):
        got = joint_velocities_from_tcp(t, p, q, jac)
        ref = np.array(
            [np.linalg.lstsq(jac(qi), twist[i], rcond=None)[0] for i, qi in enumerate(q)]
        )
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))


def test_flat_noise_and_rigid_traces_give_no_mode():
    t = np.arange(0.0, 2.0, H)
    m = fit_free_vibration(t, np.zeros_like(t))
    assert not m.found and "flat" in m.reason
    m = fit_free_vibration(t, np.random.default_rng(3).normal(0, 1e-3, t.size))
    assert not m.found and m.freq_hz is None and m.reason
    assert m.as_json()["no_mode_found"] is True
    # a rigid move (no vibration) seen by a noisy tracker
    u = np.clip(t / 0.5, 0, 1)
    q = 0.3 * u**3 * (10 - 15 * u + 6 * u * u)
    p = np.column_stack([q, 0 * q, 0 * q]) + np.random.default_rng(4).normal(0, 5e-5, (t.size, 3))
    jac = np.zeros((6, 1))
    jac[0, 0] = 1.0
    res = identify_modes(t, p, [0.3], lambda _q: jac)
    assert not res.modes[0].found, res.modes[0]


def test_bad_traces_raise_naming_the_problem():
    t, v = _decay()
    with pytest.raises(IdentificationError, match="10 samples"):
        fit_free_vibration(t[:10], v[:10])
    bad = v.copy()
    bad[17] = np.nan
    with pytest.raises(IdentificationError, match="sample 17"):
        fit_free_vibration(t, bad)
    tb = t.copy()
    tb[100:] += 0.01
    with pytest.raises(IdentificationError, match="uniform"):
        fit_free_vibration(tb, v)
    p = np.zeros((t.size, 3))
    p[5, 1] = np.inf
    with pytest.raises(IdentificationError, match="sample 5"):
        joint_velocities_from_tcp(t, p, np.zeros(3), lambda _q: np.eye(6)[:, :3])
    with pytest.raises(IdentificationError, match="jacobian"):
        joint_velocities_from_tcp(t, np.zeros((t.size, 3)), np.zeros(3), object())
    with pytest.raises(IdentificationError, match="outside the trace"):
        identify_modes(
            t, np.zeros((t.size, 3)), np.zeros(3), lambda _q: np.eye(6)[:, :3], t_start=99.0
        )


def test_mode_spread_statistics_and_band():
    poses = [
        [Mode(1, 4.0, 0.1, 0.01), Mode(2, 5.0, 0.2, 0.01)],
        [Mode(1, 4.2, 0.12, 0.01), Mode(2, None, None, reason="x")],
        [Mode(1, 3.8, 0.08, 0.01), Mode(2, 5.2, 0.22, 0.01)],
    ]
    out = mode_spread(poses, band_percentiles=(0, 100))
    j1, j2 = out["modes"]
    assert j1["freq_hz"] == pytest.approx(4.0) and j1["poses_found"] == 3
    assert j1["freq_std_hz"] == pytest.approx(0.2)
    assert j2["freq_hz"] == pytest.approx(5.1) and j2["poses_found"] == 2
    assert out["band_hz"] == pytest.approx([3.8, 5.2])
    assert out["pose_mean_hz"] == pytest.approx([4.5, 4.2, 4.5])
    assert mode_spread([[Mode(1, None, None)]])["band_hz"] is None


def test_robot_dominant_mode_matches_the_linearised_robot_at_the_pose():
    from modelica_like_models.flexible_robot import FlexibleJointRobot, linearized_modes
    from modelica_like_models.tracker import random_robot_move, robot_trace

    rng = np.random.default_rng(11)
    start, end = random_robot_move(rng)
    tr = robot_trace(start, end, noise_m=5e-5, rng=rng)
    res = identify_modes(tr.t, tr.p, tr.q, tr.jacobian, t_start=tr.t_move_end)
    lin = linearized_modes(FlexibleJointRobot(1e-3), tr.q)
    m1 = res.modes[0]
    assert m1.found
    # joint 1 rings at the arm's lowest coupled mode (eigenvalues of the linearised model)
    assert m1.freq_hz == pytest.approx(lin["freq_hz"][0], rel=0.02)
    assert m1.zeta == pytest.approx(lin["zeta"][0], rel=0.15)
    # the tool-down wrist: with no angular velocity eq. 13 leaves a joint without motion
    assert any(not m.found for m in res.modes)


def test_free_vibration_start_estimates_the_move_end():
    from zts_fmu.modes.identification import free_vibration_start

    tr = linear_plant_traces(table_one_plant(), rng=np.random.default_rng(8))[0]
    # symmetric-profile estimate from the measured progress: within 60 ms of the end
    assert abs(free_vibration_start(tr.t, tr.p) - tr.t_move_end) < 0.06
    # a trace that holds only the vibration starts at its first sample
    after = tr.t >= tr.t_move_end
    assert free_vibration_start(tr.t[after], tr.p[after]) == tr.t[after][0]


def test_seeded_random_free_vibrations_are_recovered():
    # seeded random cases (ZTS_CASES_SCALE scales the count, tests/support.py); prints the failing
    # input

    rng = np.random.default_rng(20261212)
    t = np.arange(0.0, 2.5, H)
    for case in range(cases(25)):
        f = rng.uniform(2.0, 10.0)
        z = rng.uniform(0.03, 0.27)  # 10 % inside MAX_ZETA = 0.3, the tolerance below
        c1, c2 = rng.normal(0.0, 1e-3, 2)
        v = free_vibration_velocity(t, 2 * math.pi * f, z, c1, c2)
        noisy = v + rng.normal(0.0, 0.02 * np.max(np.abs(v)), t.size)
        m = fit_free_vibration(t, noisy)
        msg = f"case {case}: f={f!r} zeta={z!r} c1={c1!r} c2={c2!r} -> {m}"
        assert m.found, msg
        assert m.freq_hz == pytest.approx(f, rel=0.01), msg
        assert m.zeta == pytest.approx(z, rel=0.1), msg


# ---- identification a user can trust
def _two_mode_trace():
    t = np.arange(0.0, 3.0, H)
    px = free_vibration_velocity(t, 2 * math.pi * 3.0, 0.05, 0.0, 1e-3) / (2 * math.pi * 3)
    py = free_vibration_velocity(t, 2 * math.pi * 5.0, 0.05, 0.0, 1e-3) / (2 * math.pi * 5)
    return t, np.column_stack([px, py, np.zeros(t.size)])


def test_a_joint_that_mirrors_another_is_not_identifiable():
    # J qd = (qd1, qd2, 0, 0, 0, qd1 + qd3) = (v, 0): eq. 13 makes qd3 = -qd1 exactly, as
    # it makes joint 6 a copy of joint 1 at tool-down poses of the robot
    jac = np.zeros((6, 3))
    jac[0, 0] = jac[5, 0] = 1.0
    jac[1, 1] = 1.0
    jac[5, 2] = 1.0
    t, p = _two_mode_trace()
    res = identify_modes(t, p, np.zeros(3), lambda q: jac, t_start=0.0)
    m1, m2, m3 = res.modes
    assert m1.freq_hz == pytest.approx(3.0, rel=1e-3) and m2.freq_hz == pytest.approx(5.0, rel=1e-3)
    assert not m3.found and m3.mirrors == 1
    assert "not identifiable" in m3.reason and "times -1" in m3.reason
    assert m3.as_json()["mirrors"] == 1


def test_damping_above_the_bound_is_rejected_with_the_reason():
    t = np.arange(0.0, 2.5, H)
    v = free_vibration_velocity(t, 2 * math.pi * 4.0, 0.4, 1e-3, 0.0)
    m = fit_free_vibration(t, v)
    assert not m.found
    assert m.reason == "damping 0.4 above the bound 0.3: no resonance to shape"
    # the fit itself is right: the bound rejected it
    assert fit_free_vibration(t, v, max_zeta=0.5).zeta == pytest.approx(0.4, rel=1e-6)


def test_tcp_mode_design_weights_modes_by_their_tcp_amplitude():
    from zts_fmu.modes.identification import tcp_mode_design
    from zts_fmu.shaping.analysis import residual_vibration

    jac = np.zeros((6, 4))
    jac[1, 0] = 2.0  # |J_v col| per joint [m/rad]
    jac[0, 1] = 1.0
    jac[2, 2] = 1.0
    jac[0, 3] = 0.5
    w = 2 * math.pi
    modes = [
        Mode(1, 2.6, 0.15, freq_std_hz=0.01, amplitude=0.01 * w * 2.6),  # 20 mm at the TCP
        Mode(2, 3.66, 0.25, freq_std_hz=0.02, amplitude=0.004 * w * 3.66),  # 4 mm
        Mode(3, 3.62, 0.23, freq_std_hz=0.02, amplitude=0.004 * w * 3.62),  # 4 mm, same mode
        Mode(4, 8.0, 0.05, freq_std_hz=0.05, amplitude=0.001 * w * 8.0 * 2),  # 1 mm
        Mode(5, None, None, reason="flat trace"),
    ]
    d = tcp_mode_design(modes, jac, vtol=0.05, merge_gap_s=0.0)
    g1, g2 = d.groups
    assert g1["joints"] == [1] and g2["joints"] == [2, 3]
    assert g1["tcp_amplitude_m"] == pytest.approx(0.02) and g2["tcp_amplitude_m"] == pytest.approx(
        0.008
    )
    assert g1["vtol"] == pytest.approx(0.05) and g2["vtol"] == pytest.approx(0.05 * 0.02 / 0.008)
    # the 1 mm mode is within 5 % of 20 mm: left unshaped, with the reason
    small = [s for s in d.skipped if s.get("joints") == [4]]
    assert small and "not shaped" in small[0]["reason"]
    assert any(s.get("joint") == 5 for s in d.skipped)
    for g in (g1, g2):
        assert g["meets_vtol"]
        # a positive shaper's factor is at most 1: the product keeps each group's residual
        v = residual_vibration(d.shaper, g["freq_hz"], g["zeta"])
        assert v <= g["vtol"] + 1e-12


def test_tcp_mode_design_for_a_band_takes_the_shortest_design_that_keeps_it():
    from zts_fmu.modes.identification import tcp_mode_design
    from zts_fmu.shaping.design import zv

    jac = np.zeros((6, 2))
    jac[1, 0] = 2.0
    jac[0, 1] = 0.5
    w = 2 * math.pi
    modes = [
        Mode(1, 2.6, 0.15, freq_std_hz=0.01, amplitude=0.01 * w * 2.6),  # 20 mm at the TCP
        Mode(2, 8.0, 0.05, freq_std_hz=0.05, amplitude=0.002 * w * 8.0 * 2),  # 2 mm
    ]
    d = tcp_mode_design(modes, jac, band_m=5e-3, merge_gap_s=0.0)
    (g,) = d.groups
    assert g["vtol"] == pytest.approx(0.25)  # 5 mm of 20 mm
    # ZV holds V <= 0.25 over +-5 % at zeta 0.15, and nothing is shorter
    assert g["kind"] == "zv" and g["meets_vtol"]
    assert d.shaper == zv(2.6, 0.15)
    assert "within the 0.005 m band" in d.skipped[0]["reason"]
    assert d.vtol is None and d.band_m == 5e-3


def test_tcp_mode_amplitude_adds_the_joints_as_vectors_at_the_tcp():
    from zts_fmu.modes.identification import tcp_mode_design

    jac = np.zeros((6, 3))
    jac[0, 0] = jac[0, 1] = 1.0  # joints 1 and 2 move the TCP alike
    jac[1, 2] = 1.0
    w3, w6 = 2 * math.pi * 3.0, 2 * math.pi * 6.0
    modes = [
        Mode(1, 3.0, 0.1, freq_std_hz=0.01, amplitude=w3 * 1e-3, c1_c2=(1e-3, 0.0)),
        Mode(2, 3.0, 0.1, freq_std_hz=0.01, amplitude=w3 * 1e-3, c1_c2=(-1e-3, 0.0)),
        Mode(3, 6.0, 0.05, freq_std_hz=0.01, amplitude=w6 * 2e-3, c1_c2=(2e-3, 0.0)),
    ]
    d = tcp_mode_design(modes, jac)
    (g,) = d.groups
    assert g["joints"] == [3]
    tt = np.linspace(0.0, 1 / 6.0, 257)
    peak = np.max(np.abs(free_vibration_velocity(tt, w6, 0.05, 2e-3, 0.0)))
    assert g["tcp_amplitude_m"] == pytest.approx(peak / w6, rel=1e-12)
    # joints 1 and 2 cancel at the TCP: no vibration there to shape
    (sk,) = [s for s in d.skipped if s.get("joints") == [1, 2]]
    assert sk["tcp_amplitude_m"] < 1e-15


def test_a_fit_that_contradicts_its_fft_peak_is_rejected_with_the_reason():
    # a strongly damped 2.5 Hz ring under a light 6 Hz one: a single-mode fit lands at
    # 4.3 Hz, between them, a frequency neither spectrum shows
    t = np.arange(0.0, 2.5, H)
    v = free_vibration_velocity(t, 2 * math.pi * 2.5, 0.28, 1e-3, 0.0)
    v = v + free_vibration_velocity(t, 2 * math.pi * 6.0, 0.03, 2e-4, 0.0)
    m = fit_free_vibration(t, v)
    assert not m.found
    assert m.fft_freq_hz == pytest.approx(6.0, abs=0.05)
    assert m.reason.startswith("fit 4.")
    assert "contradicts the FFT peak at 5.98 Hz" in m.reason
