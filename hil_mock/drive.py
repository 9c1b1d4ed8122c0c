"""A mock CiA 402 servo drive in CSP: CiA 301, CiA 402 and CSP put together, SYNC by SYNC.

``Cia402Drive`` is the CANopen node (``hil_mock.cia301``: NMT, SDO, heartbeat, SYNC and
PDOs), the CiA 402 device on it (``hil_mock.cia402``: state machine, statusword, faults,
stopping ramps) and cyclic synchronous position mode (``hil_mock.csp``: the demand made of
the targets). At SYNC it applies the RPDO data, latches the CSP target and answers with
its TPDOs; between SYNCs its ticks run the heartbeat, the SYNC supervision (dead
reckoning, then a SYNC-loss fault) and the ramps.

No stale target reaches the axis: a target for an older SYNC (stale) and one outside the
synchronous window 0x1007 (window) are discarded (CiA 301's checks, ``hil_mock.cia301``),
each an event ("rpdo_discarded") counted in ``discarded_rpdo`` by reason. The demand never
runs away: CSP interpolates by time and clamps it to 0x607D, 0x607F and 0x60C5
(``hil_mock.csp``); each time a limit acts it is counted in ``demand_limited`` by reason,
and it is an event ("demand_limited") where it begins to act. A SYNC burst or gap is an
event ("sync_burst", "sync_gap") where it begins, counted in ``sync_bursts`` (SYNCs that
came early) and ``sync_gaps``.
"""

from __future__ import annotations

import math
from typing import Any

from canopen.sdo import SdoAbortedError

from hil_mock.cia301 import EMCY_RPDO_TIMEOUT
from hil_mock.cia402 import EMCY_SYNC_LOSS, OE, Cia402Device
from hil_mock.csp import (
    BURST_FRACTION,
    DIRECTION_TARGETS,
    GAP_FACTOR,
    RATE_ALLOWANCE_COUNTS,
    CspLimits,
    Reference,
    dead_reckoned,
    limited_demand,
    motion_direction,
    reference_slope,
    servo_demands,
)
from hil_mock.events import EventLog
from hil_mock.od import MODE_CSP

__all__ = ["Cia402Drive", "REALTIME_SUPERVISION"]

# Supervision on the wall clock (a drive hosted by a Python process on a shared machine):
# dead-reckon after 1.5 periods without SYNC, fault after 10, ride out 10 missing targets,
# and discount stalls of the whole process (gaps of more than 3 periods between ticks).
REALTIME_SUPERVISION: dict[str, Any] = {
    "sync_late_factor": 1.5,
    "sync_loss_periods": 10.0,
    "max_missed_rpdo": 10,
    "stall_periods": 3.0,
}


