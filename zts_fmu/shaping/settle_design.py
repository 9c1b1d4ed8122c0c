"""Settle-optimal positive shaper from one measured move: a sequence of linear programs.

To first order (superposition) the TCP error of a move whose command is shaped by
impulses A_i at t_i is the unshaped move's error shifted by t_i and weighted by A_i:
y(t) = sum_i A_i e(t - t_i), e = p - p_end, resting at its start value before the move
(paper eq. 12 applied to the response instead of the command). Over a fine grid of
candidate times t_i = i d, 0 <= t_i <= t_max, the positive shaper (A_i >= 0, sum A_i = 1)
that keeps |y(t)| within a band from the earliest time on is found by bisection on that
settle time: for a settle time t_s, the linear program

    minimise r  subject to  u . y(t) <= r  for every t >= t_s and unit u,  A >= 0, sum A = 1

(|y| <= r written as its supporting half-spaces, added as cutting planes where the
solution leaves the ball: Kelley's method, exact at convergence) has the optimum
r*(t_s), non-increasing in t_s since a later t_s drops constraints; the earliest t_s with
r*(t_s) <= band is the settle-optimal design, to one sample. Solved by scipy's HiGHS.

The design sees only the trace it is given, so it is as good as superposition is for the
plant: a rigid-body nonlinearity, limits or noise in the trace show up as the difference
between the prediction here and a co-simulation of the designed command.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.checks import finite_positive
from zts_fmu.errors import ShaperError
from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "SettleDesign",
    "settle_optimal",
    "predicted_error",
    "settle_index",
    "polish_settle",
    "modal_trace",
    "ModalTrace",
    "PolishStep",
    "DEFAULT_GRID_S",
    "DEFAULT_MAX_DURATION_S",
    "AMPLITUDE_FLOOR",
]

DEFAULT_GRID_S = 0.002
"""Candidate impulse spacing [s] (the issue's measurement: a 2 ms grid)."""
DEFAULT_MAX_DURATION_S = 0.45
"""Longest shaper considered [s] (more than one period of a 2.5 Hz mode)."""
AMPLITUDE_FLOOR = 1e-9
"""LP amplitudes below this are dropped (vertex solutions put exact zeros there)."""
_MAX_CUT_ROUNDS = 60
_CUTS_PER_ROUND = 64


@dataclass(frozen=True)
class SettleDesign:
    """The settle-optimal shaper for one trace and band.

    Attributes
    ----------
    shaper : Shaper, positive amplitudes summing to 1, times on the candidate grid,
        named ``"settle <band> mm"``
    band_m : float, the band |e| <= band_m it was made for [m]
    settle_s : float, predicted settle time into the band, in the trace's time [s]
        (the first sample from which the predicted error stays inside)
    peak_after_m : float, largest predicted |y| from settle_s on [m] (<= band_m)
    unshaped_settle_s : float or None, the trace's own settle time into the band [s]
    grid_s, max_duration_s : the candidate grid [s]
    lp_solves : int, linear programs solved
    predicted : (N, d) array, the first-order error of the shaped move on the trace's time
    """

    shaper: Shaper
    band_m: float
    settle_s: float
    peak_after_m: float
    unshaped_settle_s: float | None
    grid_s: float
    max_duration_s: float
    lp_solves: int
    predicted: np.ndarray = field(repr=False)

    @property
    def margin_m(self) -> float:
        """band_m - peak_after_m [m]: how far the prediction stays inside the band after
        the settle. The optimum touches the band (margin about 0), so tracker noise or
        plant error of that size moves the settle: design for a narrower band to keep one."""
        return self.band_m - self.peak_after_m

    def to_dict(self) -> dict:
        """JSON-ready: the shaper's keys, the band [m] and the predicted settle [s]."""
        d = self.shaper.to_dict()
        d.update(
            kind="settle",
            band_m=self.band_m,
            predicted_settle_s=self.settle_s,
            predicted_peak_after_m=self.peak_after_m,
            margin_m=self.margin_m,
            unshaped_settle_s=self.unshaped_settle_s,
            grid_s=self.grid_s,
            max_duration_s=self.max_duration_s,
            lp_solves=self.lp_solves,
            impulses=self.shaper.n,
        )
        return d


def _check_positive(label: str, value: object) -> float:
    return finite_positive(value, label, ShaperError)


def _trace(t: ArrayLike, p: ArrayLike, p_end: ArrayLike) -> tuple[np.ndarray, np.ndarray, float]:
    t = np.asarray(t, dtype=float).reshape(-1)
    p = np.asarray(p, dtype=float)
    if p.ndim == 1:
        p = p[:, None]
    if t.size < 8 or p.shape[0] != t.size:
        raise ShaperError(f"trace needs >= 8 samples of t and p, got {t.size} and {p.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
        raise ShaperError("trace has a non-finite time or position")
    dt = np.diff(t)
    h = float(np.median(dt))
    if not h > 0 or np.any(np.abs(dt - h) > 1e-6 * h):
        raise ShaperError(f"trace must be uniform in time (median step {h!r} s)")
    end = np.asarray(p_end, dtype=float).reshape(-1)
    if end.size != p.shape[1]:
        raise ShaperError(f"p_end has {end.size} coordinates, the trace {p.shape[1]}")
    return t, p - end, h


def _shifted(e: np.ndarray, shifts: np.ndarray) -> np.ndarray:
    """(K, N, d): e delayed by each shift (in samples), resting at e[0] before it."""
    n = e.shape[0]
    idx = np.arange(n)[None, :] - shifts[:, None]
    return e[np.maximum(idx, 0)]


def predicted_error(t: ArrayLike, p: ArrayLike, p_end: ArrayLike, shaper: Shaper) -> np.ndarray:
    """First-order error y(t) = sum_i A_i e(t - t_i) of the shaped move on the trace's time.

    Impulse times are rounded to the trace's samples (the candidate grid is on them).

    Parameters
    ----------
    t : (N,) uniform times [s]; p : (N, d) unshaped TCP positions [m]; p_end : (d,) [m]
    shaper : Shaper

    Returns
    -------
    (N, d) array [m]
    """
    t, e, h = _trace(t, p, p_end)
    shifts = np.rint(shaper.times / h).astype(int)
    return np.tensordot(shaper.amplitudes, _shifted(e, shifts), axes=1)


def settle_index(err: np.ndarray, band: float) -> int | None:
    """First index from which every |err| < band (None: the last sample is outside)."""
    norm = np.abs(err) if err.ndim == 1 else np.linalg.norm(err, axis=1)
    out = np.flatnonzero(norm >= band)
    if out.size == 0:
        return 0
    i = int(out[-1]) + 1
    return None if i >= norm.size else i


def _shift_rows(x: np.ndarray, k: int) -> np.ndarray:
    """x delayed by k samples (advanced for k < 0), the edge rows repeated."""
    idx = np.clip(np.arange(x.shape[0]) - k, 0, x.shape[0] - 1)
    return x[idx]


class _MinMaxLp:
    """min r s.t. |sum_j A_j E_j(n)| <= r for n >= n_s, A on the simplex (cutting planes)."""

    def __init__(self, E: np.ndarray, offset: np.ndarray) -> None:
        self.E = E  # (K, N, d)
        self.offset = offset  # (N, d), added to the prediction
        self.K = E.shape[0]
        self.cuts_n: list[int] = []
        self.cuts_u: list[np.ndarray] = []
        self.solves = 0

    def _add(self, n: int, u: np.ndarray) -> None:
        self.cuts_n.append(int(n))
        self.cuts_u.append(u)

    def solve(self, n_s: int, band: float) -> tuple[bool, np.ndarray, float]:
        """Whether r*(n_s) <= band; the amplitudes and their true max |y| from n_s on."""
        from scipy.optimize import linprog

        E = self.E
        N = E.shape[1]
        if not any(n >= n_s for n in self.cuts_n):
            # start from the two directions along the unshaped error's main axis; the
            # cutting planes add every other direction where the solution needs it
            tail = E[0, n_s:, :]
            u1 = np.linalg.svd(tail - tail.mean(axis=0), full_matrices=False)[2][0]
            for n in range(n_s, N, max(1, (N - n_s) // 100)):
                self._add(n, u1)
                self._add(n, -u1)
        a = None
        for _ in range(_MAX_CUT_ROUNDS):
            sel = [i for i, n in enumerate(self.cuts_n) if n >= n_s]
            ns = np.array([self.cuts_n[i] for i in sel])
            us = np.array([self.cuts_u[i] for i in sel])
            # row c: sum_j A_j (u_c . E_j(n_c)) - r <= -u_c . offset(n_c)
            rows = np.einsum("knd,nd->nk", E[:, ns, :], us)
            b_ub = -np.einsum("nd,nd->n", self.offset[ns], us)
            a_ub = np.hstack([rows, -np.ones((rows.shape[0], 1))])
            c = np.zeros(self.K + 1)
            c[-1] = 1.0
            a_eq = np.hstack([np.ones((1, self.K)), np.zeros((1, 1))])
            res = linprog(
                c,
                A_ub=a_ub,
                b_ub=b_ub,
                A_eq=a_eq,
                b_eq=[1.0],
                bounds=[(0.0, None)] * (self.K + 1),
                method="highs",
            )
            self.solves += 1
            if res.status != 0:
                raise ShaperError(f"settle LP failed: {res.message}")
            a = np.clip(res.x[: self.K], 0.0, None)
            r_lb = float(res.x[-1])  # a lower bound on r*(n_s): cuts relax the ball
            if r_lb > band:
                return False, a, r_lb
            y = np.tensordot(a, E[:, n_s:, :], axes=1) + self.offset[n_s:]
            norm = np.linalg.norm(y, axis=1)
            peak = float(norm.max())
            if peak <= band:
                return True, a, peak
            # cut where the solution leaves the ball, at the worst local maxima
            over = np.flatnonzero(norm > max(r_lb, 1e-15) * (1.0 + 1e-9))
            if over.size == 0:  # r_lb == peak within rounding but above band
                return False, a, peak
            worst = over[np.argsort(norm[over])[::-1][:_CUTS_PER_ROUND]]
            for i in worst.tolist():
                self._add(n_s + i, y[i] / norm[i])
        raise ShaperError(
            f"settle LP did not converge in {_MAX_CUT_ROUNDS} cutting-plane rounds at sample {n_s}"
        )


def settle_optimal(
    t: ArrayLike,
    p: ArrayLike,
    p_end: ArrayLike,
    band_m: float,
    *,
    grid_s: float = DEFAULT_GRID_S,
    max_duration_s: float = DEFAULT_MAX_DURATION_S,
    min_hold_s: float = 0.25,
    offset: ArrayLike | None = None,
) -> SettleDesign:
    """The positive shaper with the earliest predicted settle into ``band_m`` (module doc).

    Parameters
    ----------
    t : (N,) uniform times [s] of the unshaped move's trace, starting at rest before or
        at the move start (the error rests at its first value before t[0])
    p : (N, d) TCP positions of the unshaped move [m] (noise-free, or the measured
        trace: noise enters the design as a disturbance the band must hold)
    p_end : (d,) commanded end position [m]
    band_m : float > 0, settle band |p - p_end| < band_m [m]
    grid_s : float > 0, candidate impulse spacing [s], rounded to whole samples
    max_duration_s : float > 0, the longest shaper t_n considered [s]
    min_hold_s : float >= 0, record that must stay inside the band after the settle [s]
    offset : (N, d) array or None, a correction added to the first-order prediction [m]
        (``polish_settle`` passes what a co-simulation showed superposition misses)

    Returns
    -------
    SettleDesign

    Raises
    ------
    ShaperError
        Bad input, a trace too short for the grid, or no shaper on the grid that settles
        with ``min_hold_s`` of record left.
    """
    band = _check_positive("band_m", band_m)
    t, e, h = _trace(t, p, p_end)
    step = max(1, int(round(_check_positive("grid_s", grid_s) / h)))
    t_max = _check_positive("max_duration_s", max_duration_s)
    K = int(math.floor(t_max / (step * h) + 1e-9)) + 1
    shifts = np.arange(K) * step
    hold = int(math.ceil(float(min_hold_s) / h - 1e-9))
    N = t.size
    if shifts[-1] + hold + 1 >= N:
        raise ShaperError(
            f"the trace of {N} samples is too short for shifts up to {t_max:g} s and a "
            f"{min_hold_s:g} s hold"
        )
    E = _shifted(e, shifts)
    off = np.zeros_like(e) if offset is None else np.asarray(offset, dtype=float)
    if off.shape != e.shape or not np.all(np.isfinite(off)):
        raise ShaperError(f"offset must be finite and of the trace's shape {e.shape}")
    lp = _MinMaxLp(E, off)
    hi = N - 1 - hold  # the latest settle the record can show
    ok, a_hi, _ = lp.solve(hi, band)
    if not ok:
        raise ShaperError(
            f"no positive shaper up to {t_max:g} s keeps the predicted error within "
            f"{band:g} m by {t[hi]:.4g} s (the record's end less {min_hold_s:g} s)"
        )
    lo = -1  # an index known infeasible (none yet: the bisection proves it)
    best = a_hi
    while hi - lo > 1:
        mid = (lo + hi) // 2
        ok, a, _ = lp.solve(max(mid, 0), band)
        if ok:
            hi, best = mid, a
        else:
            lo = mid
    keep = best > AMPLITUDE_FLOOR
    amps = best[keep] / math.fsum(best[keep].tolist())
    amps = amps.tolist()
    amps[-1] = 1.0 - math.fsum(amps[:-1])
    times = shifts[keep] * h
    t0 = times[0]
    shaper = Shaper(amps, (times - t0).tolist(), name=f"settle {band * 1e3:g} mm")
    # the first-order prediction of the kept impulses (shifted to t_1 = 0) plus the offset
    y = np.tensordot(np.array(amps), _shifted(e, shifts[keep] - shifts[keep][0]), axes=1)
    y = y + _shift_rows(off, -int(shifts[keep][0]))
    i_s = settle_index(y, band)
    un = settle_index(e, band)
    if i_s is None:  # cannot happen: dropping zeros and the shift keep feasibility
        raise ShaperError("the settle design lost its band after dropping zero amplitudes")
    return SettleDesign(
        shaper=shaper,
        band_m=band,
        settle_s=float(t[i_s]),
        peak_after_m=float(np.max(np.linalg.norm(y[i_s:], axis=1))),
        unshaped_settle_s=None if un is None else float(t[un]),
        grid_s=step * h,
        max_duration_s=t_max,
        lp_solves=lp.solves,
        predicted=y,
    )


@dataclass(frozen=True)
class PolishStep:
    """One round of ``polish_settle``: the design and what the co-simulation made of it.

    design : SettleDesign (its ``settle_s`` is the prediction of this round's model)
    simulated_settle_s : float or None, settle of the simulated trace into the band [s]
    max_model_error_m : float, largest |simulated - predicted| error over the trace [m]
    """

    design: SettleDesign
    simulated_settle_s: float | None
    max_model_error_m: float


def polish_settle(
    t: ArrayLike,
    p: ArrayLike,
    p_end: ArrayLike,
    band_m: float,
    simulate: Callable[[Shaper], ArrayLike],
    *,
    rounds: int = 3,
    min_hold_s: float = 0.25,
    **options: float,
) -> tuple[PolishStep, list[PolishStep]]:
    """Settle-optimal design checked and corrected on a simulation, round by round.

    Round 0 designs from the unshaped trace alone (``settle_optimal``); each round
    simulates its shaper, takes what superposition missed, delta = simulated error -
    first-order prediction of that shaper, and designs again with delta as the
    prediction's ``offset`` (a fixed-point iteration: delta changes little between nearby
    shapers). The round whose *simulated* settle is earliest wins.

    Parameters
    ----------
    t, p, p_end, band_m : as in ``settle_optimal``
    simulate : callable ``simulate(shaper) -> (N, d)`` TCP positions [m] of the shaped
        (delayed, not compressed) command on the times ``t``
    rounds : int >= 0, correction rounds after the first design
    min_hold_s : float, as in ``settle_optimal`` (and for the simulated settle)
    **options : ``grid_s``, ``max_duration_s`` for ``settle_optimal``

    Returns
    -------
    (best PolishStep, every PolishStep in order)
    """
    if int(rounds) != rounds or rounds < 0:
        raise ShaperError(f"rounds = {rounds!r}: it must be a whole number >= 0")
    t_arr, e, h = _trace(t, p, p_end)
    end = np.asarray(p_end, dtype=float).reshape(-1)
    hold = int(math.ceil(float(min_hold_s) / h - 1e-9))
    steps: list[PolishStep] = []
    offset = None
    for _ in range(int(rounds) + 1):
        d = settle_optimal(t_arr, p, p_end, band_m, min_hold_s=min_hold_s, offset=offset, **options)
        sim = np.asarray(simulate(d.shaper), dtype=float)
        if sim.shape != np.shape(p):
            raise ShaperError(f"simulate returned shape {sim.shape}, expected {np.shape(p)}")
        err = sim - end
        first_order = predicted_error(t_arr, p, p_end, d.shaper)
        i = settle_index(err, d.band_m)
        sim_settle = None if i is None or i > t_arr.size - 1 - hold else float(t_arr[i])
        steps.append(
            PolishStep(d, sim_settle, float(np.max(np.linalg.norm(err - d.predicted, axis=1))))
        )
        offset = err - first_order
    best = min(
        steps, key=lambda s: math.inf if s.simulated_settle_s is None else s.simulated_settle_s
    )
    return best, steps


@dataclass(frozen=True)
class ModalTrace:
    """A noise-free model of the unshaped move's TCP from identified modes.

    p : (N, d) modelled TCP positions [m] on the trace's times
    gains : (k, d) each mode's TCP gain [m per (m/s^2 of path acceleration) response]
    fit_rms_m : float, RMS of the measured free vibration the model leaves [m]
    """

    p: np.ndarray = field(repr=False)
    gains: np.ndarray
    fit_rms_m: float


def modal_trace(
    t: ArrayLike,
    p_cmd: ArrayLike,
    p_meas: ArrayLike,
    p_end: ArrayLike,
    t_end: float,
    modes: Sequence[tuple[float, float]],
) -> ModalTrace:
    """The unshaped TCP as the command plus identified modes excited by its acceleration.

    Each mode k (natural frequency f_k, damping zeta_k, from identification) is a
    base-excited oscillator r'' + 2 zeta w r' + w^2 r = -a(t), a the command's
    acceleration along its main direction (second differences of the commanded TCP
    projected on start -> end); the TCP is p = p_cmd + sum_k g_k r_k(t), and the gain
    vectors g_k are the least-squares fit of the measured free vibration (t >= t_end) to
    the modes' free responses: what the identification window shows, with the noise left
    out. The settle design can then work on ``ModalTrace.p`` (the issue's "from identified
    modes"); the model is first order in the plant as the design is.

    Parameters
    ----------
    t : (N,) uniform times [s]; p_cmd, p_meas : (N, d) commanded and measured TCP [m]
    p_end : (d,) commanded end [m]; t_end : float, the move's end [s]
    modes : sequence of (freq_hz > 0, zeta in [0, 1))

    Raises
    ------
    ShaperError
        Bad shapes, no modes, a bad mode, or no samples after t_end.
    """
    from scipy import signal

    t, d_cmd, h = _trace(t, p_cmd, p_end)
    _, e_meas, _ = _trace(t, p_meas, p_end)
    if e_meas.shape != d_cmd.shape:
        raise ShaperError(f"p_meas has shape {e_meas.shape}, p_cmd {d_cmd.shape}")
    modes = [(float(f), float(z)) for f, z in modes]
    if not modes:
        raise ShaperError("modal_trace needs at least one (freq_hz, zeta) mode")
    for f, z in modes:
        if not (math.isfinite(f) and f > 0 and 0.0 <= z < 1.0):
            raise ShaperError(f"mode ({f!r} Hz, zeta {z!r}): needs f > 0 and 0 <= zeta < 1")
    sel = t >= float(t_end) - 1e-12
    if np.count_nonzero(sel) < 8:
        raise ShaperError(f"t_end = {t_end!r} s leaves fewer than 8 samples of free vibration")
    u = d_cmd[-1] - d_cmd[0]
    norm = float(np.linalg.norm(u))
    if norm == 0.0:
        raise ShaperError("the commanded TCP does not move: no excitation to model")
    a = np.gradient(np.gradient(d_cmd @ (u / norm), h), h)
    cols = []
    for f, z in modes:
        w = 2.0 * math.pi * f
        sys = signal.StateSpace(
            [[0.0, 1.0], [-w * w, -2.0 * z * w]], [[0.0], [-1.0]], [[1.0, 0.0]], [[0.0]]
        )
        cols.append(signal.lsim(sys, a, t - t[0])[1])
    R = np.column_stack(cols)
    G, *_ = np.linalg.lstsq(R[sel], e_meas[sel] - d_cmd[sel], rcond=None)
    model = d_cmd + R @ G
    rms = float(np.sqrt(np.mean(np.sum((model[sel] - e_meas[sel]) ** 2, axis=1))))
    end = np.asarray(p_end, dtype=float).reshape(-1)
    return ModalTrace(p=model + end, gains=G, fit_rms_m=rms)
