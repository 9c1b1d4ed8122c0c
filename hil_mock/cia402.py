"""The CiA 402 device profile of the mock drive: state machine, statusword, faults, ramps.

The state machine is driven by the controlword; faults come with their EMCY; quick stop
and fault reaction ramp the demand to rest.

The state machine is a table (``TRANSITIONS``, (state, command) -> (next state, transition
number)) over the commands a controlword codes (``CONTROLWORD_COMMANDS``); a fault
(``Cia402Device.raise_fault``) enters FAULT REACTION ACTIVE with an EMCY, 0x603F and
0x1001 set, and leaves FAULT on the rising edge of controlword bit 7 once its cause is
gone. In QUICK STOP ACTIVE and FAULT REACTION ACTIVE the position demand decelerates at
the quick stop deceleration 0x6085 from its last velocity to rest (trapezoidal in the
velocity, so the position has no kink), then the drive goes on to SWITCH ON DISABLED
(quick stop options 0-4) or FAULT (transition 14). A lost connection (heartbeat, NMT)
acts by the abort connection option code 0x6007.
"""

from __future__ import annotations

import math
import struct
from typing import ClassVar

from canopen.sdo import SdoAbortedError

from hil_mock.cia301 import EMCY_COMMUNICATION, Cia301Node
from hil_mock.events import EventLog
from hil_mock.od import MODE_CSP, build_od, check_node_id
from hil_mock.pdo import LiveGetter

__all__ = [
    "Cia402Device",
    "STATES",
    "statusword_for",
    "controlword_command",
    "CONTROLWORD_COMMANDS",
    "TRANSITIONS",
    "SUPPORTED_MODES",
    "EMCY_FOLLOWING_ERROR",
    "EMCY_SYNC_LOSS",
    "EMCY_DRIVE_FAULT",
]

# CiA 402 state names, spelt as canopen.profiles.p402.State402 spells them.
NOT_READY = "NOT READY TO SWITCH ON"
SOD = "SWITCH ON DISABLED"
RTSO = "READY TO SWITCH ON"
SO = "SWITCHED ON"
OE = "OPERATION ENABLED"
QSA = "QUICK STOP ACTIVE"
FRA = "FAULT REACTION ACTIVE"
FAULT = "FAULT"
STATES = (NOT_READY, SOD, RTSO, SO, OE, QSA, FRA, FAULT)

# Statusword bits 0-6 per state (CiA 402 table "state coding"); bit 4 voltage enabled.
_SW_STATE = {
    NOT_READY: 0x0000,
    SOD: 0x0040,
    RTSO: 0x0031,
    SO: 0x0033,
    OE: 0x0037,
    QSA: 0x0017,
    FRA: 0x001F,
    FAULT: 0x0008,
}
SW_REMOTE = 1 << 9
SW_TARGET_REACHED = 1 << 10
SW_DRIVE_FOLLOWS = 1 << 12  # CSP: drive follows the command value
SW_FOLLOWING_ERROR = 1 << 13  # CSP: following error

# EMCY error codes of CiA 402 (CiA 301's are hil_mock.cia301's)
EMCY_FOLLOWING_ERROR = 0x8611  # following error
EMCY_SYNC_LOSS = 0x8700  # sync controller error (SYNC lost)
EMCY_DRIVE_FAULT = 0x2310  # continuous over current (the injected drive fault)

# Modes of operation 0x6060 the drive takes: 0 no mode, 8 CSP (0x6502 bit 7)
SUPPORTED_MODES = (0, MODE_CSP)

# Error register 0x1001 bits: 0 generic, 1 current, 4 communication, 7 manufacturer
_ERR_REG = {EMCY_DRIVE_FAULT: 0x03, EMCY_FOLLOWING_ERROR: 0x81}
_ERR_REG_COMM = 0x11


# Controlword commands (CiA 402 "command coding", bits 7, 3, 2, 1, 0): (name, mask, value),
# tested in this order. Bit 7 is 0 in every command but fault reset (its rising edge), so
# a controlword with bit 7 set is a fault reset, which acts in FAULT only.
CONTROLWORD_COMMANDS = (
    ("fault reset", 0x80, 0x80),
    ("disable voltage", 0x82, 0x00),
    ("quick stop", 0x86, 0x02),
    ("shutdown", 0x87, 0x06),
    ("switch on", 0x8F, 0x07),  # also "disable operation" from OPERATION ENABLED
    ("enable operation", 0x8F, 0x0F),
)

