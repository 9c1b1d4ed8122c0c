"""The discrete linear plant FMU (build_lti_fmu) against the difference equation in numpy.

    u[n] -> [x[n+1] = Ad x[n] + Bd u[n],  y[n] = Cd x[n] + Dd u[n]] -> y[n]

Outputs must match a numpy loop to 1e-12 (relative to the output size), and the
modelDescription must list as direct dependencies exactly the non-zero columns of Dd.
"""

from __future__ import annotations

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu
from fmu_helpers import Driver

from zts_fmu.fmu import FmuBuildError, build_lti_fmu

H = 1e-3


def _system(seed=3, nx=3, nu=2, ny=2):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(nx, nx))
    A *= 0.95 / max(abs(np.linalg.eigvals(A)))  # stable: spectral radius 0.95
    B = rng.normal(size=(nx, nu))
    C = rng.normal(size=(ny, nx))
    D = np.array([[0.5, 0.0], [0.0, 0.0]])[:ny, :nu]
    return A, B, C, D


def _reference(A, B, C, D, u, x0):
    x = np.array(x0, dtype=float)
    y = np.empty((u.shape[0], C.shape[0]))
    for n in range(u.shape[0]):
        y[n] = C @ x + D @ u[n]
        x = A @ x + B @ u[n]
    return y


@pytest.mark.parametrize("version", [2, 3])
def test_lti_fmu_matches_difference_equation(version, tmp_path):
    A, B, C, D = _system()
    x0 = [0.1, -0.2, 0.3]
    path = build_lti_fmu(
        A, B, C, D, step=H, input_names=["f", "g"], output_names=["p", "q"],
        fmi_version=version, out_dir=tmp_path, model_identifier="plant", x0=x0,
    )  # fmt: skip
    assert validate_fmu(str(path)) == []
    u = np.random.default_rng(7).normal(size=(500, 2))
    drv = Driver(path, tmp_path / "x")
    drv.initialize()
    y = np.empty((500, 2))
    for n in range(500):
        drv.set("f", float(u[n, 0]))
        drv.set("g", float(u[n, 1]))
        y[n] = drv.get_real(["p", "q"])  # y[n] = C x[n] + D u[n]: feedthrough on get
        drv.do_step(n * H, H)
    drv.close()
    want = _reference(A, B, C, D, u, x0)
    err = float(np.max(np.abs(y - want)))
    assert err <= 1e-12 * max(1.0, float(np.abs(want).max())), err


@pytest.mark.parametrize("version", [2, 3])
def test_dependencies_are_the_nonzero_columns_of_d(version, tmp_path):
    A, B, C, D = _system()
    path = build_lti_fmu(
        A, B, C, D, step=H, input_names=["f", "g"], output_names=["p", "q"],
        fmi_version=version, out_dir=tmp_path, model_identifier="plant",
    )  # fmt: skip
    md = fmpy.read_model_description(str(path))
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
    assert deps == {"p": ["f"], "q": []}


def test_static_gain_without_states(tmp_path):
    path = build_lti_fmu(
        np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[2.5]], step=H,
        input_names=["u"], output_names=["y"], out_dir=tmp_path, model_identifier="gain",
    )  # fmt: skip
    assert validate_fmu(str(path)) == []
    drv = Driver(path, tmp_path / "x")
    drv.initialize()
    drv.set("u", 1.5)
    assert drv.get_real(["y"]) == [3.75]
    drv.do_step(0.0, H)
    drv.set("u", -2.0)
    assert drv.get_real(["y"]) == [-5.0]
    drv.close()


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"Dd": [[0.0, 1.0]]}, "Dd has shape (1, 2)"),
        ({"Ad": [[1.0, 0.0]]}, "Ad has shape"),
        ({"Ad": [[float("nan")]]}, "Ad has a non-finite entry"),
        ({"input_names": ["u\tv"]}, "no control characters"),
        ({"input_names": [""]}, "expected a name of 1 to 256 characters"),
        ({"input_names": ["y"]}, "must be unique"),
        ({"step": 0.0}, "step = 0.0 s"),
        ({"output_names": []}, "0 outputs"),
    ],
)
def test_bad_plant_definitions_are_named(kwargs, needle, tmp_path):
    args = {
        "Ad": [[0.9]], "Bd": [[0.1]], "Cd": [[1.0]], "Dd": [[0.0]], "step": H,
        "input_names": ["u"], "output_names": ["y"],
    }  # fmt: skip
    args.update(kwargs)
    with pytest.raises(FmuBuildError) as info:
        build_lti_fmu(
            args.pop("Ad"), args.pop("Bd"), args.pop("Cd"), args.pop("Dd"), out_dir=tmp_path,
            **args,
        )  # fmt: skip
    assert needle in str(info.value), str(info.value)


def test_dotted_names_and_degrees_build_and_read_back_with_their_factor(tmp_path):
    # FMI-legal names that are no C identifiers, and deg with its factor pi/180 (FMI 2
    # BaseUnit factor): fmpy validates the FMU and reads the units back
    import math

    path = build_lti_fmu(
        [[1.0]], [[0.001]], [[1.0]], [[0.5]], step=0.001,
        input_names=["axis1.phi_ref"], output_names=['axis1.phi "out"'],
        input_units=["deg"], output_units=["deg/s"], out_dir=tmp_path,
        model_identifier="deg_plant",
    )  # fmt: skip
    assert validate_fmu(str(path)) == []
    md = fmpy.read_model_description(str(path))
    units = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert units["deg"].rad == 1 and math.isclose(units["deg"].factor, math.pi / 180, rel_tol=1e-15)
    assert units["deg/s"].s == -1 and math.isclose(units["deg/s"].factor, math.pi / 180)
    assert {v.name: v.unit for v in md.modelVariables}["axis1.phi_ref"] == "deg"
    res = fmpy.simulate_fmu(str(path), stop_time=0.01, output_interval=0.001,
                            start_values={"axis1.phi_ref": 2.0})  # fmt: skip
    # x[n+1] = x + 0.001 u, y = x + 0.5 u with u = 2: y(t_n) = 0.002 n + 1
    n = np.arange(res.shape[0])
    assert np.allclose(res['axis1.phi "out"'], 0.002 * n + 1.0, atol=1e-12)
