"""The rigid robot's time-optimal rest-to-rest move along a path under the hard limits.

The floor every settle time is compared with: how soon a robot without elasticity could be
at the end (or inside a band around it) if it used every limit to the full. Along a path
p(S), S in [0, 1], the state is x = (dS/dt)^2 and the control u = d2S/dt2 (dx/dS = 2 u);
every hard limit is a bound on (u, x) at each S:

- path speed: L^2 x <= v_max^2 (L the path length);
- the TCP's acceleration vector, p_S u + p_SS x with |p_S| = L and p_SS = L^2 kappa n normal
  to it: (L u)^2 + (L^2 kappa x)^2 <= a_max^2 (on a curve of radius 1 / kappa the speed is
  at most sqrt(a_max r));
- joint speed |q_S| sqrt(x) <= qd_max and acceleration |q_S u + q_SS x| <= qdd_max (q(S) the
  IK, ``path_joint_map``);
- rigid-body torque |A u + B x + g| <= tau_max, A = M(q) q_S, B = M(q) q_SS + c(q, q_S) (the
  inverse dynamics of (q, q_S sqrt(x), q_S u + q_SS x), which is affine in u and x).

The phase-plane method (Bobrow; Shin and McKay): x on a grid of S is the minimum of the
fastest forward integration from rest at S = 0 (largest u), the fastest backward one from
rest at S = 1 (smallest u), and the maximum-velocity curve (the largest x at which some u
is admissible). Each of the three bounds every admissible x(S) from above, so the time
T = integral dS / sqrt(x) is at most the true optimum's (to the grid's discretisation,
about 1e-5 s on a 1 m path): a floor, never a time that cannot be reached.

Written here rather than taken from TOPP-RA (``toppra``): its constraints are linear in
(u, x), and the TCP's acceleration vector is a second-order cone; the scalar integration
is a few lines.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from zts_fmu.checks import finite_positive
from zts_fmu.motion.limits import HardLimits, InverseDynamics, JointMap, LimitsError

if TYPE_CHECKING:
    from zts_fmu.motion.paths import Path

__all__ = ["TimeOptimalMove", "time_optimal_move"]


@dataclass(frozen=True)
class TimeOptimalMove:
    """The rigid robot's time-optimal move along a path (``time_optimal_move``).

    Attributes
    ----------
    s : (N,) grid of S in [0, 1]
    x : (N,) (dS/dt)^2 on it [1/s^2]
    t : (N,) time at each grid point [s]
    duration : float, the move's end [s]
    positions : (N, 3) the path's points on the grid [m]
    """

    s: np.ndarray
    x: np.ndarray
    t: np.ndarray
    duration: float
    positions: np.ndarray

    def time_into_band(self, tol_m: float) -> float:
        """The first time [s] after which the TCP stays within tol_m [m] of the end point."""
        tol = finite_positive(tol_m, "tol_m", LimitsError)
        d = np.linalg.norm(self.positions - self.positions[-1], axis=1)
        out = np.flatnonzero(d >= tol)
        if out.size == 0:
            return 0.0
        k = int(out[-1])
        if k >= self.s.size - 1:
            return self.duration
        # d falls through tol inside [k, k + 1]: S by linear interpolation of d, the time
        # exactly for x linear in S over the interval
        f = (d[k] - tol) / (d[k] - d[k + 1])
        s_b = self.s[k] + f * (self.s[k + 1] - self.s[k])
        x_b = self.x[k] + f * (self.x[k + 1] - self.x[k])
        root = math.sqrt(self.x[k]) + math.sqrt(max(x_b, 0.0))
        return float(self.t[k] + (2.0 * (s_b - self.s[k]) / root if root > 0 else 0.0))


def _grid(path: Path, samples: int) -> np.ndarray:
    breaks = np.asarray(getattr(path, "breaks", np.array([0.0, 1.0])), dtype=float)
    return np.unique(np.concatenate((np.linspace(0.0, 1.0, samples), breaks)))


def _curvature(path: Path, s: np.ndarray) -> np.ndarray:
    """kappa(S) [1/m]; at a piece's end the larger of its two sides."""
    kappa = np.zeros(s.size)
    breaks = np.asarray(getattr(path, "breaks", np.array([0.0, 1.0])), dtype=float)
    for a, b, piece in zip(breaks[:-1], breaks[1:], path._pieces, strict=True):
        r = getattr(piece, "r", None)
        if r is not None:
            sel = (s >= a - 1e-12) & (s <= b + 1e-12)
            kappa[sel] = np.maximum(kappa[sel], 1.0 / r)
    return kappa


