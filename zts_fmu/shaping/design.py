"""Input-shaper design: ZV, ZVD, ZVDD and ZV-D^k, EI and multi-hump EI, and SI (paper eq. 9).

Frequencies are natural frequencies in Hz, damping ratios in [0, 1), times in seconds.
Closed-form designs return a :class:`~zts_fmu.shaping.shaper.Shaper`; :func:`si` and the entry
point :func:`design` return a :class:`Design`, which also carries the worst residual
vibration measured on a dense verification grid (not only on the design samples).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from zts_fmu.checks import finite_positive
from zts_fmu.errors import ShaperError
from zts_fmu.shaping.analysis import residual_vibration
from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "Design",
    "KINDS",
    "EI_KINDS",
    "DEFAULT_BAND_FRACTION",
    "DEFAULT_SAMPLES",
    "VERIFY_FACTOR",
    "zv",
    "zvd",
    "zvdd",
    "zv_dk",
    "ei",
    "ei_hump",
    "si",
    "design",
    "resolve_band",
    "merge_close_impulses",
    "SI_MERGE_GAP_PERIODS",
    "SI_WORK_BUDGET",
    "si_work",
    "si_memory_mb",
]

KINDS = ("zv", "zvd", "zvdd", "ei", "ei2", "ei3", "si")
EI_KINDS = {"ei": 1, "ei2": 2, "ei3": 3}
DEFAULT_BAND_FRACTION = 0.2  # paper IV-B: 3.6-5.4 Hz around 4.5 Hz is +-20 %
DEFAULT_SAMPLES = 31
VERIFY_FACTOR = 10  # dense verification grid: at least this many times the design samples
MIN_VERIFY_POINTS = 1000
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


@dataclass(frozen=True)
class Design:
    """A designed shaper with the specification it was designed for and its verified worst V.

    Attributes
    ----------
    shaper : Shaper
    kind : str, one of KINDS (or "zv_d<k>")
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
    info: dict = field(default_factory=dict, compare=False)

    def to_dict(self) -> dict:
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


# ---------------------------------------------------------------- cost of an SI design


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


# ---------------------------------------------------------------- near-duplicate impulses


def merge_close_impulses(shaper: Shaper, min_gap: float) -> Shaper:
    """Merge impulses that lie within ``min_gap`` seconds of the first of their group.

    Impulses are grouped in time order, a group holding every impulse within ``min_gap``
    of its first one; each group becomes one impulse of the group's summed amplitude at
    its amplitude-weighted mean time, except the group holding t_1 = 0, which stays at 0
    (a shaper starts at 0). Sum and positivity are kept and, for every group but the
    first, the centroid too; each merge moves amplitude A by at most ``min_gap``, which
    changes the residual vibration at w by at most about A w min_gap (paper eq. 5-6).
    Products of shapers for nearby modes and SI solutions whose impulses converged
    together produce such near-duplicates: they cost a convolution term per step and
    carry no design freedom.

    Parameters
    ----------
    shaper : Shaper
    min_gap : float >= 0 [s]; 0 returns the shaper unchanged

    Returns
    -------
    Shaper, with the same name

    Raises
    ------
    ShaperError
        A negative or non-finite ``min_gap``.

    Examples
    --------
    >>> s = merge_close_impulses(Shaper([0.5, 0.25, 0.25], [0.0, 0.1, 0.1004]), 1e-3)
    >>> s.amplitudes.tolist(), [round(t, 6) for t in s.times.tolist()]
    ([0.5, 0.5], [0.0, 0.1002])
    """
    try:
        gap = float(min_gap)
    except (TypeError, ValueError):
        raise ShaperError(f"min_gap = {min_gap!r}: it must be a number of seconds") from None
    if not (math.isfinite(gap) and gap >= 0.0):
        raise ShaperError(f"min_gap = {min_gap!r} s: it must be finite and >= 0")
    a, t = shaper.amplitudes, shaper.times
    if gap == 0.0 or shaper.n == 1 or np.min(np.diff(t)) > gap:
        return shaper
    groups: list[list[int]] = [[0]]
    for i in range(1, shaper.n):
        if t[i] - t[groups[-1][0]] <= gap:
            groups[-1].append(i)
        else:
            groups.append([i])
    amps, times = [], []
    for k, g in enumerate(groups):
        ag = a[g]
        total = math.fsum(ag.tolist())
        amps.append(total)
        times.append(0.0 if k == 0 else math.fsum((ag * t[g]).tolist()) / total)
    amps[-1] = 1.0 - math.fsum(amps[:-1])  # unity gain exact after rounding
    return Shaper(amps, times, allow_negative=bool(np.any(a < 0)), name=shaper.name)


