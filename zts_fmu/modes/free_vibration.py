"""One joint's mode from its free-vibration velocity (paper eq. 14-16): the Mode value, the
eq. 16 model of a second-order system's free vibration, and its fit to a trace (a rough
frequency from an FFT, then least squares for frequency and damping, with an uncertainty
from the fit's Jacobian).

:func:`fit_free_vibration` runs in stages: the trace is checked and cut to where the
vibration has not yet sunk into the noise, the FFT peak is found (:func:`_fft_peak`), the
eq. 16 model is fitted from a start on a damping grid (:func:`_fit_eq16`), and the fit is
judged against the rules that reject it (:func:`_judged`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.errors import ZtsError

__all__ = [
    "IdentificationError",
    "Mode",
    "free_vibration_velocity",
    "fit_free_vibration",
    "MIN_SAMPLES",
    "MAX_ZETA",
    "FFT_AGREEMENT",
]

MIN_SAMPLES = 64  # below this an FFT cannot separate a few-Hz mode from the record length
MAX_ZETA = 0.3
"""Largest damping ratio accepted as a mode: above it the response is no resonance a shaper
targets (one period decays to below 15 %), and the eq. 16 fit of such a short ring is
ill-posed against drift and noise."""
FFT_AGREEMENT = 0.15
"""A fit farther than max(this fraction of the FFT peak's frequency, two FFT bins 2 / window)
from the FFT peak contradicts it and is rejected."""


class IdentificationError(ZtsError, ValueError):
    """A trace cannot be identified: too short, non-uniform, non-finite or mis-shaped."""


_T = TypeVar("_T")


def known(value: _T | None) -> _T:
    """A found mode's value (freq_hz, zeta, c1_c2 are None only where no mode was found)."""
    assert value is not None
    return value


@dataclass(frozen=True)
class Mode:
    """One joint's identified mode, or an explicit "no mode found".

    joint : int >= 1, joint number
    freq_hz : float [Hz] or None when no mode was found
    zeta : float [1] or None
    freq_std_hz, zeta_std : one-sigma uncertainty from the fit (None without a mode)
    fft_freq_hz : the rough FFT frequency [Hz] or None
    amplitude : peak joint speed of the fitted vibration at the window start [rad/s]
    reason : why no mode was found ("" when found)
    fit_r2 : fraction of the window's variance the fitted vibration explains [1]
    c1_c2 : the fitted C1, C2 of eq. 15 [rad], for drawing the fit
    mirrors : the joint whose eq. 13 velocity this joint's merely copies (then no mode is
        reported: the joint is not identifiable), or None
    """

    joint: int
    freq_hz: float | None
    zeta: float | None
    freq_std_hz: float | None = None
    zeta_std: float | None = None
    fft_freq_hz: float | None = None
    amplitude: float = 0.0
    reason: str = ""
    fit_r2: float | None = None
    c1_c2: tuple[float, float] | None = None  # eq. 15 coefficients of the fit [rad]
    mirrors: int | None = None

    @property
    def found(self) -> bool:
        return self.freq_hz is not None

    def as_json(self) -> dict[str, Any]:
        """The command line's mode object: joint, freq_hz, zeta, freq_std_hz (+ details)."""
        d = asdict(self)
        d.pop("c1_c2")
        if not self.found:
            d["no_mode_found"] = True
        return d


def free_vibration_velocity(
    t: ArrayLike, w0: float, zeta: float, c1: float, c2: float
) -> np.ndarray:
    """Velocity of the free vibration of a second-order system (paper eq. 14-16).

    eta(t) = exp(-D w0 t) (C1 cos(wd t) + C2 sin(wd t)), wd = w0 sqrt(1 - D^2) (eq. 14);
    returns d eta / dt (eq. 16).

    Parameters
    ----------
    t : array [s]
    w0 : float > 0, natural frequency [rad/s]
    zeta : float in [0, 1), damping ratio D
    c1, c2 : float, eq. 15 coefficients [unit of eta]
    """
    t = np.asarray(t, dtype=float)
    wd = w0 * math.sqrt(1.0 - zeta * zeta)
    e = np.exp(-zeta * w0 * t)
    c, s = np.cos(wd * t), np.sin(wd * t)
    # paper eq. 16
    return -zeta * w0 * e * (c1 * c + c2 * s) + wd * e * (c2 * c - c1 * s)


def _free_vibration_basis(t: np.ndarray, w0: float, zeta: float) -> np.ndarray:
    """(m, 2): eq. 16 with (C1, C2) = (1, 0) and (0, 1), one exp, cos and sin for both.

    The same numbers as two :func:`free_vibration_velocity` calls (up to the sign of zero).
    """
    wd = w0 * math.sqrt(1.0 - zeta * zeta)
    e = np.exp(-zeta * w0 * t)
    c, s = np.cos(wd * t), np.sin(wd * t)
    a, b = -zeta * w0 * e, wd * e
    return np.column_stack([a * c - b * s, a * s + b * c])


def check_time(t: ArrayLike) -> tuple[np.ndarray, float]:
    """The sample times of a trace and their step [s]: at least MIN_SAMPLES, finite, uniform."""
    t = np.asarray(t, dtype=float).reshape(-1)
    if t.size < MIN_SAMPLES:
        raise IdentificationError(f"trace has {t.size} samples; at least {MIN_SAMPLES} are needed")
    if not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise IdentificationError(f"time has a non-finite value {t[i]!r} at sample {i}")
    dt = np.diff(t)
    h = float(np.median(dt))
    if not h > 0 or np.any(np.abs(dt - h) > 1e-3 * h):
        i = int(np.argmax(np.abs(dt - h)))
        raise IdentificationError(
            f"samples must be uniform in time (median step {h!r} s): step {i} is {dt[i]!r} s"
        )
    return t, h


def fit_free_vibration(
    t: ArrayLike,
    v: ArrayLike,
    *,
    joint: int = 1,
    f_min_hz: float = 1.0,
    f_max_hz: float = 30.0,
    min_snr: float = 3.0,
    min_r2: float = 0.5,
    max_zeta: float = MAX_ZETA,
) -> Mode:
    """Frequency and damping of a free-vibration velocity trace (FFT, then eq. 16 fit).

    The FFT peak (Hann window, zero-padded 8x) between ``f_min_hz`` and ``f_max_hz`` is the
    rough frequency; a damping grid with C1, C2 by linear least squares picks the start;
    scipy.optimize.least_squares then fits w0, D, C1, C2 of eq. 16 to the trace. The
    one-sigma uncertainty is sqrt(diag((J^T J)^-1)) s^2 from the fit's Jacobian, s^2 the
    residual variance inflated by the residuals' correlation (1 + 2 sum of their
    autocorrelation), since smoothed velocity noise is not white.

    Returns a Mode with ``freq_hz=None`` and a reason when the trace is flat, has no
    spectral peak ``min_snr`` times above the median of the band, the fitted vibration
    explains less than ``min_r2`` of the trace's variance (noise, or a motion that is no
    free vibration), the fit's frequency sits at the band edge, contradicts the FFT peak
    (farther than max(0.15 f_fft, 2 / window) from the peak of both the Hann-windowed and
    the end-tapered spectrum), has a damping above
    ``max_zeta`` (MAX_ZETA = 0.3), or its uncertainty exceeds a quarter of it: never a
    made-up number.

    Parameters
    ----------
    t : (m,) times [s], uniform, m >= MIN_SAMPLES
    v : (m,) velocity [any unit/s]
    joint : int, the joint number reported

    Raises
    ------
    IdentificationError
        Short, non-uniform or non-finite input (naming the bad sample).
    """
    t, h = check_time(t)
    v = np.asarray(v, dtype=float).reshape(-1)
    if v.size != t.size:
        raise IdentificationError(f"velocity has {v.size} samples, time has {t.size}")
    bad = np.flatnonzero(~np.isfinite(v))
    if bad.size:
        raise IdentificationError(
            f"joint {joint} velocity has a non-finite value {v[bad[0]]!r} at sample {bad[0]}"
        )
    if not (0 < f_min_hz < f_max_hz):
        raise IdentificationError(
            f"band must satisfy 0 < f_min < f_max, got {f_min_hz}, {f_max_hz}"
        )
    tt = t - t[0]
    duration = tt[-1]
    if duration * f_min_hz < 1.0:
        raise IdentificationError(
            f"trace of {duration:.3g} s is shorter than one period at f_min {f_min_hz} Hz"
        )
    scale = float(np.max(np.abs(v)))
    if scale == 0.0 or np.ptp(v) <= 1e-12 * scale:
        return Mode(joint, None, None, reason="flat trace: no vibration")
    y = v / scale
    # a strongly damped vibration dies out early: past where it sinks into the noise the
    # window adds only noise, which flattens the FFT peak and weakens the fit
    keep = _vibration_extent(y, h, f_min_hz)
    y, tt = y[:keep], tt[:keep]
    peak = _fft_peak(y, h, f_min_hz, f_max_hz)
    if peak.snr < min_snr:
        return Mode(
            joint,
            None,
            None,
            fft_freq_hz=peak.f_fft,
            reason=f"no spectral peak: peak/median {peak.snr:.1f} < {min_snr}",
        )
    f_hi = min(f_max_hz, 0.45 / h)  # the band's top, below the Nyquist rate
    fit = _fit_eq16(tt, y, h, peak.f_fft, f_min_hz, f_hi)
    return _judged(fit, peak, y, tt, scale, joint, f_min_hz, f_hi, min_r2, max_zeta)


@dataclass(frozen=True)
class _FftPeak:
    """The rough frequency: the peak of the Hann-windowed spectrum (zero-padded 8x) in the
    band, and the peak's height over the band's median."""

    freqs: np.ndarray  # [Hz]
    band: np.ndarray  # bool, freqs inside [f_min, f_hi]
    nfft: int
    f_fft: float  # [Hz]
    snr: float

    def end_tapered(self, y: np.ndarray) -> float:
        """The peak [Hz] of the spectrum with only the end tapered (the falling half of a
        Hann window), which keeps a strongly damped ring's start."""
        end_taper = np.hanning(2 * y.size)[y.size :]
        spec_end = np.abs(np.fft.rfft((y - y.mean()) * end_taper, self.nfft))
        return float(self.freqs[int(np.argmax(np.where(self.band, spec_end, -1.0)))])


def _fft_peak(y: np.ndarray, h: float, f_min_hz: float, f_max_hz: float) -> _FftPeak:
    """The FFT peak of ``y`` (sampled at step ``h``) between f_min and f_max [Hz], the
    band cut below the Nyquist rate (0.45 / h)."""
    nfft = 8 * (1 << int(math.ceil(math.log2(y.size))))
    spec = np.abs(np.fft.rfft((y - y.mean()) * np.hanning(y.size), nfft))
    freqs = np.fft.rfftfreq(nfft, h)
    band = (freqs >= f_min_hz) & (freqs <= min(f_max_hz, 0.45 / h))
    if not band.any():
        raise IdentificationError(f"band {f_min_hz}-{f_max_hz} Hz is above the Nyquist rate")
    k = int(np.argmax(np.where(band, spec, -1.0)))
    snr = spec[k] / (np.median(spec[band]) + 1e-300)
    return _FftPeak(freqs, band, nfft, float(freqs[k]), snr)


@dataclass(frozen=True)
class _Eq16Fit:
    """The least-squares fit of eq. 16 to a scaled trace: w0 [rad/s], D, C1, C2 (of the
    scaled trace), their one-sigma uncertainties ``std`` and the variance explained."""

    w0: float
    zeta: float
    c1: float
    c2: float
    std: np.ndarray  # (4,) one-sigma of w0, D, C1, C2
    r2: float


def _linear_c(tt: np.ndarray, y: np.ndarray, w0: float, z: float) -> tuple[np.ndarray, float]:
    # for fixed w0, D the model is linear in C1, C2 (variable projection start)
    basis = _free_vibration_basis(tt, w0, z)
    c, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return c, float(np.sum((basis @ c - y) ** 2))


def _fit_eq16(
    tt: np.ndarray, y: np.ndarray, h: float, f_fft: float, f_min_hz: float, f_hi: float
) -> _Eq16Fit:
    """Fit w0, D, C1, C2 of eq. 16 from the FFT frequency and the best damping of a grid
    (C1, C2 by linear least squares there) with scipy.optimize.least_squares."""
    from scipy.optimize import least_squares

    w_fft = 2 * math.pi * f_fft
    zetas = np.geomspace(0.005, 0.6, 40)
    costs = [_linear_c(tt, y, w_fft, z)[1] for z in zetas]
    z0 = float(zetas[int(np.argmin(costs))])
    c0, _ = _linear_c(tt, y, w_fft, z0)

    def resid(x: np.ndarray) -> np.ndarray:
        return free_vibration_velocity(tt, x[0], x[1], x[2], x[3]) - y

    w_lo, w_hi = 2 * math.pi * f_min_hz, 2 * math.pi * f_hi
    x0 = [min(max(w_fft, w_lo * 1.0001), w_hi * 0.9999), z0, c0[0], c0[1]]
    sol = least_squares(
        resid,
        x0,
        bounds=([w_lo, 1e-4, -np.inf, -np.inf], [w_hi, 0.95, np.inf, np.inf]),
        x_scale=[w_fft, 0.05, 1.0, 1.0],
        xtol=1e-12,
        ftol=1e-12,
    )
    w0, zeta, c1, c2 = (float(x) for x in sol.x)
    r = sol.fun
    r2 = 1.0 - float(r @ r) / (float(np.sum((y - y.mean()) ** 2)) or 1.0)
    return _Eq16Fit(w0, zeta, c1, c2, _fit_std(r, sol.jac, h), r2)


def _fit_std(r: np.ndarray, jac: np.ndarray, h: float) -> np.ndarray:
    """sqrt(diag((J^T J)^-1) s^2) of a least-squares fit, s^2 the residual variance
    inflated by the residuals' correlation (1 + 2 sum of their autocorrelation up to its
    first sign change): smoothed velocity noise is not white."""
    dof = max(r.size - 4, 1)
    s2 = float(r @ r) / dof
    # effective sample size: smoothed noise is correlated over the filter's length
    rc = r - r.mean()
    denom = float(rc @ rc) or 1.0
    max_lag = min(r.size // 4, int(0.1 / h) + 1)
    rho = np.array([rc[:-lag] @ rc[lag:] / denom for lag in range(1, max_lag)])
    inflation = max(1.0, 1.0 + 2.0 * float(np.sum(rho[: _first_negative(rho)])))
    try:
        cov = np.linalg.inv(jac.T @ jac) * s2 * inflation
        return np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        return np.full(4, np.inf)


def _judged(
    fit: _Eq16Fit,
    peak: _FftPeak,
    y: np.ndarray,
    tt: np.ndarray,
    scale: float,
    joint: int,
    f_min_hz: float,
    f_hi: float,
    min_r2: float,
    max_zeta: float,
) -> Mode:
    """The fit as a Mode, or a Mode with the reason that rejects it (in this order: it
    explains too little, sits at the band edge, contradicts the FFT peak, is overdamped,
    is too uncertain)."""
    w0, zeta, c1, c2, r2, f_fft = fit.w0, fit.zeta, fit.c1, fit.c2, fit.r2, peak.f_fft
    f0 = w0 / (2 * math.pi)
    f_std = float(fit.std[0] / (2 * math.pi))
    if r2 < min_r2:
        return Mode(
            joint,
            None,
            None,
            fft_freq_hz=f_fft,
            fit_r2=r2,
            reason=f"no free vibration: the fit explains {r2:.0%} < {min_r2:.0%}",
        )
    amp = float(np.hypot(*(_velocity_amplitude(w0, zeta, c1, c2)))) * scale
    if not (f_min_hz * 1.001 < f0 < f_hi * 0.999):
        return Mode(
            joint,
            None,
            None,
            fft_freq_hz=f_fft,
            reason=f"fit frequency {f0:.3g} Hz at the band edge",
        )
    # A Hann window weights the window's middle, where a strongly damped ring has died
    # out: its peak can sit at the noise's. The spectrum with the end tapered only keeps
    # the ring's start; the fit must agree with one.
    f_fft_end = peak.end_tapered(y)
    fft_tol = max(FFT_AGREEMENT * f_fft, 2.0 / tt[-1])
    if min(abs(f0 - f_fft), abs(f0 - f_fft_end)) > fft_tol:
        return Mode(
            joint,
            None,
            None,
            fft_freq_hz=f_fft,
            fit_r2=r2,
            reason=(
                f"fit {f0:.3g} Hz contradicts the FFT peak at {f_fft:.3g} Hz "
                f"({f_fft_end:.3g} Hz end-tapered; more than {fft_tol:.2g} Hz apart)"
            ),
        )
    if zeta > max_zeta:
        return Mode(
            joint,
            None,
            None,
            fft_freq_hz=f_fft,
            fit_r2=r2,
            reason=f"damping {zeta:.3g} above the bound {max_zeta:g}: no resonance to shape",
        )
    if not math.isfinite(f_std) or f_std > 0.25 * f0:
        return Mode(
            joint,
            None,
            None,
            fft_freq_hz=f_fft,
            reason=f"fit uncertain: {f0:.3g} +- {f_std:.3g} Hz",
        )
    return Mode(
        joint=joint,
        freq_hz=f0,
        zeta=zeta,
        freq_std_hz=f_std,
        zeta_std=float(fit.std[1]),
        fft_freq_hz=f_fft,
        amplitude=amp,
        fit_r2=r2,
        c1_c2=(c1 * scale, c2 * scale),
    )


def _vibration_extent(y: np.ndarray, h: float, f_min_hz: float) -> int:
    """Samples to keep: up to where the moving RMS falls below 3x the tail's, plus 25 %.

    Only when the tail (last quarter) is ten times quieter than the loudest stretch, i.e.
    the vibration has decayed into noise; at least one period at f_min is kept.
    """
    n = y.size
    tail = y[-max(n // 4, 16) :]
    noise_ms = float(np.mean((tail - tail.mean()) ** 2))
    win = max(int(round(0.1 / h)), 8)
    ms = np.convolve(y * y, np.ones(win) / win, mode="valid")
    if noise_ms <= 0 or ms.max() < 100 * noise_ms:
        return n
    loud = np.flatnonzero(ms > 9 * noise_ms)
    end = loud[-1] + win
    keep = int(end + 0.25 * end)
    return int(min(n, max(keep, MIN_SAMPLES, int(math.ceil(1.0 / (f_min_hz * h))) + 1)))


def _first_negative(rho: np.ndarray) -> int:
    neg = np.flatnonzero(rho <= 0)
    return int(neg[0]) if neg.size else rho.size


def _velocity_amplitude(w0: float, zeta: float, c1: float, c2: float) -> tuple[float, float]:
    # eq. 16 at t = 0 written as a cos + b sin
    wd = w0 * math.sqrt(1 - zeta * zeta)
    return (-zeta * w0 * c1 + wd * c2, -zeta * w0 * c2 - wd * c1)
