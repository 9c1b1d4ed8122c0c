"""Planner latency L of the clock-driven shaper: rule, Python block, C core, FMUs, importers.

The shaper announces tau_{n+L} at step n and consumes at step n the answer to the request
it announced L steps before (docs/ztd-discrete.md). Wiring under test::

    [shaper] --tau_request--> [planner: tau -> s(tau), ds/dtau] --s, s_dot--> [shaper]

    Gauss-Seidel (our master): the answer arrives in the same step  -> L = 0
    Jacobi (our master, libcosim): one step later                   -> L = 1

L = 1 under Jacobi must give the samples of L = 0 under Gauss-Seidel: both equal the
offline streaming rule ``ztd_shape(..., rule="streaming")`` to 1e-12.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from fmu_helpers import Driver
from support import PAPER_SI as SI
from support import assert_max_error, completed

from zts_fmu.blocks.block import ZeroDelayShaper
from zts_fmu.blocks.contract import Block, Port, StepStatus
from zts_fmu.blocks.core import CCore
from zts_fmu.blocks.ztd import ZtdError, ztd_shape
from zts_fmu.motion.profiles import JerkLimitedProfile, QuinticProfile, TrapezoidProfile
from zts_fmu.shaping.shaper import Shaper

H = 1e-3
T_ACC = 0.25  # [s], above every test shaper's duration
TOL = 1e-12  # s [1]; the slope and curvature tolerances scale with their peaks
SHAPERS = [SI, Shaper([0.25, 0.5, 0.25], [0.0, 0.1, 0.2]), Shaper([0.6, 0.4], [0.0, 0.0004])]
PROFILES = [
    QuinticProfile(1.0),
    TrapezoidProfile(1.1, 0.3),
    JerkLimitedProfile(1.0, 1.0, 2.0, 10.0),
]
# the shaper FMUs below are built for T = 1 s; the planner FMUs run the C core's profiles
FMU_PROFILES = {"quintic": QuinticProfile(1.0), "trapezoid": TrapezoidProfile(1.0, 0.3)}


def _planner(prof):
    def answer(tau):
        s, sd, _ = prof.eval(tau)
        return s, sd

    return answer


def _close(got, ref, what):
    """s, sd, sdd columns against a ZtdResult, tolerances scaled by each signal's peak."""
    for col, (name, want) in enumerate((("s", ref.s), ("sd", ref.sd), ("sdd", ref.sdd))):
        assert_max_error(got[:, col], want, f"{what}: {name}", TOL, relative=True)


def _run_block_with_latency(blk, planner, n_samples, latency):
    """push() fed through a queue: the answer to tau_next() arrives `latency` pushes later;
    before the first one the planner answers at rest (tau = 0)."""
    pending = [planner(0.0)] * latency
    rows = np.empty((n_samples, 3))
    for n in range(n_samples):
        pending.append(planner(blk.tau_next()))
        blk.push(*pending.pop(0))
        assert blk.status == StepStatus.OK, blk.message
        rows[n] = (blk.s, blk.sd, blk.sdd)
    return rows


# ---- the rule -------------------------------------------------------------------------
@pytest.mark.parametrize("prof", PROFILES, ids=["quintic", "trapezoid", "jerk"])
def test_latency_one_gives_the_samples_of_latency_zero(prof):
    # samples m < L are the planner at rest; for L = 1 that is sample 0 with slope 0, which
    # a rest-to-rest profile has anyway
    for shaper in SHAPERS:
        a = ztd_shape(prof, shaper, T_ACC, H, "streaming")
        b = ztd_shape(prof, shaper, T_ACC, H, "streaming", planner_latency=1)
        np.testing.assert_array_equal(b.s, a.s)
        np.testing.assert_array_equal(b.sdd, a.sdd)
        assert b.n_done == a.n_done


def test_longer_latency_holds_the_start_and_ends_the_same():
    prof = PROFILES[0]
    a = ztd_shape(prof, SI, T_ACC, H, "streaming")
    b = ztd_shape(prof, SI, T_ACC, H, "streaming", planner_latency=3)
    # samples 1 and 2 are never asked for: S_1, S_2 stay at the rest value y_0 = 0
    assert b.s[1] == b.s[2] == 0.0 and a.s[1] > 0.0
    assert b.n_done == a.n_done and b.s[-1] == 1.0
    assert np.all(np.diff(b.s) >= -1e-15)


@pytest.mark.parametrize("bad", [-1, 1.5, True, "1", 10**7])
def test_bad_latency_is_refused(bad):
    with pytest.raises(ZtdError, match="planner_latency"):
        ztd_shape(PROFILES[0], SI, T_ACC, H, "streaming", planner_latency=bad)
    with pytest.raises(ZtdError, match="planner_latency"):
        ZeroDelayShaper(SI, H, T_ACC, form="clock", planner_latency=bad)


