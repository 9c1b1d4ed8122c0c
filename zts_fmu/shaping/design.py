"""Every shaper design by name: the kinds (ZV, ZVD, ZVDD, EI, multi-hump EI, SI by paper
eq. 9) and :func:`design`, which designs one and measures its worst residual vibration on a
dense grid over the band (not only on the design samples).

The designs live by topic and are re-exported here, where the rest of the project imports
them: the closed forms and the EI family in :mod:`zts_fmu.shaping.closed_form`, SI in
:mod:`zts_fmu.shaping.si`, the specification checks and the :class:`Design` value in
:mod:`zts_fmu.shaping.spec`, merging near-duplicate impulses in
:mod:`zts_fmu.shaping.merge`. Frequencies are natural frequencies in Hz, damping ratios in
[0, 1), times in seconds.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from zts_fmu.errors import ShaperError
from zts_fmu.shaping.analysis import residual_vibration
from zts_fmu.shaping.closed_form import ei, ei_hump, zv, zv_dk, zvd, zvdd
from zts_fmu.shaping.merge import merge_close_impulses
from zts_fmu.shaping.si import (
    DEFAULT_SAMPLES,
    SI_MERGE_GAP_PERIODS,
    SI_WORK_BUDGET,
    si,
    si_memory_mb,
    si_work,
)
from zts_fmu.shaping.spec import (
    DEFAULT_BAND_FRACTION,
    MIN_VERIFY_POINTS,
    VERIFY_FACTOR,
    Design,
    check_vtol,
    check_zeta,
    check_zeta_range,
    resolve_band,
)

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
        zlo, zhi = check_zeta_range(zeta_range)
        z = 0.5 * (zlo + zhi) if zeta is None else check_zeta(zeta)
    else:
        z = 0.05 if zeta is None else check_zeta(zeta)  # paper IV-B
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
        v_ei = check_vtol(0.05 if vtol is None else vtol)
        v: float | None = v_ei
        shaper = ei_hump(f0, z, v_ei, EI_KINDS[kind])
    else:
        v = None if vtol is None else check_vtol(vtol)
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
