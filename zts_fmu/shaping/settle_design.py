"""Settle-optimal positive shaper from one measured move: a sequence of linear programs.

To first order (superposition) the TCP error of a move whose command is shaped by
impulses A_i at t_i is the unshaped move's error shifted by t_i and weighted by A_i:
y(t) = sum_i A_i e(t - t_i), e = p - p_end, resting at its start value before the move
(paper eq. 12 applied to the response instead of the command). Over a fine grid of
candidate times t_i = i d, 0 <= t_i <= t_max, the positive shaper (A_i >= 0, sum A_i = 1)
that keeps |y(t)| within a band from the earliest time on is found by bisection on that
settle time, each step a linear program (zts_fmu.shaping.positive_lp, solved by scipy's
HiGHS): the earliest t_s with r*(t_s) <= band is the settle-optimal design, to one
sample. Among the shapers that settle as early the shortest is taken, and its last
impulse is at least TRAILING_AMPLITUDE_FLOOR; given the unshaped move's end, the shaped
command ends at most END_AFTER_SETTLE_S after the predicted settle.

The design sees only the trace it is given: the tracker's measured trace of a trial
move (``denoise_trace`` takes its white noise out first), never the plant. A rigid-body
nonlinearity, limits or noise in the trace show up as the difference between the
prediction here and a further trial move of the designed command (``polish_settle``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.checks import finite_positive
from zts_fmu.errors import ShaperError
from zts_fmu.shaping.positive_lp import PositiveSettleLp, settle_search
from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "SettleDesign",
    "settle_optimal",
    "predicted_error",
    "settle_index",
    "polish_settle",
    "denoise_trace",
    "modal_trace",
    "ModalTrace",
    "PolishStep",
    "candidate_shifts",
    "DEFAULT_GRID_S",
    "DEFAULT_MAX_DURATION_S",
    "AMPLITUDE_FLOOR",
    "TRAILING_AMPLITUDE_FLOOR",
    "END_AFTER_SETTLE_S",
    "DENOISE_CUTOFF_HZ",
]

DEFAULT_GRID_S = 0.002
"""Candidate impulse spacing [s] (the issue's measurement: a 2 ms grid)."""
DEFAULT_MAX_DURATION_S = 0.45
"""Longest shaper considered [s] (more than one period of a 2.5 Hz mode)."""
AMPLITUDE_FLOOR = 1e-9
"""LP amplitudes below this are dropped (vertex solutions put exact zeros there)."""
TRAILING_AMPLITUDE_FLOOR = 0.01
"""The last impulse of a settle design is at least this (1 % of the move): a smaller one
would hold the command's end back for a hundredth of the move's vibration."""
END_AFTER_SETTLE_S = 0.15
"""A settle design's command ends at most this long after its predicted settle [s] (a
program that starts its next move at the command's end does not wait for a tail)."""
DENOISE_CUTOFF_HZ = 20.0
"""Cut-off of the zero-phase low-pass that takes a tracker's white noise out of a trace
[Hz]: twice the highest mode of the arm (10.5 Hz); it moves a noise-free trace of the
reference move by 2e-6 m and leaves 4e-6 m RMS of 2e-5 m white noise."""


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
    command_end_s : float or None, the shaped command's end (the unshaped move's end plus
        t_n) in the trace's time [s], when the move end was given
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
    command_end_s: float | None = None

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
            last_amplitude=float(self.shaper.amplitudes[-1]),
            command_end_s=self.command_end_s,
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


