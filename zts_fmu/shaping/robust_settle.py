"""Robust settle design from one measured move: the identified modes widened, one LP.

The measured move gives the unshaped error e(t) = p(t) - p_end of the nominal plant, and
identification gives its modes (frequency f, damping zeta; paper IV-A, eq. 14-16). A
plant whose mode has moved to (f', zeta') is modelled from the same trace: the TCP's
deflection from its command, d = p - p_cmd, is the command's excitation through the
mode's second-order dynamics (paper eq. 5: a damped oscillator per mode), so moving the
mode is the filter

    F(s) = (s^2 + 2 zeta w s + w^2) / (s^2 + 2 zeta' w' s + w'^2),   w = 2 pi f,

on d (static gain (w / w')^2: a stiffer joint deflects less), discretised by Tustin's
rule (scipy.signal.bilinear) and run causally from rest: p' = p_cmd + F(d). Every mode is
moved by the same factors (one stiffness and one damping scale for the arm). A stated
uncertainty (frequency and damping factors over ranges) sampled on a grid gives the
set of widened traces; one settle LP (zts_fmu.shaping.positive_lp) over the nominal trace
and the set finds the positive shaper that settles all of them earliest, then lets the
nominal trace settle earlier still with the set held ``nominal_slack_s`` behind. No
perturbed plant is simulated: the set is made from the one trace and its modes.

What the model leaves out (how the mode's shape and its coupling to other modes move
with the plant, and what superposition misses) shows up as the difference between the
prediction for a widened member and the plant it stands for; the band ``envelope`` keeps
the swings after the settle inside the band by a margin for it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.errors import ShaperError
from zts_fmu.shaping.positive_lp import PositiveSettleLp, settle_search
from zts_fmu.shaping.settle_design import (
    DEFAULT_GRID_S,
    DEFAULT_MAX_DURATION_S,
    END_AFTER_SETTLE_S,
    TRAILING_AMPLITUDE_FLOOR,
    _check_positive,
    _trace,
    candidate_shifts,
    end_rule,
    finish_design,
    settle_index,
)
from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "RobustSettleDesign",
    "robust_settle",
    "widened_trace",
    "uncertainty_grid",
    "DEFAULT_FREQUENCY_RANGE",
    "DEFAULT_DAMPING_RANGE",
    "DEFAULT_ENVELOPE",
    "DEFAULT_NOMINAL_SLACK_S",
]

DEFAULT_FREQUENCY_RANGE = (0.8, 1.2)
"""Factors on the identified frequencies the design holds for (the robustness grid's)."""
DEFAULT_DAMPING_RANGE = (0.5, 1.5)
"""Factors on the identified damping ratios (the robustness grid's)."""
DEFAULT_SAMPLES = (5, 3)
"""Points of the uncertainty grid (frequency, damping): finer than the 3 x 3 robustness
grid the design is checked on, so that it holds between its points too."""
DEFAULT_ENVELOPE = (0.05, 0.8)
"""The band falls to 80 % of itself over the 50 ms after the settle (positive_lp)."""
DEFAULT_MEMBER_BAND = 1.0
"""The band the widened members are held to, as a factor of the nominal trace's band."""
DEFAULT_NOMINAL_SLACK_S = 0.02
"""How much later than their common earliest settle the widened members may settle so
that the nominal trace settles earlier [s]. On the reference move the nominal settle
reaches its floor under the set from about 15 ms on (1.707 s predicted at 15, 20 and
25 ms; 1.709 s at 8 ms, 1.722 s with none)."""


def uncertainty_grid(
    frequency_range: Sequence[float], damping_range: Sequence[float], samples: Sequence[int]
) -> list[tuple[float, float]]:
    """The (frequency factor, damping factor) points of the stated uncertainty: evenly
    spaced over each range, both ends included; (1, 1) always among them.

    Raises
    ------
    ShaperError
        A range not (lo, hi) with 0 < lo <= 1 <= hi, or fewer than one sample.
    """
    axes = []
    for label, rng, n in (("frequency", frequency_range, samples[0]),
                          ("damping", damping_range, samples[1])):  # fmt: skip
        lo, hi = (float(x) for x in rng)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= 1.0 <= hi):
            raise ShaperError(
                f"{label} range = {list(rng)!r}: it must be [lo, hi] with 0 < lo <= 1 <= hi"
            )
        if int(n) != n or n < 1:
            raise ShaperError(f"{label} samples = {n!r}: it must be a whole number >= 1")
        vals = np.linspace(lo, hi, int(n)) if n > 1 else np.array([1.0])
        vals[np.abs(vals - 1.0) < 1e-12] = 1.0  # the nominal exactly, not beside it
        axes.append(sorted({*(float(v) for v in vals), 1.0}))
    return [(f, z) for f in axes[0] for z in axes[1]]


