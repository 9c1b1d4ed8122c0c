"""FMU states, communication steps, amplitudes and the call-sequence fuzz, FMI 2.0 and 3.0.

Every sequence that once crashed runs in a child process (``_isolated``), so a crash is a
failed test, not a dead pytest. What is asserted:

- a state taken in any mode can be set back: right after instantiation it brings the
  instance back to instantiated (doStep refused with a message), never a crash;
- a serialised state of a running instance, deserialised into a fresh instance that was
  only instantiated, resumes the run: the outputs equal the uninterrupted run bit for bit;
- a serialised state is checked field by field (magic, version, size, token, checksum,
  modes, flags, the model's state against its parameters): each refusal names the field;
- any communication step is taken exactly under zero-order hold (rule in fmu_glue.h): the
  outputs at a communication point t are those of the grid point floor(t / h), to 1e-12
  of a numpy reference for a plant with feedthrough and inputs set off the grid;
- amplitudes off by at most 1e-3 are normalised with a warning (the same run as the
  normalised amplitudes, bit for bit); a larger error names the sum and the fix.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmu_fuzz import HEADER, fnv1a
from support import cases

from modelica_like_models.plant_fmu import build_plant_fmu
from zts_fmu.fmu import build_lti_fmu, build_shaper_fmu
from zts_fmu.toolchain import find_c_compiler

HERE = Path(__file__).resolve().parents[2]  # tests/: the helpers
ROOT = HERE.parent
H = 1e-3
OUT = ["s", "s_dot", "s_ddot"]
FUZZ_SEQUENCES = cases(150)


def _isolated(code: str, timeout: float = 300.0) -> str:
    """Run test code in a child process (tests/ and the project on the path)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(HERE)]))
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
        timeout=timeout, env=env, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, f"exit {proc.returncode}\n{proc.stdout}\n{proc.stderr[-3000:]}"
    return proc.stdout


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("state_fmus")
    built = {}
    for v in (2, 3):
        built[f"shaper{v}"] = build_shaper_fmu(fmi_version=v, out_dir=out).path
        built[f"plant{v}"] = build_plant_fmu(v, out, H)[0]
    return built


# ---- (a) a state taken in any mode can be set back ---------------------------------------
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("profile", [1, 0])
def test_early_state_set_back_never_crashes(version, profile, fmus, tmp_path):
    # the sequence: state right after instantiation, initialise, doStep, set it
    # back, get a variable (it was a SIGFPE in both standards)
    out = _isolated(f"""
        import json
        from fmpy.fmi1 import FMICallException
        from fmu_helpers import Driver
        d = Driver({str(fmus[f"shaper{version}"])!r}, {str(tmp_path)!r})
        d.set("profile", {profile})
        early = d.get_state()
        d.initialize()
        for k in range(5):
            d.do_step(k * 1e-3, 1e-3)
        d.set_state(early)
        values = d.get_real(["s", "s_dot", "tau_request"])
        try:
            d.do_step(0.005, 1e-3)
            refused = False
        except FMICallException:
            refused = True
        # instantiated again: it initialises and runs like a fresh instance
        d.initialize()
        run = []
        for k in range(300):
            run.append(d.get_real(["s"])[0])
            d.do_step(k * 1e-3, 1e-3)
        print(json.dumps({{"values": values, "refused": refused, "log": d.messages(),
                          "run": run}}))
    """)
    res = json.loads(out)
    assert res["values"] == [0.0, 0.0, 0.0]  # the start values of an instantiated FMU
    assert res["refused"] and "DoStep: not allowed in instantiated" in res["log"]
    fresh = _isolated(f"""
        import json
        from fmu_helpers import Driver
        d = Driver({str(fmus[f"shaper{version}"])!r}, {str(tmp_path / "f")!r})
        d.initialize({{"profile": {profile}}})
        run = []
        for k in range(300):
            run.append(d.get_real(["s"])[0])
            d.do_step(k * 1e-3, 1e-3)
        print(json.dumps(run))
    """)
    assert res["run"] == json.loads(fresh)


