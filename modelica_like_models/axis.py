"""The flexible-joint servo axis and the N-axis decoupled plant ringing at the paper's modes.

One axis, built from the Modelica-like components (link-side units for the controller):

    Torque -> motor Inertia -> IdealGear(ratio) -> SpringDamper(c, d) -> link Inertia
      ^                |
      tau / ratio      phi_m / ratio, w_m / ratio  (motor position in link units)
      |                v
    CascadeController(kp, kv, Ti) <- q_ref, v_ff

The decoupled plant stacks N axes; :func:`table_one_plant` chooses each joint's spring and
damper so that the closed loop (servo included) has a pole pair exactly at the paper's
Table I frequency and damping. :class:`LinearPlantBlock` runs any such plant under the block
contract (``zts_fmu.blocks.contract``), discretised exactly with a zero-order hold.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from modelica_like_models.components import (
    CascadeController,
    Gain,
    IdealGear,
    Inertia,
    ModelError,
    RotationalNetwork,
    SpringDamper,
    Torque,
    connect,
)
from zts_fmu.blocks.contract import Block, Port, StepStatus
from zts_fmu.checks import finite_positive

if TYPE_CHECKING:
    import control as ct

__all__ = [
    "TABLE_I_FREQ_HZ",
    "TABLE_I_ZETA",
    "M_II_Q0",
    "AxisParameters",
    "FlexibleJointAxis",
    "DecoupledPlant",
    "design_axis",
    "closed_loop_mode",
    "table_one_plant",
    "LinearPlantBlock",
]

# paper Table I: per-joint vibration frequency [Hz] and damping ratio
TABLE_I_FREQ_HZ = (3.7, 4.7, 5.9, 4.3, 4.4, 4.4)
TABLE_I_ZETA = (0.11, 0.12, 0.07, 0.14, 0.23, 0.14)
# reference robot figures: diagonal of the joint-space mass matrix at q0 [kg m^2]
M_II_Q0 = (649.96, 720.61, 528.75, 20.52, 27.69, 3.85)


@dataclass(frozen=True)
class AxisParameters:
    """Parameters of one flexible-joint servo axis.

    Parameters
    ----------
    J_motor : float > 0, motor (rotor) inertia on the motor side [kg m^2]
    ratio : float != 0, gear ratio motor angle / gear output angle [1]
    c : float > 0, joint stiffness [N m/rad]
    d : float >= 0, joint damping [N m s/rad]
    J_link : float > 0, link inertia [kg m^2]
    kp : float > 0, position gain [1/s]
    kv : float > 0, velocity gain, link side [N m s/rad]
    Ti : float > 0, velocity-loop integral time [s]
    """

    J_motor: float
    ratio: float
    c: float
    d: float
    J_link: float
    kp: float
    kv: float
    Ti: float


class FlexibleJointAxis:
    """One servo axis: components, their network and the closed-loop state space.

    Parameters
    ----------
    name : str, prefix of every signal (``<name>_q_ref`` ...), no dots
    params : AxisParameters
    """

    def __init__(self, name: str, params: AxisParameters) -> None:
        self.name = name
        self.params = p = params
        self.drive = Torque(f"{name}_drive")
        self.motor = Inertia(f"{name}_motor", p.J_motor)
        self.gear = IdealGear(f"{name}_gear", p.ratio)
        self.joint = SpringDamper(f"{name}_joint", p.c, p.d)
        self.link = Inertia(f"{name}_link", p.J_link)
        connect(self.drive.flange, self.motor.flange_a)
        connect(self.motor.flange_b, self.gear.flange_a)
        connect(self.gear.flange_b, self.joint.flange_a)
        connect(self.joint.flange_b, self.link.flange_a)
        self.network = RotationalNetwork([self.drive, self.motor, self.gear, self.joint, self.link])
        self.controller = CascadeController(f"{name}_servo", p.kp, p.kv, p.Ti)

    def parts(self) -> list[ct.StateSpace]:
        """Mechanics and controller as python-control systems with this axis's signals."""
        n = self.name + "_"
        r = self.params.ratio
        mech = self.network.state_space(
            {
                n + "phi_m": (self.motor.flange_a, "phi"),
                n + "w_m": (self.motor.flange_a, "w"),
                n + "q_link": (self.link.flange_a, "phi"),
                n + "qd_link": (self.link.flange_a, "w"),
            },
            name=n + "mech",
        )
        # rename the torque input to a signal of this axis
        mech.input_labels = [n + "tau_motor"]
        return [
            mech,
            Gain(n + "pos_sensor", 1.0 / r, n + "phi_m", n + "q_meas"),
            Gain(n + "vel_sensor", 1.0 / r, n + "w_m", n + "w_meas"),
            Gain(n + "motor_pos", 1.0 / r, n + "phi_m", n + "q_motor"),
            Gain(n + "torque_cmd", 1.0 / r, n + "tau", n + "tau_motor"),
            *self.controller.parts(prefix=n, torque_feedforward=False),
        ]

    def state_space(self) -> ct.StateSpace:
        """Closed loop: inputs q_ref [rad], v_ff [rad/s]; outputs q_link, qd_link, q_motor."""
        import control as ct

        n = self.name + "_"
        return ct.interconnect(
            self.parts(),
            inputs=[n + "q_ref", n + "v_ff"],
            outputs=[n + "q_link", n + "qd_link", n + "q_motor"],
            name=self.name,
        )


