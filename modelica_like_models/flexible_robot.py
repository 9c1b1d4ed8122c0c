"""The 6-axis flexible-joint robot (Spong's model on Pinocchio) with motor-side servos.

Spong's reduced model, link positions q and motor positions theta (link units):

    M(q) q'' + C(q, q') q' + g(q) = tau_j,       tau_j = K (theta - q) + D (theta' - q')
    B theta'' + tau_j = tau_m

The link side is pinocchio's ABA (gravity and Coriolis included); each motor is a rotor
of inertia B_i with a cascade servo on its own position (position P, velocity PI), a
motor setpoint shifted by the spring's static deflection K^-1 g(q_ref), and a torque
feedforward of the rigid-body inverse dynamics (RNEA) at the reference plus B q_ref''.
Inputs are held over a step (zero-order hold, ``zts_fmu.blocks.contract``); inside it the
continuous model is integrated by classical RK4 with ``substeps`` substeps.

Joint stiffness and damping follow the robot figures: K_i = M_ii(q0) w_i^2,
D_i = 2 zeta_i w_i M_ii(q0) with the paper's Table I modes (w_i, zeta_i).

Accuracy: on the reference move (1 m line, jerk-limited v = 1 m/s, a = 2 m/s^2,
j = 10 m/s^3, 3 s simulated) the TCP of the 1 kHz run (one RK4 step per step) and of a
10 kHz run (ten RK4 substeps, the same held inputs) differ by at most 2e-10 m. With the
default servo (:func:`default_parameters`) the TCP overshoots by 4.42 mm after the move
and stays within 1 mm from 2.447 s on (the figures: 4.4 mm, 2.44 s); without velocity
feedforward 3.38 mm and 2.154 s. The lowest closed-loop mode at q0 is 2.58 Hz with
damping 0.15 (motors locked: 2.84 Hz).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from modelica_like_models.axis import TABLE_I_FREQ_HZ, TABLE_I_ZETA
from modelica_like_models.components import ModelError
from zts_fmu.blocks.contract import Block, Port, StepStatus
from zts_fmu.checks import finite_positive

if TYPE_CHECKING:
    import pinocchio as pin

    from modelica_like_models.compiled_robot import CompiledRobot

__all__ = [
    "RobotParameters",
    "default_parameters",
    "FlexibleJointRobot",
    "reference_move",
    "ReferenceMove",
    "linearized_modes",
]


@dataclass(frozen=True)
class RobotParameters:
    """Joint elasticity and servo gains, link-side units, one entry per joint.

    K [N m/rad], D [N m s/rad]: joint springs and dampers; B [kg m^2]: motor inertia;
    kp [1/s]: position gain; kv [N m s/rad]: velocity gain; Ti [s]: velocity integral time.
    """

    K: np.ndarray
    D: np.ndarray
    B: np.ndarray
    kp: np.ndarray
    kv: np.ndarray
    Ti: np.ndarray

    def __post_init__(self) -> None:
        for name in ("K", "D", "B", "kp", "kv", "Ti"):
            arr = np.array(getattr(self, name), dtype=float).reshape(-1)
            if arr.size != 6:
                raise ModelError(f"{name} needs 6 entries, got {arr.size}")
            low_ok = arr >= 0 if name == "D" else arr > 0
            if not np.all(np.isfinite(arr) & low_ok):
                raise ModelError(f"{name} = {arr.tolist()}: every entry must be finite and > 0")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)


def default_parameters(
    model: pin.Model | None = None,
    *,
    freq_hz: Sequence[float] = TABLE_I_FREQ_HZ,
    zeta: Sequence[float] = TABLE_I_ZETA,
    motor_fraction: float = 0.5,
    vel_bandwidth_hz: float = 40.0,
    kp: float = 15.0,
    integral_time_s: float = 2.0,
) -> RobotParameters:
    """The robot figures' elasticity and servo: K, D from Table I at q0, B = 0.5 M_ii(q0).

    Velocity gain kv = B w_v (w_v = 2 pi ``vel_bandwidth_hz``), position gain ``kp``,
    velocity-loop integral time ``integral_time_s``: a weak integral that only removes
    static errors, so the loop acts as a P loop at the modes. That servo is what the robot
    figures describe (modes lowered by 8-13 %, damping added, the reference move
    overshooting 4.4 mm and settling at 2.44 s); a fast integral (4 / w_v = 16 ms) makes
    the motor nearly locked (modes lowered 2-7 %, 6.4 mm, settled at 3.45 s).
    """
    import pinocchio as pin

    from modelica_like_models.robot import Q0, build_model

    model = model or build_model()
    m_ii = np.diag(pin.crba(model, model.createData(), np.array(Q0))).copy()
    w = 2 * math.pi * np.asarray(freq_hz, dtype=float)
    z = np.asarray(zeta, dtype=float)
    b = motor_fraction * m_ii
    wv = 2 * math.pi * vel_bandwidth_hz
    return RobotParameters(
        K=m_ii * w**2,  # robot figures: K_i = M_ii(q0) w_i^2
        D=2 * z * w * m_ii,  # D_i = 2 zeta_i w_i M_ii(q0)
        B=b,
        kp=np.full(6, kp),
        kv=b * wv,
        Ti=np.full(6, float(integral_time_s)),
    )


class FlexibleJointRobot(Block):
    """The flexible-joint robot as a block (sampled data, ZOH inputs, no feedthrough).

    Inputs: ``q_ref`` [rad], ``v_ff`` [rad/s] and ``a_ff`` [rad/s^2] (default 0), the
    link-side joint reference. Outputs: ``q_link`` link positions [rad], ``qd_link`` [rad/s],
    ``q_motor`` motor positions [rad, link units], ``tcp_position`` [m], ``tcp_quaternion``
    (x, y, z, w) of the TCP in the world. State x = (q, q', theta, theta', xi) with xi the
    velocity-loop integrators [rad].

    Parameters
    ----------
    h : float > 0, step [s]
    params : RobotParameters, default :func:`default_parameters`
    q_init : (6,) rest pose at reset [rad], default the reference pose Q0
    substeps : int >= 1, RK4 substeps per step
    model : pinocchio.Model, default the reference robot
    torque_feedforward : "inverse_dynamics" (RNEA at the reference plus B q_ref'') or
        "gravity" (g(q_ref) only)
    velocity_feedforward : bool, add q_ref' to the velocity-loop setpoint
    compiled : bool, step in C (modelica_like_models.compiled_robot: the same model, RK4 and
        servo, the tests hold it to this Python step to 1e-12); False: the Python step, the
        reference implementation
    """

    def __init__(
        self,
        h: float = 1e-3,
        params: RobotParameters | None = None,
        *,
        q_init: ArrayLike | None = None,
        substeps: int = 1,
        model: pin.Model | None = None,
        name: str = "robot",
        torque_feedforward: str = "inverse_dynamics",
        velocity_feedforward: bool = True,
        compiled: bool = False,
    ) -> None:
        import pinocchio as pin

        from modelica_like_models.robot import Q0, build_model

        finite_positive(h, "step h", ModelError, "s")
        if int(substeps) != substeps or substeps < 1:
            raise ModelError(f"substeps must be an integer >= 1, got {substeps!r}")
        if torque_feedforward not in ("inverse_dynamics", "gravity"):
            raise ModelError(
                f"torque_feedforward must be 'inverse_dynamics' or 'gravity', "
                f"got {torque_feedforward!r}"
            )
        self.torque_feedforward = torque_feedforward
        self.velocity_feedforward = bool(velocity_feedforward)
        self._pin = pin
        self.model = model or build_model()
        self.data = self.model.createData()
        self.params = params or default_parameters(self.model)
        self.h = float(h)
        self.step_size = self.h  # RK4 at this step; the master checks it once, at compile
        self.substeps = int(substeps)
        self.q_init = np.array(Q0 if q_init is None else q_init, dtype=float).reshape(-1)
        if self.q_init.size != 6 or not np.all(np.isfinite(self.q_init)):
            raise ModelError(f"q_init must be 6 finite angles, got {self.q_init.tolist()}")
        self.tcp_id = self.model.getFrameId("tcp")
        super().__init__(
            name=name,
            input_ports={
                "q_ref": Port(6, None, "rad", "link-side joint reference"),
                "v_ff": Port(6, (0.0,) * 6, "rad/s", "reference joint speed"),
                "a_ff": Port(6, (0.0,) * 6, "rad/s^2", "reference joint acceleration"),
            },
            output_ports={
                "q_link": Port(6, None, "rad", "link positions"),
                "qd_link": Port(6, None, "rad/s", "link velocities"),
                "q_motor": Port(6, None, "rad", "motor positions in link units"),
                "tcp_position": Port(3, None, "m", "TCP position in the world"),
                "tcp_quaternion": Port(4, None, "", "TCP orientation (x, y, z, w)"),
            },
        )
        p = self.params
        self._K = p.K
        # Everything but the link acceleration is linear in x: x' = A x + c, with c
        # (setpoint terms) fixed per step; one matrix product replaces a dozen vector ops.
        i6 = np.eye(6)
        kv, ki, binv = np.diag(p.kv), np.diag(p.kv / p.Ti), np.diag(1.0 / p.B)
        kmat = np.zeros((6, 30))  # joint torque K (theta - q) + D (theta' - q')
        kmat[:, 0:6], kmat[:, 12:18] = -np.diag(p.K), np.diag(p.K)
        kmat[:, 6:12], kmat[:, 18:24] = -np.diag(p.D), np.diag(p.D)
        emat = np.zeros((6, 30))  # velocity-loop error without setpoint terms
        emat[:, 12:18], emat[:, 18:24] = -np.diag(p.kp), -i6
        a = np.zeros((30, 30))
        a[0:6, 6:12] = i6
        a[12:18, 18:24] = i6
        a[18:24] = binv @ (kv @ emat - kmat)
        a[18:24, 24:30] += binv @ ki
        a[24:30] = emat
        self._A = a
        self._kmat = kmat
        self._c = np.zeros(30)
        self._x = np.zeros(30)
        self._xs = np.zeros(30)
        self._tau_j = np.zeros(6)
        # The RK4 stages: one product with [A; kmat] gives the linear part of x' and the
        # joint torque together; each stage row holds x' (30) then tau_j (6). Views are
        # made once: slicing in the loop costs as much as the arithmetic on 6 entries.
        self._A_tau = np.vstack([a, kmat])
        self._stages = np.zeros((4, 36))
        self._k = [row[:30] for row in self._stages]
        self._k_tau = [row[30:] for row in self._stages]
        self._k_acc = [row[6:12] for row in self._stages]
        self._qv = {id(v): (v[0:6], v[6:12]) for v in (self._x, self._xs)}  # q, q' views
        self._tmp6 = [np.zeros(6) for _ in range(3)]
        self._tcp_placement = self.data.oMf[self.tcp_id]  # updated in place by pinocchio
        self._held_key = b""  # the reference inputs c was computed for
        # The state outputs are views of x (the step updates them in place, no copies) and
        # the TCP pose outputs views of one (position, quaternion) vector.
        self._pose7 = np.zeros(7)
        self.compiled = bool(compiled)
        self._c_robot: CompiledRobot | None = None
        if self.compiled:
            self._bind_compiled(a)
        out = self.outputs
        out["q_link"], out["qd_link"], out["q_motor"] = self._x[0:6], self._x[6:12], self._x[12:18]
        out["tcp_position"], out["tcp_quaternion"] = self._pose7[:3], self._pose7[3:]

    def _bind_compiled(self, a: np.ndarray) -> None:
        """The C step on this block's buffers: x and the TCP pose become views of the C
        struct, ``step`` the C step (the Python state matrices stay for linearized_modes)."""
        from modelica_like_models.compiled_robot import CompiledRobot

        p = self.params
        rows = np.array([[a[18 + i, col + i] for i in range(6)] for col in (12, 18, 0, 6, 24)])
        c_robot = self._c_robot = CompiledRobot(
            self.model, K=p.K, D=p.D, B=p.B, kp=p.kp, kv=p.kv, a_rows=rows, h=self.h,
            substeps=self.substeps, torque_ff=self.torque_feedforward,
            velocity_ff=self.velocity_feedforward,
        )  # fmt: skip
        self._x = c_robot.x
        self._pose7 = c_robot.pose
        self._qv[id(self._x)] = (self._x[0:6], self._x[6:12])
        c_step = c_robot.bind(self.inputs["q_ref"], self.inputs["v_ff"], self.inputs["a_ff"])
        ok, error = StepStatus.OK, StepStatus.ERROR

        def step(n: int, h: float) -> int:
            if c_step():
                self.message = f"state became non-finite at step {n}"
                return error
            return ok

        self.step = step  # type: ignore[method-assign]  # the master binds it once

    # -- the continuous model ---------------------------------------------------------------
    def _rhs(self, x: np.ndarray, out: np.ndarray) -> None:
        np.dot(self._A, x, out=out)
        out += self._c
        np.dot(self._kmat, x, out=self._tau_j)
        # link side by ABA: M(q) q'' = tau_j - C(q, q') q' - g(q)
        out[6:12] = self._pin.aba(self.model, self.data, x[0:6], x[6:12], self._tau_j)

    def _hold_inputs(self) -> None:
        # once per step (inputs are held): static deflection and inverse-dynamics feedforward
        pin = self._pin
        p = self.params
        q_r, qd_r, qdd_r = self.inputs["q_ref"], self.inputs["v_ff"], self.inputs["a_ff"]
        key = q_r.tobytes() + qd_r.tobytes() + qdd_r.tobytes()
        if key == self._held_key:
            return  # the same reference as the last step (at rest): c holds its terms
        self._held_key = key
        theta_d, e_const, t = self._tmp6
        g = pin.computeGeneralizedGravity(self.model, self.data, q_r)
        # motor setpoint: the spring's static deflection added
        np.divide(g, p.K, out=theta_d)
        theta_d += q_r
        if self.torque_feedforward == "inverse_dynamics":
            tau_ff = pin.rnea(self.model, self.data, q_r, qd_r, qdd_r)
            np.multiply(p.B, qdd_r, out=t)
            tau_ff += t
        else:
            tau_ff = g
        np.multiply(p.kp, theta_d, out=e_const)  # setpoint part of e_w
        if self.velocity_feedforward:
            e_const += qd_r
        np.multiply(p.kv, e_const, out=t)
        t += tau_ff
        np.divide(t, p.B, out=self._c[18:24])
        self._c[24:30] = e_const

    def _write_outputs(self) -> None:
        # q, qd and theta are views of the state; the TCP pose is written here
        pin = self._pin
        pin.forwardKinematics(self.model, self.data, self.outputs["q_link"])
        pin.updateFramePlacement(self.model, self.data, self.tcp_id)
        self._pose7[:] = pin.SE3ToXYZQUAT(self._tcp_placement)  # position, then (x, y, z, w)

    # -- block contract ---------------------------------------------------------------------
    def reset(self) -> None:
        """At rest in static equilibrium at q_init: theta = q + K^-1 g(q), integrators 0.

        With q_ref = q_init held, the robot stays there (the feedforward carries g).
        """
        if self._c_robot is not None:
            self._c_robot.reset(self.q_init)
            self.set_input("q_ref", self.q_init)
            self.set_input("v_ff", 0.0)
            self.set_input("a_ff", 0.0)
            return
        g = self._pin.computeGeneralizedGravity(self.model, self.data, self.q_init)
        self._held_key = b""
        self._x[:] = 0.0
        self._x[0:6] = self.q_init
        self._x[12:18] = self.q_init + g / self._K
        self.set_input("q_ref", self.q_init)
        self.set_input("v_ff", 0.0)
        self.set_input("a_ff", 0.0)
        self._write_outputs()

    @property
    def state(self) -> np.ndarray:
        """A copy of x = (q, q', theta, theta', xi)."""
        return self._x.copy()

    def step(self, n: int, h: float) -> int:
        self._hold_inputs()
        dt = self.h / self.substeps
        half, sixth = 0.5 * dt, dt / 6.0
        x, xs, (k1, k2, k3, k4) = self._x, self._xs, self._k
        # each stage is _rhs(., k_i): the two products in one, the views made up front
        rows, taus, accs = self._stages, self._k_tau, self._k_acc
        a_tau, c, aba, model, data = self._A_tau, self._c, self._pin.aba, self.model, self.data
        (xq, xv), (sq, sv) = self._qv[id(x)], self._qv[id(xs)]
        for _ in range(self.substeps):
            # classical RK4
            a_tau.dot(x, out=rows[0])
            k1 += c
            accs[0][:] = aba(model, data, xq, xv, taus[0])
            np.multiply(k1, half, out=xs)
            xs += x
            a_tau.dot(xs, out=rows[1])
            k2 += c
            accs[1][:] = aba(model, data, sq, sv, taus[1])
            np.multiply(k2, half, out=xs)
            xs += x
            a_tau.dot(xs, out=rows[2])
            k3 += c
            accs[2][:] = aba(model, data, sq, sv, taus[2])
            np.multiply(k3, dt, out=xs)
            xs += x
            a_tau.dot(xs, out=rows[3])
            k4 += c
            accs[3][:] = aba(model, data, sq, sv, taus[3])
            k2 += k3
            k2 *= 2.0
            k1 += k2
            k1 += k4
            k1 *= sixth
            x += k1
        # one dot product in the common case (it overflows only if an entry is huge)
        if not math.isfinite(x.dot(x)) and not np.isfinite(x).all():
            self.message = f"state became non-finite at step {n}"
            return StepStatus.ERROR
        self._write_outputs()
        return StepStatus.OK


@dataclass(frozen=True)
class ReferenceMove:
    """A sampled rest-to-rest joint reference: times [s], q, qd, qdd (rows per sample)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tcp: np.ndarray
    duration: float


