"""What a shaper design is asked for and what it returns: the checks of frequency, damping,
tolerance and band, and the Design value with its verified worst residual vibration.

Frequencies are natural frequencies in Hz, damping ratios in [0, 1), times in seconds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from zts_fmu.checks import finite_positive
from zts_fmu.errors import ShaperError
from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "Design",
    "DEFAULT_BAND_FRACTION",
    "VERIFY_FACTOR",
    "MIN_VERIFY_POINTS",
    "MAX_FREQ_HZ",
    "resolve_band",
    "check_freq",
    "check_zeta",
    "check_zeta_range",
    "check_vtol",
    "damped_period",
]

DEFAULT_BAND_FRACTION = 0.2  # paper IV-B: 3.6-5.4 Hz around 4.5 Hz is +-20 %
VERIFY_FACTOR = 10  # dense verification grid: at least this many times the design samples
MIN_VERIFY_POINTS = 1000


@dataclass(frozen=True)
class Design:
    """A designed shaper with the specification it was designed for and its verified worst V.

    Attributes
    ----------
    shaper : Shaper
    kind : str, one of ``zts_fmu.shaping.design.KINDS`` (or "zv_d<k>")
    freq : float, design frequency [Hz]
    band : (f_lo, f_hi), band the worst V is measured over [Hz]
    zeta : (zeta_lo, zeta_hi), damping range the worst V is measured over (lo = hi: one value)
    vtol : float or None, tolerance V0 the design was made for
    worst_residual : float, max V on the verification grid
    verify_points : int, grid points the worst V was measured on
    samples : int or None, frequency samples of the SI design (paper eq. 9)
    """

    shaper: Shaper
    kind: str
    freq: float
    band: tuple[float, float]
    zeta: tuple[float, float]
    vtol: float | None
    worst_residual: float
    verify_points: int
    samples: int | None = None
    info: dict[str, Any] = field(default_factory=dict, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form: the shaper's keys plus the specification and the worst V."""
        d = self.shaper.to_dict()
        d.update(
            kind=self.kind,
            freq=self.freq,
            band=list(self.band),
            zeta=self.zeta[0] if self.zeta[0] == self.zeta[1] else list(self.zeta),
            zeta_range=list(self.zeta),
            vtol=self.vtol,
            impulses=self.shaper.n,
            worst_residual=self.worst_residual,
            verify_points=self.verify_points,
            samples=self.samples,
        )
        return d


# ---------------------------------------------------------------- the checks, one wording each


MAX_FREQ_HZ = 1e9
"""Highest mode a shaper is designed for [Hz]: half a period of 0.5 ns, far beyond any
controller clock; above it impulse times and the residual's phases lose all precision."""


def check_freq(freq: float, what: str = "frequency") -> float:
    """``freq`` [Hz] as a float if finite, > 0 and at most MAX_FREQ_HZ, else ShaperError."""
    f = finite_positive(freq, what, ShaperError, "Hz")
    if f > MAX_FREQ_HZ:
        raise ShaperError(
            f"{what} {f:g} Hz: above {MAX_FREQ_HZ:g} Hz no controller clock resolves the "
            "impulse times (a robot's modes are a few Hz to a few kHz)"
        )
    return f


def check_zeta(zeta: float) -> float:
    """``zeta`` as a float if it is a damping ratio in [0, 1), else ShaperError."""
    try:
        z = float(zeta)
    except (TypeError, ValueError) as exc:
        raise ShaperError(f"damping ratio {zeta!r}: it must be a number") from exc
    if not (math.isfinite(z) and 0.0 <= z < 1.0):
        raise ShaperError(f"damping ratio {zeta!r}: it must be in [0, 1) (an underdamped mode)")
    return z


def check_zeta_range(zeta_range: Sequence[float]) -> tuple[float, float]:
    """(zeta_lo, zeta_hi) if both are damping ratios and lo <= hi, else ShaperError."""
    try:
        lo, hi = zeta_range
    except (TypeError, ValueError) as exc:
        raise ShaperError(f"damping range {zeta_range!r}: it must be [zeta_lo, zeta_hi]") from exc
    lo, hi = check_zeta(lo), check_zeta(hi)
    if hi < lo:
        raise ShaperError(f"damping range [{lo!r}, {hi!r}] is inverted: zeta_lo must be <= hi")
    return lo, hi


def check_vtol(vtol: float) -> float:
    """``vtol`` as a float if it is a tolerable residual vibration V0 in (0, 1), else
    ShaperError."""
    try:
        v = float(vtol)
    except (TypeError, ValueError) as exc:
        raise ShaperError(f"tolerance V0 {vtol!r}: it must be a number in (0, 1)") from exc
    if not (math.isfinite(v) and 0.0 < v < 1.0):
        raise ShaperError(f"tolerance V0 = {vtol!r}: it must be in (0, 1)")
    return v


def resolve_band(
    freq: float | None = None,
    band: Sequence[float] | None = None,
    fraction: float | None = None,
) -> tuple[float, float, float]:
    """The band [f_lo, f_hi] and centre from a band, or a centre and a fraction.

    Parameters
    ----------
    freq : float > 0 or None, centre (design) frequency [Hz]; default the band's middle
    band : (f_lo, f_hi) or None [Hz], 0 < f_lo < f_hi
    fraction : float in (0, 1) or None, half-width over the centre (default 0.2 when no
        band is given: the paper's +-20 %)

    Returns
    -------
    (f_lo, f_hi, freq) [Hz]
    """
    if band is not None:
        if fraction is not None:
            raise ShaperError(
                "give either a band [f_lo, f_hi] or a centre and a fraction, not both"
            )
        try:
            lo, hi = (float(x) for x in band)
        except (TypeError, ValueError) as exc:
            raise ShaperError(f"band {band!r}: it must be two frequencies in Hz") from exc
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo <= 0.0:
            raise ShaperError(f"band [{lo!r}, {hi!r}] Hz: both ends must be finite and > 0")
        if hi <= lo:
            raise ShaperError(f"band [{lo!r}, {hi!r}] Hz is inverted or empty: f_lo must be < f_hi")
        check_freq(hi, "band upper end")
        centre = 0.5 * (lo + hi) if freq is None else check_freq(freq)
        return lo, hi, centre
    if freq is None:
        raise ShaperError("give a frequency or a band")
    centre = check_freq(freq)
    frac = DEFAULT_BAND_FRACTION if fraction is None else float(fraction)
    if not (math.isfinite(frac) and 0.0 < frac < 1.0):
        raise ShaperError(f"band fraction {fraction!r}: it must be in (0, 1)")
    return centre - centre * frac, centre + centre * frac, centre


def damped_period(freq: float, zeta: float) -> float:
    """Damped period 1 / (f sqrt(1 - zeta^2)) [s] of a mode of ``freq`` [Hz]."""
    return 1.0 / (freq * math.sqrt(1.0 - zeta * zeta))