class DecoupledPlant:
    """N independent servo axes as one linear system.

    Inputs (2N): q_ref[0..N-1] [rad], then v_ff[0..N-1] [rad/s].
    Outputs (3N): q_link [rad], qd_link [rad/s], q_motor [rad] (link units), N each.

    Parameters
    ----------
    axes : sequence of FlexibleJointAxis, unique names
    """

    def __init__(self, axes: Iterable[FlexibleJointAxis]) -> None:
        self.axes = list(axes)
        if not self.axes:
            raise ModelError("a decoupled plant needs at least one axis, got none")
        names = [a.name for a in self.axes]
        if len(set(names)) != len(names):
            raise ModelError(f"axis names must be unique, got {names}")
        self.n_axes = len(self.axes)

    def state_space(self) -> ct.StateSpace:
        """The whole plant as one python-control state-space system (named signals)."""
        import control as ct

        names = [a.name + "_" for a in self.axes]
        parts = [p for a in self.axes for p in a.parts()]
        return ct.interconnect(
            parts,
            inputs=[n + "q_ref" for n in names] + [n + "v_ff" for n in names],
            outputs=[n + "q_link" for n in names]
            + [n + "qd_link" for n in names]
            + [n + "q_motor" for n in names],
            name="plant",
        )


def closed_loop_mode(params: AxisParameters, near_hz: float) -> tuple[float, float]:
    """The closed-loop oscillatory mode of one axis nearest ``near_hz``.

    Returns
    -------
    (freq_hz, zeta) : undamped natural frequency [Hz] and damping ratio [1]
    """
    import control as ct

    sys = FlexibleJointAxis("x", params).state_space()
    poles = ct.poles(sys)
    osc = poles[np.abs(poles.imag) > 1e-9 * np.abs(poles)]
    if osc.size == 0:
        raise ModelError(f"axis {params} has no oscillatory closed-loop mode")
    target = 2 * math.pi * near_hz
    pole = osc[np.argmin(np.abs(np.abs(osc) - target) + 1e-3 * (osc.imag < 0))]
    return float(abs(pole) / (2 * math.pi)), float(-pole.real / abs(pole))


def design_axis(
    freq_hz: float,
    zeta: float,
    J_link: float,
    *,
    motor_fraction: float = 0.5,
    ratio: float = 100.0,
    vel_bandwidth_hz: float = 40.0,
    kp: float = 15.0,
    integral_time_s: float | None = None,
) -> AxisParameters:
    """Axis parameters whose closed loop rings at (freq_hz, zeta).

    The servo follows the robot figures: motor inertia ``motor_fraction * J_link`` (link
    side), velocity gain kv = B w_v with w_v = 2 pi ``vel_bandwidth_hz``, velocity-loop
    integral time ``integral_time_s`` (default 4 / w_v, a stiff drive), position gain
    ``kp``. The stiff integral is the default because a soft servo (the 6-axis robot's,
    integral time 2 s) adds damping of its own: no joint damper then brings joint 3 down
    to the paper's zeta = 0.07. The joint stiffness and damping are then solved (scipy
    least squares on the closed-loop pole) so that the servo-plus-joint pole pair sits at
    the design mode; the locked-motor values K = J w^2, D = 2 zeta w J are the start.

    Parameters
    ----------
    freq_hz : float > 0, design natural frequency [Hz]
    zeta : float in (0, 1), design damping ratio [1]
    J_link : float > 0, link inertia [kg m^2]

    Raises
    ------
    ModelError
        For bad values, or when no stiffness and damping reach the mode.
    """
    from scipy.optimize import least_squares

    finite_positive(freq_hz, "design frequency", ModelError, "Hz")
    if not (math.isfinite(zeta) and 0 < zeta < 1):
        raise ModelError(f"design damping ratio must be in (0, 1), got {zeta!r}")
    finite_positive(J_link, "link inertia", ModelError, "kg m^2")
    w = 2 * math.pi * freq_hz
    b_link = motor_fraction * J_link
    wv = 2 * math.pi * vel_bandwidth_hz
    base = AxisParameters(
        J_motor=b_link / ratio**2,
        ratio=ratio,
        c=J_link * w**2,
        d=2 * zeta * w * J_link,
        J_link=J_link,
        kp=kp,
        kv=b_link * wv,
        Ti=4.0 / wv if integral_time_s is None else integral_time_s,
    )
    target = complex(-zeta * w, w * math.sqrt(1 - zeta**2))

    def residual(logs: np.ndarray) -> list[float]:
        p = replace(base, c=base.c * math.exp(logs[0]), d=base.d * math.exp(logs[1]))
        f, z = closed_loop_mode(p, freq_hz)
        wn = 2 * math.pi * f
        pole = complex(-z * wn, wn * math.sqrt(max(1 - z * z, 0.0)))
        return [(pole.real - target.real) / w, (pole.imag - target.imag) / w]

    sol = least_squares(residual, [0.0, 0.0], xtol=1e-15, ftol=1e-15, gtol=1e-15)
    if max(abs(r) for r in sol.fun) > 1e-10:
        raise ModelError(
            f"no joint stiffness/damping puts the closed-loop mode at {freq_hz} Hz, "
            f"zeta {zeta} with this servo (best residual {max(abs(r) for r in sol.fun):.2e})"
        )
    return replace(base, c=base.c * math.exp(sol.x[0]), d=base.d * math.exp(sol.x[1]))


