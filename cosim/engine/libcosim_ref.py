"""An independent importer for cross-checks and benchmarks: libcosim (through libcosimpy).

libcosim runs FMI 2.0 co-simulation FMUs with a fixed-step Jacobi scheme: every slave
steps from t_n to t_{n+1} with its inputs held, then each connection copies the output
the source slave reported after its step into the destination's input for the next step.
An output that an FMU computes from its own inputs (a feedthrough output) therefore
reaches its destination one step later than under a Gauss-Seidel master; an output that
depends on the state only arrives at the same time under both.

It runs in a child process pinned to one CPU: on a two-core machine libcosim's worker
threads otherwise compete and run 10-30x slower, and a slave it cannot load can take the
process down (the slave pointer is checked before use, the child keeps the caller safe).

    python -m cosim.engine.libcosim_ref < request.json > result.json
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

from zts_fmu.errors import ZtsError

__all__ = ["LibcosimError", "run_libcosim", "run_libcosim_ssp", "main"]

_MARKER = "\n@@zts-libcosim-result@@"  # libcosim's own log lines share stdout


class LibcosimError(ZtsError, RuntimeError):
    """libcosim could not load a slave, connect a variable or run; names what failed."""


def run_libcosim(
    slaves: dict[str, str],
    connections: list[tuple[str, str]],
    h: float,
    n_steps: int,
    record: list[str],
    *,
    cpu: int = 0,
    initial: dict[str, float] | None = None,
    timing_only: bool = False,
    timeout_s: float = 120.0,
) -> dict:
    """Run FMUs under libcosim in a pinned child process.

    Parameters
    ----------
    slaves : instance name -> FMI 2.0 .fmu path
    connections : ("src.var", "dst.var") pairs of Real variables
    h : float > 0, step [s] (libcosim counts integer nanoseconds)
    n_steps : int >= 1
    record : "instance.var" Real variables read after every step (and at t_0)
    cpu : int, the CPU to pin to
    initial : "instance.var" -> start value overrides
    timing_only : bool, no recording: one simulate_until, report the wall time

    Returns
    -------
    dict: "t" (list [s]), "signals" ({"instance.var": list}), "wall_s", "per_step_us"
    """
    req = {
        "slaves": slaves,
        "connections": connections,
        "h_ns": int(round(h * 1e9)),
        "n_steps": int(n_steps),
        "record": record,
        "cpu": int(cpu),
        "initial": initial or {},
        "timing_only": bool(timing_only),
    }
    return _run_child(req, timeout_s)


def run_libcosim_ssp(
    ssp: str,
    h: float,
    n_steps: int,
    record: list[str],
    *,
    cpu: int = 0,
    timeout_s: float = 120.0,
) -> dict:
    """Run an SSP archive under libcosim (its own SSP loader) in a pinned child process.

    libcosim reads the system, its connections (with linear transformations) and the
    parameter bindings itself; ``record`` names "component.variable" Real variables, read
    after every step. Returns the dict of ``run_libcosim``.
    """
    req = {
        "ssp": os.path.abspath(ssp),
        "h_ns": int(round(h * 1e9)),
        "n_steps": int(n_steps),
        "record": record,
        "cpu": int(cpu),
        "timing_only": False,
    }
    return _run_child(req, timeout_s)


def _run_child(req: dict, timeout_s: float) -> dict:
    proc = subprocess.run(
        [sys.executable, "-m", "cosim.engine.libcosim_ref"],
        input=json.dumps(req),
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )
    if proc.returncode != 0:
        tail = (proc.stderr or "").strip().splitlines()[-3:]
        raise LibcosimError(
            f"libcosim child exited with status {proc.returncode}: " + " | ".join(tail)
        )
    marker = proc.stdout.rfind(_MARKER)
    if marker < 0:
        raise LibcosimError("libcosim child printed no result: " + proc.stdout[-300:])
    out = json.loads(proc.stdout[marker + len(_MARKER) :])
    if "error" in out:
        raise LibcosimError(out["error"])
    return out


def _child(req: dict) -> dict:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {req["cpu"]})
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    index: dict[str, int] = {}
    refs: dict[str, dict[str, int]] = {}
    keep = []
    if "ssp" in req:
        try:
            ex = CosimExecution.from_ssp_file(req["ssp"], step_size=req["h_ns"])
        except AssertionError as exc:  # libcosimpy asserts on a null execution pointer
            return {"error": f"libcosim could not load SSP {req['ssp']!r}: {exc}"}
        if ex.num_slaves() < 1:
            return {"error": f"libcosim loaded no slave from SSP {req['ssp']!r}"}
        for info in ex.slave_infos():
            name = info.name.decode()
            index[name] = info.index
            refs[name] = {v.name.decode(): v.reference for v in ex.slave_variables(info.index)}
        req["connections"], req["initial"], req["slaves"] = [], {}, {}
    else:
        ex = CosimExecution.from_step_size(req["h_ns"])
    for name, path in req["slaves"].items():
        slave = CosimLocalSlave(fmu_path=os.path.abspath(path), instance_name=name)
        if not slave.ptr():  # libcosim crashes on a slave it could not load
            return {"error": f"libcosim could not load FMU {path!r} for slave {name!r}"}
        keep.append(slave)
        idx = ex.add_local_slave(slave)
        if idx < 0:
            return {"error": f"libcosim refused slave {name!r} ({path!r})"}
        index[name] = idx
        refs[name] = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}

    def ref(qual: str) -> tuple[int, int]:
        inst, var = qual.split(".", 1)
        if inst not in index:
            raise KeyError(f"no slave {inst!r}")
        if var not in refs[inst]:
            raise KeyError(f"slave {inst!r} has no variable {var!r}")
        return index[inst], refs[inst][var]

    try:
        for src, dst in req["connections"]:
            si, sv = ref(src)
            di, dv = ref(dst)
            if ex.connect_real_variables(si, sv, di, dv) < 0:
                return {"error": f"libcosim could not connect {src} -> {dst}"}
        for qual, value in req["initial"].items():
            i, v = ref(qual)
            ex.real_initial_value(i, v, float(value))
        rec = [ref(q) for q in req["record"]]
    except KeyError as exc:
        return {"error": f"libcosim wiring: {exc.args[0]}"}
    n = req["n_steps"]
    h_ns = req["h_ns"]
    if req["timing_only"]:
        t0 = time.perf_counter()
        ok = ex.simulate_until(n * h_ns)
        wall = time.perf_counter() - t0
        if not ok:
            return {"error": "libcosim simulate_until failed"}
        return {"t": [], "signals": {}, "wall_s": wall, "per_step_us": wall / n * 1e6}
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    _ = CosimVariableType  # the last-value observer needs no per-variable set-up
    series: dict[str, list[float]] = {q: [] for q in req["record"]}
    times: list[float] = []
    t0 = time.perf_counter()
    # libcosim initialises the slaves inside its first step, so the rows are the values
    # after steps 1 .. n, at t_1 .. t_n
    for k in range(1, n + 1):
        if not ex.step(1):
            return {"error": f"libcosim step {k} failed", "t": times, "signals": series}
        for q, (i, v) in zip(req["record"], rec, strict=True):
            series[q].append(obs.last_real_values(i, [v])[0])
        times.append(k * h_ns * 1e-9)
    wall = time.perf_counter() - t0
    return {"t": times, "signals": series, "wall_s": wall, "per_step_us": wall / max(n, 1) * 1e6}


def main() -> int:
    """Child entry point: a JSON request on stdin, a JSON result on stdout."""
    req = json.loads(sys.stdin.read())
    result = _child(req)
    sys.stdout.flush()
    sys.stdout.write(_MARKER + json.dumps(result) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