def widened_trace(
    t: ArrayLike,
    p: ArrayLike,
    p_cmd: ArrayLike,
    modes: Sequence[tuple[float, float]],
    frequency_factor: float,
    damping_factor: float,
) -> np.ndarray:
    """The measured trace as it would be with every mode moved to (f x frequency_factor,
    zeta x damping_factor): p_cmd + F(p - p_cmd), F the module's filter per mode.

    Parameters
    ----------
    t : (N,) uniform times [s]; p, p_cmd : (N, d) measured and commanded TCP [m]
    modes : sequence of (freq_hz > 0, zeta in [0, 1)) identified modes
    frequency_factor, damping_factor : float > 0

    Returns
    -------
    (N, d) array [m]
    """
    from scipy import signal

    t_arr, d, h = _trace(t, p, np.zeros(np.shape(p)[1]))
    cmd = np.asarray(p_cmd, dtype=float)
    if cmd.shape != d.shape:
        raise ShaperError(f"p_cmd has shape {cmd.shape}, the trace {d.shape}")
    fs = _check_positive("frequency_factor", frequency_factor)
    ds = _check_positive("damping_factor", damping_factor)
    defl = d - cmd
    rest = defl[0].copy()
    y = defl - rest
    for f, z in modes:
        if not (math.isfinite(f) and f > 0 and math.isfinite(z) and 0.0 <= z < 1.0):
            raise ShaperError(f"mode ({f!r} Hz, zeta {z!r}): needs f > 0 and 0 <= zeta < 1")
        w, w1, z1 = 2 * math.pi * f, 2 * math.pi * f * fs, min(z * ds, 0.99)
        b, a = signal.bilinear([1.0, 2 * z * w, w * w], [1.0, 2 * z1 * w1, w1 * w1], 1.0 / h)
        y = signal.lfilter(b, a, y, axis=0)
    return np.asarray(cmd + y + rest)


@dataclass(frozen=True)
class RobustSettleDesign:
    """The robust settle shaper for one measured move and a stated uncertainty.

    Attributes
    ----------
    shaper : Shaper, positive amplitudes summing to 1 on the candidate grid
    band_m : float, the band it was made for [m]
    settle_s : float, predicted settle of the measured (nominal) trace [s]
    set_settle_s : float, predicted settle every member of the set keeps [s]
    member_settle_s : list of float or None, each member's predicted settle [s]
    members : list of (frequency factor, damping factor), the uncertainty grid
    modes : list of (freq_hz, zeta), the identified modes widened
    frequency_range, damping_range : the stated uncertainty (factors)
    envelope : (s, factor) the band's envelope after the settle
    lp_solves : int
    predicted : (N, d) the first-order error of the nominal trace, shaped
    command_end_s : float or None, the shaped command's end [s] (with the move end)
    """

    shaper: Shaper
    band_m: float
    settle_s: float
    set_settle_s: float
    member_settle_s: list[float | None]
    members: list[tuple[float, float]]
    modes: list[tuple[float, float]]
    frequency_range: tuple[float, float]
    damping_range: tuple[float, float]
    envelope: tuple[float, float] | None
    lp_solves: int
    predicted: np.ndarray = field(repr=False)
    command_end_s: float | None = None

    def to_dict(self) -> dict:
        """JSON-ready: the shaper's keys, the set and the predicted settles [s]."""
        d = self.shaper.to_dict()
        d.update(
            kind="settle_robust",
            band_m=self.band_m,
            predicted_settle_s=self.settle_s,
            predicted_set_settle_s=self.set_settle_s,
            predicted_member_settle_s=self.member_settle_s,
            members=[list(m) for m in self.members],
            modes=[{"freq_hz": f, "zeta": z} for f, z in self.modes],
            frequency_range=list(self.frequency_range),
            damping_range=list(self.damping_range),
            envelope=None if self.envelope is None else list(self.envelope),
            lp_solves=self.lp_solves,
            impulses=self.shaper.n,
            last_amplitude=float(self.shaper.amplitudes[-1]),
            command_end_s=self.command_end_s,
        )
        return d