# The CiA 402 state machine: (state, command) -> (next state, transition number).
# Transitions 0, 1, 13 and 14 are automatic, 15 is the fault reset edge; from READY TO
# SWITCH ON, "enable operation" is "switch on" followed by transition 4. Transition 16
# holds only when the quick stop option code 0x605A is 5..8.
TRANSITIONS = {
    (SOD, "shutdown"): (RTSO, 2),
    (RTSO, "switch on"): (SO, 3),
    (RTSO, "enable operation"): (OE, 3),
    (SO, "enable operation"): (OE, 4),
    (OE, "switch on"): (SO, 5),
    (SO, "shutdown"): (RTSO, 6),
    (RTSO, "disable voltage"): (SOD, 7),
    (RTSO, "quick stop"): (SOD, 7),
    (OE, "shutdown"): (RTSO, 8),
    (OE, "disable voltage"): (SOD, 9),
    (SO, "disable voltage"): (SOD, 10),
    (SO, "quick stop"): (SOD, 10),
    (OE, "quick stop"): (QSA, 11),
    (QSA, "disable voltage"): (SOD, 12),
    (QSA, "enable operation"): (OE, 16),
}


def controlword_command(cw: int) -> str | None:
    """The CiA 402 command a controlword codes, or None (e.g. 0x0003: no command)."""
    for name, mask, value in CONTROLWORD_COMMANDS:
        if cw & mask == value:
            return name
    return None


def statusword_for(state: str) -> int:
    """The statusword bits 0-6 of a CiA 402 state (no mode-specific bits)."""
    return _SW_STATE[state]


def _int32(value: float) -> int:
    """Round and saturate to INTEGER32, as a drive's 32-bit registers do."""
    return max(-(2**31), min(2**31 - 1, round(value)))