@pytest.mark.parametrize("version", [2, 3])
def test_states_of_every_mode_restore_that_mode(version, fmus, tmp_path):
    out = _isolated(f"""
        import json
        from fmpy.fmi1 import FMICallException
        from fmu_helpers import Driver
        d = Driver({str(fmus[f"shaper{version}"])!r}, {str(tmp_path)!r})
        d.enter_init()
        in_init = d.get_state()
        d.exit_init()
        d.do_step(0.0, 1e-3)
        running = d.get_state()
        d.slave.terminate()
        ended = d.get_state()
        verdicts = {{}}
        for name, st in (("init", in_init), ("terminated", ended), ("running", running)):
            d.set_state(st)
            try:
                d.do_step(1e-3, 1e-3)
                verdicts[name] = "stepped"
            except FMICallException:
                verdicts[name] = "refused"
        print(json.dumps({{"verdicts": verdicts, "log": d.messages()}}))
    """)
    res = json.loads(out)
    assert res["verdicts"] == {"init": "refused", "terminated": "refused", "running": "stepped"}
    assert "not allowed in initialization mode" in res["log"]
    assert "not allowed in terminated" in res["log"]


# ---- (b) resuming from a state file in a fresh instance ----------------------------------
_RESUME = """
    import json
    import numpy as np
    from fmu_helpers import Driver
    from zts_fmu.motion.profiles import QuinticProfile
    path, work, kind, n0, n1 = {path!r}, {work!r}, {kind!r}, 300, 200
    prof = QuinticProfile(1.0)

    def step(d, k):
        if kind == "plant":
            u = np.sin(0.01 * k + np.arange(12))
            for i, name in enumerate(d.inputs):
                d.set(name, float(u[i]))
            row = d.get_real(d.outputs)
        else:
            (tau,) = d.get_real(["tau_request"])
            y, sd, _ = prof.eval(tau)
            d.set("s_planner", y)
            d.set("s_dot_planner", sd)
            row = d.get_real(["s", "s_dot", "s_ddot", "tau_request"])
        d.do_step(k * 1e-3, 1e-3)
        return row

    def make(sub):
        d = Driver(path, work + sub)
        d.inputs = [v.name for v in d.md.modelVariables if v.causality == "input"
                    and v.type in ("Real", "Float64")]
        d.outputs = [v.name for v in d.md.modelVariables if v.causality == "output"
                     and v.type in ("Real", "Float64")]
        return d

    a = make("/a")
    a.initialize({{"profile": 0}} if kind == "shaper" else None)
    for k in range(n0):
        step(a, k)
    blob = a.serialize(a.get_state())
    with open(work + "/state.bin", "wb") as f:  # a state file, as importers write one
        f.write(blob)
    whole = [step(a, k) for k in range(n0, n0 + n1)]
    a.close()
    b = make("/b")  # only instantiated
    with open(work + "/state.bin", "rb") as f:
        b.set_state(b.deserialize(f.read()))
    resumed = [step(b, k) for k in range(n0, n0 + n1)]
    b.close()
    print(json.dumps({{"whole": whole, "resumed": resumed, "log": b.messages()}}))
"""


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("kind", ["shaper", "plant"])
def test_fresh_instance_resumes_from_a_state_file(version, kind, fmus, tmp_path):
    out = _isolated(_RESUME.format(path=str(fmus[f"{kind}{version}"]), work=str(tmp_path),
                                   kind=kind))  # fmt: skip
    res = json.loads(out)
    assert res["log"] == ""
    assert res["resumed"] == res["whole"]  # bit for bit
    assert np.ptp(np.asarray(res["whole"])[:, 0]) > 0.0  # the window is not at rest


# ---- (c) every field of a serialised state is checked ------------------------------------
def _diff(a: bytes, b: bytes) -> list[int]:
    """Payload bytes that differ (the header's checksum differs with any change)."""
    return [i for i in range(HEADER, len(a)) if a[i] != b[i]]


def _resign(blob: bytearray) -> bytes:
    blob[64:72] = struct.pack("=Q", fnv1a(bytes(blob[HEADER:])))
    return bytes(blob)


