"""CSP interpolation (hil_mock.csp): the demand of the targets by time, the limits it is
clamped to, and the drive under any SYNC timing.

The drive-level tests feed one drive the frames a master puts on the wire, each at the time
the test gives (``Bench``: canopen's Network.notify, no bus, no thread), and look at what
reaches the axis: the drive's position demand after every frame and every tick.
"""

import math
import struct

import canopen
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support import cases

from hil_mock.csp import (
    CspLimits,
    Reference,
    dead_reckoned,
    limited_demand,
    motion_direction,
    reference_slope,
    servo_demands,
)
from hil_mock.drive import REALTIME_SUPERVISION, Cia402Drive
from hil_mock.od import COUNTS_PER_RAD, REFERENCE_JOINT
from hil_mock.system import CanServoSystem

T = 1e-3  # SYNC period [s]
LIMITS = CspLimits(-1e6, 1e6, 600_000.0, 1.2e6)  # [counts, counts/s, counts/s^2]


@pytest.fixture
def one_drive():
    s = CanServoSystem(1)
    yield s, s.master.nodes[1].sdo, s.drives[0]
    s.close()


def test_csp_interpolates_to_the_servo_rate(one_drive):
    s, sdo, drive = one_drive
    s.bring_up()
    targets = [0, 400, 1000, 1000]
    for n, target in enumerate(targets, start=1):
        s.cycle(n, [target / COUNTS_PER_RAD])
        prev = targets[n - 2] if n > 1 else 0
        k = drive.servo_substeps
        expected = [prev + (j / k) * (target - prev) for j in range(1, k + 1)]
        assert drive.servo_trace == pytest.approx(expected, abs=1e-9)
        assert drive.pos_demand == target  # the servo ticks end on the latched target


def test_the_formulas_of_the_module_docstring():
    ref = Reference(100.0, 0.010, 20_000.0)  # 100 counts at 10 ms, on at 20 counts/ms
    assert dead_reckoned(ref, 0.0115, 1) == pytest.approx(130.0)  # 1.5 ms on
    assert dead_reckoned(Reference(100.0), 5.0, 1) == 100.0  # no real target yet: no motion
    # only along the settled direction of motion: a slope against it, or none settled, holds
    assert dead_reckoned(ref, 0.0115, -1) == dead_reckoned(ref, 0.0115, 0) == 100.0
    assert dead_reckoned(ref, 0.0115, 1, horizon=5e-4) == pytest.approx(110.0)  # 0.5 ms on
    # the slope from the last real target, over at least one period
    assert reference_slope(120.0, ref, 0.011, T, LIMITS)[0] == pytest.approx(20_000.0)
    assert reference_slope(160.0, ref, 0.013, T, LIMITS)[0] == pytest.approx(20_000.0)
    burst = reference_slope(121.0, ref, 0.01001, T, LIMITS)  # 10 us later: still 1 ms
    assert burst == (pytest.approx(21_000.0), None)
    # a slope change over a_max dt + 2 counts / dt is limited to it (0x60C5) ...
    slope, why = reference_slope(200.0, ref, 0.011, T, LIMITS)
    assert why == "acceleration" and slope == pytest.approx(20_000.0 + 1.2e6 * T + 2.0 / T)
    # ... and any slope to v_max (0x607F)
    fast = Reference(0.0, 0.0, 599_000.0)
    assert reference_slope(10_000.0, fast, T, T, LIMITS) == (600_000.0, "velocity")
    # the velocity offset, where sent, instead of the slope (limited the same way)
    assert reference_slope(0.0, ref, 0.011, T, LIMITS, offset=21_000.0)[0] == 21_000.0
    # the demand: taken as wanted, held where the reference fell behind against the motion,
    # rate-limited to v_max dt (+ the target's rounding), inside 0x607D
    v = 20_000.0
    assert limited_demand(100.0, 0.010, 120.0, 1, v, 0.011, LIMITS) == (120.0, None)
    assert limited_demand(130.0, 0.010, 120.0, 1, v, 0.011, LIMITS) == (130.0, "hold")
    assert limited_demand(120.5, 0.010, 120.0, 1, v, 0.011, LIMITS) == (120.0, None)
    assert limited_demand(110.0, 0.010, 120.0, -1, -v, 0.011, LIMITS) == (110.0, "hold")
    # behind a reference that stopped: a count back an update, never a step
    assert limited_demand(130.0, 0.010, 120.0, 1, 0.0, 0.011, LIMITS) == (129.0, "hold")
    assert limited_demand(130.0, 0.010, 120.0, 1, -v, 0.011, LIMITS) == (130.0, "hold")
    assert limited_demand(130.0, 0.010, 120.0, 0, 0.0, 0.011, LIMITS) == (120.0, None)
    assert limited_demand(0.0, 0.0, 5000.0, 0, 0.0, T, LIMITS) == (600.0, "velocity")
    assert limited_demand(0.0, 0.0, 5000.0, 0, 0.0, T, LIMITS, 1.0) == (601.0, "velocity")
    assert limited_demand(999_900.0, 0.0, 2e6, 0, 0.0, T, LIMITS) == (1e6, "position")
    # outside the range (powered on there): no jump in, no step further out
    assert limited_demand(2e6, 0.0, 2e6 + 50, 0, 0.0, T, LIMITS) == (2e6, "position")
    assert limited_demand(2e6, 0.0, 2e6 - 50, 0, 0.0, T, LIMITS) == (2e6 - 50, None)
    assert servo_demands(120.0, 160.0, 4) == [130.0, 140.0, 150.0, 160.0]
    # the direction of motion: the sign of the step from the real target six before
    assert motion_direction(1, 140.0, 100.0) == 1
    assert motion_direction(1, 110.0, 100.0) == 1  # 110 came late, after 150: still forward
    assert motion_direction(1, 90.0, 100.0) == -1  # turned
    assert motion_direction(-1, 100.0, 100.0) == -1  # no step says nothing


