"""Seeded random fault mixes: whatever goes wrong on the bus, no target older than the last
one applied ever reaches an axis' demand, the demand never steps back (a late SYNC behind
the extrapolation holds it), and a run repeats frame for frame.

The oracle is the master's own send log, not the drive's bookkeeping: every RPDO1 the
master puts out is recorded with the cycle it was sent in (its bytes are unique within a
run: the target SYNC counter 0x2002 differs from cycle to cycle), and every target a
drive latches is looked up there. The latched bytes must be bytes the master sent, sent
in strictly increasing cycles, never after the cycle they are latched in; and the demand
is the latched target. The sine the master sends rises on every axis over the run, so the
demand, after every SYNC and every tick, never steps back by more than one count.

The number of cases is 1000 (each a short run), scaled by ZTS_CASES_SCALE (tests/support.py); a
failure prints the SPEC and seed.
"""

import math
import random
import struct

import numpy as np
import pytest
from support import cases

from hil_mock.faults import KINDS
from hil_mock.system import CanServoSystem

CASES = cases(1000)
CYCLES = 40
AXES = 3
PERIOD = 1e-3


def sine(t, axes=AXES):
    return [0.05 * (i + 1) * math.sin(2 * math.pi * 0.5 * t + 0.3) for i in range(axes)]


def random_spec(rng, axes=AXES, period=PERIOD):
    parts = []
    for _ in range(rng.randint(1, 4)):
        kind = rng.choice(KINDS)
        t = round(rng.uniform(0.0, 25 * period), 3)
        if kind == "silent":
            node = rng.choice([*range(1, axes + 1), 127])  # a drive or the master
            parts.append(f"silent:node={node},t={t},dur={round(rng.uniform(0.002, 0.02), 3)}")
        elif kind == "drive_fault":
            parts.append(f"drive_fault:node={rng.randint(1, axes)},t={t},dur=0.01")
        elif kind == "sync_loss":
            parts.append(f"sync_loss:t={t},dur={round(rng.uniform(0.001, 0.005), 3)}")
        elif kind == "delay":
            p = round(rng.uniform(0.01, 0.3), 3)
            parts.append(f"delay:p={p},ms={round(rng.uniform(0.2, 3.5), 1)}")
        else:
            parts.append(f"{kind}:p={round(rng.uniform(0.01, 0.3), 3)}")
    return ";".join(parts)


def _checked_sync(drive, latched, demands, where):
    """The drive's SYNC handler and tick, checking that a latch puts the target on the
    demand (as far as v_max lets it move since the last SYNC or tick, or held where the
    target is behind it: a late SYNC behind the extrapolation), and recording the demand
    after each (into ``demands``)."""
    on_sync, tick = drive.on_sync, drive.tick
    last = [0.0]
    v_max = drive.limits.velocity

    def checked(t, counter=None):
        before, demand = len(latched), drive.pos_demand
        on_sync(t, counter)
        demands.append(drive.pos_demand)
        if len(latched) > before and drive.state == "OPERATION ENABLED":
            target = struct.unpack_from("<i", latched[-1][1], 2)[0]
            held = drive.pos_demand == demand and demand > target + 1  # the sine rises
            reach = v_max * (t - last[0]) + 1.0
            short = max(0.0, abs(target - demand) - reach)
            assert held or abs(drive.pos_demand - target) <= short + 1e-9, (
                f"{where}: node {drive.node_id} at {t}: {demand} -> {drive.pos_demand}, "
                f"target {target}"
            )
        last[0] = t

    def ticked(t):
        tick(t)
        demands.append(drive.pos_demand)
        last[0] = t

    return checked, ticked


def run(spec, seed):
    # the axes start where the sine does: no step at the first target
    s = CanServoSystem(AXES, faults=spec, seed=seed, period_s=PERIOD, initial_positions=sine(0.0))
    sent = {d.node_id: {} for d in s.drives}  # RPDO1 bytes -> the cycle they were sent in
    latched = {d.node_id: [] for d in s.drives}  # (cycle of the latch, RPDO1 bytes)
    s.demand_log = {d.node_id: [] for d in s.drives}  # after every SYNC and tick [counts]
    now = [0]
    for d in s.drives:
        d.on_latch = lambda t, raw, nid=d.node_id: latched[nid].append((now[0], raw, t))
        d.on_sync, d.tick = _checked_sync(
            d, latched[d.node_id], s.demand_log[d.node_id], f"{spec!r} seed {seed}"
        )
    rpdo = {nid: s.master.nodes[nid].rpdo[1] for nid in sent}
    dem = np.empty((CYCLES, AXES))
    try:
        s.bring_up()
        for n in range(1, CYCLES + 1):
            now[0] = n
            s.cycle(n, sine(n * PERIOD))
            for nid, pdo in rpdo.items():
                sent[nid].setdefault(bytes(pdo.data), n)
            dem[n - 1] = s.demands_rad()
        return dem, sent, latched, s.frame_log(), s.summary(), s
    finally:
        s.close()