def _crafted_states(fmu, tmp_path):
    """(label, bytes, expected words) for one FMU: each a valid state with one field off."""
    from fmu_helpers import Driver

    d = Driver(fmu, tmp_path / "craft")

    def snap():
        st = d.get_state()
        blob = d.serialize(st)
        d.free_state(st)
        return blob

    inst = snap()
    d.set("start", False)
    start_false = snap()
    d.set("start", True)
    d.set("t_acc", 0.25)
    t_acc_other = snap()
    d.set("t_acc", 0.2)
    d.set("profile", 0)
    d.enter_init()
    init = snap()
    d.exit_init()
    for k in range(50):
        d.set("s_planner", k / 100.0)
        d.do_step(k * H, H)
    running = bytearray(snap())
    d.close()
    # profile differs too between inst and init: the mode is the byte that went 1 -> 2
    (mode_at,) = [i for i in _diff(inst, init) if inst[i] == 1 and init[i] == 2]
    start_at = _diff(inst, start_false)
    t_acc_at = _diff(inst, t_acc_other)
    cases = []
    b = bytearray(running)
    b[mode_at] = 99
    cases.append(("mode 99", _resign(b), "mode = 99"))
    b = bytearray(running)
    b[start_at[0]] = 7
    cases.append(("Boolean 7", _resign(b), "Boolean start = 7"))
    b = bytearray(running)  # t_acc changed, the core still from the old one
    for i in t_acc_at:
        b[i] = t_acc_other[i]
    cases.append(("t_acc vs core", _resign(b), "does not match its parameters"))
    b = bytearray(running)
    b[HEADER:] = bytes(len(b) - HEADER)
    cases.append(("zero payload", _resign(b), "mode = 0"))
    b = bytearray(running)
    b[4] ^= 1
    cases.append(("version", bytes(b), "format version"))
    b = bytearray(running)
    b[20] ^= 1
    cases.append(("token", bytes(b), "another build"))
    b = bytearray(running)
    b[HEADER + 100] ^= 0xFF
    cases.append(("checksum", bytes(b), "checksum mismatch"))
    cases.append(("truncated", bytes(running[:-1]), "this FMU's states are"))
    cases.append(("magic", b"\0" * len(running), "magic word"))
    return cases


@pytest.mark.parametrize("version", [2, 3])
def test_crafted_states_are_refused_with_a_message(version, fmus, tmp_path):
    cases = _crafted_states(fmus[f"shaper{version}"], tmp_path)
    blobs = tmp_path / "blobs.json"
    blobs.write_text(json.dumps([(label, blob.hex()) for label, blob, _ in cases]))
    out = _isolated(f"""
        import json
        from fmpy.fmi1 import FMICallException
        from fmu_helpers import Driver
        d = Driver({str(fmus[f"shaper{version}"])!r}, {str(tmp_path / "d")!r})
        d.initialize({{"profile": 0}})
        got = {{}}
        for label, hexblob in json.load(open({str(blobs)!r})):
            n = len(d.log)
            try:
                d.deserialize(bytes.fromhex(hexblob))
                got[label] = "accepted"
            except FMICallException as exc:
                got[label] = " | ".join(m for _, m in d.log[n:]) or f"status {{exc.status}}"
        for k in range(10):  # still usable
            d.do_step(k * 1e-3, 1e-3)
        print(json.dumps(got))
    """)
    got = json.loads(out)
    for label, _, words in cases:
        assert words in got[label], (label, got[label])
        assert "Deserialize" in got[label] or "DeSerialize" in got[label]


def _core_offset(payload: bytes, params) -> int:
    """Where the C core (ztd_core, its params first) sits in a serialised payload."""
    from zts_fmu.blocks.core import _Params

    prefix = bytes(params)[: _Params.t_acc_mode.offset]
    at = payload.find(prefix, HEADER)
    assert at > 0 and payload.find(prefix, at + 1) < 0, "the core's parameters, once"
    return at


