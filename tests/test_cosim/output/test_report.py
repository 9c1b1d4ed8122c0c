"""The run table: the can: line of a CAN run and '-' for a run whose axes never moved."""

from __future__ import annotations

import pytest

from cosim.output.report import MOTION_KEYS, format_table


def _summary(**metrics):
    base = {"move_end_s": 1.5, "settle_s": 2.54, "settle_true_s": 2.535,
            "settle_01mm_true_s": 3.5, "overshoot_mm": 10.12, "overshoot_z_mm": 0.46,
            "overshoot_y_mm": 10.01, "overshoot_past_mm": 9.99, "rebound_mm": 6.76,
            "residual_mm": 2.75, "path_deviation_m": 9.7e-11, "limits": "ok",
            "limits_ok": True}  # fmt: skip
    base.update(metrics)
    return {
        "scenario": {"scenario": {"name": "line"}, "limits": {"joint_speed": "robot"}},
        "rigid_bound_s": 1.5,
        "variants": {"unshaped": base},
        "run_dir": "/tmp/x",
    }


def test_a_run_without_can_has_no_can_line():
    assert not [x for x in format_table(_summary()) if x.startswith("can:")]


def test_a_can_run_says_load_late_cycles_and_stop_reason():
    lines = format_table(_summary(can_bus_load=0.6754, can_late_cycles=3,
                                  can_queue_delay_max_s=0.00145,
                                  can_stop_reason="completed 3000 steps (t = 3 s)",
                                  can_axes_moved=True))  # fmt: skip
    (can,) = [x for x in lines if x.startswith("can:")]
    assert can == ("can: unshaped: bus load 67.5 %, 3 late cycles, longest queueing 1.45 ms, "
                   "stop: completed 3000 steps (t = 3 s)")  # fmt: skip
    row = next(x for x in lines if x.startswith("unshaped "))
    assert "2.540" in row and "10.12" in row


def test_a_run_whose_axes_never_moved_shows_no_motion_figures():
    lines = format_table(_summary(can_bus_load=0.62, can_late_cycles=1001,
                                  can_stop_reason="completed 2000 steps (t = 2 s)",
                                  can_axes_moved=False))  # fmt: skip
    row = next(x for x in lines if x.startswith("unshaped ")).split()
    # every motion column is '-' (the grid's are not shown without --robustness), the path
    # deviation of the command, the trial moves (none given) and the verdict stay
    shown = [k for k in MOTION_KEYS if not k.startswith("settle_grid")]
    assert row[1 : 1 + len(shown)] == ["-"] * len(shown)
    assert row[-3:] == ["9.70e-11", "-", "ok"]
    assert any("the axes never moved" in x for x in lines if x.startswith("can:"))


@pytest.mark.slow
def test_a_can_run_with_a_silent_drive_never_moves_and_says_so(tmp_path, capsys):
    from cosim.cli import main

    scen = tmp_path / "silent.toml"
    scen.write_text('[scenario]\nduration = 1.0\nvariants = ["unshaped"]\n[can]\nenabled = true\n'
                    'faults = "silent:node=1,t=0.0"\n[program]\nrun = false\n')  # fmt: skip
    assert main(["run", str(scen), "--out", str(tmp_path / "o"), "--no-plots"]) == 0
    out, err = capsys.readouterr()
    # a run whose TCP never moved is a failed run (its reason on the progress line)
    assert "unshaped        FAILED: " in err
    (can,) = [x for x in out.splitlines() if x.startswith("can:")]
    assert "late cycles" in can and "stop: completed 1000 steps" in can
    assert "the axes never moved (motion metrics '-')" in can
