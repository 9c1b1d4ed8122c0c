"""Model Exchange FMUs under the master's integrator, and FMI 3 structural parameters.

Against fmpy, the same solver and the same step:

- the Modelica Association's Reference FMUs (BouncingBall: state events; VanDerPol:
  stiff-ish; Dahlquist: x' = -k x; Stair: time events and a terminate request), FMI 2 and
  3, under CVODE and forward Euler: equal to fmpy's ``simulate_fmu`` to 1e-9;
- StateSpace (FMI 3) with m = n = r = 2 set in Configuration Mode: equal to fmpy's
  FMU3Slave driven by hand to 0.0; in CI the same with the hand-written resizable3 FMU
  (tests/fmus/resizable3.c: arrays sized by a structural parameter n).

The Reference FMUs are not vendored: build them from modelica/Reference-FMUs with cmake
(``-DFMI_VERSION=2`` and ``3``) in a folder of your own and point ZTS_REFERENCE_FMUS at the
folders holding the .fmu files (os.pathsep between them); the tests skip, saying so,
where it is not set. The project's own ME FMUs of the same behaviour (tests/me_fmus.py,
built by the project's builder with its Model Exchange glue) run the same comparison in
CI, validated by fmpy.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from cosim.engine.fmu_block import FmuBlock, FmuError
from cosim.engine.master import Master

ME_MODELS = ("BouncingBall", "VanDerPol", "Dahlquist", "Stair")


def _reference_fmus() -> dict[tuple[str, str], Path]:
    from fmpy import read_model_description

    found = {}
    for folder in filter(None, os.environ.get("ZTS_REFERENCE_FMUS", "").split(os.pathsep)):
        for f in Path(folder).glob("*.fmu"):
            try:
                md = read_model_description(str(f))
            except Exception:  # noqa: BLE001 - not an FMU this test uses
                continue
            ident = (md.coSimulation or md.modelExchange).modelIdentifier
            found[(ident, md.fmiVersion)] = f
    return found


REF = _reference_fmus()
NEEDS_REF = pytest.mark.skipif(
    not REF, reason="ZTS_REFERENCE_FMUS (folders of the built Reference FMUs, not vendored) "
    "is not set")  # fmt: skip


def me_against_fmpy(path: Path, solver: str) -> tuple[float, int]:
    """Our ME block and fmpy's simulate_fmu on the FMU's default experiment, the same
    solver and step; returns (largest output difference, rows compared)."""
    from fmpy import read_model_description, simulate_fmu

    md = read_model_description(str(path))
    stop = float(md.defaultExperiment.stopTime)
    h = float(md.defaultExperiment.stepSize or 1e-2)
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    ref = simulate_fmu(str(path), stop_time=stop, output_interval=h, step_size=h,
                       solver={"cvode": "CVode", "euler": "Euler"}[solver],
                       record_events=False, fmi_type="ModelExchange", output=outs)  # fmt: skip
    with Master(h) as m:
        m.add(FmuBlock(path, "m", interface="model-exchange", solver=solver,
                       max_step=stop / 50))  # fmpy's CVODE maximum step  # fmt: skip
        for o in outs:
            m.record(f"m.{o}")
        res = m.run(int(round(stop / h)))
    assert res.ok, res.error
    # fmpy stops at a terminate request without a row there; ours has one
    k = min(len(ref), len(res.t))
    assert k >= len(ref) and abs(len(res.t) - len(ref)) <= 1
    np.testing.assert_allclose(res.t[:k], ref["time"][:k], rtol=0, atol=1e-12)
    err = max(float(np.max(np.abs(res[f"m.{o}"][:k, 0].astype(float) - ref[o][:k].astype(float))))
              for o in outs)  # fmt: skip
    return err, k


@NEEDS_REF
@pytest.mark.parametrize("solver", ["cvode", "euler"])
@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("model", ME_MODELS)
def test_reference_me_models_equal_fmpy_with_the_same_solver_and_step(model, version, solver):
    path = REF.get((model, version))
    if path is None:
        pytest.skip(f"{model} FMI {version} is not among the built Reference FMUs")
    err, rows = me_against_fmpy(path, solver)
    assert err <= 1e-9, (model, version, solver, err)  # measured: <= 4.9e-13
    assert rows > 40


@NEEDS_REF
def test_state_space_with_structural_parameters_equals_fmpy():
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave

    path = REF.get(("StateSpace", "3.0"))
    if path is None:
        pytest.skip("StateSpace FMI 3.0 is not among the built Reference FMUs")
    A, B = [-1.0, 0.5, -0.3, -2.0], [1.0, 0.0, 0.5, 2.0]
    C, D, x0, u = [1.0, 0.2, 0.0, 1.0], [0.1, 0.0, 0.0, 0.3], [0.5, -0.25], [1.5, -0.5]
    h, n = 0.01, 200
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    folder = extract(str(path))
    s = FMU3Slave(guid=md.instantiationToken, unzipDirectory=folder,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="ref")  # fmt: skip
    try:
        s.instantiate()
        s.enterConfigurationMode()
        try:
            for k in "mnr":
                s.setUInt64([vr[k]], [2])
        except FMICallException:
            accepted = False
        else:
            accepted = True
        if not accepted:
            # Reference-FMUs' setUInt64 of this build checks nValues after taking the value:
            # no importer can set m. The master must then refuse in one line, naming m.
            with pytest.raises(FmuError, match=r"refused parameter 'm' = 2 \(status 3\)") as e:
                with Master(h) as m:
                    m.add(FmuBlock(path, "ss", parameters={"m": 2, "n": 2, "r": 2}))
                    m.record("ss.y")
                    m.run(1)
            assert "\n" not in str(e.value)
            return
        s.exitConfigurationMode()
        for k, v in (("A", A), ("B", B), ("C", C), ("D", D), ("x0", x0)):
            s.setFloat64([vr[k]], v)
        s.enterInitializationMode(startTime=0.0)
        s.setFloat64([vr["u"]], u)
        s.exitInitializationMode()
        ref = [s.getFloat64([vr["y"]], 2)]
        for k in range(n):
            s.doStep(k * h, h)
            ref.append(s.getFloat64([vr["y"]], 2))
        s.terminate()
    finally:
        s.freeInstance()
        shutil.rmtree(folder, ignore_errors=True)
    with Master(h) as m:
        b = m.add(FmuBlock(path, "ss", parameters={"m": 2, "n": 2, "r": 2, "A": A, "B": B,
                                                    "C": C, "D": D, "x0": x0}))  # fmt: skip
        assert b.input_ports["u"].size == 2 and b.output_ports["y"].size == 2
        b.set_input("u", u)
        m.record("ss.y")
        res = m.run(n)
    np.testing.assert_array_equal(res["ss.y"], np.array(ref))
    # what does not fit is refused in one line, before anything runs
    for bad, words in (({"m": 2, "n": 2, "r": 2, "A": [1.0, 2.0, 3.0]},
                        "parameter 'A' has 4 elements: 3 values were given"),
                       ({"m": 7}, "refused parameter 'm' = 7")):  # fmt: skip
        with pytest.raises(FmuError, match=words) as e:
            with Master(h) as m:
                m.add(FmuBlock(path, "ss", parameters=bad))
                m.record("ss.y")
                m.run(1)
        assert "\n" not in str(e.value)


@pytest.fixture(scope="module")
def own_me(tmp_path_factory):
    from me_fmus import MODELS, build_me_fmu

    out = tmp_path_factory.mktemp("own_me")
    return {(name, v): build_me_fmu(name, v, out / str(v)) for name in MODELS for v in (2, 3)}


@pytest.mark.slow  # builds the eight ME FMUs (about 30 s)
@pytest.mark.parametrize("solver", ["cvode", "euler"])
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("model", ME_MODELS)
def test_own_me_models_equal_fmpy_with_the_same_solver_and_step(own_me, model, version, solver):
    from fmpy.validation import validate_fmu

    path = own_me[(model, version)]
    assert validate_fmu(str(path)) == []
    err, rows = me_against_fmpy(path, solver)
    assert err <= 1e-9, (model, version, solver, err)  # measured: <= 4.9e-13
    assert rows > 40


@pytest.mark.slow  # builds the eight ME FMUs (about 30 s)
def test_own_me_models_events_and_terminate(own_me):
    """What the models are for: BouncingBall bounces (state events) and comes to rest,
    Stair counts at time events and asks to end at stop_at = 9."""
    with Master(0.01) as m:
        m.add(FmuBlock(own_me[("BouncingBall", 2)], "b", interface="model-exchange"))
        m.record("b.h", "b.v")
        res = m.run(300)
    h, v = res["b.h"][:, 0], res["b.v"][:, 0]
    assert h.min() > -1e-6 and np.sum(np.diff(np.sign(v)) > 0) >= 3  # several bounces
    # the first impact: free fall from 1 m, sqrt(2 / 9.81) = 0.4515 s
    first = np.argmax(np.diff(v) > 0) + 1
    assert abs(res.t[first] - 0.4515) <= 0.011
    with Master(0.2) as m:
        m.add(FmuBlock(own_me[("Stair", 3)], "s"))
        m.record("s.counter")
        res = m.run(50)
    assert res.terminated_by == "s" and res["s.counter"][-1, 0] == 9
    assert abs(res.t[-1] - 9.0) < 1e-9


def test_bad_interface_and_solver_settings_are_refused_in_one_line(tmp_path):
    from zts_fmu.fmu import build_lti_fmu

    cs_only = build_lti_fmu([[0.5]], [[1.0]], [[1.0]], [[0.0]], step=1e-3, input_names=["u"],
                            output_names=["y"], out_dir=tmp_path)  # fmt: skip
    for kwargs, words in (
        ({"interface": "model-exchange"}, "has no model-exchange interface"),
        ({"interface": "both"}, "interface 'both': use"),
        ({"solver": "dopri"}, "solver 'dopri': use one of cvode, euler, rk4"),
        ({"substeps": 0}, "substeps = 0: it must be an integer >= 1"),
        ({"relative_tolerance": 0.0}, "relative_tolerance = 0.0"),
        ({"max_step": -1.0}, "max_step = -1.0 s"),
    ):
        with pytest.raises(FmuError, match=words) as e:
            FmuBlock(cs_only, "p", **kwargs).close()
        assert "\n" not in str(e.value)


# ---- structural parameters in CI: the hand-written resizable3 FMU ------------------------
def _resizable_by_hand(path, n, gain, u, h, steps):
    """fmpy's FMU3Slave driven through Configuration Mode by hand: the reference."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(path))
    folder = extract(str(path))
    s = FMU3Slave(guid=md.instantiationToken, unzipDirectory=folder,
                  modelIdentifier="resizable3", instanceName="ref")  # fmt: skip
    try:
        s.instantiate()
        s.enterConfigurationMode()
        s.setUInt64([1], [n])
        s.exitConfigurationMode()
        s.setFloat64([2], gain)
        s.enterInitializationMode(startTime=0.0)
        s.setFloat64([3], u)
        s.exitInitializationMode()
        rows = [s.getFloat64([4], n)]
        for k in range(steps):
            s.doStep(k * h, h)
            rows.append(s.getFloat64([4], n))
        s.terminate()
    finally:
        s.freeInstance()
        shutil.rmtree(folder, ignore_errors=True)
    return np.array(rows)