def _crafted_core_states(fmu, tmp_path):
    """(label, bytes, expected words): a running state with one field of the core off."""
    import ctypes

    from fmu_helpers import Driver
    from support import PAPER_SI

    from zts_fmu.blocks.core import CCore, _Core, _Params
    from zts_fmu.blocks.scheduling import TimeSchedule

    sched = TimeSchedule([0.0, 0.5, 1.0], [1.0, 1.2, 0.9])
    d = Driver(fmu, tmp_path / "sched")
    d.initialize({"n_schedule": 3, "schedule_s": [0.0, 0.5, 1.0] + [0.0] * 61,
                  "schedule_r": [1.0, 1.2, 0.9] + [0.0] * 61, "t_acc": 0.3})  # fmt: skip
    for k in range(400):
        d.do_step(k * H, H)
    st = d.get_state()
    running = bytearray(d.serialize(st))
    d.close()
    core = CCore(PAPER_SI, step=H, t_acc=0.3, move_duration=1.0, schedule=sched)
    at = _core_offset(bytes(running), core.params)

    def field(name):
        return at + getattr(_Core, name).offset

    def put(blob, offset, ctype, value):
        blob[offset : offset + ctypes.sizeof(ctype)] = bytes(ctype(value))

    p_at = at + _Core.p.offset
    cases = []
    b = bytearray(running)
    put(b, p_at + _Params.n_schedule.offset, ctypes.c_int, 2)
    cases.append(("n_schedule", _resign(b), "(field p.n_schedule)"))
    b = bytearray(running)
    put(b, p_at + _Params.schedule_r.offset + 8, ctypes.c_double, 1.3)
    cases.append(("schedule_r", _resign(b), "(field p.schedule_r[i])"))
    b = bytearray(running)
    put(b, field("sched_g"), ctypes.c_double, 5.0)
    cases.append(("sched_g", _resign(b), "(field sched_g[i])"))
    b = bytearray(running)
    put(b, field("kT_h"), ctypes.c_double, 1.0)
    cases.append(("kT_h", _resign(b), "(field kT_h)"))
    b = bytearray(running)
    put(b, field("r"), ctypes.c_double, 7.0)
    cases.append(("r", _resign(b), "schedule time scale r = 7"))
    b = bytearray(running)
    put(b, field("sched_j"), ctypes.c_int, 9)
    cases.append(("sched_j", _resign(b), "schedule piece sched_j = 9"))
    b = bytearray(running)
    put(b, field("n_done"), ctypes.c_int64, 10_000)
    cases.append(("n_done", _resign(b), "scheduled done step n_done = 10000"))
    b = bytearray(running)
    put(b, field("delay"), ctypes.c_double, 0.5)
    cases.append(("delay", _resign(b), "(field delay)"))
    b = bytearray(running)
    put(b, p_at + _Params.t_acc_mode.offset, ctypes.c_int, 1)
    cases.append(("t_acc_mode", _resign(b), "(field p.t_acc_mode)"))
    return cases


@pytest.mark.parametrize("version", [2, 3])
def test_crafted_schedule_and_delay_fields_are_refused_naming_the_field(version, fmus, tmp_path):
    cases = _crafted_core_states(fmus[f"shaper{version}"], tmp_path)
    blobs = tmp_path / "blobs.json"
    blobs.write_text(json.dumps([(label, blob.hex()) for label, blob, _ in cases]))
    out = _isolated(f"""
        import json
        from fmpy.fmi1 import FMICallException
        from fmu_helpers import Driver
        d = Driver({str(fmus[f"shaper{version}"])!r}, {str(tmp_path / "d")!r})
        d.initialize()
        got = {{}}
        for label, hexblob in json.load(open({str(blobs)!r})):
            n = len(d.log)
            try:
                d.deserialize(bytes.fromhex(hexblob))
                got[label] = "accepted"
            except FMICallException as exc:
                got[label] = " | ".join(m for _, m in d.log[n:]) or f"status {{exc.status}}"
        print(json.dumps(got))
    """)
    got = json.loads(out)
    for label, _, words in cases:
        assert words in got[label], (label, got[label])


@pytest.mark.parametrize("version", [2, 3])
def test_a_scheduled_state_after_its_move_resumes(version, fmus, tmp_path):
    # a pose schedule finds its done step while stepping: a state taken after the move
    # ended (n_done set) is valid, not a mismatch with a freshly initialised core
    from fmu_helpers import Driver

    d = Driver(fmus[f"shaper{version}"], tmp_path / "a")
    d.initialize({"n_schedule": 3, "schedule_s": [0.0, 0.5, 1.0] + [0.0] * 61,
                  "schedule_r": [1.0, 1.2, 0.9] + [0.0] * 61, "t_acc": 0.3})  # fmt: skip
    for k in range(1100):
        d.do_step(k * H, H)
    assert d.get_bool("done")
    st = d.get_state()
    blob = d.serialize(st)
    d.deserialize(blob)
    d.close()