def table_one_plant(
    freq_hz: Sequence[float] = TABLE_I_FREQ_HZ,
    zeta: Sequence[float] = TABLE_I_ZETA,
    J_link: Sequence[float] = M_II_Q0,
    **servo: Any,
) -> DecoupledPlant:
    """The N-axis decoupled plant whose joints ring at the given modes (default Table I).

    Parameters
    ----------
    freq_hz, zeta, J_link : sequences of equal length N (see :func:`design_axis`)
    **servo : passed on to :func:`design_axis`
    """
    if not (len(freq_hz) == len(zeta) == len(J_link)):
        raise ModelError(
            f"freq_hz, zeta and J_link need equal lengths, got "
            f"{len(freq_hz)}, {len(zeta)}, {len(J_link)}"
        )
    axes = [
        FlexibleJointAxis(f"j{i + 1}", design_axis(f, z, j, **servo))
        for i, (f, z, j) in enumerate(zip(freq_hz, zeta, J_link, strict=True))
    ]
    return DecoupledPlant(axes)


class LinearPlantBlock(Block):
    """A linear plant under the block contract, exact zero-order-hold discretisation.

    x_{n+1} = Ad x_n + Bd u_n, y_n = C x_n (no feedthrough), Ad = expm(A h) and Bd its
    ZOH integral (python-control ``sample_system``). Ports (N axes): inputs ``q_ref``
    [rad], ``v_ff`` [rad/s, default 0]; outputs ``q_link`` [rad], ``qd_link`` [rad/s],
    ``q_motor`` [rad].

    Parameters
    ----------
    plant : DecoupledPlant or control.StateSpace with 2N inputs and 3N outputs
    h : float > 0, step [s]
    name : str
    """

    def __init__(
        self, plant: DecoupledPlant | ct.StateSpace, h: float, name: str = "plant"
    ) -> None:
        import control as ct

        finite_positive(h, "step h", ModelError, "s")
        sys = plant.state_space() if isinstance(plant, DecoupledPlant) else plant
        n_in, n_out = sys.ninputs, sys.noutputs
        if n_in % 2 or n_out != 3 * (n_in // 2):
            raise ModelError(f"plant must have 2N inputs and 3N outputs, got {n_in} and {n_out}")
        if np.any(np.asarray(sys.D) != 0):
            raise ModelError("plant has direct feedthrough; this block expects D = 0")
        n = n_in // 2
        self.n_axes = n
        self.h = float(h)
        self.step_size = self.h  # discretised at this step; the master checks it at compile
        dsys = ct.sample_system(sys, self.h, method="zoh")
        self.Ad = np.ascontiguousarray(dsys.A)
        self.Bd = np.ascontiguousarray(dsys.B)
        self.C = np.ascontiguousarray(dsys.C)
        self.continuous = sys
        super().__init__(
            name=name,
            input_ports={
                "q_ref": Port(n, None, "rad", "joint position setpoints"),
                "v_ff": Port(n, (0.0,) * n, "rad/s", "velocity feedforward"),
            },
            output_ports={
                "q_link": Port(n, None, "rad", "link positions"),
                "qd_link": Port(n, None, "rad/s", "link velocities"),
                "q_motor": Port(n, None, "rad", "motor positions in link units"),
            },
        )
        self._x = np.zeros(self.Ad.shape[0])
        self._u = np.zeros(2 * n)
        self._y = np.zeros(3 * n)
        self._tmp = np.zeros_like(self._x)

    def _write_outputs(self) -> None:
        np.dot(self.C, self._x, out=self._y)
        n = self.n_axes
        self.outputs["q_link"][:] = self._y[:n]
        self.outputs["qd_link"][:] = self._y[n : 2 * n]
        self.outputs["q_motor"][:] = self._y[2 * n :]

    def reset(self, x0: ArrayLike | None = None) -> None:
        """Back to rest at zero (or at state ``x0``)."""
        self._x[:] = 0.0 if x0 is None else x0
        self._write_outputs()

    @property
    def state(self) -> np.ndarray:
        """A copy of the state vector (python-control state order)."""
        return self._x.copy()

    def step(self, n: int, h: float) -> int:
        na = self.n_axes
        self._u[:na] = self.inputs["q_ref"]
        self._u[na:] = self.inputs["v_ff"]
        np.dot(self.Ad, self._x, out=self._tmp)
        self._tmp += self.Bd @ self._u
        self._x, self._tmp = self._tmp, self._x
        self._write_outputs()
        return StepStatus.OK
