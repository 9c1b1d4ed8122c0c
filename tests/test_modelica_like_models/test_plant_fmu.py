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


# ---- the Model Exchange form: the continuous plant, integrated by the importer ----------
@pytest.fixture(scope="module", params=[2, 3])
def built_me(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"me{request.param}")
    me = build_plant_fmu(request.param, out, H, interface="model-exchange")
    cs = build_plant_fmu(request.param, out, H)
    return me[0], cs[0], me[1]


def _on_master(path, u, **kw):
    from cosim.engine.blocks import Playback
    from cosim.engine.fmu_block import FmuBlock
    from cosim.engine.master import Master

    with Master(H) as m:
        b = m.add(FmuBlock(path, "p", **kw))
        names = list(b.input_ports)
        m.add(Playback({k: u[:, i] for i, k in enumerate(names)}))
        for k in names:
            m.connect(f"playback.{k}", f"p.{k}")
        m.record(*[f"p.{k}" for k in b.output_ports])
        res = m.run(u.shape[0] - 1)
    assert res.ok, res.error
    return np.column_stack([res[f"p.{k}"][:, 0] for k in b.output_ports])


@pytest.mark.slow  # builds the 30-state ME plant (15-20 s)
def test_me_plant_validates_and_follows_the_exact_discretisation(built_me):
    from fmpy import read_model_description

    me, cs, sys_c = built_me
    assert validate_fmu(str(me)) == []
    md = read_model_description(str(me))
    assert md.coSimulation is None and md.modelExchange is not None
    assert md.numberOfContinuousStates == sys_c.nstates == 30
    u = move_inputs(1500, H)
    exact = _on_master(cs, u)
    # CVODE at rtol 1e-10 (the scenario runner's setting): measured 9.9e-10 rad, 4.5e-8 rad/s
    cvode = _on_master(me, u, solver="cvode", relative_tolerance=1e-10)
    assert np.abs(cvode[:, :12:6] - exact[:, :12:6]).max() < 1e-8  # q_link of joints 1, 6
    assert np.abs(cvode - exact).max() < 2e-7
    # RK4 at the communication step: the inputs are held, so RK4 approximates the ZOH exactly
    # to its truncation error (measured 1.1e-9 rad)
    rk4 = _on_master(me, u, solver="rk4")
    assert np.abs(rk4[:, :6] - exact[:, :6]).max() < 1e-8


@pytest.mark.slow  # builds the 30-state ME plant (15-20 s)
def test_me_plant_free_response_equals_fmpy_with_the_same_solver(built_me):
    from fmpy import simulate_fmu

    me, _, sys_c = built_me
    x0 = np.linspace(-0.01, 0.02, sys_c.nstates)  # a free response: no input, an initial state
    from cosim.engine.fmu_block import FmuBlock
    from cosim.engine.master import Master

    outs = ["j1_q_link", "j4_qd_link", "j6_q_motor"]
    fmi3 = me.name.endswith("fmi3.fmu")
    start = {"x0": list(x0)} if fmi3 else {f"x0_{i + 1}": v for i, v in enumerate(x0)}
    for solver, fsolver in (("cvode", "CVode"), ("euler", "Euler")):
        ref = simulate_fmu(str(me), stop_time=1.0, output_interval=H, step_size=H,
                           solver=fsolver, start_values=start, record_events=False,
                           output=outs)  # fmt: skip
        with Master(H) as m:
            m.add(FmuBlock(me, "p", parameters=start, solver=solver, max_step=1.0 / 50,
                           group_vectors=False))  # fmt: skip
            for k in outs:
                m.record(f"p.{k}")
            res = m.run(1000)
        for k in outs:
            np.testing.assert_allclose(res[f"p.{k}"][:, 0], ref[k], rtol=0, atol=1e-9)
        assert np.abs(ref["j1_q_link"]).max() > 1e-3  # it moves


@pytest.mark.slow  # builds the 30-state ME plant (15-20 s)
def test_build_plant_me_command_checks_against_python(tmp_path, capsys):
    assert main(["fmu", "build-plant", "--interface", "me", "--out", str(tmp_path),
                 "--json"]) == 0  # fmt: skip
    doc = json.loads(capsys.readouterr().out)
    assert doc["interface"] == "model-exchange" and doc["validation_problems"] == []
    assert doc["model_identifier"] == "zts_plant_me" and doc["states"] == 30
    assert doc["max_abs_error_vs_python"] < 2e-7  # measured 4.5e-8 (a velocity)