# ---------------------------------------------------------------- validation


MAX_FREQ_HZ = 1e9
"""Highest mode a shaper is designed for [Hz]: half a period of 0.5 ns, far beyond any
controller clock; above it impulse times and the residual's phases lose all precision."""


def _check_freq(freq: float, what: str = "frequency") -> float:
    f = finite_positive(freq, what, ShaperError, "Hz")
    if f > MAX_FREQ_HZ:
        raise ShaperError(
            f"{what} {f:g} Hz: above {MAX_FREQ_HZ:g} Hz no controller clock resolves the "
            "impulse times (a robot's modes are a few Hz to a few kHz)"
        )
    return f


def _check_zeta(zeta: float) -> float:
    try:
        z = float(zeta)
    except (TypeError, ValueError) as exc:
        raise ShaperError(f"damping ratio {zeta!r}: it must be a number") from exc
    if not (math.isfinite(z) and 0.0 <= z < 1.0):
        raise ShaperError(f"damping ratio {zeta!r}: it must be in [0, 1) (an underdamped mode)")
    return z


def _check_zeta_range(zeta_range: Sequence[float]) -> tuple[float, float]:
    try:
        lo, hi = zeta_range
    except (TypeError, ValueError) as exc:
        raise ShaperError(f"damping range {zeta_range!r}: it must be [zeta_lo, zeta_hi]") from exc
    lo, hi = _check_zeta(lo), _check_zeta(hi)
    if hi < lo:
        raise ShaperError(f"damping range [{lo!r}, {hi!r}] is inverted: zeta_lo must be <= hi")
    return lo, hi


def _check_vtol(vtol: float) -> float:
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
        _check_freq(hi, "band upper end")
        centre = 0.5 * (lo + hi) if freq is None else _check_freq(freq)
        return lo, hi, centre
    if freq is None:
        raise ShaperError("give a frequency or a band")
    centre = _check_freq(freq)
    frac = DEFAULT_BAND_FRACTION if fraction is None else float(fraction)
    if not (math.isfinite(frac) and 0.0 < frac < 1.0):
        raise ShaperError(f"band fraction {fraction!r}: it must be in (0, 1)")
    return centre - centre * frac, centre + centre * frac, centre


def _damped_period(freq: float, zeta: float) -> float:
    return 1.0 / (freq * math.sqrt(1.0 - zeta * zeta))


# ---------------------------------------------------------------- closed forms


def zv_dk(freq: float, zeta: float = 0.0, k: int = 0) -> Shaper:
    """ZV-D^k shaper: k + 2 impulses, V and its first k derivatives in w zero at ``freq``.

    A_i = C(k+1, i) K^i / sum_j C(k+1, j) K^j, t_i = i T_d / 2, K = exp(-zeta pi /
    sqrt(1 - zeta^2)), T_d the damped period (Singer and Seering 1990; k = 0 is the ZV
    shaper, paper eq. 8).

    Parameters
    ----------
    freq : float > 0, natural frequency [Hz]
    zeta : float in [0, 1), damping ratio
    k : int >= 0, number of derivatives set to zero

    Returns
    -------
    Shaper, duration (k + 1) T_d / 2 [s]
    """
    f = _check_freq(freq)
    z = _check_zeta(zeta)
    if int(k) != k or k < 0:
        raise ShaperError(f"derivative order k = {k!r}: it must be an integer >= 0")
    k = int(k)
    kk = math.exp(-z * math.pi / math.sqrt(1.0 - z * z))
    raw = [math.comb(k + 1, i) * kk**i for i in range(k + 2)]
    total = math.fsum(raw)
    amps = [r / total for r in raw]
    amps[-1] = 1.0 - math.fsum(amps[:-1])
    if amps[-1] <= 0.0:  # heavy damping: the last impulse is below the rounding of the sum
        amps[-1] = raw[-1] / total
        amps[0] = 1.0 - math.fsum(amps[1:])
    td = _damped_period(f, z)
    names = {0: "zv", 1: "zvd", 2: "zvdd"}
    return Shaper(amps, [0.5 * i * td for i in range(k + 2)], name=names.get(k, f"zv_d{k}"))


