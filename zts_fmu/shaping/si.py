"""The specified-insensitivity shaper (paper eq. 9): the shortest n positive impulses whose
residual vibration stays within V0 on a band of frequencies (and a range of damping), by
frequency sampling and SLSQP, each result verified on a dense grid.

:func:`si` runs in stages: the specification is checked (:func:`_si_spec`), the design
samples and the dense grid are set up (:class:`_Grids`), starts are solved and verified
(:class:`_Search`: structured, seeded random, continuation in band width), and the best
result becomes a shaper, re-verified where impulses merged (:func:`_verified_design`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from zts_fmu.errors import ShaperError
from zts_fmu.shaping.analysis import residual_vibration
from zts_fmu.shaping.closed_form import ei_hump, zv_dk
from zts_fmu.shaping.merge import merge_close_impulses
from zts_fmu.shaping.shaper import Shaper
from zts_fmu.shaping.spec import (
    MIN_VERIFY_POINTS,
    VERIFY_FACTOR,
    Design,
    check_vtol,
    check_zeta,
    check_zeta_range,
    damped_period,
    resolve_band,
)

__all__ = [
    "si",
    "DEFAULT_SAMPLES",
    "SI_MERGE_GAP_PERIODS",
    "SI_WORK_BUDGET",
    "si_work",
    "si_memory_mb",
]

DEFAULT_SAMPLES = 31
# SI's worst V on the dense grid may exceed V0 by this much before the samples are refined.
SI_VERIFY_SLACK = 1e-4
SI_RANDOM_STARTS = 24  # seeded random starts: wide bands, or when the structured ones fail
SI_WIDE_BAND = 0.6  # (f_hi - f_lo) / f over which a band counts as wide (+-30 %)
SI_CONFIRM = 4  # wide bands: feasible results needed before the best is taken as found
SI_WORK_BUDGET = 100_000
"""Largest SI work ``si_work`` (samples x damping samples x impulses) the command line
runs. Measured on two shared cores: work 80 000 (10 000 samples, 8 impulses) took 41 s and
152 MB; 320 000 (10 000 x 32, both documented maxima) 93 s and 370 MB."""
SI_MERGE_GAP_PERIODS = 1e-3
"""SI impulses closer than this many damped periods are merged (``merge_close_impulses``)."""

_Grid4 = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""Design samples (w td, zeta) and dense grid (w td, zeta), each as two flat arrays."""
_Found = tuple[np.ndarray, float]
"""A verified result: x = (A_1..A_n, t_2..t_n / td) and its worst V on the dense grid."""


# ---------------------------------------------------------------- the cost of a design


def _si_zeta_counts(zeta_range: bool, zeta_samples: int = 5) -> tuple[int, int]:
    if not zeta_range:
        return 1, 1
    zs = max(int(zeta_samples), 2)
    return zs, max(10 * zs, 21)


def si_work(samples: int, impulses: int, *, zeta_range: bool = False) -> int:
    """The size of an SI design: constraint-Jacobian entries per SLSQP iteration.

    samples x damping samples (5 with a damping range, else 1) x impulses; time and
    memory of ``si`` grow with it (SI_WORK_BUDGET states measured figures).
    """
    zs, _ = _si_zeta_counts(zeta_range)
    return int(samples) * zs * int(impulses)


def si_memory_mb(samples: int, impulses: int, *, zeta_range: bool = False) -> float:
    """Peak memory estimate [MB] of an SI design: 80 MB of interpreter and libraries, plus
    about eleven (dense grid x impulses) float arrays (the dense grid is 10 x samples
    frequencies x 21-50 damping values with a range). Within 10 % of the measured peaks
    from 31 to 10 000 samples and 3 to 32 impulses."""
    _, zd = _si_zeta_counts(zeta_range)
    dense = max(MIN_VERIFY_POINTS, VERIFY_FACTOR * int(samples)) * zd
    return 80.0 + 11.0 * dense * int(impulses) * 8 / 1e6