def test_the_drives_limits_are_the_reference_robots_joint_a6():
    from modelica_like_models.robot import JOINT_MAX_ACC, JOINT_MAX_SPEED, JOINT_UPPER

    # the widest range, the fastest and quickest joint: every joint's moves fit
    assert REFERENCE_JOINT.position_max_rad == JOINT_UPPER[5] == max(JOINT_UPPER)
    assert REFERENCE_JOINT.velocity_rad_s == JOINT_MAX_SPEED[5] == max(JOINT_MAX_SPEED)
    assert REFERENCE_JOINT.acceleration_rad_s2 == pytest.approx(JOINT_MAX_ACC[5], rel=1e-12)
    assert JOINT_MAX_ACC[5] == max(JOINT_MAX_ACC)
    drive = Cia402Drive(1)
    lo, hi, v, a = REFERENCE_JOINT.counts()
    assert drive.limits == (lo, hi, v, a) == (-1_019_457, 1_019_457, 637_889, 1_275_777)


# ---------------------------------------------------------------- one drive, frames by time
class _Sink:
    """The bus the bench's drive sends on: keeps what it sent."""

    def __init__(self):
        self.frames = []

    def send(self, msg, timeout=None):
        self.frames.append((msg.arbitration_id, bytes(msg.data)))


