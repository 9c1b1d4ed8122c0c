"""plant.compiled in the scenario: the robot's step in C against the Python step (the
reference implementation), through a whole variant run; the cost report of a run."""

from __future__ import annotations

import pytest

from cosim.experiment.scenario import ScenarioError, load_scenario
from cosim.experiment.setup import build_setup
from cosim.experiment.wiring import run_variant
from cosim.output.report import cost_of, format_table

SETTLE_KEYS = ("settle_s", "settle_true_s", "settle_01mm_s", "settle_01mm_true_s", "move_end_s")


@pytest.fixture(scope="module")
def both_steps():
    """The unshaped variant of the default scenario, once with each step (tracker noise on:
    the same seeded draws, so the measured settle times compare too)."""
    runs = {}
    for compiled in (False, True):
        setup = build_setup(load_scenario().replace({"plant.compiled": compiled}))
        assert setup.plant.compiled is compiled
        runs[compiled] = (setup, run_variant(setup, "unshaped"))
    return runs


@pytest.mark.slow
def test_compiled_step_gives_the_python_step_settle_times_and_metrics(both_steps):
    (_, py), (_, c) = both_steps[False], both_steps[True]
    for key in SETTLE_KEYS:  # on the 1 ms grid: equal, not near
        assert c.metrics[key] == py.metrics[key], key
    assert py.metrics["settle_s"] is not None
    # the C state stays within 3e-14 of the Python state (test_compiled_robot): link angles
    # of that size move the TCP by far less than a nanometre
    for key in ("overshoot_mm", "residual_mm", "peak_path_speed", "peak_path_acc"):
        assert c.metrics[key] == pytest.approx(py.metrics[key], rel=1e-9, abs=1e-9), key
    assert abs(c.q_link - py.q_link).max() < 1e-11


@pytest.mark.slow
def test_cost_report_is_simulated_time_over_cpu_time(both_steps):
    setup, run = both_steps[True]
    cost = cost_of(setup, ["unshaped"], {"unshaped": run})
    assert cost["plant_step"] == "C"
    assert cost["simulated_s"] == pytest.approx(4.5, abs=1e-12)
    assert cost["cpu_s"]["unshaped"] == run.cpu_s > 0
    assert cost["real_time_factor"]["unshaped"] == pytest.approx(4.5 / run.cpu_s, rel=1e-12)
    py_setup, _ = both_steps[False]
    assert cost_of(py_setup, [], {})["plant_step"] == "python"


@pytest.mark.slow
def test_run_summary_and_table_give_each_variant_real_time_factor():
    from cosim.runner import run_scenario

    sc = load_scenario().replace(
        {"scenario.variants": ["unshaped", "jerk_limited"], "program.run": False}
    )
    summary = run_scenario(sc, None, plots=False, mcap=False, quiet=True, workers=1)
    cost = summary["cost"]
    assert set(cost["cpu_s"]) == set(cost["real_time_factor"]) == {"unshaped", "jerk_limited"}
    for name, cpu in cost["cpu_s"].items():
        assert cpu > 0
        assert cost["real_time_factor"][name] == pytest.approx(4.5 / cpu, rel=1e-12)
    line = [x for x in format_table(summary) if x.startswith("real-time factor")]
    rtf = cost["real_time_factor"]
    assert line == [
        f"real-time factor (simulated over CPU time, plant step in {cost['plant_step']}): "
        f"unshaped {rtf['unshaped']:.0f}x, jerk_limited {rtf['jerk_limited']:.0f}x"
    ]


@pytest.mark.parametrize("bad", ["yes", 1, 0.5])
def test_plant_compiled_bad_value_names_it(bad):
    with pytest.raises(ScenarioError, match=r"plant.compiled = .*true, false or 'auto'"):
        build_setup(load_scenario().replace({"plant.compiled": bad}))
