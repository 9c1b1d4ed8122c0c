"""Settle-optimal shapers with impulses of any sign, within the limits: one LP a settle time.

The shaper has impulses A_j of any sign (sum A_j = 1) at t_j = j d, d a whole number of
steps h, j = 0..K-1, and is applied to the planned profile s(tau) compressed by
k = (T - t_acc) / T: S(t) = sum_j A_j s((t - t_j) / k) (paper eq. 11-12). On the linearised
model of a measured trial move (zts_fmu.shaping.modal_model: the command plus the
identified modes driven by the path acceleration) everything is linear in A, so for a
candidate settle sample n_s the linear program

    minimise r  over A, r
    subject to  sum_j A_j = 1
                S'_n >= 0                       (never backwards along the path)
                L S'_n <= v_max,  |L S''| <= a_max at the samples and the step midpoints
                |L (S''_(n+1/2) - S''_(n-1/2))| <= j_max h                (optional jerk)
                joint speed and acceleration, normal acceleration on arcs: linearised
                along the path around the previous solution, then verified
                for n >= n_s:  u . e_n <= r for unit u         (|e_n| <= r, cutting planes)
                               |g_k| |r_k,n| <= r,  |g_k| |r'_k,n| / w_k <= r
                                                (every identified mode at rest in the band)

has an optimum r*(n_s) that does not increase with n_s (a later n_s drops rows), so the
earliest n_s with r*(n_s) <= band is found by bisection; then the shortest shaper that
keeps it, by bisection on K. Rows are generated lazily (only those a solution violates
are added: Kelley's cutting planes for the ball, constraint generation for the limits),
so each LP stays small; the result is verified on every sample. Solved by HiGHS through
scipy.optimize.linprog. A robust design holds the same rows for every model of a set (the
identified modes widened over a stated frequency and damping uncertainty).

With every A_j >= 0 (``positive=True``) it is the best positive shaper on the same model,
within the same limits: the comparison the design is measured against. A shaper with
negative impulses may run backwards or break a limit on another move: the blocks, the C
core and the FMU accept one only with that proof made at initialisation
(zts_fmu.blocks.sign_proof).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.checks import finite_positive
from zts_fmu.errors import ShaperError
from zts_fmu.shaping.modal_model import ModalModel
from zts_fmu.shaping.settle_lp import CommandLimits, ProfileLike, SettleLp, Signals
from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "CommandLimits",
    "AnySignDesign",
    "settle_any_sign",
    "rigid_floor",
    "DEFAULT_GRID_S",
    "DEFAULT_MAX_DURATION_S",
    "AMPLITUDE_FLOOR",
    "HOLD_PERIODS",
]

DEFAULT_GRID_S = 0.002
"""Impulse spacing [s] (a whole number of steps)."""
DEFAULT_MAX_DURATION_S = 0.2
"""Longest shaper [s]: a settle design's command ends at most 0.15 s after its settle
(issue 20), and the settle comes about 0.05 s after the unshaped end."""
AMPLITUDE_FLOOR = 1e-4
"""Impulses below this |A_j| are dropped (and the design verified again without them)."""
HOLD_PERIODS = 2.0
"""The settle rows run this many periods of the slowest mode past the command's end."""


def rigid_floor(profile: ProfileLike, length: float, band_m: float, h: float) -> float:
    """The rigid robot's settle into ``band_m``: the first sample from which the planned
    profile stays within band_m of its end [s] (no plant: the floor of every design)."""
    n = int(math.ceil(float(profile.duration) / h - 1e-9)) + 1
    s, _, _ = profile.evaluate(np.arange(n + 1) * h)
    out = np.flatnonzero((1.0 - s) * length >= band_m)
    return 0.0 if out.size == 0 else float((out[-1] + 1) * h)


