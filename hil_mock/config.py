"""The CAN bus of a co-simulation as one checked configuration: built from a mapping (a
scenario's ``[can]`` section), it gives the block's options and the bus-load verdict.

Keys (all optional): ``bitrate`` [bit/s] (default 1e6), ``fd`` (CAN FD with bit-rate
switch, default true), ``data_bitrate`` [bit/s] (FD data phase; 0 or absent: 5e6),
``rate_hz`` (the CAN cycle, SYNC rate [Hz], a whole number of co-simulation steps; default
500; 0: one SYNC a step), ``wire_timing`` (the bus takes the frames' bit times, frames
queue and arbitrate; default true), ``faults`` (a fault SPEC, "" for none), ``seed``,
``strict_load`` (a bus load above 100 % is an error), ``velocity_feedforward`` and
``acceleration_feedforward`` (the PDO layout: a second RPDO per axis with 0x60B1, and
0x2001 in it).

The defaults fit: 6 axes with both offsets (25 frames a cycle) at 500 Hz on CAN FD at
1 / 5 Mbit/s load the bus to 67.5 %, below the 70 % warning level; the plant steps at
1 kHz and the drives hold their demand between SYNCs to second order
(hil_mock.block). One SYNC a millisecond fits no single bus with this layout (classic
1 Mbit/s: 313 %, CAN FD 1 / 8 Mbit/s: 115 %).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from hil_mock.busmodel import BusLoad, bus_load
from hil_mock.errors import CanConfigError, FaultSpecError
from hil_mock.faults import parse_faults

__all__ = ["CanConfig"]

_KEYS = (
    "enabled",
    "bitrate",
    "fd",
    "data_bitrate",
    "faults",
    "seed",
    "strict_load",
    "velocity_feedforward",
    "acceleration_feedforward",
    "rate_hz",
    "wire_timing",
)

DEFAULT_RATE_HZ = 500.0  # with CAN FD 1 / 5 Mbit/s: 67.5 % for 6 axes with both offsets


@dataclass(frozen=True)
class CanConfig:
    """A checked CAN bus configuration (see the module docstring for the keys)."""

    bitrate: float = 1_000_000.0
    fd: bool = True
    data_bitrate: float | None = None
    faults: str = ""
    seed: int = 0
    strict_load: bool = False
    velocity_feedforward: bool = True
    acceleration_feedforward: bool = True
    rate_hz: float | None = DEFAULT_RATE_HZ
    wire_timing: bool = True

    def __post_init__(self) -> None:
        if self.rate_hz is not None and not (
            isinstance(self.rate_hz, int | float)
            and math.isfinite(self.rate_hz)
            and self.rate_hz > 0
        ):
            raise CanConfigError(
                f"can.rate_hz = {self.rate_hz!r}: expected a rate > 0 Hz (0: one SYNC a step)"
            )
        if not (isinstance(self.bitrate, int | float) and math.isfinite(self.bitrate)):
            raise CanConfigError(f"can.bitrate = {self.bitrate!r}: expected a number [bit/s]")
        if self.bitrate <= 0:
            raise CanConfigError(f"can.bitrate = {self.bitrate!r}: it must be > 0 bit/s")
        if self.data_bitrate is not None:
            if not self.fd:
                raise CanConfigError(
                    f"can.data_bitrate = {self.data_bitrate!r} applies to CAN FD: set can.fd"
                )
            if not self.data_bitrate >= self.bitrate:
                raise CanConfigError(
                    f"can.data_bitrate = {self.data_bitrate!r}: the data phase is at least "
                    f"the nominal bit rate {self.bitrate:g}"
                )
        if self.acceleration_feedforward and not self.velocity_feedforward:
            raise CanConfigError(
                "can.acceleration_feedforward needs can.velocity_feedforward: both offsets "
                "travel in RPDO2"
            )
        try:
            parse_faults(self.faults)
        except FaultSpecError as exc:
            raise CanConfigError(f"can.faults = {self.faults!r}: {exc}") from None

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> CanConfig:
        """A configuration from a mapping of the keys above (unknown keys are an error)."""
        unknown = sorted(set(values) - set(_KEYS))
        if unknown:
            raise CanConfigError(f"can.{unknown[0]}: unknown key, expected one of {_KEYS}")
        data = values.get("data_bitrate") or None  # 0: the FD default
        kw = {k: values[k] for k in _KEYS if k in values and k not in ("enabled",)}
        kw["data_bitrate"] = data
        if "rate_hz" in values:
            kw["rate_hz"] = values["rate_hz"] if values["rate_hz"] != 0 else None  # 0: a step
        return cls(**kw)

    def cycle_rate(self, step_rate_hz: float) -> float:
        """The SYNC rate [Hz] on a co-simulation stepping at ``step_rate_hz``."""
        return step_rate_hz if self.rate_hz is None else float(self.rate_hz)

    def block_options(self) -> dict:
        """Keyword arguments of ``hil_mock.block.CanServoBlock``."""
        return {
            "cycle_period_s": None if self.rate_hz is None else 1.0 / self.rate_hz,
            "wire_timing": self.wire_timing,
            "bitrate": self.bitrate,
            "fd": self.fd,
            "data_bitrate": self.data_bitrate,
            "faults": self.faults or None,
            "seed": self.seed,
            "velocity_feedforward": self.velocity_feedforward,
            "acceleration_feedforward": self.acceleration_feedforward,
        }

    def load(self, axes: int, step_rate_hz: float) -> BusLoad:
        """The modelled bus load of ``axes`` drives on a co-simulation stepping at
        ``step_rate_hz`` (the SYNC rate is ``rate_hz``, or the step rate where it is unset).

        Raises
        ------
        BusLoadError
            Above 100 % with ``strict_load``.
        """
        return bus_load(
            axes,
            self.cycle_rate(step_rate_hz),
            self.bitrate,
            fd=self.fd,
            data_bitrate=self.data_bitrate,
            error_above_100=self.strict_load,
            feedforward=self.velocity_feedforward,
            acceleration_feedforward=self.acceleration_feedforward,
        )