class Bench:
    """One drive in CSP (REALTIME_SUPERVISION, as a rack's) fed a master's frames at given
    times; ``demands`` is (t, position demand) after every frame and tick.

    ``counter``: SYNC carries CiA 301's counter (0x1019 = 240); ``tagged``: RPDO1 maps the
    target SYNC counter 0x2002 too, as our master's does.
    """

    def __init__(self, counter=False, tagged=False, start=0):
        self.drive = d = Cia402Drive(1, initial_position_counts=start, **REALTIME_SUPERVISION)
        self.net = canopen.Network()
        self.net.bus = _Sink()
        d.attach(self.net, 0.0)
        sdo = d.node.sdo  # the drive's own SDO server, written locally
        sdo[0x1019].raw = 240 if counter else 0
        if tagged:
            sdo[0x1400][1].raw = 0x80000201
            sdo[0x1600][0].raw = 0
            sdo[0x1600][3].raw = 0x20020008
            sdo[0x1600][0].raw = 3
            sdo[0x1400][1].raw = 0x201
        self.counter, self.tagged = counter, tagged
        self.count = 0
        self.demands = []
        self._frame(0.0, 0x000, bytes([0x01, 1]))  # NMT start
        sdo[0x6060].raw = 8
        for k, cw in enumerate((0x06, 0x07, 0x0F)):  # shutdown, switch on, enable operation
            self.rpdo(k * T, start, cw)
            self.sync(k * T)
        assert d.state == "OPERATION ENABLED"

    def _frame(self, t, cob, data):
        self.drive.clock = t
        self.net.notify(cob, data, t)
        self.demands.append((t, self.drive.pos_demand))

    def rpdo(self, t, target, cw=0x0F, tag=None):
        data = struct.pack("<Hi", cw, round(target))
        if self.tagged:
            data += bytes([self.count % 240 + 1 if tag is None else tag])
        self._frame(t, 0x201, data)

    def sync(self, t, counter=None):
        if self.counter:
            self.count = self.count % 240 + 1 if counter is None else counter
            self._frame(t, 0x080, bytes([self.count]))
        else:
            self._frame(t, 0x080, b"")

    def tick(self, t):
        self.drive.tick(t)
        self.demands.append((t, self.drive.pos_demand))


def test_the_audits_burst_script_keeps_every_demand_on_the_ramp():
    """The issue's script: a 20-counts-a-cycle ramp, and 8 counterless SYNCs without a
    fresh target sent behind the cycle's SYNC at cycles 20, 30, 40 and 45-50 (the code
    before gave 1040, 80, 6960, -41040, 295120, -2057840 counts). Every demand is within 1
    count of the ramp, 20 counts/ms, at the last SYNC (between SYNCs the demand is that of
    the last one, as long as none is overdue), and the bursts are counted."""
    bench = Bench()
    t0 = 2 * T  # the cycle of enable operation: the ramp starts at 0 there
    ramp = []  # (t, demand, the ramp at the last SYNC)
    for n in range(1, 61):
        t = t0 + n * T
        bench.rpdo(t - 0.2 * T, 20 * n)
        burst = n in (20, 30, 40) or 45 <= n <= 50
        syncs = [t] + ([t + j * 1e-5 for j in range(1, 9)] if burst else [])
        for ts in syncs:  # 10 us apart, as python-can catches up
            bench.sync(ts)
            ramp.append((ts, bench.drive.pos_demand, 20 * (ts - t0) / T))
        bench.tick(t + 0.5 * T)
        ramp.append((t + 0.5 * T, bench.drive.pos_demand, 20 * (syncs[-1] - t0) / T))
    worst = max(abs(d - r) for t, d, r in ramp)
    assert worst <= 1.0, [x for x in ramp if abs(x[1] - x[2]) > 1.0][:5]
    drive = bench.drive
    assert drive.state == "OPERATION ENABLED" and drive.error_code == 0
    assert drive.sync_bursts == 9 * 8 and drive.missed_rpdo == 9 * 8
    bursts = [e for e in drive.events.as_list() if e["kind"] == "sync_burst"]
    assert len(bursts) == 9  # one event a burst, every early SYNC counted
    # nothing clamped but the slope at the ramp's start, a step from rest to 20,000 counts/s:
    # 0x60C5 lets it change by a_max T + 2 counts / T = 3,276 counts/s a period, 6 periods
    assert drive.demand_limited == {"position": 0, "velocity": 0, "acceleration": 6, "hold": 0}


