"""The master on FMUs that use what FMI offers (tests/fmus: every type, terminate,
events, resources, arrays), cross-checked against fmpy at the same step.

Equal results here means bit-equal (tolerance 0): the same FMU binary computes every value,
the two importers only move them; a difference would be an importer's conversion or
timing error; only the input fmpy interpolates is 1 ulp off. The one documented shift:
fmpy's simulate_fmu samples after doStep and before it sets the next input, so a
feedthrough output of a varying input lags one row. Wiring of the connection test::

    src (FMI 3 everything) .y_f64 .y_i32 .y_bool .y_str --> dst (FMI 2 everything) .u_*
"""

from __future__ import annotations

import logging
from types import SimpleNamespace

import fmpy
import numpy as np
import pytest
from everything_fmus import RESOURCE_VALUE, build_everything_fmu
from fmpy.validation import validate_fmu

from cosim.engine.fmu_block import FmuBlock, FmuError, fmu_ports
from cosim.engine.master import Master, WiringError
from zts_fmu.blocks.contract import Block, Port, StepStatus

H = 1e-3
TYPES3 = {"f64": "Float64", "f32": "Float32", "i8": "Int8", "u8": "UInt8", "i16": "Int16",
          "u16": "UInt16", "i32": "Int32", "u32": "UInt32", "i64": "Int64", "u64": "UInt64",
          "bool": "Boolean", "str": "String", "bin": "Binary"}  # fmt: skip
TYPES2 = {"f64": "Float64", "i32": "Int32", "bool": "Boolean", "str": "String"}


@pytest.fixture(scope="session")
def everything(tmp_path_factory):
    out = tmp_path_factory.mktemp("everything")
    return {v: build_everything_fmu(v, out) for v in (2, 3)}


class Sine(Block):
    """u_n = sin(2 pi 3 t_n): a time-varying Float64 source (state-only output)."""

    def __init__(self):
        super().__init__("sine", output_ports={"u": Port(1, unit="m")})

    def reset(self):
        self.outputs["u"][0] = 0.0

    def step(self, n, h):
        t = (n + 1) * h
        self.outputs["u"][0] = np.sin(2 * np.pi * 3 * t)
        return StepStatus.OK


def test_the_fmus_validate_and_every_type_is_a_port_of_its_type(everything):
    for v, types in ((2, TYPES2), (3, TYPES3)):
        assert validate_fmu(str(everything[v])) == []
        with FmuBlock(everything[v], "e") as b:
            for short, t in types.items():
                assert b.input_ports[f"u_{short}"].type == t
                assert b.output_ports[f"y_{short}"].type == t
                assert b.feedthrough[f"y_{short}"] == (f"u_{short}",)
            # the FMI 3 array and the FMI 2 indexed scalars are one port of 3
            assert b.input_ports["u_arr"].size == 3 and b.output_ports["y_arr"].size == 3
            assert b.output_ports["stairs"].type == "Int32" and "x" not in b.feedthrough
            assert b.inputs["u_bool"].dtype == np.bool_
    with FmuBlock(everything[3]) as b:
        assert b.inputs["u_u64"].dtype == np.uint64 and b.input_ports["u_u64"].default == (1000,)
        assert b.input_ports["u_bin"].default == (b"\xff",)


def _master_run(path, n, parameters, sine=True):
    m = Master(H)
    b = m.add(FmuBlock(path, "e", parameters=parameters))
    if sine:
        m.add(Sine())
        m.connect("sine.u", "e.u_f64")
    m.record(*[f"e.{p}" for p in b.output_ports])
    with m:
        return m.run(n), dict(b.output_ports)


