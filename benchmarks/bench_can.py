"""Benchmark of the virtual-CAN servo interface, each figure beside a bare python-can peer
doing the same frame exchange without CANopen (the floor set by the bus and the
interpreter):

- virtual time: wall and CPU time per cycle of master + 6 drives (19 frames a cycle);
- real time in one process, 6 axes at 1 kHz: achieved rate, period jitter p99, SYNC to
  all feedback p99, late cycles (feedback not all in by 0.8 T), cycle cost; peers: the
  same exchange in one thread (as the mock runs it) and through Notifier threads;
- with --cross-process: drives in a process of their own (``zts can drives``) over
  python-can's udp_multicast, at 250, 500 and 1000 Hz, beside a bare two-process peer.

The load average is printed before and after each part: the figures of a loaded host are
the host's as much as the mock's.

Run: python benchmarks/bench_can.py [--repeats R] [--duration S] [--cycles N]
     [--cross-process] [--profile]
Prints medians over the repeats.
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import subprocess
import sys
import textwrap
import threading
import time
import uuid
from pathlib import Path

import can
import numpy as np

from hil_mock.priority import realtime_priority
from hil_mock.realtime import SPIN_S
from hil_mock.system import CanServoSystem
from hil_mock.timing import run_realtime
from hil_mock.trajectory import demo_trajectory

AXES = 6
ROOT = Path(__file__).resolve().parents[1]


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} cores"


def _frames():
    rpdo = [
        can.Message(arbitration_id=0x200 + i, data=bytes(7), is_extended_id=False)
        for i in range(1, AXES + 1)
    ]
    sync = can.Message(arbitration_id=0x80, data=b"\x01", is_extended_id=False)
    tpdo = [
        can.Message(arbitration_id=base + i, data=bytes(n), is_extended_id=False)
        for i in range(1, AXES + 1)
        for base, n in ((0x180, 6), (0x280, 8))
    ]
    return rpdo, sync, tpdo


def virtual_cost_us(cycles: int) -> tuple[float, float]:
    """Wall and CPU time per virtual-time cycle of master + 6 drives [us]."""
    s = CanServoSystem(AXES)
    traj = demo_trajectory(AXES, cycles * 1e-3)
    try:
        s.bring_up()
        t0, c0 = time.perf_counter(), time.process_time()
        for n in range(1, cycles + 1):
            s.cycle(n, traj(n * 1e-3))
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        return 1e6 * wall / cycles, 1e6 * cpu / cycles
    finally:
        s.close()


def bare_virtual_cost_us(cycles: int) -> tuple[float, float]:
    """Peer: the same 19 frames a cycle over python-can's virtual bus, no CANopen [us]."""
    ch = f"bench-{uuid.uuid4().hex}"
    a = can.Bus(interface="virtual", channel=ch)
    b = can.Bus(interface="virtual", channel=ch)
    rpdo, sync, tpdo = _frames()
    try:
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(cycles):
            for m in rpdo:
                a.send(m)
            a.send(sync)
            while b.recv(0) is not None:
                pass
            for m in tpdo:
                b.send(m)
            while a.recv(0) is not None:
                pass
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        return 1e6 * wall / cycles, 1e6 * cpu / cycles
    finally:
        a.shutdown()
        b.shutdown()


