"""FMUs as blocks: ports and feedthrough from the model description, FMI 2.0 = 3.0 =
the Python shaper block, parameters, errors that name the block and time.

Wiring of the system tests::

    shaper FMU .s --> plant FMU .q_ref          (the plant's other input v_ff at 0)
    ZeroDelayShaper.s --> LinearPlantBlock.q_ref  (the same system in Python)
"""

from __future__ import annotations

import numpy as np
import pytest
from cosim_fmus import SI, T_ACC, H, T, axis_block

from cosim.engine.fmu_block import FmuBlock, FmuError
from cosim.engine.master import Master
from zts_fmu.blocks.block import ZeroDelayShaper
from zts_fmu.blocks.contract import Block, Port, StepStatus
from zts_fmu.fmu import build_lti_fmu
from zts_fmu.motion.profiles import QuinticProfile


def test_ports_and_feedthrough_come_from_the_model_structure(fmus):
    with (
        FmuBlock(fmus["shaper2"], "shaper") as sh,
        FmuBlock(fmus["plant2"]) as pl,
        FmuBlock(fmus["gain2"]) as g,
    ):
        # the Boolean 'start' input is a Boolean port; the inputs keep their starts
        assert set(sh.input_ports) == {"s_planner", "s_dot_planner", "start"}
        assert sh.input_ports["start"].type == "Boolean"
        assert sh.input_ports["start"].default == (True,)
        assert sh.inputs["start"].dtype == np.bool_
        assert sh.input_ports["s_planner"].type == "Float64"
        assert set(sh.output_ports) == {
            "s", "s_dot", "s_ddot", "tau_request", "done", "t_acc_used", "delay"
        }  # fmt: skip
        assert "delay" not in sh.feedthrough  # constant after initialisation
        assert sh.feedthrough["s"] == ("s_dot_planner", "s_planner", "start")
        assert "tau_request" not in sh.feedthrough
        assert pl.name == "axis" and pl.feedthrough == {}  # D = 0: state-only outputs
        assert g.feedthrough == {"y": ("u",)}  # D != 0
        assert sh.input_ports["s_planner"].default == (0.0,)


def test_indexed_names_group_into_vector_ports(fmus, tmp_path):
    p = build_lti_fmu(np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2)), step=H,
                      input_names=["j1_u", "j2_u"], output_names=["j1_y", "j2_y"],
                      out_dir=tmp_path, model_identifier="two")  # fmt: skip
    with FmuBlock(p, pattern=r"^j(?P<i>\d+)_(?P<base>.+)$") as b:
        assert b.input_ports["u"].size == 2 and b.output_ports["y"].size == 2
        b.reset()
        b.inputs["u"][:] = [1.0, -2.0]
        b.step(0, H)
        np.testing.assert_array_equal(b.outputs["y"], [1.0, -2.0])  # x1 = x0 + u0
    with pytest.raises(FmuError, match="not a regular expression"):
        FmuBlock(p, pattern="(")


