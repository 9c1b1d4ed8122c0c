"""The shaper FMU (FMI 2.0 and 3.0 co-simulation) through fmpy, against the Python block.

Wiring under test::

    built-in profile:   start -> [ztd_shaper FMU] -> s, s_dot, s_ddot, done
    external planner:   [FMU] -> tau_request -> planner(tau) -> s_planner, s_dot_planner
                        -> [FMU] -> s, s_dot, s_ddot, done   (same communication point)

Tolerances: 1e-12 on s, s_dot and the streaming curvature (the C core evaluates in the
Python reference's operation order); the curvature of the exact rule to 1e-12 relative to
its peak.
"""

from __future__ import annotations

import math

import fmpy
import numpy as np
import psutil
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from fmu_helpers import Driver
from support import PAPER_SI as SI
from support import assert_max_error

from zts_fmu.blocks.block import ZeroDelayShaper
from zts_fmu.blocks.core import CCore
from zts_fmu.blocks.t_acc import largest_t_acc
from zts_fmu.blocks.ztd import ztd_shape
from zts_fmu.fmu import MAX_IMPULSES, build_lti_fmu, build_shaper_fmu
from zts_fmu.motion.limits import HardLimits
from zts_fmu.motion.profiles import QuinticProfile, TrapezoidProfile
from zts_fmu.shaping.shaper import Shaper

TOL = 1e-12
H = 1e-3
OUT = ["s", "s_dot", "s_ddot"]
# the variable names the issue fixes (arrays A and t aside)
CONTRACT_NAMES = (
    "step_size", "t_acc", "n_impulses", "profile", "move_duration", "start", "s_planner",
    "s_dot_planner", "s", "s_dot", "s_ddot", "tau_request", "done",
)  # fmt: skip


def _padded(values):
    values = list(values)
    return values + [0.0] * (MAX_IMPULSES - len(values))


def _block_exact(profile, shaper, t_acc, n):
    blk = ZeroDelayShaper(shaper, H, t_acc)
    blk.load(profile)
    out = np.empty((n, 4))
    for k in range(n):
        blk.advance()
        out[k] = (blk.s, blk.sd, blk.sdd, blk.done)
    return out


def _run_loop(drv, n, h=H):
    """n samples at t = k h, k = 0 .. n-1, from a hand loop of get/doStep."""
    out = np.empty((n, 4))
    for k in range(n):
        out[k, :3] = drv.get_real(OUT)
        out[k, 3] = drv.get_bool("done")
        drv.do_step(k * h, h)
    return out


# ---- standard checks ---------------------------------------------------------------------
@pytest.mark.parametrize("version", [2, 3])
def test_validation_finds_no_problems(version, shaper_fmus, passthrough_fmus, fmu_dir):
    lti = build_lti_fmu(
        [[0.9]], [[0.1]], [[1.0]], [[0.0]], step=H, input_names=["u"], output_names=["y"],
        fmi_version=version, out_dir=fmu_dir, model_identifier="lti_check",
    )  # fmt: skip
    for path in (shaper_fmus[version].path, passthrough_fmus[version].path, lti):
        assert validate_fmu(str(path)) == [], path.name


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_contents(version, shaper_fmus):
    import zipfile

    names = set(zipfile.ZipFile(shaper_fmus[version].path).namelist())
    plat = "linux64" if version == 2 else "x86_64-linux"
    assert f"binaries/{plat}/ztd_shaper.so" in names
    for src in ("ztd_core.c", "ztd_core.h", f"fmi{version}_glue.c", "config.h", "config.c"):
        assert f"sources/{src}" in names
    assert ("sources/buildDescription.xml" in names) == (version == 3)
    md = fmpy.read_model_description(str(shaper_fmus[version].path))
    names_md = [v.name for v in md.modelVariables]
    if version == 2:
        assert "A_1" in names_md and f"t_{MAX_IMPULSES}" in names_md and "A" not in names_md
    else:
        assert "A" in names_md and "t" in names_md and "A_1" not in names_md
    for name in CONTRACT_NAMES:
        assert name in names_md


