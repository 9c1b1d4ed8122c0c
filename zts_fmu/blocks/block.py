"""The fixed-step zero-time-delay shaper block: ``ZeroDelayShaper`` picks its form.

Two forms over shared pieces (``zts_fmu.blocks.common``), each its own class with the rule
of docs/ztd-discrete.md (k = (T - t_acc) / T, paper eq. 11):

- ``SegmentShaper`` (``form="segment"``, exact rule): given the planned profile s(tau),
  S_n = sum_i A_i s_acc(n h - t_i) (paper eq. 12), every impulse at its exact time;
- ``ClockShaper`` (``form="clock"``, streaming rule): the block drives the planner's clock
  (tau_n = n h / k), keeps the samples in a ring buffer and interpolates them with cubic
  Hermite polynomials; with a planner latency L it announces tau_{n+L} at step n.

Both validate at construction and at segment load, then step without raising and without
allocating arrays. They agree with ``zts_fmu.blocks.ztd.ztd_shape`` of their rule (tests: 1e-12),
a run split into chunks equals one run, and ``get_state`` / ``set_state`` snapshot a small
dataclass (``SegmentState``, ``ClockState``) exactly.

Wiring (block contract, zts_fmu.blocks.contract)::

    segment form:   (no inputs) -> [shaper] -> s, s_dot, s_ddot, done (+ position, rotation, q_ref)
    clock form:     s_planner, s_dot_planner -> [shaper] -> s, s_dot, s_ddot, done (feedthrough)
                                       [shaper] -> tau                (state only)
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from zts_fmu.blocks.clock import ClockShaper, ClockState, SampleChecks
from zts_fmu.blocks.common import SAMPLE_TOL, TAccArg
from zts_fmu.blocks.segment import SegmentShaper, SegmentState
from zts_fmu.blocks.ztd import ZtdError, check_planner_latency
from zts_fmu.shaping.shaper import Shaper

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.limits import HardLimits, InverseDynamics
    from zts_fmu.motion.paths import Path

__all__ = [
    "ZeroDelayShaper",
    "SegmentShaper",
    "ClockShaper",
    "SegmentState",
    "ClockState",
    "SampleChecks",
    "ZtdError",
    "SAMPLE_TOL",
]

FORMS = {"segment": SegmentShaper, "clock": ClockShaper}
"""Block form name -> class."""


def ZeroDelayShaper(  # noqa: N802 - the public constructor's name, kept for its users
    shaper: Shaper,
    h: float,
    t_acc: TAccArg,
    *,
    form: str = "segment",
    path: Path | None = None,
    kinematics: Kinematics | None = None,
    q_warm: ArrayLike | None = None,
    planner_latency: int = 0,
    limits: HardLimits | None = None,
    inverse_dynamics: InverseDynamics | None = None,
    name: str = "ztd_shaper",
) -> SegmentShaper | ClockShaper:
    """Zero-time-delay shaper of the normalised arc length at a fixed step h.

    Parameters
    ----------
    shaper : Shaper, impulses A_i > 0 at t_i [s]
    h : float > 0, step [s]
    t_acc : float [s] with 0 <= t_acc < T (paper eq. 11 generalised: the move ends at
        T - t_acc + t_n, the block's ``delay`` = max(0, t_n - t_acc) after the unshaped
        one; t_acc = 0 is conventional delayed shaping), or a callable
        ``policy(profile) -> t_acc`` (segment form) / ``policy(T) -> t_acc`` (clock form)
        called at each segment load, or "auto" (segment form, with ``limits``): the largest
        t_acc whose shaped command keeps the hard limits (zts_fmu.blocks.t_acc.largest_t_acc)
    form : "segment" (exact rule, needs the planned profile) or "clock" (streaming rule,
        drives the planner's clock)
    path : object with ``pose(s) -> (p, R)``, optional (segment form): adds the pose outputs
    kinematics : zts_fmu.motion.kinematics.Kinematics, optional (with path): adds joint setpoints
    q_warm : array (nq,), IK start for the first sample (needed with kinematics)
    planner_latency : int >= 0, clock form: steps between announcing a planner time and
        receiving its answer (0: the same step, a Gauss-Seidel master; 1: a Jacobi
        importer such as libcosim). The block announces tau_{n+L} at step n.
    limits : zts_fmu.motion.limits.HardLimits, segment form with t_acc = "auto" (joint limits
        need path and kinematics)
    inverse_dynamics : callable ``(q, qd, qdd) -> tau``, for a joint torque limit with "auto"
    name : str, block name

    Returns
    -------
    SegmentShaper or ClockShaper

    Raises
    ------
    ZtdError, ShaperError
        Bad step, shaper or form, a negative or non-finite t_acc, "auto" without limits
        or in the clock form.

    Examples
    --------
    >>> from zts_fmu.motion.profiles import QuinticProfile
    >>> blk = ZeroDelayShaper(Shaper([0.5, 0.5], [0.0, 0.1]), 0.001, 0.2)
    >>> blk.load(QuinticProfile(1.0))
    >>> while not blk.advance():
    ...     pass
    >>> blk.n_done * blk.h, blk.s
    (0.9, 1.0)
    """
    if form not in FORMS:
        raise ZtdError(f"form {form!r} is not 'segment' or 'clock'")
    if form == "clock":
        if path is not None:
            raise ZtdError("the clock-driven form shapes s only; map it to a pose downstream")
        if limits is not None and t_acc != "auto":
            raise ZtdError("limits are for t_acc = 'auto' (segment form)")
        return ClockShaper(shaper, h, t_acc, planner_latency=planner_latency, name=name)
    if check_planner_latency(planner_latency):
        raise ZtdError("planner_latency is a property of the clock form's planner")
    return SegmentShaper(
        shaper, h, t_acc, path=path, kinematics=kinematics, q_warm=q_warm, limits=limits,
        inverse_dynamics=inverse_dynamics, name=name,
    )  # fmt: skip
