"""The segment form of the zero-time-delay shaper block: the exact rule on a planned move.

Difference equation (docs/ztd-discrete.md, exact rule; k = (T - t_acc) / T, paper eq. 11):
given the planned profile s(tau), the output at step n is S_n = sum_i A_i s_acc(n h - t_i)
(paper eq. 12), every impulse at its exact time. The only state is the step count (and the
last joint setpoint, the IK's warm start).

Wiring::

    (no inputs) -> [SegmentShaper] -> s, s_dot, s_ddot, done (+ position, rotation, q_ref)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np

from zts_fmu.blocks.common import TAccArg, ZtdBlockBase, scalar_ports
from zts_fmu.blocks.contract import Port, StepStatus
from zts_fmu.blocks.sign_proof import has_negative, prove_signs, refuse_negative
from zts_fmu.blocks.t_acc import TAccChoice, largest_t_acc
from zts_fmu.blocks.ztd import ZtdError, ztd_shape
from zts_fmu.errors import KinematicsError
from zts_fmu.motion.limits import CommandMap, HardLimits, InverseDynamics, path_joint_map
from zts_fmu.motion.profiles import Profile
from zts_fmu.shaping.shaper import Shaper

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.paths import Path

__all__ = ["SegmentShaper", "SegmentState"]


def _check_auto_limits(
    limits: object, kinematics: object, inverse_dynamics: object
) -> None:
    """t_acc = "auto" needs hard limits, and joint limits need the joint map (IK)."""
    if not isinstance(limits, HardLimits):
        raise ZtdError(
            "t_acc = 'auto' needs limits=HardLimits(...): the search keeps the shaped "
            f"command within them (got {type(limits).__name__})"
        )
    if not any(v is not None for v in limits.to_dict().values()):
        raise ZtdError("t_acc = 'auto' needs at least one limit set in HardLimits")
    if limits.needs_joints and kinematics is None:
        raise ZtdError(
            "t_acc = 'auto' with joint limits needs path= and kinematics= (the joint "
            "command is q(S) by IK); give path limits only otherwise"
        )
    if limits.joint_torque is not None and inverse_dynamics is None:
        raise ZtdError("t_acc = 'auto' with a joint torque limit needs inverse_dynamics=")


def _check_negative(shaper: Shaper, t_acc: object, limits: object) -> None:
    """A negative-impulse shaper needs a given t_acc and the path limits its proof keeps."""
    if isinstance(t_acc, str) and t_acc == "auto":
        raise refuse_negative(shaper, "needs a given t_acc: 'auto' is for positive shapers")
    if not (
        isinstance(limits, HardLimits)
        and limits.path_speed is not None
        and limits.path_acc is not None
    ):
        raise refuse_negative(shaper, "needs limits=HardLimits(path_speed=..., path_acc=...) "
                              "for its proof at load (zts_fmu.blocks.sign_proof)")  # fmt: skip


@dataclass(frozen=True)
class SegmentState:
    """A snapshot of the segment form: step count, outputs, the last joint setpoint."""

    n: int
    s: float
    sd: float
    sdd: float
    done: bool
    q: np.ndarray | None


class SegmentShaper(ZtdBlockBase):
    """Zero-time-delay shaper of a planned segment at a fixed step h (exact rule).

    Parameters
    ----------
    shaper : Shaper, impulses A_i > 0 at t_i [s]; or of any sign (a negative-impulse
        shaper, the any-sign settle design) with a given t_acc and ``limits`` holding the
        path speed and acceleration: at each load the shaped command is proven to stay
        monotone, inside [0, 1] and within them (zts_fmu.blocks.sign_proof), else refused
    h : float > 0, step [s]
    t_acc : float [s] with 0 <= t_acc < T (paper eq. 11 generalised: the move ends at
        T - t_acc + t_n, a delay ``delay`` = max(0, t_n - t_acc)); a callable
        ``policy(profile) -> t_acc`` called at each load; or "auto": at each load the
        largest t_acc whose shaped command keeps ``limits`` (``largest_t_acc``, checked on
        the shaped command itself; ``t_acc_choice`` keeps what it found)
    path : object with ``pose(s) -> (p, R)``, optional: adds the pose outputs
    kinematics : zts_fmu.motion.kinematics.Kinematics, optional (with path): adds joint setpoints
    q_warm : array (nq,), IK start for the first sample (needed with kinematics)
    limits : HardLimits, needed with t_acc = "auto": path speed and acceleration along
        ``profile.length``; joint speed, acceleration and torque need the path and the
        kinematics (a joint map q(S) by IK, ``path_joint_map``, built at each load)
    inverse_dynamics : callable ``(q, qd, qdd) -> tau`` or None, for a joint torque limit
    name : str, block name

    Raises
    ------
    ZtdError, ShaperError
        Bad step or shaper, a negative or non-finite t_acc, "auto" without limits (or joint
        limits without path and kinematics), joint setpoints without a path or a start.
    """

    form = "segment"
    rule = "exact"

    def __init__(
        self,
        shaper: Shaper,
        h: float,
        t_acc: TAccArg,
        *,
        path: Path | None = None,
        kinematics: Kinematics | None = None,
        q_warm: ArrayLike | None = None,
        limits: HardLimits | None = None,
        inverse_dynamics: InverseDynamics | None = None,
        name: str = "ztd_shaper",
    ) -> None:
        if kinematics is not None and path is None:
            raise ZtdError("joint setpoints need a path as well as the kinematics")
        negative = isinstance(shaper, Shaper) and has_negative(shaper)
        if negative:
            _check_negative(shaper, t_acc, limits)
            self._proves_negative = True
        elif isinstance(t_acc, str) and t_acc == "auto":
            _check_auto_limits(limits, kinematics, inverse_dynamics)
        elif limits is not None:
            raise ZtdError("limits are for t_acc = 'auto' or a negative-impulse shaper; with a "
                           "given t_acc check the command with "
                           "zts_fmu.blocks.t_acc.shaped_command_report")
        outputs = scalar_ports()
        if path is not None:
            outputs["position"] = Port(3, unit="m", description="TCP position p(S)")
            outputs["rotation"] = Port(9, unit="1", description="TCP rotation, row major")
        if kinematics is not None:
            if q_warm is None:
                raise ZtdError("joint setpoints need q_warm, the IK start for the first sample")
            outputs["q_ref"] = Port(kinematics.nq, unit="rad", description="joint setpoints")
        super().__init__(shaper, h, t_acc, name=name, inputs={}, outputs=outputs, feedthrough={})
        self.path = path
        self.kinematics = kinematics
        self._q_start = None if q_warm is None else np.array(q_warm, dtype=float)
        self._q = None if self._q_start is None else self._q_start.copy()
        self.profile: Profile | None = None
        self.limits = limits
        self.inverse_dynamics = inverse_dynamics
        self.t_acc_choice: TAccChoice | None = None

    # ---- segment load -----------------------------------------------------------------
    def load(
        self, profile: Profile, *, path: Path | None = None, q_warm: ArrayLike | None = None
    ) -> None:
        """Load a planned move and reset to its first step (validates t_acc).

        Parameters
        ----------
        profile : Profile, the planned s(tau), tau in [0, T]
        path : object with ``pose(s)``, optional: this move's path (the block must have
            been built with a path, which fixes its pose ports)
        q_warm : array, optional IK start (default: the last joint setpoint, else the
            constructor's q_warm)

        Raises
        ------
        ZtdError
            t_acc outside [0, T) for this move, naming t_acc and T; with "auto", a move
            that breaks a hard limit even at t_acc = 0 (conventional shaping), naming it.
        """
        if not isinstance(profile, Profile):
            raise ZtdError(f"profile must be a Profile, got {type(profile).__name__}")
        if path is not None:
            if self.path is None:
                raise ZtdError("this block was built without a path: it has no pose outputs")
            self.path = path
        T = float(profile.duration)
        if q_warm is not None:
            q_warm = np.array(q_warm, dtype=float)
        if self.t_acc_auto:
            t_acc = self._auto_t_acc(profile, q_warm)
        else:
            t_acc = self._resolve_t_acc(profile, T)
        if getattr(self, "_proves_negative", False):
            self._prove(profile, t_acc)  # before anything of the old move is replaced
        self.profile = profile
        self._eval = profile.eval
        self._begin(T, t_acc)
        if q_warm is not None:
            self._q = q_warm
        self._compute(0)

    def _auto_t_acc(self, profile: Profile, q_warm: np.ndarray | None) -> float:
        """t_acc "auto": the limits search on this move's shaped command (at load only)."""
        assert self.limits is not None  # checked at construction
        sent = None
        curved = math.isfinite(getattr(self.path, "min_radius", math.inf))
        if self.limits.needs_joints or curved:
            # checked as sent: the joint setpoints (with the kinematics) and the TCP on the
            # path, its acceleration vector on a curve included (on a line with path
            # limits only, the path-only search of the C core, bit for bit)
            q0 = q_warm if q_warm is not None else self._q
            joint_map = None
            if self.limits.needs_joints:
                # joint limits need kinematics, and kinematics a path and q_warm (constructor)
                assert self.path is not None and self.kinematics is not None and q0 is not None
                joint_map = path_joint_map(self.path, self.kinematics, q0)
            assert self.path is not None  # joint limits need it (constructor)
            sent = CommandMap(self.path, joint_map, self.inverse_dynamics)
        choice = largest_t_acc(profile, self.shaper, self.h, self.limits, sent=sent)
        if not choice.limits_ok:
            raise ZtdError(f"block {self.name!r}, t_acc = 'auto': {choice.message}")
        self.t_acc_choice = choice
        return self._checked_t_acc(choice.t_acc, float(profile.duration))

    def _prove(self, profile: Profile, t_acc: float) -> None:
        """The proof of a negative-impulse shaper on this move (zts_fmu.blocks.sign_proof)."""
        assert self.limits is not None  # _check_negative: path limits given
        r = ztd_shape(profile, self.shaper, t_acc, self.h, "exact", allow_delay=True,
                      allow_negative=True)
        try:
            prove_signs(self.shaper, r, profile.length, cast(float, self.limits.path_speed),
                        cast(float, self.limits.path_acc))  # fmt: skip
        except ZtdError as exc:
            raise ZtdError(f"block {self.name!r}: {exc}") from None

    def begin(self, duration: float) -> None:
        """Not this form: the clock form starts a move with begin(T)."""
        raise ZtdError("begin() is the clock form; the segment form starts with load()")

    # ---- exact rule ---------------------------------------------------------------------
    def _compute(self, n: int) -> None:
        k = self.k
        kk = k * k
        x0 = n * self.h
        ev = self._eval
        S = 0.0
        dS = 0.0
        ddS = 0.0
        for a_i, t_i in zip(self._a, self._ti):  # noqa: B905 - equal lengths by construction
            s, sd, sdd = ev((x0 - t_i) / k)  # paper eq. 12 at the exact impulse time
            S += a_i * s
            dS += a_i * sd / k
            ddS += a_i * sdd / kk
        self.s = S
        self.sd = dS
        self.sdd = ddS
        self.done = n >= self.n_done

    def advance(self) -> bool:
        """Produce the sample of the current step, then move to the next step.

        Returns True with the sample at which the move is done (and with every later one).
        Reads ``self.s``, ``self.sd``, ``self.sdd`` (Python floats) after the call; the
        samples are n = 0, 1, ... as in ``ztd_shape(..., rule="exact")``. With a path, the
        pose (and joint) outputs are written too and ``self.status`` says whether IK held
        (StepStatus.ERROR with ``self.message`` otherwise). Use either this loop or the
        contract's reset/step, not both on one run.
        """
        n = self.n
        if n > 0:
            self._compute(n)
        if self.path is not None:
            self.status = self._write_outputs()
        self.n = n + 1
        return self.done

    def run(self, count: int, out: np.ndarray | None = None) -> np.ndarray:
        """``advance()`` count times; rows (s, sd, sdd) into out (count, 3)."""
        if out is None:
            out = np.empty((int(count), 3))
        for r in range(int(count)):
            self.advance()
            out[r, 0] = self.s
            out[r, 1] = self.sd
            out[r, 2] = self.sdd
        return out

    # ---- block contract (zts_fmu.blocks.contract) ----------------------------------------------
    def _write_outputs(self) -> int:
        self._write_scalars()
        if self.path is None:
            return StepStatus.OK
        out = self.outputs
        # Pose and joint setpoints: pinocchio allocates here; the scalar path above does not.
        p, R = self.path.pose(self.s)
        out["position"][:] = p
        out["rotation"][:] = R.reshape(9)
        if self.kinematics is not None:
            try:
                q_warm = cast(np.ndarray, self._q)  # set: kinematics need q_warm
                self._q = self.kinematics.ik(p, R, q_warm)
            except KinematicsError as exc:
                self.message = f"step {self.n}: {exc}"
                return StepStatus.ERROR
            out["q_ref"][:] = self._q
        return StepStatus.OK

    def reset(self) -> None:
        """Back to step 0 of the loaded move; the sample of step 0 is in the outputs."""
        self._check_reset()
        self.n = 0
        self.done = False
        if self._q_start is not None:
            self._q = self._q_start.copy()
        self._compute(0)
        status = self._write_outputs()
        if status != StepStatus.OK:
            raise KinematicsError(self.message)

    def step(self, n: int, h: float) -> int:
        """Advance to step n + 1 (contract step); returns a StepStatus, never raises."""
        self.n += 1
        self._compute(self.n)
        return self._write_outputs()

    # ---- state --------------------------------------------------------------------------
    def get_state(self) -> SegmentState:
        """A snapshot of the discrete state (step count, outputs, joint setpoint)."""
        q = None if self._q is None else self._q.copy()
        return SegmentState(self.n, self.s, self.sd, self.sdd, self.done, q)

    def set_state(self, state: SegmentState) -> None:
        """Restore a snapshot from ``get_state`` (same loaded move)."""
        self.n = state.n
        self.s, self.sd, self.sdd, self.done = state.s, state.sd, state.sdd, state.done
        self._q = None if state.q is None else state.q.copy()
