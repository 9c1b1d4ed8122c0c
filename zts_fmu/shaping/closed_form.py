"""Shapers of known form: ZV, ZVD, ZVDD and ZV-D^k in closed form, EI and multi-hump EI
(closed form undamped, solved by continuation in damping).

Frequencies are natural frequencies in Hz, damping ratios in [0, 1), times in seconds.
"""

from __future__ import annotations

import math

import numpy as np

from zts_fmu.errors import ShaperError
from zts_fmu.shaping.analysis import residual_vibration
from zts_fmu.shaping.shaper import Shaper
from zts_fmu.shaping.spec import check_freq, check_vtol, check_zeta, damped_period

__all__ = ["zv_dk", "zv", "zvd", "zvdd", "ei_hump", "ei"]


# ---------------------------------------------------------------- ZV family (closed forms)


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
    f = check_freq(freq)
    z = check_zeta(zeta)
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
    td = damped_period(f, z)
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


def _cs(a: np.ndarray, t: np.ndarray, w: float, z: float) -> tuple[float, float, float, float]:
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


def _ei_residuals(x: np.ndarray, humps: int, vtol: float, w0: float, z: float) -> np.ndarray:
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

    f = check_freq(freq)
    z = check_zeta(zeta)
    v = check_vtol(vtol)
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