def zv(freq: float, zeta: float = 0.0) -> Shaper:
    """Zero-vibration shaper (paper eq. 8): two impulses half a damped period apart."""
    return zv_dk(freq, zeta, 0)


def zvd(freq: float, zeta: float = 0.0) -> Shaper:
    """Zero-vibration-and-derivative shaper: three impulses over one damped period."""
    return zv_dk(freq, zeta, 1)


def zvdd(freq: float, zeta: float = 0.0) -> Shaper:
    """ZVDD shaper: four impulses over 1.5 damped periods."""
    return zv_dk(freq, zeta, 2)


# ---------------------------------------------------------------- EI family


def _ei_undamped(humps: int, vtol: float) -> tuple[list[float], list[float]]:
    """Published undamped EI shapers in units of the period (Singhose, Seering, Singer 1997)."""
    v = vtol
    if humps == 1:
        a = [(1 + v) / 4, (1 - v) / 2, (1 + v) / 4]
    elif humps == 2:
        x = (v * v * (math.sqrt(1 - v * v) + 1)) ** (1.0 / 3.0)
        a1 = (3 * x * x + 2 * x + 3 * v * v) / (16 * x)
        a = [a1, 0.5 - a1, 0.5 - a1, a1]
    elif humps == 3:
        a1 = (1 + 3 * v + 2 * math.sqrt(2 * v * (v + 1))) / 16
        a2 = (1 - v) / 4
        a = [a1, a2, 1 - 2 * (a1 + a2), a2, a1]
    else:
        raise ShaperError(f"EI with {humps!r} humps: 1, 2 or 3 are supported")
    return a, [0.5 * i for i in range(humps + 2)]


def _cs(a: np.ndarray, t: np.ndarray, w: float, z: float):
    """C, S of paper eq. 6 scaled by exp(-w z t_n), and their derivatives in w."""
    decay = np.exp(-w * z * (t[-1] - t))
    wd = w * math.sqrt(1.0 - z * z)
    ph = wd * t
    cos, sin = np.cos(ph), np.sin(ph)
    c = np.sum(a * decay * cos)
    s = np.sum(a * decay * sin)
    # d/dw: decay' = -z (t_n - t) decay, phase' = sqrt(1 - z^2) t
    dd = -z * (t[-1] - t)
    dp = math.sqrt(1.0 - z * z) * t
    dc = np.sum(a * decay * (dd * cos - dp * sin))
    ds = np.sum(a * decay * (dd * sin + dp * cos))
    return c, s, dc, ds


def _ei_residuals(x, humps: int, vtol: float, w0: float, z: float) -> np.ndarray:
    """Equations of the exact damped EI: zeros of V (C = S = 0) between humps of height vtol.

    Unknowns: n - 1 free amplitudes, n - 1 times, the hump and zero frequencies (one of
    them pinned to w0: the middle zero for even hump counts, the middle hump for odd).
    """
    n = humps + 2
    a = np.empty(n)
    a[:-1] = x[: n - 1]
    a[-1] = 1.0 - np.sum(a[:-1])
    t = np.concatenate(([0.0], x[n - 1 : 2 * n - 2]))
    freqs = list(x[2 * n - 2 :])
    nz, nh = humps + 1, humps
    # Alternate zero, hump, zero, ...; pin the middle one to w0.
    alt: list[float] = [0.0] * (nz + nh)  # every entry is set below
    mid = (nz + nh) // 2
    it = iter(freqs)
    for i in range(nz + nh):
        alt[i] = w0 if i == mid else next(it)
    res = []
    for i, w in enumerate(alt):
        c, s, dc, ds = _cs(a, t, w, z)
        if i % 2 == 0:  # a zero: C = S = 0
            res += [c, s]
        else:  # a hump: V^2 = vtol^2, d(V^2)/dw = 0
            res += [c * c + s * s - vtol * vtol, 2 * (c * dc + s * ds)]
    return np.array(res)