def test_latency_belongs_to_the_clock_form():
    with pytest.raises(ZtdError, match="clock form"):
        ZeroDelayShaper(SI, H, T_ACC, planner_latency=1)


# ---- (a) the Python block against the offline rule ------------------------------------
@pytest.mark.parametrize("latency", [0, 1, 2])
@pytest.mark.parametrize("shaper", SHAPERS, ids=["si", "grid", "sub-step"])
@pytest.mark.parametrize("prof", PROFILES, ids=["quintic", "trapezoid", "jerk"])
def test_block_fed_with_its_latency_equals_offline(prof, shaper, latency):
    ref = ztd_shape(prof, shaper, T_ACC, H, "streaming", planner_latency=latency)
    blk = ZeroDelayShaper(shaper, H, T_ACC, form="clock", planner_latency=latency)
    blk.begin(prof.duration)
    got = _run_block_with_latency(blk, _planner(prof), ref.s.size, latency)
    _close(got, ref, f"block, L = {latency}")
    assert blk.done and blk.n - 1 == ref.n_done


def test_block_announces_l_steps_ahead():
    prof = PROFILES[0]
    k = (prof.duration - T_ACC) / prof.duration
    blk = ZeroDelayShaper(SI, H, T_ACC, form="clock", planner_latency=2)
    blk.begin(prof.duration)
    assert blk.outputs["tau_request"][0] == 2 * H / k
    blk.reset()
    for n in range(1200):
        tau = blk.outputs["tau_request"][0]
        assert tau == pytest.approx(min((n + 2) * H / k, prof.duration), rel=1e-15)
        blk.compute_outputs(n)
        assert blk.step(n, H) == StepStatus.OK


# ---- (b) the C core against the Python block ------------------------------------------
@pytest.mark.parametrize("latency", [0, 1, 2])
@pytest.mark.parametrize("prof", PROFILES, ids=["quintic", "trapezoid", "jerk"])
def test_c_core_equals_block(prof, latency):
    for shaper in SHAPERS:
        n = ztd_shape(prof, shaper, T_ACC, H, "streaming").s.size + 5
        blk = ZeroDelayShaper(shaper, H, T_ACC, form="clock", planner_latency=latency)
        blk.begin(prof.duration)
        py = _run_block_with_latency(blk, _planner(prof), n, latency)
        core = CCore(shaper, step=H, t_acc=T_ACC, move_duration=prof.duration,
                     profile="external", planner_latency=latency)  # fmt: skip
        s, sd, sdd, done, tau = core.run_streaming(_planner(prof), n)
        k = core.k
        np.testing.assert_allclose(
            tau, np.minimum((np.arange(n) + latency) * H / k, prof.duration), rtol=1e-15, atol=0
        )
        for name, c, p in (("s", s, py[:, 0]), ("sd", sd, py[:, 1]), ("sdd", sdd, py[:, 2])):
            tol = TOL * max(1.0, float(np.abs(p).max()))
            err = float(np.abs(c - p).max())
            assert err <= tol, f"C core vs block, L = {latency}: {name} {err:.3e}"
        assert done[-1]


# ---- the Python block and a Python planner under our master ---------------------------
class PlannerBlock(Block):
    """tau -> s(tau), ds/dtau of a profile: a feedthrough block without state."""

    def __init__(self, prof, name="planner"):
        super().__init__(
            name=name,
            input_ports={"tau": Port(1, default=(0.0,), unit="s")},
            output_ports={"s": Port(1, unit="1"), "s_dot": Port(1, unit="1/s")},
            feedthrough={"s": ("tau",), "s_dot": ("tau",)},
        )
        self.prof = prof

    def compute_outputs(self, n):
        s, sd, _ = self.prof.eval(float(self.inputs["tau"][0]))
        self.outputs["s"][0] = s
        self.outputs["s_dot"][0] = sd

    def reset(self):
        self.compute_outputs(0)

    def step(self, n, h):
        return StepStatus.OK


def _python_system(scheme, latency, prof):
    from cosim.engine.master import Master

    m = Master(H, scheme=scheme)
    shaper = ZeroDelayShaper(SI, H, T_ACC, form="clock", planner_latency=latency, name="shaper")
    shaper.begin(prof.duration)
    m.add(shaper)
    m.add(PlannerBlock(prof))
    m.connect("shaper.tau_request", "planner.tau")
    m.connect("planner.s", "shaper.s_planner")
    m.connect("planner.s_dot", "shaper.s_dot_planner")
    m.record("shaper.s", "shaper.s_dot", "shaper.s_ddot")
    return m


