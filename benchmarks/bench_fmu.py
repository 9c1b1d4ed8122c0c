"""Benchmark: the shaper FMU through fmpy beside a trivial FMU built the same way, and the
C core step through a small C driver.

    python benchmarks/bench_fmu.py [--steps N] [--repeats R]

Prints medians over R repeats, side by side:
- per-step cost of an fmpy FMU2Slave hand loop (doStep + getReal of s, s_dot, s_ddot) over
  the shaper FMU and over the pass-through FMU (same glue, flags and ports), and their
  ratio (target: shaper <= 1.2 x pass-through); the same for FMU3Slave;
- the same over libcosim (FMI 2, pinned to one CPU, 5 runs), when libcosimpy is there;
- the C core's ztd_step in each form (target: <= 100 ns).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import fmpy
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from zts_fmu.fmu import build_passthrough_fmu, build_shaper_fmu
from zts_fmu.toolchain import C_FLAGS, C_SOURCE_DIR, find_c_compiler

H = 1e-3


class Loop:
    """One FMU loaded once; ``time(steps)`` runs a fresh instance and returns s per step."""

    def __init__(self, path: Path, unzip: Path) -> None:
        md = fmpy.read_model_description(str(path))
        self.version = int(md.fmiVersion[0])
        vr = {v.name: v.valueReference for v in md.modelVariables}
        self.outs = [vr["s"], vr["s_dot"], vr["s_ddot"]]
        d = fmpy.extract(str(path), unzipdir=unzip)
        cls = FMU2Slave if self.version == 2 else FMU3Slave
        self.fmu = cls(
            guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier
        )

    def time(self, steps: int) -> float:
        fmu = self.fmu
        fmu.instantiate()
        if self.version == 2:
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            get = fmu.getReal
        else:
            fmu.enterInitializationMode(startTime=0.0)
            get = fmu.getFloat64
        fmu.exitInitializationMode()
        step, outs = fmu.doStep, self.outs
        t0 = time.perf_counter()
        for k in range(steps):
            step(k * H, H)
            get(outs)
        dt = (time.perf_counter() - t0) / steps
        fmu.terminate()
        if self.version == 2:
            fmu.fmi2FreeInstance(fmu.component)
        else:
            fmu.fmi3FreeInstance(fmu.component)
        return dt

    def close(self) -> None:
        self.fmu.freeLibrary()


# libcosim in a child process pinned to one CPU (it spins otherwise); prints s per step.
LIBCOSIM_TIMING = r"""
import os, sys, time
os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimSlave import CosimLocalSlave
log_output_level(CosimLogLevel.ERROR)
path, steps = sys.argv[1], int(sys.argv[2])
ex = CosimExecution.from_step_size(1_000_000)
slave = CosimLocalSlave(fmu_path=path, instance_name="x")
if not slave.ptr() or ex.add_local_slave(slave) < 0:
    sys.exit(3)
ex.step(10)
t0 = time.perf_counter()
ex.step(steps)
print((time.perf_counter() - t0) / steps)
"""


def libcosim_step(path: Path, steps: int) -> float | None:
    """Seconds per step of libcosim over one FMI 2 FMU, or None without libcosimpy."""
    import sys

    proc = subprocess.run(
        [sys.executable, "-c", LIBCOSIM_TIMING, str(path), str(steps)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    if proc.returncode != 0:
        return None
    return float(proc.stdout.strip().splitlines()[-1])


def core_step(tmp: Path, steps: int, repeats: int) -> dict[str, float]:
    """Median ns per ztd_step from the C driver, per form."""
    exe = tmp / "bench_core"
    src = Path(__file__).with_name("c") / "bench_core.c"
    flags = [f for f in C_FLAGS if f not in ("-shared", "-fPIC")]
    subprocess.run(
        [find_c_compiler(), *flags, f"-I{C_SOURCE_DIR}", "-o", str(exe), str(src),
         str(C_SOURCE_DIR / "ztd_core.c"), "-lm"],
        check=True,
    )  # fmt: skip
    out = subprocess.run(
        [str(exe), str(steps), str(repeats)], capture_output=True, text=True, check=True
    ).stdout
    return {line.split()[0]: float(line.split()[1]) for line in out.splitlines()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000, help="FMU steps per repeat (5000)")
    ap.add_argument("--repeats", type=int, default=41, help="repeats, median reported (41)")
    ap.add_argument("--core-steps", type=int, default=2_000_000, help="C core steps (2e6)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="zts-bench-") as tmp_name:
        tmp = Path(tmp_name)
        print(f"{'importer':<22}{'shaper [us/step]':>18}{'pass-through':>16}{'ratio':>8}")
        for version in (2, 3):
            ours = build_shaper_fmu(fmi_version=version, out_dir=tmp / "fmus").path
            trivial = build_passthrough_fmu(fmi_version=version, out_dir=tmp / "fmus").path
            # short runs, interleaved, so that the load of a shared machine hits both alike
            la, lb = Loop(ours, tmp / f"a{version}"), Loop(trivial, tmp / f"b{version}")
            a, b = [], []
            for _ in range(args.repeats):
                a.append(la.time(args.steps))
                b.append(lb.time(args.steps))
            la.close()
            lb.close()
            ma, mb = statistics.median(a) * 1e6, statistics.median(b) * 1e6
            name = f"fmpy FMU{version}Slave loop"
            print(f"{name:<22}{ma:>18.3f}{mb:>16.3f}{ma / mb:>8.3f}")
            if version == 2:
                a, b = [], []
                for _ in range(5):
                    a.append(libcosim_step(ours, 10 * args.steps))
                    b.append(libcosim_step(trivial, 10 * args.steps))
                if None not in a + b:
                    ma, mb = statistics.median(a) * 1e6, statistics.median(b) * 1e6
                    name = "libcosim (1 CPU)"
                    print(f"{name:<22}{ma:>18.3f}{mb:>16.3f}{ma / mb:>8.3f}")
        print()
        print(f"{'C core ztd_step':<22}{'median [ns/step]':>18}")
        for form, ns in core_step(tmp, args.core_steps, min(args.repeats, 15)).items():
            print(f"{form:<22}{ns:>18.2f}")


if __name__ == "__main__":
    main()