@pytest.mark.parametrize("version", [2, 3])
def test_master_equals_fmpy_at_the_same_step(everything, version):
    # a sine into u_f64, every other input at its start, a terminate request at 0.3 s
    path = everything[version]
    params = {"stop_at": 0.3, "period": 0.05}
    res, outs = _master_run(path, 1000, params)
    assert res.ok and res.terminated_by == "e"
    assert "requested to terminate at t = 0.3 s: stop_at reached" in res.stop_reason
    assert res.t[-1] == pytest.approx(0.3, abs=1e-12) and len(res.t) == 301
    t = np.arange(1001) * H
    signal = np.array(list(zip(t, np.sin(2 * np.pi * 3 * t), strict=True)),
                      dtype=[("time", float), ("u_f64", float)])  # fmt: skip
    numeric = [p for p, port in outs.items() if port.type not in ("String", "Binary")]
    fm = fmpy.simulate_fmu(
        str(path), step_size=H, output_interval=H, stop_time=1.0, start_values=params,
        input=signal, output=[v.name for v in _variables(path) if _port_of(v.name) in numeric],
    )  # fmt: skip
    assert len(fm) == len(res.t)  # fmpy stops at the same request
    np.testing.assert_array_equal(fm["time"], res.t)
    # fmpy samples the outputs right after doStep to t_n, before it sets the input of t_n:
    # a feedthrough output of the varying input (y_f64) shows u_{n-1} there, so its rows
    # 1.. are our rows ..N-1 (ours evaluate y_n = g(x_n, u_n)); row 0 follows initialisation
    # fmpy interpolates its input table linearly, which at a sample time can land 1 ulp off
    # the sample (measured 6.7e-16): the two outputs of that input get 1e-14, the rest 0
    np.testing.assert_allclose(fm["y_f64"][1:], res["e.y_f64"][:-1, 0], rtol=0, atol=1e-14)
    assert fm["y_f64"][0] == res["e.y_f64"][0, 0]
    np.testing.assert_allclose(fm["x"], res["e.x"][:, 0], rtol=0, atol=1e-14)
    for p in numeric:
        if p in ("y_f64", "x"):
            continue
        ours = res[f"e.{p}"]
        if outs[p].size == 1:
            np.testing.assert_array_equal(fm[p], ours[:, 0], err_msg=p)
        elif version == 3:
            np.testing.assert_array_equal(fm[p], ours, err_msg=p)
        else:
            for i in range(outs[p].size):
                np.testing.assert_array_equal(fm[f"{p}[{i + 1}]"], ours[:, i], err_msg=p)
    # what the model computes, from everything.h
    np.testing.assert_array_equal(res["e.res_value"][:, 0], RESOURCE_VALUE)
    y = 1.5 + np.sin(2 * np.pi * 3 * res.t)
    np.testing.assert_array_equal(res["e.y_f64"][:-1, 0], y[:-1])
    # after the request the FMU takes no input (FMI 2: stepFailed; FMI 3: terminate next):
    # the last row holds what it reported at its last successful time, with u of t_299
    assert res["e.y_f64"][-1, 0] == y[-2]


def _variables(path):
    return fmpy.read_model_description(str(path)).modelVariables


def _port_of(name):
    return name.split("[")[0]


def test_event_driven_output_changes_only_at_its_events(everything):
    for v in (2, 3):
        res, _ = _master_run(everything[v], 400, {"period": 0.07}, sine=False)
        stairs = res["e.stairs"][:, 0]
        n = np.arange(401)
        np.testing.assert_array_equal(stairs, np.floor(n * H / 0.07 + 1e-9).astype(np.int32))
        changes = np.flatnonzero(np.diff(stairs)) + 1
        np.testing.assert_array_equal(changes, [70, 140, 210, 280, 350])  # k 0.07 s


def test_every_type_as_a_parameter_wraps_like_the_standard_integers(everything):
    params = {"p_f64": 2.0, "p_f32": 0.125, "p_i8": -128, "p_u8": 255, "p_i16": 32767,
              "p_u16": 65535, "p_i32": -(2**31), "p_u32": 2**32 - 1, "p_i64": 2**63 - 1,
              "p_u64": 2**64 - 1, "p_bool": False, "p_str": "xyz", "p_bin": b"\x01\x02\x03",
              "p_arr": [2.0, -1.0, 0.5]}  # fmt: skip
    res, _ = _master_run(everything[3], 2, params, sine=False)
    u = {"f32": 0.5, "i8": 5, "u8": 100, "i16": 7, "u16": 6000, "i32": 3, "u32": 400000000,
         "i64": 11, "u64": 1000}  # the inputs' starts  # fmt: skip
    for short, value in u.items():
        dt = np.dtype(res[f"e.y_{short}"].dtype)
        with np.errstate(over="ignore"):
            want = (np.array([params[f"p_{short}"]], dtype=dt) + np.array([value], dtype=dt))[0]
        assert res[f"e.y_{short}"][-1, 0] == want, short
    assert res["e.y_u64"][-1, 0] == 999  # 2^64 - 1 + 1000 mod 2^64: exact, not a double
    assert res["e.y_bool"][-1, 0] == (False ^ False)  # p_bool xor u_bool (start false)
    assert res["e.y_str"][-1, 0] == "xyzde" and res["e.y_bin"][-1, 0] == b"\x01\x02\x03\xff"
    np.testing.assert_array_equal(res["e.y_arr"][-1], [2.0, -1.0, 0.5])
    # and fmpy reads the same strings and binaries from the same parameters
    md = fmpy.read_model_description(str(everything[3]))
    s = fmpy.fmi3.FMU3Slave(guid=md.instantiationToken, modelIdentifier="everything3",
                            unzipDirectory=fmpy.extract(str(everything[3])))  # fmt: skip
    s.instantiate()
    s.setString([12], ["xyz"])
    s.setBinary([13], [b"\x01\x02\x03"])
    s.enterInitializationMode()
    s.exitInitializationMode()
    assert s.getString([212]) == ["xyzde"] and s.getBinary([213]) == [b"\x01\x02\x03\xff"]
    s.terminate()
    s.freeInstance()