# ---- the built-in quintic move against the Python implementations -----------------------
@pytest.mark.parametrize("version", [2, 3])
def test_simulate_fmu_matches_ztd_shape(version, shaper_fmus):
    ref = ztd_shape(QuinticProfile(1.0), SI, 0.2, H)
    res = fmpy.simulate_fmu(
        str(shaper_fmus[version].path), stop_time=1.2, output_interval=H, fmi_call_logger=None
    )
    n = ref.s.size
    np.testing.assert_allclose(res["time"][:n], ref.t, rtol=0, atol=1e-12)
    assert_max_error(res["s"][:n], ref.s, "s")
    assert_max_error(res["s_dot"][:n], ref.sd, "s_dot")
    assert_max_error(res["s_ddot"][:n], ref.sdd, "s_ddot", TOL * np.abs(ref.sdd).max())
    assert int(np.argmax(res["done"])) == ref.n_done
    # held at the end: S = 1 within the amplitudes' rounding
    assert_max_error(res["s"][n:], 1.0, "s after the move")


@pytest.mark.parametrize("version", [2, 3])
def test_slave_loop_matches_block(version, shaper_fmus, tmp_path):
    n = 1100
    want = _block_exact(QuinticProfile(1.0), SI, 0.2, n)
    drv = Driver(shaper_fmus[version].path, tmp_path)
    drv.initialize()
    got = _run_loop(drv, n)
    drv.close()
    assert_max_error(got[:, 0], want[:, 0], "s")
    assert_max_error(got[:, 1], want[:, 1], "s_dot")
    assert_max_error(got[:, 2], want[:, 2], "s_ddot", TOL * np.abs(want[:, 2]).max())
    assert np.array_equal(got[:, 3], want[:, 3])
    assert drv.log == []  # nothing to report on a good run


@pytest.mark.parametrize("version", [2, 3])
def test_trapezoid_and_other_shaper_as_parameters(version, shaper_fmus, tmp_path):
    zvd = Shaper([0.25, 0.5, 0.25], [0.0, 0.1111, 0.2222], name="zvd")
    T, t_acc, r = 1.5, 0.3, 0.3
    ref = ztd_shape(TrapezoidProfile(T, r), zvd, t_acc, H)
    drv = Driver(shaper_fmus[version].path, tmp_path)
    drv.initialize(
        {"profile": 2, "ramp_fraction": r, "move_duration": T, "t_acc": t_acc,
         "n_impulses": 3, "A": _padded(zvd.amplitudes), "t": _padded(zvd.times)}
    )  # fmt: skip
    got = _run_loop(drv, ref.s.size)
    drv.close()
    assert_max_error(got[:, 0], ref.s, "s")
    assert_max_error(got[:, 1], ref.sd, "s_dot")
    assert_max_error(got[:, 2], ref.sdd, "s_ddot", TOL * np.abs(ref.sdd).max())


@pytest.mark.parametrize("version", [2, 3])
def test_streaming_loop_matches_block_clock_form(version, shaper_fmus, tmp_path):
    prof = QuinticProfile(1.0)
    ref = ztd_shape(prof, SI, 0.2, H, rule="streaming")
    n = ref.s.size
    blk = ZeroDelayShaper(SI, H, 0.2, form="clock")
    blk.begin(1.0)
    want = np.empty((n, 3))
    for k in range(n):
        y, d, _ = prof.eval(blk.tau_next())
        blk.push(y, d)
        want[k] = (blk.s, blk.sd, blk.sdd)
    drv = Driver(shaper_fmus[version].path, tmp_path)
    drv.initialize({"profile": 0})
    got = np.empty((n, 4))
    for k in range(n):
        (tau,) = drv.get_real(["tau_request"])
        y, d, _ = prof.eval(tau)
        drv.set("s_planner", y)
        drv.set("s_dot_planner", d)
        got[k, :3] = drv.get_real(OUT)  # feedthrough: the sample set at this point
        got[k, 3] = tau
        drv.do_step(k * H, H)
    drv.close()
    np.testing.assert_allclose(got[:, 3], np.minimum(np.arange(n) * H / 0.8, 1.0), atol=1e-12)
    for ref_s, name in ((ref.s, "ztd_shape"), (want[:, 0], "block")):
        assert_max_error(got[:, 0], ref_s, f"s vs {name}")
    assert_max_error(got[:, 1], want[:, 1], "s_dot vs block")
    assert_max_error(got[:, 2], want[:, 2], "s_ddot vs block")
    assert_max_error(got[:, 2], ref.sdd, "s_ddot vs ztd_shape")