@pytest.mark.parametrize("prof", PROFILES[:2], ids=["quintic", "trapezoid"])
def test_python_blocks_jacobi_latency_one_equals_gauss_seidel_latency_zero(prof):
    ref = ztd_shape(prof, SI, T_ACC, H, "streaming")
    n = ref.s.size - 1
    gs = completed(_python_system("gauss-seidel", 0, prof).run(n))
    jac = completed(_python_system("jacobi", 1, prof).run(n))
    for res, what in ((gs, "Gauss-Seidel, L = 0"), (jac, "Jacobi, L = 1")):
        got = np.column_stack([res["shaper.s"][:, 0], res["shaper.s_dot"][:, 0],
                               res["shaper.s_ddot"][:, 0]])  # fmt: skip
        _close(got, ref, what)
    # without the latency, Jacobi misplaces the samples (the defect this parameter fixes)
    bad = completed(_python_system("jacobi", 0, prof).run(n))
    assert float(np.abs(bad["shaper.s"][:, 0] - ref.s).max()) > 1e-6


# ---- (c) the FMUs under our master and under libcosim ---------------------------------
@pytest.fixture(scope="module")
def latency_fmus(fmu_dir):
    """{(kind, version, L): path}: the shaper (external planner, latency L) and planners."""
    from zts_fmu.fmu import build_planner_fmu, build_shaper_fmu

    out = {}
    for v in (2, 3):
        for lat in (0, 1):
            out[("shaper", v, lat)] = build_shaper_fmu(
                SI, fmi_version=v, out_dir=fmu_dir / f"lat{lat}", step=H, t_acc=T_ACC,
                move_duration=1.0, profile="external", planner_latency=lat,
                model_identifier=f"ztd_shaper_l{lat}",
            ).path  # fmt: skip
        for kind in FMU_PROFILES:
            out[(kind, v)] = build_planner_fmu(
                fmi_version=v, out_dir=fmu_dir / "planner", step=H, move_duration=1.0,
                profile=kind, ramp_fraction=0.3, model_identifier=f"planner_{kind}",
            ).path  # fmt: skip
    return out


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("kind", ["quintic", "trapezoid"])
@pytest.mark.slow
def test_planner_fmu_equals_the_profile(latency_fmus, kind, version, tmp_path):
    prof = FMU_PROFILES[kind]
    import fmpy.validation

    assert fmpy.validation.validate_fmu(str(latency_fmus[(kind, version)])) == []
    drv = Driver(latency_fmus[(kind, version)], tmp_path)
    drv.initialize()
    taus = np.concatenate([[-0.1, 0.0], np.linspace(0.0, prof.duration, 997), [1.5]])
    for n, tau in enumerate(taus):
        drv.set("tau", float(tau))  # feedthrough: the answer at the same point
        s, sd = drv.get_real(["s", "s_dot"])
        want, want_d, _ = prof.eval(tau)
        assert abs(s - want) <= 1e-15 and abs(sd - want_d) <= 1e-14 * abs(want_d) + 1e-15, tau
        drv.do_step(n * H, H)
    drv.close()


def _fmu_system(scheme, shaper_path, planner_path):
    from cosim.engine.fmu_block import FmuBlock
    from cosim.engine.master import Master

    m = Master(H, scheme=scheme)
    m.add(FmuBlock(shaper_path, "shaper"))
    m.add(FmuBlock(planner_path, "planner"))
    m.connect("shaper.tau_request", "planner.tau")
    m.connect("planner.s", "shaper.s_planner")
    m.connect("planner.s_dot", "shaper.s_dot_planner")
    m.record("shaper.s", "shaper.s_dot", "shaper.s_ddot")
    return m


def _rows(res, names=("shaper.s", "shaper.s_dot", "shaper.s_ddot")):
    return np.column_stack([res[n][:, 0] for n in names])


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("kind", ["quintic", "trapezoid"])
@pytest.mark.slow
def test_fmus_under_our_master_equal_offline(latency_fmus, kind, version):
    prof = FMU_PROFILES[kind]
    ref = ztd_shape(prof, SI, T_ACC, H, "streaming")
    n = ref.s.size - 1
    planner = latency_fmus[(kind, version)]
    gs = _fmu_system("gauss-seidel", latency_fmus[("shaper", version, 0)], planner).run(n)
    jac = _fmu_system("jacobi", latency_fmus[("shaper", version, 1)], planner).run(n)
    _close(_rows(completed(gs)), ref, f"FMI {version}, Gauss-Seidel, L = 0")
    _close(_rows(completed(jac)), ref, f"FMI {version}, Jacobi, L = 1")
    assert np.array_equal(_rows(gs), _rows(jac))


