"""Near-duplicate impulses merged: products of shapers for nearby modes and SI solutions
whose impulses converged together carry terms that cost a step and add no design freedom."""

from __future__ import annotations

import math

import numpy as np

from zts_fmu.errors import ShaperError
from zts_fmu.shaping.shaper import Shaper

__all__ = ["merge_close_impulses"]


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