def check_case(spec, seed):
    dem, sent, latched, frames, out, s = run(spec, seed)
    where = f"{spec!r} seed {seed}"
    assert out["cycles"] == CYCLES, where
    for d in s.drives:
        nid = d.node_id
        cycles = []
        for n, raw, t in latched[nid]:
            assert raw in sent[nid], f"{where}: node {nid} latched bytes the master never sent"
            cycles.append(sent[nid][raw])
            assert sent[nid][raw] <= n, f"{where}: node {nid} latched a frame before it was sent"
            assert t == pytest.approx(n * PERIOD, abs=1e-12)
        # the invariant: every latched target is newer than the one latched before it
        assert all(b > a for a, b in zip(cycles, cycles[1:], strict=False)), (
            f"{where}: node {nid} latched targets of cycles {cycles}"
        )
    for nid, demands in s.demand_log.items():
        back = [b - a for a, b in zip(demands, demands[1:], strict=False) if b - a < -1.0]
        assert not back, f"{where}: node {nid} stepped back by {min(back):.1f} counts"
    discarded = sum(sum(d.discarded_rpdo.values()) for d in s.drives)
    assert out["discarded_rpdo"] == discarded, where
    events = [e for e in out["events"] if e["kind"] == "rpdo_discarded"]
    assert len(events) == discarded, f"{where}: every discarded frame is an event"
    injected = out["faults_injected"]
    if not any(injected.values()):
        # nothing happened to a frame: nothing may be lost, discarded or extrapolated
        assert out["lost_frames"] == 0 and discarded == 0, where
    return dem, frames, out


@pytest.mark.slow
def test_random_fault_mixes_never_latch_a_stale_target():
    rng = random.Random(20260402)
    totals = {"stale": 0, "cases_with_delay_or_reorder": 0}
    for case in range(CASES):
        spec, seed = random_spec(rng), rng.randrange(1000)
        dem, frames, out = check_case(spec, seed)
        if "delay" in spec or "reorder" in spec:
            totals["cases_with_delay_or_reorder"] += 1
        totals["stale"] += sum(
            1 for e in out["events"] if e["kind"] == "rpdo_discarded" and "stale" in e["detail"]
        )
        if case == 0:
            again = run(spec, seed)[3]
            assert again == frames, f"case {case}: {spec!r} seed {seed}: logs differ"
    if CASES >= 100:
        # the mixes do produce late frames, and they were caught
        assert totals["cases_with_delay_or_reorder"] > CASES // 4
        assert totals["stale"] > 0


@pytest.mark.slow
def test_random_fault_mixes_never_step_back_on_any_bus():
    """The audit's mixes: 1-4 axes, SYNC every 1, 2 or 4 ms, the wire model on and off (the
    bus taking each frame's bit time: SYNCs late by their queueing). However frames are
    delayed, reordered, dropped or doubled, the demand after every SYNC and tick never
    steps back by more than one count (the sine rises on every axis for 40 cycles of 4 ms
    too); before CSP by time, 114 of the first test's 1000 mixes stepped back, 283 steps,
    the largest 451 counts."""
    rng = random.Random(20261224)
    for case in range(CASES):
        axes, period, wire = rng.randint(1, 4), rng.choice((1e-3, 2e-3, 4e-3)), rng.random() < 0.5
        spec, seed = random_spec(rng, axes, period), rng.randrange(1000)
        where = f"{spec!r} seed {seed}, {axes} axes, {period * 1e3:g} ms, wire {wire}"
        s = CanServoSystem(
            axes,
            faults=spec,
            seed=seed,
            period_s=period,
            wire_timing=wire,
            fd=wire,
            initial_positions=sine(0.0, axes),
        )
        logs = {d.node_id: [] for d in s.drives}
        for d in s.drives:
            d.on_sync, d.tick = _checked_sync(d, [], logs[d.node_id], where)
        try:
            s.bring_up()
            for n in range(1, CYCLES + 1):
                s.cycle(n, sine(n * period, axes))
        finally:
            s.close()
        for nid, demands in logs.items():
            back = [b - a for a, b in zip(demands, demands[1:], strict=False) if b - a < -1.0]
            assert not back, f"case {case}, {where}: node {nid} stepped back by {min(back):.1f}"


def test_a_stale_target_is_discarded_where_it_was_applied_before():
    # The audit's case: a delayed frame released in a cycle whose own frame is delayed too
    # (p = 1: every RPDO to node 2 is 1.5 ms late). Without the SYNC counter in RPDO1 node 2
    # would latch each target one or two cycles late; with it, it latches none of them.
    dem, sent, latched, frames, out, s = run("delay:node=2,p=1,ms=1.5,t=0.01,dur=0.004", 1)
    stale = [e for e in out["events"] if e["kind"] == "rpdo_discarded" and e["node"] == 2]
    # 4 cycles of RPDO1 and their 4 SYNC gaps: each delayed target arrives after its SYNC
    assert len(stale) == 4 and all(e["detail"].startswith("stale:") for e in stale)
    assert s.drives[1].discarded_rpdo == {"stale": 4, "window": 0}
    cycles = [sent[2][raw] for _, raw, _ in latched[2]]
    assert all(b > a for a, b in zip(cycles, cycles[1:], strict=False))
    # the run's totals say what happened: 4 targets lost for their cycle, none for good
    assert out["discarded_rpdo"] == 4 and out["lost_frames"] == 0