@dataclass(frozen=True)
class AnySignDesign:
    """An any-sign (or positive) settle-optimal shaper and what it costs.

    Attributes
    ----------
    shaper : Shaper (negative amplitudes allowed unless positive)
    band_m : float, the band it was made for [m]
    settle_s : float, predicted settle [s] on the model (first sample from which every row
        holds), in the time of the shaped move (t = 0 at its start)
    peak_after_m : float, largest predicted row value from the settle on [m]
    positive : bool, every A_j >= 0 was required
    t_acc : float [s], the compression the shaper was made at
    command_end_s : float, k T + t_n [s]
    peaks : dict, the shaped command's path speed, acceleration, jerk [SI] (and joints)
    lp_solves : int, linear programs solved
    models : int, models held (1 nominal; robust: the widened set)
    predicted : (N, d) array, the predicted TCP error of the nominal model [m]
    bisection : list of (settle_s, r*) pairs the search tried
    warm : dict, the LP's rows (SettleLp.rows): a warm re-design of a nearby move starts
        from them
    """

    shaper: Shaper
    band_m: float
    settle_s: float
    peak_after_m: float
    positive: bool
    t_acc: float
    command_end_s: float
    peaks: dict
    lp_solves: int
    models: int
    grid_s: float
    predicted: np.ndarray = field(repr=False)
    bisection: list = field(repr=False, default_factory=list)
    warm: Any = field(repr=False, default=None)

    @property
    def negative_impulses(self) -> int:
        """Impulses with A_j < 0."""
        return int(np.count_nonzero(self.shaper.amplitudes < 0.0))

    def to_dict(self) -> dict:
        """JSON-ready: the shaper's keys, predicted settle [s], peaks, LP count."""
        d = self.shaper.to_dict()
        d.update(
            kind="settle_any_sign" if not self.positive else "settle_positive_model",
            band_m=self.band_m,
            predicted_settle_s=self.settle_s,
            predicted_peak_after_m=self.peak_after_m,
            margin_m=self.band_m - self.peak_after_m,
            t_acc=self.t_acc,
            command_end_s=self.command_end_s,
            negative_impulses=self.negative_impulses,
            sum_abs_amplitudes=float(np.sum(np.abs(self.shaper.amplitudes))),
            impulses=self.shaper.n,
            grid_s=self.grid_s,
            lp_solves=self.lp_solves,
            models=self.models,
            peaks=self.peaks,
        )
        return d


def _models(model: ModalModel | Sequence[ModalModel]) -> tuple[ModalModel, ...]:
    models = (model,) if isinstance(model, ModalModel) else tuple(model)
    if not models or not all(isinstance(m, ModalModel) for m in models):
        raise ShaperError("model must be a ModalModel or a non-empty sequence of them")
    ref = models[0]
    for m in models[1:]:
        if m.length != ref.length or m.dim != ref.dim:
            raise ShaperError("every model of a robust set needs the nominal's length and "
                              "coordinates")  # fmt: skip
    return models


def _bisect_settle(
    lp: SettleLp, lo: int, hi: int, band: float, trail: list
) -> tuple[int, np.ndarray, float]:
    """Earliest feasible n_s in (lo, hi] (hi feasible): its amplitudes and value."""
    ok, a_hi, v_hi = lp.solve(hi, band)
    trail.append((hi, v_hi))
    if not ok:
        raise ShaperError(
            f"no shaper on the grid keeps the limits and settles the model into {band:g} m "
            f"by {hi * lp.sig.h:.4g} s"
        )
    while hi - lo > 1:
        mid = (lo + hi) // 2
        ok, a, v = lp.solve(mid, band)
        trail.append((mid, v))
        if ok:
            hi, a_hi, v_hi = mid, a, v
        else:
            lo = mid
    return hi, a_hi, v_hi