def ei_hump(freq: float, zeta: float = 0.0, vtol: float = 0.05, humps: int = 1) -> Shaper:
    """Extra-insensitive shaper with 1, 2 or 3 humps of height ``vtol`` (Singhose et al.).

    At zeta = 0 the published closed forms; with damping the exact shaper is solved
    (scipy.optimize.fsolve) by continuation in zeta from the closed form: V = 0 at
    humps + 1 frequencies and V = vtol with zero slope at the humps between them.

    Parameters
    ----------
    freq : float > 0, design frequency [Hz]
    zeta : float in [0, 1), damping ratio
    vtol : float in (0, 1), hump height (tolerable vibration)
    humps : 1, 2 or 3

    Returns
    -------
    Shaper with humps + 2 impulses

    Raises
    ------
    ShaperError
        On a bad value, or where the branch of exact solutions ends before ``zeta`` (zeros
        and humps merge; at vtol = 0.05 near zeta 0.29 for 2 humps and 0.27 for 3 humps).
    """
    from scipy.optimize import fsolve

    f = _check_freq(freq)
    z = _check_zeta(zeta)
    v = _check_vtol(vtol)
    if humps not in (1, 2, 3):
        raise ShaperError(f"EI with {humps!r} humps: 1, 2 or 3 are supported")
    name = "ei" if humps == 1 else f"ei{humps}"
    a0, t0 = _ei_undamped(humps, v)
    td0 = 1.0 / f
    if z == 0.0:
        return Shaper(a0, [ti * td0 for ti in t0], name=name)
    n = humps + 2
    w0 = 2.0 * math.pi * f
    # Undamped zeros and humps of V(w), found on a grid, start the continuation.
    s0 = Shaper(a0, [ti * td0 for ti in t0])
    wg = np.linspace(0.02 * w0, 1.98 * w0, 20001)
    vg = residual_vibration(s0, wg / (2 * math.pi), 0.0)
    inner = np.flatnonzero((vg[1:-1] <= vg[:-2]) & (vg[1:-1] <= vg[2:]))
    outer = np.flatnonzero((vg[1:-1] >= vg[:-2]) & (vg[1:-1] >= vg[2:]))
    zeros = wg[inner + 1]
    bumps = wg[outer + 1]
    bumps = bumps[(bumps > zeros.min()) & (bumps < zeros.max())] if zeros.size else bumps
    if zeros.size != humps + 1 or bumps.size != humps:
        raise ShaperError(f"EI design failed to locate the {humps}-hump structure at V0 = {v!r}")
    alt = np.empty(2 * humps + 1)
    alt[0::2] = zeros
    alt[1::2] = bumps
    mid = alt.size // 2
    x = np.concatenate((a0[:-1], np.array(t0[1:]) * td0, np.delete(alt, mid)))
    # Continuation in zeta, halving the step where Newton loses the solution branch.
    zk, dz = 0.0, min(0.02, z)
    while zk < z:
        ztry = min(z, zk + dz)
        xt, _, _, msg = fsolve(
            _ei_residuals, x, args=(humps, v, w0, ztry), full_output=True, xtol=1e-13
        )
        ok = np.max(np.abs(_ei_residuals(xt, humps, v, w0, ztry))) < 1e-10
        a_t = np.append(xt[: n - 1], 1.0 - np.sum(xt[: n - 1]))
        alt_t = np.insert(xt[2 * n - 2 :], humps, w0)  # zero, hump, ..., zero in order
        # Stay on one branch: positive impulses, ordered times and frequencies, small moves.
        ok = (
            ok
            and np.all(a_t > 0)
            and np.all(np.diff(np.concatenate(([0.0], xt[n - 1 : 2 * n - 2]))) > 0)
            and alt_t[0] > 0
            and np.all(np.diff(alt_t) > 0)
            and np.max(np.abs(xt - x) / np.maximum(np.abs(x), 1e-3)) < 0.1
        )
        if ok:
            x, zk = xt, ztry
            dz = min(2 * dz, 0.05)
        else:
            dz /= 2
            if dz < 1e-4:
                raise ShaperError(
                    f"EI design ({humps} humps, V0 = {v!r}) has no solution beyond zeta = "
                    f"{zk:.4g} (asked {z!r}): lower the damping or the tolerance ({msg})"
                )
    a = list(x[: n - 1]) + [1.0 - math.fsum(x[: n - 1])]
    t = [0.0] + list(x[n - 1 : 2 * n - 2])
    return Shaper(a, t, name=name)


