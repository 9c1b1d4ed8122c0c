"""Rest-to-rest motion profiles s(t) of the normalised arc length, s(0) = 0 to s(T) = 1.

Every profile is evaluable at any time t (before 0 it rests at 0, after T at 1) with
``eval(t) -> (s, ds/dt, d2s/dt2)`` for one time and ``evaluate(t) -> three arrays`` for many.
The quintic and the trapezoid follow the built-in profiles of the fixed-step rule
(docs/ztd-discrete.md) exactly, since the C core replicates them; the jerk-limited profile
is planned by Ruckig along the path length and evaluated from Ruckig's seven phases.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.checks import finite_positive
from zts_fmu.errors import ProfileError

__all__ = [
    "Profile",
    "QuinticProfile",
    "TrapezoidProfile",
    "JerkLimitedProfile",
    "ProfileError",
    "make_profile",
    "curve_limits",
]


def _positive(label: str, value: float) -> float:
    return finite_positive(value, label, ProfileError)


class Profile:
    """Base of rest-to-rest profiles of s in [0, 1] over [0, T].

    Subclasses implement ``_eval_inside(t)`` for 0 < t < T and ``_evaluate_inside(t)``
    (vectorised, same maths). ``length`` is the path length [m] the profile was planned for
    (1 when planned directly in s), so the path speed is ``length * ds/dt``.
    """

    duration: float
    length: float = 1.0

    def eval(self, t: float) -> tuple[float, float, float]:
        """(s, ds/dt [1/s], d2s/dt2 [1/s^2]) at time t [s]; rest outside [0, T]."""
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        if t >= self.duration:
            return 1.0, 0.0, 0.0
        return self._eval_inside(t)

    def evaluate(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised ``eval``: three arrays of the shape of t."""
        t = np.asarray(t, dtype=float)
        s = np.zeros(t.shape)
        sd = np.zeros(t.shape)
        sdd = np.zeros(t.shape)
        s[t >= self.duration] = 1.0
        inside = (t > 0.0) & (t < self.duration)
        if np.any(inside):
            s[inside], sd[inside], sdd[inside] = self._evaluate_inside(t[inside])
        return s, sd, sdd

    def _eval_inside(self, t: float) -> tuple[float, float, float]:
        s, sd, sdd = self._evaluate_inside(np.array([t]))
        return float(s[0]), float(sd[0]), float(sdd[0])

    def _evaluate_inside(self, t: np.ndarray):  # pragma: no cover - abstract
        raise NotImplementedError

    def to_dict(self) -> dict:
        """JSON-ready description (kind, duration [s], length [m] and the limits)."""
        return {"kind": type(self).__name__, "duration": self.duration, "length": self.length}


class QuinticProfile(Profile):
    """s = 10u^3 - 15u^4 + 6u^5, u = t/T (docs/ztd-discrete.md, built-in profiles).

    Parameters
    ----------
    duration : float > 0, T [s]
    length : float > 0, path length [m] (for path speeds only; default 1)
    """

    def __init__(self, duration: float, *, length: float = 1.0) -> None:
        self.duration = _positive("duration", duration)
        self.length = _positive("length", length)

    def _eval_inside(self, t: float) -> tuple[float, float, float]:
        T = self.duration
        u = t / T
        u2 = u * u
        s = u2 * u * (10.0 - 15.0 * u + 6.0 * u2)
        sd = 30.0 * u2 * (1.0 - 2.0 * u + u2) / T
        sdd = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u2) / (T * T)
        return s, sd, sdd

    def _evaluate_inside(self, t: np.ndarray):
        T = self.duration
        u = t / T
        u2 = u * u
        s = u2 * u * (10.0 - 15.0 * u + 6.0 * u2)
        sd = 30.0 * u2 * (1.0 - 2.0 * u + u2) / T
        sdd = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u2) / (T * T)
        return s, sd, sdd


