"""Per-step cost of two connected FMUs: our master, fmpy's hand-written loop, libcosim.

The same FMUs (the paper's shaper FMU -> the one-axis plant FMU, FMI 2.0, 1 ms steps)
under three importers, side by side in one run:

- ours: cosim.engine.master.Master over two cosim.engine.fmu_block.FmuBlock (Gauss-Seidel), with and
  without recording two signals, and under Jacobi;
- fmpy loop: the FMU2Slave hand loop people write (setReal, doStep, getReal per FMU);
- libcosim: libcosimpy's execution, one simulate_until, in a child pinned to one CPU.

With --ssp also an exported scenario (shaper, joint map, six-axis plant FMUs) under our
master (Master.from_ssp), fmpy's simulate_ssp and libcosim's SSP loader.
Prints the median over repeats of the cost per step [us].

    python benchmarks/bench_master.py [--steps N] [--repeats R] [--ssp]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from cosim_fmus import H, build_test_fmus  # noqa: E402

from cosim.engine.fmu_block import FmuBlock  # noqa: E402
from cosim.engine.libcosim_ref import run_libcosim  # noqa: E402
from cosim.engine.master import GAUSS_SEIDEL, JACOBI, Master  # noqa: E402


def ours(fmus, n, record: bool, scheme: str = GAUSS_SEIDEL) -> float:
    m = Master(H, scheme=scheme)
    m.add(FmuBlock(fmus["shaper2"], "shaper"))
    m.add(FmuBlock(fmus["plant2"], "plant"))
    m.connect("shaper.s", "plant.q_ref")
    if record:
        m.record("shaper.s", "plant.q_link")
    res = m.run(n)
    assert res.ok
    for b in m.blocks.values():
        b.close()
    return res.wall_s / n * 1e6


def fmpy_loop(fmus, n) -> float:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    slaves = []
    for key in ("shaper2", "plant2"):
        md = read_model_description(fmus[key])
        unzip = extract(fmus[key])
        s = FMU2Slave(
            guid=md.guid,
            unzipDirectory=unzip,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=key,
        )
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        vrs = {v.name: v.valueReference for v in md.modelVariables}
        slaves.append((s, vrs))
    (sh, shv), (pl, plv) = slaves
    vs, vq = [shv["s"]], [plv["q_ref"]]
    t0 = time.perf_counter()
    t = 0.0
    for k in range(n):
        s_val = sh.getReal(vs)
        pl.setReal(vq, s_val)
        sh.doStep(t, H)
        pl.doStep(t, H)
        t = (k + 1) * H
    wall = time.perf_counter() - t0
    for s, _ in slaves:
        s.terminate()
        s.freeInstance()
    return wall / n * 1e6


def libcosim(fmus, n) -> float:
    out = run_libcosim(
        {"shaper": str(fmus["shaper2"]), "plant": str(fmus["plant2"])},
        [("shaper.s", "plant.q_ref")],
        H,
        n,
        [],
        cpu=0,
        timing_only=True,
    )
    return out["per_step_us"]


def ssp_rows(tmp: Path, n: int) -> dict:
    """An exported scenario (shaper, joint map, 6-axis plant) under the three SSP runners."""
    from fmpy.ssp.simulation import simulate_ssp

    from cosim.engine.libcosim_ref import run_libcosim_ssp
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.ssp_export import export_ssp

    sc_path = tmp / "linear.toml"
    sc_path.write_text(f'[scenario]\nduration = {n * H!r}\n[plant]\nkind = "linear"\n')
    ssp = tmp / "scenario.ssp"
    export_ssp(load_scenario(sc_path), ssp)
    rec = [f"plant.j{j}_q_link" for j in range(1, 7)]

    def ours_ssp() -> float:
        with Master.from_ssp(ssp) as m:
            m.compile()
            t0 = time.perf_counter()
            m.loop(n)
            return (time.perf_counter() - t0) / n * 1e6

    def fmpy_ssp() -> float:
        t0 = time.perf_counter()  # includes fmpy's extraction and instantiation
        simulate_ssp(str(ssp), stop_time=n * H, step_size=H)
        return (time.perf_counter() - t0) / n * 1e6

    def libcosim_ssp() -> float:
        return run_libcosim_ssp(str(ssp), H, n, rec)["per_step_us"]

    return {
        "SSP: ours (Master.from_ssp, GS)": ours_ssp,
        "SSP: fmpy simulate_ssp (Jacobi)": fmpy_ssp,
        "SSP: libcosim from_ssp_file, 6 rec.": libcosim_ssp,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument(
        "--ssp", action="store_true",
        help="also the exported-scenario SSP under our master, fmpy and libcosim",
    )  # fmt: skip
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {1 % (os.cpu_count() or 1)})  # keep off libcosim's CPU
    with tempfile.TemporaryDirectory() as tmp:
        fmus = build_test_fmus(Path(tmp))
        rows = {
            "ours (Gauss-Seidel, no recording)": lambda: ours(fmus, args.steps, False),
            "ours (Gauss-Seidel, 2 recorded)": lambda: ours(fmus, args.steps, True),
            "ours (Jacobi, 2 recorded)": lambda: ours(fmus, args.steps, True, JACOBI),
            "fmpy FMU2Slave hand loop": lambda: fmpy_loop(fmus, args.steps),
            "libcosim (libcosimpy, one CPU)": lambda: libcosim(fmus, args.steps),
        }
        print(f"two FMUs (shaper -> plant), {args.steps} steps of {H * 1e3:g} ms, "
              f"median of {args.repeats}")  # fmt: skip
        if args.ssp:
            rows.update(ssp_rows(Path(tmp), args.steps))
        for name, fn in rows.items():
            times = [fn() for _ in range(args.repeats)]
            print(f"  {name:<36} {statistics.median(times):7.2f} us/step  "
                  f"(min {min(times):.2f}, max {max(times):.2f})")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
