"""canopen's own CiA 402 master (``BaseNode402``, its SYNC producer and periodic RPDO)
against our drives, under load: the interop test's run (tests/test_hil_mock/test_rack.py,
``basenode402_streams_csp``) repeated, with busy loops beside it; how many pass, the load
average, and for a failure its first lines (the test's failures carry the last frames).

The issue this answers: before CSP by time the test failed in 20 of 20 runs with two busy
loops beside it (node 2's demand at 79,654,332 counts against a target of 2000).

Run: python benchmarks/bench_can_interop.py [--runs 40] [--busy 2]
"""

from __future__ import annotations

import argparse
import importlib.util
import logging
import multiprocessing
import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _busy() -> None:
    while True:
        pass


def _interop_run():
    """The test module's run, loaded from its file (tests/ is no package)."""
    path = ROOT / "tests" / "test_hil_mock" / "test_rack.py"
    spec = importlib.util.spec_from_file_location("zts_test_rack", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.basenode402_streams_csp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=40)
    parser.add_argument("--busy", type=int, default=2, help="busy loops beside the runs")
    args = parser.parse_args()
    # canopen's warnings that BaseNode402 reads the mode by SDO: one per node and run
    logging.getLogger("canopen").setLevel(logging.ERROR)
    run = _interop_run()
    loops = [multiprocessing.Process(target=_busy, daemon=True) for _ in range(args.busy)]
    for p in loops:
        p.start()
    failures, loads, seconds = [], [], []
    try:
        time.sleep(1.0)  # the busy loops at full speed before the first run
        for k in range(args.runs):
            loads.append(os.getloadavg()[0])
            t0 = time.perf_counter()
            try:
                run()
            except AssertionError as exc:
                failures.append((k + 1, str(exc).splitlines()[:2]))
            seconds.append(time.perf_counter() - t0)
    finally:
        for p in loops:
            p.terminate()
    for k, lines in failures:
        print(f"run {k} failed: " + " | ".join(lines))
    loads.sort()
    print(
        f"{args.runs - len(failures)} of {args.runs} runs passed with {args.busy} busy loops "
        f"beside them; load average (1 min) at the runs' starts: min {loads[0]:.1f}, median "
        f"{loads[len(loads) // 2]:.1f}, max {loads[-1]:.1f}; a run took median "
        f"{sorted(seconds)[len(seconds) // 2]:.2f} s"
    )


if __name__ == "__main__":
    main()