def _paced(cycles: int, period: float, exchange) -> dict:
    """Run ``exchange()`` (returns the SYNC-to-feedback latency [s] or None if late) at
    absolute deadlines, as run_realtime paces its cycle; the same statistics."""
    period_ns, spin_ns = round(period * 1e9), round(SPIN_S * 1e9)
    starts, feedback, cost = np.empty(cycles), [], []
    done = overruns = late = 0
    k = 0
    t_start = time.perf_counter_ns() + 2 * period_ns
    while k < cycles:
        deadline = t_start + k * period_ns
        remaining = deadline - time.perf_counter_ns()
        if remaining > spin_ns:
            time.sleep((remaining - spin_ns) * 1e-9)
        while time.perf_counter_ns() < deadline:
            pass
        now = time.perf_counter_ns()
        if now - deadline > period_ns:
            overruns += 1
            k += (now - deadline) // period_ns
            if k >= cycles:
                break
        starts[done] = now * 1e-9
        latency = exchange()
        if latency is None or latency > 0.8 * period:
            late += 1
        else:
            feedback.append(latency)
        cost.append((time.perf_counter_ns() - now) * 1e-9)
        done += 1
        k += 1
    starts = starts[:done]
    jitter = np.abs(np.diff(starts) - period) * 1e6
    return {
        "rate_hz": (done - 1) / (starts[-1] - starts[0]),
        "jitter_p99_us": float(np.percentile(jitter, 99)),
        "feedback_p99_us": float(np.percentile(np.array(feedback) * 1e6, 99))
        if feedback
        else float("nan"),
        "late_cycles": late,
        "cycles": done,
        "cycle_cost_p50_us": float(np.percentile(np.array(cost) * 1e6, 50)),
        "cycle_cost_p99_us": float(np.percentile(np.array(cost) * 1e6, 99)),
        "overruns": overruns,
        "lost_frames": 0,
    }


def bare_realtime_one_thread(duration: float, priority: int | None = None) -> dict:
    """Peer of the mock's one-process cycle: 6 RPDO + SYNC onto python-can's virtual bus,
    taken off by the 'drives' in the same thread, answered with 12 TPDOs, taken off."""
    ch = f"bench-{uuid.uuid4().hex}"
    master = can.Bus(interface="virtual", channel=ch)
    drives = can.Bus(interface="virtual", channel=ch)
    rpdo, sync, tpdo = _frames()

    def exchange():
        for m in rpdo:
            master.send(m)
        t_sync = time.perf_counter()
        master.send(sync)
        while (msg := drives.recv(0)) is not None:
            if msg.arbitration_id == 0x80:
                for m in tpdo:
                    drives.send(m)
        got = 0
        while master.recv(0) is not None:
            got += 1
        return time.perf_counter() - t_sync if got == len(tpdo) else None

    try:
        with realtime_priority(priority):
            return _paced(round(duration * 1000), 1e-3, exchange)
    finally:
        master.shutdown()
        drives.shutdown()


def bare_realtime_threads(duration: float) -> dict:
    """Peer with threads: a Notifier thread answers SYNC with 12 TPDOs, another collects
    them; the master waits for all (at most 0.8 T)."""
    ch = f"bench-{uuid.uuid4().hex}"
    master = can.Bus(interface="virtual", channel=ch)
    drives = can.Bus(interface="virtual", channel=ch)
    rpdo, sync, tpdo = _frames()
    got = threading.Event()
    count = [0]
    at = [0.0]

    class Responder(can.Listener):
        def on_message_received(self, msg):
            if msg.arbitration_id == 0x80:
                for m in tpdo:
                    drives.send(m)

    class Collector(can.Listener):
        def on_message_received(self, msg):
            count[0] += 1
            if count[0] == len(tpdo):
                at[0] = time.perf_counter()
                got.set()

    notifiers = [
        can.Notifier(drives, [Responder()], timeout=0.05),
        can.Notifier(master, [Collector()], timeout=0.05),
    ]

    def exchange():
        count[0] = 0
        got.clear()
        for m in rpdo:
            master.send(m)
        t_sync = time.perf_counter()
        master.send(sync)
        return at[0] - t_sync if got.wait(0.8e-3) else None

    switch = sys.getswitchinterval()
    sys.setswitchinterval(5e-4)  # as run_realtime does when it has threads
    try:
        return _paced(round(duration * 1000), 1e-3, exchange)
    finally:
        sys.setswitchinterval(switch)
        for nt in notifiers:
            nt.stop(1.0)
        master.shutdown()
        drives.shutdown()


def zts_realtime(duration: float, priority: int | None = None) -> dict:
    s = CanServoSystem(AXES, realtime=True)
    try:
        return run_realtime(s, duration, priority=priority)
    finally:
        s.close()


def profile_realtime(duration: float) -> None:
    """cProfile of one real-time run (6 axes, 1 kHz): where a cycle's time goes."""
    import cProfile
    import pstats

    s = CanServoSystem(AXES, realtime=True)
    prof = cProfile.Profile()
    try:
        s.bring_up()
        s.bring_up = lambda: None  # type: ignore[method-assign]  # up already
        prof.enable()
        run_realtime(s, duration)
        prof.disable()
    finally:
        s.close()
    pstats.Stats(prof).sort_stats("tottime").print_stats(20)


