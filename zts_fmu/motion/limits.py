"""Hard limits of a robot and the peaks of a commanded move against them.

A robot program asks for a profile (path speed, acceleration, jerk); the robot may do at
most its hard limits: path speed and acceleration, per-joint speed and acceleration, and
motor torque. Compressing a move by k (paper eq. 11) multiplies path speed by 1/k and
acceleration by 1/k^2, so every command a variant produces is checked here, on the command
itself. Torque is the inverse dynamics of the commanded joint trajectory on a rigid model,
given as a callable (this package imports no plant model; the reference robot's is
``modelica_like_models.robot.rigid_inverse_dynamics``).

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
``largest_t_acc`` with ``path_joint_map`` where the segment is planned (or read
``t_acc_auto.t_acc`` from ``zts shape --t-acc auto --json``) and give the result as the
segment's t_acc (t_acc_mode = 0); the block also takes a policy
``policy(profile) -> t_acc``. A result below t_n means that segment has no headroom for
zero delay: it is shaped with the delay max(0, t_n - t_acc) (docs/ztd-discrete.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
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
    path_speed : float > 0 or None, TCP speed along the path [m/s]
    path_acc : float > 0 or None, TCP acceleration along the path [m/s^2]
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

    def to_dict(self) -> dict:
        """JSON-ready (strict JSON: lists and floats, None where not measured)."""

        def lst(x):
            return None if x is None else [float(v) for v in x]

        return {
            "peak_path_speed": self.peak_path_speed,
            "peak_path_acc": self.peak_path_acc,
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


def path_joint_map(
    path: Path, kinematics: Kinematics, q_start: ArrayLike, samples: int = 2001
) -> JointMap:
    """q(S) along a path by IK on a grid of S, as a cubic spline with its two derivatives.

    Parameters
    ----------
    path : zts_fmu.motion.paths.Path
    kinematics : zts_fmu.motion.kinematics.Kinematics
    q_start : (nq,) IK start near the path's first pose [rad]
    samples : int >= 4, grid points over S in [0, 1]

    Returns
    -------
    callable ``joint_map(S) -> (q, dq/dS, d2q/dS2)``, each (len(S), nq)
    """
    from scipy.interpolate import CubicSpline

    if int(samples) != samples or samples < 4:
        raise LimitsError(f"samples = {samples!r}: it must be a whole number >= 4")
    grid = np.linspace(0.0, 1.0, int(samples))
    q = kinematics.ik_path(path.positions(grid), path.rotations(grid), q_start)
    spline = CubicSpline(grid, q, axis=0)
    d1, d2 = spline.derivative(1), spline.derivative(2)

    def joint_map(s):
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        return spline(s), d1(s), d2(s)

    return joint_map


