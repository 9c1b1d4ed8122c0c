"""The positive settle LP: the positive shaper whose predicted error stays in a band.

To first order (superposition) the TCP error of a move whose command is shaped by impulses
A_k at t_k is the unshaped move's error shifted by t_k and weighted by A_k (paper eq. 12
applied to the response instead of the command): y(t) = sum_k A_k e(t - t_k), e = p -
p_end, resting at its first value before the move. Over a grid of candidate times t_k =
k d (d a whole number of samples), "stays within the band from sample n_s on" is, for a
fixed n_s, the linear program

    minimise r  subject to  w(n) u . (y(n) + o(n)) <= r  for every n >= n_s and unit u,
                            A >= 0, sum A = 1

(o an optional correction added to the prediction, w(n) = 1 / (band x envelope(n - n_s));
|y| <= r written as its supporting half-spaces, added as cutting planes where the
solution leaves the ball: Kelley's method, exact at convergence). The band holds when
r* <= 1. Several traces (members) share one A: each has its own start n_s (a robust
design asks every member to settle, the nominal one earlier), all are held by one LP.
Solved by scipy's HiGHS; the LP is written by hand because no library states the
min-max over a time set this way.

:func:`settle_search` bisects the settle sample (the LP is feasible from some n_s on:
a later n_s drops constraints), then takes the shortest shaper that settles as early
(the fewest candidate columns, bisected too), then asks its last impulse to be at least
a floor (no trailing impulse too small to matter and long enough to delay the command's
end). A rule "the command ends at most ``end_after`` after the settle" limits the
columns a settle sample may use.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from zts_fmu.errors import ShaperError

__all__ = [
    "PositiveSettleLp",
    "SearchResult",
    "settle_search",
    "envelope_factors",
    "MAX_CUT_ROUNDS",
]

MAX_CUT_ROUNDS = 120
"""Cutting-plane rounds one LP may take before it is reported as not converged."""
_CUTS_PER_ROUND = 48  # per member and round, at the worst points
_SEED_CUTS = 40  # cuts along the main direction a member starts with


def envelope_factors(n: int, h: float, envelope: tuple[float, float] | None) -> np.ndarray:
    """Band factors (n,) for the samples after the settle: 1 at the settle, falling
    linearly to ``envelope[1]`` over ``envelope[0]`` seconds and staying there (None: 1).

    A design whose error rides the band's edge long after its settle leaves it again on
    the least noise or plant error; an envelope keeps the later swings that much inside.
    """
    if envelope is None:
        return np.ones(n)
    dur, low = float(envelope[0]), float(envelope[1])
    if not (math.isfinite(dur) and dur > 0 and 0 < low <= 1):
        raise ShaperError(f"envelope = {envelope!r}: needs a duration > 0 [s] and 0 < factor <= 1")
    k = np.arange(n) * h / dur
    return np.maximum(low, 1.0 - (1.0 - low) * k)


class PositiveSettleLp:
    """min r over the simplex of the first ``kmax`` columns; members share the amplitudes.

    Parameters
    ----------
    errors : sequence of (N, d) arrays, each member's unshaped error e = p - p_end [m]
    shifts : (K,) candidate impulse times in samples, increasing, shifts[0] = 0
    h : float, the sample time [s]
    offsets : sequence of (N, d) arrays or None per member, added to the prediction [m]
    scales : sequence of float > 0 per member, its band as a factor of the band (1)
    envelope : (duration [s], factor) or None, see :func:`envelope_factors`
    """

    def __init__(
        self,
        errors: Sequence[np.ndarray],
        shifts: np.ndarray,
        h: float,
        *,
        offsets: Sequence[np.ndarray | None] | None = None,
        scales: Sequence[float] | None = None,
        envelope: tuple[float, float] | None = None,
    ) -> None:
        self.e = np.stack([np.asarray(x, dtype=float) for x in errors])  # (J, N, d)
        J, N, _ = self.e.shape
        self.off = np.zeros_like(self.e)
        for j, o in enumerate(offsets or [None] * J):
            if o is not None:
                self.off[j] = o
        self.scales = np.ones(J) if scales is None else np.asarray(scales, dtype=float)
        self.shifts = np.asarray(shifts, dtype=int)
        self.env = envelope_factors(N, h, envelope)
        self.cuts: list[tuple[int, int, np.ndarray]] = []  # (member, sample, unit direction)
        self.last_cut = np.full(J, -1)  # each member's latest cut sample
        self._active: list[int] | None = None  # the cuts the last LP held on
        self.solves = 0

    @property
    def members(self) -> int:
        return int(self.e.shape[0])

    def prediction(self, j: int, a: np.ndarray, shifts: np.ndarray | None = None) -> np.ndarray:
        """y_j (N, d): member j's first-order error for amplitudes ``a`` at ``shifts``
        (default the first len(a) candidate columns), its offset included."""
        s = self.shifts[: a.size] if shifts is None else np.asarray(shifts, dtype=int)
        n = self.e.shape[1]
        y = self.off[j].copy()
        for k in np.flatnonzero(a > 0):
            y += a[k] * self.e[j][np.maximum(np.arange(n) - s[k], 0)]
        return y

    def _weights(self, j: int, n: np.ndarray, start: int, band: float) -> np.ndarray:
        return 1.0 / (band * self.scales[j] * self.env[n - start])

    def _seed(self, j: int, start: int) -> None:
        # cuts kept from earlier solves hold for every later start; a member with none
        # after ``start`` starts from its main direction
        if self.last_cut[j] >= start:
            return
        tail = self.e[j, start:, :]
        u1 = np.linalg.svd(tail - tail.mean(axis=0), full_matrices=False)[2][0]
        n_total = self.e.shape[1]
        for n in range(start, n_total, max(1, (n_total - start) // _SEED_CUTS)):
            self._add(j, n, u1)
            self._add(j, n, -u1)

    def _add(self, j: int, n: int, u: np.ndarray) -> None:
        self.cuts.append((j, n, u))
        self.last_cut[j] = max(self.last_cut[j], n)

    def _lp(
        self, starts: Sequence[int], kmax: int, band: float, last_floor: float
    ) -> tuple[np.ndarray | None, float]:
        from scipy.optimize import linprog

        chosen = [i for i, c in enumerate(self.cuts) if c[1] >= starts[c[0]]]
        sel = [self.cuts[i] for i in chosen]
        js = np.array([c[0] for c in sel])
        ns = np.array([c[1] for c in sel])
        us = np.array([c[2] for c in sel])
        idx = np.maximum(ns[:, None] - self.shifts[None, :kmax], 0)  # (C, kmax)
        rows = np.einsum("ckd,cd->ck", self.e[js[:, None], idx, :], us)
        first = np.asarray(starts)[js]
        w = 1.0 / (band * self.scales[js] * self.env[ns - first])
        b_ub = -w * np.einsum("cd,cd->c", self.off[js, ns, :], us)
        a_ub = np.hstack([rows * w[:, None], -np.ones((rows.shape[0], 1))])
        c = np.zeros(kmax + 1)
        c[-1] = 1.0
        bounds = [(0.0, None)] * (kmax + 1)
        if last_floor > 0:
            bounds[kmax - 1] = (float(last_floor), None)
        res = linprog(
            c,
            A_ub=a_ub,
            b_ub=b_ub,
            A_eq=np.hstack([np.ones((1, kmax)), np.zeros((1, 1))]),
            b_eq=[1.0],
            bounds=bounds,
            method="highs",
        )
        self.solves += 1
        if res.status == 2:  # the floor cannot be met with these columns
            return None, math.inf
        if res.status != 0:
            raise ShaperError(f"settle LP failed: {res.message}")
        self._active = [i for i, m in zip(chosen, res.ineqlin.marginals, strict=True) if m != 0.0]
        return np.clip(res.x[:kmax], 0.0, None), float(res.x[-1])

    def _prune(self) -> None:
        # keep the cuts the last LP held on (its active set): the next one, at another
        # start, adds what it needs; the LPs stay small
        keep = self._active
        if keep is None:
            return
        self.cuts = [self.cuts[i] for i in keep]
        self.last_cut = np.full(self.members, -1)
        for j, n, _u in self.cuts:
            self.last_cut[j] = max(self.last_cut[j], n)
        self._active = None

    def feasible(
        self, starts: Sequence[int], kmax: int, band: float, last_floor: float = 0.0
    ) -> tuple[bool, np.ndarray | None, float]:
        """Whether r* <= 1 with every member j inside from sample starts[j] on, using
        the first ``kmax`` columns (the last one at least ``last_floor`` if > 0).

        Returns (feasible, amplitudes (kmax,) or None, the largest |y| / (band x
        envelope) found: a lower bound when infeasible, the exact peak when feasible).
        """
        starts = [int(s) for s in starts]
        if kmax < 1:
            return False, None, math.inf
        try:
            return self._feasible(starts, kmax, band, last_floor)
        finally:
            self._prune()

    def _feasible(
        self, starts: Sequence[int], kmax: int, band: float, last_floor: float
    ) -> tuple[bool, np.ndarray | None, float]:
        for j in range(self.members):
            self._seed(j, starts[j])
        for _ in range(MAX_CUT_ROUNDS):
            a, r = self._lp(starts, kmax, band, last_floor)
            if a is None or r > 1.0:
                return False, a, r
            peak, added = 0.0, 0
            for j in range(self.members):
                n0 = starts[j]
                y = self.prediction(j, a)[n0:]
                norm = np.linalg.norm(y, axis=1)
                wn = norm * self._weights(j, np.arange(n0, n0 + norm.size), n0, band)
                peak = max(peak, float(wn.max()))
                over = np.flatnonzero(wn > max(r, 1e-15) * (1.0 + 1e-9))
                over = over[wn[over] > 1.0]
                for i in over[np.argsort(wn[over])[::-1][:_CUTS_PER_ROUND]].tolist():
                    self._add(j, n0 + i, y[i] / norm[i])
                    added += 1
            if peak <= 1.0:
                return True, a, peak
            if added == 0:  # r equals the peak within rounding, above the band
                return False, a, peak
        raise ShaperError(
            f"settle LP did not converge in {MAX_CUT_ROUNDS} cutting-plane rounds at samples "
            f"{sorted(set(starts))}"
        )


@dataclass(frozen=True)
class SearchResult:
    """What :func:`settle_search` found: the settle sample, the columns, the amplitudes."""

    settle: int  # the sample the search settles (the bisected start)
    kmax: int  # candidate columns the shaper uses (its last impulse is the last column)
    amplitudes: np.ndarray  # (kmax,)


def settle_search(
    lp: PositiveSettleLp,
    band: float,
    lo: int,
    hi: int,
    starts_of: Callable[[int], Sequence[int]],
    kmax_of: Callable[[int], int],
    last_floor: float,
) -> SearchResult:
    """The earliest settle sample in (lo, hi], then the shortest shaper, then the floor.

    ``starts_of(n)`` gives every member's start for settle sample n, ``kmax_of(n)`` the
    columns a design settling at n may use (the end rule). Feasibility is monotone in n
    (later: fewer constraints, no fewer columns), and at a fixed n in the columns; the
    floor on the last impulse is not, so columns are added one by one until it holds, and
    if none does the settle moves one sample later. A design may settle (member 0, the
    plain band) before the n it was searched at, where the end rule allows fewer columns:
    it is then searched again with those, so that the rule holds at its own settle.

    Raises
    ------
    ShaperError
        Not feasible at ``hi``.
    """
    ok, a, _ = lp.feasible(starts_of(hi), kmax_of(hi), band)
    if not ok:
        raise ShaperError(
            f"no positive shaper on the grid keeps the predicted error within {band:g} m by "
            f"sample {hi} (with the columns the end rule allows)"
        )
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if lp.feasible(starts_of(mid), kmax_of(mid), band)[0]:
            hi = mid
        else:
            lo = mid
    n, cap = hi, None
    n_total = lp.e.shape[1]
    while n < n_total:
        starts = starts_of(n)
        k_top = kmax_of(n) if cap is None else min(cap, kmax_of(n))
        found = _shortest(lp, band, starts, k_top, last_floor)
        if found is None:  # no design settles at n within these columns: one sample later
            n, cap = n + 1, None
            continue
        k, a = found
        own = _own_settle(lp, a, band)
        if k <= kmax_of(own):
            return SearchResult(n, k, a)
        cap = kmax_of(own)  # it settles earlier than n: the rule of its own settle
    raise ShaperError(  # pragma: no cover - the unfloored design always exists at hi
        f"no shaper settles with a last impulse of at least {last_floor:g}"
    )


def _shortest(
    lp: PositiveSettleLp, band: float, starts: Sequence[int], k_top: int, last_floor: float
) -> tuple[int, np.ndarray] | None:
    """(columns, amplitudes) of the shortest design at ``starts`` with at most ``k_top``
    columns whose last impulse is at least ``last_floor``; None if there is none."""
    if not lp.feasible(starts, k_top, band)[0]:
        return None
    k_lo, k_hi = 0, k_top  # the fewest columns that settle as early: bisected
    while k_hi - k_lo > 1:
        mid = (k_lo + k_hi) // 2
        if lp.feasible(starts, mid, band)[0]:
            k_hi = mid
        else:
            k_lo = mid
    for k in range(k_hi, k_top + 1):
        ok, a, _ = lp.feasible(starts, k, band)
        if ok and a is not None and a[k - 1] < last_floor:
            ok, a, _ = lp.feasible(starts, k, band, last_floor)
        if ok and a is not None:
            return k, a
    return None


def _own_settle(lp: PositiveSettleLp, a: np.ndarray, band: float) -> int:
    """The first sample from which member 0's predicted |y| stays below the band."""
    norm = np.linalg.norm(lp.prediction(0, a), axis=1)
    out = np.flatnonzero(norm >= band)
    return 0 if out.size == 0 else int(out[-1]) + 1
