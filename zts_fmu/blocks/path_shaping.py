"""Shaping one move along a Cartesian path: the five commands of paper Fig. 1.

Unshaped, zero-time-delay (compress, then shape s: paper eq. 11-12), conventional delayed
shaping of s, shaping each joint, and shaping each Cartesian axis; each commanded pose is
the forward kinematics of its joint command, with its deviation from the path.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.blocks.ztd import delayed_shape, ztd_shape
from zts_fmu.checks import check_step
from zts_fmu.errors import PathError
from zts_fmu.motion.paths import Path, PathDeviation, path_deviation
from zts_fmu.motion.profiles import Profile
from zts_fmu.shaping.shaper import Shaper

if TYPE_CHECKING:
    from zts_fmu.motion.kinematics import Kinematics

__all__ = ["FIG1_VARIANTS", "Variant", "compare_variants"]

# ---- variants of paper Fig. 1 --------------------------------------------------------
FIG1_VARIANTS = ("unshaped", "ztd", "delayed", "joint", "cartesian")
"""The commands :func:`compare_variants` computes, in its order."""


@dataclass
class Variant:
    """One commanded motion: time [s], s (nan where not defined), joint and TCP commands."""

    name: str
    t: np.ndarray
    s: np.ndarray
    q: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    end_time: float
    deviation: PathDeviation = field(default=None)  # type: ignore[assignment]

    def to_dict(self) -> dict[str, Any]:
        return {
            "end_time": self.end_time,
            "path_deviation": self.deviation.position,
            "orientation_deviation": self.deviation.orientation,
        }


def _fk_all(kin: Kinematics, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    P = np.empty((q.shape[0], 3))
    R = np.empty((q.shape[0], 3, 3))
    for i in range(q.shape[0]):
        P[i], R[i] = kin.fk(q[i])
    return P, R


def _shape_samples(
    values_at: Callable[[np.ndarray], np.ndarray], shaper: Shaper, t: np.ndarray
) -> np.ndarray:
    """Conventional shaping sum_i A_i x(t - t_i), x given as a function of time."""
    out: Any = None
    for a_i, t_i in zip(shaper.amplitudes.tolist(), shaper.times.tolist(), strict=True):
        x = values_at(t - t_i)
        out = a_i * x if out is None else out + a_i * x
    return out


def compare_variants(
    path: Path,
    profile: Profile,
    shaper: Shaper,
    t_acc: float,
    h: float,
    kinematics: Kinematics,
    q_start: ArrayLike,
    variants: Sequence[str] | None = None,
    *,
    allow_delay: bool = False,
) -> dict[str, Variant]:
    """The five commands of paper Fig. 1 along one move, with their deviations.

    Variants: "unshaped" s(t); "ztd" (compressed by k, then shaped, paper eq. 11-12);
    "delayed" (s shaped without compression, ends at T + t_n); "joint" (the unshaped
    joint command shaped joint by joint); "cartesian" (the unshaped TCP position and
    rotation vector shaped axis by axis). Each commanded TCP pose is the forward
    kinematics of the joint command, so IK error counts as deviation too.

    Parameters
    ----------
    path, profile : the move; profile.duration = T [s]
    shaper : Shaper
    t_acc : float [s], t_n < t_acc < T
    h : float > 0, step [s]
    kinematics : zts_fmu.motion.kinematics.Kinematics
    q_start : array, IK start near the path's first pose [rad]
    variants : names of the variants to compute, default all five (each costs IK along
        the whole move; a caller that needs only some skips the others)
    allow_delay : bool, accept 0 <= t_acc <= t_n for "ztd" (eq. 11 generalised: the move
        is then delayed by t_n - t_acc; ``zts_fmu.blocks.ztd.ztd_shape``)

    Raises
    ------
    PathError
        ``variants`` names an unknown variant.
    """
    from scipy.spatial.transform import Rotation

    h = check_step(h)
    wanted = set(FIG1_VARIANTS if variants is None else variants)
    unknown = sorted(wanted - set(FIG1_VARIANTS))
    if unknown:
        raise PathError(
            f"unknown variant(s) {', '.join(map(repr, unknown))}: "
            f"known are {', '.join(FIG1_VARIANTS)}"
        )
    T = profile.duration
    kin = kinematics
    out: dict[str, Variant] = {}

    def from_s(name: str, t: np.ndarray, s: np.ndarray, end_time: float) -> None:
        P = path.positions(s)
        R = path.rotations(s)
        q = kin.ik_path(P, R, q_start)
        Pc, Rc = _fk_all(kin, q)
        out[name] = Variant(name, t, s, q, Pc, Rc, end_time)

    if "unshaped" in wanted:
        n_T = math.ceil(T / h - 1e-9)
        t_un = np.arange(n_T + 1) * h
        from_s("unshaped", t_un, profile.evaluate(t_un)[0], n_T * h)
    if "ztd" in wanted:
        ztd = ztd_shape(profile, shaper, t_acc, h, "exact", allow_delay=allow_delay)
        from_s("ztd", ztd.t, ztd.s, ztd.end_time)
    delayed = delayed_shape(profile, shaper, h)  # the time base of joint and cartesian too
    if "delayed" in wanted:
        from_s("delayed", delayed.t, delayed.s, delayed.end_time)

    t_d = delayed.t

    # Joint shaping: IK of the unshaped move at each impulse's delayed times.
    def q_at(tt: np.ndarray) -> np.ndarray:
        s = profile.evaluate(tt)[0]
        return kin.ik_path(path.positions(s), path.rotations(s), q_start)

    if "joint" in wanted:
        qj = _shape_samples(q_at, shaper, t_d)
        Pj, Rj = _fk_all(kin, qj)
        out["joint"] = Variant(
            "joint", t_d, np.full(t_d.size, np.nan), qj, Pj, Rj, delayed.end_time
        )

    # Cartesian shaping: each position axis and each rotation-vector axis (about R_start).
    r0 = path._r0

    def x_at(tt: np.ndarray) -> np.ndarray:
        s = profile.evaluate(tt)[0]
        rv = (r0.inv() * Rotation.from_matrix(path.rotations(s))).as_rotvec()
        return np.hstack([path.positions(s), rv])

    if "cartesian" in wanted:
        xc = _shape_samples(x_at, shaper, t_d)
        Rc_cmd = (r0 * Rotation.from_rotvec(xc[:, 3:])).as_matrix()
        qc = kin.ik_path(xc[:, :3], Rc_cmd, q_start)
        Pc, Rc = _fk_all(kin, qc)
        out["cartesian"] = Variant(
            "cartesian", t_d, np.full(t_d.size, np.nan), qc, Pc, Rc, delayed.end_time
        )
    for v in out.values():
        v.deviation = path_deviation(path, v.positions, v.rotations)
    return out