@pytest.mark.parametrize("version", [2, 3])
def test_rising_edge_starts_the_move(version, shaper_fmus, tmp_path):
    n0, n = 250, 1400
    drv = Driver(shaper_fmus[version].path, tmp_path)
    drv.initialize({"start": False})
    out = np.empty((n, 3))
    for k in range(n):
        drv.set("start", k >= n0)
        out[k] = drv.get_real(OUT)
        drv.do_step(k * H, H)
    drv.close()
    ref = ztd_shape(QuinticProfile(1.0), SI, 0.2, H)
    assert np.all(out[:n0] == 0.0)
    assert_max_error(out[n0 : n0 + ref.s.size, 0], ref.s, "s after a delayed edge")


@pytest.mark.parametrize("version", [2, 3])
def test_step_of_several_h_equals_single_steps(version, shaper_fmus, tmp_path):
    a = Driver(shaper_fmus[version].path, tmp_path / "a")
    b = Driver(shaper_fmus[version].path, tmp_path / "b")
    a.initialize()
    b.initialize()
    for k in range(0, 600, 3):
        a.do_step(k * H, 3 * H)
        for j in range(3):
            b.do_step((k + j) * H, H)
        assert a.get_real(OUT) == b.get_real(OUT)
    a.close()
    b.close()


# ---- FMU state -----------------------------------------------------------------------
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("profile", [1, 0])
def test_fmu_state_get_set_and_serialize(version, profile, shaper_fmus, tmp_path):
    prof = QuinticProfile(1.0)
    drv = Driver(shaper_fmus[version].path, tmp_path)
    drv.initialize({"profile": profile})

    def run(k0, count):
        rows = []
        for k in range(k0, k0 + count):
            (tau,) = drv.get_real(["tau_request"])
            y, d, _ = prof.eval(tau)
            drv.set("s_planner", y)
            drv.set("s_dot_planner", d)
            rows.append(drv.get_real(OUT))
            drv.do_step(k * H, H)
        return np.array(rows)

    run(0, 300)
    state = drv.get_state()
    first = run(300, 200)
    drv.set_state(state)
    again = run(300, 200)
    blob = drv.serialize(state)
    drv.free_state(state)
    restored = drv.deserialize(blob)
    drv.set_state(restored)
    third = run(300, 200)
    drv.free_state(restored)
    drv.close()
    assert np.array_equal(first, again) and np.array_equal(first, third)
    assert first[-1, 0] > first[0, 0]  # the move went on in the window


# ---- bad parameters: an error status and a message naming the value ---------------------
BAD = [
    ({"A": _padded([0.3369, 0.4069, 0.2542])}, "sum to 0.998"),
    ({"t": _padded([0.0, 0.0891, 0.05])}, "t_3 = 0.05"),
    ({"t": _padded([0.01, 0.0891, 0.1766])}, "t_1 = 0.01"),
    ({"t_acc": -0.1}, "t_acc = -0.1 s: it must satisfy 0 <= t_acc < move_duration = 1 s"),
    ({"t_acc_mode": 3}, "t_acc_mode = 3"),
    ({"t_acc_mode": 1, "profile": 0, "v_path_max": 2.0}, "needs a built-in profile"),
    ({"t_acc_mode": 1}, "needs a path limit"),
    ({"t_acc_mode": 1, "a_path_max": -1.0}, "a_path_max = -1 m/s^2"),
    ({"t_acc_mode": 1, "v_path_max": 1.0}, "even conventional shaping"),
    ({"t_acc": 1.5}, "t_acc = 1.5 s"),
    ({"step_size": 0.0}, "step_size = 0 s"),
    ({"step_size": -0.001}, "step_size = -0.001 s"),
    ({"n_impulses": 0}, "n_impulses = 0"),
    ({"n_impulses": MAX_IMPULSES + 1}, f"n_impulses = {MAX_IMPULSES + 1}"),
    ({"profile": 5}, "profile = 5"),
    ({"move_duration": -2.0}, "move_duration = -2 s"),
    ({"profile": 2, "ramp_fraction": 0.7}, "ramp_fraction = 0.7"),
]


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize(("change", "needle"), BAD)
def test_bad_parameters_give_error_and_log(version, change, needle, shaper_fmus, tmp_path):
    drv = Driver(shaper_fmus[version].path, tmp_path)
    drv.enter_init()
    for name, value in change.items():
        drv.set(name, value)
    with pytest.raises(FMICallException, match="status 3"):
        drv.exit_init()
    assert any(st == 3 and needle in msg for st, msg in drv.log), drv.messages()
    assert "ExitInitializationMode" in drv.messages()
    # the instance is in the error state: stepping is refused, freeing is fine
    with pytest.raises(FMICallException):
        drv.do_step(0.0, H)
    drv.slave.freeInstance()