def _group() -> str:
    return f"239.74.{random.randrange(1, 255)}.{random.randrange(1, 255)}"


def cross_process(
    rate_hz: float, duration: float, axes: int = AXES, priority: int | None = None
) -> dict:
    """Drives in a process of their own (``zts can drives``) over udp_multicast on this
    host, our master here: the real-time figures at ``rate_hz``."""
    group = _group()
    bus = ["--interface", "udp_multicast", "--channel", group]
    if priority is not None:
        bus += ["--rt-priority", str(priority)]
    drives = subprocess.Popen(
        [sys.executable, "-m", "cosim", "can", "drives", "--axes", str(axes), *bus],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        cwd=ROOT,
    )
    try:
        assert drives.stderr is not None
        drives.stderr.readline()  # up
        s = CanServoSystem(
            axes,
            period_s=1.0 / rate_hz,
            realtime=True,
            interface="udp_multicast",
            bus_channel=group,
        )
        try:
            return run_realtime(s, duration, priority=priority)
        finally:
            s.close()
    finally:
        drives.terminate()
        drives.wait(timeout=20)


# The bare peer's drive process: on every SYNC, 12 TPDOs back (own echoes skipped).
_BARE_RACK = textwrap.dedent(
    """
    import sys, can
    bus = can.Bus(interface="udp_multicast", channel=sys.argv[1])
    tpdo = [can.Message(arbitration_id=b + i, data=bytes(n), is_extended_id=False)
            for i in range(1, 7) for b, n in ((0x180, 6), (0x280, 8))]
    print("up", flush=True)
    while True:
        msg = bus.recv(1.0)
        if msg is None:
            continue
        if msg.arbitration_id == 0x80:
            for m in tpdo:
                bus.send(m)
        elif msg.arbitration_id == 0x000:
            break
    bus.shutdown()
    """
)


def bare_cross_process(rate_hz: float, duration: float) -> dict:
    """Peer: the same 19 frames a cycle between two processes over udp_multicast, no
    CANopen; the master in one thread receives until all 12 TPDOs are in or 0.8 T."""
    group = _group()
    rack = subprocess.Popen(
        [sys.executable, "-c", _BARE_RACK, group], stdout=subprocess.PIPE, text=True
    )
    assert rack.stdout is not None
    rack.stdout.readline()
    bus = can.Bus(interface="udp_multicast", channel=group)
    rpdo, sync, tpdo = _frames()
    wanted = {m.arbitration_id for m in tpdo}
    period = 1.0 / rate_hz
    received = [0]

    def exchange():
        for m in rpdo:
            bus.send(m)
        t_sync = time.perf_counter()
        bus.send(sync)
        got = 0
        end = t_sync + 0.8 * period
        while got < len(wanted):
            left = end - time.perf_counter()
            msg = bus.recv(max(0.0, left))
            if msg is None:
                return None
            if msg.arbitration_id in wanted:  # not our own echo
                got += 1
                received[0] += 1
        return time.perf_counter() - t_sync

    try:
        out = _paced(round(duration * rate_hz), period, exchange)
        quiet = time.perf_counter() + 0.5
        while time.perf_counter() < quiet:  # the late ones
            msg = bus.recv(0.05)
            if msg is not None and msg.arbitration_id in wanted:
                received[0] += 1
        out["lost_frames"] = max(0, out["cycles"] * len(tpdo) - received[0])
        return out
    finally:
        bus.send(can.Message(arbitration_id=0x000, data=bytes(2), is_extended_id=False))
        bus.shutdown()
        rack.wait(timeout=20)


KEYS = (
    "rate_hz",
    "jitter_p99_us",
    "feedback_p99_us",
    "late_cycles",
    "lost_frames",
    "overruns",
    "cycle_cost_p50_us",
    "cycle_cost_p99_us",
)


