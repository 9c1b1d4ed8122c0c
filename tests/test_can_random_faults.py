"""Seeded random fault mixes: whatever goes wrong on the bus, the axes see no position step
larger than three cycles of the fastest clean motion, and a run repeats frame for frame.

Why three: two faults on one node in consecutive cycles (a reordered RPDO arriving a cycle
late, then the next RPDO delayed) leave a drive without fresh data for two cycles; CSP
has no sequence number in a PDO, so the drive holds the stale target once, dead-reckons,
and catches up by three cycles' motion at the next fresh SYNC.

The number of cases is ZTS_CAN_CASES (default 4); a failure prints the SPEC and seed.
"""

import math
import os
import random

import numpy as np

from hil_mock.od import COUNTS_PER_RAD
from hil_mock.system import CanServoSystem

CASES = int(os.environ.get("ZTS_CAN_CASES", "4"))
CYCLES = 300
CLEAN_STEP = 0.3 * 2 * math.pi * 0.5 * 1e-3 + 1.0 / COUNTS_PER_RAD


def sine(t):
    return [0.3 * (i + 1) / 6 * math.sin(2 * math.pi * 0.5 * t) for i in range(6)]


def random_spec(rng):
    parts = []
    for _ in range(rng.randint(1, 4)):
        kind = rng.choice(
            ["drop", "delay", "duplicate", "reorder", "silent", "drive_fault", "sync_loss"]
        )
        t = round(rng.uniform(0.0, 0.25), 3)
        if kind == "silent":
            parts.append(
                f"silent:node={rng.randint(1, 6)},t={t},dur={round(rng.uniform(0.005, 0.05), 3)}"
            )
        elif kind == "drive_fault":
            parts.append(f"drive_fault:node={rng.randint(1, 6)},t={t},dur=0.02")
        elif kind == "sync_loss":
            parts.append(f"sync_loss:t={t},dur={round(rng.uniform(0.001, 0.01), 3)}")
        elif kind == "delay":
            parts.append(
                f"delay:p={round(rng.uniform(0.001, 0.05), 3)},ms={round(rng.uniform(0.2, 3), 1)}"
            )
        else:
            parts.append(f"{kind}:p={round(rng.uniform(0.001, 0.05), 3)}")
    return ";".join(parts)


def run(spec, seed):
    s = CanServoSystem(6, faults=spec, seed=seed)
    dem = np.empty((CYCLES, 6))
    try:
        s.bring_up()
        for n in range(1, CYCLES + 1):
            s.cycle(n, sine(n * 1e-3))
            dem[n - 1] = s.demands_rad()
        return dem, s.frame_log(), s.summary()
    finally:
        s.close()


def test_random_fault_mixes():
    rng = random.Random(20260402)
    for case in range(CASES):
        spec, seed = random_spec(rng), rng.randrange(1000)
        dem, frames, out = run(spec, seed)
        step = float(np.max(np.abs(np.diff(dem, axis=0))))
        assert step <= 3 * CLEAN_STEP, f"case {case}: {spec!r} seed {seed}: step {step:.3e} rad"
        assert out["lost_frames"] >= 0 and out["cycles"] == CYCLES, f"case {case}: {spec!r}"
        if case == 0:
            again = run(spec, seed)[1]
            assert again == frames, f"case {case}: {spec!r} seed {seed}: logs differ"