def test_structural_parameters_through_configuration_mode_equal_fmpy(tmp_path):
    from everything_fmus import build_resizable_fmu

    path = build_resizable_fmu(tmp_path)
    h, steps = 0.01, 100
    for n in (2, 5):
        gain = [0.5 * (k + 1) for k in range(n)]
        u = [1.0 - 0.3 * k for k in range(n)]
        ref = _resizable_by_hand(path, n, gain, u, h, steps)
        with Master(h) as m:
            b = m.add(FmuBlock(path, "r", parameters={"n": n, "gain": gain}))
            assert b.input_ports["u"].size == n and b.output_ports["y"].size == n
            b.set_input("u", u)
            m.record("r.y")
            res = m.run(steps)
        np.testing.assert_array_equal(res["r.y"], ref)
        assert abs(res["r.y"][-1, 0] - gain[0] * u[0] * steps * h) < 1e-12
    # a size the FMU refuses, and arrays that do not fit: one line each, before any run
    for bad, words in (({"n": 9}, r"refused parameter 'n' = 9 \(status 3\): n = 9: it must be"),
                       ({"n": 2, "gain": [1.0, 2.0, 3.0]},
                        "parameter 'gain' has 2 elements: 3 values were given")):  # fmt: skip
        with pytest.raises(FmuError, match=words) as e:
            with Master(h) as m:
                m.add(FmuBlock(path, "r", parameters=bad))
                m.record("r.y")
                m.run(1)
        assert "\n" not in str(e.value)
