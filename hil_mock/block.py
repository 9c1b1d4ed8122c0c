"""The CAN servo interface as a co-simulation block: setpoints in, delivered setpoints out.

Wiring (zts_fmu.blocks.contract: sampled data, zero-order hold, integer steps):

    IK --q_ref--> [CanServoBlock: master -RPDO/SYNC-> virtual CAN -> CiA 402 drives]
        --q_ref--> plant
    plant --q_actual, qd_actual--> [CanServoBlock] (encoders: position, velocity actual values)

Port names follow zts_fmu.blocks.contract.PORT_NAMES: the setpoints come in and go out as q_ref,
v_ff, a_ff (what the controller asks, then what the drives deliver).

At t_n the block runs one CAN cycle in virtual time: the master sends q_ref(t_n) in encoder
counts, SYNC, the drives latch it and answer with their actual values; the outputs are the
drives' demands at t_n. On a clean bus

    q_out_n = round(q_in_n * COUNTS_PER_RAD) / COUNTS_PER_RAD,
    |q_out_n - q_in_n| <= 0.5 / COUNTS_PER_RAD = 2.996e-6 rad  (20-bit encoder per revolution)

The output q_ref depends on the inputs q_ref, q_actual and qd_actual at the same step
(feedthrough); the plant's outputs depend
on its state only, so the loop plant -> block -> plant has no algebraic loop.

The CAN cycle T is the step h (one SYNC a step) or a whole number m of steps (T = m h,
``cycle_period_s``): the cycle runs at the steps n = k m with the inputs of that step;
at the steps between SYNCs each drive's position demand goes on from what it latched
along its own velocity and acceleration demand, a second-order hold (CSP leaves the
drive's interpolation between SYNCs to the drive; with feedforward these are the offsets
0x60B1 and 0x2001 that came with the target, without, the slope between targets):

    q_out(t_k + j h) = q_k + v_k j h + a_k (j h)^2 / 2,   v_out = v_k + a_k j h,
    a_out = a_k,   j = 1 .. m - 1

exact for setpoints that are quadratic over the cycle; otherwise within
max|d^3 q / dt^3| ((m - 1) h)^3 / 6 of them. A drive stopping on its ramp (quick stop,
fault reaction) stops there, at rest, instead of running on.

With ``wire_timing`` the bus takes the time its bits take (hil_mock.system): a cycle's
RPDOs and SYNC queue and arbitrate during its bus period [t_n, t_n + T), a target whose
SYNC is not in by t_n + T is not the demand of step n, and the drives react to late and
missing frames as they do on a real bus.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from hil_mock.errors import CanConfigError
from hil_mock.od import COUNTS_PER_RAD, JointLimits
from hil_mock.system import CanServoSystem
from hil_mock.wire import FrameRecord
from zts_fmu.blocks.contract import Block, Port, StepStatus
from zts_fmu.checks import finite_positive

__all__ = ["CanServoBlock", "QUANTISATION_RAD"]

QUANTISATION_RAD = 0.5 / COUNTS_PER_RAD  # largest rounding error of a setpoint [rad]


class CanServoBlock(Block):
    """Master and ``axes`` CiA 402 drives on a virtual CAN bus, as one block.

    Parameters
    ----------
    name : str, block name
    axes : int in 1..126
    h : float > 0, cycle period = co-simulation step [s]
    q0 : sequence of float [rad] or None (zeros), joint positions at power-on; should
        equal the plant's initial positions and q_ref at t = 0
    faults : str (fault SPEC) or None
    seed : int, seed of the fault decisions
    bitrate, fd, data_bitrate : bus model of the frame log (see CanServoSystem)
    cycle_period_s : float or None, CAN cycle (SYNC period) [s], a whole number of steps
        h (default h: one SYNC a step)
    wire_timing : bool, the bus takes the frames' bit times (see CanServoSystem)
    servo_substeps : int >= 1, drive servo ticks per cycle
    velocity_feedforward : bool, send the input ``v_ff`` over the bus as the drives' velocity
        offset 0x60B1 (a second RPDO per drive); the output ``v_ff`` is then the input
        rounded to 1 count/s
        (within 0.5 / COUNTS_PER_RAD rad/s), else the slope between successive targets
    acceleration_feedforward : bool, send the input ``a_ff`` too (acceleration offset 0x2001 in
        the same RPDO; needs velocity_feedforward); the output ``a_ff`` is then the input rounded to
        1 count/s^2, else 0 while moving (and the stopping ramp's deceleration)
    drive_limits : JointLimits, one per axis, or None: the limits the drives clamp their
        demand to (0x607D, 0x607F, 0x60C5; see CanServoSystem); None: the drives' own, those
        of the reference robot's joint a6

    Ports
    -----
    inputs: ``q_ref`` (axes) [rad] joint setpoints, ``v_ff`` (axes) [rad/s] and ``a_ff``
    (axes) [rad/s^2] their velocities and accelerations (used with feedforward),
    ``q_actual`` (axes) [rad] and ``qd_actual`` (axes) [rad/s] the plant's joint positions and
    velocities; outputs: ``q_ref`` (axes) [rad] and ``v_ff`` (axes) [rad/s] the drives'
    position and velocity demands, ``a_ff`` (axes) [rad/s^2] their acceleration demands, ``enabled``
    (axes) 1.0 where the drive is in OPERATION ENABLED.

    Examples
    --------
    >>> blk = CanServoBlock(axes=2, h=1e-3)
    >>> blk.reset()
    >>> blk.set_input("q_ref", [0.1, -0.2]); blk.compute_outputs(1)
    >>> bool(np.all(np.abs(blk.outputs["q_ref"] - [0.1, -0.2]) <= QUANTISATION_RAD))
    True
    >>> blk.close()
    """

    def __init__(
        self,
        name: str = "can",
        axes: int = 6,
        *,
        h: float = 1e-3,
        q0: ArrayLike | None = None,
        faults: str | None = None,
        seed: int = 0,
        bitrate: float = 1_000_000,
        fd: bool = False,
        data_bitrate: float | None = None,
        servo_substeps: int = 4,
        velocity_feedforward: bool = False,
        acceleration_feedforward: bool = False,
        cycle_period_s: float | None = None,
        wire_timing: bool = False,
        drive_limits: JointLimits | Sequence[JointLimits] | None = None,
    ) -> None:
        if not isinstance(axes, int) or not 1 <= axes <= 126:
            raise CanConfigError(f"axes must be an integer in 1..126, got {axes!r}")
        finite_positive(h, "cycle period h", CanConfigError, "s")
        period = float(h) if cycle_period_s is None else cycle_period_s
        finite_positive(period, "CAN cycle period", CanConfigError, "s")
        m = round(period / h)
        if m < 1 or abs(m * h - period) > 1e-9 * period:
            raise CanConfigError(
                f"CAN cycle period {period!r} s must be a whole number of steps h = {h!r} s"
            )
        self.steps_per_cycle = m
        q0 = np.zeros(axes) if q0 is None else np.asarray(q0, dtype=float).reshape(-1)
        if q0.size != axes or not np.all(np.isfinite(q0)):
            raise CanConfigError(f"q0 must be {axes} finite joint positions [rad], got {q0!r}")
        zeros = tuple(float(x) for x in q0)
        super().__init__(
            name=name,
            input_ports={
                "q_ref": Port(axes, zeros, "rad", "joint setpoints"),
                "v_ff": Port(axes, (0.0,) * axes, "rad/s", "joint velocity setpoints"),
                "a_ff": Port(axes, (0.0,) * axes, "rad/s^2", "joint acceleration setpoints"),
                "q_actual": Port(axes, zeros, "rad", "plant joint positions"),
                "qd_actual": Port(axes, (0.0,) * axes, "rad/s", "plant joint velocities"),
            },
            output_ports={
                "q_ref": Port(axes, None, "rad", "position demand the drives deliver"),
                "v_ff": Port(axes, None, "rad/s", "velocity demand the drives deliver"),
                "a_ff": Port(axes, None, "rad/s^2", "acceleration demand of the drives"),
                "enabled": Port(axes, None, "", "1 where the drive is OPERATION ENABLED"),
            },
            feedthrough={
                "q_ref": ("q_ref", "v_ff", "a_ff", "q_actual", "qd_actual"),
                "v_ff": ("q_ref", "v_ff", "a_ff", "q_actual", "qd_actual"),
                "a_ff": ("q_ref", "v_ff", "a_ff", "q_actual", "qd_actual"),
                "enabled": ("q_ref", "v_ff", "a_ff", "q_actual", "qd_actual"),
            },
        )
        self.axes = axes
        self.h = float(h)
        self.step_size = self.h  # the CAN cycle; the master checks it once, at compile
        self.q0 = q0
        self.period_s = m * self.h
        self._options: dict[str, Any] = dict(
            period_s=self.period_s,
            wire_timing=wire_timing,
            faults=faults,
            seed=seed,
            bitrate=bitrate,
            fd=fd,
            data_bitrate=data_bitrate,
            servo_substeps=servo_substeps,
            initial_positions=list(q0),
            velocity_feedforward=velocity_feedforward,
            acceleration_feedforward=acceleration_feedforward,
            drive_limits=drive_limits,
        )
        if acceleration_feedforward and not velocity_feedforward:
            raise CanConfigError(
                "acceleration_feedforward=True needs velocity_feedforward=True: both offsets "
                "travel in RPDO2"
            )
        self.velocity_feedforward = velocity_feedforward
        self.acceleration_feedforward = acceleration_feedforward
        self.system: CanServoSystem | None = None
        self._done = -1
        self._events_seen = 0

    def _write_outputs(self, dt: float = 0.0) -> None:
        """The drives' demands, ``dt`` [s] after the last cycle (second-order hold)."""
        s = self.system
        assert s is not None  # reset() made it
        q = np.asarray(s.demands_rad())
        v = np.asarray(s.demand_velocities_rad_s())
        a = np.asarray(s.demand_accelerations_rad_s2())
        enabled = np.array([d.state == "OPERATION ENABLED" for d in s.drives])
        if dt > 0.0:
            tau = np.full(q.shape, dt)
            # a ramp to rest (not enabled: quick stop, fault reaction) ends at v = 0
            stopping = ~enabled & (a * v < 0.0)
            tau[stopping] = np.minimum(dt, -v[stopping] / a[stopping])
            q = q + v * tau + 0.5 * a * tau * tau
            v = v + a * tau
            a = np.where(stopping & (tau < dt), 0.0, a)
        self.outputs["q_ref"][...] = q
        self.outputs["v_ff"][...] = v
        self.outputs["a_ff"][...] = a
        self.outputs["enabled"][...] = enabled

    def reset(self) -> None:
        """Fresh bus, drives and master; bring-up to OPERATION ENABLED at t = 0."""
        self.close()
        self.system = CanServoSystem(self.axes, **self._options)
        self.system.set_actual(self.q0, np.zeros(self.axes))
        self.system.bring_up()
        self._done = -1
        self._events_seen = len(self.system.events)
        self._write_outputs()

    def compute_outputs(self, n: int) -> None:
        """Run CAN cycle n at t_n = n h with the inputs just set (once per n)."""
        if self.system is None:
            raise CanConfigError(f"block {self.name!r}: reset() must come before step {n}")
        if n == self._done:
            return
        self.system.set_actual(self.inputs["q_actual"], self.inputs["qd_actual"])
        m = self.steps_per_cycle
        if n % m:
            self._done = n
            self._write_outputs((n % m) * self.h)
            return
        dq_d = self.inputs["v_ff"] if self.velocity_feedforward else None
        ddq_d = self.inputs["a_ff"] if self.acceleration_feedforward else None
        self.system.cycle(n // m, self.inputs["q_ref"], dq_d, ddq_d)
        self._done = n
        self._write_outputs()

    def step(self, n: int, h: float) -> int:
        """Finish step n (runs the cycle if the master did not ask for outputs)."""
        if self.system is None:
            self.message = f"block {self.name!r}: step {n} before reset()"
            return StepStatus.ERROR
        self.compute_outputs(n)
        events = self.system.events.since(self._events_seen)
        self._events_seen += len(events)
        faults = [e for e in events if e["kind"] in ("drive_fault", "emcy", "quick_stop")]
        if faults:
            e = faults[0]
            self.message = f"t={e['t']:.3f} s node {e['node']}: {e['kind']} {e['detail']}"
            return StepStatus.WARNING
        return StepStatus.OK

    def frame_log(self) -> list[FrameRecord]:
        """Frames on the wire since reset (or the last drain): (t [s], id, flags, dlc, data)."""
        return [] if self.system is None else self.system.frame_log()

    def drain_frames(self) -> list[FrameRecord]:
        """Frames since the last drain, then forgotten by the block: a long run that streams
        them to a log calls this every so often and keeps memory bounded."""
        return [] if self.system is None else self.system.drain_frames()

    def wire_summary(self) -> dict | None:
        """The wire model's figures since reset (``CanServoSystem.wire_summary``), None
        without ``wire_timing`` or before reset."""
        s = self.system
        return None if s is None or s.wire is None else s.wire_summary()

    def events(self) -> list[dict]:
        """The run's events ({"t", "node", "kind", "detail"})."""
        return [] if self.system is None else self.system.events.as_list()

    def close(self) -> None:
        """Release the virtual bus (also done by the next reset)."""
        if self.system is not None:
            self.system.close()
            self.system = None
