"""Frequency and damping of the residual vibration from a measured TCP trace (paper IV-A).

The steps follow the seed paper: joint velocities from the TCP velocity through the
Jacobian with the angular velocity taken as zero (eq. 13); a rough frequency per joint from
an FFT of the residual vibration; a least-squares fit of the free-vibration velocity of a
second-order system (eq. 14-16) for frequency and damping, with an uncertainty from the
fit's Jacobian; repeated over poses for the spread of frequencies (Fig. 8) and the band a
robust shaper should cover.

The robot is passed in as a Jacobian (a callable ``q -> (6, n)`` array, linear rows first,
world-aligned, or an object with a ``jacobian`` method), so this module needs no model.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.checks import finite_positive
from zts_fmu.errors import ZtsError

if TYPE_CHECKING:
    from zts_fmu.shaping.design import Design
    from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "IdentificationError",
    "Mode",
    "IdentificationResult",
    "free_vibration_velocity",
    "joint_velocities_from_tcp",
    "free_vibration_start",
    "fit_free_vibration",
    "identify_modes",
    "mode_spread",
    "tcp_mode_design",
    "ModeDesign",
    "MIN_SAMPLES",
    "MAX_ZETA",
    "MIRROR_CORRELATION",
    "FFT_AGREEMENT",
]

MIN_SAMPLES = 64  # below this an FFT cannot separate a few-Hz mode from the record length
MAX_ZETA = 0.3
"""Largest damping ratio accepted as a mode: above it the response is no resonance a shaper
targets (one period decays to below 15 %), and the eq. 16 fit of such a short ring is
ill-posed against drift and noise."""
MIRROR_CORRELATION = 0.999
"""Two joints' eq. 13 velocities correlated at least this much (|r|) carry one signal: the
later joint mirrors the earlier and is not identifiable on its own."""
FFT_AGREEMENT = 0.15
"""A fit farther than max(this fraction of the FFT peak's frequency, two FFT bins 2 / window)
from the FFT peak contradicts it and is rejected."""


class IdentificationError(ZtsError, ValueError):
    """A trace cannot be identified: too short, non-uniform, non-finite or mis-shaped."""


_T = TypeVar("_T")


class _HasJacobian(Protocol):
    def jacobian(self, q: np.ndarray) -> ArrayLike: ...


Kinematics = Callable[[np.ndarray], ArrayLike] | _HasJacobian
"""A Jacobian callable ``q -> (6, n)`` (linear rows first) or an object with ``jacobian(q)``."""


def _known(value: _T | None) -> _T:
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


@dataclass(frozen=True)
class IdentificationResult:
    """Modes of one trace plus what the fit saw (for Fig. 7 plots).

    t : (m,) window times from the window start [s]
    qd : (m, n) estimated joint velocities in the window [rad/s]
    t_start : window start in the trace's time [s]
    """

    modes: tuple[Mode, ...]
    t: np.ndarray
    qd: np.ndarray
    t_start: float

    def fitted(self, joint: int) -> np.ndarray | None:
        """The fitted free-vibration velocity of ``joint`` on ``t`` (None without a mode)."""
        m = self.modes[joint - 1]
        if not m.found:
            return None
        w0 = _known(m.freq_hz) * 2 * math.pi
        return free_vibration_velocity(self.t, w0, _known(m.zeta), *_known(m.c1_c2))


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


def _check_time(t: ArrayLike) -> tuple[np.ndarray, float]:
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


def _jacobian_of(kinematics: Kinematics) -> Callable[[np.ndarray], ArrayLike]:
    if callable(kinematics) and not hasattr(kinematics, "jacobian"):
        return kinematics
    jac = getattr(kinematics, "jacobian", None)
    if not callable(jac):
        raise IdentificationError(
            f"kinematics must be a Jacobian callable or have a jacobian(q) method, "
            f"got {type(kinematics).__name__}"
        )
    return jac


def _smoothing_window(h: float, window_s: float) -> int:
    n = max(5, int(round(window_s / h)) | 1)  # odd, as Savitzky-Golay needs
    return n


def _savgol_derivative(x: np.ndarray, window: int, delta: float) -> np.ndarray:
    """First derivative of a cubic Savitzky-Golay fit along axis 0 (odd ``window``).

    What ``scipy.signal.savgol_filter(x, window, 3, deriv=1, delta=delta, axis=0)`` gives
    (mode "interp": the first and last half windows take the derivative of the cubic
    fitted to the first and last whole window), in numpy alone: scipy.signal costs about
    half a second to import, more than the whole identification.
    """
    half = window // 2
    u = np.arange(window, dtype=float) - half  # centred: a well-conditioned Vandermonde
    fit = np.linalg.pinv(np.vander(u, 4, increasing=True))  # samples -> cubic coefficients
    # d/du of c0 + c1 u + c2 u^2 + c3 u^3 at each position of the window
    slope = np.column_stack([np.zeros(window), np.ones(window), 2.0 * u, 3.0 * u * u]) @ fit
    out = np.empty_like(x)
    windows = np.lib.stride_tricks.sliding_window_view(x, window, axis=0)  # (m - w + 1, .., w)
    out[half : x.shape[0] - half] = windows @ slope[half]
    out[:half] = slope[:half] @ x[:window]
    out[x.shape[0] - half :] = slope[half + 1 :] @ x[-window:]
    out /= delta
    return out


def joint_velocities_from_tcp(
    t: ArrayLike, p: ArrayLike, q: ArrayLike, kinematics: Kinematics, *, smooth_s: float = 0.031
) -> np.ndarray:
    """Joint velocities from a TCP position trace, angular velocity taken as zero (eq. 13).

    qd = J(q)^-1 [p_dot; 0], solved by least squares so that a 6 x n Jacobian with n != 6
    works too. The TCP velocity is a Savitzky-Golay derivative (cubic, window ``smooth_s``):
    a plain difference of tracker positions amplifies the noise by 1 / h.

    Parameters
    ----------
    t : (m,) sample times [s], uniform
    p : (m, 3) TCP positions [m]
    q : (n,) joint positions of the pose [rad], or (m, n) per sample
    kinematics : Jacobian callable ``q -> (6, n)`` or object with ``jacobian(q)``
    smooth_s : float > 0, smoothing window [s]

    Returns
    -------
    (m, n) joint velocities [rad/s]
    """
    t, h = _check_time(t)
    p = np.asarray(p, dtype=float)
    if p.ndim != 2 or p.shape != (t.size, 3):
        raise IdentificationError(f"positions must be ({t.size}, 3), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        i = int(np.flatnonzero(~np.isfinite(p).all(axis=1))[0])
        raise IdentificationError(f"TCP position has a non-finite value at sample {i}")
    win = _smoothing_window(h, smooth_s)
    if win >= t.size:
        raise IdentificationError(f"trace of {t.size} samples is shorter than the smoothing")
    v = _savgol_derivative(p, win, h)
    jac = _jacobian_of(kinematics)
    q = np.asarray(q, dtype=float)
    if not np.all(np.isfinite(q)):
        raise IdentificationError(f"joint positions must be finite, got {q}")
    twist = np.zeros((6, t.size))
    twist[:3] = v.T  # paper eq. 13: no angular velocity measured, taken as zero
    if q.ndim == 1:
        jq = np.asarray(jac(q), dtype=float)
        if jq.ndim != 2 or jq.shape[0] != 6:
            raise IdentificationError(f"Jacobian must be 6 x n, got shape {jq.shape}")
        return np.linalg.lstsq(jq, twist, rcond=None)[0].T
    if q.shape[0] != t.size:
        raise IdentificationError(f"per-sample q must have {t.size} rows, got {q.shape[0]}")
    jacs = np.array([np.asarray(jac(qi), dtype=float) for qi in q])
    if jacs.ndim != 3 or jacs.shape[1] != 6:
        raise IdentificationError(f"Jacobians must be 6 x n, got shape {jacs.shape[1:]}")
    return _lstsq_stacked(jacs, twist.T)


def _lstsq_stacked(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Minimum-norm least squares of each a[i] x[i] = b[i], all at once: (m, r, n), (m, r).

    What ``numpy.linalg.lstsq(a[i], b[i], rcond=None)`` gives per row (singular values
    below eps max(r, n) times the largest count as zero), by one stacked SVD instead of m
    calls.
    """
    u, s, vt = np.linalg.svd(a, full_matrices=False)
    ub = np.matmul(np.swapaxes(u, 1, 2), b[:, :, None])[:, :, 0]
    keep = s > (np.finfo(float).eps * max(a.shape[1:])) * s[:, :1]
    coef = np.divide(ub, s, out=np.zeros_like(ub), where=keep)
    return np.matmul(np.swapaxes(vt, 1, 2), coef[:, :, None])[:, :, 0]


def free_vibration_start(t: ArrayLike, p: ArrayLike, *, start_fraction: float = 1e-3) -> float:
    """Start of the residual vibration in a trace of a rest-to-rest move [s].

    The end position is the median of the last tenth of the trace. When the trace moves
    by less than 50 times its end scatter, or is already moving in its first 20 samples,
    it holds only the vibration and starts at t[0]. Otherwise the trace starts at rest
    before the move, and the end of the motion is
    estimated from the progress along the line start -> end, taking the profile as
    symmetric about its midpoint (jerk-limited, trapezoid and quintic rest-to-rest profiles
    are): t_end = 2 t_half - t_0, with t_half where the progress first reaches 1/2 and t_0
    where it first exceeds ``start_fraction`` (positions are far less noisy than speeds).
    Give the window start explicitly where the command is known.
    """
    t, _ = _check_time(t)
    p = np.asarray(p, dtype=float)
    tail = p[-max(t.size // 10, 8) :]
    p_end = np.median(tail, axis=0)
    d = np.linalg.norm(p - p_end, axis=1)
    scatter = float(np.std(np.linalg.norm(tail - p_end, axis=1))) + 1e-15
    travel = float(d[0])
    head = p[: max(min(t.size // 50, 20), 3)]
    moving_at_start = np.ptp(np.linalg.norm(head - p_end, axis=1)) > 0.01 * travel
    if travel < 50 * scatter or moving_at_start:
        return float(t[0])
    p_start = np.median(head, axis=0)
    line = p_end - p_start
    progress = (p - p_start) @ line / float(line @ line)
    half = np.flatnonzero(progress >= 0.5)
    started = np.flatnonzero(progress[: half[0] + 1] > start_fraction)
    t_end = 2 * t[half[0]] - t[started[0]]
    return float(min(max(t_end, t[0]), t[-1]))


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
    from scipy.optimize import least_squares

    t, h = _check_time(t)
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
    nfft = 8 * (1 << int(math.ceil(math.log2(y.size))))
    spec = np.abs(np.fft.rfft((y - y.mean()) * np.hanning(y.size), nfft))
    freqs = np.fft.rfftfreq(nfft, h)
    band = (freqs >= f_min_hz) & (freqs <= min(f_max_hz, 0.45 / h))
    if not band.any():
        raise IdentificationError(f"band {f_min_hz}-{f_max_hz} Hz is above the Nyquist rate")
    k = int(np.argmax(np.where(band, spec, -1.0)))
    snr = spec[k] / (np.median(spec[band]) + 1e-300)
    f_fft = float(freqs[k])
    if snr < min_snr:
        return Mode(
            joint,
            None,
            None,
            fft_freq_hz=f_fft,
            reason=f"no spectral peak: peak/median {snr:.1f} < {min_snr}",
        )

    def linear_c(w0, z):
        # for fixed w0, D the model is linear in C1, C2 (variable projection start)
        basis = _free_vibration_basis(tt, w0, z)
        c, *_ = np.linalg.lstsq(basis, y, rcond=None)
        return c, float(np.sum((basis @ c - y) ** 2))

    w_fft = 2 * math.pi * f_fft
    zetas = np.geomspace(0.005, 0.6, 40)
    costs = [linear_c(w_fft, z)[1] for z in zetas]
    z0 = float(zetas[int(np.argmin(costs))])
    c0, _ = linear_c(w_fft, z0)

    def resid(x):
        return free_vibration_velocity(tt, x[0], x[1], x[2], x[3]) - y

    w_lo, w_hi = 2 * math.pi * f_min_hz, 2 * math.pi * min(f_max_hz, 0.45 / h)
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
    dof = max(r.size - 4, 1)
    s2 = float(r @ r) / dof
    # effective sample size: smoothed noise is correlated over the filter's length
    rc = r - r.mean()
    denom = float(rc @ rc) or 1.0
    max_lag = min(r.size // 4, int(0.1 / h) + 1)
    rho = np.array([rc[:-lag] @ rc[lag:] / denom for lag in range(1, max_lag)])
    inflation = max(1.0, 1.0 + 2.0 * float(np.sum(rho[: _first_negative(rho)])))
    try:
        cov = np.linalg.inv(sol.jac.T @ sol.jac) * s2 * inflation
        std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        std = np.full(4, np.inf)
    f0 = w0 / (2 * math.pi)
    f_std = float(std[0] / (2 * math.pi))
    r2 = 1.0 - float(r @ r) / (float(np.sum((y - y.mean()) ** 2)) or 1.0)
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
    if not (f_min_hz * 1.001 < f0 < min(f_max_hz, 0.45 / h) * 0.999):
        return Mode(
            joint,
            None,
            None,
            fft_freq_hz=f_fft,
            reason=f"fit frequency {f0:.3g} Hz at the band edge",
        )
    # A Hann window weights the window's middle, where a strongly damped ring has died
    # out: its peak can sit at the noise's. The spectrum with the end tapered only (the
    # falling half of a Hann window) keeps the ring's start; the fit must agree with one.
    end_taper = np.hanning(2 * y.size)[y.size :]
    spec_end = np.abs(np.fft.rfft((y - y.mean()) * end_taper, nfft))
    f_fft_end = float(freqs[int(np.argmax(np.where(band, spec_end, -1.0)))])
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
        zeta_std=float(std[1]),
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


def identify_modes(
    t: ArrayLike,
    p: ArrayLike,
    q: ArrayLike,
    kinematics: Kinematics,
    *,
    t_start: float | None = None,
    window_s: float = 2.5,
    joints: Sequence[int] | None = None,
    smooth_s: float = 0.031,
    **fit_options: Any,
) -> IdentificationResult:
    """Modes of every joint from one TCP trace after a rest-to-rest move (paper IV-A).

    Parameters
    ----------
    t : (m,) times [s], uniform
    p : (m, 3) measured TCP positions [m] (a laser tracker: positions only)
    q : (n,) joint positions at the residual vibration [rad]
    kinematics : Jacobian callable or object with ``jacobian(q)`` (6 x n, linear rows first)
    t_start : start of the free vibration [s]; default :func:`free_vibration_start`
    window_s : float > 0, length of the fitted window [s]
    joints : joint numbers (1-based) to fit, default all
    **fit_options : passed to :func:`fit_free_vibration`

    Returns
    -------
    IdentificationResult with one Mode per requested joint.
    """
    t, h = _check_time(t)
    qd = joint_velocities_from_tcp(t, p, q, kinematics, smooth_s=smooth_s)
    if t_start is None:
        t_start = free_vibration_start(t, p)
    if not (math.isfinite(t_start) and t[0] <= t_start < t[-1]):
        raise IdentificationError(f"t_start {t_start!r} s is outside the trace")
    window_s = finite_positive(window_s, "window_s", IdentificationError, "s")
    half = _smoothing_window(h, smooth_s) // 2
    # skip the smoothing's edge samples: there Savitzky-Golay extrapolates
    i0 = max(int(np.searchsorted(t, t_start)), half)
    i1 = min(int(np.searchsorted(t, t_start + window_s)), t.size - half)
    if i1 - i0 < MIN_SAMPLES:
        raise IdentificationError(
            f"free vibration window holds {max(i1 - i0, 0)} samples after t_start "
            f"{t_start:.3f} s; at least {MIN_SAMPLES} are needed"
        )
    n = qd.shape[1]
    sel = list(range(1, n + 1)) if joints is None else list(joints)
    for j in sel:
        if not 1 <= j <= n:
            raise IdentificationError(f"joint {j} is outside 1..{n}")
    tw = t[i0:i1] - t[i0]
    window = qd[i0:i1]
    peak = float(np.max(np.abs(window)))
    mirror = _mirrors(window, peak)
    modes: list[Mode] = []
    for j in sel:
        if j in mirror:
            i, c = mirror[j]
            reason = (
                f"not identifiable: eq. 13 gives it joint {i}'s motion times {c:.3g} "
                f"(correlation >= {MIRROR_CORRELATION}), so its fit would mirror joint {i}'s mode"
            )
            modes.append(Mode(j, None, None, reason=reason, mirrors=i))
            continue
        # eq. 13 can map the TCP motion to exactly nothing on a joint (a wrist joint whose
        # motion would rotate the tool): rounding noise there is no vibration
        if np.max(np.abs(window[:, j - 1])) <= 1e-9 * peak:
            reason = "flat trace: eq. 13 gives this joint no motion"
            modes.append(Mode(j, None, None, reason=reason))
            continue
        modes.append(fit_free_vibration(tw, window[:, j - 1], joint=j, **fit_options))
    return IdentificationResult(modes=tuple(modes), t=tw, qd=qd[i0:i1], t_start=float(t[i0]))


def _mirrors(window: np.ndarray, peak: float) -> dict[int, tuple[int, float]]:
    """Joints (1-based) whose window velocity is a multiple of an earlier joint's.

    Returns {j: (i, c)} with qd_j ~ c qd_i, i < j, |correlation| >= MIRROR_CORRELATION.
    Joints without motion (below 1e-9 of the peak) are left to the flat-trace rule.
    """
    x = window - window.mean(axis=0)
    norms = np.linalg.norm(x, axis=0)
    live = np.flatnonzero(np.max(np.abs(window), axis=0) > 1e-9 * peak)
    out: dict[int, tuple[int, float]] = {}
    for b_pos, b in enumerate(live):
        for a in live[:b_pos]:
            if a + 1 in out:
                continue  # compare with originals only
            dot = float(x[:, a] @ x[:, b])
            r = dot / (norms[a] * norms[b])
            if abs(r) >= MIRROR_CORRELATION:
                out[int(b) + 1] = (int(a) + 1, dot / float(norms[a] ** 2))
                break
    return out


def mode_spread(
    results: Sequence[Sequence[Mode]], *, band_percentiles: tuple[float, float] = (5.0, 95.0)
) -> dict[str, Any]:
    """Spread of the identified frequencies over poses (paper Fig. 8) and the shaper band.

    Parameters
    ----------
    results : one sequence of Mode per pose
    band_percentiles : (lo, hi) percentiles of all found joint frequencies giving the band

    Returns
    -------
    dict with ``modes`` (per joint: mean freq_hz and zeta over the poses where a mode was
    found, freq_std_hz their standard deviation over poses, ``poses_found``), ``pose_mean_hz``
    (the mean over joints per pose, the quantity of Fig. 8) and ``band_hz`` [lo, hi] (None
    if nothing was found).
    """
    by_joint: dict[int, list[Mode]] = {}
    pose_means = []
    for modes in results:
        found = [m for m in modes if m.found]
        for m in modes:
            by_joint.setdefault(m.joint, []).append(m)
        if found:
            pose_means.append(float(np.asarray([m.freq_hz for m in found], dtype=float).mean()))
    out_modes: list[dict[str, Any]] = []
    all_f: list[float] = []
    for j in sorted(by_joint):
        found = [m for m in by_joint[j] if m.found]
        f = np.array([m.freq_hz for m in found])
        all_f.extend(f.tolist())
        if f.size:
            out_modes.append(
                {
                    "joint": j,
                    "freq_hz": float(f.mean()),
                    "zeta": float(np.asarray([m.zeta for m in found], dtype=float).mean()),
                    "freq_std_hz": float(f.std(ddof=1))
                    if f.size > 1
                    else float(_known(found[0].freq_std_hz)),
                    "poses_found": int(f.size),
                    "poses": len(by_joint[j]),
                }
            )
        else:
            out_modes.append(
                {
                    "joint": j,
                    "freq_hz": None,
                    "zeta": None,
                    "freq_std_hz": None,
                    "poses_found": 0,
                    "poses": len(by_joint[j]),
                    "no_mode_found": True,
                }
            )
    band = (
        [
            float(np.percentile(all_f, band_percentiles[0])),
            float(np.percentile(all_f, band_percentiles[1])),
        ]
        if all_f
        else None
    )
    return {"modes": out_modes, "pose_mean_hz": pose_means, "band_hz": band}


@dataclass(frozen=True)
class ModeDesign:
    """A shaper for the modes that carry the TCP's vibration, weighted by their amplitude.

    shaper : Shaper, the product of one design per kept mode group, near-duplicate
        impulses merged
    groups : list of dict per kept group: freq_hz, zeta (the group's amplitude-weighted
        means), joints, tcp_amplitude_m, vtol (the residual it needs), kind, duration_s,
        worst_residual (over band_hz and the group's damping), band_hz
    skipped : list of dict per mode or group left out, with its reason
    vtol : float or None, the residual target as a fraction of the largest group's TCP
        amplitude (None when designed for a band)
    band_m : float or None, the settle band designed for [m]
    """

    shaper: Shaper
    groups: list[dict[str, Any]]
    skipped: list[dict[str, Any]]
    vtol: float | None
    band_m: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "shaper": self.shaper.to_dict(),
            "groups": self.groups,
            "skipped": self.skipped,
            "vtol": self.vtol,
            "band_m": self.band_m,
        }


def shaper_product(shapers: Sequence[Shaper], merge_gap_s: float = 1e-3) -> Shaper:
    """The product (convolution) of shapers, impulses within ``merge_gap_s`` merged."""
    from zts_fmu.shaping.design import merge_close_impulses
    from zts_fmu.shaping.shaper import Shaper

    shaper = shapers[0]
    for s in shapers[1:]:
        shaper = shaper * s
    shaper = merge_close_impulses(shaper, merge_gap_s)
    return Shaper(shaper.amplitudes, shaper.times, name="tcp modes")


def tcp_mode_design(
    modes: Sequence[Mode],
    jacobian: ArrayLike,
    *,
    vtol: float = 0.05,
    band_m: float | None = None,
    group_rtol: float = 0.05,
    min_uncertainty: float = 0.05,
    merge_gap_s: float = 1e-3,
    kinds: Sequence[str] = ("zv", "zvd", "ei", "zvdd"),
) -> ModeDesign:
    """Design for the modes that carry the TCP's vibration, each to its share of the target.

    1. Found modes (mirrors and rejected fits are not modes) are grouped by frequency: a
       mode within ``group_rtol`` of a group's first frequency joins it (a coupled mode of
       the arm shows on several joints at one frequency).
    2. A group's TCP vibration amplitude [m] is the peak over one period of
       |sum_j J_v[:, j] qd_j(t)| / (2 pi f), the joints' fitted free vibrations (eq. 16)
       mapped back to the TCP (J_v the linear rows of the Jacobian at the rest pose) and
       added as vectors; modes without fit coefficients count |J_v[:, j]| A_j / (2 pi f_j)
       each (A_j the peak joint speed), summed: an upper bound. The group's frequency and
       damping are the means weighted by the joints' amplitudes.
    3. Amplitude weighting: a group of amplitude a_k needs V_k <= vtol a_max / a_k, so the
       largest gets ``vtol`` and a group with a_k <= vtol a_max needs no shaping at all.
       With ``band_m`` the target is the settle band instead: V_k <= band_m / a_k (the
       residual that keeps the group's vibration inside the band), and a group with
       a_k <= band_m needs none.
    4. Each group gets the shortest of ``kinds`` whose worst residual over the group's
       frequency uncertainty f (1 -+ u), u = max(its half spread, 2 sigma / f with sigma
       the inverse-variance combination of its joints' fit uncertainties,
       ``min_uncertainty``), at its damping +- two combined fit uncertainties meets V_k;
       the product of the group shapers, with impulses within ``merge_gap_s`` merged, is
       the design.

    Parameters
    ----------
    modes : Modes of one identification (``identify_modes(...).modes``)
    jacobian : (6, n) array, the Jacobian at the rest pose (linear rows first)
    vtol : float in (0, 1), target residual relative to the largest group's amplitude
    band_m : float > 0 or None, a settle band [m] to design for instead of ``vtol``
    group_rtol, min_uncertainty : float >= 0, relative frequency widths
    merge_gap_s : float >= 0 [s]
    kinds : design kinds to choose from (``zts_fmu.shaping.design.design``)

    Returns
    -------
    ModeDesign

    Raises
    ------
    IdentificationError
        No found mode, a bad Jacobian or a bad tolerance.
    """
    from zts_fmu.shaping.design import design

    jac = np.asarray(jacobian, dtype=float)
    if jac.ndim != 2 or jac.shape[0] != 6 or not np.all(np.isfinite(jac)):
        raise IdentificationError(f"jacobian must be a finite 6 x n matrix, got {jac.shape}")
    if not (0.0 < float(vtol) < 1.0):
        raise IdentificationError(f"vtol = {vtol!r}: it must be in (0, 1)")
    if band_m is not None and not (math.isfinite(float(band_m)) and float(band_m) > 0.0):
        raise IdentificationError(f"band_m = {band_m!r}: it must be a finite number > 0 m")
    skipped = [{"joint": m.joint, "reason": m.reason or "no mode"} for m in modes if not m.found]
    found = sorted((m for m in modes if m.found), key=lambda m: _known(m.freq_hz))
    if not found:
        raise IdentificationError("no mode found: nothing to design for")
    for m in found:
        if not 1 <= m.joint <= jac.shape[1]:
            raise IdentificationError(
                f"joint {m.joint} is outside the Jacobian's 1..{jac.shape[1]}"
            )
    groups: list[list[Mode]] = []
    for m in found:
        if groups and _known(m.freq_hz) <= _known(groups[-1][0].freq_hz) * (1.0 + group_rtol):
            groups[-1].append(m)
        else:
            groups.append([m])

    def amp(m: Mode) -> float:
        gain = float(np.linalg.norm(jac[:3, m.joint - 1]))
        return gain * m.amplitude / (2.0 * math.pi * _known(m.freq_hz))

    def group_amplitude(g: list[Mode]) -> float:
        # the fitted joint vibrations mapped back to the TCP and summed as vectors (eq. 13
        # inverted: J qd = v), peak over one period from the window start, over omega;
        # without the fit's coefficients the sum of the joints' amplitudes, an upper bound
        if any(m.c1_c2 is None for m in g):
            return sum(amp(m) for m in g)
        f_lo = min(_known(m.freq_hz) for m in g)
        tt = np.linspace(0.0, 1.0 / f_lo, 257)
        v = sum(
            np.outer(
                free_vibration_velocity(
                    tt, 2 * math.pi * _known(m.freq_hz), _known(m.zeta), *_known(m.c1_c2)
                ),
                jac[:3, m.joint - 1],
            )
            for m in g
        )
        f_g = float(np.mean([_known(m.freq_hz) for m in g]))
        return float(np.max(np.linalg.norm(v, axis=1))) / (2.0 * math.pi * f_g)

    weights = [group_amplitude(g) for g in groups]
    a_max = max(weights)
    # the amplitude a group may keep: vtol of the largest, or the band
    allowed = vtol * a_max if band_m is None else float(band_m)
    kept, shapers = [], []
    for g, a_k in zip(groups, weights, strict=True):
        w = np.array([amp(m) for m in g])
        w = w / w.sum() if w.sum() > 0 else np.full(len(g), 1.0 / len(g))
        f = float(np.dot(w, [_known(m.freq_hz) for m in g]))
        z = float(np.dot(w, [_known(m.zeta) for m in g]))
        joints = sorted(m.joint for m in g)
        if a_k <= allowed:
            target = f"the target {vtol:g}" if band_m is None else f"the {band_m:g} m band"
            skipped.append(
                {
                    "joints": joints,
                    "freq_hz": f,
                    "tcp_amplitude_m": a_k,
                    "reason": f"carries {a_k / a_max:.1%} of the largest TCP amplitude, "
                    f"within {target}: not shaped",
                }
            )
            continue
        v_k = allowed / a_k
        fs = [_known(m.freq_hz) for m in g]
        # one physical mode seen on several joints: its frequency is known to the
        # inverse-variance combination of the joints' fits
        stds = [m.freq_std_hz for m in g if m.freq_std_hz]
        sig = 2.0 / math.sqrt(sum(1.0 / x**2 for x in stds)) / f if stds else 0.0
        u = max(min_uncertainty, sig, (max(fs) - min(fs)) / (2 * f))
        band = (f * (1.0 - u), f * (1.0 + u))
        # the damping to within two combined (inverse-variance) fit uncertainties
        zstds = [m.zeta_std for m in g if m.zeta_std]
        sz = 1.0 / math.sqrt(sum(1.0 / x**2 for x in zstds)) if zstds else 0.0
        zr = (max(0.0, z - 2 * sz), min(0.95, z + 2 * sz)) if sz > 0 else None
        best: tuple[tuple[bool, float], Design] | None = None
        for kind in kinds:
            ei_vtol = min(v_k, 0.2) if kind.startswith("ei") else None
            d = design(kind, freq=f, zeta=z, band=band, zeta_range=zr, vtol=ei_vtol)
            ok = d.worst_residual <= v_k
            key = (not ok, d.shaper.duration if ok else d.worst_residual)
            if best is None or key < best[0]:
                best = (key, d)
        assert best is not None  # kinds is not empty
        d = best[1]
        shapers.append(d.shaper)
        kept.append(
            {
                "joints": joints,
                "freq_hz": f,
                "zeta": z,
                "tcp_amplitude_m": a_k,
                "vtol": v_k,
                "kind": d.kind,
                "duration_s": d.shaper.duration,
                "worst_residual": d.worst_residual,
                "meets_vtol": bool(d.worst_residual <= v_k),
                "band_hz": list(band),
            }
        )
    if not shapers:
        raise IdentificationError(
            f"every mode's TCP amplitude is within the {band_m:g} m band: nothing to shape"
        )
    return ModeDesign(
        shaper=shaper_product(shapers, merge_gap_s),
        groups=kept,
        skipped=skipped,
        vtol=float(vtol) if band_m is None else None,
        band_m=None if band_m is None else float(band_m),
    )