def test_a_burst_after_a_stall_is_no_rpdo_timeout_and_real_loss_is():
    """A master stalled for 60 ms (12 periods) catches up: 12 SYNCs 10 us apart, its RPDO
    sender behind them. That is no lost target (the SYNCs without one span 0.1 ms); SYNCs
    at the period without a target are: the fault (EMCY 0x8250) comes at the SYNC after
    max_missed_rpdo (10, REALTIME_SUPERVISION) of them, 10 periods after the first."""
    bench = Bench()
    t0 = 2 * T
    for n in range(1, 11):
        bench.rpdo(t0 + n * T - 0.2 * T, 20 * n)
        bench.sync(t0 + n * T)
    t_stall = t0 + 22 * T  # no frame for 12 periods, then the catch-up
    for j in range(12):
        bench.sync(t_stall + j * 1e-5)
    drive = bench.drive
    assert drive.state == "OPERATION ENABLED" and drive.missed_rpdo == 12
    bench.rpdo(t_stall + 2e-4, 20 * 23)  # the RPDO sender catches up too
    for n in range(23, 26):
        bench.sync(t0 + n * T)
        bench.rpdo(t0 + n * T + 0.8 * T, 20 * (n + 1))
    assert drive.state == "OPERATION ENABLED" and drive.error_code == 0
    # now the targets stop (the last sent latches at t1) and the SYNCs go on at the period
    t1 = t0 + 26 * T
    for j in range(11):
        bench.sync(t1 + j * T)
    assert drive.state == "OPERATION ENABLED"  # 10 SYNCs without a target, 9 periods
    bench.sync(t1 + 11 * T)
    assert drive.error_code == 0x8250 and drive.state in ("FAULT REACTION ACTIVE", "FAULT")


def test_a_stalled_process_gets_the_demand_held_at_the_rpdo_timeouts_horizon():
    """The whole process stalls for 20 periods (master and drive alike: the drive's own
    ticks stop, so its SYNC supervision does not count that time) while the axis moves at
    20 counts a period. At the first tick after the stall the drive dead-reckons no further
    than max_missed_rpdo periods (10, as a rack's) past the last real target: 400 counts,
    not the 600 that 20 periods of the ramp would give."""
    bench = Bench()
    t0 = 2 * T
    for n in range(1, 11):
        bench.rpdo(t0 + n * T - 0.2 * T, 20 * n)
        bench.sync(t0 + n * T)
    last = t0 + 10 * T
    for k in range(1, 5):
        bench.tick(last + k * 0.25 * T)
    bench.tick(last + 20 * T)
    drive = bench.drive
    assert drive.state == "OPERATION ENABLED" and drive.error_code == 0
    assert drive.pos_demand == pytest.approx(200 + 10 * 20, abs=1e-6)
    bench.tick(last + 20.25 * T)
    assert drive.pos_demand == pytest.approx(400, abs=1e-6)  # held there


def test_a_late_sync_behind_the_extrapolation_holds():
    """SYNC 9 lost and SYNC 10 0.6 periods late: from 1.5 periods without SYNC on, the drive
    dead-reckons on the ramp's slope, so SYNC 10's target (the ramp at its nominal time) is
    behind the demand: the demand holds until the ramp passes it, and never steps back.
    (A ramp of 3 counts a period: from rest, 0x60C5 lets the slope reach it at once.)"""
    bench = Bench()
    slope = 3  # counts a period
    events = [(2 * T + k * 0.25 * T, "tick", None) for k in range(4 * 22)]  # as a rack ticks
    for n in range(1, 21):
        t = 2 * T + n * T + (0.6 * T if n == 10 else 0.0)
        events.append((t - 0.1 * T, "rpdo", slope * n))
        if n != 9:
            events.append((t, "sync", None))
    t_late = 2 * T + 10.6 * T
    for t, kind, target in sorted(events, key=lambda e: e[0]):
        if kind == "tick":
            bench.tick(t)
        elif kind == "rpdo":
            bench.rpdo(t, target)
        else:
            bench.sync(t)
    d = [x for _, x in bench.demands]
    steps = [b - a for a, b in zip(d, d[1:], strict=False)]
    assert min(steps) >= -1e-9  # never back
    held = dict(bench.demands)[t_late]
    # dead reckoning had the demand at SYNC 8's 24 counts + 3 counts/ms x 2.5 ms at the
    # last tick before SYNC 10, 1.5 counts ahead of its target: held there
    assert held == pytest.approx(24 + 3 * 2.5) and held - slope * 10 > 1.0
    assert bench.drive.demand_limited["hold"] >= 1 and bench.drive.sync_gaps == 1
    assert dict(bench.demands)[22 * T] == pytest.approx(slope * 20, abs=1e-9)  # on the ramp