# ---------------------------------------------------------------- the problem (paper eq. 9)


def _v2_grad(x: np.ndarray, n: int, w: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """V^2 at samples (w_j, z_j) and its gradient in x = (A_1..A_n, t_2..t_n).

    V^2 = C^2 + S^2 with C = sum A_i e_i cos(w_d t_i), e_i = exp(-w z (t_n - t_i)) (paper
    eq. 6-7 with the decay folded in). Hand-written because scipy takes a Jacobian, not a
    model: dC/dA_i = e_i cos_i, dC/dt_i = A_i e_i (w z cos_i - w_d sin_i) for every i, and
    t_n also scales every e_j by -w z.
    """
    a = x[:n]
    t = np.concatenate(([0.0], x[n:]))
    wz = (w * z)[:, None]
    wd = (w * np.sqrt(1.0 - z * z))[:, None]
    e = np.exp(-wz * (t[-1] - t))
    ph = wd * t
    ec, es = e * np.cos(ph), e * np.sin(ph)
    c = ec @ a
    s = es @ a
    v2 = c * c + s * s
    ga = 2.0 * (c[:, None] * ec + s[:, None] * es)
    dc_t = a * (wz * ec - wd * es)
    ds_t = a * (wz * es + wd * ec)
    gt = 2.0 * (c[:, None] * dc_t + s[:, None] * ds_t)
    gt[:, -1] -= 2.0 * (w * z) * v2  # t_n in every decay term
    return v2, np.hstack((ga, gt[:, 1:]))


def _si_starts(
    n: int, f0: float, z0: float, v0: float, lo: float, hi: float
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Structured initial guesses: EI-like, ZV-D^(n-2), squeezed and (wide bands) long ones."""
    td = damped_period(f0, z0)
    base = zv_dk(f0, z0, n - 2)
    starts = []
    if 3 <= n <= 5:
        try:
            e = ei_hump(f0, 0.0, min(v0, 0.3), n - 2)
            starts.append((e.amplitudes, e.times * (td * f0)))
        except ShaperError:
            pass
    starts.append((base.amplitudes, base.times))
    # Narrower tolerances and bands allow shorter shapers: squeezed guesses reach them;
    # wide bands need the long periods of the low end: a guess designed there.
    width = (hi - lo) / f0
    for scale in (0.8, 0.65) if width < 0.6 else (0.9,):
        starts.append((base.amplitudes, base.times * scale))
    if width >= 0.6:
        low = zv_dk(math.sqrt(lo * hi), z0, n - 2)
        starts.append((low.amplitudes, low.times))
        # Wide bands at small V0 need long shapers: binomial amplitudes (the undamped
        # ZV-D^(n-2)) spread evenly over n/2, 3n/4 and n damped periods.
        binom = np.array([math.comb(n - 1, i) for i in range(n)], float) / 2.0 ** (n - 1)
        for periods in (0.5 * n, 0.75 * n, 1.0 * n):
            starts.append((binom, np.linspace(0.0, periods * td, n)))
    return starts


class _SIProblem:
    """Paper eq. 9 with n impulses and tolerance V0, times in units of ``td``.

    ``solve`` runs SLSQP on given samples (w td, zeta); ``polish`` repeats it with the worst
    points of a dense grid added to the samples until the dense grid meets V0.
    """

    tmin = 1e-6  # strictly increasing times, paper eq. 4
    amin = 1e-9

    def __init__(self, n: int, v0: float, use_gradients: bool = True) -> None:
        self.n, self.v0, self.v02 = n, v0, v0 * v0
        self.use_gradients = use_gradients
        nt = n - 1
        # Linear pieces: sum A = 1, t_{i+1} - t_i >= tmin (times start at t_2; t_1 = 0).
        self.dmat = np.zeros((nt, n + nt))
        for i in range(nt):
            self.dmat[i, n + i] = 1.0
            if i > 0:
                self.dmat[i, n + i - 1] = -1.0
        self.obj_grad = np.zeros(n + nt)
        self.obj_grad[-1] = 1.0
        # Upper time bound keeps SLSQP's trial steps away from overflowing exp() terms.
        self.bounds = [(self.amin, 1.0)] * n + [(self.tmin, 10.0 * n)] * nt
        self.solves = 0

    def solve(self, x0: np.ndarray, w: np.ndarray, z: np.ndarray) -> Any:
        from scipy.optimize import minimize

        n, nt, v02, dmat = self.n, self.n - 1, self.v02, self.dmat
        self.solves += 1
        # SLSQP asks for the constraint and its Jacobian at the same x: compute both once.
        cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

        def v2g(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            key = x.tobytes()
            if key not in cache:
                cache.clear()
                cache[key] = _v2_grad(x, n, w, z)
            return cache[key]

        cons = [
            {
                "type": "eq",
                "fun": lambda x: np.sum(x[:n]) - 1.0,
                "jac": (lambda x: np.concatenate((np.ones(n), np.zeros(nt)))),
            },
            {
                "type": "ineq",
                "fun": lambda x: dmat @ x - self.tmin,
                "jac": (lambda x: dmat),
            },
            {
                "type": "ineq",
                "fun": lambda x: (v02 - v2g(x)[0]) / v02,
                "jac": (lambda x: -v2g(x)[1] / v02),
            },
        ]
        if not self.use_gradients:
            for c in cons:
                c.pop("jac")
        return minimize(
            lambda x: x[-1],
            x0,
            jac=(lambda x: self.obj_grad) if self.use_gradients else None,
            method="SLSQP",
            bounds=self.bounds,
            constraints=cons,
            options={"maxiter": 300, "ftol": 1e-12},
        )

    def polish(
        self,
        x0: np.ndarray,
        w_s: np.ndarray,
        z_s: np.ndarray,
        w_d: np.ndarray,
        z_d: np.ndarray,
        nz: int = 1,
        rounds: int = 4,
        vtol: float | None = None,
    ) -> _Found | None:
        """SLSQP with exchange steps; (x, worst V on the dense grid) or None if infeasible.

        The dense grid runs over frequency, with ``nz`` damping values at each frequency;
        ``vtol`` replaces V0 for this call (continuation in the tolerance).
        """
        saved = self.v0
        if vtol is not None:
            self.v0, self.v02 = vtol, vtol * vtol
        try:
            return self._polish(x0, w_s, z_s, w_d, z_d, nz, rounds)
        finally:
            self.v0, self.v02 = saved, saved * saved

    def _polish(
        self,
        x0: np.ndarray,
        w_s: np.ndarray,
        z_s: np.ndarray,
        w_d: np.ndarray,
        z_d: np.ndarray,
        nz: int,
        rounds: int,
    ) -> _Found | None:
        n, v0, v02 = self.n, self.v0, self.v02
        w_cur, z_cur = w_s, z_s
        for _ in range(rounds):
            x = self.solve(x0, w_cur, z_cur).x
            # SLSQP may stop on "positive directional derivative" at a feasible optimum it
            # cannot polish further: judge the point itself, not the status.
            if not (
                np.all(np.isfinite(x))
                and np.max(_v2_grad(x, n, w_cur, z_cur)[0]) <= v02 * (1 + 1e-6)
                and abs(np.sum(x[:n]) - 1.0) < 1e-8
            ):
                return None
            vd = np.sqrt(_v2_grad(x, n, w_d, z_d)[0])
            if np.max(vd) <= v0 + SI_VERIFY_SLACK:
                return x, float(np.max(vd))
            # Exchange step: the dense grid's worst points, and every local peak above
            # V0, join the samples.
            vm = vd.reshape(-1, nz)
            vf = vm.max(axis=1)
            vp = np.concatenate(([-np.inf], vf, [-np.inf]))
            peaks = np.flatnonzero((vf > v0) & (vf >= vp[:-2]) & (vf >= vp[2:]))
            over = peaks * nz + np.argmax(vm[peaks], axis=1)
            worst = np.union1d(np.argsort(vd)[-3:], over)
            w_cur = np.concatenate((w_cur, w_d[worst]))
            z_cur = np.concatenate((z_cur, z_d[worst]))
            x0 = x
        return None


# ---------------------------------------------------------------- stages of an SI design


@dataclass(frozen=True)
class _SISpec:
    """A checked SI specification: band [Hz], damping range, V0, impulses, samples, grid."""

    lo: float
    hi: float
    f0: float
    zlo: float
    zhi: float
    v0: float
    n: int
    m: int
    nverify: int


def _si_spec(
    freq: float | None,
    zeta: float,
    vtol: float,
    band: Sequence[float] | None,
    fraction: float | None,
    zeta_range: Sequence[float] | None,
    impulses: int,
    samples: int,
    verify_points: int | None,
) -> _SISpec:
    """Check an SI specification (the arguments of :func:`si`), one value at a time."""
    lo, hi, f0 = resolve_band(freq, band, fraction)
    if zeta_range is not None:
        zlo, zhi = check_zeta_range(zeta_range)
    else:
        zlo = zhi = check_zeta(zeta)
    v0 = check_vtol(vtol)
    if int(impulses) != impulses or impulses < 2:
        raise ShaperError(f"impulses n = {impulses!r}: an SI shaper needs an integer n >= 2")
    n = int(impulses)
    if int(samples) != samples or samples < 2:
        raise ShaperError(f"samples m = {samples!r}: paper eq. 9 needs an integer m >= 2")
    m = int(samples)
    nverify = max(MIN_VERIFY_POINTS, VERIFY_FACTOR * m) if verify_points is None else verify_points
    if nverify < VERIFY_FACTOR * m:
        raise ShaperError(
            f"verify_points = {verify_points!r}: the dense grid needs >= {VERIFY_FACTOR} x "
            f"the {m} design samples"
        )
    return _SISpec(lo, hi, f0, zlo, zhi, v0, n, m, nverify)


class _Grids:
    """The design samples and the dense verification grid of one SI design.

    Times are optimised in units of the damped period ``td`` at the design frequency and
    the middle of the damping range (V depends on w t only), so the problem is equally well
    scaled at 0.5 Hz and at 50 Hz; a grid point is a pair (w td, zeta).
    """

    def __init__(self, spec: _SISpec, zeta_samples: int) -> None:
        zlo, zhi = spec.zlo, spec.zhi
        zs = np.linspace(zlo, zhi, max(int(zeta_samples), 2)) if zhi > zlo else np.array([zlo])
        self.zs = zs
        self.zdense = np.linspace(zlo, zhi, max(10 * zs.size, 21)) if zhi > zlo else zs
        self.nz = int(self.zdense.size)  # damping values at each dense frequency
        self.z_mid = 0.5 * (zlo + zhi)
        self.td = damped_period(spec.f0, self.z_mid)
        self.m, self.nverify = spec.m, spec.nverify

    def over(self, b_lo: float, b_hi: float) -> _Grid4:
        """Design samples and dense grid over [b_lo, b_hi] [Hz] as (w td, zeta) pairs."""
        fs = np.linspace(b_lo, b_hi, self.m)
        fd = np.linspace(b_lo, b_hi, self.nverify)
        return (
            np.repeat(2.0 * math.pi * self.td * fs, self.zs.size),
            np.tile(self.zs, fs.size),
            np.repeat(2.0 * math.pi * self.td * fd, self.zdense.size),
            np.tile(self.zdense, fd.size),
        )

    def to_x(self, a: Any, t: Any) -> np.ndarray:
        """Amplitudes and times [s] as the optimiser's x = (A_1..A_n, t_2..t_n / td)."""
        return np.concatenate((np.asarray(a, float), np.asarray(t, float)[1:] / self.td))


class _Search:
    """The shortest verified result over the starts tried on the full band, and when it is
    taken as found: narrow bands once two starts reached one optimum; wide bands also
    after at least SI_CONFIRM feasible results."""

    def __init__(self, prob: _SIProblem, full: _Grid4, nz: int, wide: bool) -> None:
        self.prob, self.full, self.nz, self.wide = prob, full, nz, wide
        self.best: _Found | None = None
        self.hits = 0  # starts that reached the best t_n
        self.feasible = 0  # starts that met V0
        self.tried: list[str] = []  # the searches that ran, for the report

    def run(self, x0: np.ndarray) -> None:
        """Polish one start on the full band and keep the shortest feasible result."""
        res = self.prob.polish(x0, *self.full, nz=self.nz)
        if res is None:
            return
        self.feasible += 1
        best = self.best
        # One optimum reached twice: to 1e-7 periods, on wide bands to 2e-4 of t_n (their
        # neighbouring optima lie that close and the slack on the dense grid blurs them).
        tol = 2e-4 * res[0][-1] if self.wide else 1e-7
        if best is None or res[0][-1] < best[0][-1] - tol:
            self.best, self.hits = res, 1
        elif abs(res[0][-1] - best[0][-1]) <= tol:
            self.hits += 1
            if res[0][-1] < best[0][-1]:
                self.best = res

    def confirmed(self) -> bool:
        # Narrow bands: two starts reached one optimum. Wide bands: also >= SI_CONFIRM
        # feasible results, the best among them reached twice.
        return self.hits >= 2 and (not self.wide or self.feasible >= SI_CONFIRM)

    def structured(self, guesses: Sequence[np.ndarray]) -> None:
        """Step 1: the structured starts in order, until the best is confirmed."""
        ran = 0
        for x0 in guesses:
            self.run(x0)
            ran += 1
            if self.confirmed():
                break
        self.tried.append(f"{ran} structured ZV-D/EI starts")

    def random_starts(self, n: int) -> None:
        """Step 2: seeded random starts (amplitudes on the simplex, times up to n periods).

        On wide bands, where local optima multiply, until the best has been reached twice
        among at least SI_CONFIRM feasible results; elsewhere a fallback that stops at the
        first feasible one.
        """
        rng = np.random.default_rng(0)
        k = 0
        while k < SI_RANDOM_STARTS and not (
            self.best is not None and (not self.wide or self.confirmed())
        ):
            k += 1
            a = rng.dirichlet(np.ones(n))
            t = np.sort(rng.uniform(0.0, rng.uniform(0.5, n), n - 1))
            self.run(np.concatenate((a, t + self.prob.tmin * np.arange(1, n))))
        if k:
            self.tried.append(f"{k} seeded random starts")

    def band_continuation(self, spec: _SISpec, grids: _Grids) -> None:
        """Step 3: the minimum-duration design of a narrow band around the geometric
        centre (where ZV-D/EI are feasible), widened geometrically to the full band, each
        step warm-started from the last."""
        lo, hi, v0 = spec.lo, spec.hi, spec.v0
        fc = math.sqrt(lo * hi)
        r = 0.5 * math.log(hi / lo)
        h0 = min(0.05, r)

        def band_at(s: float) -> tuple[_Grid4, float]:
            h = h0 * (r / h0) ** s
            return grids.over(fc * math.exp(-h), fc * math.exp(h)), v0

        a, t = _si_starts(spec.n, fc, grids.z_mid, v0, fc / 1.05, fc * 1.05)[0]  # EI-like or ZV-D
        self.best = _continue(self.prob, grids.to_x(a, t), band_at, self.nz)
        self.tried.append("continuation in band width from the geometric centre")


def _infeasible(spec: _SISpec, solves: int, tried: Sequence[str]) -> ShaperError:
    """The error of a specification no search met, listing what was tried."""
    zlo, zhi, n = spec.zlo, spec.zhi, spec.n
    zdesc = f"zeta = {zlo:g}" if zhi == zlo else f"zeta in [{zlo:g}, {zhi:g}]"
    return ShaperError(
        f"infeasible SI specification: no {n}-impulse shaper found with V <= {spec.v0:g} on "
        f"{spec.lo:g}-{spec.hi:g} Hz at {zdesc} and t_n <= {10 * n} damped periods of "
        f"{spec.f0:g} Hz, after {solves} SLSQP solves from {', '.join(tried)}; more impulses "
        f"may help (or a wider V0, a narrower band)"
    )


def _verified_design(spec: _SISpec, grids: _Grids, search: _Search, found: _Found) -> Design:
    """The shaper of a verified result: zero-weight impulses dropped, near-duplicates
    merged (SI_MERGE_GAP_PERIODS), and then its worst V measured again on the dense grid."""
    lo, hi, n, td = spec.lo, spec.hi, spec.n, grids.td
    x, worst_v = found
    a_opt = np.clip(x[:n], 0.0, None)
    t_opt = np.concatenate(([0.0], x[n:] * td))
    keep = a_opt > 0.0  # an impulse the optimum gave no weight is no impulse (re-verified below)
    if not keep.any():
        raise ShaperError(f"SI design on {lo:g}-{hi:g} Hz converged to all-zero amplitudes")
    a = (a_opt[keep] / math.fsum(a_opt[keep].tolist())).tolist()
    a[-1] = 1.0 - math.fsum(a[:-1])
    t = t_opt[keep].tolist()
    t[0] = 0.0
    try:
        shaper = Shaper(a, t, name="si")
    except ShaperError as exc:
        raise ShaperError(
            f"SI design on {lo:g}-{hi:g} Hz gave no usable shaper ({exc}): the band is beyond "
            f"what impulse times in seconds resolve (damped period {td:g} s)"
        ) from None
    merged = merge_close_impulses(shaper, SI_MERGE_GAP_PERIODS * td)
    n_merged = shaper.n - merged.n + int(np.count_nonzero(~keep))
    if n_merged:  # impulses that converged together or to zero weight: re-verified
        fw = np.linspace(lo, hi, spec.nverify)
        worst_v = float(np.max(residual_vibration(merged, fw[None, :], grids.zdense[:, None])))
        shaper = merged
    return Design(
        shaper=shaper,
        kind="si",
        freq=spec.f0,
        band=(lo, hi),
        zeta=(spec.zlo, spec.zhi),
        vtol=spec.v0,
        worst_residual=worst_v,
        verify_points=int(search.full[2].size),
        samples=spec.m,
        info={"solves": search.prob.solves, "tried": search.tried, "merged_impulses": n_merged},
    )


# ---------------------------------------------------------------- the design


def si(
    freq: float | None = None,
    zeta: float = 0.0,
    vtol: float = 0.15,
    *,
    band: Sequence[float] | None = None,
    fraction: float | None = None,
    zeta_range: Sequence[float] | None = None,
    impulses: int = 3,
    samples: int = DEFAULT_SAMPLES,
    zeta_samples: int = 5,
    verify_points: int | None = None,
    use_gradients: bool = True,
    starts: int | None = None,
) -> Design:
    """Specified-insensitivity shaper by frequency sampling (paper eq. 9), minimum duration.

    Minimises t_n subject to A_i > 0, sum A_i = 1, t_{i+1} > t_i and V(w_j, D) <= V0 on
    ``samples`` frequencies spread evenly over the band (paper eq. 9) with scipy's SLSQP
    and analytic gradients. Each result is checked on a dense grid (>= 10 x the samples);
    where it exceeds V0, the grid's worst points and every local peak above V0 join the
    samples and the design is repeated (up to 4 rounds). With a damping range, V is
    constrained on a grid of damping too, so the design holds for the worst case of the
    range. The shortest verified result of these searches wins:

    1. structured starts (EI-like, ZV-D^(n-2), squeezed; on wide bands, +-30 % and more,
       also ZV-D^(n-2) at the band's geometric mean and binomial amplitudes spread over
       n/2, 3n/4 and n damped periods), until two starts reach the best t_n (on wide
       bands: within 2e-4 of t_n, among >= 4 feasible results);
    2. on wide bands not settled by step 1, or when it found nothing, seeded random
       starts (up to 24) under the same rule (elsewhere until the first feasible one);
    3. when nothing is feasible yet, continuation in band width: the design of a +-5 %
       band around the geometric centre, widened geometrically to the full band, each step
       warm-started from the last.

    Only when all of them fail is the specification reported infeasible.

    Parameters
    ----------
    freq : float > 0 or None, design frequency [Hz] (default the band's middle)
    zeta : float in [0, 1), damping ratio (ignored when ``zeta_range`` is given)
    vtol : float in (0, 1), V0: the largest residual vibration allowed on the band
    band : (f_lo, f_hi) or None [Hz]; without it, freq +- fraction
    fraction : float in (0, 1) or None, half-width of the band over freq (default 0.2)
    zeta_range : (zeta_lo, zeta_hi) or None, damping range designed for its worst case
    impulses : int >= 2, number of impulses n
    samples : int >= 2, frequency samples m of paper eq. 9
    zeta_samples : int >= 2, damping samples across ``zeta_range``
    verify_points : int or None, dense grid points (default max(1000, 10 m))
    use_gradients : bool, give SLSQP the analytic Jacobians (False: finite differences)
    starts : int or None, how many structured starts to try, and nothing else (default
        all, then steps 2 and 3)

    Returns
    -------
    Design, with ``worst_residual`` on the dense grid; ``info`` holds the number of SLSQP
    solves and the searches that ran

    Raises
    ------
    ShaperError
        On a bad value, or when no n-impulse shaper meeting V0 on the band was found by any
        of the searches (infeasible); the message lists what was tried.
    """
    spec = _si_spec(freq, zeta, vtol, band, fraction, zeta_range, impulses, samples, verify_points)
    grids = _Grids(spec, zeta_samples)
    prob = _SIProblem(spec.n, spec.v0, use_gradients)
    wide = (spec.hi - spec.lo) / spec.f0 >= SI_WIDE_BAND
    search = _Search(prob, grids.over(spec.lo, spec.hi), grids.nz, wide)
    structured = _si_starts(spec.n, spec.f0, grids.z_mid, spec.v0, spec.lo, spec.hi)
    guesses = [grids.to_x(a, t) for a, t in structured]
    if starts is not None:
        guesses = guesses[: max(1, int(starts))]
    search.structured(guesses)
    if starts is None and (wide or search.best is None):
        search.random_starts(spec.n)
    if starts is None and search.best is None:
        search.band_continuation(spec, grids)
    if search.best is None:
        raise _infeasible(spec, prob.solves, search.tried)
    return _verified_design(spec, grids, search, search.best)


def _continue(
    prob: _SIProblem,
    x: np.ndarray,
    spec: Callable[[float], tuple[_Grid4, float]],
    nz: int,
    first: float = 0.0,
    min_step: float = 1.0 / 16,
) -> _Found | None:
    """Follow a minimum-duration design along spec(s), s from ``first`` to 1, warm-started.

    ``spec(s)`` gives (design samples and dense grid, tolerance); the step doubles after a
    success and halves after a failure. Returns (x, worst V) at s = 1, or None.
    """
    s_ok, ds, s = None, 1.0 / 8, first
    while True:
        g, v = spec(s)
        out = prob.polish(x, *g, nz=nz, vtol=v)
        if out is None:
            if s_ok is None:
                return None
            ds *= 0.5
            if ds < min_step:
                return None
            s = s_ok + ds
            continue
        x, s_ok = out[0], s
        if s >= 1.0:
            return out
        ds = min(2 * ds, 0.5)
        s = min(1.0, s + ds)
