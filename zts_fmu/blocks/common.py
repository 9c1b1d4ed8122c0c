"""Pieces the zero-time-delay shaper blocks share: validation, ports, t_acc, the move's clock.

The segment form (``zts_fmu.blocks.segment``), the clock form (``zts_fmu.blocks.clock``) and
the pose-scheduled form build on ``ZtdBlockBase``; ``zts_fmu.blocks.block.ZeroDelayShaper`` picks
one by ``form``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from zts_fmu.blocks.contract import Block, Port, StepStatus
from zts_fmu.blocks.ztd import ZtdError, check_step, check_t_acc, done_step, time_scale
from zts_fmu.errors import ShaperError
from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "ZtdBlockBase",
    "SAMPLE_TOL",
    "TAccPolicy",
    "TAccArg",
    "check_positive_shaper",
    "format_number",
]

SAMPLE_TOL = 1e-9
"""Slack on planner samples before they count as out of range or backwards (ZTD_SAMPLE_TOL)."""

TAccPolicy = float | Callable[..., float]
TAccArg = TAccPolicy | str
"""A t_acc as the blocks take it: seconds, a policy, or "auto" (the segment form's search)."""


def format_number(x: float) -> str:
    """The shortest of %.15g .. %.17g that reads back as x: the C core's message format."""
    for prec in (15, 16):
        text = f"{x:.{prec}g}"
        if float(text) == x:
            return text
    return f"{x:.17g}"


def check_positive_shaper(shaper: object) -> Shaper:
    """A Shaper with every amplitude > 0 (monotonic s in [0, 1]), else ShaperError."""
    if not isinstance(shaper, Shaper):
        raise ShaperError(f"shaper must be a Shaper, got {type(shaper).__name__}")
    if np.any(shaper.amplitudes <= 0.0):
        raise ShaperError(
            "zero-time-delay shaping needs every amplitude > 0 (monotonic s in [0, 1]); "
            f"got {shaper.amplitudes.tolist()}"
        )
    return shaper


def scalar_ports() -> dict[str, Port]:
    """The outputs every form has: S and its two derivatives, and the done flag."""
    return {
        "s": Port(1, unit="1", description="shaped normalised arc length S"),
        "s_dot": Port(1, unit="1/s", description="dS/dt"),
        "s_ddot": Port(1, unit="1/s^2", description="d2S/dt2"),
        "done": Port(1, unit="1", description="1 once the move is done"),
    }


class ZtdBlockBase(Block):
    """What both forms share: the shaper, the step, the t_acc policy and the move's clock.

    Subclasses fill the ports and implement the rule of their form; this class keeps the
    move's parameters (T, t_acc, k = (T - t_acc) / T, the done step) and the scalar
    outputs ``s``, ``sd``, ``sdd``, ``done`` as Python floats.
    """

    form = ""
    rule = ""  # the docs/ztd-discrete.md rule whose done step the form uses

    def __init__(
        self,
        shaper: Shaper,
        h: float,
        t_acc: TAccArg,
        *,
        name: str,
        inputs: dict[str, Port],
        outputs: dict[str, Port],
        feedthrough: dict[str, tuple[str, ...]],
    ) -> None:
        shaper = check_positive_shaper(shaper)
        h = check_step(h)
        auto = isinstance(t_acc, str) and t_acc == "auto"
        if not callable(t_acc) and not auto:
            try:
                t_acc = float(t_acc)
            except (TypeError, ValueError):
                raise ZtdError(
                    f"t_acc = {t_acc!r}: it must be a number [s], 'auto' or a policy"
                ) from None
            if not (math.isfinite(t_acc) and t_acc >= 0.0):
                raise ZtdError(
                    f"t_acc = {t_acc!r} s must be finite and >= 0 (0 <= t_acc < T; "
                    f"zero delay needs t_acc >= the shaper duration t_n = {shaper.duration!r} s)"
                )
        super().__init__(
            name=name, input_ports=inputs, output_ports=outputs, feedthrough=feedthrough
        )
        self.shaper = shaper
        self.h = h
        self.step_size = h  # the master checks it once, at compile
        self.t_acc_auto = auto  # the subclass runs the search (segment form only)
        self.t_acc_policy: TAccPolicy = math.nan if isinstance(t_acc, str) else t_acc
        self._a = shaper.amplitudes.tolist()
        self._ti = shaper.times.tolist()
        self._ni = len(self._a)
        self.duration = math.nan
        self.t_acc = math.nan
        self.k = math.nan
        self._inv_k = math.nan
        self.n_done = -1
        self.n = 0
        self.s = 0.0
        self.sd = 0.0
        self.sdd = 0.0
        self.done = True
        self.status = StepStatus.OK
        self._loaded = False

    @property
    def delay(self) -> float:
        """max(0, t_n - t_acc) [s]: how much later than the unshaped move the shaped one
        ends (0 once t_acc >= t_n: zero delay); NaN before a move is loaded."""
        if math.isnan(self.t_acc):
            return math.nan
        return max(0.0, self.shaper.duration - self.t_acc)

    @property
    def end_time(self) -> float:
        """T - t_acc + t_n [s], when the shaped move ends (paper eq. 11 generalised)."""
        return self.duration - self.t_acc + self.shaper.duration

    def _resolve_t_acc(self, arg: object, T: float) -> float:
        policy = self.t_acc_policy
        t_acc = policy(arg) if callable(policy) else policy
        # paper eq. 11 generalised to minimal delay: 0 <= t_acc < T, delay max(0, t_n - t_acc)
        return check_t_acc(t_acc, self.shaper.duration, T, allow_delay=True)

    def _begin(self, T: float, t_acc: float) -> None:
        """Start the move's clock: T, t_acc, k (paper eq. 11) and the done step."""
        self.duration = T
        self.t_acc = t_acc
        self.k = time_scale(T, t_acc)  # paper eq. 11
        self._inv_k = 1.0 / self.k
        self.n_done = done_step(self.k, T, self.shaper.duration, self.h, self.rule)
        self.n = 0
        self.done = False
        self._loaded = True

    def _write_scalars(self) -> None:
        out = self.outputs
        out["s"][0] = self.s
        out["s_dot"][0] = self.sd
        out["s_ddot"][0] = self.sdd
        out["done"][0] = 1.0 if self.done else 0.0

    def _check_reset(self) -> None:
        if not self._loaded:
            raise ZtdError(f"block {self.name!r}: load(profile) or begin(T) before reset()")

