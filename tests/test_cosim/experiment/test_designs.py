"""Run-time designs from measured trial moves (cosim.experiment.trials, designs).

What a design may read::

    TrialMoves --(t, p_meas, p_cmd, q_end, move end; own tracker seed)--> identify / designs
    (never the true TCP, never the scored run)
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from support import cases

from cosim.experiment.scenario import load_scenario
from cosim.experiment.setup import build_setup
from cosim.experiment.trials import TrialMove, trial_seed, trials_of
from cosim.experiment.wiring import VariantRun, run_variant
from zts_fmu.shaping.settle_design import END_AFTER_SETTLE_S, TRAILING_AMPLITUDE_FLOOR
from zts_fmu.shaping.shaper import Shaper

# 3.5 s: the any-sign designs need the trial move recorded to its command end plus the hold
SHORT = {"scenario.duration": 3.5, "plant.kind": "linear"}


def test_trial_seeds_are_their_own_stream():
    for scored in range(cases(50)):
        seeds = [trial_seed(scored, k) for k in range(20)]
        assert scored not in seeds and len(set(seeds)) == 20, scored
        assert seeds == [trial_seed(scored, k) for k in range(20)]  # reproducible
    many = {trial_seed(1, k) for k in range(cases(2000))}
    assert len(many) == cases(2000)


@pytest.mark.slow
def test_a_trial_move_is_measured_with_its_own_seed_and_hands_out_no_true_tcp():
    setup = build_setup(load_scenario().replace(SHORT))
    trials = trials_of(setup)
    un = trials.unshaped()
    assert trials.unshaped() is un and len(trials.moves) == 1  # made once a set-up
    assert trials_of(dataclasses.replace(setup, shaper=Shaper([1.0], [0.0]))) is trials
    assert {f.name for f in dataclasses.fields(TrialMove)}.isdisjoint({"p_true", "q_link"})
    scored = run_variant(setup, "unshaped")
    sigma = setup.settings.tracker.noise_mm * 1e-3
    assert un.seed != setup.settings.tracker.seed
    # the same command and plant: the traces differ by two independent noise draws
    np.testing.assert_array_equal(un.p_cmd, scored.p_cmd)
    diff = un.p_meas - scored.p_meas
    assert float(np.std(diff)) == pytest.approx(np.sqrt(2) * sigma, rel=0.05)
    # and each trial is its own draw
    zv = Shaper([0.5, 0.5], [0.0, 0.2])
    a, b = trials.shaped(zv, "a"), trials.shaped(zv, "b")
    assert len({m.seed for m in trials.moves}) == 3
    np.testing.assert_array_equal(a.p_cmd, b.p_cmd)
    assert float(np.std(a.p_meas - b.p_meas)) == pytest.approx(np.sqrt(2) * sigma, rel=0.05)
    assert a.move_end_s == pytest.approx(un.move_end_s + 0.2, abs=setup.h + 1e-12)
    assert [m["index"] for m in trials.summary()] == [0, 1, 2]


@pytest.mark.slow
def test_no_design_reads_the_true_tcp(monkeypatch):
    # every run-time design, made with the true TCP of every run out of reach
    from cosim.experiment.designs import DESIGNS, trial_moves_of
    from cosim.experiment.schedule import design_for
    from cosim.experiment.variants import VARIANTS

    def refuse(self):
        raise AssertionError("a design read the true TCP")

    monkeypatch.setattr(VariantRun, "p_true", property(refuse))
    setup = build_setup(load_scenario().replace(SHORT))
    for need in DESIGNS:
        name = next(n for n, v in VARIANTS.items() if v.needs_design == need)
        assert design_for(setup, name) is not None, need
    moves = trials_of(setup).moves
    # one unshaped trial shared by all, two polish moves per settle design
    assert [m.command["kind"] for m in moves] == ["unshaped"] + ["shaped"] * 4
    assert trial_moves_of(setup, "settle_optimal") == 3
    assert trial_moves_of(setup, "settle_optimal_fine") == 3
    assert trial_moves_of(setup, "settle_robust") == 1
    assert trial_moves_of(setup, "zv_identified") == 1
    assert trial_moves_of(setup, "ztd") == 0 and trial_moves_of(setup, "unshaped") == 0
    for key in ("settle", "settle_fine", "settle_robust"):
        d = setup.cache.designs[key]
        # the rules of a settle design: the command ends with the settle, no small tail
        assert d["command_end_s"] <= d["predicted_settle_s"] + END_AFTER_SETTLE_S + 1e-9, key
        assert d["last_amplitude"] >= TRAILING_AMPLITUDE_FLOOR - 1e-12, key


def test_the_robustness_section_resolves_and_checks_its_values():
    from cosim.experiment.scenario import ScenarioError
    from cosim.experiment.setup import settings_of

    rob = settings_of(load_scenario()).robustness
    assert rob.frequency_scale == (0.8, 1.0, 1.2) and rob.damping_scale == (0.5, 1.0, 1.5)
    assert rob.design_frequency_range == (0.8, 1.2) and rob.design_damping_range == (0.5, 1.5)
    assert rob.points == 9
    stated = settings_of(load_scenario().replace({"robustness.design_damping": [0.7, 1.3]}))
    assert stated.robustness.design_damping_range == (0.7, 1.3)
    with pytest.raises(ScenarioError, match=r"robustness.design_damping = \[1.1, 1.3\]"):
        load_scenario().replace({"robustness.design_damping": [1.1, 1.3]})
    with pytest.raises(ScenarioError, match=r"robustness.frequency_scale\[1\] = -1.0"):
        load_scenario().replace({"robustness.frequency_scale": [1.0, -1.0]})
    with pytest.raises(ScenarioError, match="distinct factors"):
        load_scenario().replace({"robustness.damping_scale": [1.0, 1.0]})