def _bracket(lp: SettleLp, warm: Any, n_hi: int, band: float, trail: list) -> tuple[int, int]:
    """(lo infeasible or -1, hi) for the bisection; a warm start tries the old settle's
    neighbourhood first (a small change of the move moves it by a few samples)."""
    if warm is None:
        return -1, n_hi
    n0 = min(max(int(warm), 1), n_hi)
    step = 2
    ok, _, v = lp.solve(n0, band)
    trail.append((n0, v))
    if ok:
        hi = n0
        while True:
            lo = max(hi - step, -1)
            if lo < 0:
                return -1, hi
            ok, _, v = lp.solve(lo, band)
            trail.append((lo, v))
            if not ok:
                return lo, hi
            hi, step = lo, step * 4
    lo = n0
    while True:
        hi = min(lo + step, n_hi)
        if hi == n_hi:
            return lo, hi
        ok, _, v = lp.solve(hi, band)
        trail.append((hi, v))
        if ok:
            return lo, hi
        lo, step = hi, step * 4


def _shortest(lp: SettleLp, n_s: int, band: float, a: np.ndarray) -> np.ndarray:
    """The fewest leading grid impulses that still settle by n_s (bisection on K)."""
    nz = np.flatnonzero(np.abs(a) > AMPLITUDE_FLOOR)
    hi = int(nz[-1]) + 1 if nz.size else 1
    lo = 0
    best = a
    while hi - lo > 1:
        mid = (lo + hi) // 2
        ok, cand, _ = lp.solve(n_s, band, k_max=mid)
        if ok:
            hi, best = mid, cand
        else:
            lo = mid
    return best


def _dropped(lp: SettleLp, a: np.ndarray, n_s: int, band: float) -> np.ndarray:
    """``a`` without impulses below AMPLITUDE_FLOOR, rescaled to sum 1, where that still
    keeps every row (else ``a`` as it is)."""
    small = np.abs(a) < AMPLITUDE_FLOOR
    if not np.any(small):
        return a
    b = np.where(small, 0.0, a)
    b = b / b.sum()
    cmd = lp.command(b)
    bad, _ = lp.limit_check(cmd)
    worst, _ = lp.settle_values(cmd["up"], n_s)
    return b if not bad and worst <= band else a


def settle_any_sign(
    profile: ProfileLike,
    model: ModalModel | Sequence[ModalModel],
    band_m: float,
    limits: CommandLimits,
    h: float,
    *,
    grid_s: float = DEFAULT_GRID_S,
    max_duration_s: float = DEFAULT_MAX_DURATION_S,
    t_acc: float = 0.0,
    positive: bool = False,
    trace: ArrayLike | None = None,
    at_rest: bool = True,
    warm: AnySignDesign | None = None,
) -> AnySignDesign:
    """The shaper with the earliest predicted settle into ``band_m`` within ``limits``.

    Parameters
    ----------
    profile : the planned profile s(tau) (zts_fmu.motion.profiles.Profile), duration T [s]
    model : ModalModel, or a sequence of them (robust: the nominal first, every one held)
    band_m : float > 0, settle band on the predicted TCP error and each mode [m]
    limits : CommandLimits, held on the shaped command at every sample and step midpoint
    h : float > 0, the run's step [s] (impulse times are whole steps)
    grid_s : float > 0, impulse spacing [s], rounded to whole steps
    max_duration_s : float > 0, longest shaper t_n [s]
    t_acc : float, 0 <= t_acc < T: the compression the shaper is applied at (eq. 11)
    positive : bool, every A_j >= 0 (the best positive shaper, for comparison)
    trace : (N, d) array or None, the measured trial move's TCP error p - p_end [m] on the
        step grid from the move start (``measured_error``): the design superposes it
        (exact for a linear plant, the noise low-passed) and takes the modes' at-rest rows
        and any widened models from ``model``; None: the model's own prediction
    warm : AnySignDesign or None, a design of a nearby move: its settle sample starts the
        search and its rows (limit samples, cuts, rest rows) are in the LP from the start,
        so it needs a few LPs instead of a bisection

    Returns
    -------
    AnySignDesign

    Raises
    ------
    ShaperError
        A bad value, a t_acc out of range, or no shaper on the grid that keeps the limits
        and settles the model before the horizon (command end plus HOLD_PERIODS periods).
    """
    band = finite_positive(band_m, "band_m", ShaperError)
    h = finite_positive(h, "step h", ShaperError)
    models = _models(model)
    T = finite_positive(getattr(profile, "duration", None), "profile duration", ShaperError)
    if not (0.0 <= float(t_acc) < T):
        raise ShaperError(f"t_acc = {t_acc!r} s must satisfy 0 <= t_acc < T = {T!r} s")
    k = (T - float(t_acc)) / T  # paper eq. 11
    step = max(1, int(round(finite_positive(grid_s, "grid_s", ShaperError) / h)))
    t_max = finite_positive(max_duration_s, "max_duration_s", ShaperError)
    K = int(math.floor(t_max / (step * h) + 1e-9)) + 1
    shifts = np.arange(K) * step
    n_cmd = int(math.ceil(k * T / h - 1e-9)) + int(shifts[-1]) + 1
    f_min = min(f for m in models for f, _ in m.modes)
    hold = int(math.ceil(HOLD_PERIODS / f_min / h))
    n_total = n_cmd + 2 * hold
    if trace is not None and t_acc != 0.0:
        raise ShaperError("a measured trace is of the uncompressed move: design with "
                          "t_acc = 0, or on the model alone (trace=None)")  # fmt: skip
    tr = None if trace is None else np.asarray(trace, dtype=float)
    sig = Signals(profile, models, h, k, shifts, n_total, tr)
    lp = SettleLp(sig, limits, n_cmd, hold, positive)
    lp.at_rest = bool(at_rest)
    if warm is not None and warm.warm is not None:
        lp.preload = warm.warm  # its rows: most of this LP's binding ones
    trail: list = []
    lo, hi = _bracket(lp, None if warm is None else round(warm.settle_s / h), n_total - hold,
                      band, trail)  # fmt: skip
    n_s, a, _ = _bisect_settle(lp, lo, hi, band, trail)
    a = _shortest(lp, n_s, band, a)
    a = _dropped(lp, a, n_s, band)
    return _design(lp, a, n_s, band, positive, float(t_acc), k * T, step * h, models, trail)


