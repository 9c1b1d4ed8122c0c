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


def make_profile(
    kind: str, length: float, vmax: float, amax: float, jmax: float | None = None
) -> Profile:
    """A profile by name over a path length [m]: "jerk", "trapezoid" or "quintic".

    The quintic takes the shortest duration that keeps its peak speed 15/8 L/T <= vmax and
    its peak acceleration 10/sqrt(3) L/T^2 <= amax.
    """
    if kind == "jerk":
        if jmax is None:
            raise ProfileError("a jerk-limited profile needs jmax")
        return JerkLimitedProfile(length, vmax, amax, jmax)
    if kind == "trapezoid":
        return TrapezoidProfile.from_limits(length, vmax, amax)
    if kind == "quintic":
        L = _positive("length", length)
        v = _positive("vmax", vmax)
        a = _positive("amax", amax)
        T = max(15.0 * L / (8.0 * v), math.sqrt(10.0 * L / (math.sqrt(3.0) * a)))
        return QuinticProfile(T, length=L)
    raise ProfileError(f"profile kind {kind!r} is not one of 'jerk', 'trapezoid', 'quintic'")
