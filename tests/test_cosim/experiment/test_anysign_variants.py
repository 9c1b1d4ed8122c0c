"""The any-sign settle designs as variants of `zts run` (issue 21): designed from one
measured trial move, the command proven at load and checked as sent by the run.

On the short linear scenario the design's bounds are ordered as the maths gives them: the
rigid floor under every command within the limits, the best positive shaper on the same
LP no faster than the any-sign one (it is one of its candidates).
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.experiment.designs import trial_moves_of
from cosim.experiment.scenario import load_scenario
from cosim.experiment.schedule import design_for
from cosim.experiment.setup import build_setup
from cosim.experiment.wiring import run_variant
from zts_fmu.blocks.sign_proof import proven_shape
from zts_fmu.errors import ZtdError
from zts_fmu.motion.limits import HardLimits
from zts_fmu.motion.profiles import TrapezoidProfile
from zts_fmu.shaping.negative import um_zv
from zts_fmu.shaping.shaper import Shaper

SHORT = {"scenario.duration": 3.0, "plant.kind": "linear"}


def test_proven_shape_refuses_a_negative_impulse_that_breaks_a_limit_and_names_it():
    prof = TrapezoidProfile.from_limits(1.0, 1.0, 2.0)
    lim = HardLimits(path_speed=1.0, path_acc=2.0)
    twice = Shaper([2.0, -1.0], [0.0, 0.05], allow_negative=True)  # 4 m/s^2 at the start
    with pytest.raises(ZtdError, match=r"impulse 2 \(A_2 = -1 .*path acceleration limit: "
                       r"L \|d2S/dt2\| = 4 at t = 0.001 s \(limit 2\)"):  # fmt: skip
        proven_shape(prof, twice, 0.0, 1e-3, lim)
    with pytest.raises(ZtdError, match="needs the path speed and acceleration limits"):
        proven_shape(prof, um_zv(2.56, 0.147), 0.0, 1e-3, None)
    # UM-ZV on the trapezoid: accelerations 2 C(t), C the partial sums 1, 0, 1: it holds
    r = proven_shape(prof, um_zv(2.56, 0.147), 0.0, 1e-3, lim)
    assert r.s[-1] == pytest.approx(1.0, abs=1e-12) and np.min(np.diff(r.s)) >= -1e-12


@pytest.mark.slow
def test_settle_anysign_runs_from_one_trial_move_within_the_limits_as_sent():
    setup = build_setup(load_scenario().replace(SHORT))
    shaper = design_for(setup, "settle_anysign")
    d = setup.cache.designs["settle_anysign"]
    assert d["trial_moves"] == 1 and trial_moves_of(setup, "settle_anysign") == 1
    assert np.any(shaper.amplitudes < 0) and sum(shaper.amplitudes) == pytest.approx(1, abs=1e-12)
    b = d["bounds"]
    assert b["rigid_floor_s"] <= b["all_commands_s"] + 1e-12
    assert d["predicted_settle_s"] <= d["positive"]["predicted_settle_s"] + 1e-12
    assert b["positive_shaper_s"] == d["positive"]["predicted_settle_s"]
    run = run_variant(setup, "settle_anysign", shaper)
    m = run.metrics
    assert m["t_acc_s"] == 0.0 and m["delay_s"] == pytest.approx(shaper.duration, abs=1e-12)
    assert m["limits_ok"], m["limits"]  # the run's check of the setpoints sent
    # what reaches the robot is the proven command: the planned move shaped at t_acc = 0
    assert m["move_end_s"] == pytest.approx(setup.profile.duration + shaper.duration,
                                            abs=setup.h + 1e-12)  # fmt: skip
    assert m["settle_s"] is not None and m["settle_s"] >= b["rigid_floor_s"] - 2 * setup.h


@pytest.mark.parametrize(
    "argv, says",
    [
        (["--trace", "x.csv"], "--trace does not apply to --any-sign"),
        (["--band-mm", "-1"], "--band-mm"),
        (["--max-duration", "0"], "--max-duration"),
    ],
)
def test_design_settle_any_sign_refuses_bad_arguments_in_one_line(argv, says, capsys):
    from cosim.cli import main

    rc = main(["design", "settle", "--any-sign", *argv])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and says in err, err