def denoise_trace(t: ArrayLike, p: ArrayLike, cutoff_hz: float = DENOISE_CUTOFF_HZ) -> np.ndarray:
    """A measured trace with its white noise filtered out: zero-phase 4th-order
    Butterworth low-pass at ``cutoff_hz`` (scipy.signal.sosfiltfilt), column by column.

    Parameters
    ----------
    t : (N,) uniform times [s]; p : (N, d) or (N,) measured positions [m]
    cutoff_hz : float > 0, below the Nyquist frequency [Hz]

    Returns
    -------
    array of p's shape [m]
    """
    from scipy import signal

    t_arr = np.asarray(t, dtype=float).reshape(-1)
    t_arr, _, h = _trace(t_arr, p, np.zeros(np.asarray(p).reshape(t_arr.size, -1).shape[1]))
    fc = _check_positive("cutoff_hz", cutoff_hz)
    if not fc < 0.5 / h:
        raise ShaperError(f"cutoff_hz = {cutoff_hz!r}: it must be below the Nyquist {0.5 / h:g} Hz")
    if t_arr.size < 60:
        raise ShaperError(f"a trace of {t_arr.size} samples is too short to filter")
    sos = signal.butter(4, fc, fs=1.0 / h, output="sos")
    return np.asarray(signal.sosfiltfilt(sos, np.asarray(p, dtype=float), axis=0))


def candidate_shifts(h: float, grid_s: float, max_duration_s: float) -> tuple[np.ndarray, int]:
    """(shifts in samples (K,), samples per grid step) of the candidate impulse grid."""
    step = max(1, int(round(_check_positive("grid_s", grid_s) / h)))
    t_max = _check_positive("max_duration_s", max_duration_s)
    k = int(math.floor(t_max / (step * h) + 1e-9)) + 1
    return np.arange(k) * step, step


def end_rule(
    t: np.ndarray, shifts: np.ndarray, move_end_s: float | None, end_after_s: float | None
) -> Callable[[int], int]:
    """kmax_of(n): the candidate columns a design settling at sample n may use, so that
    its command (the unshaped move's end plus t_n) ends at most ``end_after_s`` after
    t[n]; every column when the move end or the rule is None."""
    if move_end_s is None or end_after_s is None:
        return lambda n: int(shifts.size)
    h = float(t[1] - t[0])
    latest = (np.asarray(t) + float(end_after_s) - float(move_end_s)) / h  # t_n [samples]

    def kmax_of(n: int) -> int:
        return int(np.searchsorted(shifts, latest[n] + 1e-9, side="right"))

    return kmax_of