def _table(rows) -> None:
    print(f"  {'':34s}" + "".join(f"{k[:15]:>16s}" for k in KEYS))
    for label, runs in rows:
        cells = "".join(
            f"{statistics.median(float(r.get(k, float('nan'))) for r in runs):16.1f}"
            for k in KEYS
        )
        print(f"  {label:34s}{cells}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=2.0, help="real-time run [s]")
    parser.add_argument("--cycles", type=int, default=1000, help="virtual-time cycles")
    parser.add_argument(
        "--cross-process", action="store_true", help="also drives and master in two processes"
    )
    parser.add_argument("--profile", action="store_true", help="cProfile of one real-time run")
    parser.add_argument("--skip-virtual", action="store_true", help="real time only")
    parser.add_argument(
        "--rt-priority",
        type=int,
        default=None,
        help="also run the zts and one-thread figures under SCHED_FIFO at this priority",
    )
    args = parser.parse_args()

    if not args.skip_virtual:
        print(load())
        zts_v = [virtual_cost_us(args.cycles) for _ in range(args.repeats)]
        bare_v = [bare_virtual_cost_us(args.cycles) for _ in range(args.repeats)]
        print(f"virtual time, {AXES} axes, 19 frames a cycle, median of {args.repeats}:")
        for label, runs in (
            ("zts master + CiA 402 drives", zts_v),
            ("bare python-can frame exchange", bare_v),
        ):
            wall = statistics.median(r[0] for r in runs)
            cpu = statistics.median(r[1] for r in runs)
            print(f"  {label:34s}{wall:8.1f} us wall, {cpu:8.1f} us CPU / cycle")

    print(load())
    zts_r, one_r, thr_r = [], [], []
    for _ in range(args.repeats):  # interleaved: each repeat sees the same host
        zts_r.append(zts_realtime(args.duration))
        one_r.append(bare_realtime_one_thread(args.duration))
        thr_r.append(bare_realtime_threads(args.duration))
    print(f"real time, {AXES} axes at 1 kHz for {args.duration:g} s, median of {args.repeats}:")
    _table(
        (
            ("zts master + CiA 402 drives", zts_r),
            ("bare python-can, one thread", one_r),
            ("bare python-can, Notifier threads", thr_r),
        )
    )
    if args.rt_priority is not None:
        zts_p, one_p = [], []
        for _ in range(args.repeats):
            zts_p.append(zts_realtime(args.duration, args.rt_priority))
            one_p.append(bare_realtime_one_thread(args.duration, args.rt_priority))
        print(f"  the same under SCHED_FIFO priority {args.rt_priority}:")
        _table(
            (
                ("zts master + CiA 402 drives", zts_p),
                ("bare python-can, one thread", one_p),
            )
        )
        late_p = [100.0 * r["late_cycles"] / max(1, r["cycles"]) for r in zts_p]
        print(f"  zts late cycles (SCHED_FIFO): {[round(x, 2) for x in late_p]} %")
        print(f"  zts rate per run (SCHED_FIFO): {[round(float(r['rate_hz']), 1) for r in zts_p]}")
    late = [100.0 * r["late_cycles"] / max(1, r["cycles"]) for r in zts_r]
    runs = [round(x, 2) for x in late]
    print(f"  zts late cycles: {statistics.median(late):.2f} % (runs: {runs})")
    print(f"  zts rate per run: {[round(float(r['rate_hz']), 1) for r in zts_r]}")
    print(load())
    if args.profile:
        profile_realtime(args.duration)

    if args.cross_process:
        print(f"across two processes (udp_multicast, loopback), {AXES} axes, {args.duration:g} s:")
        for rate in (250.0, 500.0, 1000.0):
            zts_x, bare_x = [], []
            zts_xp: list[dict] = []
            for _ in range(args.repeats):
                zts_x.append(cross_process(rate, args.duration))
                bare_x.append(bare_cross_process(rate, args.duration))
                if args.rt_priority is not None:
                    zts_xp.append(cross_process(rate, args.duration, priority=args.rt_priority))
            print(f" {rate:g} Hz:")
            rows = [("zts master + zts can drives", zts_x), ("bare python-can", bare_x)]
            if zts_xp:
                rows.append((f"zts, both SCHED_FIFO {args.rt_priority}", zts_xp))
            _table(rows)
        print(load())


if __name__ == "__main__":
    main()