def test_a_state_of_another_fmu_is_refused(fmus, tmp_path):
    from fmu_helpers import Driver

    p = Driver(fmus["plant2"], tmp_path / "p")
    p.initialize()
    blob = p.serialize(p.get_state())
    p.close()
    out = _isolated(f"""
        from fmpy.fmi1 import FMICallException
        from fmu_helpers import Driver
        d = Driver({str(fmus["shaper2"])!r}, {str(tmp_path / "s")!r})
        try:
            d.deserialize(bytes.fromhex({blob.hex()!r}))
        except FMICallException:
            print(d.messages())
    """)
    assert "this FMU's states are" in out or "another build" in out


# ---- (d) any communication step, exactly -------------------------------------------------
@pytest.mark.parametrize("version", [2, 3])
def test_uneven_steps_sample_the_grid_outputs(version, fmus, tmp_path):
    from fmu_helpers import Driver

    fine = Driver(fmus[f"shaper{version}"], tmp_path / "fine")
    fine.initialize()
    grid = []
    for k in range(1300):
        grid.append(fine.get_real(OUT))
        fine.do_step(k * H, H)
    fine.close()
    rng = np.random.default_rng(5)
    uneven = Driver(fmus[f"shaper{version}"], tmp_path / "uneven")
    uneven.initialize()
    t = 0.0
    while t < 1.25:
        n = int(np.floor(t / H + 1e-6))
        assert uneven.get_real(OUT) == grid[n], t  # y(t) = y_floor(t / h), bit for bit
        step = H * rng.choice([0.3, 0.5, 1.0, 1.5, 2.0, 2.7])
        uneven.do_step(t, step)
        t += step
    uneven.close()


@pytest.mark.parametrize("version", [2, 3])
def test_plant_with_feedthrough_under_uneven_steps_matches_numpy(version, tmp_path):
    rng = np.random.default_rng(11)
    A = np.array([[0.9, 0.1], [-0.2, 0.8]])
    B = np.array([[0.5], [1.0]])
    C = np.array([[1.0, -1.0]])
    D = np.array([[0.25]])  # feedthrough: the output follows the input on the grid
    path = build_lti_fmu(A, B, C, D, step=H, input_names=["u"], output_names=["y"],
                         fmi_version=version, out_dir=tmp_path)  # fmt: skip
    from fmu_helpers import Driver

    drv = Driver(path, tmp_path / "x")
    drv.initialize()
    # the rule of fmu_glue.h in numpy: grid index n with state x_n; when ahead, the model
    # took the step from t_(n-1) and the output is frozen at y_(n-1)
    x, n, ahead, frozen, t, worst = np.zeros(2), 0, False, 0.0, 0.0, 0.0
    for _ in range(400):
        u = float(rng.normal())
        drv.set("u", u)
        y_ref = frozen if ahead else float(C[0] @ x + D[0, 0] * u)
        (y,) = drv.get_real(["y"])
        worst = max(worst, abs(y - y_ref))
        step = H * float(rng.choice([0.4, 1.0, 1.5, 2.5]))
        drv.do_step(t, step)
        q_end = t / H + step / H
        target = max(int(np.ceil(q_end - 1e-6)), n)
        on_grid = abs(q_end - round(q_end)) <= 1e-6
        t += step
        if ahead and target == n and not on_grid:
            continue
        ahead = False
        while n < target:  # each grid step samples the input held since the last set
            if n == target - 1 and not on_grid:
                frozen, ahead = float(C[0] @ x + D[0, 0] * u), True
            x = A @ x + B[:, 0] * u
            n += 1
    drv.close()
    assert worst <= 1e-12, worst


@pytest.mark.parametrize("version", [2, 3])
def test_fmpy_simulates_with_an_output_interval_off_the_grid(version, fmus):
    res = fmpy.simulate_fmu(str(fmus[f"shaper{version}"]), stop_time=1.2,
                            output_interval=1.5e-3, fmi_call_logger=None)  # fmt: skip
    fine = fmpy.simulate_fmu(str(fmus[f"shaper{version}"]), stop_time=1.2,
                             output_interval=H, fmi_call_logger=None)  # fmt: skip
    idx = np.floor(res["time"] / H + 1e-6).astype(int)
    assert np.array_equal(res["s"], fine["s"][idx])