LIBCOSIM_STEPS = 1000


@pytest.fixture(scope="module")
def libcosim_latency_run(latency_fmus):
    pytest.importorskip("libcosimpy")
    from cosim.engine.libcosim_ref import run_libcosim

    return run_libcosim(
        {"shaper": str(latency_fmus[("shaper", 2, 1)]),
         "planner": str(latency_fmus[("quintic", 2)])},
        [("shaper.tau_request", "planner.tau"), ("planner.s", "shaper.s_planner"),
         ("planner.s_dot", "shaper.s_dot_planner")],
        H, LIBCOSIM_STEPS,
        ["shaper.s", "shaper.s_dot", "shaper.s_ddot", "shaper.tau_request", "planner.tau"],
    )  # fmt: skip


@pytest.mark.slow
def test_libcosim_with_latency_one_equals_offline(libcosim_latency_run, latency_fmus):
    ref = ztd_shape(PROFILES[0], SI, T_ACC, H, "streaming")
    sig = {k: np.array(v) for k, v in libcosim_latency_run["signals"].items()}
    # integer nanoseconds: row k is t_k = k h exactly
    assert libcosim_latency_run["t"] == [k * 1_000_000 * 1e-9 for k in range(1, 1001)]
    # libcosim observes the shaper right after doStep(t_{k-1} -> t_k), before the answer
    # for sample k is set: it sees the sample committed in that step, S_{k-1} (the
    # one-step coupling delay of a feedthrough output under Jacobi, cosim-master.md)
    m = min(LIBCOSIM_STEPS, ref.s.size)
    rows = np.column_stack([sig["shaper.s"], sig["shaper.s_dot"], sig["shaper.s_ddot"]])[:m]
    sub = dataclasses.replace(ref, t=ref.t[:m], s=ref.s[:m], sd=ref.sd[:m], sdd=ref.sdd[:m])
    _close(rows, sub, "libcosim, L = 1")
    # the planner evaluated what the shaper announced one step before (tau_{k+1} at t_k)
    k_scale = (1.0 - T_ACC) / 1.0
    np.testing.assert_allclose(
        sig["shaper.tau_request"][:50], (np.arange(1, 51) + 1) * H / k_scale, rtol=0, atol=1e-15
    )
    np.testing.assert_array_equal(sig["planner.tau"][1:50], sig["shaper.tau_request"][:49])
    # our Jacobi master records S_{k-1} at t_{k-1} (inputs set before it evaluates) and
    # hands it to a block downstream at t_k: libcosim's row at t_k is exactly that value
    jac = _fmu_system("jacobi", latency_fmus[("shaper", 2, 1)], latency_fmus[("quintic", 2)])
    res = completed(jac.run(LIBCOSIM_STEPS))
    np.testing.assert_array_equal(rows[:, 0], res["shaper.s"][:m, 0])


# ---- the builder's command line -------------------------------------------------------
@pytest.mark.parametrize("version", [2, 3])
def test_cli_builds_the_latency_into_both_descriptions(version, tmp_path, capsys):
    import json

    import fmpy

    from cosim.cli import main

    argv = ["fmu", "build", "--fmi", str(version), "--out", str(tmp_path), "--json",
            "--profile", "external", "--planner-latency", "1"]  # fmt: skip
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    md = fmpy.read_model_description(out["fmu"])
    (var,) = [v for v in md.modelVariables if v.name == "planner_latency"]
    assert (var.causality, var.variability, int(var.start)) == ("parameter", "fixed", 1)
    # appended to the table: the older variables keep their value references (only the
    # pose schedule's and t_acc auto's variables come after it)
    later = ("n_schedule", "schedule_", "t_acc_mode", "path_length", "v_path_max", "a_path_max",
             "t_acc_used", "delay")  # fmt: skip
    older = [v for v in md.modelVariables if not v.name.startswith(later)]
    assert var.valueReference == max(v.valueReference for v in older)
    assert main(["fmu", "build", "--out", str(tmp_path), "--planner-latency", "-1"]) == 2
    assert "--planner-latency -1" in capsys.readouterr().err


@pytest.mark.slow
def test_fmu_refuses_a_bad_latency_at_initialisation(latency_fmus, tmp_path):
    drv = Driver(latency_fmus[("shaper", 2, 0)], tmp_path)
    drv.enter_init()
    drv.set("planner_latency", -3)
    with pytest.raises(Exception, match="exitInitializationMode|status"):
        drv.exit_init()
    assert "planner_latency = -3 steps: it must be in 0..1000000" in drv.messages()
    drv.slave.freeInstance()
