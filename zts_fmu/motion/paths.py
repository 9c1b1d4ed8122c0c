"""Cartesian paths with orientation, the deviation of commanded poses, and move programs.

A path maps the normalised arc length s in [0, 1] (paper eq. 10) to a pose: a position on
a straight line, a circular arc, or a polyline whose corners are blended by circular arcs
of a given radius, and an orientation that moves from the start to the end orientation by
spherical interpolation along s. Every piece has an analytic arc length.

On top of the paths: the deviation of commanded TCP poses from the geometric path, and the
timeline of a program of several moves with dwells. Shaping moves along a path (the
commands of paper Fig. 1) is zts_fmu.blocks.path_shaping.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.errors import PathError

if TYPE_CHECKING:
    from scipy.spatial.transform import Rotation


Orientation = Any
"""A tool orientation: a scipy ``Rotation``, a 3 x 3 rotation matrix, or None (identity, or
the start's orientation at the end)."""

__all__ = [
    "PathError",
    "Path",
    "LinePath",
    "ArcPath",
    "PolylinePath",
    "PathDeviation",
    "path_deviation",
    "program_timeline",
    "ProgramTimeline",
    "dwell_steps",
]


def _point(label: str, value: ArrayLike) -> np.ndarray:
    p = np.asarray(value, dtype=float).reshape(-1)
    if p.size != 3:
        raise PathError(f"{label} = {np.asarray(value).tolist()} must have 3 coordinates [m]")
    if not np.all(np.isfinite(p)):
        raise PathError(f"{label} = {p.tolist()} is not finite")
    return p


def _rotation(label: str, value: Orientation) -> Rotation:
    from scipy.spatial.transform import Rotation

    if value is None:
        return Rotation.identity()
    if isinstance(value, Rotation):
        return value
    R = np.asarray(value, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise PathError(f"{label} must be a finite 3x3 rotation matrix, got {R.tolist()}")
    if np.max(np.abs(R.T @ R - np.eye(3))) > 1e-9 or np.linalg.det(R) < 0:
        raise PathError(f"{label} = {R.tolist()} is not a rotation matrix (R^T R != I)")
    return Rotation.from_matrix(R)


class _Line:
    """Straight piece a -> b."""

    def __init__(self, a: np.ndarray, b: np.ndarray) -> None:
        self.a, self.b = a, b
        self.length = float(np.linalg.norm(b - a))
        self.u = (b - a) / self.length

    def point(self, ell: np.ndarray) -> np.ndarray:
        return self.a + ell[:, None] * self.u

    def project(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ell = np.clip((pts - self.a) @ self.u, 0.0, self.length)
        return np.linalg.norm(pts - self.point(ell), axis=1), ell


class _Arc:
    """Circular piece: centre c, radius r, start direction e1, in-plane e2, angle phi."""

    def __init__(self, c: np.ndarray, r: float, e1: np.ndarray, e2: np.ndarray, phi: float) -> None:
        self.c, self.r, self.e1, self.e2, self.phi = c, r, e1, e2, phi
        self.length = r * phi

    def point(self, ell: np.ndarray) -> np.ndarray:
        th = ell / self.r
        return self.c + self.r * (np.cos(th)[:, None] * self.e1 + np.sin(th)[:, None] * self.e2)

    def project(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = pts - self.c
        x, y = d @ self.e1, d @ self.e2
        # Angle in [-pi, pi) measured from the start, rotated so the arc's middle is at 0.
        mid = 0.5 * self.phi
        th = np.arctan2(y, x)
        th = np.mod(th - mid + math.pi, 2 * math.pi) - math.pi + mid
        th = np.clip(th, 0.0, self.phi)
        ell = self.r * th
        return np.linalg.norm(pts - self.point(ell), axis=1), ell


def _arc_from_three_points(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> _Arc:
    a, b = p1 - p0, p2 - p0
    n = np.cross(a, b)
    nn = float(np.dot(n, n))
    scale = max(float(np.dot(a, a)), float(np.dot(b, b)))
    if nn <= 1e-18 * scale * scale:
        raise PathError(
            f"arc points {p0.tolist()}, {p1.tolist()}, {p2.tolist()} are collinear: no circle"
        )
    # Circumcentre of the triangle (standard formula).
    c = p0 + (np.dot(a, a) * np.cross(b, n) + np.dot(b, b) * np.cross(n, a)) / (2.0 * nn)
    r = float(np.linalg.norm(p0 - c))
    e1 = (p0 - c) / r
    axis = n / math.sqrt(nn)
    e2 = np.cross(axis, e1)
    end = p2 - c
    phi = math.atan2(float(end @ e2), float(end @ e1))
    if phi <= 0.0:
        phi += 2.0 * math.pi
    return _Arc(c, r, e1, e2, phi)


class Path:
    """Base of paths: pieces of analytic arc length and a slerp of the orientation along s.

    Attributes
    ----------
    length : float, total arc length [m]
    """

    def __init__(
        self, pieces: Sequence[_Line | _Arc], R_start: Orientation, R_end: Orientation
    ) -> None:
        from scipy.spatial.transform import Rotation, Slerp

        self._pieces = pieces
        lengths = np.array([p.length for p in pieces])
        self.length = float(lengths.sum())
        if not (self.length > 1e-9):
            raise PathError(f"path length is {self.length!r} m: a path needs length > 1e-9 m")
        self._starts = np.concatenate(([0.0], np.cumsum(lengths)[:-1]))
        r0 = _rotation("start orientation", R_start)
        r1 = _rotation("end orientation", R_end if R_end is not None else r0)
        self._slerp = Slerp([0.0, 1.0], Rotation.concatenate([r0, r1]))
        self._rotvec = (r0.inv() * r1).as_rotvec()
        self._r0 = r0
        # Angular velocity along s (world axes) is constant for a slerp: R0 w_body.
        self.angular_rate = r0.apply(self._rotvec)

    @property
    def breaks(self) -> np.ndarray:
        """S at the ends of the path's pieces, 0 .. 1 (the curvature may jump there)."""
        return np.append(self._starts / self.length, 1.0)

    @property
    def min_radius(self) -> float:
        """The tightest radius of curvature along the path [m]: inf for straight pieces
        only, 0 for a sharp corner (a polyline with blend radius 0 that turns)."""
        radii = [p.r for p in self._pieces if isinstance(p, _Arc)]
        return min(radii, default=math.inf)

    # -- evaluation ---------------------------------------------------------------------
    def _check_s(self, s: ArrayLike) -> np.ndarray:
        s = np.asarray(s, dtype=float)
        if not np.isfinite(s).all():
            raise PathError("normalised arc length s is not finite")
        # np.clip on finite values, without its wrapper's cost (2 us a call in a 1 kHz loop)
        return np.minimum(np.maximum(s, 0.0), 1.0)

    def positions(self, s: ArrayLike) -> np.ndarray:
        """Positions (N, 3) [m] at normalised arc lengths s (clamped to [0, 1])."""
        s = np.atleast_1d(self._check_s(s))
        ell = s * self.length
        if len(self._pieces) == 1:  # a line or an arc: no piece lookup (a loop calls this)
            piece = self._pieces[0]
            return piece.point(np.minimum(np.maximum(ell, 0.0), piece.length))
        out = np.empty((ell.size, 3))
        k = np.clip(np.searchsorted(self._starts, ell, side="right") - 1, 0, len(self._pieces) - 1)
        for i, piece in enumerate(self._pieces):
            sel = k == i
            if np.any(sel):
                out[sel] = piece.point(np.clip(ell[sel] - self._starts[i], 0.0, piece.length))
        return out

    def rotations(self, s: ArrayLike) -> np.ndarray:
        """Rotation matrices (N, 3, 3) at s: spherical interpolation from start to end."""
        s = np.atleast_1d(self._check_s(s))
        return self._slerp(s).as_matrix()

    def pose(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) [m] and rotation (3, 3) at one normalised arc length s."""
        return self.positions([s])[0], self.rotations([s])[0]

    def tangent(self, s: ArrayLike) -> np.ndarray:
        """dp/ds (N, 3) [m]: unit tangent times the length (central difference of 1e-7)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        e = 1e-7
        lo, hi = np.clip(s - e, 0.0, 1.0), np.clip(s + e, 0.0, 1.0)
        return (self.positions(hi) - self.positions(lo)) / (hi - lo)[:, None]

    # -- geometry -----------------------------------------------------------------------
    def project(self, points: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Distance [m] of each point from the geometric path and s of its closest point."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        best = np.full(pts.shape[0], np.inf)
        best_ell = np.zeros(pts.shape[0])
        for start, piece in zip(self._starts, self._pieces, strict=True):
            d, ell = piece.project(pts)
            better = d < best
            best[better] = d[better]
            best_ell[better] = start + ell[better]
        return best, best_ell / self.length


class LinePath(Path):
    """Straight line from p_start to p_end [m], orientation slerped from R_start to R_end.

    Raises
    ------
    PathError
        A non-finite point, or a zero-length line (with no orientation change).
    """

    def __init__(
        self,
        p_start: ArrayLike,
        p_end: ArrayLike,
        R_start: Orientation = None,
        R_end: Orientation = None,
    ) -> None:
        a, b = _point("line start", p_start), _point("line end", p_end)
        if np.linalg.norm(b - a) <= 1e-9:
            raise PathError(
                f"line from {a.tolist()} to {b.tolist()} has zero length: a path needs "
                "length > 1e-9 m"
            )
        super().__init__([_Line(a, b)], R_start, R_end)


class ArcPath(Path):
    """Circular arc from p_start through p_via to p_end [m] (the circle through the three)."""

    def __init__(
        self,
        p_start: ArrayLike,
        p_via: ArrayLike,
        p_end: ArrayLike,
        R_start: Orientation = None,
        R_end: Orientation = None,
    ) -> None:
        a = _point("arc start", p_start)
        v = _point("arc via point", p_via)
        b = _point("arc end", p_end)
        for la, x, lb, y in (("start", a, "via", v), ("via", v, "end", b), ("start", a, "end", b)):
            if np.linalg.norm(x - y) <= 1e-9:
                raise PathError(f"arc {la} and {lb} points coincide at {x.tolist()}")
        arc = _arc_from_three_points(a, v, b)
        # The arc from start to end must pass the via point: choose the side that does.
        d, _ = arc.project(v[None, :])
        if d[0] > 1e-9 * max(1.0, arc.r):  # pragma: no cover - circumcircle holds v
            raise PathError("arc via point is not on the arc")
        super().__init__([arc], R_start, R_end)
        self.radius = arc.r
        self.angle = arc.phi
        self.centre = arc.c


class PolylinePath(Path):
    """Polyline through waypoints [m] with each corner blended by a circular arc of radius R.

    The blend of a corner with turning angle theta starts R tan(theta / 2) before the
    waypoint and ends as far after it; the arc is tangent to both segments, so the path is
    C1. Radius 0 keeps sharp corners.

    Raises
    ------
    PathError
        Fewer than 2 points, a non-finite point, coincident consecutive points, a negative
        or non-finite radius, or blends that do not fit the segments (naming the corner).
    """

    def __init__(
        self,
        points: Sequence[ArrayLike],
        radius: float = 0.0,
        R_start: Orientation = None,
        R_end: Orientation = None,
    ) -> None:
        pts = [_point(f"waypoint {i + 1}", p) for i, p in enumerate(points)]
        if len(pts) < 2:
            raise PathError(f"a polyline needs at least 2 points, got {len(pts)}")
        r = float(radius)
        if not (math.isfinite(r) and r >= 0.0):
            raise PathError(f"blend radius R = {radius!r} m: it must be finite and >= 0")
        for i in range(len(pts) - 1):
            if np.linalg.norm(pts[i + 1] - pts[i]) <= 1e-9:
                raise PathError(
                    f"waypoints {i + 1} and {i + 2} coincide at {pts[i].tolist()}: "
                    "zero-length segment"
                )
        # Tangent distance of each interior corner.
        cut = [0.0] * len(pts)
        turn = [0.0] * len(pts)
        for i in range(1, len(pts) - 1):
            u_in = pts[i] - pts[i - 1]
            u_out = pts[i + 1] - pts[i]
            u_in /= np.linalg.norm(u_in)
            u_out /= np.linalg.norm(u_out)
            c = float(np.clip(u_in @ u_out, -1.0, 1.0))
            theta = math.acos(c)
            if theta > math.pi - 1e-9:
                raise PathError(f"waypoint {i + 1} reverses the path: a blend cannot turn 180 deg")
            turn[i] = theta
            cut[i] = r * math.tan(0.5 * theta) if theta > 1e-12 else 0.0
        for i in range(len(pts) - 1):
            seg = float(np.linalg.norm(pts[i + 1] - pts[i]))
            if cut[i] + cut[i + 1] > seg + 1e-12:
                raise PathError(
                    f"blend radius R = {r!r} m is too large for segment {i + 1} (length "
                    f"{seg:.6g} m): its corner blends need {cut[i] + cut[i + 1]:.6g} m"
                )
        pieces: list[_Line | _Arc] = []
        start = pts[0]
        for i in range(1, len(pts)):
            u_in = (pts[i] - pts[i - 1]) / np.linalg.norm(pts[i] - pts[i - 1])
            end = pts[i] - cut[i] * u_in if i < len(pts) - 1 else pts[i]
            if np.linalg.norm(end - start) > 1e-12:
                pieces.append(_Line(start, end))
            if i < len(pts) - 1 and cut[i] > 0.0:
                u_out = (pts[i + 1] - pts[i]) / np.linalg.norm(pts[i + 1] - pts[i])
                # Centre along the inward normal of the corner, at distance R from both lines.
                w = u_out - (u_out @ u_in) * u_in
                w /= np.linalg.norm(w)
                c = end + r * w
                e1 = (end - c) / r
                pieces.append(_Arc(c, r, e1, u_in, turn[i]))
                start = pts[i] + cut[i] * u_out
            else:
                start = end
        super().__init__(pieces, R_start, R_end)
        self.radius = r
        self.waypoints = np.array(pts)
        self._sharp = r == 0.0 and any(t > 1e-12 for t in turn)

    @property
    def min_radius(self) -> float:
        """As Path.min_radius; 0 where a corner is not blended (radius 0 and a turn)."""
        return 0.0 if self._sharp else super().min_radius


# ---- deviation -----------------------------------------------------------------------
@dataclass(frozen=True)
class PathDeviation:
    """Largest distance [m] of commanded positions from the path, largest orientation error
    [rad] against the path's orientation at the closest point, and the mean distance [m]."""

    position: float
    orientation: float
    mean_position: float


def path_deviation(
    path: Path, positions: ArrayLike, rotations: ArrayLike | None = None
) -> PathDeviation:
    """Deviation of commanded TCP poses from the geometric path.

    Parameters
    ----------
    path : Path
    positions : array (N, 3), commanded TCP positions [m]
    rotations : array (N, 3, 3), optional commanded TCP rotations
    """
    d, s = path.project(positions)
    ori = 0.0
    if rotations is not None:
        R_path = path.rotations(s)
        R_cmd = np.asarray(rotations, dtype=float)
        # Angle of R_path^T R_cmd per sample: atan2 of the skew part's norm over the trace.
        M = np.einsum("nji,njk->nik", R_path, R_cmd)
        c = 0.5 * (np.trace(M, axis1=1, axis2=2) - 1.0)
        sk = 0.5 * np.sqrt(
            (M[:, 2, 1] - M[:, 1, 2]) ** 2
            + (M[:, 0, 2] - M[:, 2, 0]) ** 2
            + (M[:, 1, 0] - M[:, 0, 1]) ** 2
        )
        ori = float(np.max(np.arctan2(sk, np.clip(c, -1.0, 1.0))))
    return PathDeviation(float(np.max(d)), ori, float(np.mean(d)))


def dwell_steps(dwell: float, h: float) -> int:
    """Steps a dwell of ``dwell`` [s] lasts at step h: ceil(dwell / h), never cut short.

    The 1e-9 slack keeps a dwell that is a whole number of steps (0.4 s at 1 ms, which
    floats as 400.00000000000006) at that number.
    """
    return math.ceil(dwell / h - 1e-9)


@dataclass(frozen=True)
class ProgramTimeline:
    """Moves played back to back with dwells, one sample a step.

    Attributes
    ----------
    s, s_dot, s_ddot : arrays, the command of the move in progress (held at its end, rates
        0, while dwelling)
    segment : array of int, the move in progress or the last one done
    starts, ends : list of int, each move's first and last sample
    """

    s: np.ndarray
    s_dot: np.ndarray
    s_ddot: np.ndarray
    segment: np.ndarray
    starts: list[int]
    ends: list[int]


def program_timeline(
    commands: Sequence[Sequence[ArrayLike]], dwells: Sequence[float], h: float, tail_s: float = 0.0
) -> ProgramTimeline:
    """The one program builder: per-move commands and dwells on one sample grid.

    Move i + 1 starts ``dwell_steps(dwells[i], h)`` steps after move i's last sample (its
    sample 0, at rest where move i ended, is the dwell's last sample; with no dwell it
    replaces move i's last sample); after the last move the record goes on for
    ``dwell_steps(tail_s, h)`` samples at rest.

    Parameters
    ----------
    commands : sequence of (s, s_dot, s_ddot) arrays, one per move, each from rest to rest
    dwells : sequence of float >= 0 [s], one per move but the last
    h : float > 0, step [s]
    tail_s : float >= 0, record after the last move [s]
    """
    if len(dwells) != len(commands) - 1:
        raise PathError(
            f"a program of {len(commands)} moves needs {len(commands) - 1} dwells, "
            f"got {len(dwells)}"
        )
    starts, ends = [], []
    n0 = 0
    for i, cmd in enumerate(commands):
        n_i = np.asarray(cmd[0]).size - 1
        starts.append(n0)
        ends.append(n0 + n_i)
        gap = dwell_steps(dwells[i], h) if i < len(dwells) else dwell_steps(tail_s, h)
        n0 += n_i + gap
    total = ends[-1] + dwell_steps(tail_s, h) + 1
    s = np.empty(total)
    sd = np.zeros(total)
    sdd = np.zeros(total)
    seg = np.empty(total, dtype=int)
    for i, cmd in enumerate(commands):
        a, b = starts[i], ends[i]
        stop = starts[i + 1] if i + 1 < len(commands) else total
        s[a : b + 1], sd[a : b + 1], sdd[a : b + 1] = (np.asarray(x, dtype=float) for x in cmd)
        s[b + 1 : stop] = s[b]  # the dwell holds the end, at rest
        sd[b + 1 : stop] = 0.0
        sdd[b + 1 : stop] = 0.0
        seg[a:stop] = i
    return ProgramTimeline(s, sd, sdd, seg, starts, ends)