class TrapezoidProfile(Profile):
    """Trapezoidal speed: ramp time r T at each end (docs/ztd-discrete.md, built-in profiles).

    v_peak = 1 / (T (1 - r)), a = v_peak / (r T); s piecewise quadratic.

    Parameters
    ----------
    duration : float > 0, T [s]
    ramp_fraction : float in (0, 0.5], r (default 0.25); 0.5 is a triangle
    length : float > 0, path length [m] (for path speeds only; default 1)
    """

    def __init__(
        self, duration: float, ramp_fraction: float = 0.25, *, length: float = 1.0
    ) -> None:
        self.duration = _positive("duration", duration)
        self.length = _positive("length", length)
        r = float(ramp_fraction)
        if not (math.isfinite(r) and 0.0 < r <= 0.5):
            raise ProfileError(f"ramp_fraction = {ramp_fraction!r}: it must be in (0, 0.5]")
        self.ramp_fraction = r
        T = self.duration
        self.t_ramp = r * T
        self.v_peak = 1.0 / (T * (1.0 - r))
        self.a_max = self.v_peak / (r * T)

    @classmethod
    def from_limits(cls, length: float, vmax: float, amax: float) -> TrapezoidProfile:
        """The time-optimal trapezoid over a path length [m] with speed and accel limits.

        Parameters
        ----------
        length : float > 0 [m]
        vmax : float > 0, path speed limit [m/s]
        amax : float > 0, path acceleration limit [m/s^2]
        """
        L = _positive("length", length)
        v = _positive("vmax", vmax)
        a = _positive("amax", amax)
        if L * a >= v * v:  # the cruise speed is reached
            t_ramp = v / a
            T = L / v + t_ramp
        else:  # triangle: accelerate to the middle and brake
            t_ramp = math.sqrt(L / a)
            T = 2.0 * t_ramp
        return cls(T, min(0.5, t_ramp / T), length=L)

    def _eval_inside(self, t: float) -> tuple[float, float, float]:
        T, tr, a = self.duration, self.t_ramp, self.a_max
        if t < tr:
            return 0.5 * a * t * t, a * t, a
        if t <= T - tr:
            return 0.5 * a * tr * tr + self.v_peak * (t - tr), self.v_peak, 0.0
        dt = T - t
        return 1.0 - 0.5 * a * dt * dt, a * dt, -a

    def _evaluate_inside(self, t: np.ndarray):
        T, tr, a = self.duration, self.t_ramp, self.a_max
        dt = T - t
        up = t < tr
        down = t > T - tr
        s = np.where(up, 0.5 * a * t * t, 0.5 * a * tr * tr + self.v_peak * (t - tr))
        s = np.where(down, 1.0 - 0.5 * a * dt * dt, s)
        sd = np.where(up, a * t, np.where(down, a * dt, self.v_peak))
        sdd = np.where(up, a, np.where(down, -a, 0.0))
        return s, sd, sdd

    def to_dict(self) -> dict:
        d = super().to_dict()
        d.update(ramp_fraction=self.ramp_fraction)
        return d