class _Bounds:
    """The admissible u at (S_k, x) from every limit, vectorised over the grid."""

    def __init__(self, path, limits, s, joint_map, inverse_dynamics):
        L = path.length
        self.L = L
        self.a_max = limits.path_acc
        self.k2 = (L * L * _curvature(path, s)) ** 2  # (L^2 kappa)^2
        cap = np.full(s.size, np.inf)
        if limits.path_speed is not None:
            cap[:] = (limits.path_speed / L) ** 2
        if self.a_max is not None:
            with np.errstate(divide="ignore"):
                cap = np.minimum(cap, self.a_max / np.sqrt(self.k2))
        self.lin: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        if joint_map is not None:
            q, q1, q2 = joint_map(s)
            if limits.joint_speed is not None:
                with np.errstate(divide="ignore"):
                    cap = np.minimum(cap, np.min((limits.joint_speed / np.abs(q1)) ** 2, axis=1))
            if limits.joint_acc is not None:  # |q1 u + q2 x| <= qdd_max
                lim = np.broadcast_to(limits.joint_acc, q1.shape)
                self.lin.append((q1, q2, np.zeros(q1.shape), lim))
            if limits.joint_torque is not None:
                if inverse_dynamics is None:
                    raise LimitsError("a joint torque limit needs inverse_dynamics")
                zero = np.zeros(q.shape)
                g = inverse_dynamics(q, zero, zero)
                A = inverse_dynamics(q, zero, q1) - g
                B = inverse_dynamics(q, q1, q2) - g
                self.lin.append((A, B, g, np.broadcast_to(limits.joint_torque, q1.shape)))
        elif limits.needs_joints:
            raise LimitsError("joint limits are set: give a joint_map to check them")
        self.cap = cap

    def interval(self, idx, x):
        """(lo, hi) of u at grid points idx with states x (arrays of one shape)."""
        lo = np.full(np.shape(x), -np.inf)
        hi = np.full(np.shape(x), np.inf)
        if self.a_max is not None:
            room = np.sqrt(np.maximum(self.a_max**2 - self.k2[idx] * x * x, 0.0)) / self.L
            lo, hi = -room, room
            lo = np.where(self.k2[idx] * x * x > self.a_max**2, np.inf, lo)
        xs = np.asarray(x)[..., None]
        for a, b, c, lim in self.lin:  # lim >= |a u + b x + c|
            ai, rest = a[idx], b[idx] * xs + c[idx]
            with np.errstate(divide="ignore", invalid="ignore"):
                u1 = (-lim[idx] - rest) / ai
                u2 = (lim[idx] - rest) / ai
            flat = np.abs(ai) < 1e-12
            ok = np.abs(rest) <= lim[idx]
            low = np.where(flat, np.where(ok, -np.inf, np.inf), np.minimum(u1, u2))
            high = np.where(flat, np.where(ok, np.inf, -np.inf), np.maximum(u1, u2))
            lo = np.maximum(lo, low.max(axis=-1))
            hi = np.minimum(hi, high.min(axis=-1))
        return lo, hi

    def scalar(self) -> _ScalarBounds:
        """The same bounds for one point at a time, in plain floats (the integration's
        loop: numpy's per-call cost on six joints would dominate it)."""
        return _ScalarBounds(self)

    def max_velocity_curve(self) -> np.ndarray:
        """The largest x with some admissible u at each grid point (bisection)."""
        idx = np.arange(self.cap.size)
        top = np.where(np.isfinite(self.cap), self.cap, 1e6)
        lo_x, hi_x = np.zeros(idx.size), top.copy()
        lo0, hi0 = self.interval(idx, top)
        ok = lo0 <= hi0
        lo_x[ok] = top[ok]
        for _ in range(60):
            mid = 0.5 * (lo_x + hi_x)
            a, b = self.interval(idx, mid)
            feas = a <= b
            lo_x = np.where(feas & ~ok, mid, lo_x)
            hi_x = np.where(~feas & ~ok, mid, hi_x)
        return lo_x


