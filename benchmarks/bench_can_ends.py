"""How cross-process runs end, under load: drives in a process of their own (``zts can
drives``) and our master (``zts can demo --realtime``) over udp_multicast, with two busy
loops beside them; per run, whether any drive ended in FAULT (the drives' own summary),
the master's exit status, and the time from its last cycle to the release SYNC, beside the
period it must stay within.

The issue this answers: with the master's priority dropped before the release, 5 of 9
such runs left all 6 drives in FAULT 0x8700 ("no SYNC for 20-57 ms") and exited 0.

Run: python benchmarks/bench_can_ends.py [--runs 9] [--rate 500] [--axes 6] [--duration 2]
     [--rt-priority 10] [--busy 2]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import random
import signal
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _busy() -> None:
    while True:
        pass


def one_run(axes: int, rate: float, duration: float, priority: int | None) -> dict:
    """One cross-process run: the drives' summary, the master's JSON and exit status."""
    group = f"239.74.{random.randrange(1, 255)}.{random.randrange(1, 255)}"
    bus = ["--interface", "udp_multicast", "--channel", group]
    prio = [] if priority is None else ["--rt-priority", str(priority)]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    zts = [sys.executable, "-m", "cosim", "can"]
    drives = subprocess.Popen(
        [*zts, "drives", "--axes", str(axes), *bus, *prio, "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=ROOT,
    )
    try:
        assert drives.stderr is not None
        drives.stderr.readline()  # up
        demo = [*zts, "demo", "--realtime", "--axes", str(axes), "--rate", f"{rate:g}"]
        master = subprocess.run(
            [*demo, "--duration", f"{duration:g}", *bus, *prio, "--json"],
            capture_output=True,
            text=True,
            env=env,
            cwd=ROOT,
            timeout=120,
        )
        drives.send_signal(signal.SIGTERM)
        out, _ = drives.communicate(timeout=30)
    finally:
        if drives.poll() is None:
            drives.kill()
    rack = json.loads(out)
    result = json.loads(master.stdout) if master.stdout.strip() else {}
    faulted = {n: d["error_code"] for n, d in rack["drives"].items() if d["state"] == "FAULT"}
    return {
        "status": master.returncode,
        "drives_status": drives.returncode,
        "faulted": faulted,
        "release_delay_s": result.get("release_delay_s"),
        "rate_hz": result.get("rate_hz"),
        "lost_frames": result.get("lost_frames"),
        "stderr": master.stderr.strip().splitlines()[-1:] if master.stderr else [],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=9)
    parser.add_argument("--rate", type=float, default=500.0)
    parser.add_argument("--axes", type=int, default=6)
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--rt-priority", type=int, default=None)
    parser.add_argument("--busy", type=int, default=2, help="busy loops beside the run")
    args = parser.parse_args()
    loops = [multiprocessing.Process(target=_busy, daemon=True) for _ in range(args.busy)]
    for p in loops:
        p.start()
    try:
        print(f"load average before: {os.getloadavg()[0]:.2f}; {args.busy} busy loops")
        runs = []
        for k in range(args.runs):
            r = one_run(args.axes, args.rate, args.duration, args.rt_priority)
            runs.append(r)
            delay = r["release_delay_s"]
            shown = "-" if delay is None else f"{delay * 1e3:.2f} ms"
            print(
                f"run {k + 1}: exit {r['status']} (drives {r['drives_status']}), "
                f"{len(r['faulted'])} drives in FAULT {r['faulted'] or ''}, release after "
                f"{shown} (period {1e3 / args.rate:g} ms), {r['rate_hz']} Hz, "
                f"lost {r['lost_frames']} {r['stderr']}"
            )
        print(f"load average after: {os.getloadavg()[0]:.2f}")
    finally:
        for p in loops:
            p.terminate()
    bad = [r for r in runs if r["faulted"]]
    silent = [r for r in bad if r["status"] == 0]
    delays = [r["release_delay_s"] for r in runs if r["release_delay_s"] is not None]
    print(
        f"{len(bad)} of {len(runs)} runs ended with a drive in FAULT, {len(silent)} of them "
        f"exiting 0; release after the last cycle: median "
        f"{statistics.median(delays) * 1e3:.2f} ms, max {max(delays) * 1e3:.2f} ms "
        f"(period {1e3 / args.rate:g} ms)"
    )


if __name__ == "__main__":
    main()