def ei(freq: float, zeta: float = 0.0, vtol: float = 0.05) -> Shaper:
    """Extra-insensitive shaper: three impulses, V = vtol at ``freq``, zero either side."""
    return ei_hump(freq, zeta, vtol, 1)


# ---------------------------------------------------------------- SI (paper eq. 9)


def _v2_grad(x: np.ndarray, n: int, w: np.ndarray, z: np.ndarray):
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


def _si_starts(n: int, f0: float, z0: float, v0: float, lo: float, hi: float):
    """Structured initial guesses: EI-like, ZV-D^(n-2), squeezed and (wide bands) long ones."""
    td = _damped_period(f0, z0)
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

    def solve(self, x0: np.ndarray, w: np.ndarray, z: np.ndarray):
        from scipy.optimize import minimize

        n, nt, v02, dmat = self.n, self.n - 1, self.v02, self.dmat
        self.solves += 1
        # SLSQP asks for the constraint and its Jacobian at the same x: compute both once.
        cache: dict = {}

        def v2g(x):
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

    def polish(self, x0, w_s, z_s, w_d, z_d, nz: int = 1, rounds: int = 4, vtol=None):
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

    def _polish(self, x0, w_s, z_s, w_d, z_d, nz, rounds):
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
    lo, hi, f0 = resolve_band(freq, band, fraction)
    if zeta_range is not None:
        zlo, zhi = _check_zeta_range(zeta_range)
    else:
        zlo = zhi = _check_zeta(zeta)
    v0 = _check_vtol(vtol)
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
    zs = np.linspace(zlo, zhi, max(int(zeta_samples), 2)) if zhi > zlo else np.array([zlo])
    zdense = np.linspace(zlo, zhi, max(10 * zs.size, 21)) if zhi > zlo else zs
    z_mid = 0.5 * (zlo + zhi)

    # Times are optimised in units of the damped period (V depends on w t only), so the
    # problem is equally well scaled at 0.5 Hz and at 50 Hz.
    td = _damped_period(f0, z_mid)

    def grids(b_lo: float, b_hi: float):
        """Design samples and dense grid over [b_lo, b_hi] as (w td, zeta) pairs."""
        fs = np.linspace(b_lo, b_hi, m)
        fd = np.linspace(b_lo, b_hi, nverify)
        return (
            np.repeat(2.0 * math.pi * td * fs, zs.size),
            np.tile(zs, fs.size),
            np.repeat(2.0 * math.pi * td * fd, zdense.size),
            np.tile(zdense, fd.size),
        )

    prob = _SIProblem(n, v0, use_gradients)
    full = grids(lo, hi)
    nz = zdense.size
    wide = (hi - lo) / f0 >= SI_WIDE_BAND
    best = None
    hits = feasible = 0  # starts that reached the best t_n; starts that met V0

    def run(x0) -> None:
        """Polish one start on the full band and keep the shortest feasible result."""
        nonlocal best, hits, feasible
        res = prob.polish(x0, *full, nz=nz)  # type: ignore[misc]  # full: the 4 grids
        if res is None:
            return
        feasible += 1
        # One optimum reached twice: to 1e-7 periods, on wide bands to 2e-4 of t_n (their
        # neighbouring optima lie that close and the slack on the dense grid blurs them).
        tol = 2e-4 * res[0][-1] if wide else 1e-7
        if best is None or res[0][-1] < best[0][-1] - tol:
            best, hits = res, 1
        elif abs(res[0][-1] - best[0][-1]) <= tol:
            hits += 1
            if res[0][-1] < best[0][-1]:
                best = res

    def to_x(a, t):
        return np.concatenate((np.asarray(a, float), np.asarray(t, float)[1:] / td))

    guesses = [to_x(a, t) for a, t in _si_starts(n, f0, z_mid, v0, lo, hi)]
    if starts is not None:
        guesses = guesses[: max(1, int(starts))]

    def confirmed() -> bool:
        # Narrow bands: two starts reached one optimum. Wide bands: also >= SI_CONFIRM
        # feasible results, the best among them reached twice.
        return hits >= 2 and (not wide or feasible >= SI_CONFIRM)

    ran = 0
    for x0 in guesses:
        run(x0)
        ran += 1
        if confirmed():
            break
    tried = [f"{ran} structured ZV-D/EI starts"]
    if starts is None and (wide or best is None):
        # Seeded random starts (amplitudes on the simplex, times up to n periods): on wide
        # bands, where local optima multiply, until the best has been reached twice among
        # at least SI_CONFIRM feasible results; elsewhere a fallback that stops at the first.
        rng = np.random.default_rng(0)
        k = 0
        while k < SI_RANDOM_STARTS and not (best is not None and (not wide or confirmed())):
            k += 1
            a = rng.dirichlet(np.ones(n))
            t = np.sort(rng.uniform(0.0, rng.uniform(0.5, n), n - 1))
            run(np.concatenate((a, t + prob.tmin * np.arange(1, n))))
        if k:
            tried.append(f"{k} seeded random starts")
    if starts is None and best is None:
        # Continuation in band width: the minimum-duration design of a narrow band around
        # the geometric centre (where ZV-D/EI are feasible), widened geometrically to the
        # full band, each step warm-started from the last.
        fc = math.sqrt(lo * hi)
        r = 0.5 * math.log(hi / lo)
        h0 = min(0.05, r)

        def band_at(s):
            h = h0 * (r / h0) ** s
            return grids(fc * math.exp(-h), fc * math.exp(h)), v0

        a, t = _si_starts(n, fc, z_mid, v0, fc / 1.05, fc * 1.05)[0]  # EI-like or ZV-D
        best = _continue(prob, to_x(a, t), band_at, nz)
        tried.append("continuation in band width from the geometric centre")
    if best is None:
        zdesc = f"zeta = {zlo:g}" if zhi == zlo else f"zeta in [{zlo:g}, {zhi:g}]"
        raise ShaperError(
            f"infeasible SI specification: no {n}-impulse shaper found with V <= {v0:g} on "
            f"{lo:g}-{hi:g} Hz at {zdesc} and t_n <= {10 * n} damped periods of {f0:g} Hz, after "
            f"{prob.solves} SLSQP solves from {', '.join(tried)}; more impulses may help "
            f"(or a wider V0, a narrower band)"
        )
    x, worst_v = best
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
        fw = np.linspace(lo, hi, nverify)
        worst_v = float(np.max(residual_vibration(merged, fw[None, :], zdense[:, None])))
        shaper = merged
    return Design(
        shaper=shaper,
        kind="si",
        freq=f0,
        band=(lo, hi),
        zeta=(zlo, zhi),
        vtol=v0,
        worst_residual=worst_v,
        verify_points=int(full[2].size),
        samples=m,
        info={"solves": prob.solves, "tried": tried, "merged_impulses": n_merged},
    )


