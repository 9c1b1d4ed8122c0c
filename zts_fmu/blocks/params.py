"""The zero-time-delay parameter set and its one validate(): the Python twin of ztd_params.

Every form that takes these parameters (the segment, clock and pose-scheduled block forms,
the offline ``ztd_shape``, the shaper FMU's table) builds a :class:`ZtdParams` and calls
``validate()``: at construction, and again where a move's duration T becomes known (a
segment's load, a clock form's begin), never in a step. As ``ztd_core.c``'s validate()
(zts_fmu/c/ztd_core.h, ``ztd_params``), one check a field, each range in one wording that
names the value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from zts_fmu.checks import check_step, finite_positive
from zts_fmu.errors import ShaperError, ZtdError
from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "ZtdParams",
    "DelayRule",
    "NegativeRule",
    "check_positive_shaper",
    "check_planner_latency",
    "check_t_acc_range",
    "MAX_PLANNER_LATENCY",
]

MAX_PLANNER_LATENCY = 1_000_000
"""Largest planner latency [steps] (as ZTD_MAX_LATENCY in the C core)."""

DelayRule = Literal["zero", "allowed", "stretch"]
"""Where t_acc may lie: "zero", t_n < t_acc < T (paper eq. 11, zero delay); "allowed",
0 <= t_acc < T (a delay max(0, t_n - t_acc) below t_n, t_acc = 0 conventional shaping);
"stretch", -T < t_acc < T (a scheduled command may be stretched, k > 1)."""


NegativeRule = Literal["refuse", "prove"]
"""What a form does with a negative amplitude: "refuse" it (every amplitude > 0), or
"prove" the shaped command where the move becomes known (zts_fmu.blocks.sign_proof: the
segment form at load, with path limits)."""


def check_positive_shaper(shaper: object, negative: NegativeRule = "refuse") -> Shaper:
    """A Shaper with every amplitude > 0 (monotonic s in [0, 1]), else ShaperError; with
    ``negative`` "prove" amplitudes of any sign (the form proves the command later)."""
    if not isinstance(shaper, Shaper):
        raise ShaperError(f"shaper must be a Shaper, got {type(shaper).__name__}")
    if negative == "prove":
        return shaper
    if np.any(shaper.amplitudes <= 0.0):
        raise ShaperError(
            "zero-time-delay shaping needs every amplitude > 0 (monotonic s in [0, 1]); "
            f"got {shaper.amplitudes.tolist()}"
        )
    return shaper


def check_planner_latency(latency: object) -> int:
    """Validate the planner latency L [steps]: a whole number, 0 <= L <= MAX_PLANNER_LATENCY."""
    if isinstance(latency, bool) or not isinstance(latency, (int, np.integer)):
        raise ZtdError(f"planner_latency = {latency!r}: it must be a whole number of steps")
    if not 0 <= int(latency) <= MAX_PLANNER_LATENCY:
        raise ZtdError(
            f"planner_latency = {latency!r} steps: it must be in 0..{MAX_PLANNER_LATENCY}"
        )
    return int(latency)


def check_t_acc_range(
    t_acc: object,
    t_n: float,
    T: float | None,
    rule: DelayRule = "zero",
    t_n_name: str = "the shaper duration t_n",
) -> float:
    """Validate t_acc [s] against the range of ``rule`` (DelayRule), naming the values.

    ``T`` None (a move not known yet) checks the bound that does not need it; ``t_n_name``
    says what t_n is (a scheduled shaper's is the largest met along the move).
    """
    try:
        value = float(t_acc)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ZtdError(f"t_acc = {t_acc!r}: it must be a number [s]") from None
    if not math.isfinite(value):
        raise ZtdError(f"t_acc = {value!r} s: it must be finite")
    known = T is not None
    big = T if T is not None else math.inf
    with_T = f" the move duration T = {T!r} s" if known else ""
    if rule == "zero":
        if not (t_n < value < big):
            raise ZtdError(
                f"t_acc = {value!r} s must satisfy t_n < t_acc < T, with {t_n_name} = {t_n!r} s"
                + (f" and{with_T}" if known else "")
            )
    elif rule == "allowed":
        if not (0.0 <= value < big):
            raise ZtdError(
                f"t_acc = {value!r} s must satisfy 0 <= t_acc < T"
                + (f", with{with_T}" if known else "")
                + f" (zero delay needs t_acc >= {t_n_name} = {t_n!r} s)"
            )
    elif not (-big < value < big):
        raise ZtdError(f"t_acc = {value!r} s must satisfy -T < t_acc < T, with{with_T}")
    return value


@dataclass(frozen=True)
class ZtdParams:
    """The parameters of zero-time-delay shaping (the fields of the C core's ztd_params).

    Parameters
    ----------
    shaper : Shaper, impulses A_i > 0 at t_i [s] (monotonic S in [0, 1])
    h : float > 0, step [s]
    t_acc : float or None [s], in the range of ``delay``; None: not known yet (a policy or
        "auto" gives it at each move)
    T : float > 0 or None [s], the move duration; None: not known yet (before a load or
        begin)
    planner_latency : int, 0..MAX_PLANNER_LATENCY steps from a planner request to its answer
    t_n : float or None [s], the longest shaper met along the move (default
        shaper.duration; a pose-scheduled shaper's t_N max r)
    delay : DelayRule, where t_acc may lie
    negative : NegativeRule, "refuse" a negative amplitude, or take it for a form that
        proves its shaped command at load (zts_fmu.blocks.sign_proof)
    """

    shaper: Shaper
    h: float
    t_acc: float | None = None
    T: float | None = None
    planner_latency: int = 0
    t_n: float | None = None
    delay: DelayRule = "allowed"
    negative: NegativeRule = "refuse"

    def validate(self) -> ZtdParams:
        """The parameters checked field by field, as floats and ints.

        Raises
        ------
        ShaperError
            Not a Shaper, or an amplitude <= 0 (with ``negative`` "refuse").
        ZtdError
            A step h, move duration T, t_acc or planner latency out of range, naming it.
        """
        shaper = check_positive_shaper(self.shaper, self.negative)
        h = check_step(self.h)
        T = None if self.T is None else finite_positive(self.T, "move duration T", ZtdError, "s")
        scheduled = self.t_n is not None
        t_n = float(self.t_n) if self.t_n is not None else shaper.duration
        t_acc = None
        if self.t_acc is not None:
            name = "the largest t_n met along the move, t_N max r" if scheduled else (
                "the shaper duration t_n")  # fmt: skip
            t_acc = check_t_acc_range(self.t_acc, t_n, T, self.delay, name)
        latency = check_planner_latency(self.planner_latency)
        return replace(self, h=h, t_acc=t_acc, T=T, planner_latency=latency)

    @property
    def longest_t_n(self) -> float:
        """t_n [s]: the longest shaper met along the move (zero delay needs t_acc >= it)."""
        return self.shaper.duration if self.t_n is None else float(self.t_n)
