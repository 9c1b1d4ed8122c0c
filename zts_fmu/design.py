"""Input-shaper design: ZV, ZVD, ZVDD and ZV-D^k, EI and multi-hump EI, and SI (paper eq. 9).

Frequencies are natural frequencies in Hz, damping ratios in [0, 1), times in seconds.
Closed-form designs return a :class:`~zts_fmu.shaper.Shaper`; :func:`si` and the entry
point :func:`design` return a :class:`Design`, which also carries the worst residual
vibration measured on a dense verification grid (not only on the design samples).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from zts_fmu.analysis import residual_vibration
from zts_fmu.errors import ShaperError
from zts_fmu.shaper import Shaper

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
]

KINDS = ("zv", "zvd", "zvdd", "ei", "ei2", "ei3", "si")
EI_KINDS = {"ei": 1, "ei2": 2, "ei3": 3}
DEFAULT_BAND_FRACTION = 0.2  # paper IV-B: 3.6-5.4 Hz around 4.5 Hz is +-20 %
DEFAULT_SAMPLES = 31
VERIFY_FACTOR = 10  # dense verification grid: at least this many times the design samples
MIN_VERIFY_POINTS = 1000
# SI's worst V on the dense grid may exceed V0 by this much before the samples are refined.
SI_VERIFY_SLACK = 1e-4
SI_RANDOM_STARTS = 24  # fallback starts when the structured ones find nothing feasible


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


# ---------------------------------------------------------------- validation


def _check_freq(freq: float) -> float:
    try:
        f = float(freq)
    except (TypeError, ValueError) as exc:
        raise ShaperError(f"frequency {freq!r}: it must be a number in Hz") from exc
    if not (math.isfinite(f) and f > 0.0):
        raise ShaperError(f"frequency {freq!r} Hz: it must be finite and > 0")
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
    alt = [None] * (nz + nh)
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
    """Structured initial guesses: EI-like, ZV-D^(n-2), squeezed and (wide bands) low ones."""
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
    return starts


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
    and analytic gradients, from several starts (EI-like, ZV-D^k, squeezed; on bands of
    +-30 % and wider also one designed at the geometric mean and seeded random ones, which
    are otherwise only a fallback); the shortest feasible result wins, and the search
    stops early once two starts reach the same t_n. With a damping range, V is constrained
    on a grid of damping too, so the design holds for the worst case of the range. The
    result is then checked on a dense grid (>= 10 x the samples); where it exceeds V0 the
    worst points are added to the samples and the design is repeated.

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
    starts : int or None, how many initial guesses to try (default all)

    Returns
    -------
    Design, with ``worst_residual`` on the dense grid

    Raises
    ------
    ShaperError
        On a bad value, or when no n-impulse shaper meets V0 on the band (infeasible).
    """
    from scipy.optimize import minimize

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
    fs = np.linspace(lo, hi, m)
    w_s = np.repeat(2.0 * math.pi * td * fs, zs.size)
    z_s = np.tile(zs, fs.size)
    fd = np.linspace(lo, hi, nverify)
    wd_grid = np.repeat(2.0 * math.pi * td * fd, zdense.size)
    zd_grid = np.tile(zdense, fd.size)
    v02 = v0 * v0
    tmin = 1e-6  # strictly increasing times, paper eq. 4
    amin = 1e-9

    # Linear pieces: sum A = 1, t_{i+1} - t_i >= tmin (times start at t_2; t_1 = 0).
    nt = n - 1
    dmat = np.zeros((nt, n + nt))
    for i in range(nt):
        dmat[i, n + i] = 1.0
        if i > 0:
            dmat[i, n + i - 1] = -1.0
    obj_grad = np.zeros(n + nt)
    obj_grad[-1] = 1.0
    # Upper time bound keeps SLSQP's trial steps away from overflowing exp() terms.
    bounds = [(amin, 1.0)] * n + [(tmin, 10.0 * n)] * nt

    def solve(x0, w, z):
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
                "fun": lambda x: dmat @ x - tmin,
                "jac": (lambda x: dmat),
            },
            {
                "type": "ineq",
                "fun": lambda x: (v02 - v2g(x)[0]) / v02,
                "jac": (lambda x: -v2g(x)[1] / v02),
            },
        ]
        if not use_gradients:
            for c in cons:
                c.pop("jac")
        return minimize(
            lambda x: x[-1],
            x0,
            jac=(lambda x: obj_grad) if use_gradients else None,
            method="SLSQP",
            bounds=bounds,
            constraints=cons,
            options={"maxiter": 300, "ftol": 1e-12},
        )

    guesses = [
        np.concatenate((np.asarray(a, float), np.asarray(t, float)[1:] / td))
        for a, t in _si_starts(n, f0, z_mid, v0, lo, hi)
    ]
    if starts is not None:
        guesses = guesses[: max(1, int(starts))]
    else:
        # Wide bands need shapers far from the structured guesses: seeded random starts
        # (amplitudes on the simplex, times up to n periods) are tried only if those fail.
        rng = np.random.default_rng(0)
        for _ in range(SI_RANDOM_STARTS):
            a = rng.dirichlet(np.ones(n))
            t = np.sort(rng.uniform(0.0, rng.uniform(0.5, n), nt)) + tmin * np.arange(1, n)
            guesses.append(np.concatenate((a, t)))
    # On wide bands (+-30 % and more) local optima multiply: every start is tried.
    wide = (hi - lo) / f0 >= 0.6
    n_structured = len(guesses) - (0 if starts is not None else SI_RANDOM_STARTS)
    best = None
    tried = 0
    for k, x0 in enumerate(guesses):
        if k >= n_structured and best is not None and not wide:
            break  # a structured start succeeded: the random ones are a fallback only
        w_cur, z_cur = w_s, z_s
        agreed = False
        for _refine in range(4):
            tried += 1
            r = solve(x0, w_cur, z_cur)
            x = r.x
            # SLSQP may stop on "positive directional derivative" at a feasible optimum it
            # cannot polish further: judge the point itself, not the status.
            feasible_s = (
                np.all(np.isfinite(x))
                and np.max(_v2_grad(x, n, w_cur, z_cur)[0]) <= v02 * (1 + 1e-6)
                and abs(np.sum(x[:n]) - 1.0) < 1e-8
            )
            if not feasible_s:
                break
            vd = np.sqrt(_v2_grad(x, n, wd_grid, zd_grid)[0])
            if np.max(vd) <= v0 + SI_VERIFY_SLACK:
                if best is not None and abs(x[-1] - best[0][-1]) <= 1e-7:
                    agreed = True  # two starts reached one optimum: take it as the shortest
                if best is None or x[-1] < best[0][-1]:
                    best = (x, float(np.max(vd)))
                break
            # Exchange step: the dense grid's worst points join the samples.
            worst = np.argsort(vd)[-3:]
            w_cur = np.concatenate((w_cur, wd_grid[worst]))
            z_cur = np.concatenate((z_cur, zd_grid[worst]))
            x0 = x
        if agreed and not wide:
            break
    if best is None:
        zdesc = f"zeta = {zlo:g}" if zhi == zlo else f"zeta in [{zlo:g}, {zhi:g}]"
        raise ShaperError(
            f"infeasible SI specification: no {n}-impulse shaper found with V <= {v0:g} on "
            f"{lo:g}-{hi:g} Hz at {zdesc} (widen V0, narrow the band or add impulses)"
        )
    x, worst_v = best
    a = np.clip(x[:n], 0.0, None)
    a = (a / math.fsum(a.tolist())).tolist()
    a[-1] = 1.0 - math.fsum(a[:-1])
    t = [0.0] + (x[n:] * td).tolist()
    shaper = Shaper(a, t, name="si")
    return Design(
        shaper=shaper,
        kind="si",
        freq=f0,
        band=(lo, hi),
        zeta=(zlo, zhi),
        vtol=v0,
        worst_residual=worst_v,
        verify_points=int(wd_grid.size),
        samples=m,
        info={"solves": tried},
    )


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
        v = _check_vtol(0.05 if vtol is None else vtol)
        shaper = ei_hump(f0, z, v, EI_KINDS[kind])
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