@pytest.mark.parametrize("version", [2, 3])
def test_state_machine_refuses_bad_calls(version, shaper_fmus, tmp_path):
    drv = Driver(shaper_fmus[version].path, tmp_path)
    with pytest.raises(FMICallException):
        drv.do_step(0.0, H)  # before initialisation
    assert "not allowed in instantiated" in drv.messages()
    drv.initialize()
    with pytest.raises(FMICallException):
        drv.set("t_acc", 0.3)  # fixed parameter after initialisation
    assert "t_acc is a fixed parameter" in drv.messages()
    with pytest.raises(FMICallException):
        drv.set("s", 0.5)  # an output
    assert "s is not a parameter or an input" in drv.messages()
    with pytest.raises(FMICallException):
        drv.do_step(0.5, H)  # not the FMU's time
    assert "currentCommunicationPoint = 0.5 s" in drv.messages()
    for bad_step in (float("nan"), -H, 0.0, 1e300):
        with pytest.raises(FMICallException):
            drv.do_step(0.0, bad_step)
        assert f"communicationStepSize = {bad_step:.17g}" in drv.messages()
    drv.do_step(0.0, H)  # still usable after refused calls
    drv.close()


@pytest.mark.parametrize("version", [2, 3])
def test_wrong_token_is_refused(version, shaper_fmus, tmp_path):
    bad = "{00000000-0000-0000-0000-000000000000}"
    drv = Driver(shaper_fmus[version].path, tmp_path, guid=bad, instantiate=False)
    with pytest.raises(Exception, match="Failed to instantiate"):
        drv.instantiate()
    assert "does not match" in drv.messages()


# ---- memory: 1000 instantiate/free cycles ---------------------------------------------
@pytest.mark.parametrize("version", [2, 3])
def test_instantiate_free_cycles_do_not_grow_memory(version, shaper_fmus, tmp_path):
    drv = Driver(shaper_fmus[version].path, tmp_path)
    drv.free_instance()
    proc = psutil.Process()

    def cycles(count):
        for _ in range(count):
            drv.instantiate()
            drv.initialize()
            drv.do_step(0.0, H)
            drv.slave.terminate()
            drv.free_instance()

    cycles(100)  # warm up the allocator and ctypes caches
    before = proc.memory_info().rss
    cycles(1000)
    growth = proc.memory_info().rss - before
    drv.instantiate()
    drv.slave.freeInstance()
    # one leaked instance (state + snapshot pool) is about 0.35 MB: 1000 would be 350 MB
    assert growth < 2 * 2**20, f"RSS grew by {growth / 2**20:.2f} MB over 1000 cycles"


def test_shaper_with_too_many_impulses_is_refused_at_build(tmp_path):
    from zts_fmu.fmu import FmuBuildError

    n = MAX_IMPULSES + 1
    a = np.full(n, 1.0 / n)
    a[-1] = 1.0 - math.fsum(a[:-1])
    with pytest.raises(FmuBuildError, match=f"{n} impulses"):
        build_shaper_fmu(Shaper(a, np.arange(n) * 0.01), out_dir=tmp_path)