def reference_move(
    h: float = 1e-3,
    *,
    start: ArrayLike = (1.8, -0.5, 0.8),
    end: ArrayLike = (1.8, 0.5, 0.8),
    vmax: float = 1.0,
    amax: float = 2.0,
    jmax: float = 10.0,
    model: pin.Model | None = None,
) -> ReferenceMove:
    """The robot figures' reference move: a straight TCP line, tool down, jerk-limited.

    Default: 1 m along y at x = 1.8 m, z = 0.8 m, v = 1 m/s, a = 2 m/s^2, j = 10 m/s^3
    (1.70 s). Joint positions by IK per sample, joint speeds q' = J^-1 [p'; 0] (the tool
    does not rotate), accelerations by central differences of q'.
    """
    from modelica_like_models.robot import Q0, R_TOOL_DOWN, build_model
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.profiles import JerkLimitedProfile

    p0, p1 = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    length = float(np.linalg.norm(p1 - p0))
    prof = JerkLimitedProfile(length, vmax, amax, jmax)
    n = int(math.ceil(prof.duration / h - 1e-9)) + 1
    t = np.arange(n) * h
    s, sd, _ = prof.evaluate(t)
    unit = (p1 - p0) / length
    tcp = p0 + np.outer(s, p1 - p0)
    kin = Kinematics(model or build_model(), "tcp")
    q_start = kin.ik(p0, R_TOOL_DOWN, np.array(Q0))
    q = kin.ik_path(tcp, np.broadcast_to(R_TOOL_DOWN, (n, 3, 3)), q_start)
    qd = np.empty_like(q)
    twist = np.zeros(6)
    for k in range(n):
        twist[:3] = unit * (sd[k] * length)
        qd[k] = np.linalg.solve(kin.jacobian(q[k]), twist)
    qdd = np.gradient(qd, h, axis=0)
    qdd[0] = qdd[-1] = 0.0  # rest at both ends
    return ReferenceMove(t=t, q=q, qd=qd, qdd=qdd, tcp=tcp, duration=prof.duration)


