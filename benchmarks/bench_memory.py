"""Peak memory of `zts run` against simulated duration, with and without CAN.

Runs the ztd variant alone (no program) for each duration, with the figures unless
``--no-plots``, samples the resident memory of the command and every process it starts
every 0.2 s, and prints per duration the median over ``--repeats`` runs of the peak of the
largest process and of the whole tree, the wall time and the load average before the
runs (the machine may be shared: say so with the figures), then the growth per simulated
second between the shortest and the longest duration. Every run streams its traces to
disk (cosim.engine.traces); the MCAP file's size is printed too.

    python benchmarks/bench_memory.py [--durations 60 300 600] [--can-durations 5 60 300]
        [--repeats 3] [--no-plots]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import psutil

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def peak_rss(scenario_text: str, folder: str, plots: bool) -> tuple[float, float, float, float]:
    """(largest process [MB], whole tree [MB], wall [s], MCAP [MB]) of one `zts run`."""
    sc = os.path.join(folder, f"s{time.monotonic_ns()}.toml")
    with open(sc, "w") as f:
        f.write(scenario_text)
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = sc[:-5]
    cmd = [sys.executable, "-m", "cosim", "run", sc, "--out", out]
    if not plots:
        cmd.append("--no-plots")
    t0 = time.perf_counter()
    proc = psutil.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    single = tree = 0
    while proc.poll() is None:
        try:
            rss = [p.memory_info().rss for p in (proc, *proc.children(recursive=True))]
        except psutil.Error:
            continue
        single, tree = max(single, max(rss)), max(tree, sum(rss))
        time.sleep(0.2)
    if proc.returncode != 0:
        raise SystemExit(f"zts run failed on:\n{scenario_text}")
    wall = time.perf_counter() - t0
    mcap = os.path.getsize(os.path.join(out, "run.mcap")) / 1e6
    for name in os.listdir(out):  # keep the disk free between runs
        os.remove(os.path.join(out, name))
    return single / 1e6, tree / 1e6, wall, mcap


def scenario(duration: float, can: bool) -> str:
    return (
        f'[scenario]\nduration = {duration}\nvariants = ["ztd"]\n[program]\nrun = false\n'
        f"[can]\nenabled = {'true' if can else 'false'}\n"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", type=float, nargs="+", default=[60.0, 300.0, 600.0])
    ap.add_argument("--can-durations", type=float, nargs="+", default=[5.0, 60.0, 300.0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-plots", action="store_true", help="skip the figures")
    args = ap.parse_args()
    plots = not args.no_plots
    print(
        "zts run, ztd variant alone"
        + (", with figures" if plots else ", no figures")
        + f": median of {args.repeats} (largest process / tree, wall, MCAP size)"
    )
    with tempfile.TemporaryDirectory() as folder:
        for can, durations in ((False, args.durations), (True, args.can_durations)):
            rows = []
            for d in durations:
                load = os.getloadavg()[0]
                got = [peak_rss(scenario(d, can), folder, plots) for _ in range(args.repeats)]
                single, tree, wall, mcap = (statistics.median(x) for x in zip(*got, strict=True))
                rows.append((d, single))
                print(
                    f"  CAN {'on ' if can else 'off'} {d:7.1f} s simulated: {single:6.0f} MB "
                    f"/ {tree:6.0f} MB, {wall:6.0f} s wall, MCAP {mcap:7.1f} MB "
                    f"(load {load:.1f}; peaks {', '.join(f'{g[0]:.0f}' for g in got)} MB)",
                    flush=True,
                )
            (d0, m0), (d1, m1) = rows[0], rows[-1]
            if d1 > d0:
                print(f"  CAN {'on ' if can else 'off'} growth: {(m1 - m0) / (d1 - d0):.3f} MB/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
