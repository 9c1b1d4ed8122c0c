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
from zts_fmu.motion.profiles import TrapezoidProfile
from zts_fmu.shaping.analysis import residual_vibration
from zts_fmu.shaping.anysign import rigid_floor, settle_any_sign
from zts_fmu.shaping.closed_form import zv
from zts_fmu.shaping.modal_model import ModalModel, _zoh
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


def _predicted(shaper):
    """TCP error of the model for the shaped command, by a plain loop (ZOH, exact)."""
    r = ztd_shape(PROFILE, shaper, 0.0, H, allow_delay=True, allow_negative=True)
    n = r.s.size + 1500
    t = np.arange(n) * H
    s = np.interp(t, r.t, r.s, right=1.0)
    a_mid = np.zeros(n)
    for ai, ti in zip(shaper.amplitudes, shaper.times, strict=True):
        a_mid += ai * PROFILE.evaluate(t + 0.5 * H - ti)[2]
    phi, gam = _zoh(2.56, 0.147, H)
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
