"""Generic signal blocks of the engine: playback, offset, affine map, scatter and gather.

They know no application: the experiment's plants and the SSP reader wire them between
blocks whose ports differ in shape, unit or offset. Every class follows
zts_fmu.blocks.contract (named ports, reset, step at a fixed h, time as the step count n).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.blocks.contract import Block, Port, StepStatus
from zts_fmu.errors import ZtsError

__all__ = ["AdapterError", "Playback", "JointOffset", "Affine", "Scatter", "Gather"]

class AdapterError(ZtsError, ValueError):
    """An adapter block was built with bad arguments (shapes, noise, empty program)."""


class Playback(Block):
    """Precomputed signals played back at the step: row n of each array at t_n (held after).

    State-only outputs, for commands computed offline (joint- or Cartesian-shaped
    baselines) that a planner would stream.

    Parameters
    ----------
    signals : mapping port -> array (m, size) (or (m,) for size 1)
    units : mapping port -> unit, optional
    """

    def __init__(
        self,
        signals: Mapping[str, np.ndarray],
        units: Mapping[str, str] | None = None,
        name: str = "playback",
    ) -> None:
        if not signals:
            raise AdapterError("Playback needs at least one signal")
        arrays = {}
        for k, v in signals.items():
            a = np.asarray(v, dtype=float)
            a = a.reshape(-1, 1) if a.ndim == 1 else a
            if a.ndim != 2 or a.shape[0] < 1:
                raise AdapterError(f"signal {k!r} must be (m, size), got shape {np.shape(v)}")
            arrays[k] = a
        units = units or {}
        super().__init__(
            name,
            output_ports={k: Port(a.shape[1], unit=units.get(k, "")) for k, a in arrays.items()},
        )
        self.signals = arrays

    def _write(self, n: int) -> None:
        for k, a in self.signals.items():
            self.outputs[k][:] = a[min(n, a.shape[0] - 1)]

    def reset(self) -> None:
        self._write(0)

    def step(self, n: int, h: float) -> int:
        self._write(n + 1)
        return StepStatus.OK


class JointOffset(Block):
    """y = u + offset (or u - offset): absolute joint angles to a plant linearised about q0.

    Feedthrough of ``u``; the linear plants of modelica_like_models move about zero.
    """

    def __init__(
        self, offset: ArrayLike, *, subtract: bool, unit: str = "rad", name: str = "offset"
    ) -> None:
        off = np.array(offset, dtype=float).reshape(-1)
        super().__init__(
            name,
            input_ports={"u": Port(off.size, unit=unit)},
            output_ports={"y": Port(off.size, unit=unit)},
            feedthrough={"y": ("u",)},
        )
        self._off = -off if subtract else off

    def compute_outputs(self, n: int) -> None:
        np.add(self.inputs["u"], self._off, out=self.outputs["y"])

    def reset(self) -> None:
        self.compute_outputs(0)

    def step(self, n: int, h: float) -> int:
        return StepStatus.OK


class Affine(Block):
    """y = factor * u + offset: an SSP connection's transformation (feedthrough)."""

    def __init__(self, name: str, factor: float, offset: float, unit: str = "") -> None:
        super().__init__(
            name, input_ports={"u": Port(1)}, output_ports={"y": Port(1, unit=unit)},
            feedthrough={"y": ("u",)},
        )  # fmt: skip
        self.factor, self.offset = float(factor), float(offset)

    def compute_outputs(self, n: int) -> None:
        self.outputs["y"][0] = self.factor * self.inputs["u"][0] + self.offset

    def reset(self) -> None:
        self.compute_outputs(0)

    def step(self, n: int, h: float) -> int:
        return StepStatus.OK


class Scatter(Block):
    """A joint vector (n) to n scalar ports named after the FMU's variables, scaled."""

    def __init__(
        self, name: str, names: list[str], scale: float, offset: ArrayLike | None
    ) -> None:
        n = len(names)
        super().__init__(
            name,
            input_ports={"u": Port(n)},
            output_ports={v: Port(1) for v in names},
            feedthrough={v: ("u",) for v in names},
        )
        self._names = names
        self._scale = scale
        self._off = np.zeros(n) if offset is None else np.asarray(offset, dtype=float)

    def compute_outputs(self, n: int) -> None:
        u = (self.inputs["u"] - self._off) / self._scale
        for k, v in enumerate(self._names):
            self.outputs[v][0] = u[k]

    def reset(self) -> None:
        self.compute_outputs(0)

    def step(self, n: int, h: float) -> int:
        return StepStatus.OK


class Gather(Block):
    """n scalar ports (the FMU's variables) to one joint vector, scaled to SI."""

    def __init__(
        self, name: str, names: list[str], scale: float, offset: ArrayLike | None
    ) -> None:
        n = len(names)
        super().__init__(
            name,
            input_ports={v: Port(1) for v in names},
            output_ports={"y": Port(n)},
            feedthrough={"y": tuple(names)},
        )
        self._names = names
        self._scale = scale
        self._off = np.zeros(n) if offset is None else np.asarray(offset, dtype=float)

    def compute_outputs(self, n: int) -> None:
        y = self.outputs["y"]
        for k, v in enumerate(self._names):
            y[k] = self.inputs[v][0] * self._scale
        y += self._off

    def reset(self) -> None:
        self.compute_outputs(0)

    def step(self, n: int, h: float) -> int:
        return StepStatus.OK
