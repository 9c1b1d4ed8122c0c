"""`zts run --robustness`: every shaped variant, designed on the nominal run, held fixed
and rerun on the grid of plants; nominal settle and grid p95 side by side.

Flow::

    nominal run (designs from trial moves) --designs--> fixed-shaper sweep over the grid
        (cosim.sweep.run_sweep, cosim.runner.sweep_job) --> settle_grid_p95_s, _max_s
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from cosim.cli import main
from cosim.output.report import format_table, grid_settle_stats, settle_p95

GRID_SCENARIO = """
[scenario]
duration = 3.0
variants = ["unshaped", "ztd", "zv_identified"]
[plant]
kind = "linear"
[robustness]
frequency_scale = [0.9, 1.0]
damping_scale = [1.0]
[program]
run = false
"""


def test_p95_and_max_count_a_plant_that_never_settled_as_infinite():
    assert settle_p95([1.0, 2.0, 3.0]) == 3.0  # "higher": a sample, never between two
    assert settle_p95([float(k) for k in range(1, 101)]) == 96.0
    assert settle_p95([1.0, None]) is None and settle_p95([]) is None
    # numpy's rank 0.95 (n - 1), rounded up: of 21 plants one may never settle
    assert settle_p95([1.0] * 20 + [None]) == 1.0
    assert settle_p95([1.0] * 19 + [None]) is None
    assert grid_settle_stats([1.7, 1.8, 1.75]) == {"settle_grid_p95_s": 1.8,
                                                   "settle_grid_max_s": 1.8}  # fmt: skip
    assert grid_settle_stats([1.7, float("nan")]) == {"settle_grid_p95_s": None,
                                                      "settle_grid_max_s": None}  # fmt: skip


def test_an_fmu_plant_is_refused_before_anything_runs():
    from cosim.experiment.scenario import ScenarioError
    from cosim.runner import check_robustness

    plant = SimpleNamespace(kind="fmu")
    rob = SimpleNamespace(points=9)
    setup = SimpleNamespace(settings=SimpleNamespace(plant=plant, robustness=rob))
    with pytest.raises(ScenarioError, match="plant.kind = 'fmu' carries its own modes"):
        check_robustness(setup)


@pytest.mark.slow
def test_robustness_json_gives_both_columns_for_every_shaped_variant(tmp_path, capsys):
    sc = tmp_path / "grid.toml"
    sc.write_text(GRID_SCENARIO)
    argv = ["run", str(sc), "--robustness", "--json", "--no-plots", "--out", str(tmp_path / "o")]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    v = doc["variants"]
    for name in ("ztd", "zv_identified"):  # the shaped ones
        assert v[name]["settle_grid_p95_s"] is not None, name
        assert v[name]["settle_grid_max_s"] >= v[name]["settle_grid_p95_s"], name
    assert "settle_grid_p95_s" not in v["unshaped"]
    grid = doc["robustness"]
    assert grid["grid"]["frequency_scale"] == [0.9, 1.0] and len(grid["points"]) == 2
    nominal = grid["points"].index({"plant.frequency_scale": 1.0, "plant.damping_scale": 1.0})
    for name in ("ztd", "zv_identified"):
        # the grid's nominal plant is the nominal run again, the design held: the same settle
        assert grid["settle_s"][name][nominal] == v[name]["settle_s"], name
        assert v[name]["settle_grid_max_s"] == max(grid["settle_s"][name]), name
    assert v["zv_identified"]["trial_moves"] == 1 and v["ztd"]["trial_moves"] == 0
    assert doc["fastest"]["settle_grid_p95_s"] in ("ztd", "zv_identified")
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["variants"] == v and summary["robustness"]["wall_s"] > 0
    lines = format_table(summary)
    assert any(line.startswith("columns: settle: 1 mm on the measured (tracker) TCP, nominal "
                               "plant") and "grid p95" in line for line in lines)  # fmt: skip
    header = next(line for line in lines if line.startswith("variant")).split()
    assert header.index("grid") == header.index("settle") + 1  # side by side
    assert any("by grid p95" in line for line in lines)


@pytest.mark.slow
def test_settle_robust_beats_zvd_on_both_columns_from_one_trial_move():
    # the comparison: the default plant, the default 3 x 3 grid, the same limits;
    # ZVD at the identified mode 1.735 s nominal, 1.748 s grid p95 (measured TCP, 1 mm)
    from cosim.experiment.scenario import load_scenario
    from cosim.runner import run_scenario

    s = run_scenario(load_scenario(), None, plots=False, mcap=False, quiet=True,
                     variants=["zvd_identified", "settle_robust"], program=False,
                     robustness=True)  # fmt: skip
    zvd, rob = s["variants"]["zvd_identified"], s["variants"]["settle_robust"]
    assert rob["limits_ok"] and zvd["limits_ok"]
    assert rob["settle_s"] < zvd["settle_s"]
    assert rob["settle_grid_p95_s"] < zvd["settle_grid_p95_s"]
    assert rob["settle_grid_p95_s"] <= 1.72  # the grid goal (measured 1.719 s)
    assert rob["trial_moves"] == 1
    assert rob["move_end_s"] <= rob["settle_s"] + 0.15 + 1e-9
    assert s["fastest"]["settle_grid_p95_s"] == "settle_robust"
    assert s["trials"]["scored_seed"] not in [m["seed"] for m in s["trials"]["moves"]]