class JerkLimitedProfile(Profile):
    """Time-optimal jerk-limited rest-to-rest profile along a path length, planned by Ruckig.

    Ruckig (1 DOF) plans the seven phases; evaluation is the exact piecewise-cubic
    polynomial of those phases (so it is vectorised and needs no Ruckig call per sample).

    Parameters
    ----------
    length : float > 0, path length [m]
    vmax : float > 0, path speed limit [m/s]
    amax : float > 0, path acceleration limit [m/s^2]
    jmax : float > 0, path jerk limit [m/s^3]

    Examples
    --------
    >>> p = JerkLimitedProfile(1.0, 1.0, 2.0, 10.0)
    >>> round(p.duration, 12)
    1.7
    """

    def __init__(self, length: float, vmax: float, amax: float, jmax: float) -> None:
        L = _positive("length", length)
        self.vmax = _positive("vmax", vmax)
        self.amax = _positive("amax", amax)
        self.jmax = _positive("jmax", jmax)
        self.length = L
        # The Ruckig trajectory is not kept: only its phase polynomials are (a nanobind object
        # held by a long-lived profile is reported as a leak when the interpreter exits).
        traj = self._plan()
        prof = traj.profiles[0][0]
        # Phase start times and the state at each phase start, normalised by the length.
        durations = np.array(prof.t, dtype=float)
        self._t0 = np.concatenate(([0.0], np.cumsum(durations)[:-1]))
        self._j = np.array(prof.j, dtype=float) / L
        self._a = np.array(prof.a[:7], dtype=float) / L
        self._v = np.array(prof.v[:7], dtype=float) / L
        self._p = np.array(prof.p[:7], dtype=float) / L
        self.duration = float(traj.duration)
        self._t0_list = self._t0.tolist()
        self._coef = list(
            zip(self._p.tolist(), self._v.tolist(), self._a.tolist(), self._j.tolist(), strict=True)
        )

    def _plan(self):
        from ruckig import InputParameter, Result, Ruckig, Trajectory

        inp = InputParameter(1)
        inp.current_position = [0.0]
        inp.target_position = [self.length]
        inp.max_velocity = [self.vmax]
        inp.max_acceleration = [self.amax]
        inp.max_jerk = [self.jmax]
        traj = Trajectory(1)
        result = Ruckig(1).calculate(inp, traj)
        if result != Result.Working:
            raise ProfileError(
                f"Ruckig could not plan length = {self.length!r} m with vmax = {self.vmax!r}, "
                f"amax = {self.amax!r}, jmax = {self.jmax!r}: {result}"
            )
        return traj

    def ruckig_at_time(self, t: float) -> tuple[float, float, float]:
        """Ruckig's own evaluation at t [s], normalised (for cross-checks)."""
        p, v, a = self._plan().at_time(float(t))
        L = self.length
        return p[0] / L, v[0] / L, a[0] / L

    def _eval_inside(self, t: float) -> tuple[float, float, float]:
        t0 = self._t0_list
        k = 6
        while k > 0 and t < t0[k]:
            k -= 1
        p, v, a, j = self._coef[k]
        x = t - t0[k]
        return (
            p + x * (v + x * (0.5 * a + x * j / 6.0)),
            v + x * (a + 0.5 * j * x),
            a + j * x,
        )

    def _evaluate_inside(self, t: np.ndarray):
        k = np.searchsorted(self._t0, t, side="right") - 1
        x = t - self._t0[k]
        p, v, a, j = self._p[k], self._v[k], self._a[k], self._j[k]
        return (
            p + x * (v + x * (0.5 * a + x * j / 6.0)),
            v + x * (a + 0.5 * j * x),
            a + j * x,
        )

    def to_dict(self) -> dict:
        d = super().to_dict()
        d.update(vmax=self.vmax, amax=self.amax, jmax=self.jmax)
        return d


def _quintic_curve_factor(rho: float) -> float:
    """max over u of sqrt(a_u^2 + rho^2 v_u^4) for the quintic s(u): its acceleration
    vector is length / T^2 times this on a curve of radius length / rho."""
    u = np.linspace(0.0, 1.0, 20001)
    v_u = 30.0 * u * u * (1.0 - u) ** 2
    a_u = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u * u)
    return float(np.max(np.hypot(a_u, rho * v_u * v_u)))