def test_bad_and_refused_parameters_name_the_value_and_carry_the_fmu_message(everything):
    with pytest.raises(FmuError, match=r"'p_u8' = 256: outside the UInt8 range \[0, 255\]"):
        FmuBlock(everything[3], parameters={"p_u8": 256})
    with pytest.raises(FmuError, match="'p_arr' has 3 elements: 2 values were given"):
        FmuBlock(everything[3], parameters={"p_arr": [1.0, 2.0]})
    with pytest.raises(FmuError, match="a Binary needs bytes"):
        FmuBlock(everything[3], parameters={"p_bin": "text"})
    for v in (2, 3):
        with FmuBlock(everything[v], "e", parameters={"p_f64": -1.0}) as b:
            with pytest.raises(FmuError) as err:
                b.reset()
        text = str(err.value)
        assert "FMU 'e' refused parameter 'p_f64' = -1.0 (status 3)" in text
        assert "p_f64 = -1: it must be >= 0" in text  # what the FMU logged


def test_connections_between_fmus_carry_each_type_and_refuse_a_mismatch(everything):
    m = Master(H)
    m.add(FmuBlock(everything[3], "src"))
    m.add(FmuBlock(everything[2], "dst"))
    for short in ("f64", "i32", "bool", "str"):
        m.connect(f"src.y_{short}", f"dst.u_{short}")
    m.record("dst.y_f64", "dst.y_i32", "dst.y_bool", "dst.y_str")
    with m:
        res = m.run(3)
    assert res.ok and res.order == ["src", "dst"]
    # dst.y = p + (p + u) with both FMUs' starts, at every row (Gauss-Seidel, feedthrough)
    np.testing.assert_array_equal(res["dst.y_f64"][:, 0], 1.5 + (1.5 + 0.5))
    np.testing.assert_array_equal(res["dst.y_i32"][:, 0], -70000 + (-70000 + 3))
    np.testing.assert_array_equal(res["dst.y_bool"][:, 0], True ^ (True ^ False))
    assert list(res["dst.y_str"][:, 0]) == ["abcabcde"] * 4
    bad = Master(H)
    bad.add(FmuBlock(everything[3], "src"))
    bad.add(FmuBlock(everything[2], "dst"))
    bad.connect("src.y_i64", "dst.u_i32")
    with bad, pytest.raises(WiringError, match="type mismatch, output src.y_i64 is Int64, input"):
        bad.check()


def test_a_type_the_master_cannot_carry_is_logged_at_warning_level(caplog):
    clock = SimpleNamespace(
        name="tick", type="Clock", causality="output", valueReference=7, dimensions=[],
        start=None, unit=None, declaredType=None,
    )  # fmt: skip
    md = SimpleNamespace(fmiVersion="3.0", modelName="clocked", modelVariables=[clock],
                         outputs=[])  # fmt: skip
    with caplog.at_level(logging.WARNING, logger="cosim.engine.fmu_block"):
        ins, outs, _ = fmu_ports(md)
    assert outs == {} and ins == {}
    assert "variable 'tick' is of FMI type Clock, which the master does not carry" in caplog.text


def test_a_discarded_step_without_terminate_is_an_error_with_the_time_reached(everything):
    # FMI 2.0.4 4.2.3: fmi2Discard and fmi2Terminated false means the step was cut short;
    # the FMU here completes its steps, so the back end is told otherwise at t = 2 ms
    class CutShort(FmuBlock):
        def _make_slave(self):
            super()._make_slave()
            real = self.backend.do_step

            def do_step(t, h):
                st, term, last = real(t, h)
                return (2, False, t + 0.5 * h) if abs(t - 2 * H) < 1e-12 else (st, term, last)

            self.backend.do_step = do_step

    m = Master(H)
    m.add(CutShort(everything[2], "e"))
    m.record("e.x")
    with m:
        res = m.run(5)
    assert not res.ok and res.error.n == 2 and res["e.x"].shape == (3, 1)
    assert "doStep from t = 0.002 s was discarded (it computed up to t = 0.0025 s)" in str(
        res.error
    )
    assert "FMI status 2 (discard)" in res.stop_reason
