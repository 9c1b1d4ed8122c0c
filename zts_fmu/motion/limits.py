"""Hard limits of a robot and the peaks of a commanded move against them.

A robot program asks for a profile (path speed, acceleration, jerk); the robot may do at
most its hard limits: path speed and acceleration, per-joint speed and acceleration, and
motor torque. Compressing a move by k (paper eq. 11) multiplies path speed by 1/k and
acceleration by 1/k^2, so every command a variant produces is checked here, on what reaches
the robot: the joint setpoints sent at the step h and, by their forward kinematics, the
TCP's speed and acceleration vector, the normal part v^2 / r on a curve included
(``SentCommandCheck``, ``sent_command_report``; ``CommandMap`` maps an arc-length command
to those setpoints before it runs). Torque is the inverse dynamics of the commanded joint
trajectory on a rigid model, given as a callable (this package imports no plant model; the
reference robot's is ``modelica_like_models.robot.rigid_inverse_dynamics``).
``path_command_report`` is the path-only check on a command's own derivatives, the one the
C core repeats (it has no geometry and no robot model).

``zts_fmu.blocks.t_acc.largest_t_acc`` finds the largest compression whose *shaped* command
(not the compressed one) keeps every hard limit, with t_acc allowed anywhere in [0, T): when
the headroom is not enough for t_acc > t_n, the move keeps the delay max(0, t_n - t_acc).

Embedded use. The fixed-step segment block takes t_acc = "auto" with a ``HardLimits``
and runs this search at each load (joint limits with its path and kinematics). The C core
and the shaper FMU take any t_acc in [0, T) and report the delay; their t_acc_mode = 1
(auto) runs this same search, operation for operation (same t_acc bit for bit), at
initialisation, on the path limits only (path_length, v_path_max, a_path_max). Joint
speed, acceleration and torque limits need the path map, the kinematics and the robot
model, which a controller's real-time loop and the FMU do not have: run
``largest_t_acc`` with ``sent=CommandMap(path, path_joint_map(...), inverse_dynamics)``
where the segment is planned (or read
``t_acc_auto.t_acc`` from ``zts shape --t-acc auto --json``) and give the result as the
segment's t_acc (t_acc_mode = 0); the block also takes a policy
``policy(profile) -> t_acc``. A result below t_n means that segment has no headroom for
zero delay: it is shaped with the delay max(0, t_n - t_acc) (docs/ztd-discrete.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, cast, overload

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.checks import check_step, finite_positive
from zts_fmu.errors import ZtsError

if TYPE_CHECKING:
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.paths import Path

__all__ = [
    "LimitsError",
    "HardLimits",
    "LimitReport",
    "LIMIT_RTOL",
    "SAMPLED_RTOL",
    "command_report",
    "path_command_report",
    "joint_command_report",
    "SentCommandCheck",
    "sent_command_report",
    "CommandMap",
    "path_joint_map",
]

LIMIT_RTOL = 1e-6
"""A peak within this relative margin of its limit holds it (a time-optimal profile meets
its limits exactly, and a product of floats may land a few ulps above)."""

SAMPLED_RTOL = 1e-3
"""The margin for peaks taken by differences of sampled positions (``joint_command_report``
without qd, qdd): a joint command from IK carries its position tolerance (1e-10 m) into the
second difference as up to 4e-10 / h^2, 4e-4 m/s^2 at h = 1 ms, 2e-4 of a 2 m/s^2 limit."""

InverseDynamics = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
JointMap = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


class LimitsError(ZtsError, ValueError):
    """A limit, a commanded trajectory or a search request is invalid."""


@overload
def _positive_scalar(label: str, value: None) -> None: ...
@overload
def _positive_scalar(label: str, value: float) -> float: ...
def _positive_scalar(label: str, value: float | None) -> float | None:
    if value is None:
        return None
    return finite_positive(value, label, LimitsError)


def _positive_vector(label: str, value) -> np.ndarray | None:
    if value is None:
        return None
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise LimitsError(f"{label} = {value!r}: it must be numbers") from None
    if arr.size == 0:
        raise LimitsError(f"{label} is empty: give one limit per joint")
    bad = np.flatnonzero(~(np.isfinite(arr) & (arr > 0.0)))
    if bad.size:
        i = int(bad[0])
        raise LimitsError(f"{label}[{i}] = {float(arr[i])!r}: every limit must be finite and > 0")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class HardLimits:
    """What the robot may do; None means "not limited".

    Parameters
    ----------
    path_speed : float > 0 or None, TCP speed [m/s]
    path_acc : float > 0 or None, TCP acceleration [m/s^2]: the length of the vector, its
        part along the path and the normal part v^2 / r on a curve together (what the
        sent-command check, ``sent_command_report``, measures; the path-only check of the
        C core, ``path_command_report`` without geometry, has only the part along the path)
    joint_speed : (nq,) floats > 0 or None [rad/s]
    joint_acc : (nq,) floats > 0 or None [rad/s^2]
    joint_torque : (nq,) floats > 0 or None, joint (motor, link-side) torque [N m]

    Raises
    ------
    LimitsError
        A limit that is not a finite number > 0 (naming it), or joint limits of
        different lengths.
    """

    path_speed: float | None = None
    path_acc: float | None = None
    joint_speed: np.ndarray | None = None
    joint_acc: np.ndarray | None = None
    joint_torque: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "path_speed", _positive_scalar("path_speed", self.path_speed))
        object.__setattr__(self, "path_acc", _positive_scalar("path_acc", self.path_acc))
        sizes = set()
        for name in ("joint_speed", "joint_acc", "joint_torque"):
            arr = _positive_vector(name, getattr(self, name))
            object.__setattr__(self, name, arr)
            if arr is not None:
                sizes.add(arr.size)
        if len(sizes) > 1:
            raise LimitsError(
                f"joint limits of different lengths {sorted(sizes)}: give one per joint"
            )

    @property
    def needs_joints(self) -> bool:
        """True when a joint speed, acceleration or torque limit is set."""
        return any(x is not None for x in (self.joint_speed, self.joint_acc, self.joint_torque))

    def to_dict(self) -> dict:
        """JSON-ready: the five limits (lists per joint, None where not limited)."""

        def lst(x):
            return None if x is None else x.tolist()

        return {
            "path_speed": self.path_speed,
            "path_acc": self.path_acc,
            "joint_speed": lst(self.joint_speed),
            "joint_acc": lst(self.joint_acc),
            "joint_torque": lst(self.joint_torque),
        }


# Short labels of the overrun text ("v +15 %", "qd2 +4 %"): path speed v, path acceleration
# a, joint speed qd, joint acceleration qdd, torque tau (joints numbered from 1).
_LABELS = {
    "path_speed": "v",
    "path_acc": "a",
    "joint_speed": "qd",
    "joint_acc": "qdd",
    "joint_torque": "tau",
}


@dataclass(frozen=True)
class LimitReport:
    """Peaks of one command against the hard limits.

    Attributes
    ----------
    peak_path_speed : float or None [m/s]; peak_path_acc : float or None [m/s^2]
    peak_joint_speed, peak_joint_acc, peak_joint_torque : (nq,) arrays or None
        [rad/s], [rad/s^2], [N m]
    ratios : dict, per limit name ("path_speed", ..., "joint_torque") peak / limit (a float
        for path limits, a list per joint), only for limits that are set and measured
    limit_ratio : float, the largest peak / limit over all of them (0 when none applies)
    limits_ok : bool, limit_ratio <= 1 + rtol (LIMIT_RTOL, or SAMPLED_RTOL for differences)
    worst : str, "ok" or the worst overrun as text, e.g. "v +15 %", "qdd2 +3.2 %"
    worst_limit : str or None, the name of the limit with the largest ratio ("joint_acc[1]")
    peak_path_acc_normal : float or None [m/s^2], the largest part of the TCP acceleration
        normal to its velocity (v^2 / r on a curve; measured by the sent-command check only)
    """

    peak_path_speed: float | None
    peak_path_acc: float | None
    peak_joint_speed: np.ndarray | None
    peak_joint_acc: np.ndarray | None
    peak_joint_torque: np.ndarray | None
    ratios: dict = field(default_factory=dict)
    limit_ratio: float = 0.0
    limits_ok: bool = True
    worst: str = "ok"
    worst_limit: str | None = None
    peak_path_acc_normal: float | None = None

    def to_dict(self) -> dict:
        """JSON-ready (strict JSON: lists and floats, None where not measured)."""

        def lst(x):
            return None if x is None else [float(v) for v in x]

        return {
            "peak_path_speed": self.peak_path_speed,
            "peak_path_acc": self.peak_path_acc,
            "peak_path_acc_normal": self.peak_path_acc_normal,
            "peak_joint_speed": lst(self.peak_joint_speed),
            "peak_joint_acc": lst(self.peak_joint_acc),
            "peak_joint_torque": lst(self.peak_joint_torque),
            "limit_ratio": self.limit_ratio,
            "limits_ok": self.limits_ok,
            "limits": self.worst,
            "worst_limit": self.worst_limit,
        }


def _overrun_text(name: str, joint: int | None, ratio: float) -> str:
    label = _LABELS[name] + ("" if joint is None else str(joint + 1))
    pct = (ratio - 1.0) * 100.0
    digits = f"{pct:.0f}" if pct >= 9.5 else f"{pct:.2g}"
    return f"{label} +{digits} %"


def _peak(x) -> float | None:
    if x is None:
        return None
    a = np.abs(np.asarray(x, dtype=float))
    if a.size == 0 or not np.all(np.isfinite(a)):
        raise LimitsError("a commanded trajectory is empty or not finite")
    return float(a.max())


def _peaks(x, nq_label: str) -> np.ndarray | None:
    if x is None:
        return None
    a = np.abs(np.asarray(x, dtype=float))
    if a.ndim != 2 or a.shape[0] == 0:
        raise LimitsError(f"{nq_label} must be samples x joints, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise LimitsError(f"{nq_label} is not finite")
    return a.max(axis=0)


def command_report(
    limits: HardLimits,
    *,
    path_speed: ArrayLike | None = None,
    path_acc: ArrayLike | None = None,
    qd: ArrayLike | None = None,
    qdd: ArrayLike | None = None,
    tau: ArrayLike | None = None,
    rtol: float = LIMIT_RTOL,
) -> LimitReport:
    """Peaks of sampled command quantities against ``limits``.

    Parameters
    ----------
    limits : HardLimits
    path_speed : (N,) TCP speed along the path [m/s] or None
    path_acc : (N,) TCP acceleration along the path [m/s^2] or None
    qd, qdd : (N, nq) joint speed [rad/s] and acceleration [rad/s^2] or None
    tau : (N, nq) joint torque [N m] or None
    rtol : float >= 0, a peak up to (1 + rtol) x its limit holds it

    Returns
    -------
    LimitReport
        The peak of |x| per quantity; ratios and limit_ratio only over limits that are
        both set and given a trajectory here.

    Raises
    ------
    LimitsError
        A trajectory of the wrong shape, not finite, or joint counts that differ from the
        limits'.
    """
    peaks: dict[str, Any] = {  # a float per path quantity, an array per joint one
        "path_speed": _peak(path_speed),
        "path_acc": _peak(path_acc),
        "joint_speed": _peaks(qd, "qd"),
        "joint_acc": _peaks(qdd, "qdd"),
        "joint_torque": _peaks(tau, "tau"),
    }
    ratios: dict = {}
    best, best_name, best_joint = 0.0, None, None
    for name, peak in peaks.items():
        lim = getattr(limits, name)
        if lim is None or peak is None:
            continue
        if np.ndim(lim):
            if peak.size != lim.size:
                raise LimitsError(
                    f"{name}: the command has {peak.size} joints, the limits {lim.size}"
                )
            r = peak / lim
            ratios[name] = r.tolist()
            j = int(np.argmax(r))
            if r[j] > best:
                best, best_name, best_joint = float(r[j]), name, j
        else:
            r = peak / lim
            ratios[name] = float(r)
            if r > best:
                best, best_name, best_joint = float(r), name, None
    ok = best <= 1.0 + rtol
    worst = "ok" if ok else _overrun_text(cast(str, best_name), best_joint, best)  # over: named
    worst_limit = None
    if best_name is not None:
        worst_limit = best_name if best_joint is None else f"{best_name}[{best_joint}]"
    return LimitReport(
        peak_path_speed=peaks["path_speed"],
        peak_path_acc=peaks["path_acc"],
        peak_joint_speed=peaks["joint_speed"],
        peak_joint_acc=peaks["joint_acc"],
        peak_joint_torque=peaks["joint_torque"],
        ratios=ratios,
        limit_ratio=best,
        limits_ok=ok,
        worst=worst,
        worst_limit=worst_limit,
    )


def _torque(inverse_dynamics, q, qd, qdd):
    if inverse_dynamics is None:
        return None
    tau = np.asarray(inverse_dynamics(q, qd, qdd), dtype=float)
    if tau.shape != np.shape(q):
        raise LimitsError(
            f"inverse_dynamics returned shape {tau.shape}, expected {np.shape(q)} "
            "(samples x joints)"
        )
    return tau


def path_command_report(
    limits: HardLimits,
    s: ArrayLike,
    sd: ArrayLike,
    sdd: ArrayLike,
    length: float,
    *,
    joint_map: JointMap | None = None,
    inverse_dynamics: InverseDynamics | None = None,
) -> LimitReport:
    """Peaks of an arc-length command S(t) along a path of ``length`` metres.

    Path speed is length |dS/dt|, path acceleration length |d2S/dt2| (along the path). With
    a joint map q(S) (``path_joint_map``) the joint command follows exactly by the chain
    rule, q' = q_s S', q'' = q_ss S'^2 + q_s S'', and its torque by ``inverse_dynamics``.

    Parameters
    ----------
    limits : HardLimits
    s, sd, sdd : (N,) S in [0, 1], dS/dt [1/s], d2S/dt2 [1/s^2]
    length : float > 0, path length [m]
    joint_map : callable ``joint_map(S) -> (q, dq/dS, d2q/dS2)``, each (N, nq), or None
        (then the joint limits are not checked)
    inverse_dynamics : callable ``(q, qd, qdd) -> tau``, all (N, nq), or None

    Raises
    ------
    LimitsError
        Joint limits set but no joint map; bad shapes; a non-positive length.
    """
    length = _positive_scalar("length", length)
    s = np.asarray(s, dtype=float)
    sd = np.asarray(sd, dtype=float)
    sdd = np.asarray(sdd, dtype=float)
    if not (s.shape == sd.shape == sdd.shape and s.ndim == 1):
        raise LimitsError(f"s, sd, sdd must be 1-D of one length, got {s.shape}, {sd.shape}")
    qd = qdd = tau = None
    if joint_map is not None:
        q, q1, q2 = joint_map(s)
        qd = q1 * sd[:, None]
        qdd = q2 * (sd * sd)[:, None] + q1 * sdd[:, None]
        tau = _torque(inverse_dynamics, q, qd, qdd)
    elif limits.needs_joints:
        raise LimitsError("joint limits are set: give a joint_map to check them")
    return command_report(
        limits, path_speed=length * sd, path_acc=length * sdd, qd=qd, qdd=qdd, tau=tau
    )


def joint_command_report(
    limits: HardLimits,
    q: ArrayLike,
    h: float,
    *,
    qd: ArrayLike | None = None,
    qdd: ArrayLike | None = None,
    tcp: ArrayLike | None = None,
    inverse_dynamics: InverseDynamics | None = None,
    rtol: float | None = None,
) -> LimitReport:
    """Peaks of a joint command q(t) sampled at step h (any variant: joint, cartesian, ...).

    Derivatives not given are central differences of the samples (``numpy.gradient``,
    second order inside, first order at the ends). The path speed and acceleration come
    from the commanded TCP positions when given: speed |p'|, acceleration along the
    motion p'' . p' / |p'| (|p''| where the TCP is at rest), so a command that bends off
    its path is measured along the way it really goes.

    Parameters
    ----------
    limits : HardLimits
    q : (N, nq) joint positions [rad], N >= 2
    h : float > 0, step [s]
    qd, qdd : (N, nq) or None [rad/s], [rad/s^2]
    tcp : (N, 3) commanded TCP positions [m] or None
    inverse_dynamics : callable ``(q, qd, qdd) -> tau`` or None
    rtol : float >= 0 or None, the margin of ``command_report``; default SAMPLED_RTOL when
        any peak comes from differences (no qd or qdd given, or a tcp), else LIMIT_RTOL
    """
    h = check_step(h)
    if rtol is None:
        rtol = SAMPLED_RTOL if (qd is None or qdd is None or tcp is not None) else LIMIT_RTOL
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[0] < 2:
        raise LimitsError(f"q must be samples x joints with at least 2 samples, got {q.shape}")
    qd = np.gradient(q, h, axis=0) if qd is None else np.asarray(qd, dtype=float)
    qdd = np.gradient(qd, h, axis=0) if qdd is None else np.asarray(qdd, dtype=float)
    v = a_t = None
    if tcp is not None:
        p = np.asarray(tcp, dtype=float)
        if p.shape != (q.shape[0], 3):
            raise LimitsError(f"tcp must be {q.shape[0]} x 3 positions, got {p.shape}")
        vel = np.gradient(p, h, axis=0)
        acc = np.gradient(vel, h, axis=0)
        v = np.linalg.norm(vel, axis=1)
        moving = v > 1e-9 * max(float(v.max()), 1e-300)
        a_t = np.linalg.norm(acc, axis=1)
        a_t[moving] = np.einsum("ij,ij->i", acc[moving], vel[moving]) / v[moving]
    tau = _torque(inverse_dynamics, q, qd, qdd)
    return command_report(
        limits, path_speed=v, path_acc=a_t, qd=qd, qdd=qdd, tau=tau, rtol=float(rtol)
    )


REST_SPEED = 1e-6
"""Below this TCP speed [m/s] the acceleration has no normal part to report (at rest its
direction is undefined; the vector's length is checked all the same)."""


class SentCommandCheck:
    """Peaks of the joint setpoints sent, sampled at step h, against the hard limits.

    What reaches the robot is a joint setpoint every h. Its rates are differences of those
    samples, taken as a drive that interpolates between setpoints sees them, with the
    command at rest (held) before its first sample and after its last one:

    - joint speed |q_{n+1} - q_n| / h (each interval), TCP speed |p_{n+1} - p_n| / h;
    - joint acceleration |q_{n+1} - 2 q_n + q_{n-1}| / h^2, TCP acceleration the length of
      the vector (p_{n+1} - 2 p_n + p_{n-1}) / h^2: its part along the motion and its normal
      part v^2 / r together (the normal part's peak is reported on its own too);
    - rigid-body torque by ``inverse_dynamics`` at q_n with the central speed
      (q_{n+1} - q_{n-1}) / (2 h) and the acceleration above.

    Exactly sampled, a profile's differences are means of its rates over the samples'
    interval (mean value theorem), so they never exceed its continuous peaks; a rule that
    bends between samples (streaming interpolation, a scheduled delay) shows in them. The
    TCP positions p_n are the forward kinematics of q_n (``tcp``).

    Rows come in blocks (``add``), so a run's trace is never read whole; every row's
    figures use the same neighbours as a whole read, so the report is the same bit for bit.

    Parameters
    ----------
    limits : HardLimits
    h : float > 0, the step of the setpoints [s]
    inverse_dynamics : callable ``(q, qd, qdd) -> tau`` or None (torque not checked)
    rtol : float >= 0, a peak up to (1 + rtol) x its limit holds it (SAMPLED_RTOL: the
        IK's position tolerance in second differences)
    """

    def __init__(
        self,
        limits: HardLimits,
        h: float,
        *,
        inverse_dynamics: InverseDynamics | None = None,
        rtol: float = SAMPLED_RTOL,
    ) -> None:
        self.limits = limits
        self.h = check_step(h)
        self.inverse_dynamics = inverse_dynamics
        self.rtol = float(rtol)
        self._carry_q: np.ndarray | None = None  # the last two rows (or the rest row)
        self._carry_p: np.ndarray | None = None
        self._peak: dict[str, Any] = {}
        self.rows = 0

    def _fold(self, name: str, values: np.ndarray) -> None:
        if values.shape[0] == 0:
            return
        m = np.abs(values).max(axis=0)
        old = self._peak.get(name)
        self._peak[name] = m if old is None else np.maximum(old, m)

    def _centres(self, q: np.ndarray | None, p: np.ndarray | None) -> None:
        """Figures of rows 1 .. len - 2 of q and p, with their neighbours there."""
        h = self.h
        if q is not None and q.shape[0] >= 3:
            dq = np.diff(q, axis=0) / h
            self._fold("qd", dq)
            qdd = (dq[1:] - dq[:-1]) / h
            self._fold("qdd", qdd)
            if self.inverse_dynamics is not None:
                qd_c = (q[2:] - q[:-2]) / (2.0 * h)
                self._fold("tau", _torque(self.inverse_dynamics, q[1:-1], qd_c, qdd))
        if p is None or p.shape[0] < 3:
            return
        dp = np.diff(p, axis=0) / h
        self._fold("v", np.linalg.norm(dp, axis=1))
        acc = (dp[1:] - dp[:-1]) / h
        self._fold("a", np.linalg.norm(acc, axis=1))
        vel = 0.5 * (dp[1:] + dp[:-1])  # the central speed at the row
        speed = np.linalg.norm(vel, axis=1)
        moving = speed > REST_SPEED
        normal = np.zeros(speed.shape)
        if np.any(moving):
            u = vel[moving] / speed[moving, None]
            a_m = acc[moving]
            along = np.einsum("ij,ij->i", a_m, u)
            normal[moving] = np.linalg.norm(a_m - along[:, None] * u, axis=1)
        self._fold("a_n", normal)

    @staticmethod
    def _rows(x: ArrayLike | None, cols: int | None, label: str) -> np.ndarray | None:
        if x is None:
            return None
        a = np.asarray(x, dtype=float)
        if a.ndim != 2 or a.shape[0] == 0 or (cols is not None and a.shape[1] != cols):
            raise LimitsError(f"{label} must be samples x {cols or 'joints'}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise LimitsError(f"{label} is not finite")
        return a

    def add(self, q: ArrayLike | None, tcp: ArrayLike | None = None) -> None:
        """The next rows of the command: joint setpoints q (m, nq) [rad] and their TCP
        positions (m, 3) [m] (forward kinematics), either None where not checked."""
        q = self._rows(q, None, "q")
        p = self._rows(tcp, 3, "tcp")
        if q is None and p is None:
            raise LimitsError("give the joint setpoints, their TCP positions or both")
        if q is not None and p is not None and p.shape[0] != q.shape[0]:
            raise LimitsError(f"tcp has {p.shape[0]} rows, q {q.shape[0]}")
        if self.rows and ((q is None) != (self._carry_q is None)
                          or (p is None) != (self._carry_p is None)):  # fmt: skip
            raise LimitsError("give the same kinds of rows in every block")
        if self.limits.needs_joints and q is None:
            raise LimitsError("joint limits are set: give the joint setpoints to check them")
        if not self.rows:  # at rest before the first sample: it is held there
            self._carry_q = None if q is None else q[:1]
            self._carry_p = None if p is None else p[:1]
        q_ext = None if q is None else np.concatenate((cast(np.ndarray, self._carry_q), q))
        p_ext = None if p is None else np.concatenate((cast(np.ndarray, self._carry_p), p))
        self._centres(q_ext, p_ext)
        self._carry_q = None if q_ext is None else q_ext[-2:]
        self._carry_p = None if p_ext is None else p_ext[-2:]
        self.rows += (q if q is not None else cast(np.ndarray, p)).shape[0]

    def report(self) -> LimitReport:
        """The peaks so far against the limits, the command held at rest after its last row."""
        if self.rows < 2:
            raise LimitsError(f"a command of {self.rows} samples has no rates to check")

        def held(x):
            return None if x is None else np.concatenate((x, x[-1:]))

        saved = self._peak
        self._peak = dict(saved)
        try:
            self._centres(held(self._carry_q), held(self._carry_p))  # the last row, held
            peak = self._peak
        finally:
            self._peak = saved
        joints = self._carry_q is not None
        path = self._carry_p is not None

        def row(name):
            return peak[name][None, :] if name in peak else None

        rep = command_report(
            self.limits,
            path_speed=peak["v"] if path else None,
            path_acc=peak["a"] if path else None,
            qd=row("qd") if joints else None,
            qdd=row("qdd") if joints else None,
            tau=row("tau") if joints else None,
            rtol=self.rtol,
        )
        return replace(rep, peak_path_acc_normal=float(peak["a_n"])) if path else rep


def sent_command_report(
    limits: HardLimits,
    q: ArrayLike | None,
    h: float,
    *,
    tcp: ArrayLike | None = None,
    inverse_dynamics: InverseDynamics | None = None,
    rtol: float = SAMPLED_RTOL,
) -> LimitReport:
    """Peaks of joint setpoints q (N, nq) sent every h [s] (``SentCommandCheck``, one block).

    ``tcp`` (N, 3) [m] is their forward kinematics (TCP speed and acceleration vector);
    without it the path limits are not checked. The check every variant, every t_acc
    search with a path (``zts_fmu.blocks.t_acc``) and the run (cosim.experiment.wiring) use.
    """
    check = SentCommandCheck(limits, h, inverse_dynamics=inverse_dynamics, rtol=rtol)
    check.add(q, tcp)
    return check.report()


@dataclass(frozen=True)
class CommandMap:
    """How an arc-length command becomes the setpoints sent: the path's pose, then the IK.

    A command S_n sampled at the controller's step h reaches the robot as the joint
    setpoints q_n = q(S_n) (the IK of the path's pose, ``joint_map``) and moves the TCP to
    p(S_n) on the path (their forward kinematics, to the IK's tolerance). ``report`` checks
    those, by ``sent_command_report``: what the t_acc search, the scheduled design and
    ``zts shape`` check before anything runs, as the run checks its trace.

    Attributes
    ----------
    path : zts_fmu.motion.paths.Path
    joint_map : callable ``joint_map(S) -> (q, dq/dS, d2q/dS2)`` (``path_joint_map``) or
        None: no joint setpoints (then joint limits cannot be checked)
    inverse_dynamics : callable ``(q, qd, qdd) -> tau`` or None
    rtol : float >= 0, the margin of the check (default LIMIT_RTOL): the planned setpoints
        are exact (the path's points; the joint map to the IK's tolerance), so a search on
        them holds each limit itself, not the margin SAMPLED_RTOL a run's measured trace
        needs for the IK's position tolerance in its second differences
    """

    path: Path
    joint_map: JointMap | None = None
    inverse_dynamics: InverseDynamics | None = None
    rtol: float = LIMIT_RTOL

    def setpoints(self, s: ArrayLike) -> tuple[np.ndarray | None, np.ndarray]:
        """(q (N, nq) or None, p (N, 3)) of the command S (N,)."""
        s = np.asarray(s, dtype=float).reshape(-1)
        q = None if self.joint_map is None else self.joint_map(s)[0]
        return q, self.path.positions(s)

    def report(self, limits: HardLimits, s: ArrayLike, h: float) -> LimitReport:
        """Peaks of the setpoints of the command S (N,) sent every h [s]."""
        if limits.needs_joints and self.joint_map is None:
            raise LimitsError("joint limits are set: give a joint_map to check them")
        q, p = self.setpoints(s)
        return sent_command_report(limits, q, h, tcp=p, inverse_dynamics=self.inverse_dynamics,
                                   rtol=self.rtol)  # fmt: skip


def path_joint_map(
    path: Path, kinematics: Kinematics, q_start: ArrayLike, samples: int = 2001
) -> JointMap:
    """q(S) along a path by IK on a grid of S, as cubic splines with their two derivatives.

    One spline per piece of the path (``path.breaks``): the curvature jumps where a line
    meets a blend, and so does d2q/dS2, which one spline across the joint would smear over
    its neighbouring knots (and into the second differences of the sampled command).

    Parameters
    ----------
    path : zts_fmu.motion.paths.Path
    kinematics : zts_fmu.motion.kinematics.Kinematics
    q_start : (nq,) IK start near the path's first pose [rad]
    samples : int >= 4, grid points over S in [0, 1] (shared by the pieces by length, at
        least 4 a piece)

    Returns
    -------
    callable ``joint_map(S) -> (q, dq/dS, d2q/dS2)``, each (len(S), nq)
    """
    from scipy.interpolate import CubicSpline

    if int(samples) != samples or samples < 4:
        raise LimitsError(f"samples = {samples!r}: it must be a whole number >= 4")
    breaks = np.asarray(getattr(path, "breaks", np.array([0.0, 1.0])), dtype=float)
    grids = [
        np.linspace(a, b, max(4, int(math.ceil((b - a) * (int(samples) - 1))) + 1))
        for a, b in zip(breaks[:-1], breaks[1:], strict=True)
    ]
    grid = np.concatenate([g if i == 0 else g[1:] for i, g in enumerate(grids)])
    q = kinematics.ik_path(path.positions(grid), path.rotations(grid), q_start)
    splines = []
    at = 0
    for i, g in enumerate(grids):
        n = g.size if i == 0 else g.size - 1
        lo = at - (0 if i == 0 else 1)
        sp = CubicSpline(g, q[lo : at + n], axis=0)
        splines.append((sp, sp.derivative(1), sp.derivative(2)))
        at += n
    inner = breaks[1:-1]

    def joint_map(s):
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        if len(splines) == 1:
            sp, d1, d2 = splines[0]
            return sp(s), d1(s), d2(s)
        k = np.searchsorted(inner, s, side="right")
        out = [np.empty(s.shape + (q.shape[1],)) for _ in range(3)]
        for i, fns in enumerate(splines):
            sel = k == i
            if np.any(sel):
                for o, f in zip(out, fns, strict=True):
                    o[sel] = f(s[sel])
        return out[0], out[1], out[2]

    return joint_map