@pytest.mark.parametrize("fraction, worst, periods", [(1.0, 5.0, 2), (0.5, 2.0, 1), (0.1, 0.0, 0)])
def test_a_real_reversal_is_followed(fraction, worst, periods):
    """A turn at a fraction of 0x60C5 (targets on a parabola through its top at 40 ms, a
    clean bus): the demand is the target everywhere but in the first periods after the top,
    where the direction of motion has not turned yet and the demand held: at a_max for 2
    periods, up to 5 counts ahead (hil_mock.csp.motion_direction)."""
    a = fraction * REFERENCE_JOINT.counts()[3]
    bench = Bench()
    t_top = 40 * T
    off = []
    for k in range(1, 81):
        target = 0.5 * a * t_top**2 - 0.5 * a * (k * T - t_top) ** 2
        bench.rpdo(2 * T + k * T - 0.3 * T, target)
        bench.sync(2 * T + k * T)
        off.append((k, bench.drive.pos_demand - round(target)))
    off = [(k, x) for k, x in off if x != 0.0]
    assert len(off) == periods and all(41 <= k <= 43 and 0 < x <= worst for k, x in off), off
    assert bench.drive.demand_limited["hold"] == periods


def test_the_demand_is_clamped_to_the_drives_limits():
    lo, hi, v_max, a_max = REFERENCE_JOINT.counts()
    bench = Bench(start=hi - 5000)
    drive = bench.drive
    # a step of 5000 counts: the demand moves at v_max (638 counts a period), not at once
    bench.rpdo(3 * T, hi - 5000 + 5000)
    bench.sync(3 * T)
    assert drive.pos_demand == pytest.approx(hi - 5000 + v_max * T + 1)
    assert drive.vel_demand == v_max and drive.demand_limited["velocity"] == 1
    # beyond the software position limit: the demand stops at it
    for n in range(4, 20):
        bench.rpdo(n * T, hi + 10_000)
        bench.sync(n * T)
    assert drive.pos_demand == hi and drive.demand_limited["position"] >= 1
    limited = [e["detail"] for e in drive.events.as_list() if e["kind"] == "demand_limited"]
    assert any(x.startswith("velocity") for x in limited)
    assert any(x.startswith("position") for x in limited)


def test_a_limit_of_zero_is_refused_and_a_new_limit_acts_at_once():
    from canopen.sdo import SdoAbortedError

    bench = Bench()
    sdo = bench.drive.node.sdo
    with pytest.raises(SdoAbortedError) as err:
        sdo[0x607F].raw = 0
    assert err.value.code == 0x06090032  # value too low
    sdo[0x607F].raw = 1000  # 1 count a ms
    bench.rpdo(3 * T, 50)
    bench.sync(3 * T)
    assert bench.drive.pos_demand == pytest.approx(2.0)  # 1 count a period, + 1 of rounding


# ---------------------------------------------------------------- any SYNC timing
CLEAN_CYCLES = 400  # at most, after the disturbed ones
SYNC_KINDS = ("on time", "jitter", "late", "lost", "burst", "repeat")
RPDO_KINDS = ("fresh", "lost", "twice", "after its SYNC", "a period late")


@st.composite
def timings(draw):
    """A master's ramp and what the wire does to each of its cycles."""
    n = draw(st.integers(8, 40))
    clean = [k % 6 == 5 for k in range(n)]  # a clean cycle every 6th: no fault by design
    syncs = draw(st.lists(st.sampled_from(SYNC_KINDS), min_size=n, max_size=n))
    rpdos = draw(st.lists(st.sampled_from(RPDO_KINDS), min_size=n, max_size=n))
    return {
        "mode": draw(st.sampled_from(("no counter", "counter", "tagged"))),
        "direction": draw(st.sampled_from((1, -1))),
        "slope": draw(st.floats(0.0, 0.95)),  # of v_max
        "syncs": ["on time" if c else x for c, x in zip(clean, syncs, strict=True)],
        "rpdos": ["fresh" if c else x for c, x in zip(clean, rpdos, strict=True)],
        "jitter": draw(st.lists(st.floats(-0.45, 0.45), min_size=n, max_size=n)),
        "late": draw(st.lists(st.floats(0.5, 3.0), min_size=n, max_size=n)),
        "burst": draw(st.lists(st.integers(1, 8), min_size=n, max_size=n)),
    }


