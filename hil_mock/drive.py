"""A mock CiA 402 servo drive in CSP: CiA 301, CiA 402 and CSP put together, SYNC by SYNC.

``Cia402Drive`` is the CANopen node (``hil_mock.cia301``: NMT, SDO, heartbeat, SYNC and
PDOs), the CiA 402 device on it (``hil_mock.cia402``: state machine, statusword, faults,
stopping ramps) and cyclic synchronous position mode (``hil_mock.csp``: the demand made of
the targets). At SYNC it applies the RPDO data, latches the CSP target and answers with
its TPDOs; between SYNCs its ticks run the heartbeat, the SYNC supervision (dead
reckoning, then a SYNC-loss fault) and the ramps.

No stale target reaches the axis. Three checks, each discarded RPDO an event
("rpdo_discarded") and counted in ``discarded_rpdo`` by reason: a target for an older
SYNC (stale) and one outside the synchronous window 0x1007 (window), both CiA 301's and in
``hil_mock.cia301``; a target implausible against 0x60C5 (implausible, CSP's).
"""

from __future__ import annotations

import struct
from typing import Any

from hil_mock.cia301 import EMCY_RPDO_TIMEOUT
from hil_mock.cia402 import EMCY_SYNC_LOSS, OE, Cia402Device
from hil_mock.csp import (
    commanded_slope,
    dead_reckoned,
    extrapolated_target,
    servo_demands,
    target_curvature,
)
from hil_mock.events import EventLog
from hil_mock.od import MODE_CSP, NO_ACCELERATION_LIMIT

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
    max_missed_rpdo : int >= 1, consecutive SYNCs without a fresh target before the drive
        faults with an RPDO timeout (EMCY 0x8250)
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
        p = self._initial_position
        self.target = [p, p]  # target_{n-1}, target_{n-2}
        self._last_tick: float | None = None
        self.stalled_s = 0.0  # time since the last SYNC the drive itself was not running
        self._consecutive_missed = 0
        self.on_latch = None  # callable (t, raw RPDO bytes) on every latched target, or None

    def _boot(self, t: float) -> None:
        super()._boot(t)
        self.target = [round(self.pos_demand)] * 2  # the axis stays where it was

    def _enter_oe(self) -> None:
        # CSP starts from the demand the axis has been held at: no step
        super()._enter_oe()
        p = round(self.pos_demand)
        self.target = [p, p]
        self._consecutive_missed = 0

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
        if not self._accept_sync(t, counter, period):
            return
        self._advance(t)
        pending = self._pending_at_sync(counter)
        target_cob = self._pdo.target_cob  # None: no RPDO maps the target
        csp = self.state == OE and self.mode == MODE_CSP
        target_raw = None
        if target_cob is not None:
            target_raw = pending.get(target_cob)
            if target_raw is not None and csp and self._implausible(target_raw, target_cob, t):
                del pending[target_cob]
                target_raw = None
        self._apply_pending(pending)
        fresh = target_raw is not None
        # the velocity offset belongs to the target it came with: without it, the slope
        ff_cob = self._pdo.feedforward_cob
        fresh_ff = fresh and ff_cob is not None and ff_cob in pending
        if csp:
            self._count_missing_rpdos(pending)
        pending.clear()
        if self.state == OE and self.mode == MODE_CSP:
            self._latch(t, period, target_raw, fresh_ff)
        elif not self._external_actual:
            self.actual_pos, self.actual_vel = self.pos_demand, self.vel_demand
        self.last_sync = t
        self.stalled_s = 0.0
        self._t_motion = t
        self._check_following_error(t)
        self._send_sync_tpdos(t)

    def _latch(self, t: float, period: float, target_raw: bytes | None, fresh_ff: bool) -> None:
        """CSP at the SYNC at t [s]: the fresh target (``target_raw`` not None) or the
        extrapolated one becomes the demand, interpolated over the servo ticks."""
        prev = self.pos_demand
        if target_raw is not None:
            new = self._stored_int(0x607A)
            self._consecutive_missed = 0
            if self.on_latch is not None:
                self.on_latch(t, target_raw)
        else:
            # no fresh target for this SYNC: continue the last segment's slope
            new = extrapolated_target(self.target)
            self._consecutive_missed += 1
        elapsed = period if self.last_sync is None else max(t - self.last_sync, period)
        slope = commanded_slope(new, self.target, elapsed)
        self.target = [new, self.target[0]]
        self.servo_trace = servo_demands(prev, new, self.servo_substeps)
        self.pos_demand = float(new)
        # the velocity offset 0x60B1 if the master sends it, else the commanded slope
        # (not the demand's last step: after dead reckoning the demand catches up in
        # one step, and that step is no velocity to go on with)
        self.vel_demand = float(self._stored_int(0x60B1)) if fresh_ff else slope
        ff_acc = fresh_ff and self._pdo.acceleration_mapped
        self.acc_demand = float(self._stored_int(0x2001)) if ff_acc else 0.0
        if not self._external_actual:
            self.actual_pos, self.actual_vel = self.pos_demand, self.vel_demand
        if self._consecutive_missed > self.max_missed_rpdo:
            self.raise_fault(EMCY_RPDO_TIMEOUT, t, "no target for several SYNCs")

    def _implausible(self, raw: bytes, target_cob: int, t: float) -> bool:
        """The plausibility check of a target against the max acceleration 0x60C5."""
        a_max = self._param(0x60C5)
        if a_max >= NO_ACCELERATION_LIMIT or self.last_sync is None:
            return False
        pos = 0
        for index, subindex, nbytes in self._pdo.rpdo.get(target_cob, ()):
            if (index, subindex) == (0x607A, 0):
                new = struct.unpack_from("<i", raw, pos)[0]
                break
            pos += nbytes
        else:
            return False
        dt = max(t - self.last_sync, self.period_s)
        curvature = target_curvature(new, self.target)
        if curvature <= a_max * dt * dt:
            return False
        self._discard(
            "implausible",
            f"target {new} implies {curvature / (dt * dt):.3g} inc/s^2 > 0x60C5 = {a_max}",
        )
        return True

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
        if late > self.sync_late_factor * period:
            # no SYNC this period: dead-reckon on the commanded slope, no step
            self.pos_demand = dead_reckoned(self.target, self.vel_demand, late)
            if not self._external_actual:
                self.actual_pos = self.pos_demand
        # SYNC supervision over the communication cycle period 0x1006 (CiA 301), the
        # interpolation period where it is 0
        sync_period = self._param(0x1006) * 1e-6 or period
        if late - self.stalled_s > self.sync_loss_periods * sync_period:
            self.raise_fault(EMCY_SYNC_LOSS, t, f"no SYNC for {late * 1e3:.1f} ms")