def linearized_modes(
    robot: FlexibleJointRobot, q: ArrayLike | None = None, *, eps: float = 1e-7
) -> dict[str, Any]:
    """Closed-loop modes of the robot linearised at rest at pose q (default q_init).

    The state matrix is a central finite difference of the block's right-hand side about
    the static equilibrium with q_ref = q held; returns the oscillatory pole pairs as
    {"freq_hz": [...], "zeta": [...]} sorted by frequency, and the matrix ``A``.
    """
    q = np.array(robot.q_init if q is None else q, dtype=float)
    pin = robot._pin
    g = pin.computeGeneralizedGravity(robot.model, robot.data, q)
    saved = {k: v.copy() for k, v in robot.inputs.items()}
    robot.set_input("q_ref", q)
    robot.set_input("v_ff", 0.0)
    robot.set_input("a_ff", 0.0)
    robot._hold_inputs()
    x0 = np.zeros(30)
    x0[0:6], x0[12:18] = q, q + g / robot.params.K
    a = np.empty((30, 30))
    fp, fm = np.empty(30), np.empty(30)
    for j in range(30):
        xp, xm = x0.copy(), x0.copy()
        xp[j] += eps
        xm[j] -= eps
        robot._rhs(xp, fp)
        robot._rhs(xm, fm)
        a[:, j] = (fp - fm) / (2 * eps)
    for k, v in saved.items():
        robot.set_input(k, v)
    poles = np.linalg.eigvals(a)
    osc = poles[poles.imag > 1e-6]
    order = np.argsort(np.abs(osc))
    wn = np.abs(osc[order])
    return {
        "freq_hz": (wn / (2 * math.pi)).tolist(),
        "zeta": (-osc[order].real / wn).tolist(),
        "A": a,
    }