def test_libcosim_runs_the_shaper_at_an_uneven_step(fmus):
    # an independent importer at 1.5 ms against our fixed 1 ms grid (FMI 2.0)
    pytest.importorskip("libcosimpy")
    from cosim.engine.libcosim_ref import run_libcosim

    out = run_libcosim({"sh": str(fmus["shaper2"])}, [], 1.5e-3, 700, ["sh.s"])
    fine = fmpy.simulate_fmu(str(fmus["shaper2"]), stop_time=1.2, output_interval=H,
                             fmi_call_logger=None)  # fmt: skip
    t = np.asarray(out["t"])
    idx = np.floor(t / H + 1e-6).astype(int)
    err = np.max(np.abs(np.asarray(out["signals"]["sh.s"]) - fine["s"][idx]))
    assert err == 0.0, err


# ---- (f) amplitudes ----------------------------------------------------------------------
def _amps(scale):
    a = [0.3369 * scale, 0.4069 * scale, 0.2562 * scale]
    return a + [0.0] * 29


@pytest.mark.parametrize("version", [2, 3])
def test_amplitudes_near_one_are_normalised_with_a_warning(version, fmus, tmp_path):
    from fmpy.fmi1 import FMICallException
    from fmu_helpers import Driver

    typed = _amps(1.0004)  # hand-typed, off by 4e-4
    total = 0.0
    for a in typed[:3]:
        total += a  # the FMU's order of summation
    normalised = [a / total for a in typed[:3]] + [0.0] * 29
    runs = []
    for amps in (typed, normalised):
        d = Driver(fmus[f"shaper{version}"], tmp_path / str(len(runs)))
        d.enter_init()
        d.set("A", amps)
        if version == 2:
            status = int(d.slave.fmi2ExitInitializationMode(d.slave.component))
        else:
            status = int(d.slave.fmi3ExitInitializationMode(d.slave.component))
        run = []
        for k in range(1200):
            run.append(d.get_real(OUT))
            d.do_step(k * H, H)
        runs.append((status, d.messages(), run))
        d.close()
    (st_typed, log_typed, run_typed), (st_norm, log_norm, run_norm) = runs
    assert st_typed == 1 and st_norm == 0  # Warning, then OK
    assert f"sum to {total!r}, not 1: each is divided by the sum" in log_typed, log_typed
    assert log_norm == ""
    assert run_typed == run_norm  # bit for bit
    d = Driver(fmus[f"shaper{version}"], tmp_path / "far")
    d.enter_init()
    d.set("A", _amps(1.01))
    with pytest.raises(FMICallException):
        d.exit_init()
    assert "not 1: correct them (a sum within 0.001 of 1 is normalised), or divide each by" in (
        d.messages()
    )
    d.slave.freeInstance()


# ---- (2) the seeded fuzz of call sequences -----------------------------------------------
def _fuzz(fmu: Path, seed: int, work: Path, env=None, sequences=FUZZ_SEQUENCES) -> dict:
    proc = subprocess.run(
        [sys.executable, str(HERE / "fmu_fuzz.py"), str(fmu), "--seed", str(seed),
         "--sequences", str(sequences), "--work", str(work)],
        capture_output=True, text=True, timeout=600, check=False,
        env=dict(os.environ, PYTHONPATH=str(ROOT), **(env or {})),
    )  # fmt: skip
    assert proc.returncode == 0, f"exit {proc.returncode} (seed {seed}):\n{proc.stderr[-3000:]}"
    return json.loads(proc.stdout.splitlines()[-1])


@pytest.mark.parametrize("name", ["shaper2", "shaper3", "plant2", "plant3"])
def test_fuzzed_call_sequences_never_crash_and_always_say_why(name, fmus, tmp_path):
    res = _fuzz(fmus[name], seed=sum(map(ord, name)), work=tmp_path)
    counts = res["counts"]
    assert res["n_violations"] == 0, json.dumps(res["violations"][:3], indent=1)
    assert counts["sequences"] == FUZZ_SEQUENCES
    # the fuzz reached what it is for: illegal calls, refused and accepted crafted states
    assert counts["illegal"] > 0.1 * counts["calls"]
    assert counts["crafted_refused"] > 0 and counts["crafted_accepted"] > 0


