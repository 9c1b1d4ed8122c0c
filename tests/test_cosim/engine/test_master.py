"""The fixed-step master: wiring checks, feedthrough ordering, Jacobi delay, events.

Test wiring (ramp and integrator are state-only, gain is feedthrough):

    ramp.y --> gain.u  gain.y --> integ.u      integ.y (recorded)
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

from cosim.engine.master import GAUSS_SEIDEL, JACOBI, BlockFailure, Master, WiringError
from zts_fmu.blocks.contract import Block, Port, StepStatus
from zts_fmu.errors import ZtsError


class Ramp(Block):
    """y_n = slope n h (state: the step count)."""

    def __init__(self, name="ramp", slope=1.0):
        super().__init__(name, output_ports={"y": Port(1, unit="m")})
        self.slope = slope

    def reset(self):
        self.outputs["y"][0] = 0.0

    def step(self, n, h):
        self.outputs["y"][0] = self.slope * (n + 1) * h
        return StepStatus.OK


class Gain(Block):
    """y = k u, direct feedthrough."""

    def __init__(self, name="gain", k=2.0, size=1, default=None):
        super().__init__(
            name,
            input_ports={"u": Port(size, default=default)},
            output_ports={"y": Port(size)},
            feedthrough={"y": ("u",)},
        )
        self.k = k

    def compute_outputs(self, n):
        np.multiply(self.inputs["u"], self.k, out=self.outputs["y"])

    def reset(self):
        self.outputs["y"][...] = 0.0

    def step(self, n, h):
        return StepStatus.OK


class Integrator(Block):
    """x_{n+1} = x_n + h u_n (forward Euler), y = x: state-only output."""

    def __init__(self, name="integ", x0=0.0, warn_at=None, fail_at=None):
        super().__init__(name, input_ports={"u": Port(1)}, output_ports={"y": Port(1)})
        self.x0, self.warn_at, self.fail_at = x0, warn_at, fail_at

    def reset(self):
        self.outputs["y"][0] = self.x0

    def step(self, n, h):
        if n == self.fail_at:
            self.message = "state out of range"
            return StepStatus.ERROR
        self.outputs["y"][0] += h * self.inputs["u"][0]
        if n == self.warn_at:
            self.message = "clipped"
            return StepStatus.WARNING
        return StepStatus.OK


def chain(scheme=GAUSS_SEIDEL, h=0.01, **integ):
    m = Master(h, scheme=scheme)
    # added out of order on purpose: the master must find ramp, gain, integ itself
    m.add(Integrator(**integ))
    m.add(Gain())
    m.add(Ramp())
    m.connect("ramp.y", "gain.u")
    m.connect("gain.y", "integ.u")
    m.record("integ.y", "gain.y", "ramp.y")
    return m


def test_gauss_seidel_has_no_coupling_delay():
    h, n_steps = 0.01, 100
    res = chain(h=h).run(n_steps)
    assert res.ok
    # integ.u at t_n = 2 r_n = 2 n h, so x_N = h sum_{n<N} 2 n h = h^2 N (N - 1)
    expect = h * h * np.arange(n_steps + 1) * (np.arange(n_steps + 1) - 1.0)
    np.testing.assert_allclose(res["integ.y"][:, 0], expect, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["gain.y"][:, 0], 2 * res["ramp.y"][:, 0], atol=0)
    assert res.order.index("ramp") < res.order.index("gain") < res.order.index("integ")
    assert res.scheme == GAUSS_SEIDEL
    assert res.t.shape == (n_steps + 1,)


def test_jacobi_delays_only_the_feedthrough_connection_by_one_step():
    h, n_steps = 0.01, 100
    gs = chain(GAUSS_SEIDEL, h).run(n_steps)
    jac = chain(JACOBI, h).run(n_steps)
    # ramp -> gain is state-only: identical; gain -> integ is feedthrough: one step late
    np.testing.assert_array_equal(jac["ramp.y"], gs["ramp.y"])
    np.testing.assert_array_equal(jac["gain.y"], gs["gain.y"])
    # integ.u at t_n = gain output of t_{n-1} = 2 (n - 1) h (0 at n = 0):
    # x_N = h sum_{n=1}^{N-1} 2 (n - 1) h = h^2 (N - 1)(N - 2)
    n = np.arange(n_steps + 1, dtype=float)
    expect = h * h * np.maximum(n - 1, 0) * np.maximum(n - 2, 0)
    np.testing.assert_allclose(jac["integ.y"][:, 0], expect, atol=1e-12)
    # equivalently: Jacobi's integrator equals Gauss-Seidel's shifted by one step
    np.testing.assert_allclose(jac["integ.y"][1:, 0], gs["integ.y"][:-1, 0], atol=1e-12)


def test_feedback_through_a_state_is_not_an_algebraic_loop():
    h, k, n_steps = 0.01, -3.0, 200
    m = Master(h)
    m.add(Integrator(x0=1.0))
    m.add(Gain(k=k))
    m.connect("integ.y", "gain.u")
    m.connect("gain.y", "integ.u")
    m.record("integ.y")
    res = m.run(n_steps)
    expect = (1 + h * k) ** np.arange(n_steps + 1)  # forward Euler of x' = k x
    np.testing.assert_allclose(res["integ.y"][:, 0], expect, rtol=1e-12)
    assert res.order == ["gain", "integ"]  # gain.y is feedthrough: evaluated before integ reads it


def test_algebraic_loop_is_named():
    m = Master(0.01)
    m.add(Gain("g1"))
    m.add(Gain("g2"))
    m.connect("g1.y", "g2.u")
    m.connect("g2.y", "g1.u")
    with pytest.raises(WiringError, match=r"algebraic loop.*g[12]\.y.*g[12]\.y"):
        m.check()


@pytest.mark.parametrize(
    ("src", "dst", "match"),
    [
        ("ramp.nope", "gain.u", r"block 'ramp' has no output port 'nope'"),
        ("ramp.y", "gain.v", r"block 'gain' has no input port 'v'"),
        ("lamp.y", "gain.u", r"no block named 'lamp'"),
        ("ramp.y", "wide.u", r"size mismatch, output ramp.y has 1 entries, input wide.u has 3"),
    ],
)
def test_bad_connections_name_the_ports(src, dst, match):
    m = Master(0.01)
    m.add(Ramp())
    m.add(Gain())
    m.add(Gain("wide", size=3, default=(0.0, 0.0, 0.0)))
    m.add(Integrator())
    m.connect("gain.y", "integ.u")
    m.connect(src, dst)
    with pytest.raises(WiringError, match=match) as info:
        m.check()
    assert isinstance(info.value, ZtsError) and isinstance(info.value, ValueError)


def test_unconnected_input_without_default_is_an_error_but_a_default_is_used():
    m = Master(0.01)
    m.add(Integrator())
    with pytest.raises(WiringError, match=r"input integ.u is not connected and has no default"):
        m.check()
    m2 = Master(0.01)
    m2.add(Gain(default=(0.5,)))
    m2.record("gain.y")
    res = m2.run(3)
    np.testing.assert_array_equal(res["gain.y"][:, 0], [1.0, 1.0, 1.0, 1.0])


def test_input_connected_twice_and_unit_mismatch():
    m = Master(0.01)
    m.add(Ramp("a"))
    m.add(Ramp("b"))
    m.add(Integrator())
    m.connect("a.y", "integ.u")
    m.connect("b.y", "integ.u")
    with pytest.raises(WiringError, match=r"integ.u is connected twice"):
        m.check()

    class Rad(Block):
        def __init__(self):
            super().__init__("rad", input_ports={"q": Port(1, unit="rad")})

        def reset(self):
            pass

        def step(self, n, h):
            return 0

    m = Master(0.01)
    m.add(Ramp())
    m.add(Rad())
    m.connect("ramp.y", "rad.q")
    with pytest.raises(WiringError, match=r"unit mismatch.*'m'.*'rad'"):
        m.check()


def test_bad_master_arguments():
    with pytest.raises(WiringError, match="step h = 0"):
        Master(0.0)
    with pytest.raises(WiringError, match="scheme 'euler'"):
        Master(0.01, scheme="euler")
    with pytest.raises(WiringError, match="n_steps = -1"):
        chain().run(-1)


def test_warning_is_logged_with_block_and_time(caplog):
    with caplog.at_level(logging.WARNING, logger="cosim.engine.master"):
        res = chain(warn_at=7).run(20)
    assert res.ok
    assert [(e.block, e.n, e.level, e.message) for e in res.events] == [
        ("integ", 7, "warning", "clipped")
    ]
    assert "block 'integ' at t = 0.07 s (step 7): clipped" in caplog.text


def test_error_stops_the_run_and_keeps_the_rows():
    good = chain().run(50)
    res = chain(fail_at=30).run(50)
    assert not res.ok
    assert res.error.block == "integ" and res.error.n == 30
    assert "block 'integ' failed at t = 0.3 s (step 30): state out of range" in str(res.error)
    # rows t_0 .. t_30 were recorded before the failing step, and match the good run
    assert res["integ.y"].shape == (31, 1)
    np.testing.assert_array_equal(res["integ.y"], good["integ.y"][:31])
    assert isinstance(res.error, BlockFailure)


def test_exception_in_a_block_becomes_a_failure_naming_it():
    class Boom(Gain):
        def compute_outputs(self, n):
            if n == 4:
                raise FloatingPointError("overflow")
            super().compute_outputs(n)

    m = Master(0.01)
    m.add(Ramp())
    m.add(Boom("boom"))
    m.connect("ramp.y", "boom.u")
    m.record("boom.y")
    res = m.run(10)
    assert res.error.block == "boom" and res.error.n == 4
    assert "FloatingPointError: overflow" in str(res.error)
    assert res["boom.y"].shape == (4, 1)


def test_progress_callback_and_rerun_is_reproducible():
    seen = []
    m = chain()
    a = m.run(100, progress=lambda n, total: seen.append((n, total)), progress_every=25)
    b = m.run(100)
    assert seen == [(25, 100), (50, 100), (75, 100), (100, 100)]
    np.testing.assert_array_equal(a["integ.y"], b["integ.y"])


class Stopper(Ramp):
    """A ramp that asks to end the run after its step from t_k (to t_{k+1}, or inside it)."""

    def __init__(self, name="ramp", stop_after=5, inside=False):
        super().__init__(name)
        self.stop_after, self.inside = stop_after, inside
        self.terminated_at = None

    def step(self, n, h):
        super().step(n, h)
        if n == self.stop_after:
            self.message = "end of the move"
            self.terminated_at = (n + 0.5) * h if self.inside else (n + 1) * h
            return StepStatus.TERMINATE
        return StepStatus.OK


def test_terminate_request_ends_the_run_cleanly_keeping_the_rows():
    m = Master(0.01)
    m.add(Stopper(stop_after=5))
    m.add(Gain())
    m.connect("ramp.y", "gain.u")
    m.record("ramp.y", "gain.y")
    res = m.run(50)
    assert res.ok and res.error is None and res.terminated_by == "ramp"
    # the step from t_5 ended at t_6: row t_6 is recorded (gain evaluated there) and is last
    assert res["ramp.y"].shape == (7, 1)
    np.testing.assert_allclose(res["gain.y"][:, 0], 2 * 0.01 * np.arange(7), rtol=0, atol=1e-15)
    assert "block 'ramp' requested to terminate at t = 0.06 s: end of the move" in res.stop_reason
    assert "rows kept up to t = 0.06 s (step 6)" in res.stop_reason
    assert [(e.block, e.n, e.level) for e in res.events] == [("ramp", 6, "terminate")]
    # stopped inside the step: the row at t_6 does not exist, rows end at t_5
    m2 = Master(0.01)
    m2.add(Stopper(stop_after=5, inside=True))
    m2.record("ramp.y")
    res2 = m2.run(50)
    assert res2.ok and res2["ramp.y"].shape == (6, 1)
    assert "did not reach the end of the step" in res2.stop_reason
    assert chain().run(3).stop_reason == "completed 3 steps (t = 0.03 s)"


def test_compile_once_loop_twice_and_close_with_a_context_manager():
    closed = []

    class Closing(Ramp):
        def close(self):
            closed.append(self.name)

    with Master(0.01) as m:
        m.add(Closing())
        m.add(Gain())
        m.connect("ramp.y", "gain.u")
        m.record("gain.y")
        assert m.compile() == ["ramp", "gain"]
        a = m.loop(10)
        b = m.loop(20)  # the plan is kept; a longer loop repeats the first rows
        np.testing.assert_array_equal(b["gain.y"][:11], a["gain.y"])
        m.record("ramp.y")  # a change of the wiring compiles again on the next loop
        assert "ramp.y" in m.loop(2).signals
    assert closed == ["ramp"]


def test_connection_between_port_types_is_refused():
    class Counter(Block):
        def __init__(self):
            super().__init__("count", output_ports={"k": Port(1, type="Int32")})

        def reset(self):
            self.outputs["k"][0] = 0

        def step(self, n, h):
            self.outputs["k"][0] += 1
            return StepStatus.OK

    m = Master(0.01)
    m.add(Counter())
    m.add(Gain())
    m.connect("count.k", "gain.u")
    with pytest.raises(WiringError, match="type mismatch, output count.k is Int32, input gain.u"):
        m.check()
    m2 = Master(0.01)
    m2.add(Counter())
    m2.record("count.k")
    res = m2.run(3)
    assert res["count.k"].dtype == np.int32 and res["count.k"][:, 0].tolist() == [0, 1, 2, 3]