def robust_settle(
    t: ArrayLike,
    p: ArrayLike,
    p_cmd: ArrayLike,
    p_end: ArrayLike,
    band_m: float,
    modes: Sequence[tuple[float, float]],
    *,
    frequency_range: Sequence[float] = DEFAULT_FREQUENCY_RANGE,
    damping_range: Sequence[float] = DEFAULT_DAMPING_RANGE,
    samples: Sequence[int] = DEFAULT_SAMPLES,
    envelope: tuple[float, float] | None = DEFAULT_ENVELOPE,
    nominal_slack_s: float = DEFAULT_NOMINAL_SLACK_S,
    member_band: float = DEFAULT_MEMBER_BAND,
    grid_s: float = DEFAULT_GRID_S,
    max_duration_s: float = DEFAULT_MAX_DURATION_S,
    min_hold_s: float = 0.25,
    move_end_s: float | None = None,
    end_after_settle_s: float | None = END_AFTER_SETTLE_S,
    trailing_floor: float = TRAILING_AMPLITUDE_FLOOR,
) -> RobustSettleDesign:
    """The positive shaper that settles the measured trace and every widened one (module doc).

    Parameters
    ----------
    t : (N,) uniform times [s]; p : (N, d) measured TCP of the unshaped trial move
        (denoised) [m]; p_cmd : (N, d) its commanded TCP [m]; p_end : (d,) [m]
    band_m : float > 0, the band [m]
    modes : the identified modes (freq_hz, zeta) to widen (distinct modes: one mode seen
        through several joints is one mode)
    frequency_range, damping_range : (lo, hi) factors, 0 < lo <= 1 <= hi
    samples : (n_frequency, n_damping) points of the uncertainty grid
    envelope : (duration [s], factor) of the band after the settle, or None
    nominal_slack_s : float >= 0, see DEFAULT_NOMINAL_SLACK_S
    grid_s, max_duration_s, min_hold_s, move_end_s, end_after_settle_s, trailing_floor :
        as in zts_fmu.shaping.settle_design.settle_optimal (the end rule holds for the
        nominal settle)

    Returns
    -------
    RobustSettleDesign

    Raises
    ------
    ShaperError
        Bad input, no mode, or no shaper on the grid that settles the whole set.
    """
    band = _check_positive("band_m", band_m)
    t_arr, e, h = _trace(t, p, p_end)
    if not modes:
        raise ShaperError("robust_settle needs at least one identified (freq_hz, zeta) mode")
    slack = float(nominal_slack_s)
    if not (math.isfinite(slack) and slack >= 0):
        raise ShaperError(f"nominal_slack_s = {nominal_slack_s!r}: it must be >= 0")
    member_band = float(member_band)
    if not (math.isfinite(member_band) and member_band > 0):
        raise ShaperError(f"member_band = {member_band!r}: it must be > 0")
    members = [m for m in uncertainty_grid(frequency_range, damping_range, samples) if m != (1, 1)]
    end = np.asarray(p_end, dtype=float).reshape(-1)
    errors = [e] + [widened_trace(t_arr, p, p_cmd, modes, f, z) - end for f, z in members]
    shifts, step = candidate_shifts(h, grid_s, max_duration_s)
    hold = int(math.ceil(float(min_hold_s) / h - 1e-9))
    hi = t_arr.size - 1 - hold
    if shifts[-1] + hold + 1 >= t_arr.size:
        raise ShaperError(f"the trace of {t_arr.size} samples is too short for the grid")
    scales = [1.0] + [member_band] * len(members)
    lp = PositiveSettleLp(errors, shifts, h, scales=scales, envelope=envelope)
    kmax_of = end_rule(t_arr, shifts, move_end_s, end_after_settle_s)
    together = settle_search(lp, band, -1, hi, lambda n: [max(n, 0)] * len(errors), kmax_of,
                             float(trailing_floor))  # fmt: skip
    n_set = min(hi, together.settle + int(round(slack / h)))
    found = settle_search(
        lp, band, -1, n_set, lambda n: [max(n, 0)] + [n_set] * len(members), kmax_of,
        float(trailing_floor),
    )  # fmt: skip
    shaper, y, i_s = finish_design(t_arr, e, shifts, found.amplitudes, None, band,
                                   f"settle robust {band * 1e3:g} mm")  # fmt: skip
    settles: list[float | None] = []
    for j in range(1, len(errors)):
        ij = settle_index(_shaped(errors[j], shaper, h), band)
        settles.append(None if ij is None else float(t_arr[ij]))
    return RobustSettleDesign(
        shaper=shaper,
        band_m=band,
        settle_s=float(t_arr[i_s]),
        set_settle_s=float(t_arr[n_set]),
        member_settle_s=settles,
        members=members,
        modes=[(float(f), float(z)) for f, z in modes],
        frequency_range=(float(frequency_range[0]), float(frequency_range[1])),
        damping_range=(float(damping_range[0]), float(damping_range[1])),
        envelope=None if envelope is None else (float(envelope[0]), float(envelope[1])),
        lp_solves=lp.solves,
        predicted=y,
        command_end_s=None if move_end_s is None else float(move_end_s) + shaper.duration,
    )


def _shaped(e: np.ndarray, shaper: Shaper, h: float) -> np.ndarray:
    n = e.shape[0]
    y = np.zeros_like(e)
    for a, t_i in zip(shaper.amplitudes, shaper.times, strict=True):
        y += a * e[np.maximum(np.arange(n) - int(round(t_i / h)), 0)]
    return y
