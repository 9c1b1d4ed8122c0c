"""The plant FMU (FMI 2.0 and 3.0) against the Python model, fmpy validation, the command."""

import json

import control as ct
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from cosim.cli import main
from modelica_like_models.axis import LinearPlantBlock
from modelica_like_models.plant_fmu import build_plant_fmu, move_inputs, run_plant_fmu

H = 1e-3


@pytest.fixture(scope="module", params=[2, 3])
def built(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"fmi{request.param}")
    return build_plant_fmu(request.param, out, H)


def test_fmu_passes_fmpy_validation(built):
    path, _, _ = built
    assert validate_fmu(str(path)) == []


def test_fmu_matches_python_block_to_1e9(built):
    path, sys_c, _ = built
    u = move_inputs(1500, H)
    y = run_plant_fmu(path, u, H)
    block = LinearPlantBlock(sys_c, H)
    block.reset()
    ref = np.empty_like(y)
    for k, row in enumerate(u):
        block.set_input("q_ref", row[:6])
        block.set_input("v_ff", row[6:])
        ref[k] = np.concatenate([block.outputs[p] for p in ("q_link", "qd_link", "q_motor")])
        block.step(k, H)
    assert np.max(np.abs(y - ref)) < 1e-9


def test_fmu_step_response_equals_continuous_model(built):
    # a held step is exact under zero-order hold: the FMU equals the continuous response
    path, sys_c, _ = built
    n = 1000
    u = np.zeros((n, 12))
    u[:, 2] = 1.0  # joint 3 setpoint step
    y = run_plant_fmu(path, u, H)
    step = ct.step_response(sys_c, T=np.arange(n) * H, input=2)
    assert np.max(np.abs(y - np.squeeze(step.outputs).T)) < 1e-9


@pytest.mark.slow
def test_build_plant_command_json(capsys, tmp_path):
    rc = main(["fmu", "build-plant", "--fmi", "2", "--out", str(tmp_path), "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    d = json.loads(out)
    assert d["validation_problems"] == []
    assert d["max_abs_error_vs_python"] < 1e-9
    assert d["inputs"][:2] == ["j1_q_ref", "j2_q_ref"] and d["inputs"][6] == "j1_v_ff"
    assert d["outputs"][0] == "j1_q_link" and d["outputs"][-1] == "j6_q_motor"
    assert (tmp_path / "zts_plant-fmi2.fmu").is_file()


def test_build_plant_bad_step(capsys, tmp_path):
    rc = main(["fmu", "build-plant", "--step", "-1", "--out", str(tmp_path)])
    _, err = capsys.readouterr()
    assert rc == 2 and "--step" in err and err.count("\n") == 1


@pytest.mark.slow
def test_fmi2_plant_under_libcosim_equals_continuous_step(tmp_path):
    # an independent importer: libcosim (pinned child process) runs the FMI 2.0 plant
    pytest.importorskip("libcosimpy")
    from cosim.engine.libcosim_ref import run_libcosim

    path, sys_c, _ = build_plant_fmu(2, tmp_path, H)
    n = 1000
    names = ["j3_q_link", "j3_qd_link", "j3_q_motor"]
    out = run_libcosim(
        {"plant": str(path)},
        [],
        H,
        n,
        [f"plant.{v}" for v in names],
        initial={"plant.j3_q_ref": 1.0},
    )
    # libcosim records after each step: samples at t = h, 2h, ..., n h
    assert out["t"][0] == pytest.approx(H) and len(out["t"]) == n
    step = ct.step_response(sys_c, T=np.arange(n + 1) * H, input=2)
    ref = np.squeeze(step.outputs)
    for v in names:
        row = sys_c.output_labels.index(v)
        assert np.max(np.abs(np.array(out["signals"][f"plant.{v}"]) - ref[row, 1:])) < 1e-9
