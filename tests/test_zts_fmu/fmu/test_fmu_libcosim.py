"""The FMI 2.0 shaper FMU run by an independent importer, libcosim (through libcosimpy).

libcosim runs in a subprocess pinned to one CPU (on a 2-core machine its worker threads
otherwise spin against the test process), with time in integer nanoseconds. Wiring::

    libcosim fixed-step execution (h = 1 ms) -> [ztd_shaper FMU] -> last-value observer

The outputs after step k (t = k h) must equal fmpy's FMU2Slave loop and the Python block
(segment form) at step k to 1e-12 on the built-in quintic move with the paper's shaper.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from fmu_helpers import Driver
from support import PAPER_SI as SI

from zts_fmu.blocks.block import ZeroDelayShaper
from zts_fmu.motion.profiles import QuinticProfile

pytest.importorskip("libcosimpy")

H_NS = 1_000_000  # libcosim step [ns]
H = H_NS * 1e-9
N_STEPS = 1100
TOL = 1e-12

# Runs in the child process: argv = fmu path, steps, value references of s, s_dot, s_ddot,
# done. Prints one JSON object.
LIBCOSIM_RUN = r"""
import json, os, sys
cpus = sorted(os.sched_getaffinity(0))
os.sched_setaffinity(0, {cpus[0]})  # libcosim must be pinned on small machines
from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

log_output_level(CosimLogLevel.ERROR)
path, steps, h_ns = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
vr_real = [int(x) for x in sys.argv[4].split(",")]
vr_done = int(sys.argv[5])
execution = CosimExecution.from_step_size(h_ns)
slave = CosimLocalSlave(fmu_path=path, instance_name="shaper")
if not slave.ptr():  # libcosim crashes when a slave it could not load is added
    print(json.dumps({"loaded": False}))
    sys.exit(0)
index = execution.add_local_slave(slave)
if index < 0:
    print(json.dumps({"loaded": False}))
    sys.exit(0)
observer = CosimObserver.create_last_value()
execution.add_observer(observer)
rows, done, times = [], [], []
for _ in range(steps):
    if not execution.step(1):
        print(json.dumps({"loaded": True, "error": "step failed", "rows": rows}))
        sys.exit(0)
    rows.append(observer.last_real_values(index, vr_real))
    done.append(bool(observer.last_boolean_values(index, [vr_done])[0]))
    times.append(execution.status().current_time)
print(json.dumps({"loaded": True, "rows": rows, "done": done, "times_ns": times}))
"""


def _run_libcosim(path, vr, steps=N_STEPS):
    reals = ",".join(str(vr[n]) for n in ("s", "s_dot", "s_ddot"))
    proc = subprocess.run(
        [sys.executable, "-c", LIBCOSIM_RUN, str(path), str(steps), str(H_NS), reals,
         str(vr["done"])],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def libcosim_result(shaper_fmus):
    vr = {v["name"]: v["value_reference"] for v in shaper_fmus[2].variables}
    return _run_libcosim(shaper_fmus[2].path, vr)


def test_libcosim_runs_the_fmi2_fmu(libcosim_result):
    res = libcosim_result
    assert res["loaded"] and "error" not in res
    assert len(res["rows"]) == N_STEPS
    # integer nanoseconds: step k ends at exactly k * 1e6 ns
    assert res["times_ns"] == [k * H_NS for k in range(1, N_STEPS + 1)]


def test_libcosim_matches_fmpy_and_block(libcosim_result, shaper_fmus, tmp_path):
    lc = np.array(libcosim_result["rows"])  # rows at t = k h, k = 1 .. N
    drv = Driver(shaper_fmus[2].path, tmp_path)
    drv.initialize()
    fm = np.empty((N_STEPS, 3))
    for k in range(N_STEPS):
        drv.do_step(k * H, H)
        fm[k] = drv.get_real(["s", "s_dot", "s_ddot"])
    drv.close()
    blk = ZeroDelayShaper(SI, H, 0.2)
    blk.load(QuinticProfile(1.0))
    py = np.empty((N_STEPS + 1, 4))
    for k in range(N_STEPS + 1):
        blk.advance()
        py[k] = (blk.s, blk.sd, blk.sdd, blk.done)
    py = py[1:]
    peak = float(np.abs(py[:, 2]).max())
    for col, name, tol in ((0, "s", TOL), (1, "s_dot", TOL), (2, "s_ddot", TOL * peak)):
        err_fm = float(np.abs(lc[:, col] - fm[:, col]).max())
        err_py = float(np.abs(lc[:, col] - py[:, col]).max())
        assert err_fm <= tol, f"{name}: libcosim vs fmpy {err_fm:.3e}"
        assert err_py <= tol, f"{name}: libcosim vs block {err_py:.3e}"
    assert np.array_equal(np.array(libcosim_result["done"]), py[:, 3].astype(bool))


def test_libcosim_refuses_an_fmu_it_cannot_load(shaper_fmus):
    # libcosim reads FMI 2.0 only: the FMI 3.0 FMU gives no slave, and the check keeps the
    # process alive instead of crashing in add_local_slave
    vr = {v["name"]: v["value_reference"] for v in shaper_fmus[3].variables}
    res = _run_libcosim(shaper_fmus[3].path, vr, steps=1)
    assert res == {"loaded": False}
