"""The robust settle design and the settle LP's rules, on linear plants where superposition
is exact and a widened mode can be simulated to compare with.

Plant (base-excited second-order mode under a trapezoid command)::

    s(t) --> p_cmd = s * L --(a = p_cmd'')--> r'' + 2 zeta w r' + w^2 r = -a --> p = p_cmd + r
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal
from support import cases

from zts_fmu.errors import ShaperError
from zts_fmu.motion.profiles import TrapezoidProfile
from zts_fmu.shaping.positive_lp import PositiveSettleLp
from zts_fmu.shaping.robust_settle import robust_settle, uncertainty_grid, widened_trace
from zts_fmu.shaping.settle_design import (
    END_AFTER_SETTLE_S,
    TRAILING_AMPLITUDE_FLOOR,
    candidate_shifts,
    denoise_trace,
    settle_index,
    settle_optimal,
)
from zts_fmu.shaping.shaper import Shaper

H = 1e-3
T = np.arange(0, 3501) * H
LENGTH = 0.4
PROFILE = TrapezoidProfile(1.0, 0.5)  # s(t) in [0, 1] over 1 s, from rest
LEAD = 0.1  # the move starts after 0.1 s at rest, as a measured trace does
MOVE_END = LEAD + PROFILE.duration
F0, Z0 = 2.5, 0.12


def _command(shaper: Shaper | None = None) -> np.ndarray:
    """(N, 1) commanded TCP of the (shaped) trapezoid."""
    if shaper is None:
        shaper = Shaper([1.0], [0.0])
    s = np.zeros(T.size)
    for a, t_i in zip(shaper.amplitudes, shaper.times, strict=True):
        s += a * PROFILE.evaluate(T - LEAD - round(t_i / H) * H)[0]
    return (s * LENGTH).reshape(-1, 1)


def _plant(cmd: np.ndarray, f: float, z: float) -> np.ndarray:
    """p = p_cmd + r, the mode excited by the command's acceleration (exact ZOH of the
    sampled acceleration, so two plants differ only in their mode)."""
    w = 2 * math.pi * f
    a = np.gradient(np.gradient(cmd[:, 0], H), H)
    sys = signal.cont2discrete(
        (np.array([[0, 1], [-w * w, -2 * z * w]]), np.array([[0], [-1]]),
         np.array([[1, 0]]), np.array([[0]])), H, method="bilinear",
    )  # fmt: skip
    _, r, _ = signal.dlsim(sys[:4] + (H,), a, t=T)
    return cmd + r.reshape(-1, 1)


END = np.array([LENGTH])


def test_widened_trace_is_the_plant_with_its_mode_moved():
    # Tustin on both sides: moving the mode by the filter is exact up to rounding
    cmd = _command()
    p = _plant(cmd, F0, Z0)
    for fs, ds in ((0.8, 0.5), (1.2, 1.5), (1.0, 1.0), (0.9, 1.3)):
        got = widened_trace(T, p, cmd, [(F0, Z0)], fs, ds)
        want = _plant(cmd, F0 * fs, Z0 * ds)
        assert np.max(np.abs(got - want)) < 1e-12 * LENGTH, (fs, ds)


def test_uncertainty_grid_spans_the_stated_ranges_and_names_a_bad_one():
    pts = uncertainty_grid((0.8, 1.2), (0.5, 1.5), (5, 3))
    assert len(pts) == 15 and (1.0, 1.0) in pts
    assert sorted({f for f, _ in pts}) == pytest.approx([0.8, 0.9, 1.0, 1.1, 1.2], abs=1e-15)
    assert {z for _, z in pts} == {0.5, 1.0, 1.5}
    assert uncertainty_grid((0.8, 1.2), (0.5, 1.5), (2, 2)) == [
        (0.8, 0.5), (0.8, 1.0), (0.8, 1.5), (1.0, 0.5), (1.0, 1.0), (1.0, 1.5),
        (1.2, 0.5), (1.2, 1.0), (1.2, 1.5)]  # fmt: skip
    with pytest.raises(ShaperError, match=r"frequency range = \[1.1, 1.2\]"):
        uncertainty_grid((1.1, 1.2), (0.5, 1.5), (3, 3))
    with pytest.raises(ShaperError, match="damping samples = 0"):
        uncertainty_grid((0.8, 1.2), (0.5, 1.5), (3, 0))


@pytest.mark.slow
def test_robust_design_settles_every_member_where_it_says_on_a_linear_plant():
    # superposition is exact here and the widened traces are the widened plants: each
    # simulated plant of the set settles by the set's settle, the nominal by its own
    cmd = _command()
    p = _plant(cmd, F0, Z0)
    band = 2e-3
    d = robust_settle(T, p, cmd, END, band, [(F0, Z0)], samples=(3, 3), move_end_s=MOVE_END)
    sh = d.shaper
    assert np.all(sh.amplitudes > 0) and math.fsum(sh.amplitudes.tolist()) == pytest.approx(1)
    # the nominal plant, simulated: where the design said
    y = _plant(_command(sh), F0, Z0) - END
    i = settle_index(y, band)
    assert T[i] == pytest.approx(d.settle_s, abs=H + 1e-12)
    for (fs, ds), predicted in zip(d.members, d.member_settle_s, strict=True):
        y = _plant(_command(sh), F0 * fs, Z0 * ds) - END
        i = settle_index(y, band)
        assert predicted is not None and T[i] == pytest.approx(predicted, abs=H + 1e-12)
        assert T[i] <= d.set_settle_s + 1e-12, (fs, ds)
    # the nominal settles no later than the set, the set no later than the slack allows
    assert d.settle_s <= d.set_settle_s
    # the rules of every settle design
    assert d.command_end_s == pytest.approx(MOVE_END + sh.duration, abs=1e-12)
    assert d.command_end_s <= d.settle_s + END_AFTER_SETTLE_S + 1e-9
    assert sh.amplitudes[-1] >= TRAILING_AMPLITUDE_FLOOR - 1e-12
    # robust over the set costs the nominal: the nominal-only design settles earlier
    nominal = settle_optimal(T, p, END, band, move_end_s=MOVE_END)
    assert nominal.settle_s < d.settle_s


@pytest.mark.slow
def test_settle_rules_hold_and_no_shorter_shaper_settles_as_early():
    cmd = _command()
    p = _plant(cmd, F0, Z0)
    band = 1e-3
    d = settle_optimal(T, p, END, band, move_end_s=MOVE_END)
    sh = d.shaper
    assert d.command_end_s <= d.settle_s + END_AFTER_SETTLE_S + 1e-9
    assert sh.amplitudes[-1] >= TRAILING_AMPLITUDE_FLOOR - 1e-12
    # the shortest: with the last column before t_n dropped, no shaper settles as early
    shifts, _ = candidate_shifts(H, 0.002, 0.45)
    e = p - END
    lp = PositiveSettleLp([e], shifts, H)
    n_s = int(round(d.settle_s / H))
    k_used = int(np.searchsorted(shifts, round(sh.duration / H)))  # the last impulse's column
    assert not lp.feasible([n_s], k_used, band)[0]
    # a move end later than the unshaped one forbids the long shapers: the rule binds
    tight = settle_optimal(T, p, END, band, move_end_s=MOVE_END, end_after_settle_s=0.0)
    assert tight.command_end_s <= tight.settle_s + 1e-9
    assert tight.settle_s >= d.settle_s


def test_denoise_takes_white_noise_out_and_keeps_the_modes():
    # forward and backward through the 4th-order Butterworth H: white noise keeps the share
    # (2 / fs) int_0^{fs/2} |H(f)|^4 df of its variance, a mode at f the amplitude |H(f)|^2
    rng = np.random.default_rng(7)
    n = cases(100_000)
    t = np.arange(n) * H
    sigma = 2e-5
    noise = rng.normal(0.0, sigma, (n, 3))
    fc = 20.0
    kept = float(np.std(denoise_trace(t, noise, fc)[500:-500]))
    sos = signal.butter(4, fc, fs=1 / H, output="sos")
    f, resp = signal.sosfreqz(sos, worN=200_000, fs=1 / H)
    share = np.trapezoid(np.abs(resp) ** 4, f) / (0.5 / H)
    assert kept == pytest.approx(sigma * math.sqrt(share), rel=0.04)
    assert kept < 0.22 * sigma
    # a 3 Hz mode passes with the amplitude gain |H(3 Hz)|^2 = 1 - 2.6e-7
    x = 1e-3 * np.sin(2 * math.pi * 3.0 * t)
    y = denoise_trace(t, x.reshape(-1, 1), fc)[:, 0]
    assert np.max(np.abs(y - x)[2000:-2000]) < 1e-6 * 1e-3
    with pytest.raises(ShaperError, match="cutoff_hz = 600"):
        denoise_trace(t, noise, 600.0)


def test_bad_robust_input_names_the_value():
    cmd = _command()
    p = _plant(cmd, F0, Z0)
    with pytest.raises(ShaperError, match="at least one identified"):
        robust_settle(T, p, cmd, END, 1e-3, [])
    with pytest.raises(ShaperError, match=r"mode \(-1.0 Hz, zeta 0.1\): needs f > 0"):
        widened_trace(T, p, cmd, [(-1.0, 0.1)], 1.0, 1.0)
    with pytest.raises(ShaperError, match="p_cmd has shape"):
        widened_trace(T, p, cmd[:-1], [(F0, Z0)], 1.0, 1.0)
    with pytest.raises(ShaperError, match="nominal_slack_s = -1"):
        robust_settle(T, p, cmd, END, 1e-3, [(F0, Z0)], nominal_slack_s=-1)


@pytest.mark.slow
def test_member_band_holds_the_widened_members_to_their_own_band():
    # the widened members held to 1.5 x the band: each simulated member plant stays in
    # 1.5 x band from the set's settle on, and the nominal settles no later than with the
    # members held to the band itself (fewer constraints, the same LP)
    cmd = _command()
    p = _plant(cmd, F0, Z0)
    band = 2e-3
    tight = robust_settle(T, p, cmd, END, band, [(F0, Z0)], samples=(3, 3), move_end_s=MOVE_END)
    loose = robust_settle(T, p, cmd, END, band, [(F0, Z0)], samples=(3, 3), move_end_s=MOVE_END,
                          member_band=1.5)  # fmt: skip
    assert loose.settle_s <= tight.settle_s + 1e-12
    for fs, ds in loose.members:
        y = _plant(_command(loose.shaper), F0 * fs, Z0 * ds) - END
        i = settle_index(y, 1.5 * band)
        assert i is not None and T[i] <= loose.set_settle_s + 1e-12, (fs, ds)
    with pytest.raises(ShaperError, match="member_band = 0.0"):
        robust_settle(T, p, cmd, END, band, [(F0, Z0)], member_band=0.0)
