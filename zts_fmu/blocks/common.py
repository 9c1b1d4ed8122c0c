"""Pieces the zero-time-delay shaper blocks share: parameters, ports, t_acc, the move's clock.

The segment form (``zts_fmu.blocks.segment``), the clock form (``zts_fmu.blocks.clock``) and
the pose-scheduled form build on ``ZtdBlockBase``; ``zts_fmu.blocks.block.ZeroDelayShaper`` picks
one by ``form``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import cast

from zts_fmu.blocks.contract import Block, Port, StepStatus
from zts_fmu.blocks.params import DelayRule, ZtdParams, check_positive_shaper
from zts_fmu.blocks.ztd import ZtdError, done_step, time_scale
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
    outputs ``s``, ``sd``, ``sdd``, ``done`` as Python floats. The parameters are checked
    by one ``ZtdParams.validate()`` (zts_fmu.blocks.params) at construction and at each
    move's start (``_resolve_t_acc``), never in a step; a form whose t_acc range or longest
    shaper differ sets ``delay_rule`` and ``_longest_t_n`` (the pose-scheduled forms).
    """

    form = ""
    rule = ""  # the docs/ztd-discrete.md rule whose done step the form uses
    delay_rule: DelayRule = "allowed"  # 0 <= t_acc < T: a delay max(0, t_n - t_acc) below t_n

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
        planner_latency: int = 0,
    ) -> None:
        auto = isinstance(t_acc, str) and t_acc == "auto"
        given = None if auto or callable(t_acc) else t_acc
        p = self._params(shaper, h, cast("float | None", given), None, planner_latency).validate()
        shaper, h = p.shaper, p.h
        if p.t_acc is not None:
            t_acc = p.t_acc
        super().__init__(
            name=name, input_ports=inputs, output_ports=outputs, feedthrough=feedthrough
        )
        self.shaper = shaper
        self.h = h
        self.planner_latency = p.planner_latency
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

    def _longest_t_n(self, shaper: Shaper) -> float | None:
        """The longest shaper a move meets [s], None: the shaper's own duration t_n."""
        return None

    def _params(
        self, shaper: Shaper, h: float, t_acc: float | None, T: float | None, latency: int
    ) -> ZtdParams:
        """This form's parameter set (ZtdParams, the C core's ztd_params), not yet checked."""
        return ZtdParams(shaper, h, t_acc, T, latency, self._longest_t_n(shaper), self.delay_rule,
                         "prove" if getattr(self, "_proves_negative", False) else "refuse")

    def _checked_duration(self, T: float) -> float:
        """A move's duration T [s], validated with the block's parameters."""
        p = self._params(self.shaper, self.h, None, T, self.planner_latency).validate()
        assert p.T is not None  # given
        return p.T

    def _checked_t_acc(self, t_acc: float, T: float) -> float:
        """A move's t_acc [s] for duration T [s], validated with the block's parameters
        (paper eq. 11 generalised: 0 <= t_acc < T, a delay max(0, t_n - t_acc))."""
        p = self._params(self.shaper, self.h, t_acc, T, self.planner_latency).validate()
        assert p.t_acc is not None  # given
        return p.t_acc

    def _resolve_t_acc(self, arg: object, T: float) -> float:
        """The move's t_acc: the policy's answer for ``arg`` or the given one, validated."""
        policy = self.t_acc_policy
        return self._checked_t_acc(policy(arg) if callable(policy) else policy, T)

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