def finish_design(
    t: np.ndarray,
    e: np.ndarray,
    shifts: np.ndarray,
    a: np.ndarray,
    offset: np.ndarray | None,
    band: float,
    name: str,
) -> tuple[Shaper, np.ndarray, int]:
    """The shaper of LP amplitudes ``a`` on ``shifts`` (zeros dropped, t_1 moved to 0),
    its first-order prediction on the trace (offset included) and its settle index."""
    h = float(t[1] - t[0])
    keep = a > AMPLITUDE_FLOOR
    amps = (a[keep] / math.fsum(a[keep].tolist())).tolist()
    amps[-1] = 1.0 - math.fsum(amps[:-1])
    kept = shifts[: a.size][keep]
    shaper = Shaper(amps, ((kept - kept[0]) * h).tolist(), name=name)
    y = np.tensordot(np.array(amps), _shifted(e, kept - kept[0]), axes=1)
    if offset is not None:
        y = y + _shift_rows(offset, -int(kept[0]))
    i_s = settle_index(y, band)
    if i_s is None:  # cannot happen: dropping zeros and the shift keep feasibility
        raise ShaperError("the settle design lost its band after dropping zero amplitudes")
    return shaper, y, i_s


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
    move_end_s: float | None = None,
    end_after_settle_s: float | None = END_AFTER_SETTLE_S,
    trailing_floor: float = TRAILING_AMPLITUDE_FLOOR,
) -> SettleDesign:
    """The positive shaper with the earliest predicted settle into ``band_m`` (module doc).

    Parameters
    ----------
    t : (N,) uniform times [s] of the unshaped move's trace, starting at rest before or
        at the move start (the error rests at its first value before t[0])
    p : (N, d) TCP positions of the unshaped move [m]: a measured trace (denoised,
        ``denoise_trace``; what noise is left enters as a disturbance the band holds)
    p_end : (d,) commanded end position [m]
    band_m : float > 0, settle band |p - p_end| < band_m [m]
    grid_s : float > 0, candidate impulse spacing [s], rounded to whole samples
    max_duration_s : float > 0, the longest shaper t_n considered [s]
    min_hold_s : float >= 0, record that must stay inside the band after the settle [s]
    offset : (N, d) array or None, a correction added to the first-order prediction [m]
        (``polish_settle`` passes what a trial move showed superposition misses)
    move_end_s : float or None, the unshaped move's end in the trace's time [s]: with it
        the shaped command ends at most ``end_after_settle_s`` after the settle
    end_after_settle_s : float >= 0 or None (no end rule) [s]
    trailing_floor : float in [0, 0.5], the least amplitude of the last impulse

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
    shifts, step = candidate_shifts(h, grid_s, max_duration_s)
    t_max = float(max_duration_s)
    hold = int(math.ceil(float(min_hold_s) / h - 1e-9))
    N = t.size
    if shifts[-1] + hold + 1 >= N:
        raise ShaperError(
            f"the trace of {N} samples is too short for shifts up to {t_max:g} s and a "
            f"{min_hold_s:g} s hold"
        )
    if not 0.0 <= float(trailing_floor) <= 0.5:
        raise ShaperError(f"trailing_floor = {trailing_floor!r}: it must be in [0, 0.5]")
    off = np.zeros_like(e) if offset is None else np.asarray(offset, dtype=float)
    if off.shape != e.shape or not np.all(np.isfinite(off)):
        raise ShaperError(f"offset must be finite and of the trace's shape {e.shape}")
    lp = PositiveSettleLp([e], shifts, h, offsets=[off])
    hi = N - 1 - hold  # the latest settle the record can show
    kmax_of = end_rule(t, shifts, move_end_s, end_after_settle_s)
    try:
        found = settle_search(lp, band, -1, hi, lambda n: [max(n, 0)], kmax_of,
                              float(trailing_floor))  # fmt: skip
    except ShaperError:
        raise ShaperError(
            f"no positive shaper up to {t_max:g} s keeps the predicted error within "
            f"{band:g} m by {t[hi]:.4g} s (the record's end less {min_hold_s:g} s)"
            + ("" if move_end_s is None else f" with its command ending at most "
               f"{end_after_settle_s} s after the settle")
        ) from None
    shaper, y, i_s = finish_design(t, e, shifts, found.amplitudes, off, band,
                                   f"settle {band * 1e3:g} mm")  # fmt: skip
    un = settle_index(e, band)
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
        command_end_s=None if move_end_s is None else float(move_end_s) + shaper.duration,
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
    **options: float | None,
) -> tuple[PolishStep, list[PolishStep]]:
    """Settle-optimal design checked and corrected on trial moves, round by round.

    Round 0 designs from the unshaped trace alone (``settle_optimal``); each round
    measures a trial move of its shaper, takes what superposition missed, delta = trial
    error - first-order prediction of that shaper, and designs again with delta as the
    prediction's ``offset`` (a fixed-point iteration: delta changes little between nearby
    shapers). The round whose trial move settles earliest wins (the shorter shaper among
    equally early ones).

    Parameters
    ----------
    t, p, p_end, band_m : as in ``settle_optimal``
    simulate : callable ``simulate(shaper) -> (N, d)`` TCP positions [m] of a trial move
        of the shaped (delayed, not compressed) command on the times ``t``: a measured
        trace (denoised, as ``p`` is), each trial its own measurement
    rounds : int >= 0, correction rounds after the first design (trial moves: rounds + 1)
    min_hold_s : float, as in ``settle_optimal`` (and for the trial's settle)
    **options : ``grid_s``, ``max_duration_s``, ``move_end_s``, ``end_after_settle_s``,
        ``trailing_floor`` for ``settle_optimal``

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
        d = settle_optimal(t_arr, p, p_end, band_m, min_hold_s=min_hold_s, offset=offset,
                           **options)  # type: ignore[arg-type]  # fmt: skip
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
        steps,
        key=lambda s: (
            math.inf if s.simulated_settle_s is None else s.simulated_settle_s,
            s.design.shaper.duration,
        ),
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
