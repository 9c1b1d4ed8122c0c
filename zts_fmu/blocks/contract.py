"""The one block contract every run-time piece follows (shaper, IK, drives, plant, sensor, FMU).

Semantics: sampled data with zero-order hold, time as an integer step count n (t_n = n h).

    at t_n:   the master sets the inputs u_n, then reads the outputs y_n = g(x_n, u_n)
    step(n):  x_{n+1} = f(x_n, u_n), inputs held over [t_n, t_{n+1})

An output listed in ``feedthrough`` depends on the named inputs at the same t_n (a static
map such as inverse kinematics); every other output depends on the state only and is valid
as soon as ``reset()`` or ``step()`` returns. The master orders blocks so that a
feedthrough output is read only after its inputs were set in the same step (Gauss-Seidel):
a chain shaper -> IK -> plant then has no artificial one-step delay. A cycle made only of
feedthrough dependencies is an algebraic loop. An FMU maps onto this directly: set inputs,
get outputs (the FMU evaluates feedthrough outputs on get), doStep.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "Port",
    "Block",
    "StepStatus",
    "PORT_TYPES",
    "port_dtype",
    "PORT_NAMES",
    "STEP_RTOL",
    "step_size_problem",
]

STEP_RTOL = 1e-9
"""A block built for one step (its ``step_size``) runs at any h within this relative margin
of it; the master checks every block once, at compile, never in a step."""


def step_size_problem(block: str, step_size: float | None, h: float) -> str | None:
    """Why a block built for ``step_size`` [s] cannot run at the step h [s], or None.

    A block whose discretisation or cycle is fixed at construction (the zero-time-delay
    shaper, a plant discretised at h, the CAN drives' cycle) says so with the attribute
    ``step_size``; None (or no such attribute) takes any step.
    """
    if step_size is None or abs(h - step_size) <= STEP_RTOL * step_size:
        return None
    return (
        f"block {block!r} was built for the step {step_size!r} s, but the run's step is "
        f"h = {h!r} s: build it for h or run at its step"
    )

# One naming convention for the ports that carry the move, in Python blocks and FMUs alike.
# The FMUs' names are the public contract (the shaper, planner and plant FMUs; a plant FMU
# prefixes each joint's ports with j<i>_), so the Python blocks use them too.
PORT_NAMES: dict[str, tuple[str, str]] = {
    "s": ("1", "normalised arc length S"),
    "s_dot": ("1/s", "dS/dt"),
    "s_ddot": ("1/s^2", "d2S/dt2"),
    "s_planner": ("1", "the planner's s(tau), answered to tau_request"),
    "s_dot_planner": ("1/s", "the planner's ds/dtau"),
    "tau_request": ("s", "planner time the clock-driven shaper asks for"),
    "tau": ("s", "planner time a planner evaluates"),
    "q_ref": ("rad", "joint position setpoints"),
    "v_ff": ("rad/s", "joint velocity feedforward"),
    "a_ff": ("rad/s^2", "joint acceleration feedforward"),
    "q_link": ("rad", "link-side joint positions"),
    "qd_link": ("rad/s", "link-side joint velocities"),
    "q_motor": ("rad", "motor positions in link units"),
    "q_actual": ("rad", "encoder positions a drive reads back"),
    "qd_actual": ("rad/s", "encoder velocities a drive reads back"),
}
"""Port name -> (unit, meaning) of the signals every block names the same way."""


class StepStatus:
    """What step() returns: OK, WARNING (logged, run goes on), ERROR (run stops),
    TERMINATE (the block asks to end the run: it reached its own end, as FMI 3's
    terminateRequested or FMI 2's fmi2Discard with fmi2Terminated say; ``message`` says
    why and ``terminated_at`` [s], when set, the last time its outputs are valid for)."""

    OK = 0
    WARNING = 1
    ERROR = 2
    TERMINATE = 3


# Port value types (FMI 3's names; FMI 2's Real and Integer are Float64 and Int32) and the
# numpy dtype of the port arrays. A connection joins two ports of one type.
PORT_TYPES = {
    "Float64": np.float64, "Float32": np.float32,
    "Int8": np.int8, "UInt8": np.uint8, "Int16": np.int16, "UInt16": np.uint16,
    "Int32": np.int32, "UInt32": np.uint32, "Int64": np.int64, "UInt64": np.uint64,
    "Boolean": np.bool_, "String": np.object_, "Binary": np.object_,
}  # fmt: skip


def port_dtype(type_name: str) -> np.dtype:
    """The numpy dtype of a port of the given value type (KeyError naming it otherwise)."""
    try:
        return np.dtype(PORT_TYPES[type_name])
    except KeyError:
        raise KeyError(f"port type {type_name!r} (types: {sorted(PORT_TYPES)})") from None


@dataclass(frozen=True)
class Port:
    """A named vector port.

    size : int >= 1, number of entries
    default : value used when an input is left unconnected; None means it must be connected
    unit : str, for logs and plots
    type : a key of PORT_TYPES ("Float64" for every Python block); the port array has
        that type's dtype
    """

    size: int = 1
    default: tuple | None = None
    unit: str = ""
    description: str = ""
    type: str = "Float64"


@dataclass
class Block:
    """Base of Python blocks. Subclasses fill the port tables and override reset/step.

    Inputs and outputs are arrays (of the port type's dtype) owned by the block; the master
    writes inputs in place with ``set_input`` and reads ``outputs[name]`` without copying,
    so ``step`` and the output computation must write into these arrays, never rebind them.
    """

    name: str
    input_ports: dict[str, Port] = field(default_factory=dict)
    output_ports: dict[str, Port] = field(default_factory=dict)
    feedthrough: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.inputs: dict[str, np.ndarray] = {}
        for pname, port in self.input_ports.items():
            init = port.default if port.default is not None else (0.0,) * port.size
            self.inputs[pname] = np.array(init, dtype=port_dtype(port.type)).reshape(port.size)
        self.outputs: dict[str, np.ndarray] = {
            pname: np.zeros(port.size, dtype=port_dtype(port.type))
            for pname, port in self.output_ports.items()
        }
        self.message = ""  # set with a WARNING or ERROR status: what went wrong
        # the one step the block was built for, or None for any (checked at compile)
        self.step_size: float | None = getattr(self, "step_size", None)

    def set_input(self, port: str, value: ArrayLike) -> None:
        """Copy a value into an input port (shape checked by the master at wiring time)."""
        self.inputs[port][...] = value

    def compute_outputs(self, n: int) -> None:
        """Evaluate the feedthrough outputs at t_n from the inputs just set (default: none)."""

    def reset(self) -> None:
        """Back to the initial state at n = 0; state-only outputs valid afterwards."""
        raise NotImplementedError

    def step(self, n: int, h: float) -> int:
        """Advance from t_n = n h to t_{n+1} with inputs held; return a StepStatus."""
        raise NotImplementedError