def _asan_runtime() -> str | None:
    cc = find_c_compiler()
    lib = subprocess.run([cc, "-print-file-name=libasan.so"], capture_output=True, text=True,
                         check=False).stdout.strip()  # fmt: skip
    return lib if lib and os.path.isabs(lib) and os.path.exists(lib) else None


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_fuzz_under_address_sanitizer(version, fmus, tmp_path):
    runtime = _asan_runtime()
    if runtime is None:
        pytest.skip("the C compiler has no AddressSanitizer runtime (libasan)")
    fmu = fmus[f"shaper{version}"]
    stage = tmp_path / "fmu"
    zipfile.ZipFile(fmu).extractall(stage)
    plat = "linux64" if version == 2 else "x86_64-linux"
    lib = stage / "binaries" / plat / "ztd_shaper.so"
    src = stage / "sources"
    subprocess.run(
        [find_c_compiler(), "-std=c99", "-Wall", "-Wextra", "-Werror", "-g", "-O1", "-fPIC",
         "-shared", "-fsanitize=address,undefined", "-fno-sanitize-recover=undefined",
         "-fno-omit-frame-pointer", f"-I{src}", *map(str, sorted(src.glob("*.c"))),
         "-o", str(lib), "-lm"],
        check=True, capture_output=True,
    )  # fmt: skip
    asan_fmu = tmp_path / f"asan-fmi{version}.fmu"
    shutil.make_archive(str(asan_fmu.with_suffix("")), "zip", stage)
    asan_fmu.with_suffix(".zip").rename(asan_fmu)
    ubsan = subprocess.run([find_c_compiler(), "-print-file-name=libubsan.so"],
                           capture_output=True, text=True, check=False).stdout.strip()  # fmt: skip
    env = {
        "LD_PRELOAD": " ".join(p for p in (runtime, ubsan) if os.path.isabs(p)),
        # Python's own allocations are not ours to judge: leaks off, errors abort
        "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1",
        "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1",
    }
    res = _fuzz(asan_fmu, seed=100 + version, work=tmp_path / "w", env=env, sequences=60)
    assert res["n_violations"] == 0, json.dumps(res["violations"][:3], indent=1)
    assert res["counts"]["calls"] > 2000


# ---- content, not only the checksum: 200 crafted states with valid sums ------------------
CRAFTED = cases(200)


def _crafted_content(blob: bytes, count: int, seed: int) -> list[bytes]:
    """``count`` states with one to three 8-byte words of the payload replaced (a huge, a
    tiny, a non-finite or a random double, or random bytes) and the checksum recomputed."""
    import random

    rng = random.Random(seed)
    out = []
    words = (len(blob) - HEADER) // 8
    for _ in range(count):
        b = bytearray(blob)
        for _ in range(rng.randint(1, 3)):
            at = HEADER + 8 * rng.randrange(words)
            kind = rng.randrange(5)
            if kind == 0:
                x = rng.choice([-1, 1]) * 10.0 ** rng.uniform(2, 300)
            elif kind == 1:
                x = rng.uniform(-20, 20)
            elif kind == 2:
                x = rng.choice([float("nan"), float("inf"), -float("inf")])
            if kind <= 2:
                b[at : at + 8] = struct.pack("=d", x)
            elif kind == 3:
                b[at : at + 8] = bytes(rng.randrange(256) for _ in range(8))
            else:
                b[at + rng.randrange(8)] ^= 1 << rng.randrange(8)
        out.append(_resign(b))
    return out