def _continue(prob, x, spec, nz, first: float = 0.0, min_step=1.0 / 16):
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


# ---------------------------------------------------------------- one entry point


def design(
    kind: str,
    *,
    freq: float | None = None,
    zeta: float | None = None,
    band: Sequence[float] | None = None,
    fraction: float | None = None,
    zeta_range: Sequence[float] | None = None,
    vtol: float | None = None,
    impulses: int | None = None,
    samples: int | None = None,
    verify_points: int | None = None,
) -> Design:
    """Design a shaper of any kind and measure its worst V on a dense grid over the band.

    Parameters
    ----------
    kind : str, one of "zv", "zvd", "zvdd", "ei", "ei2", "ei3", "si"
    freq : float > 0 or None, design frequency [Hz] (default the band's middle, or 4.5)
    zeta : float in [0, 1) or None, damping ratio (default the middle of ``zeta_range``,
        or 0.05)
    band : (f_lo, f_hi) or None [Hz]: the SI design band and the band the worst V is
        measured over (default freq +- fraction)
    fraction : float in (0, 1) or None, half-width of the default band (0.2)
    zeta_range : (lo, hi) or None: SI designs for its worst case; the others are designed
        at ``zeta`` and measured over the range
    vtol : float in (0, 1) or None: V0 for SI (default 0.15), hump height for the EI family
        (default 0.05); not used by the ZV family
    impulses : int >= 2 or None, SI only (default 3)
    samples : int >= 2 or None, SI frequency samples (default 31)
    verify_points : int or None, dense grid points (default max(1000, 10 samples))

    Returns
    -------
    Design

    Examples
    --------
    >>> d = design("zvd", freq=4.5, zeta=0.05)
    >>> round(d.shaper.duration, 4), round(d.worst_residual, 3)
    (0.2225, 0.084)
    """
    if kind not in KINDS:
        raise ShaperError(f"shaper kind {kind!r}: choose one of {', '.join(KINDS)}")
    if freq is None and band is None:
        freq = 4.5  # paper IV-B
    lo, hi, f0 = resolve_band(freq, band, fraction)
    if zeta_range is not None:
        zlo, zhi = _check_zeta_range(zeta_range)
        z = 0.5 * (zlo + zhi) if zeta is None else _check_zeta(zeta)
    else:
        z = 0.05 if zeta is None else _check_zeta(zeta)  # paper IV-B
        zlo = zhi = z
    if kind != "si" and impulses is not None:
        raise ShaperError(f"--impulses / impulses = {impulses!r} applies to si only, not {kind}")
    if kind != "si" and samples is not None:
        raise ShaperError(f"--samples / samples = {samples!r} applies to si only, not {kind}")
    if kind == "si":
        return si(
            f0,
            z,
            0.15 if vtol is None else vtol,  # paper IV-B
            band=(lo, hi),
            zeta_range=None if zeta_range is None else (zlo, zhi),
            impulses=3 if impulses is None else impulses,
            samples=DEFAULT_SAMPLES if samples is None else samples,
            verify_points=verify_points,
        )
    if kind in EI_KINDS:
        v_ei = _check_vtol(0.05 if vtol is None else vtol)
        v: float | None = v_ei
        shaper = ei_hump(f0, z, v_ei, EI_KINDS[kind])
    else:
        v = None if vtol is None else _check_vtol(vtol)
        shaper = {"zv": zv, "zvd": zvd, "zvdd": zvdd}[kind](f0, z)
    nverify = MIN_VERIFY_POINTS if verify_points is None else int(verify_points)
    fd = np.linspace(lo, hi, nverify)
    zd = np.linspace(zlo, zhi, 21) if zhi > zlo else np.array([zlo])
    worst = float(np.max(residual_vibration(shaper, fd[None, :], zd[:, None])))
    return Design(
        shaper=shaper,
        kind=kind,
        freq=f0,
        band=(lo, hi),
        zeta=(zlo, zhi),
        vtol=v,
        worst_residual=worst,
        verify_points=int(fd.size * zd.size),
        samples=None,
    )
