"""Negative impulses: accepted only with the proof at init, in the block, the C core and the FMU.

Wiring under test::

    trapezoid (1 m, 1 m/s, 2 m/s^2) -> [SegmentShaper | CCore | shaper FMU] -> s, s_dot, s_ddot

A shaper with negative amplitudes runs where its shaped command, sampled at h, stays
monotone, inside [0, 1] and within the path limits (zts_fmu.blocks.sign_proof, ztd_core.c
prove_signs), and is refused otherwise with one message in all three. The three agree to
1e-12 (the C core evaluates in the Python block's operation order).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmu_helpers import Driver
from support import assert_max_error

from zts_fmu.blocks.block import ZeroDelayShaper
from zts_fmu.blocks.core import CCore, CoreParameterError
from zts_fmu.blocks.params import ZtdParams
from zts_fmu.blocks.segment import SegmentShaper
from zts_fmu.blocks.sign_proof import negative_impulse, prove_signs
from zts_fmu.blocks.ztd import ZtdError, ztd_shape
from zts_fmu.errors import ShaperError
from zts_fmu.fmu import MAX_IMPULSES, build_shaper_fmu
from zts_fmu.fmu.table import FmuBuildError
from zts_fmu.motion.limits import HardLimits
from zts_fmu.motion.profiles import QuinticProfile, TrapezoidProfile
from zts_fmu.shaping.negative import um_zv, um_zvd
from zts_fmu.shaping.shaper import Shaper

H = 1e-3
PROFILE = TrapezoidProfile.from_limits(1.0, 1.0, 2.0)  # T = 1.5 s, ramps of 1/3
LIMITS = HardLimits(path_speed=1.0, path_acc=2.0)
# C(tau) = 2 on the first 50 ms: the acceleration doubles, 4 m/s^2 from the first sample
TOO_HARD = Shaper([2.0, -1.0], [0.0, 0.05], allow_negative=True)
# speed 0.02 1/s at 10 ms, then braking at 2 m/s^2 for 20 ms: backwards from t = 20 ms
BACKWARDS = Shaper([1.0, -2.0, 2.0], [0.0, 0.01, 0.03], allow_negative=True)


def _core(shaper, **kw):
    args = dict(step=H, t_acc=0.0, move_duration=PROFILE.duration, profile="trapezoid",
                ramp_fraction=PROFILE.ramp_fraction, path_length=1.0, v_path_max=1.0,
                a_path_max=2.0)  # fmt: skip
    args.update(kw)
    return CCore(shaper, **args)


def _block(shaper, t_acc=0.0):
    blk = SegmentShaper(shaper, H, t_acc, limits=LIMITS)
    blk.load(PROFILE)
    return blk


@pytest.mark.parametrize(
    "shaper", [um_zv(2.56, 0.147), um_zvd(2.56, 0.147)], ids=["um_zv", "um_zvd"]
)
def test_block_and_c_core_agree_on_a_negative_impulse_shaper(shaper):
    blk = _block(shaper)
    n = blk.n_done + 20
    py = blk.run(n)
    s, sd, sdd, _ = _core(shaper).run_exact(n)
    assert_max_error(s, py[:, 0], "s")
    assert_max_error(sd, py[:, 1], "s_dot")
    assert_max_error(sdd, py[:, 2], "s_ddot", 1e-12 * np.abs(py[:, 2]).max())
    # what the proof promised: monotone, inside [0, 1], within both limits, ending at 1
    assert np.all(np.diff(py[:, 0]) >= -1e-12) and py[-1, 0] == pytest.approx(1.0, abs=1e-12)
    assert np.max(np.abs(py[:, 1])) <= 1.0 + 1e-9 and np.max(np.abs(py[:, 2])) <= 2.0 + 1e-9


@pytest.mark.parametrize(("shaper", "needle"), [
    (TOO_HARD, "breaks the path acceleration limit: L |d2S/dt2| = 4 at t = 0.001 s (limit 2)"),
    (BACKWARDS, "runs backwards"),
])  # fmt: skip
def test_a_command_that_breaks_a_limit_is_refused_alike(shaper, needle):
    with pytest.raises(ZtdError) as py:
        _block(shaper)
    with pytest.raises(CoreParameterError) as c:
        _core(shaper)
    assert needle in str(py.value)
    assert str(c.value) in str(py.value)  # the block adds its name before the same sentence
    assert negative_impulse(shaper) in str(c.value)


def test_the_refusal_names_the_most_negative_impulse():
    assert negative_impulse(BACKWARDS) == "impulse 2 (A_2 = -2 at t_2 = 0.01 s; 1 negative)"


def test_backwards_is_found_at_its_first_sample():
    r = ztd_shape(PROFILE, BACKWARDS, 0.0, H, allow_delay=True, allow_negative=True)
    with pytest.raises(ZtdError, match=r"runs backwards: .* at t = 0\.02\d* s"):
        prove_signs(BACKWARDS, r, 1.0, 1.0, 2.0)


def test_forms_without_a_proof_refuse_a_negative_impulse():
    zv3 = um_zv(2.56, 0.147)
    with pytest.raises(ZtdError, match="clock form sees its planner one sample at a time"):
        ZeroDelayShaper(zv3, H, 0.3, form="clock")
    with pytest.raises(ZtdError, match="needs limits=HardLimits"):
        SegmentShaper(zv3, H, 0.0)
    with pytest.raises(ZtdError, match="'auto' is for positive shapers"):
        SegmentShaper(zv3, H, "auto", limits=LIMITS)
    with pytest.raises(ShaperError, match="every amplitude > 0"):
        ZtdParams(zv3, H, 0.0).validate()
    with pytest.raises(CoreParameterError, match="needs a built-in profile"):
        _core(zv3, profile="external")
    with pytest.raises(CoreParameterError, match="needs path_length, v_path_max and a_path_max"):
        _core(zv3, v_path_max=None)
    with pytest.raises(CoreParameterError, match="auto is for positive shapers"):
        _core(zv3, t_acc="auto")


def test_a_refused_load_keeps_the_loaded_move():
    blk = _block(um_zv(2.56, 0.147))
    first = blk.run(400).copy()
    # a quintic the segment could not prove: the negative impulse pushes it over a limit
    quintic = QuinticProfile(math.sqrt(10.0 / math.sqrt(3.0) / 2.0))
    with pytest.raises(ZtdError, match="is refused: the shaped command breaks the path"):
        blk.load(quintic)
    blk.reset()
    assert_max_error(blk.run(400), first, "the old move after a refused load", 0.0)


def test_fmu_build_proves_the_start_values(tmp_path):
    with pytest.raises(FmuBuildError, match="breaks the path acceleration limit"):
        build_shaper_fmu(TOO_HARD, out_dir=tmp_path, t_acc=0.0, move_duration=1.5,
                         profile="trapezoid", ramp_fraction=1 / 3, v_path_max=1.0,
                         a_path_max=2.0)  # fmt: skip
    with pytest.raises(FmuBuildError, match="needs path_length, v_path_max and a_path_max"):
        build_shaper_fmu(um_zv(2.56, 0.147), out_dir=tmp_path, t_acc=0.0)


def _init_values(shaper):
    pad = MAX_IMPULSES - shaper.n
    return {"profile": 2, "ramp_fraction": PROFILE.ramp_fraction,
            "move_duration": PROFILE.duration, "t_acc": 0.0, "n_impulses": shaper.n,
            "A": list(shaper.amplitudes) + [0.0] * pad, "t": list(shaper.times) + [0.0] * pad,
            "path_length": 1.0, "v_path_max": 1.0, "a_path_max": 2.0}  # fmt: skip


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_runs_a_negative_impulse_shaper_like_the_block(version, shaper_fmus, tmp_path):
    shaper = um_zvd(2.56, 0.147)
    blk = _block(shaper)
    n = blk.n_done + 5
    want = blk.run(n)
    drv = Driver(shaper_fmus[version].path, tmp_path)
    drv.initialize(_init_values(shaper))
    got = np.empty((n, 3))
    for k in range(n):
        got[k] = drv.get_real(["s", "s_dot", "s_ddot"])
        drv.do_step(k * H, H)
    drv.close()
    assert_max_error(got[:, 0], want[:, 0], "s")
    assert_max_error(got[:, 1], want[:, 1], "s_dot")
    assert_max_error(got[:, 2], want[:, 2], "s_ddot", 1e-12 * np.abs(want[:, 2]).max())


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_refuses_a_limit_breaking_negative_impulse_at_init(version, shaper_fmus, tmp_path):
    with pytest.raises(CoreParameterError) as c:
        _core(TOO_HARD)
    drv = Driver(shaper_fmus[version].path, tmp_path)
    drv.enter_init()
    for name, value in _init_values(TOO_HARD).items():
        drv.set(name, value)
    with pytest.raises(FMICallException, match="status 3"):
        drv.exit_init()
    assert any(st == 3 and str(c.value) in msg for st, msg in drv.log), drv.messages()
    drv.slave.freeInstance()