@pytest.mark.parametrize("version", ["shaper2", "shaper3"])
def test_shaper_fmu_equals_the_python_block(fmus, version):
    # exact rule, built-in quintic profile: the C core and the Python block share the rule
    n_steps = 1200
    m = Master(H)
    m.add(FmuBlock(fmus[version], "shaper"))
    m.record("shaper.s", "shaper.s_dot", "shaper.s_ddot")
    res = m.run(n_steps)
    assert res.ok
    py = ZeroDelayShaper(SI, H, T_ACC, form="segment", name="py")
    py.load(QuinticProfile(T))
    mp = Master(H)
    mp.add(py)
    mp.record("py.s", "py.s_dot", "py.s_ddot")
    ref = mp.run(n_steps)
    np.testing.assert_allclose(res["shaper.s"], ref["py.s"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["shaper.s_dot"], ref["py.s_dot"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(res["shaper.s_ddot"], ref["py.s_ddot"], rtol=0, atol=1e-6)
    assert res["shaper.s"][-1, 0] == 1.0


def fmu_system(fmus, shaper="shaper2", plant="plant2", scheme="gauss-seidel"):
    m = Master(H, scheme=scheme)
    m.add(FmuBlock(fmus[shaper], "shaper"))
    m.add(FmuBlock(fmus[plant], "plant"))
    m.connect("shaper.s", "plant.q_ref")
    m.record("shaper.s", "plant.q_link", "plant.qd_link")
    return m


def test_python_blocks_equal_the_fmu_system(fmus):
    n_steps = 2000
    res = fmu_system(fmus).run(n_steps)
    py = ZeroDelayShaper(SI, H, T_ACC, form="segment", name="shaper")
    py.load(QuinticProfile(T))
    m = Master(H)
    m.add(py)
    m.add(axis_block())
    m.connect("shaper.s", "plant.q_ref")
    m.record("plant.q_link", "plant.qd_link")
    ref = m.run(n_steps)
    assert res.order == ["shaper", "plant"] and ref.order == ["shaper", "plant"]
    np.testing.assert_allclose(res["plant.q_link"], ref["plant.q_link"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(res["plant.qd_link"], ref["plant.qd_link"], rtol=0, atol=1e-9)
    # and FMI 3.0 gives the FMI 2.0 trajectories
    res3 = fmu_system(fmus, "shaper3", "plant3").run(n_steps)
    np.testing.assert_allclose(res3["plant.q_link"], res["plant.q_link"], rtol=0, atol=1e-12)
    assert abs(res["plant.q_link"][-1, 0] - 1.0) < 0.01  # the axis follows the move


def test_parameters_are_set_before_initialisation(fmus):
    with FmuBlock(fmus["ramp2"], parameters={"x0": 5.0}) as b:
        b.inputs["u"][0] = 1.0
        b.reset()
        assert b.outputs["y"][0] == 5.0
        for n in range(3):
            b.step(n, H)
        assert b.outputs["y"][0] == 5.0 + 3.0  # x_{n+1} = x_n + u with u = 1
        b.reset()  # back to the start: fmi2Reset and the parameters again
        assert b.outputs["y"][0] == 5.0
    with pytest.raises(FmuError, match="'u' has causality 'input'"):
        FmuBlock(fmus["ramp2"], parameters={"u": 1.0})
    with pytest.raises(FmuError, match="has no variable 'nope'"):
        FmuBlock(fmus["ramp2"], parameters={"nope": 1.0})
    with pytest.raises(FmuError, match="parameter 'x0' = inf"):
        FmuBlock(fmus["ramp2"], parameters={"x0": float("inf")})
    with pytest.raises(FmuError, match="does not exist"):
        FmuBlock("missing.fmu")


def test_a_failed_constructor_removes_its_extracted_folder(fmus, tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # mkdtemp lands here
    bad = [
        {"parameters": {"u": 1.0}}, {"parameters": {"nope": 1.0}},
        {"parameters": {"x0": float("inf")}}, {"pattern": "("},
    ]  # fmt: skip
    for kwargs in bad:
        with pytest.raises(FmuError):
            FmuBlock(fmus["ramp2"], **kwargs)
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    with FmuBlock(fmus["ramp2"]) as b:  # a good one extracts here and cleans up on close
        assert len(list(tmp_path.iterdir())) == 1 and str(b.unzip_dir).startswith(str(tmp_path))
    assert list(tmp_path.iterdir()) == []


def test_parameter_values_are_checked_against_their_fmi_type(fmus):
    with pytest.raises(FmuError, match=r"parameter 'x0' = 'a': a Float64 needs a number"):
        FmuBlock(fmus["ramp2"], parameters={"x0": "a"})
    with pytest.raises(FmuError, match=r"parameter 'x0' = True: a Float64 needs a number"):
        FmuBlock(fmus["ramp2"], parameters={"x0": True})


def test_fmu_error_stops_the_run_naming_block_and_time(fmus):
    # the shaper FMU's external planner answers NaN: its doStep fails at step 0
    class NanPlanner(Block):
        def __init__(self):
            super().__init__("planner", output_ports={"s": Port()})

        def reset(self):
            self.outputs["s"][:] = np.nan

        def step(self, n, h):
            return StepStatus.OK

    m = Master(H)
    m.add(NanPlanner())
    m.add(FmuBlock(fmus["shaper2"], "shaper", parameters={"profile": 0}))
    m.connect("planner.s", "shaper.s_planner")
    m.record("shaper.s")
    res = m.run(10)
    assert not res.ok
    assert res.error.block == "shaper" and res.error.n == 0
    assert "the planner's answer must be finite" in str(res.error)
    assert res["shaper.s"].shape == (1, 1)  # the row at t_0 was recorded before the failure


def test_fmu_initialisation_error_names_the_fmu(fmus):
    with FmuBlock(fmus["shaper2"], "bad", parameters={"t_acc": 5.0}) as b:
        with pytest.raises(FmuError, match=r"FMU 'bad' failed to initialise"):
            b.reset()


def test_fmu_warning_is_logged_with_block_and_time(fmus, caplog):
    # None of the project's FMUs warns; this one's doStep returns fmi2Warning at t = 3 ms
    # after logging through the FMI logger callback, as an FMU would
    class WarningAtThreeMs(FmuBlock):
        def _make_slave(self):
            super()._make_slave()
            real = self.backend.do_step

            def do_step(t, h):
                status, term, last = real(t, h)
                if abs(t - 3 * H) < 1e-12:
                    self._log(1, b"logStatusWarning", b"input clamped to its range")
                    return 1, term, last
                return status, term, last

            self.backend.do_step = do_step

    m = Master(H)
    m.add(WarningAtThreeMs(fmus["ramp2"], "ramp"))
    m.record("ramp.y")
    with caplog.at_level("WARNING", logger="cosim.engine.master"):
        res = m.run(6)
    assert res.ok and res["ramp.y"].shape == (7, 1)  # a warning does not stop the run
    assert [(e.block, e.n, e.level, e.message) for e in res.events] == [
        ("ramp", 3, "warning", "input clamped to its range")
    ]
    assert "block 'ramp' at t = 0.003 s (step 3): input clamped to its range" in caplog.text
