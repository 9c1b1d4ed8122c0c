"""The linear program behind the any-sign settle design (zts_fmu.shaping.anysign).

The base profile's samples and each model's response on the step grid (``_Signals``), the
limit rows as families over the samples (``_Family``: coefficients at the current
linearisation point, a bound, the true value of a candidate), and the LP itself
(``SettleLp``): one HiGHS model (highspy) whose rows are added as solutions violate them
and kept across solves with their basis; the settle rows of samples before the candidate
settle are switched off by their bounds, not removed, so a bisection re-solves warm.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from zts_fmu.checks import finite_positive
from zts_fmu.errors import ShaperError
from zts_fmu.shaping.modal_model import ModalModel, modal_response

__all__ = ["CommandLimits", "ProfileLike", "SettleLp", "Signals"]

_ROUNDS = 40
_ADD = 48  # rows added a family a round
_LP_TOL = 1e-9
_VERIFY_RTOL = 1e-7  # a limit row may exceed its bound by this relative amount (LP tolerance)
_NONLINEAR = ("joint", "path acceleration (arc)")  # rows linearised at the current command
ARC_FAN_DEG = 15.0  # vertex spacing of the polygon that holds the acceleration vector on arcs


class ProfileLike(Protocol):
    """A planned rest-to-rest profile (zts_fmu.motion.profiles.Profile)."""

    duration: float

    def evaluate(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


JointMapLike = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class CommandLimits:
    """What the shaped command must keep (None: not limited).

    Parameters
    ----------
    v_max : float > 0, path speed [m/s]
    a_max : float > 0, path acceleration (the TCP acceleration vector's norm on arcs) [m/s^2]
    j_max : float > 0 or None, path jerk [m/s^3], on differences of step accelerations
    curvature : callable ``kappa(S) -> (N,) [1/m]`` or None, the path's curvature (arcs):
        the normal acceleration (L S')^2 kappa enters the acceleration limit
    joint_map : callable ``S -> (q, dq/dS, d2q/dS2)`` or None
        (zts_fmu.motion.limits.path_joint_map), with joint_speed / joint_acc
    joint_speed, joint_acc : (nq,) arrays or None [rad/s], [rad/s^2]
    """

    v_max: float
    a_max: float
    j_max: float | None = None
    curvature: Callable[[np.ndarray], np.ndarray] | None = None
    joint_map: JointMapLike | None = None
    joint_speed: np.ndarray | None = None
    joint_acc: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "v_max", finite_positive(self.v_max, "v_max", ShaperError))
        object.__setattr__(self, "a_max", finite_positive(self.a_max, "a_max", ShaperError))
        if self.j_max is not None:
            object.__setattr__(self, "j_max", finite_positive(self.j_max, "j_max", ShaperError))
        if (self.joint_speed is not None or self.joint_acc is not None) and self.joint_map is None:
            raise ShaperError("joint limits need joint_map, q(S) along the path")

    def to_dict(self) -> dict:
        """JSON-ready: the path limits, and which others are held."""
        return {
            "v_max": self.v_max,
            "a_max": self.a_max,
            "j_max": self.j_max,
            "arc_normal_acceleration": self.curvature is not None,
            "joint_speed": None if self.joint_speed is None else list(map(float, self.joint_speed)),
            "joint_acc": None if self.joint_acc is None else list(map(float, self.joint_acc)),
        }


class Signals:
    """The base profile's samples and each model's response on the step grid.

    Index n is sample n h of the shaped move; before 0 everything rests (s = 0, error
    e = -u L, modal coordinates 0). ``shift(x, rows)`` gives X[rows, j] = x[rows - m_j].
    The base TCP error is the measured trial move's (``trace``, low-passed) where given,
    each further model adding what its modes change against the nominal's; else the
    nominal model's own prediction.
    """

    def __init__(
        self, profile: ProfileLike, models: Sequence[ModalModel], h: float, k: float,
        shifts: np.ndarray, n_total: int, trace: np.ndarray | None = None,
    ) -> None:  # fmt: skip
        self.h, self.k, self.m = h, k, shifts
        t = np.arange(n_total + 1) * h
        s, sd, sdd = profile.evaluate(t / k)
        _, _, sdd_mid = profile.evaluate((t + 0.5 * h) / k)
        self.s, self.sd, self.sdd = s, sd / k, sdd / (k * k)
        self.sdd_mid = sdd_mid / (k * k)  # the acceleration held over [n h, (n + 1) h)
        nominal = models[0]
        L = nominal.length
        self.length = L
        self.u_rest = -nominal.direction * L  # the error before the move: p_start - p_end
        self.e: list[np.ndarray] = []  # per model: (n_total + 1, d) base TCP error
        self.modal: list[list[tuple[np.ndarray, np.ndarray, float, float]]] = []
        for mdl in models:
            e = np.outer(s - 1.0, mdl.direction * L)
            rows = []
            for (f, z), g in zip(mdl.modes, mdl.gains, strict=True):
                x = modal_response(-L * self.sdd_mid[:-1], f, z, h)
                e += np.outer(x[:, 0], g)
                rows.append((x[:, 0], x[:, 1], float(np.linalg.norm(g)), 2.0 * math.pi * f))
            self.e.append(e)
            self.modal.append(rows)
        if trace is not None:
            if trace.shape[0] < n_total + 1 or trace.shape[1] != nominal.dim:
                raise ShaperError(
                    f"the measured trace has {trace.shape[0]} samples of {trace.shape[1]} "
                    f"coordinates; the design needs {n_total + 1} of {nominal.dim} (the "
                    "command end plus the hold): record the trial move longer"
                )
            model0 = self.e[0]
            self.u_rest = np.asarray(trace[0], dtype=float)
            self.e = [trace[: n_total + 1] + (e - model0) for e in self.e]

    def shift(self, x: np.ndarray, rows: np.ndarray, rest: float | np.ndarray = 0.0) -> np.ndarray:
        """X[i, j] = x[rows_i - m_j] (rest before 0); x (N,) or (N, d) -> (R, K[, d])."""
        idx = rows[:, None] - self.m[None, :]
        out = x[np.maximum(idx, 0)]
        neg = idx < 0
        if np.any(neg):
            out = out.copy()
            out[neg] = rest
        return out

    def apply(self, a_up: np.ndarray, x: np.ndarray, rest: float | np.ndarray = 0.0) -> np.ndarray:
        """sum_j A_j x[n - m_j] for every n (``a_up``: the amplitudes at their samples)."""
        n = x.shape[0]
        dx = x - rest
        if dx.ndim == 1:
            return np.convolve(a_up, dx)[:n] + rest * a_up.sum()
        cols = [np.convolve(a_up, dx[:, c])[:n] for c in range(dx.shape[1])]
        return np.column_stack(cols) + np.asarray(rest) * a_up.sum()


def _worst(values: np.ndarray, bound: np.ndarray | float, count: int) -> np.ndarray:
    """Indices of the worst violations values > bound (one per local run, up to count)."""
    over = values - bound
    bad = np.flatnonzero(over > 0.0)
    if bad.size == 0:
        return bad
    order = bad[np.argsort(over[bad])[::-1]]
    picked: list[int] = []
    for i in order.tolist():
        if all(abs(i - p) > 2 for p in picked):
            picked.append(i)
            if len(picked) >= count:
                break
    return np.array(picked, dtype=int)


@dataclass
class _Family:
    """A family of limit rows, one a sample: coefficients over A at the current
    linearisation point, a bound, and the true value of a candidate's command."""

    name: str
    coef: Callable[[np.ndarray], np.ndarray]  # sample indices -> (R, K)
    bound: Callable[[np.ndarray], np.ndarray]  # sample indices -> (R,)
    value: Callable[[dict], np.ndarray]  # the command's signals -> (n_cmd + 1,) true values
    limit: float  # what the true value must stay below (the LP row's bound is linearised)
    active: set = field(default_factory=set)


def _linear_family(sig: Signals, name: str, key: str, scale: float, limit: float) -> _Family:
    """Rows scale * X_key[n] A <= limit, X the shifted base signal ``key`` (sd, sdd, mid)."""
    x = {"sd": sig.sd, "sdd": sig.sdd, "mid": sig.sdd_mid}[key]

    def coef(ns: np.ndarray) -> np.ndarray:
        return scale * sig.shift(x, ns)

    def bound(ns: np.ndarray) -> np.ndarray:
        return np.full(ns.size, limit)

    def value(c: dict) -> np.ndarray:
        return scale * c[key]

    return _Family(name, coef, bound, value, limit)


def _jerk_family(sig: Signals, scale: float, limit: float) -> _Family:
    """Rows scale * (S''_(n+1/2) - S''_(n-1/2)) <= limit = j_max h (at rest before 0)."""

    def coef(ns: np.ndarray) -> np.ndarray:
        return scale * (sig.shift(sig.sdd_mid, ns) - sig.shift(sig.sdd_mid, ns - 1))

    def bound(ns: np.ndarray) -> np.ndarray:
        return np.full(ns.size, limit)

    def value(c: dict) -> np.ndarray:
        return scale * np.diff(c["mid"], prepend=0.0)

    return _Family("path jerk", coef, bound, value, limit)


class SettleLp:
    """The LP of the module doc for one set of models, rows added as solutions need them."""

    def __init__(
        self, sig: Signals, limits: CommandLimits, n_cmd: int, hold: int, positive: bool
    ) -> None:
        self.sig, self.limits, self.positive = sig, limits, positive
        self.K = sig.m.size
        self.n_cmd, self.hold = n_cmd, hold
        self.n_last = sig.s.size - 1
        self.solves = 0
        self.lin: dict = {}
        self.families = self._limit_families()
        self.cut_log: list[tuple[int, np.ndarray, np.ndarray]] = []  # cuts beyond the seeds
        self.rest: set = set()  # (model, mode, kind 0/1, sign, sample) rows in the model
        self.seeded: set = set()
        self.at_rest = True
        self.preload: dict | None = None  # a nearby design's rows (``rows``), added first

    def rows(self) -> dict:
        """The rows this LP holds (limit samples per family, cuts, rest rows): what a
        warm re-design of a nearby move starts from (``preload``)."""
        return {"families": [(f.name, sorted(f.active)) for f in self.families],
                "cuts": list(self.cut_log), "rest": sorted(self.rest)}  # fmt: skip

    def _preload(self, pre: dict) -> None:
        """Add a nearby design's rows (same sample indices, this LP's coefficients)."""
        for fam, (name, ns) in zip(self.families, pre["families"], strict=False):
            if fam.name == name:
                self._add_limit(fam, np.array([n for n in ns if n <= self.n_cmd], dtype=int))
        for mi, ns, us in pre["cuts"]:
            keep = ns <= self.n_last
            if mi < len(self.sig.e) and np.any(keep):
                self._add_cuts(mi, ns[keep], us[keep])
        for mi, ki, kind, sign, n in pre["rest"]:
            if self.at_rest and mi < len(self.sig.modal) and n <= self.n_last:
                self._add_rest(mi, ki, kind, sign, np.array([n]))

    # ---- the limit rows ---------------------------------------------------------------
    def _limit_families(self) -> list[_Family]:
        sig, lim, L = self.sig, self.limits, self.sig.length
        fams = [
            _linear_family(sig, "backwards", "sd", -1.0, 0.0),
            _linear_family(sig, "path speed", "sd", L, lim.v_max),
        ]
        # the part along the path: the whole limit on a line, a linear bound on arcs too
        for g in (1.0, -1.0):
            fams.append(_linear_family(sig, "path acceleration", "sdd", g * L, lim.a_max))
            fams.append(_linear_family(sig, "path acceleration", "mid", g * L, lim.a_max))
        if lim.curvature is not None:
            fams += self._arc_families()
        if lim.j_max is not None:
            jh = lim.j_max * sig.h
            for g in (1.0, -1.0):
                fams.append(_jerk_family(sig, g * L, jh))
        if lim.joint_map is not None:
            fams += self._joint_families()
        return fams

    def _arc_families(self) -> list[_Family]:
        """|(L S'', kappa (L S')^2)| <= a_max: the polygon inscribed in that disk with
        vertices every ARC_FAN_DEG (on the tangential axis too, where a straight piece
        uses all of a_max), so a command inside it keeps the vector's norm (a polygon
        costs at most 1 - cos(ARC_FAN_DEG / 2) of a_max between vertices); the normal part
        linearised around the current command's speed (S'^2 ~ 2 S0' S' - S0'^2, verified
        on the true S'^2)."""
        sig, lim, L = self.sig, self.limits, self.sig.length
        kappa = lim.curvature
        assert kappa is not None
        half = math.radians(ARC_FAN_DEG) / 2.0
        edge = lim.a_max * math.cos(half)  # each edge's distance from the centre
        fams = []
        for i in range(int(round(90.0 / ARC_FAN_DEG))):
            th = half * (2 * i + 1)  # the edge normals between vertices 0, 15, ..., 180 deg
            for sign in (1.0, -1.0):
                c_t, c_n = sign * math.cos(th), math.sin(th)

                def coef(ns, c_t=c_t, c_n=c_n):
                    v0 = self.lin["sd"][ns]
                    kap = kappa(self.lin["s"][ns]) * L * L
                    return (c_t * L * sig.shift(sig.sdd, ns)
                            + c_n * (kap * 2.0 * v0)[:, None] * sig.shift(sig.sd, ns))

                def bound(ns, c_n=c_n):
                    v0 = self.lin["sd"][ns]
                    return edge + c_n * kappa(self.lin["s"][ns]) * L * L * v0 * v0

                def value(c, c_t=c_t, c_n=c_n):
                    return c_t * L * c["sdd"] + c_n * kappa(c["s"]) * (L * c["sd"]) ** 2

                fams.append(_Family("path acceleration (arc)", coef, bound, value, edge))
        return fams  # fmt: skip

    def _joint_families(self) -> list[_Family]:
        """q' = q_S S', q'' = q_S S'' + q_SS S'^2, q_S and q_SS at the current command's S,
        S'^2 linearised around its S' (the joint map's derivatives along the path)."""
        lim = self.limits
        jm = lim.joint_map
        assert jm is not None
        fams = []
        nq = int(np.size(jm(np.array([0.0]))[0][0]))
        for j in range(nq):
            for g in (1.0, -1.0):
                if lim.joint_speed is not None:
                    fams.append(self._joint_speed(j, g, float(lim.joint_speed[j])))
                if lim.joint_acc is not None:
                    fams.append(self._joint_acc(j, g, float(lim.joint_acc[j])))
        return fams

    def _joint_speed(self, j: int, g: float, qd: float) -> _Family:
        sig = self.sig

        def coef(ns: np.ndarray) -> np.ndarray:
            return g * self.lin["dq"][ns, j][:, None] * sig.shift(sig.sd, ns)

        def bound(ns: np.ndarray) -> np.ndarray:
            return np.full(ns.size, qd)

        def value(c: dict) -> np.ndarray:
            return g * c["dq"][:, j] * c["sd"]

        return _Family(f"joint {j + 1} speed", coef, bound, value, qd)

    def _joint_acc(self, j: int, g: float, qa: float) -> _Family:
        sig = self.sig

        def coef(ns: np.ndarray) -> np.ndarray:
            v0 = self.lin["sd"][ns]
            return g * (self.lin["dq"][ns, j][:, None] * sig.shift(sig.sdd, ns)
                        + (self.lin["ddq"][ns, j] * 2.0 * v0)[:, None] * sig.shift(sig.sd, ns))

        def bound(ns: np.ndarray) -> np.ndarray:
            v0 = self.lin["sd"][ns]
            return qa + g * self.lin["ddq"][ns, j] * v0 * v0

        def value(c: dict) -> np.ndarray:
            return g * (c["dq"][:, j] * c["sdd"] + c["ddq"][:, j] * c["sd"] ** 2)

        return _Family(f"joint {j + 1} acceleration", coef, bound, value, qa)  # fmt: skip

    def command(self, a: np.ndarray) -> dict:
        """The shaped command of amplitudes ``a`` on samples 0..n_cmd (and its joints)."""
        sig, n = self.sig, self.n_cmd + 1
        up = np.zeros(sig.s.size)
        np.add.at(up, sig.m, a)
        c = {
            "up": up,
            "s": sig.apply(up, sig.s)[:n],
            "sd": sig.apply(up, sig.sd)[:n],
            "sdd": sig.apply(up, sig.sdd)[:n],
            "mid": sig.apply(up, sig.sdd_mid)[:n],
        }
        if self.limits.joint_map is not None:
            _, c["dq"], c["ddq"] = self.limits.joint_map(np.clip(c["s"], 0.0, 1.0))
        return c

    def linearise(self, a: np.ndarray) -> None:
        """Take the command of ``a`` as the point the nonlinear rows are linearised at."""
        self.lin = self.command(a)

    def limit_check(self, c: dict) -> tuple[list[tuple[_Family, np.ndarray]], dict]:
        """Violated rows per family (worst first) and each family's peak ratio."""
        bad: list[tuple[_Family, np.ndarray]] = []
        peaks: dict[str, float] = {}
        for fam in self.families:
            val = fam.value(c)
            scale = fam.limit if fam.limit > 0.0 else 1.0
            rel = (val - fam.limit) / scale
            peaks[fam.name] = max(peaks.get(fam.name, -math.inf), float(rel.max()))
            tol = _VERIFY_RTOL if fam.name != "backwards" else 1e-12
            w = _worst(rel, tol, _ADD)
            if w.size:
                bad.append((fam, w))
        return bad, peaks

    # ---- the settle rows --------------------------------------------------------------
    def settle_values(self, up: np.ndarray, n_s: int) -> tuple[float, list]:
        """max over n >= n_s of |e_n| and the modal rest values, and where each family
        exceeds; e per model."""
        sig = self.sig
        worst = 0.0
        found: list[tuple[str, Any, np.ndarray, np.ndarray | None]] = []
        for mi, (e, modal) in enumerate(zip(sig.e, sig.modal, strict=True)):
            y = sig.apply(up, e, sig.u_rest)[n_s:]
            norm = np.linalg.norm(y, axis=1)
            worst = max(worst, float(norm.max()))
            found.append(("ball", mi, norm, y))
            for ki, (r, rd, gn, w) in enumerate(modal if self.at_rest else ()):
                for kind, x, scale in ((0, r, gn), (1, rd, gn / w)):
                    v = scale * sig.apply(up, x)[n_s:]
                    worst = max(worst, float(np.abs(v).max()))
                    found.append(("rest", (mi, ki, kind), v, None))
        return worst, found

    def _seed_settle(self, n_s: int) -> None:
        """First rows of a new n_s: the error's two main directions and each mode's
        coordinates on a coarse grid (the cuts add the rest where solutions need them)."""
        sig = self.sig
        if any(n >= n_s for n in self.seeded):
            return
        self.seeded.add(n_s)
        for mi, e in enumerate(sig.e):
            # the nominal model on every 8th sample, a robust set's others on every 32nd
            # (their rows are near the nominal's: the cuts add what a solution needs)
            ns = np.arange(n_s, self.n_last + 1, 8 if mi == 0 else 32)
            tail = e[n_s:]
            basis = np.linalg.svd(tail - tail.mean(axis=0), full_matrices=False)[2][:2]
            for u in basis:
                for g in (1.0, -1.0):
                    self._add_cuts(mi, ns, np.tile(g * u, (ns.size, 1)))
            for ki in range(len(sig.modal[mi]) if self.at_rest else 0):
                for kind in (0, 1):
                    for g in (1.0, -1.0):
                        self._add_rest(mi, ki, kind, g, ns[::2])

    # ---- the HiGHS model: rows added as they are needed, kept across solves ------------
    def _start(self) -> None:
        import highspy

        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("primal_feasibility_tolerance", _LP_TOL)
        h.setOptionValue("dual_feasibility_tolerance", _LP_TOL)
        inf = highspy.kHighsInf
        self.inf = inf
        K = self.K
        lo = np.full(K + 1, 0.0 if self.positive else -inf)
        lo[-1] = 0.0
        cost = np.zeros(K + 1)
        cost[-1] = 1.0
        h.addCols(K + 1, cost, lo, np.full(K + 1, inf), 0, np.zeros(K + 2, dtype=np.int32),
                  np.zeros(0, dtype=np.int32), np.zeros(0))  # fmt: skip
        self.col_lo = lo
        self.hs = h
        self.row_n: list[int] = []  # sample of a settle row (-1: a limit row, always on)
        self.row_on: list[bool] = []
        self._add(np.ones((1, K)), np.array([1.0]), np.array([1.0]), -1, False)
        self.k_on = K

    def _add(self, coef: np.ndarray, lower: np.ndarray, upper: np.ndarray, n: np.ndarray | int,
             settle: bool) -> None:  # fmt: skip
        R = coef.shape[0]
        if R == 0:
            return
        full = np.hstack([coef, np.full((R, 1), -1.0 if settle else 0.0)])
        nz = full != 0.0
        starts = np.concatenate([[0], np.cumsum(nz.sum(axis=1))[:-1]]).astype(np.int32)
        idx = np.nonzero(nz)[1].astype(np.int32)
        self.hs.addRows(R, lower, upper, int(idx.size), starts, idx, full[nz])
        ns = np.broadcast_to(np.asarray(n), (R,))
        self.row_n.extend(ns.tolist())
        self.row_on.extend([True] * R)

    def _add_limit(self, fam: _Family, ns: np.ndarray) -> None:
        ns = np.array(sorted(set(ns.tolist()) - fam.active), dtype=int)
        if ns.size == 0:
            return
        fam.active.update(ns.tolist())
        self._add(fam.coef(ns), np.full(ns.size, -self.inf), fam.bound(ns), -1, False)

    def _add_cuts(self, mi: int, ns: np.ndarray, us: np.ndarray) -> None:
        E = self.sig.shift(self.sig.e[mi], ns, self.sig.u_rest)  # (R, K, d)
        # u . e_n(A) - r <= 0; sum A = 1 spreads the rest error over the columns
        coef = np.einsum("rkd,rd->rk", E, us)
        self._add(coef, np.full(ns.size, -self.inf), np.zeros(ns.size), ns, True)
        self.cut_log.append((mi, ns, us))

    def _add_rest(self, mi: int, ki: int, kind: int, sign: float, ns: np.ndarray) -> None:
        keys = [(mi, ki, kind, sign, n) for n in ns.tolist()]
        ns = np.array([k[4] for k in keys if k not in self.rest], dtype=int)
        if ns.size == 0:
            return
        self.rest.update((mi, ki, kind, sign, n) for n in ns.tolist())
        r, rd, gn, w = self.sig.modal[mi][ki]
        x, scale = (r, gn) if kind == 0 else (rd, gn / w)
        coef = sign * scale * self.sig.shift(x, ns)
        self._add(coef, np.full(ns.size, -self.inf), np.zeros(ns.size), ns, True)

    def _activate(self, n_s: int, k_max: int) -> None:
        """Settle rows before n_s off (upper bound +inf), the rest on; impulses from
        k_max on fixed at 0."""
        n = np.array(self.row_n)
        want = (n < 0) | (n >= n_s)
        on = np.array(self.row_on)
        change = np.flatnonzero(want != on)
        if change.size:
            # a settle row is on with upper 0, off with +inf; limit rows never change
            up = np.where(want[change], 0.0, self.inf)
            self.hs.changeRowsBounds(  # type: ignore[attr-defined]  # not in its stubs
                int(change.size), change.astype(np.int32),
                                     np.full(change.size, -self.inf), up)  # fmt: skip
            for i in change.tolist():
                self.row_on[i] = bool(want[i])
        if k_max != self.k_on:
            idx = np.arange(self.K, dtype=np.int32)
            lo = np.where(idx < k_max, self.col_lo[: self.K], 0.0)
            hi = np.where(idx < k_max, self.inf, 0.0)
            self.hs.changeColsBounds(self.K, idx, lo, hi)
            self.k_on = k_max

    def _relinearise(self, cmd: dict) -> None:
        """Rebuild the model with the nonlinear rows taken at the command ``cmd``."""
        self.lin = cmd  # the rows' coefficients change: start the model again
        fams = [(f, np.array(sorted(f.active), dtype=int)) for f in self.families]
        rest, self.rest = self.rest, set()
        cuts, self.cut_log = self.cut_log, []
        self._start()
        for f, ns in fams:
            f.active = set()
            self._add_limit(f, ns)
        for mi, ns, us in cuts:
            self._add_cuts(mi, ns, us)
        for mi, ki, kind, sign, n in rest:
            self._add_rest(mi, ki, kind, sign, np.array([n]))

    # ---- one LP -----------------------------------------------------------------------
    def solve(
        self, n_s: int, band: float, k_max: int | None = None
    ) -> tuple[bool, np.ndarray, float]:
        """Whether r*(n_s) <= band with the first k_max impulses; the amplitudes and their
        verified max settle value (or the LP's lower bound where infeasible)."""
        import highspy

        k_max = self.K if k_max is None else k_max
        if not hasattr(self, "hs"):
            self._start()
            self.linearise(np.eye(1, self.K)[0])
            for fam in self.families:  # the joint rows only where a solution needs them
                if not fam.name.startswith("joint"):
                    self._add_limit(fam, np.arange(0, self.n_cmd + 1, 10))
            if self.preload is not None:
                self._preload(self.preload)
        self._seed_settle(n_s)
        a = np.eye(1, self.K)[0]
        nonlinear = any(f.name.startswith(_NONLINEAR) for f in self.families)
        for _ in range(_ROUNDS):
            self._activate(n_s, k_max)
            self.hs.run()
            self.solves += 1
            status = self.hs.getModelStatus()
            trouble = (highspy.HighsModelStatus.kUnknown, highspy.HighsModelStatus.kSolveError,
                       highspy.HighsModelStatus.kNotset)  # fmt: skip
            if status in trouble:  # numerical trouble: from scratch, without presolve
                self.hs.clearSolver()
                self.hs.setOptionValue("presolve", "off")
                self.hs.run()
                self.hs.setOptionValue("presolve", "choose")
                self.solves += 1
                status = self.hs.getModelStatus()
            if status in trouble:
                return False, a, math.inf  # not proven feasible: the bisection goes later
            if status == highspy.HighsModelStatus.kInfeasible:
                return False, a, math.inf  # no shaper of k_max impulses keeps the limits
            if status != highspy.HighsModelStatus.kOptimal:
                raise ShaperError(f"any-sign settle LP failed at sample {n_s}: "
                                  f"{self.hs.modelStatusToString(status)}")  # fmt: skip
            x = np.asarray(self.hs.getSolution().col_value)
            a, r_lb = x[: self.K], float(x[-1])
            if r_lb > band:
                return False, a, r_lb
            cmd = self.command(a)
            bad, _ = self.limit_check(cmd)
            if bad:
                # the nonlinear rows only at a command the linear rows already hold: one far
                # outside them (an early, sparse LP's) would give nonsense coefficients
                linear = [(f, w) for f, w in bad if not f.name.startswith(_NONLINEAR)]
                if linear:
                    bad = linear
                elif nonlinear:
                    self._relinearise(cmd)
                for fam, idx in bad:
                    self._add_limit(fam, idx)
                continue
            worst, found = self.settle_values(cmd["up"], n_s)
            if worst <= band:
                return True, a, worst
            if not self._add_settle(found, n_s, max(r_lb, 1e-15)):
                return False, a, worst
        raise ShaperError(f"any-sign settle LP did not converge in {_ROUNDS} rounds at "
                          f"sample {n_s}")  # fmt: skip

    def _add_settle(self, found: list, n_s: int, r_lb: float) -> bool:
        added = False
        for kind, key, vals, y in found:
            mag = np.abs(vals)
            w = _worst(mag, r_lb * (1.0 + 1e-7), _ADD)
            if w.size == 0:
                continue
            ns = n_s + w
            if kind == "ball":
                us = y[w] / mag[w][:, None]
                self._add_cuts(key, ns, us)
            else:
                mi, ki, kd = key
                for i, n in zip(w.tolist(), ns.tolist(), strict=True):
                    self._add_rest(mi, ki, kd, 1.0 if vals[i] > 0 else -1.0, np.array([n]))
            added = True
        return added
