"""Negative-impulse shapers: unity-magnitude ZV and ZVD (Singhose, Seering and Singer).

A unity-magnitude shaper alternates impulses +1, -1, +1, ... (sum 1) and places them so
that the residual vibration of paper eq. 5-7 vanishes at the design mode: UM-ZV (three
impulses, V = 0) lasts T/3 of the damped period T against ZV's T/2; UM-ZVD (five impulses,
V = 0 and dV/dw = 0) 0.73 T against ZVD's T. They are shorter because the command swings
back and forth: they pay in robustness (a wider band of V around the mode) and, on a move,
in headroom (the shaped command may run backwards or exceed a limit). zts runs them only
with that proof made at initialisation (zts_fmu.blocks.sign_proof).

Undamped the times are the published ones (UM-ZV: 0, T/6, T/3; UM-ZVD: 0, 0.08945,
0.36613, 0.64277, 0.73222 of T); with damping they are solved exactly from those by
Newton's method (scipy.optimize.fsolve on C = S = 0, and their derivatives in w for ZVD),
continued in damping.
"""

from __future__ import annotations

import math

import numpy as np

from zts_fmu.errors import ShaperError
from zts_fmu.shaping.shaper import Shaper
from zts_fmu.shaping.spec import check_freq, check_zeta

__all__ = ["um_zv", "um_zvd", "UM_ZVD_UNDAMPED"]

UM_ZVD_UNDAMPED = (0.0, 0.08945, 0.36613, 0.64277, 0.73222)
"""UM-ZVD impulse times over the period, undamped (Singhose, Seering, Singer 1997)."""


def _equations(times: np.ndarray, amps: np.ndarray, w: float, z: float, order: int) -> np.ndarray:
    """C, S of paper eq. 6 (scaled by exp(-z w t_n)) and, for order 1, their w-derivatives."""
    t = np.concatenate(([0.0], times))
    wd = w * math.sqrt(1.0 - z * z)
    decay = np.exp(-z * w * (t[-1] - t))
    cos, sin = np.cos(wd * t), np.sin(wd * t)
    out = [np.sum(amps * decay * cos), np.sum(amps * decay * sin)]
    if order >= 1:
        dd = -z * (t[-1] - t)
        dp = math.sqrt(1.0 - z * z) * t
        out += [np.sum(amps * decay * (dd * cos - dp * sin)),
                np.sum(amps * decay * (dd * sin + dp * cos))]  # fmt: skip
    return np.array(out)


def _solve(freq: float, zeta: float, base: tuple[float, ...], order: int, name: str) -> Shaper:
    from scipy.optimize import fsolve

    f = check_freq(freq)
    z = check_zeta(zeta)
    n = len(base)
    amps = np.array([(-1.0) ** i for i in range(n)])
    w = 2.0 * math.pi * f
    period = 1.0 / f
    x = np.array(base[1:]) * period
    zk = 0.0
    while zk < z:  # continuation in damping: the undamped times start the first solve
        step = min(0.02, z - zk)
        zt = zk + step
        td = period / math.sqrt(1.0 - zt * zt)
        guess = x * (td / (period / math.sqrt(1.0 - zk * zk)))
        xt, _, _, msg = fsolve(_equations, guess, args=(amps, w, zt, order), full_output=True,
                                xtol=1e-14)  # fmt: skip
        res = np.max(np.abs(_equations(xt, amps, w, zt, order)))
        if not res < 1e-10 or np.any(np.diff(np.concatenate(([0.0], xt))) <= 0.0):
            raise ShaperError(f"{name} at {f:g} Hz has no solution beyond zeta = {zk:.4g} "
                              f"(asked {z!r}): {msg}")  # fmt: skip
        x, zk = xt, zt
    if z == 0.0:
        x = np.array(base[1:]) * period
        if order == 0:  # exact undamped UM-ZV: T/6, T/3
            x = np.array([period / 6.0, period / 3.0])
        else:
            x = fsolve(_equations, x, args=(amps, w, 0.0, order), xtol=1e-14)
    res = np.max(np.abs(_equations(x, amps, w, z, order)))
    if not res < 1e-9:
        raise ShaperError(f"{name} at {f:g} Hz, zeta {z:g}: residual {res:.3g} left")
    return Shaper(amps.tolist(), [0.0, *x.tolist()], allow_negative=True, name=name)


def um_zv(freq: float, zeta: float = 0.0) -> Shaper:
    """Unity-magnitude ZV: impulses (1, -1, 1), V = 0 at ``freq`` (T/3 undamped).

    Parameters
    ----------
    freq : float > 0, natural frequency [Hz]
    zeta : float in [0, 1), damping ratio

    Examples
    --------
    >>> round(um_zv(4.5).duration, 4)   # ZV lasts 0.1111 s
    0.0741
    """
    return _solve(freq, zeta, (0.0, 1.0 / 6.0, 1.0 / 3.0), 0, "um_zv")


def um_zvd(freq: float, zeta: float = 0.0) -> Shaper:
    """Unity-magnitude ZVD: impulses (1, -1, 1, -1, 1), V = 0 and dV/dw = 0 at ``freq``
    (0.732 periods undamped, against ZVD's 1)."""
    return _solve(freq, zeta, UM_ZVD_UNDAMPED, 1, "um_zvd")