def _design(
    lp: SettleLp, a: np.ndarray, n_s: int, band: float, positive: bool, t_acc: float,
    kT: float, grid: float, models: tuple[ModalModel, ...], trail: list,
) -> AnySignDesign:  # fmt: skip
    """The verified design of amplitudes ``a`` settling at sample n_s."""
    sig = lp.sig
    keep = np.flatnonzero(a != 0.0)
    amps = (a[keep] / math.fsum(a[keep].tolist())).tolist()
    amps[-1] = 1.0 - math.fsum(amps[:-1])
    times = sig.m[keep] * sig.h
    first = float(times[0])
    shaper = Shaper(amps, (times - first).tolist(), allow_negative=not positive,
                    name=("settle any-sign " if not positive else "settle positive ")
                    + f"{band * 1e3:g} mm")  # fmt: skip
    cmd = lp.command(a)
    worst, _ = lp.settle_values(cmd["up"], n_s)
    _, ratios = lp.limit_check(cmd)
    L = sig.length
    peaks = {
        "path_speed": float(L * np.max(cmd["sd"])),
        "path_acc": float(L * max(np.max(np.abs(cmd["sdd"])), np.max(np.abs(cmd["mid"])))),
        "min_speed": float(L * np.min(cmd["sd"])),
        "limit_ratio": {k: 1.0 + v for k, v in ratios.items() if k != "backwards"},
    }
    if lp.limits.j_max is not None:
        peaks["path_jerk"] = float(L * np.max(np.abs(np.diff(cmd["mid"], prepend=0.0))) / sig.h)
    y = sig.apply(cmd["up"], sig.e[0], sig.u_rest)
    return AnySignDesign(
        shaper=shaper, band_m=band, settle_s=n_s * sig.h - first, peak_after_m=worst,
        positive=positive, t_acc=t_acc, command_end_s=kT + shaper.duration, peaks=peaks,
        lp_solves=lp.solves, models=len(models), grid_s=grid,
        predicted=y[int(round(first / sig.h)):], bisection=[(n * sig.h, v) for n, v in trail],
        warm=lp.rows(),
    )  # fmt: skip