class _ScalarBounds:
    """``_Bounds.interval`` at one grid point and one x, in floats."""

    def __init__(self, b: _Bounds) -> None:
        self.a2 = None if b.a_max is None else b.a_max**2
        self.L = b.L
        self.k2 = b.k2.tolist()
        self.lin = [tuple(m.tolist() for m in (a, bb, c, np.asarray(lim))) for a, bb, c, lim
                    in b.lin]  # fmt: skip

    def interval(self, k: int, x: float) -> tuple[float, float]:
        lo, hi = -math.inf, math.inf
        if self.a2 is not None:
            rest = self.a2 - self.k2[k] * x * x
            if rest < 0.0:
                return math.inf, -math.inf
            hi = math.sqrt(rest) / self.L
            lo = -hi
        for a, b, c, lim in self.lin:
            for ai, bi, ci, li in zip(a[k], b[k], c[k], lim[k], strict=True):
                r = bi * x + ci
                if abs(ai) < 1e-12:
                    if abs(r) > li:
                        return math.inf, -math.inf
                    continue
                u1, u2 = (-li - r) / ai, (li - r) / ai
                if u1 > u2:
                    u1, u2 = u2, u1
                lo, hi = max(lo, u1), min(hi, u2)
        return lo, hi


def time_optimal_move(
    path: Path,
    limits: HardLimits,
    *,
    joint_map: JointMap | None = None,
    inverse_dynamics: InverseDynamics | None = None,
    samples: int = 4001,
) -> TimeOptimalMove:
    """The rigid robot's time-optimal rest-to-rest move along ``path`` within ``limits``.

    Parameters
    ----------
    path : zts_fmu.motion.paths.Path
    limits : HardLimits, path speed and acceleration (the TCP's vector) and, with a joint
        map, joint speed, acceleration and rigid-body torque
    joint_map : callable ``joint_map(S) -> (q, dq/dS, d2q/dS2)`` or None (needed for joint
        limits, ``zts_fmu.motion.limits.path_joint_map``)
    inverse_dynamics : callable ``(q, qd, qdd) -> tau`` or None (needed for a torque limit)
    samples : int >= 3, grid points over S (the pieces' ends are added)

    Raises
    ------
    LimitsError
        No limit bounds the motion (no path speed and no acceleration), joint limits
        without a joint map, or a move that cannot start (no positive u at rest).
    """
    if int(samples) != samples or samples < 3:
        raise LimitsError(f"samples = {samples!r}: it must be a whole number >= 3")
    if limits.path_acc is None and limits.joint_acc is None and limits.joint_torque is None:
        raise LimitsError("no acceleration or torque limit: the time-optimal move is instant")
    s = _grid(path, int(samples))
    bounds = _Bounds(path, limits, s, joint_map, inverse_dynamics)
    mvc = bounds.max_velocity_curve()
    n = s.size
    ds = np.diff(s)
    one = bounds.scalar()
    cap, step = mvc.tolist(), ds.tolist()
    fwd = [0.0] * n
    for k in range(n - 1):
        hi = one.interval(k, fwd[k])[1]
        fwd[k + 1] = min(cap[k + 1], max(fwd[k] + 2.0 * step[k] * hi, 0.0))
    back = [0.0] * n
    for k in range(n - 1, 0, -1):
        lo = one.interval(k, back[k])[0]
        back[k - 1] = min(cap[k - 1], max(back[k] - 2.0 * step[k - 1] * lo, 0.0))
    x = np.minimum(np.array(fwd), np.array(back))
    x[0] = x[-1] = 0.0
    root = np.sqrt(x)
    steps = root[:-1] + root[1:]
    if np.any(steps <= 0.0):
        raise LimitsError("the move cannot start or stalls: no admissible acceleration at rest")
    t = np.concatenate(([0.0], np.cumsum(2.0 * ds / steps)))
    return TimeOptimalMove(s=s, x=x, t=t, duration=float(t[-1]), positions=path.positions(s))