def ramp(timing, v, k):
    """The master's target for its cycle k [counts]: a ramp at v [counts/s] from rest, with
    a step in velocity (our master: a late target is discarded by its SYNC counter) or, for
    a master that maps no 0x2002, within the drive's acceleration limit (a late target is
    latched: it is the trajectory's own steps that tell it from a real one)."""
    t = (k + 1) * T
    if timing["mode"] == "tagged" or v == 0.0:
        return v * t
    a = 0.9 * REFERENCE_JOINT.counts()[3] * (1.0 if v > 0 else -1.0)
    t_acc = v / a
    return 0.5 * a * t * t if t <= t_acc else 0.5 * a * t_acc * t_acc + v * (t - t_acc)


def frames_of(timing, v):
    """(t, kind, cycle, value) of every frame a master's cycles make, in time order
    (targets on the nominal ramp), ticks every half period. The master numbers its SYNCs in
    the order it sends them, cycle k's ``counter(k)``: a late one arrives after newer ones,
    and a burst repeats the frame it catches up with (python-can's periodic sender)."""
    events = []
    t0 = 3 * T  # the bench enabled the drive at 2 T
    n = len(timing["syncs"])
    kinds = list(zip(timing["syncs"], timing["rpdos"], strict=True))
    kinds += [("on time", "fresh")]  # the RPDO of a period late arrives after this SYNC
    for k, (sync, rpdo) in enumerate(kinds):
        nominal = t0 + k * T
        target = ramp(timing, v, k)  # the demand for this SYNC
        ts = nominal
        if k < n and sync == "jitter":
            ts += timing["jitter"][k] * T
        elif k < n and sync == "late":
            ts += timing["late"][k] * T
        tr = nominal - 0.3 * T
        if rpdo == "after its SYNC":
            tr = ts + 0.05 * T  # reordered behind its SYNC
        elif rpdo == "a period late":
            tr = ts + T + 0.01 * T  # arrives after the next SYNC: stale
        if rpdo != "lost":
            events.append((tr, "rpdo", k, target))
            if rpdo == "twice":
                events.append((tr + 1e-6, "rpdo", k, target))
        events.append((ts, "lost sync" if sync == "lost" else "sync", k, None))
        if sync == "repeat":
            events.append((ts + 1e-6, "repeat", k, None))
        if sync == "burst":
            for j in range(1, timing["burst"][k] + 1):
                events.append((ts + j * 1e-5, "burst", k, None))
    events += [(t0 + (j + 0.4) * 0.5 * T, "tick", None, None) for j in range(2 * len(kinds))]
    events.sort(key=lambda e: e[0])
    return events


def counter(k):
    """The SYNC counter of cycle k (the bench's enable sequence sent SYNCs 1, 2, 3)."""
    return (k + 3) % 240 + 1


def run_timing(timing):
    lo, hi, v_max, a_max = REFERENCE_JOINT.counts()
    v = timing["direction"] * timing["slope"] * v_max
    counted = timing["mode"] != "no counter"
    bench = Bench(counter=counted, tagged=timing["mode"] == "tagged")
    latches = []  # (t, target latched, demand before, demand after, index in demands)
    drive = bench.drive
    got = []
    drive.on_latch = lambda t, raw: got.append(struct.unpack_from("<i", raw, 2)[0])
    events = frames_of(timing, v)
    for t, kind, k, target in events:
        if kind == "rpdo":
            bench.rpdo(t, target, tag=counter(k))
        elif kind == "tick":
            bench.tick(t)
        elif kind != "lost sync":
            before, seen = drive.pos_demand, len(got)
            bench.sync(t, counter(k) if counted else None)
            if len(got) > seen:
                latches.append((t, got[-1], before, drive.pos_demand, len(bench.demands) - 1))
    # then a clean bus until the demand is on the ramp for 5 SYNCs in a row: a lag (v_max
    # kept a step from being taken) is made up at v_max - |v| at least
    last_cycle = max(e[2] for e in events if e[2] is not None)
    k = max(last_cycle + 1, math.ceil((events[-1][0] - 3 * T) / T + 1))
    k_end = k + CLEAN_CYCLES
    on_ramp = 0
    while on_ramp < 5 and k < k_end:
        t = 3 * T + k * T
        bench.tick(t - 0.5 * T)
        bench.rpdo(t - 0.3 * T, ramp(timing, v, k), tag=counter(k))
        before, seen = drive.pos_demand, len(got)
        bench.sync(t, counter(k) if counted else None)
        if len(got) == seen:
            break  # no target latched: the drive is out of CSP (check_timing says why)
        latches.append((t, got[-1], before, drive.pos_demand, len(bench.demands) - 1))
        on_ramp = on_ramp + 1 if drive.pos_demand == pytest.approx(got[-1], abs=1.0) else 0
        k += 1
    return bench, latches, v, v_max


