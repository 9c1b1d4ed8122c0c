"""Cost of the CAN wire model in virtual time, side by side with the ideal bus.

Runs the virtual-time CAN servo system for each configuration with the frames delivered at
once (the ideal bus) and with the wire model (queues, arbitration, bit times), and prints
the median wall time per CAN cycle over the repeats, with the wire's figures of the last
run (measured load, late cycles, longest queueing delay). Timings depend on the machine's
load: run it on a quiet machine and compare the two columns, not absolute values.

    python benchmarks/bench_can_wire.py [--repeats 5] [--seconds 1.0]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from hil_mock.system import CanServoSystem  # noqa: E402
from hil_mock.timing import run_virtual  # noqa: E402

# (name, CanServoSystem keyword arguments)
CONFIGS = [
    ("demo default: 250 Hz classic", {"period_s": 4e-3}),
    (
        "runner default: 500 Hz FD 1/5, both offsets",
        {
            "period_s": 2e-3,
            "fd": True,
            "velocity_feedforward": True,
            "acceleration_feedforward": True,
        },
    ),
    ("overloaded: 1 kHz classic (232 %)", {"period_s": 1e-3}),
]


def cost_us(kw: dict, seconds: float, wire: bool) -> tuple[float, dict | None]:
    """(wall time per cycle [us], wire figures or None) of one run."""
    s = CanServoSystem(6, wire_timing=wire, **kw)
    try:
        out = run_virtual(s, seconds)
    finally:
        s.close()
    return out["cost_per_cycle_us"], out["wire"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated time per run [s]")
    args = ap.parse_args(argv)
    print(f"{'configuration':45s} {'ideal us/cycle':>15s} {'wire us/cycle':>14s}  wire figures")
    for name, kw in CONFIGS:
        ideal, wired, w = [], [], None
        for _ in range(args.repeats):  # alternate, so load drifts hit both alike
            ideal.append(cost_us(kw, args.seconds, False)[0])
            c, w = cost_us(kw, args.seconds, True)
            wired.append(c)
        assert w is not None
        print(
            f"{name:45s} {statistics.median(ideal):15.0f} {statistics.median(wired):14.0f}  "
            f"load {100 * w['measured_load']:.1f} %, late {w['late_cycles']}, "
            f"queueing max {1e3 * w['max_queue_delay_s']:.2f} ms"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
