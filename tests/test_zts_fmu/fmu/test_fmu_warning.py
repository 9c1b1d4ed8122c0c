"""Real warnings and errors of the shaper FMU, and the Python block's matching statuses.

A drive-side shaper does not take every planner sample as it comes (docs/ztd-discrete.md,
"Planner samples a drive does not take as they come"): a non-finite answer is an error; a
sample outside [s_0 - 1e-9, 1 + 1e-9] or running backwards by more than 1e-9 is clamped
with a warning; a second rising edge of start mid-move is ignored with a warning. Wiring::

    fmpy loop:    planner(tau) + fault -> s_planner -> [shaper FMU] -> s, status, log
    our master:   [faulty planner block] <-> [shaper FMU | ZeroDelayShaper]  (Jacobi, L = 1)
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
from fmu_helpers import Driver
from support import PAPER_SI as SI
from support import completed

from zts_fmu.blocks.block import ZeroDelayShaper
from zts_fmu.blocks.contract import Block, Port, StepStatus
from zts_fmu.blocks.ztd import ztd_shape
from zts_fmu.motion.profiles import QuinticProfile

H = 1e-3
T_ACC = 0.2
PROF = QuinticProfile(1.0)
N = 1000
FMI_OK, FMI_WARNING, FMI_ERROR = 0, 1, 3


def _c_num(x: float) -> str:
    """How the C core prints a number: the shortest %.15g .. %.17g that reads back."""
    return next(t for p in (15, 16, 17) if float(t := f"{x:.{p}g}") == x)


@pytest.fixture(scope="module")
def external_fmus(fmu_dir):
    """{(version, L): path}: the shaper with an external planner, latency L."""
    from zts_fmu.fmu import build_shaper_fmu

    return {
        (v, lat): build_shaper_fmu(
            SI, fmi_version=v, out_dir=fmu_dir / f"warn{lat}", step=H, t_acc=T_ACC,
            profile="external", planner_latency=lat, model_identifier=f"ztd_shaper_w{lat}",
        ).path
        for v in (2, 3)
        for lat in (0, 1)
    }  # fmt: skip


def _answer(tau, n, faults):
    s, sd, _ = PROF.eval(tau)
    fault = faults.get(n)
    return (s, sd) if fault is None else fault(s, sd)


def _fmpy_run(path, tmp_path, faults):
    """Same-step planner loop (L = 0) under fmpy; faults: step -> f(s, sd) -> (s, sd)."""
    drv = Driver(path, tmp_path)
    drv.initialize()
    rows, status = np.empty((N, 3)), []
    for n in range(N):
        (tau,) = drv.get_real(["tau_request"])
        s, sd = _answer(tau, n, faults)
        drv.set("s_planner", s)
        drv.set("s_dot_planner", sd)
        rows[n] = drv.get_real(["s", "s_dot", "s_ddot"])
        status.append(drv.do_step_status(n * H, H))
        if status[-1] == FMI_ERROR:
            break
    log = list(drv.log)
    drv.close()
    return rows[: len(status)], status, log


def _block_run(faults):
    blk = ZeroDelayShaper(SI, H, T_ACC, form="clock")
    blk.begin(PROF.duration)
    rows, status, messages = np.empty((N, 3)), [], []
    for n in range(N):
        blk.push(*_answer(blk.tau_next(), n, faults))
        rows[n] = (blk.s, blk.sd, blk.sdd)
        status.append(blk.status)
        messages.append(blk.message if blk.status else "")
        if blk.status == StepStatus.ERROR:
            break
    return rows[: len(status)], status, messages


BACKWARDS = 300  # the planner jumps back by 0.01 here (more than one step's advance)
BELOW = 600  # answers below s_0 = 0 here
OVERSHOOT = 950  # and 1.25 here, where tau >= T and s = 1 (tau_950 = 1.1875 s)


def _faults():
    return {
        BACKWARDS: lambda s, sd: (s - 0.01, sd),
        BELOW: lambda s, sd: (-0.5, sd),
        OVERSHOOT: lambda s, sd: (1.25, sd),
    }


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.slow
def test_clamped_samples_warn_and_keep_s_monotonic(external_fmus, version, tmp_path):
    rows, status, log = _fmpy_run(external_fmus[(version, 0)], tmp_path, _faults())
    assert len(status) == N
    warned = [n for n, st in enumerate(status) if st == FMI_WARNING]
    assert warned == [BACKWARDS, BELOW, OVERSHOOT]
    assert all(st == FMI_OK for n, st in enumerate(status) if n not in warned)
    texts = [m for st, m in log if st == FMI_WARNING]
    assert len(texts) == 3
    assert f"t = {_c_num(BACKWARDS * H)} s (step {BACKWARDS}): s_planner = " in texts[0]
    assert f"t = {_c_num(BELOW * H)} s (step {BELOW}): s_planner = -0.5 is outside" in texts[1]
    assert (
        f"t = {_c_num(OVERSHOOT * H)} s (step {OVERSHOOT}): s_planner = 1.25 is outside" in texts[2]
    )
    assert texts[2].endswith("clamped to 1")
    # monotonic and inside [0, 1], as with A_i > 0 and monotonic samples (DESIGN.md)
    assert np.all(np.diff(rows[:, 0]) >= -1e-15) and rows[:, 0].max() <= 1.0 + 1e-15
    assert rows[:, 0].min() >= 0.0
    # the Python block takes the same samples the same way
    py, py_status, py_msg = _block_run(_faults())
    assert py_status == [StepStatus.WARNING if n in warned else StepStatus.OK for n in range(N)]
    # with the same text: the value, the step, and what it was clamped to
    assert [py_msg[n] for n in warned] == texts
    peak = np.abs(py).max(axis=0)
    err = np.abs(rows - py).max(axis=0)
    assert np.all(err <= 1e-12 * np.maximum(peak, 1.0)), err


@pytest.mark.slow
def test_without_faults_the_checks_change_nothing(external_fmus, tmp_path):
    rows, status, log = _fmpy_run(external_fmus[(2, 0)], tmp_path, {})
    assert set(status) == {FMI_OK} and not [m for st, m in log if st]
    ref = ztd_shape(PROF, SI, T_ACC, H, "streaming")
    m = ref.s.size
    np.testing.assert_allclose(rows[:m, 0], ref.s, rtol=0, atol=1e-12)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
@pytest.mark.slow
def test_non_finite_answer_is_an_error_naming_it(external_fmus, version, bad, tmp_path):
    faults = {412: lambda s, sd: (bad, sd)}
    rows, status, log = _fmpy_run(external_fmus[(version, 0)], tmp_path, faults)
    assert status[-1] == FMI_ERROR and len(status) == 413
    errors = [m for st, m in log if st == FMI_ERROR]
    assert len(errors) == 1
    assert f"t = {_c_num(412 * H)} s (step 412): s_planner = {bad!r}, s_dot_planner = " in errors[0]
    _, py_status, py_msg = _block_run(faults)
    assert py_status[-1] == StepStatus.ERROR and len(py_status) == 413
    assert py_msg[-1] == errors[0]


@pytest.mark.parametrize("version", [2, 3])
def test_second_start_edge_mid_move_is_ignored_with_a_warning(shaper_fmus, version, tmp_path):
    drv = Driver(shaper_fmus[version].path, tmp_path)  # built-in quintic, start at t = 0
    drv.initialize()
    ref = ztd_shape(PROF, SI, T_ACC, H, "exact")
    s, status = [], []
    for n in range(1200):
        if n in (100, 1000):
            drv.set("start", False)
        if n in (200, 1100):
            drv.set("start", True)  # 200: mid-move; 1100: after the move ended
        s.append(drv.get_real(["s"])[0])
        status.append(drv.do_step_status(n * H, H))
    log = list(drv.log)
    drv.close()
    assert [n for n, st in enumerate(status) if st] == [200]
    assert status[200] == FMI_WARNING
    (text,) = [m for st, m in log if st == FMI_WARNING]
    assert "step 200" in text and "start rose again" in text and "ignored" in text
    m = ref.s.size
    np.testing.assert_allclose(s[:m], ref.s, rtol=0, atol=1e-12)  # the move went on
    # the edge after the move's end starts a new move from 0, without a warning
    np.testing.assert_allclose(s[1100:1200], ref.s[:100], rtol=0, atol=1e-12)


def test_block_begin_mid_move_is_ignored_with_a_warning():
    blk = ZeroDelayShaper(SI, H, T_ACC, form="clock")
    blk.begin(PROF.duration)
    blk.reset()
    ref = ztd_shape(PROF, SI, T_ACC, H, "streaming")
    got = []
    for n in range(ref.s.size):
        if n == 200:
            blk.begin(2.0)
        s, sd, _ = PROF.eval(blk.outputs["tau_request"][0])
        blk.set_input("s_planner", s)
        blk.set_input("s_dot_planner", sd)
        blk.compute_outputs(n)
        got.append(blk.outputs["s"][0])
        st = blk.step(n, H)
        assert st == (StepStatus.WARNING if n == 200 else StepStatus.OK), (n, blk.message)
        if n == 200:
            assert "step 200" in blk.message and "ignored" in blk.message
    np.testing.assert_allclose(got, ref.s, rtol=0, atol=1e-12)
    assert blk.duration == PROF.duration


# ---- under our master -----------------------------------------------------------------
class FaultyPlanner(Block):
    """tau -> s(tau), ds/dtau of PROF; at master step ``at`` it answers ``value`` instead."""

    def __init__(self, at: int, value: float, name="planner"):
        super().__init__(
            name=name,
            input_ports={"tau": Port(1, default=(0.0,), unit="s")},
            output_ports={"s": Port(1, unit="1"), "s_dot": Port(1, unit="1/s")},
            feedthrough={"s": ("tau",), "s_dot": ("tau",)},
        )
        self.at, self.value = at, value

    def compute_outputs(self, n):
        s, sd, _ = PROF.eval(float(self.inputs["tau"][0]))
        self.outputs["s"][0] = self.value if n == self.at else s
        self.outputs["s_dot"][0] = sd

    def reset(self):
        self.compute_outputs(-1)

    def step(self, n, h):
        return StepStatus.OK


def _system(shaper_kind, external_fmus, at, value):
    """Jacobi (libcosim's scheme) with planner_latency 1: the shaper sees the planner's
    answer of master step n at step n + 1."""
    from cosim.engine.fmu_block import FmuBlock
    from cosim.engine.master import Master

    m = Master(H, scheme="jacobi")
    if shaper_kind == "fmu":
        m.add(FmuBlock(external_fmus[(2, 1)], "shaper"))
    else:
        blk = ZeroDelayShaper(SI, H, T_ACC, form="clock", planner_latency=1, name="shaper")
        blk.begin(PROF.duration)
        m.add(blk)
    # the Python block and the FMU name their ports alike (zts_fmu.blocks.contract.PORT_NAMES)
    m.add(FaultyPlanner(at, value))
    m.connect("shaper.tau_request", "planner.tau")
    m.connect("planner.s", "shaper.s_planner")
    m.connect("planner.s_dot", "shaper.s_dot_planner")
    m.record("shaper.s")
    return m, "shaper.s"


@pytest.mark.parametrize("kind", ["fmu", "block"])
@pytest.mark.slow
def test_master_logs_a_warning_and_goes_on(kind, external_fmus, caplog):
    m, sig = _system(kind, external_fmus, 499, 1.5)
    with caplog.at_level(logging.WARNING, logger="cosim.engine.master"):
        res = m.run(N)
    assert res.ok and res[sig].shape[0] == N + 1
    # one warning: the samples after the spike stay clamped to 1 until the planner passes
    # it, a run reported at its first sample
    (ev,) = res.events
    assert (ev.level, ev.block, ev.n) == ("warning", "shaper", 500)
    assert ev.t == pytest.approx(0.5, abs=1e-15) and "s_planner = 1.5 " in ev.message
    (rec,) = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert "'shaper'" in rec.getMessage() and "t = 0.5 s" in rec.getMessage()
    s = res[sig][:, 0]
    assert np.all(np.diff(s) >= -1e-15) and s.max() <= 1.0 and s[-1] == 1.0


@pytest.mark.parametrize("kind", ["fmu", "block"])
@pytest.mark.slow
def test_master_stops_on_an_error_and_keeps_the_rows(kind, external_fmus, caplog):
    clean, sig = _system(kind, external_fmus, -5, 0.0)
    ref = completed(clean.run(N))[sig][:, 0]
    m, sig = _system(kind, external_fmus, 299, math.nan)
    with caplog.at_level(logging.ERROR, logger="cosim.engine.master"):
        res = m.run(N)
    assert not res.ok
    err = res.error
    assert (err.block, err.n) == ("shaper", 300) and err.t == pytest.approx(0.3, abs=1e-15)
    assert "s_planner = nan" in err.detail
    assert "'shaper'" in str(err) and "t = 0.3 s" in str(err)
    # rows t_0 .. t_300 were recorded before the failing step; the earlier ones are clean
    assert res[sig].shape[0] == 301
    np.testing.assert_array_equal(res[sig][:300, 0], ref[:300])
    assert any("t = 0.3 s" in r.getMessage() for r in caplog.records)


def test_c_core_and_block_take_faulty_samples_alike():
    """Seeded random faults (dips, spikes, runs backwards, non-finite) through the C core
    and the Python block: same statuses, same samples, to 1e-12."""
    from zts_fmu.blocks.core import CCore

    rng = np.random.default_rng(7)
    for case in range(20):
        faults = {}
        for n in rng.choice(np.arange(1, 950), size=6, replace=False).tolist():
            kind = rng.integers(4)
            jump = float(rng.uniform(-0.3, 0.3))
            if kind == 3 and case % 4 == 0:
                faults[n] = lambda s, sd: (math.nan, sd)
            elif kind == 2:
                faults[n] = lambda s, sd, j=jump: (s + abs(j) + 1.0, sd)  # above 1
            else:
                faults[n] = lambda s, sd, j=jump: (s + j, sd)  # a dip or a bump
        py, py_status, _ = _block_run(faults)
        core = CCore(SI, step=H, t_acc=T_ACC, move_duration=1.0, profile="external")
        core.start()
        o = core._core.out
        c_map = {0: StepStatus.OK, 1: StepStatus.WARNING, 2: StepStatus.ERROR, 3: StepStatus.OK}
        for n in range(len(py_status)):
            core.step(*_answer(o.tau_request, n, faults))
            assert c_map[o.sample] == py_status[n], (case, n)
            err = np.abs(np.array([o.s, o.s_dot, o.s_ddot]) - py[n])
            assert np.all(err <= 1e-12 * np.maximum(np.abs(py[n]), 1.0)), (case, n, err)
        if py_status[-1] != StepStatus.ERROR:
            assert np.all(np.diff(py[:, 0]) >= -1e-15) and py[:, 0].max() <= 1.0


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.slow
def test_after_an_error_only_inspection_and_reset_are_allowed(external_fmus, version, tmp_path):
    drv = Driver(external_fmus[(version, 0)], tmp_path)
    drv.initialize()
    drv.set("s_planner", math.nan)
    assert drv.do_step_status(0.0, H) == FMI_ERROR
    (s,) = drv.get_real(["s"])  # the held rest value, readable for debugging
    assert s == 0.0
    assert drv.do_step_status(H, H) == FMI_ERROR  # the error state refuses further steps
    assert "not allowed in error" in drv.messages()
    drv.slave.reset()  # and reset brings the instance back
    drv.initialize()
    assert drv.do_step_status(0.0, H) == FMI_OK
    drv.close()
