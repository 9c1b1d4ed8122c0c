"""`zts fmu build`: the command-line contract (path, JSON keys, value references, exit 2)."""

from __future__ import annotations

import json

import fmpy
import pytest
from fmpy.validation import validate_fmu

from cosim.cli import main


@pytest.mark.parametrize("version", [2, 3])
def test_json_object_describes_the_fmu(version, tmp_path, capsys):
    rc = main(["fmu", "build", "--fmi", str(version), "--out", str(tmp_path), "--json"])
    captured = capsys.readouterr()
    assert rc == 0
    out = json.loads(captured.out)  # exactly one object on stdout
    assert {"fmu", "fmi_version", "model_identifier", "variables"} <= set(out)
    assert out["fmi_version"] == f"{version}.0" and out["model_identifier"] == "ztd_shaper"
    assert validate_fmu(out["fmu"]) == []
    md = fmpy.read_model_description(out["fmu"])
    declared = {(v.name, v.causality, v.valueReference) for v in md.modelVariables}
    listed = {(v["name"], v["causality"], v["value_reference"]) for v in out["variables"]}
    assert listed == declared
    # the designed shaper is in the start values
    starts = {v.name: v.start for v in md.modelVariables}
    a1 = starts["A_1"] if version == 2 else starts["A"].split()[0]
    assert float(a1) == pytest.approx(out["shaper"]["amplitudes"][0], abs=0, rel=1e-15)
    assert int(starts["n_impulses"]) == len(out["shaper"]["amplitudes"])


def test_plain_output_is_the_path(tmp_path, capsys):
    rc = main(["fmu", "build", "--out", str(tmp_path), "--shaper", "zvd", "--t-acc", "0.3"])
    out = capsys.readouterr().out.strip()
    assert rc == 0 and out == str(tmp_path / "ztd_shaper-fmi2.fmu")


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--t-acc", "-0.1"], "t_acc = -0.1 s must satisfy 0 <= t_acc < T"),
        (["--t-acc", "fast"], "t_acc = 'fast': it must be a number"),
        (["--t-acc", "auto"], "needs a path limit"),
        (["--t-acc", "auto", "--v-path-max", "1.0"], "even conventional shaping"),
        (["--v-path-max", "-2"], "--v-path-max"),
        (["--step", "0"], "step h = 0.0 s"),
        (["--move-duration", "-1"], "--move-duration"),
        (["--ramp-fraction", "0.8"], "--ramp-fraction"),
    ],
)
def test_bad_values_exit_2_with_one_line(argv, needle, tmp_path, capsys):
    rc = main(["fmu", "build", "--out", str(tmp_path), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert needle in err[-1] and err[-1].startswith("zts fmu build: error:")


def test_missing_compiler_says_what_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    monkeypatch.delenv("CC", raising=False)
    rc = main(["fmu", "build", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len([e for e in err if "error" in e]) == 1
    assert "no C compiler found" in err[-1] and "install" in err[-1]


def test_a_t_acc_below_t_n_builds_with_its_delay_said(tmp_path, capsys):
    # paper eq. 11 generalised: zvdd (t_n about 0.33 s) at t_acc 0.2 s ends t_n - t_acc late
    rc = main(["fmu", "build", "--out", str(tmp_path), "--shaper", "zvdd", "--json"])
    captured = capsys.readouterr()
    assert rc == 0
    assert "ends" in captured.err and "after the unshaped one" in captured.err
    t_n = json.loads(captured.out)["shaper"]["duration"]
    assert t_n > 0.2


@pytest.mark.parametrize("version", [2, 3])
def test_t_acc_auto_sets_the_mode_and_the_limits(version, tmp_path, capsys):
    from fmu_helpers import Driver

    from zts_fmu.blocks.core import CCore
    from zts_fmu.shaping.shaper import Shaper

    argv = ["fmu", "build", "--fmi", str(version), "--out", str(tmp_path), "--json",
            "--t-acc", "auto", "--path-length", "1.2", "--v-path-max", "3.0",
            "--a-path-max", "12"]  # fmt: skip
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    md = fmpy.read_model_description(out["fmu"])
    starts = {v.name: v.start for v in md.modelVariables}
    assert int(starts["t_acc_mode"]) == 1 and float(starts["v_path_max"]) == 3.0
    drv = Driver(out["fmu"], tmp_path / "run")
    drv.initialize()
    t_acc, delay = drv.get_real(["t_acc_used", "delay"])
    drv.close()
    designed = Shaper(out["shaper"]["amplitudes"], out["shaper"]["times"])
    core = CCore(designed, step=1e-3, t_acc="auto", move_duration=1.0, path_length=1.2,
                 v_path_max=3.0, a_path_max=12.0)  # fmt: skip
    assert (t_acc, delay) == (core.t_acc, core.delay) and delay == 0.0