class Cia402Drive(Cia402Device):
    """One servo axis: a CiA 402 drive in CSP on a canopen LocalNode.

    Parameters
    ----------
    node_id : int in 1..127
    servo_substeps : int >= 1, internal servo ticks per SYNC period (K in ``hil_mock.csp``)
    initial_position_counts : int, the axis' position at power-on [counts]
    events : EventLog or None, where the drive records its own fault causes
    sync_late_factor : float > 0, a SYNC later than this many periods makes the drive
        dead-reckon on the commanded slope (0.5 in virtual time, where ticks land exactly
        on the cycle instants; 1.5 in real time, to ride out jitter)
    sync_loss_periods : float > 0, no SYNC for this many periods in OPERATION ENABLED is
        a SYNC-loss fault (EMCY 0x8700); 2.5 means the third missing SYNC
    max_missed_rpdo : int >= 1, the drive faults with an RPDO timeout (EMCY 0x8250) at a
        SYNC after more than this many SYNCs in a row without a fresh target, spanning more
        than this many periods less a half (a burst of SYNCs is no lost target)
    stall_periods : float > 1 or None, real time only: a gap of more than this many
        periods between two of the drive's own ticks means the drive itself was not
        running (the host or the interpreter stalled the whole process, master and drives
        alike); that time, less one period, does not count against the SYNC producer in
        SYNC-loss supervision. None (virtual time, where ticks come every period): all
        time counts

    Notes
    -----
    The axis position comes from outside (``set_actual``, e.g. a co-simulated plant) or,
    if never set, from an ideal servo that follows the demand exactly.
    """

    def __init__(
        self,
        node_id: int,
        *,
        servo_substeps: int = 4,
        initial_position_counts: int = 0,
        events: EventLog | None = None,
        sync_late_factor: float = 0.5,
        sync_loss_periods: float = 2.5,
        max_missed_rpdo: int = 3,
        stall_periods: float | None = None,
    ) -> None:
        super().__init__(
            node_id,
            servo_substeps=servo_substeps,
            initial_position_counts=initial_position_counts,
            events=events,
        )
        self.sync_late_factor = float(sync_late_factor)
        self.sync_loss_periods = float(sync_loss_periods)
        self.max_missed_rpdo = int(max_missed_rpdo)
        self.stall_periods = None if stall_periods is None else float(stall_periods)
        self._reset_state()

    # ------------------------------------------------------------------ state
    def _reset_state(self) -> None:
        super()._reset_state()
        self.reference = Reference(self._initial_position)  # through the last real target
        self._t_demand: float | None = None  # when the demand was last made [s]
        # the first SYNC without a target since the last real one [s] (None: none missed)
        self._missing_since: float | None = None
        self._last_tick: float | None = None
        self.stalled_s = 0.0  # time since the last SYNC the drive itself was not running
        self._consecutive_missed = 0
        self.on_latch = None  # callable (t, raw RPDO bytes) on every latched target, or None
        self.demand_limited = {"position": 0, "velocity": 0, "acceleration": 0, "hold": 0}
        self._acting: set[str] = set()  # the limits that acted at the last update
        self._direction = 0  # the direction of motion (hil_mock.csp.motion_direction)
        # the last real targets, newest first (the direction of motion is made of them)
        self._recent = [float(self._initial_position)] * DIRECTION_TARGETS
        self.sync_bursts = 0  # SYNCs sooner than BURST_FRACTION periods after the last
        self.sync_gaps = 0  # SYNCs later than GAP_FACTOR periods after the last
        self._in_burst = False
        self._limits: CspLimits | None = None

    def _boot(self, t: float) -> None:
        super()._boot(t)
        self.reference = Reference(round(self.pos_demand))  # the axis stays where it was

    def _enter_oe(self) -> None:
        # CSP starts from the demand the axis has been held at, at rest: no step
        super()._enter_oe()
        self.reference = Reference(self.pos_demand)
        self._t_demand = self.clock
        self._missing_since = None
        self._consecutive_missed = 0
        self._acting = set()
        self._direction = 0
        self._recent = [self.pos_demand] * DIRECTION_TARGETS

    def _on_application_write(self, index: int, subindex: int, data: bytes) -> None:
        if index in (0x607D, 0x607F, 0x60C5):
            if index != 0x607D and int.from_bytes(data[:4], "little") == 0:
                raise SdoAbortedError(0x06090032)  # value too low: a limit of 0 stops the axis
            self._limits = None
        super()._on_application_write(index, subindex, data)

    @property
    def limits(self) -> CspLimits:
        """The limits CSP clamps the demand to: 0x607D, 0x607F, 0x60C5 [counts, /s, /s^2]."""
        limits = self._limits
        if limits is None:
            limits = self._limits = CspLimits(
                float(self._param(0x607D, 1)),
                float(self._param(0x607D, 2)),
                float(self._param(0x607F)),
                float(self._param(0x60C5)),
            )
        return limits

    # ------------------------------------------------------------------ SYNC
    def on_sync(self, t: float, counter: int | None = None) -> None:
        """SYNC at time t [s]: apply RPDO data, latch the CSP target, send the TPDOs.

        ``counter`` is the SYNC counter (CiA 301, 0x1019 > 0) or None. A SYNC with the
        counter of the last one (a repeat) or an older one (late) is ignored; without a
        counter every SYNC is a SYNC (CiA 301 gives no way to tell a repeat).
        """
        if self.node.nmt.state != "OPERATIONAL":
            return
        period = self.period_s
        previous = self.last_sync
        if not self._accept_sync(t, counter, period):
            return
        self._sync_timing(t, previous, period)
        self._advance(t)
        pending = self._pending_at_sync(counter)
        target_cob = self._pdo.target_cob  # None: no RPDO maps the target
        target_raw = None if target_cob is None else pending.get(target_cob)
        csp = self.state == OE and self.mode == MODE_CSP
        self._apply_pending(pending)
        # the velocity offset belongs to the target it came with: without it, the slope
        ff_cob = self._pdo.feedforward_cob
        fresh_ff = target_raw is not None and ff_cob is not None and ff_cob in pending
        if csp:
            self._count_missing_rpdos(pending)
        pending.clear()
        if self.state == OE and self.mode == MODE_CSP:
            self._latch(t, target_raw, fresh_ff)
        elif not self._external_actual:
            self.actual_pos, self.actual_vel = self.pos_demand, self.vel_demand
        self.last_sync = t
        self.stalled_s = 0.0
        self._t_motion = t
        self._check_following_error(t)
        self._send_sync_tpdos(t)

    def _sync_timing(self, t: float, previous: float | None, period: float) -> None:
        """A SYNC at t [s], the one before at ``previous``: count and log bursts and gaps."""
        if previous is None:
            self._in_burst = False
            return
        gap = t - previous
        if gap < BURST_FRACTION * period:
            self.sync_bursts += 1
            if not self._in_burst:
                self._in_burst = True
                self.events.record(
                    t,
                    self.node_id,
                    "sync_burst",
                    f"SYNC {gap * 1e3:.3f} ms after the last (period {period * 1e3:g} ms)",
                )
            return
        self._in_burst = False
        if gap > GAP_FACTOR * period:
            self.sync_gaps += 1
            self.events.record(
                t,
                self.node_id,
                "sync_gap",
                f"no SYNC for {gap * 1e3:.3f} ms (period {period * 1e3:g} ms)",
            )

    def _latch(self, t: float, target_raw: bytes | None, fresh_ff: bool) -> None:
        """CSP at the SYNC at t [s]: a fresh target (``target_raw`` not None) moves the
        reference; the demand is made of the reference (``hil_mock.csp``), interpolated
        over the servo ticks."""
        previous = self.pos_demand
        limits = self.limits
        acting: list[tuple[str, str]] = []
        if target_raw is not None:
            self._consecutive_missed = 0
            self._missing_since = None
            if self.on_latch is not None:
                self.on_latch(t, target_raw)
            sent = float(self._stored_int(0x607A))
            new = min(max(sent, limits.position_min), limits.position_max)
            if new != sent:
                acting.append(("position", f"target {sent:.0f} outside 0x607D"))
            offset = float(self._stored_int(0x60B1)) if fresh_ff else None
            slope, reason = reference_slope(new, self.reference, t, self.period_s, limits, offset)
            if reason is not None:
                acting.append((reason, f"slope limited to {slope:.0f} counts/s"))
            self.reference = Reference(new, t, slope)
            self._direction = motion_direction(self._direction, new, self._recent[-1])
            self._recent = [new, *self._recent[:-1]]
        else:
            self._consecutive_missed += 1  # no fresh target: dead reckoning
            if self._missing_since is None:
                self._missing_since = t
        held = self._make_demand(t, acting, fresh=target_raw is not None)
        self.servo_trace = servo_demands(previous, self.pos_demand, self.servo_substeps)
        acc = 0.0
        if fresh_ff and self._pdo.acceleration_mapped and not held:
            acc = float(self._stored_int(0x2001))
            if abs(acc) > limits.acceleration:
                acc = limits.acceleration if acc > 0 else -limits.acceleration
                self._note_limit("acceleration", t, f"acceleration offset limited to {acc:.0f}")
        self.acc_demand = acc
        # an RPDO timeout by SYNCs and by the time they span: a burst of SYNCs (the
        # master's sender catching up after a stall, its RPDO sender not yet) is no lost
        # target; SYNCs without one for max_missed_rpdo periods are
        missing_s = 0.0 if self._missing_since is None else t - self._missing_since
        if (
            self._consecutive_missed > self.max_missed_rpdo
            and missing_s > (self.max_missed_rpdo - 0.5) * self.period_s
        ):
            self.raise_fault(
                EMCY_RPDO_TIMEOUT,
                t,
                f"no target for {self._consecutive_missed} SYNCs, {missing_s * 1e3:.1f} ms",
            )

    def _make_demand(
        self, t: float, acting: list[tuple[str, str]] | None = None, fresh: bool = False
    ) -> bool:
        """The demand at t [s] of the reference, limited (``hil_mock.csp.limited_demand``;
        ``fresh``: a real target was just latched); the limits that acted (``acting``, and
        the demand's own) counted and logged where they begin. Returns whether the demand
        was held or rate-limited."""
        ref = self.reference
        limits = self.limits
        before = self.pos_demand
        t0 = t if self._t_demand is None else self._t_demand
        allowance = RATE_ALLOWANCE_COUNTS if fresh else 0.0
        # dead reckoning up to the RPDO timeout's horizon, never on beyond it
        horizon = self.max_missed_rpdo * self.period_s
        wanted = dead_reckoned(ref, t, self._direction, horizon)
        demand, reason = limited_demand(
            before, t0, wanted, self._direction, ref.slope, t, limits, allowance
        )
        self.pos_demand = demand
        self._t_demand = t
        if reason is None or reason == "position":
            self.vel_demand = ref.slope if reason is None else 0.0
        elif reason == "hold":
            self.vel_demand = 0.0  # the demand stands (or creeps) while the reference catches up
        else:  # rate-limited: the demand moves at the max profile velocity, if at all
            self.vel_demand = math.copysign(limits.velocity, demand - before) * (demand != before)
        now = acting or []
        if reason is not None:
            now.append((reason, f"demand {demand:.0f}, reference {wanted:.0f}"))
        for name, detail in now:
            self._note_limit(name, t, detail)
        self._acting = {name for name, _ in now}
        if not self._external_actual:
            self.actual_pos, self.actual_vel = self.pos_demand, self.vel_demand
        return reason in ("hold", "velocity")

    def _note_limit(self, name: str, t: float, detail: str) -> None:
        """A limit acted at t [s]: counted; an event where it begins to act."""
        self.demand_limited[name] += 1
        if name not in self._acting:
            self._acting.add(name)
            self.events.record(t, self.node_id, "demand_limited", f"{name}: {detail}")

    # ------------------------------------------------------------------ time
    def tick(self, t: float) -> None:
        """Time passes to t [s]: heartbeat producer and consumer, SYNC supervision, ramps."""
        self.clock = t
        if self.stall_periods is not None:
            last, self._last_tick = self._last_tick, t
            if last is not None and t - last > self.stall_periods * self.period_s:
                self.stalled_s += t - last - self.period_s
        nmt = self.node.nmt.state
        self._heartbeat(t, nmt)
        if nmt == "OPERATIONAL" and self.state == OE and self.last_sync is not None:
            self._supervise_sync(t)
        self._advance(t)
        if self.state == OE:
            self._check_following_error(t)
        if nmt == "OPERATIONAL" and self._pdo.tpdo_mode:
            self._async_tpdos(t)

    def _supervise_sync(self, t: float) -> None:
        """No SYNC since the last one, t [s] now: dead-reckon once it is late, fault once
        it is lost."""
        assert self.last_sync is not None  # supervised after a SYNC only
        period = self.period_s
        late = t - self.last_sync
        if late > self.sync_late_factor * period and self.mode == MODE_CSP:
            # no SYNC this period: on along the reference, by the time since its target
            self._make_demand(t)
        # SYNC supervision over the communication cycle period 0x1006 (CiA 301), the
        # interpolation period where it is 0
        sync_period = self._param(0x1006) * 1e-6 or period
        if late - self.stalled_s > self.sync_loss_periods * sync_period:
            self.raise_fault(EMCY_SYNC_LOSS, t, f"no SYNC for {late * 1e3:.1f} ms")