@pytest.mark.slow
def test_valgrind_finds_no_leak_and_one_allocation_per_instance(shaper_fmus, tmp_path):
    """1000 cycles of a C importer under valgrind (every 100th with a bad t_acc)."""
    import re
    import shutil
    import subprocess
    import zipfile
    from pathlib import Path

    from zts_fmu.toolchain import C_SOURCE_DIR, find_c_compiler

    if shutil.which("valgrind") is None:
        pytest.skip("valgrind is not installed")
    driver = tmp_path / "fmi2_cycles"
    subprocess.run(
        [find_c_compiler(), "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O1",
         f"-I{C_SOURCE_DIR / 'fmi'}", "-o", str(driver),
         str(Path(__file__).resolve().parents[2] / "c" / "fmi2_cycles.c"), "-ldl"],
        check=True,
    )  # fmt: skip
    built = shaper_fmus[2]
    zipfile.ZipFile(built.path).extractall(tmp_path / "fmu")
    md = fmpy.read_model_description(str(built.path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    cycles = 1000
    proc = subprocess.run(
        ["valgrind", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect",
         "--error-exitcode=3", str(driver),
         str(tmp_path / "fmu" / "binaries" / "linux64" / "ztd_shaper.so"), md.guid,
         str(cycles), str(vr["t_acc"])],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "ERROR SUMMARY: 0 errors" in proc.stderr
    allocs, frees = map(int, re.search(r"([\d,]+) allocs, ([\d,]+) frees", proc.stderr)
                        .group(0).replace(",", "").split()[::2])  # fmt: skip
    assert allocs == frees
    # the instance is the only allocation (the FMU-state pool lives inside it); the rest
    # is the dynamic loader
    assert cycles <= allocs <= cycles + 30, proc.stderr[-1500:]


# ---- more of the FMI surface -------------------------------------------------------------
@pytest.mark.parametrize("version", [2, 3])
def test_sources_in_the_fmu_rebuild_the_binary(version, shaper_fmus, tmp_path):
    """sources/ alone (no zts on the path) compiles into a binary that behaves the same."""
    import subprocess
    import zipfile

    from zts_fmu.toolchain import C_FLAGS, find_c_compiler

    built = shaper_fmus[version]
    unzip = tmp_path / "fmu"
    zipfile.ZipFile(built.path).extractall(unzip)
    src = unzip / "sources"
    plat = "linux64" if version == 2 else "x86_64-linux"
    lib = unzip / "binaries" / plat / "ztd_shaper.so"
    lib.unlink()
    subprocess.run(
        [find_c_compiler(), *C_FLAGS, f"-I{src}", *map(str, sorted(src.glob("*.c"))),
         "-o", str(lib), "-lm"],
        check=True,
    )  # fmt: skip
    rebuilt = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(rebuilt, "w") as zf:
        for path in sorted(unzip.rglob("*")):
            if path.is_file():
                zf.write(path, path.relative_to(unzip).as_posix())
    runs = []
    for path in (built.path, rebuilt):
        drv = Driver(path, tmp_path / path.stem)
        drv.initialize()
        runs.append(_run_loop(drv, 1000))
        drv.close()
    assert np.array_equal(runs[0], runs[1])


@pytest.mark.parametrize("version", [2, 3])
def test_reset_gives_the_same_run_again(version, shaper_fmus, tmp_path):
    drv = Driver(shaper_fmus[version].path, tmp_path)
    drv.initialize({"t_acc": 0.3})
    first = _run_loop(drv, 600)
    drv.slave.reset()
    drv.initialize({"t_acc": 0.3})
    second = _run_loop(drv, 600)
    drv.close()
    assert np.array_equal(first, second)
    assert drv.log == []


@pytest.mark.parametrize("version", [2, 3])
def test_state_pool_exhaustion_is_an_error_not_a_crash(version, shaper_fmus, tmp_path):
    drv = Driver(shaper_fmus[version].path, tmp_path)
    drv.initialize()
    states = [drv.get_state() for _ in range(4)]  # the fixed pool: no heap after instantiation
    with pytest.raises(FMICallException):
        drv.get_state()
    assert "FMU-state slots are in use" in drv.messages()
    drv.free_state(states.pop())
    states.append(drv.get_state())  # a freed slot is reused
    for st in states:
        drv.free_state(st)
    drv.close()


def test_fmi3_event_mode_when_the_importer_asks_for_it(shaper_fmus, tmp_path):
    drv = Driver(shaper_fmus[3].path, tmp_path, instantiate=False)
    drv.slave.instantiate(eventModeUsed=True, logMessage=drv._log3)
    drv.initialize()  # ends in event mode
    with pytest.raises(FMICallException):
        drv.do_step(0.0, H)
    drv.slave.updateDiscreteStates()
    drv.slave.enterStepMode()
    ref = _run_loop(drv, 300)
    drv.close()
    want = ztd_shape(QuinticProfile(1.0), SI, 0.2, H)
    assert_max_error(ref[:, 0], want.s[:300], "s after event mode")


# ---- t_acc generalised (0 <= t_acc < T, output delay) and t_acc_mode = 1 (auto) ---------
@pytest.mark.parametrize("version", [2, 3])
def test_delay_and_auto_variables_are_documented(version, shaper_fmus):
    md = fmpy.read_model_description(str(shaper_fmus[version].path))
    var = {v.name: v for v in md.modelVariables}
    for name, unit, causality in (
        ("delay", "s", "output"), ("t_acc_used", "s", "output"), ("t_acc_mode", None, "parameter"),
        ("path_length", "m", "parameter"), ("v_path_max", "m/s", "parameter"),
        ("a_path_max", "m/s2", "parameter"),
    ):  # fmt: skip
        assert var[name].causality == causality and var[name].unit == unit, name
        assert var[name].description
    # the older variables keep their value references (added variables come after them)
    assert var["t_acc_mode"].valueReference > var["n_schedule"].valueReference


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("t_acc", [0.0, 0.1, 0.3])
def test_any_t_acc_in_0_T_with_the_delay_output(version, t_acc, shaper_fmus, tmp_path):
    ref = ztd_shape(QuinticProfile(1.0), SI, t_acc, H, allow_delay=True)
    drv = Driver(shaper_fmus[version].path, tmp_path)
    drv.initialize({"t_acc": t_acc})
    assert drv.get_real(["t_acc_used", "delay"]) == [t_acc, max(0.0, SI.duration - t_acc)]
    got = _run_loop(drv, ref.s.size)
    drv.close()
    assert_max_error(got[:, 0], ref.s, f"s at t_acc = {t_acc}")
    assert_max_error(got[:, 1], ref.sd, "s_dot")
    assert_max_error(got[:, 2], ref.sdd, "s_ddot", TOL * np.abs(ref.sdd).max())
    assert int(np.argmax(got[:, 3])) == ref.n_done  # the move ends at T - t_acc + t_n


AUTO_CASES = [  # (profile, T, ramp, length [m], v limit, a limit [m/s^2] or None)
    ("quintic", 1.0, 0.25, 1.2, 3.0, 12.0),  # headroom: zero delay
    ("quintic", 1.0, 0.25, 1.0, 1.9, None),  # some headroom: a delay is left
    ("trapezoid", 1.1, 0.3, 1.0, 1 / (1.1 * 0.7), None),  # cruising at the limit: t_acc = 0
    ("trapezoid", 1.5, 0.2, 0.8, 0.9, 2.5),  # both limits
]


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("case", AUTO_CASES, ids=["zero-delay", "delay", "none", "both"])
def test_auto_block_c_core_and_fmu_agree(version, case, shaper_fmus, tmp_path):
    kind, T, r, length, vmax, amax = case
    prof = (QuinticProfile(T, length=length) if kind == "quintic"
            else TrapezoidProfile(T, r, length=length))  # fmt: skip
    limits = HardLimits(path_speed=vmax, path_acc=amax)
    blk = ZeroDelayShaper(SI, H, "auto", limits=limits)
    blk.load(prof)
    n = blk.n_done + 20
    want = blk.run(n)
    core = CCore(SI, step=H, t_acc="auto", move_duration=T, profile=kind, ramp_fraction=r,
                 path_length=length, v_path_max=vmax, a_path_max=amax)  # fmt: skip
    drv = Driver(shaper_fmus[version].path, tmp_path)
    drv.initialize(
        {"t_acc_mode": 1, "profile": 1 if kind == "quintic" else 2, "ramp_fraction": r,
         "move_duration": T, "path_length": length, "v_path_max": vmax,
         "a_path_max": 0.0 if amax is None else amax}
    )  # fmt: skip
    t_acc_fmu, delay_fmu = drv.get_real(["t_acc_used", "delay"])
    got = _run_loop(drv, n)
    drv.close()
    # one search, three implementations: the same t_acc bit for bit
    assert blk.t_acc == core.t_acc == t_acc_fmu == largest_t_acc(prof, SI, H, limits).t_acc
    assert blk.delay == core.delay == delay_fmu == max(0.0, SI.duration - blk.t_acc)
    s, sd, sdd, _ = core.run_exact(n)
    for col, c_col, what in ((0, s, "s"), (1, sd, "s_dot"), (2, sdd, "s_ddot")):
        assert_max_error(got[:, col], want[:, col], f"{what}, FMU vs block ({case})")
        assert_max_error(c_col, want[:, col], f"{what}, C core vs block ({case})")
    assert length * np.max(np.abs(got[:, 1])) <= vmax * (1 + 1e-6)
    if amax is not None:
        assert length * np.max(np.abs(got[:, 2])) <= amax * (1 + 1e-6)
    assert drv.log == []