def check_timing(timing):
    bench, latches, v, v_max = run_timing(timing)
    drive = bench.drive
    direction = timing["direction"]
    where = f"{timing}"
    assert drive.state == "OPERATION ENABLED", f"{where}: {drive.events.as_list()[-3:]}"
    demands = bench.demands
    # never a step back by more than a count; never faster than v_max since the demand
    # last changed (+ the rounding of a target)
    changed = demands[0]
    for (_, d1), (t2, d2) in zip(demands, demands[1:], strict=False):
        assert (d2 - d1) * direction >= -1.0 - 1e-9, f"{where}: back {d2 - d1} at {t2}"
        if d2 != d1:
            bound = v_max * (t2 - changed[0]) + 1.0 + 1e-6
            assert abs(d2 - changed[1]) <= bound, f"{where}: fast at {t2}"
            changed = (t2, d2)
    # at a real target the demand takes it, unless that would step back (then it holds, or
    # comes back a count) or outrun v_max (then it moves at v_max): never beyond the target
    for t, target, before, after, _ in latches:
        ahead = (target - before) * direction
        assert (after - target) * direction <= max(0.0, -ahead) + 1e-9, f"{where}: at {t}"
        if -1.0 <= ahead <= 1.0:
            assert after == pytest.approx(target, abs=1e-9), f"{where}: at {t}"
    # from each real target to the next: within [L, L + v_max dt], L where the target put
    # the demand, dt the time since (or, where L is ahead of a target that stopped, down to
    # that target, a count at a time)
    marks = [(index, t, after, target) for t, target, _, after, index in latches]
    i = -1
    for j, (t, d) in enumerate(demands):
        while i + 1 < len(marks) and marks[i + 1][0] <= j:
            i += 1
        if i >= 0:
            _, t_l, l_pos, target = marks[i]
            lead = (d - l_pos) * direction
            floor = min(0.0, (target - l_pos) * direction)
            assert floor - 1e-9 <= lead <= v_max * (t - t_l) + 1e-6, f"{where}: {d} at {t}"
    # on a clean bus the demand is back on the ramp: nothing ran away
    assert demands[-1][1] == pytest.approx(latches[-1][1], abs=1.0), where


@settings(
    max_examples=cases(1000),
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(timings())
def test_any_sync_timing_keeps_the_demand_on_the_targets(timing):
    """Bursts, gaps, jitter, repeats, reordered, lost, doubled and late RPDOs, with and
    without the SYNC counter and the target SYNC counter: the demand never steps back by
    more than 1 count, never moves faster than v_max, stays within [last target, last target
    + v_max dt] and is back on the ramp once the bus is clean."""
    check_timing(timing)


def test_the_property_holds_on_a_hand_picked_worst_case():
    # a gap of 3 periods, then a burst of 8, on a ramp at 95 % of v_max, no counter
    n = 12
    timing = {
        "mode": "no counter",
        "direction": 1,
        "slope": 0.95,
        "syncs": ["on time"] * 4 + ["late", "burst"] + ["on time"] * 6,
        "rpdos": ["fresh"] * 5 + ["a period late"] + ["fresh"] * 6,
        "jitter": [0.0] * n,
        "late": [3.0] * n,
        "burst": [8] * n,
    }
    check_timing(timing)
    assert math.isfinite(run_timing(timing)[0].drive.pos_demand)