_CONTENT_CHILD = """
    import json, math
    from fmpy.fmi1 import FMICallException
    from fmu_helpers import Driver
    cfg = json.load(open({cfg!r}))
    d = Driver(cfg["fmu"], cfg["dir"])
    d.initialize(cfg["init"])
    outs, bound = cfg["outputs"], cfg["bounds"]
    report = {{"accepted": 0, "refused": 0, "bad": [], "unnamed": []}}
    for k, hexblob in enumerate(cfg["blobs"]):
        n = len(d.log)
        try:
            st = d.deserialize(bytes.fromhex(hexblob))
        except FMICallException:
            report["refused"] += 1
            text = " | ".join(m for _, m in d.log[n:])
            if not any(w in text for w in ("field", "mode", "flag", " = ", "checksum")):
                report["unnamed"].append(text)
            continue
        report["accepted"] += 1
        d.set_state(st)
        d.free_state(st)
        t = cfg["t"]
        for step in range(cfg["steps"]):
            ys = d.get_real(outs)
            for name, y, (lo, hi) in zip(outs, ys, bound):
                if not (math.isfinite(y) and lo <= y <= hi):
                    report["bad"].append((k, step, name, y))
            if d.do_step_status(t, cfg["h"]) > 1:
                report["step_errors"] = report.get("step_errors", 0) + 1
                d.slave.reset()  # the instance is in error: back to a fresh one
                d.initialize(cfg["init"])
                break
            t += cfg["h"]
    print(json.dumps(report))
"""


def _content_report(fmu, tmp_path, init, outputs, bounds, drive, steps=50):
    from fmu_helpers import Driver

    d = Driver(fmu, tmp_path / "src")
    d.initialize(init)
    t = drive(d)
    st = d.get_state()
    blob = d.serialize(st)
    d.close()
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({
        "fmu": str(fmu), "dir": str(tmp_path / "dst"), "init": init, "outputs": outputs,
        "bounds": bounds, "t": t, "h": H, "steps": steps,
        "blobs": [b.hex() for b in _crafted_content(blob, CRAFTED, 7)],
    }))  # fmt: skip
    return json.loads(_isolated(_CONTENT_CHILD.format(cfg=str(cfg)), timeout=600))


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_crafted_plant_states_never_give_outputs_outside_the_physical_range(version, fmus,
                                                                           tmp_path):  # fmt: skip
    from modelica_like_models.plant_fmu import PORT_BOUNDS, move_inputs

    md = fmpy.read_model_description(str(fmus[f"plant{version}"]))
    ins = [v.name for v in md.modelVariables if v.causality == "input"]
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    u = move_inputs(300, H)

    def drive(d):
        for k in range(300):
            for name, value in zip(ins, u[k], strict=True):
                d.set(name, float(value))
            d.do_step(k * H, H)
        return 300 * H

    rep = _content_report(fmus[f"plant{version}"], tmp_path, {}, outs,
                          [(-PORT_BOUNDS[o.partition("_")[2]], PORT_BOUNDS[o.partition("_")[2]])
                           for o in outs], drive)  # fmt: skip
    assert rep["accepted"] + rep["refused"] == CRAFTED
    assert rep["bad"] == [], rep["bad"][:5]  # 0 of 200 give outputs outside the range
    assert rep["unnamed"] == [], rep["unnamed"][:3]
    assert rep["refused"] > CRAFTED // 4 and rep["accepted"] > 0  # both kinds were made


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_crafted_shaper_states_keep_s_inside_its_range(version, fmus, tmp_path):
    """The external planner: a state taken mid-move, its planner samples and slopes crafted;
    s stays in [s_0 - 1e-9, 1 + 1e-9] (s_0 = 0 here) for 50 steps after any accepted one."""
    from zts_fmu.motion.profiles import QuinticProfile

    prof = QuinticProfile(1.0)

    def drive(d):
        for k in range(400):
            tau = d.get_real(["tau_request"])[0]
            s, s_dot, _ = prof.eval(tau)
            d.set("s_planner", float(s))
            d.set("s_dot_planner", float(s_dot))
            d.do_step(k * H, H)
        return 400 * H

    rep = _content_report(fmus[f"shaper{version}"], tmp_path, {"profile": 0}, ["s"],
                          [(-1e-9, 1.0 + 1e-9)], drive)  # fmt: skip
    assert rep["accepted"] + rep["refused"] == CRAFTED
    assert rep["bad"] == [], rep["bad"][:5]
    assert rep["unnamed"] == [], rep["unnamed"][:3]
    # the core is ~70 kB, most of it ring-buffer slots past the move's window: fewer hits
    assert rep["refused"] >= 10 and rep["accepted"] > 0  # both kinds were made
