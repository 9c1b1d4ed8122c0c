"""Residual vibration of input shapers (paper eq. 7), sensitivity, and discretisation onto a step.

All frequencies are natural frequencies f_0 in Hz (omega_0 = 2 pi f_0); damping ratios are
dimensionless in [0, 1).

Discretisation rule (used by :func:`discretise` and :func:`discretised_worst_residual`):
an impulse at t_i = (m_i + f_i) h with integer m_i = floor(t_i / h) and 0 <= f_i < 1 is
split linearly over its two neighbouring samples, (1 - f_i) A_i at m_i h and f_i A_i at
(m_i + 1) h; an impulse within 1e-9 h of a sample stays there whole (the same tolerance as
the fixed-step zero-time-delay rule). Impulses that land on one sample are merged. The
split keeps the unity gain and the centroid sum A_i t_i exactly, which is why it stays
close to the continuous shaper where rounding the times does not.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import overload

import numpy as np

from zts_fmu.checks import finite_positive
from zts_fmu.errors import ShaperError
from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "residual_vibration",
    "worst_residual",
    "sensitivity_curve",
    "sensitivity_surface",
    "insensitivity",
    "discretise",
    "discretised_worst_residual",
    "DISCRETISATION_RULES",
    "GRID_TOL",
]

DISCRETISATION_RULES = ("split", "round")
# An impulse this close to a sample (in steps) counts as on it: docs/ztd-discrete.md.
GRID_TOL = 1e-9


def _check_freq(f: np.ndarray, what: str = "frequency") -> None:
    bad = np.flatnonzero(~np.isfinite(f) | (f < 0.0))
    if bad.size:
        raise ShaperError(f"{what} {f.ravel()[bad[0]]!r} Hz: it must be finite and >= 0")


def _check_zeta(z: np.ndarray) -> None:
    bad = np.flatnonzero(~np.isfinite(z) | (z < 0.0) | (z >= 1.0))
    if bad.size:
        raise ShaperError(
            f"damping ratio {z.ravel()[bad[0]]!r}: it must be in [0, 1) (an underdamped mode)"
        )


@overload
def residual_vibration(shaper: Shaper, f: float, zeta: float = 0.0) -> float: ...
@overload
def residual_vibration(
    shaper: Shaper, f: np.ndarray, zeta: float | np.ndarray = 0.0
) -> np.ndarray: ...
@overload
def residual_vibration(shaper: Shaper, f: float, zeta: np.ndarray) -> np.ndarray: ...
def residual_vibration(
    shaper: Shaper, f: float | np.ndarray, zeta: float | np.ndarray = 0.0
) -> float | np.ndarray:
    """Percentage residual vibration V(omega_0, D) of a shaper (paper eq. 7).

    V = exp(-w D t_n) sqrt(C^2 + S^2), C = sum A_i exp(w D t_i) cos(w_d t_i), S the same
    with sin, w = 2 pi f, w_d = w sqrt(1 - D^2) (paper eq. 6-7). Computed in the equivalent
    form |sum A_i exp(-w D (t_n - t_i)) exp(j w_d t_i)|, which never overflows.

    Parameters
    ----------
    shaper : Shaper
    f : float or array of float >= 0, natural frequency [Hz]
    zeta : float or array of float in [0, 1), damping ratio; broadcast against ``f``

    Returns
    -------
    float or ndarray, V >= 0 (1 = the unshaped vibration), shape of ``broadcast(f, zeta)``

    Examples
    --------
    >>> from zts_fmu.shaping.shaper import Shaper
    >>> round(float(residual_vibration(Shaper([0.5, 0.5], [0.0, 0.1]), 5.0)), 12)
    0.0
    """
    fa = np.asarray(f, dtype=float)
    za = np.asarray(zeta, dtype=float)
    _check_freq(fa)
    _check_zeta(za)
    fb, zb = np.broadcast_arrays(fa, za)
    w = 2.0 * math.pi * fb[..., None]
    z = zb[..., None]
    t = shaper.times
    decay = np.exp(-w * z * (t[-1] - t))  # paper eq. 7: exp(-w D t_n) folded into each term
    phase = w * np.sqrt(1.0 - z * z) * t
    c = np.sum(shaper.amplitudes * decay * np.cos(phase), axis=-1)
    s = np.sum(shaper.amplitudes * decay * np.sin(phase), axis=-1)
    v = np.hypot(c, s)
    return float(v) if v.ndim == 0 else v


def _band(band: Sequence[float]) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in band)
    except (TypeError, ValueError) as exc:
        raise ShaperError(f"band {band!r}: it must be two frequencies [f_lo, f_hi] in Hz") from exc
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo <= 0.0:
        raise ShaperError(f"band [{lo!r}, {hi!r}] Hz: both ends must be finite and > 0")
    if hi < lo:
        raise ShaperError(f"band [{lo!r}, {hi!r}] Hz is inverted: f_lo must be <= f_hi")
    return lo, hi


def _zetas(zeta: float | Sequence[float] | np.ndarray, num: int) -> np.ndarray:
    z = np.atleast_1d(np.asarray(zeta, dtype=float))
    if z.size == 1:
        return z
    if z.size != 2:
        raise ShaperError(f"zeta {zeta!r}: give one damping ratio or a range [lo, hi]")
    if z[1] < z[0]:
        raise ShaperError(f"damping range [{z[0]!r}, {z[1]!r}] is inverted: lo must be <= hi")
    return np.linspace(z[0], z[1], num) if z[1] > z[0] else z[:1]


def worst_residual(
    shaper: Shaper,
    band: Sequence[float],
    zeta: float | Sequence[float] = 0.0,
    *,
    num: int = 1000,
    num_zeta: int = 21,
) -> float:
    """Largest V over a uniform grid of the band (and of the damping range, if one is given).

    Parameters
    ----------
    shaper : Shaper
    band : (f_lo, f_hi), frequency band [Hz], 0 < f_lo <= f_hi
    zeta : float in [0, 1), or (zeta_lo, zeta_hi), damping ratio or range
    num : int >= 2, frequency grid points (ends included)
    num_zeta : int >= 2, damping grid points when a range is given

    Returns
    -------
    float, max V on the grid
    """
    lo, hi = _band(band)
    f = np.linspace(lo, hi, max(int(num), 2))
    z = _zetas(zeta, max(int(num_zeta), 2))
    return float(np.max(residual_vibration(shaper, f[None, :], z[:, None])))


def sensitivity_curve(
    shaper: Shaper,
    f_lo: float,
    f_hi: float,
    zeta: float = 0.0,
    *,
    num: int = 500,
) -> tuple[np.ndarray, np.ndarray]:
    """V against frequency at one damping ratio (a cut through paper Fig. 9).

    Parameters
    ----------
    shaper : Shaper
    f_lo, f_hi : float, 0 <= f_lo < f_hi, frequency range [Hz]
    zeta : float in [0, 1), damping ratio
    num : int >= 2, points

    Returns
    -------
    f : ndarray (num,), frequencies [Hz]
    v : ndarray (num,), residual vibration
    """
    if not (0.0 <= f_lo < f_hi) or not math.isfinite(f_hi):
        raise ShaperError(f"frequency range [{f_lo!r}, {f_hi!r}] Hz: need 0 <= f_lo < f_hi")
    f = np.linspace(f_lo, f_hi, max(int(num), 2))
    return f, residual_vibration(shaper, f, zeta)


def sensitivity_surface(
    shaper: Shaper,
    f_range: Sequence[float],
    zeta_range: Sequence[float],
    *,
    num_f: int = 200,
    num_zeta: int = 50,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """V over a frequency-damping grid (paper Fig. 9).

    Parameters
    ----------
    shaper : Shaper
    f_range : (f_lo, f_hi), frequency range [Hz], 0 < f_lo <= f_hi
    zeta_range : (zeta_lo, zeta_hi), damping range, 0 <= lo <= hi < 1
    num_f, num_zeta : int >= 2, grid points

    Returns
    -------
    f : ndarray (num_f,) [Hz]
    zeta : ndarray (num_zeta,)
    v : ndarray (num_zeta, num_f), V[i, j] at (zeta[i], f[j])
    """
    lo, hi = _band(f_range)
    z = np.asarray(zeta_range, dtype=float)
    if z.shape != (2,):
        raise ShaperError(f"zeta_range {zeta_range!r}: it must be [zeta_lo, zeta_hi]")
    zz = _zetas(z, max(int(num_zeta), 2))
    if zz.size == 1:
        zz = np.repeat(zz, max(int(num_zeta), 2))
    f = np.linspace(lo, hi, max(int(num_f), 2))
    return f, zz, residual_vibration(shaper, f[None, :], zz[:, None])


def insensitivity(
    shaper: Shaper,
    vtol: float,
    freq: float,
    zeta: float = 0.0,
    *,
    num: int = 4000,
) -> float:
    """Insensitivity I(vtol): width of the band around ``freq`` with V <= vtol, over ``freq``.

    The band is the connected interval containing ``freq`` (searched over (0, 3 freq]);
    its edges are refined by bisection. A touching hump (V equal to vtol within 1e-9, as
    an EI shaper's) does not split the band.

    Parameters
    ----------
    shaper : Shaper
    vtol : float in (0, 1), tolerable residual vibration
    freq : float > 0, design (nominal) frequency [Hz]
    zeta : float in [0, 1), damping ratio
    num : int, grid points for the search

    Returns
    -------
    float, (f_hi - f_lo) / freq; 0 if V(freq) > vtol
    """
    from scipy.optimize import brentq

    if not 0.0 < vtol < 1.0:
        raise ShaperError(f"tolerance vtol = {vtol!r}: it must be in (0, 1)")
    freq = finite_positive(freq, "frequency", ShaperError, "Hz")
    slack = 1e-9
    if residual_vibration(shaper, freq, zeta) > vtol + slack:
        return 0.0
    f = np.linspace(0.0, 3.0 * freq, int(num) + 1)[1:]
    ok = residual_vibration(shaper, f, zeta) <= vtol + slack
    k = int(np.searchsorted(f, freq))
    k = min(k, f.size - 1)
    i = k
    while i > 0 and ok[i - 1]:
        i -= 1
    j = min(k, f.size - 1)
    while j < f.size - 1 and ok[j + 1]:
        j += 1

    def g(x: float) -> float:
        return residual_vibration(shaper, x, zeta) - vtol

    lo = f[i] if i == 0 else brentq(g, f[i - 1], f[i], xtol=1e-12)
    hi = f[j] if j == f.size - 1 else brentq(g, f[j], f[j + 1], xtol=1e-12)
    return float((hi - lo) / freq)


def discretise(shaper: Shaper, h: float, rule: str = "split") -> Shaper:
    """The shaper moved onto the sample grid t = m h.

    Parameters
    ----------
    shaper : Shaper
    h : float > 0, step [s]
    rule : "split" (the project's rule, see the module docstring) or "round" (each time
        rounded to the nearest sample; only for comparison, it changes V noticeably)

    Returns
    -------
    Shaper on the grid, same name with "@h" appended
    """
    h = finite_positive(h, "step h", ShaperError, "s")
    if rule not in DISCRETISATION_RULES:
        raise ShaperError(f"discretisation rule {rule!r}: choose one of {DISCRETISATION_RULES}")
    weights: dict[int, float] = {}
    for a, t in zip(shaper.amplitudes.tolist(), shaper.times.tolist(), strict=True):
        r = t / h
        if abs(r - round(r)) < GRID_TOL or rule == "round":
            parts = [(round(r), a)]
        else:
            m = math.floor(r)
            frac = r - m
            parts = [(m, (1.0 - frac) * a), (m + 1, frac * a)]
        for m, w in parts:
            weights[m] = weights.get(m, 0.0) + w
    steps = sorted(k for k, w in weights.items() if w != 0.0)
    amps = [weights[k] for k in steps]
    amps[-1] += 1.0 - math.fsum(amps)  # keep the unity gain exact after the split
    if steps[0] != 0:
        raise ShaperError(f"discretised shaper does not start at t = 0 (first step {steps[0]})")
    return Shaper(
        amps,
        [k * h for k in steps],
        allow_negative=bool(np.any(shaper.amplitudes < 0)),
        name=f"{shaper.name}@{h:g}",
    )


def discretised_worst_residual(
    shaper: Shaper,
    h: float,
    band: Sequence[float],
    zeta: float | Sequence[float] = 0.0,
    *,
    rule: str = "split",
    num: int = 1000,
) -> float:
    """Worst V over the band of the shaper discretised onto step h (see :func:`discretise`).

    Parameters
    ----------
    shaper : Shaper
    h : float > 0, step [s]
    band : (f_lo, f_hi) [Hz]
    zeta : float or (zeta_lo, zeta_hi), damping ratio or range
    rule : "split" or "round"
    num : int, frequency grid points

    Returns
    -------
    float, max V of the discretised shaper on the grid
    """
    return worst_residual(discretise(shaper, h, rule), band, zeta, num=num)
