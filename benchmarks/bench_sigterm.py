"""Exit after a signal is bounded: SIGTERM at random moments of `zts poses` and `zts sweep`.

Each trial starts the real command in its own session, sends SIGTERM to the main process
at a moment drawn uniformly from [0.2, T] s (seeded: the same moments every time), and
measures how long until the main process and every process it started are gone. A trial
whose tree is still there after 10 s is a hang (then killed). Prints per command the
median and the largest time to gone, the number over 2 s and the hangs.

    python benchmarks/bench_sigterm.py [--trials N] [--latest T] [--seed S]
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time

import psutil

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HANG_S = 10.0


def _commands(tmp: str) -> dict[str, list[str]]:
    scen = os.path.join(tmp, "s.toml")
    with open(scen, "w", encoding="utf-8") as f:
        f.write('[scenario]\nduration = 2.5\nvariants = ["unshaped", "ztd"]\n'
                "[program]\nrun = false\n")
    return {
        "poses": ["poses", "--pose", "line_x1.4", "--pose", "radial"],
        "sweep": ["sweep", scen, "--vary", "plant.frequency_scale=0.9:1.1:6", "--workers", "2",
                  "--out", os.path.join(tmp, "sw-{k}")],  # fmt: skip
    }


def _trial(args: list[str], at_s: float, cwd: str) -> float | None:
    """Seconds from SIGTERM until the whole tree is gone; None: a hang (killed)."""
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = psutil.Popen([sys.executable, "-m", "cosim", *args], cwd=cwd, env=env,
                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                        start_new_session=True)  # fmt: skip
    time.sleep(at_s)
    try:
        tree = [proc, *proc.children(recursive=True)]
    except psutil.NoSuchProcess:
        proc.wait()
        return -1.0  # ended before the signal: no trial
    t0 = time.perf_counter()
    try:
        proc.send_signal(signal.SIGTERM)
    except psutil.NoSuchProcess:
        pass
    while time.perf_counter() - t0 < HANG_S:
        alive = [p for p in tree if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
        if proc.poll() is not None:
            alive = [p for p in alive if p.pid != proc.pid]
        if not alive and proc.poll() is not None:
            return time.perf_counter() - t0
        time.sleep(0.02)
    for p in tree:
        try:
            p.kill()
        except psutil.NoSuchProcess:
            pass
    proc.wait()
    return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=50, help="trials per command (50)")
    ap.add_argument("--latest", type=float, default=8.0, help="latest signal moment [s] (8)")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    rng = random.Random(a.seed)
    with tempfile.TemporaryDirectory() as tmp:
        for name, argv in _commands(tmp).items():
            times, hangs, early = [], 0, 0
            for k in range(a.trials):
                at = rng.uniform(0.2, a.latest)
                gone = _trial([x.replace("{k}", str(k)) for x in argv], at, tmp)
                if gone is None:
                    hangs += 1
                elif gone < 0:
                    early += 1
                else:
                    times.append(gone)
            over = sum(t > 2.0 for t in times)
            print(f"zts {name}: {a.trials} SIGTERMs at random moments in [0.2, {a.latest:g}] s: "
                  f"{hangs} hangs, {over} over 2 s; tree gone in median "
                  f"{statistics.median(times):.3f} s, at most {max(times):.3f} s; "
                  f"{early} ended before their signal")  # fmt: skip


if __name__ == "__main__":
    main()