class Cia402Device(Cia301Node):
    """A CiA 402 drive's state machine and demand on a CANopen node (a base for a mode).

    Parameters
    ----------
    node_id : int in 1..127
    servo_substeps : int >= 1, internal servo ticks per SYNC period
    initial_position_counts : int, the axis' position at power-on [counts]
    events : EventLog or None, where the drive records its own fault causes

    Notes
    -----
    The demand (``pos_demand`` [counts], ``vel_demand`` [counts/s], ``acc_demand``
    [counts/s^2]) is what the mode of operation makes of its targets; here it only
    ramps to rest. The axis position comes from outside (``set_actual``, e.g. a
    co-simulated plant) or, if never set, from an ideal servo that follows the demand.
    """

    # The objects the drive computes rather than stores, each read from the drive's state.
    _LIVE: ClassVar[dict[int, LiveGetter]] = {
        0x6041: lambda d: d.statusword,
        0x6061: lambda d: d.mode,
        0x6062: lambda d: _int32(d.pos_demand),
        0x6064: lambda d: _int32(d.actual_pos),
        0x606C: lambda d: _int32(d.actual_vel),
        0x60F4: lambda d: _int32(d.following_error),
        0x603F: lambda d: d.error_code,
        0x1001: lambda d: d.error_register,
    }

    def __init__(
        self,
        node_id: int,
        *,
        servo_substeps: int = 4,
        initial_position_counts: int = 0,
        events: EventLog | None = None,
    ) -> None:
        check_node_id(node_id)
        super().__init__(node_id, build_od(node_id), events if events is not None else EventLog())
        self.servo_substeps = int(servo_substeps)
        self._initial_position = int(initial_position_counts)

    # ------------------------------------------------------------------ state
    def _reset_state(self) -> None:
        super()._reset_state()
        self.state = NOT_READY
        self.controlword = 0
        self.mode = 0
        self.error_code = 0
        self.error_register = 0
        p = float(self._initial_position)
        self.pos_demand = p  # counts
        self.vel_demand = 0.0  # counts/s
        self.acc_demand = 0.0  # counts/s^2, the acceleration offset (feedforward) or ramp
        self.actual_pos = p
        self.actual_vel = 0.0
        self._external_actual = False
        self.following_error = 0.0
        self._fe_since: float | None = None
        self._t_motion: float | None = None
        self.fault_cause_until: float | None = None
        self.servo_trace: list[float] = []  # demand at the servo ticks of the last period
        self._period: float | None = None

    def _boot(self, t: float) -> None:
        """Power-on / reset: boot-up message, PRE-OPERATIONAL, CiA 402 to SWITCH ON DISABLED."""
        # a reset clears the OD and the drive's state but does not move the axis
        keep_pos, actual, ext = self.pos_demand, self.actual_pos, self._external_actual
        super()._boot(t)
        self.pos_demand = keep_pos
        self.actual_pos, self._external_actual = actual, ext
        self.state = SOD  # transition 1 is automatic once the drive has initialised

    def set_actual(self, pos_counts: float, vel_counts_s: float) -> None:
        """Feed the axis' measured position [counts] and velocity [counts/s] (encoder)."""
        self.actual_pos = float(pos_counts)
        self.actual_vel = float(vel_counts_s)
        self._external_actual = True

    def _on_application_write(self, index: int, subindex: int, data: bytes) -> None:
        if index == 0x60C2:
            self._period = None
        elif index == 0x6040:
            self._controlword(struct.unpack_from("<H", data)[0])
        elif index == 0x6060:
            mode = struct.unpack_from("<b", data)[0]
            if mode not in SUPPORTED_MODES:
                # CiA 402: a mode the drive does not support (0x6502) is an invalid value
                raise SdoAbortedError(0x06090030)
            self.mode = mode

    @property
    def period_s(self) -> float:
        """The SYNC / interpolation period from 0x60C2 (value * 10^index s)."""
        period = self._period
        if period is None:
            period = self._period = self._param(0x60C2, 1) * 10.0 ** self._param(0x60C2, 2)
        return period

    @property
    def statusword(self) -> int:
        """0x6041: the state's bits, remote, and the mode's bits (CSP: following, error)."""
        sw = _SW_STATE[self.state] | SW_REMOTE
        if self.state == OE and self.mode == MODE_CSP:
            sw |= SW_DRIVE_FOLLOWS
        if self._fe_since is not None or self.error_code == EMCY_FOLLOWING_ERROR:
            sw |= SW_FOLLOWING_ERROR
        if abs(self.vel_demand) < 1e-9 and self.state in (OE, QSA):
            sw |= SW_TARGET_REACHED
        return sw

    # ------------------------------------------------------------------ CiA 402 machine
    def _may_emcy(self) -> bool:
        """CiA 301: EMCY is sent in PRE-OPERATIONAL and OPERATIONAL only."""
        return self.node.nmt.state in ("PRE-OPERATIONAL", "OPERATIONAL")

    def _set_state(self, new: str) -> None:
        self.state = new

    def _controlword(self, cw: int) -> None:
        old = self.controlword
        self.controlword = cw
        s = self.state
        if s == FAULT:
            if cw & 0x80 and not old & 0x80:  # transition 15 on the rising edge
                if self.fault_cause_until is None or self.clock >= self.fault_cause_until:
                    self.error_code = 0
                    self.error_register = 0
                    self.fault_cause_until = None
                    self._fe_since = None
                    self._set_state(SOD)
                    if self.network is not None and self._may_emcy():
                        self.node.emcy.reset(0)  # CiA 301: EMCY "error reset / no error"
            return
        command = controlword_command(cw)
        step = None if command is None else TRANSITIONS.get((s, command))
        if step is None:
            return  # no transition for this command in this state (CiA 402: no change)
        new, number = step
        if number == 16 and self._param(0x605A) not in (5, 6, 7, 8):
            return  # quick stop options 0-4 leave QUICK STOP ACTIVE only to SWITCH ON DISABLED
        if new == OE:
            if s == RTSO:
                self._set_state(SO)  # transition 3, then 4
            self._enter_oe()
            return
        if s == OE:
            self.vel_demand = 0.0 if new != QSA else self.vel_demand
            self.acc_demand = 0.0 if new != QSA else self.acc_demand
        if s == QSA and new == SOD:
            self.vel_demand = 0.0
            self.acc_demand = 0.0
        self._set_state(new)
        if new == QSA:
            self._t_motion = self.clock

    def _enter_oe(self) -> None:
        """OPERATION ENABLED from the demand the axis has been held at, at rest."""
        # the plant saw that demand all along, so no step; the master reads it back as
        # actual + following error
        p = round(self.pos_demand)
        self.pos_demand = float(p)
        self.vel_demand = 0.0
        self.acc_demand = 0.0
        self._fe_since = None
        self._set_state(OE)

    def raise_fault(self, code: int, t: float, detail: str = "", cause_s: float = 0.0) -> None:
        """Enter FAULT REACTION ACTIVE with an EMCY, 0x603F and 0x1001 set (CiA 402 / 301).

        Parameters
        ----------
        code : EMCY error code
        t : time of the fault [s]
        detail : text for the event log
        cause_s : float >= 0, how long the cause persists [s]; a fault reset before then
            leaves the drive in FAULT
        """
        if self.state in (FRA, FAULT):
            return
        self.clock = t
        self.error_code = code
        self.error_register = _ERR_REG.get(code, _ERR_REG_COMM)
        self.fault_cause_until = t + cause_s if cause_s > 0 else None
        self.events.record(t, self.node_id, "drive_fault", f"0x{code:04X} {detail}".strip())
        moving = self.state in (OE, QSA)
        self._set_state(FRA)
        self._t_motion = t
        if self.network is not None and self._may_emcy():
            self.node.emcy.send(code, self.error_register)
        if not moving:
            self._set_state(FAULT)

    def _left_operational(self, t: float, nmt: str) -> None:
        """Leaving OPERATIONAL with the power stage on is a loss of the connection."""
        super()._left_operational(t, nmt)
        if self.state in (OE, QSA):  # the power stage drives the axis
            self.events.record(t, self.node_id, "nmt", f"OPERATIONAL -> {nmt} in {self.state}")
            self._abort_connection(t, EMCY_COMMUNICATION, f"NMT {nmt} while {self.state}")

    def _abort_connection(self, t: float, code: int, detail: str) -> None:
        """CiA 402 0x6007: 0 nothing, 1 fault, 2 disable voltage, 3 quick stop."""
        option = self._param(0x6007)
        if option == 1:
            self.raise_fault(code, t, detail)
        elif option == 2 and self.state in (OE, QSA, SO, RTSO):
            self._set_state(SOD)
            self.vel_demand = 0.0
            self.acc_demand = 0.0
        elif option == 3 and self.state == OE:
            self._set_state(QSA)
            self._t_motion = t

    # ------------------------------------------------------------------ time
    def _check_following_error(self, t: float) -> None:
        """Following error 0x60F4 = demand - actual; outside the window 0x6065 for the
        time out 0x6066 in OPERATION ENABLED it is a fault."""
        self.following_error = self.pos_demand - self.actual_pos
        if self.state != OE:
            self._fe_since = None
            return
        if abs(self.following_error) > self._param(0x6065):
            if self._fe_since is None:
                self._fe_since = t
            elif t - self._fe_since >= self._param(0x6066) * 1e-3 - 1e-9:
                self.raise_fault(
                    EMCY_FOLLOWING_ERROR, t, f"following error {self.following_error:.0f} counts"
                )
        else:
            self._fe_since = None

    def _advance(self, t: float) -> None:
        """Move the demand to time t [s] in quick stop / fault reaction (ramp to rest)."""
        if self._t_motion is None:
            self._t_motion = t
        if self.state in (QSA, FRA):
            decel = float(self._param(0x6085))
            dt_servo = self.period_s / self.servo_substeps
            trace = []
            while self._t_motion < t - 1e-12:
                dt = min(dt_servo, t - self._t_motion)
                v = self.vel_demand
                dv = math.copysign(min(abs(v), decel * dt), v)
                # trapezoidal integration of a velocity ramp: the position has no kink
                self.pos_demand += (v - 0.5 * dv) * dt
                self.vel_demand = v - dv
                self.acc_demand = -dv / dt
                self._t_motion += dt
                trace.append(self.pos_demand)
            if trace:
                self.servo_trace = trace
            if not self._external_actual:
                self.actual_pos, self.actual_vel = self.pos_demand, self.vel_demand
            if self.vel_demand == 0.0:
                self.acc_demand = 0.0  # at rest
                if self.state == QSA and self._param(0x605A) in (0, 1, 2, 3, 4):
                    self._set_state(SOD)  # options 0-4 end in SWITCH ON DISABLED, 5-8 stay
                elif self.state == FRA:
                    self._set_state(FAULT)  # transition 14
        self._t_motion = t