def curve_limits(
    kind: str,
    length: float,
    vmax: float,
    amax: float,
    jmax: float | None,
    radius: float,
    *,
    jerk_per_acc: float | None = None,
) -> tuple[float, float]:
    """The speed and acceleration along the path a profile of ``kind`` is planned with so
    that its TCP acceleration *vector* stays within amax on a path whose tightest radius of
    curvature is ``radius`` [m] (inf: straight, the limits themselves).

    Along a curve of radius r the TCP accelerates by a_t along the path and v^2 / r normal
    to it, so |a|^2 = a_t^2 + (v^2 / r)^2 (the speed through the curve is at most
    sqrt(amax r), as a robot controller plans it). The profile keeps one cruise speed v_c and
    ramp acceleration a_c over the whole move, with a_c^2 + (v_c^2 / r)^2 = amax^2, v_c
    chosen for the shortest move (``scipy.optimize.minimize_scalar``, bounded). One pair for
    the whole path, not slower only in the curve: a positive shaper averages the speeds of
    neighbouring times, and with one bound for all of them (|S'| L <= v_c, |S''| L <= a_c)
    every shaped command keeps the vector too, while a profile that slows only in the curve
    would be sped up into it by the shaping.

    ``jerk_per_acc`` [1/s] (kind "jerk" only): the jerk limit follows the ramp, j = a_c
    jerk_per_acc, instead of a fixed ``jmax`` (a jerk limit tuned to a mode of frequency f,
    a/j = 1/f, keeps that ratio at the derated acceleration).

    Returns
    -------
    (v_c, a_c) [m/s], [m/s^2]; (vmax, amax) for a straight path. The quintic is not
    derated this way (``make_profile`` times it from its own vector peak).

    Raises
    ------
    ProfileError
        A radius of 0: a sharp corner needs the speed 0 there (blend it, or stop there).
    """
    L = _positive("length", length)
    v = _positive("vmax", vmax)
    a = _positive("amax", amax)
    if jerk_per_acc is not None:
        _positive("jerk_per_acc", jerk_per_acc)
    r = float(radius)
    if not r > 0.0:
        raise ProfileError(
            f"the path turns a sharp corner (radius {r!r} m): its speed there would have to "
            "be 0; blend the corner with a radius > 0 (path.radius) or end a move there"
        )
    if math.isinf(r):
        return v, a
    from scipy.optimize import minimize_scalar

    v_top = min(v, math.sqrt(a * r))

    def ramp(vc: float) -> float:
        return math.sqrt(max(a * a - (vc * vc / r) ** 2, 0.0))

    def duration(vc: float) -> float:
        ac = ramp(vc)
        if ac <= 0.0:
            return math.inf
        if kind == "jerk":
            j = jmax if jerk_per_acc is None else ac * jerk_per_acc
            assert j is not None  # checked by make_profile
            return JerkLimitedProfile(L, vc, ac, j).duration
        return TrapezoidProfile.from_limits(L, vc, ac).duration

    res = minimize_scalar(duration, bounds=(1e-3 * v_top, v_top), method="bounded",
                          options={"xatol": 1e-9 * v_top})  # fmt: skip
    vc = float(res.x)
    if duration(v_top) <= duration(vc):
        vc = v_top
    return vc, ramp(vc)


def make_profile(
    kind: str,
    length: float,
    vmax: float,
    amax: float,
    jmax: float | None = None,
    *,
    radius: float = math.inf,
) -> Profile:
    """A profile by name over a path length [m]: "jerk", "trapezoid" or "quintic".

    The quintic takes the shortest duration that keeps its peak speed 15/8 L/T <= vmax and
    its peak acceleration 10/sqrt(3) L/T^2 <= amax. On a curved path (``radius``, the
    tightest radius of curvature [m], ``Path.min_radius``) the acceleration limit is on the
    TCP's acceleration vector, normal part v^2 / r included: the trapezoid and the
    jerk-limited profile are planned with ``curve_limits``, the quintic is timed from the
    peak of its vector.
    """
    if kind == "jerk":
        if jmax is None:
            raise ProfileError("a jerk-limited profile needs jmax")
        v, a = curve_limits(kind, length, vmax, amax, jmax, radius)
        return JerkLimitedProfile(length, v, a, jmax)
    if kind == "trapezoid":
        v, a = curve_limits(kind, length, vmax, amax, jmax, radius)
        return TrapezoidProfile.from_limits(length, v, a)
    if kind == "quintic":
        L = _positive("length", length)
        v = _positive("vmax", vmax)
        a = _positive("amax", amax)
        r = float(radius)
        if not r > 0.0:
            curve_limits(kind, L, v, a, jmax, r)  # raises: a sharp corner
        c = 10.0 / math.sqrt(3.0) if math.isinf(r) else _quintic_curve_factor(L / r)
        T = max(15.0 * L / (8.0 * v), math.sqrt(c * L / a))
        return QuinticProfile(T, length=L)
    raise ProfileError(f"profile kind {kind!r} is not one of 'jerk', 'trapezoid', 'quintic'")
