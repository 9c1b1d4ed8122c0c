"""A shaper for the modes that carry the TCP's vibration, from one identification: modes
grouped by frequency, each group's TCP amplitude from its joints' fitted free vibrations
(eq. 16, mapped back through the Jacobian), and each group shaped to its share of the
residual target; the design is the product of the group shapers."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.modes.free_vibration import (
    IdentificationError,
    Mode,
    free_vibration_velocity,
    known,
)

if TYPE_CHECKING:
    from zts_fmu.shaping.design import Design
    from zts_fmu.shaping.shaper import Shaper

__all__ = ["ModeDesign", "shaper_product", "tcp_mode_design"]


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
    from zts_fmu.shaping.merge import merge_close_impulses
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
    jac = _checked_jacobian(jacobian, vtol, band_m)
    skipped = [{"joint": m.joint, "reason": m.reason or "no mode"} for m in modes if not m.found]
    found = sorted((m for m in modes if m.found), key=lambda m: known(m.freq_hz))
    if not found:
        raise IdentificationError("no mode found: nothing to design for")
    for m in found:
        if not 1 <= m.joint <= jac.shape[1]:
            raise IdentificationError(
                f"joint {m.joint} is outside the Jacobian's 1..{jac.shape[1]}"
            )
    groups = _frequency_groups(found, group_rtol)
    weights = [_group_tcp_amplitude(jac, g) for g in groups]
    a_max = max(weights)
    # the amplitude a group may keep: vtol of the largest, or the band
    allowed = vtol * a_max if band_m is None else float(band_m)
    kept, shapers = [], []
    for g, a_k in zip(groups, weights, strict=True):
        f, z = _group_mode(jac, g)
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
        band, zr = _group_uncertainty(g, f, z, min_uncertainty)
        d = _shortest_design(kinds, f, z, band, zr, v_k)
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


def _checked_jacobian(jacobian: ArrayLike, vtol: float, band_m: float | None) -> np.ndarray:
    """The Jacobian as a finite 6 x n array, once ``vtol`` and ``band_m`` are checked too."""
    jac = np.asarray(jacobian, dtype=float)
    if jac.ndim != 2 or jac.shape[0] != 6 or not np.all(np.isfinite(jac)):
        raise IdentificationError(f"jacobian must be a finite 6 x n matrix, got {jac.shape}")
    if not (0.0 < float(vtol) < 1.0):
        raise IdentificationError(f"vtol = {vtol!r}: it must be in (0, 1)")
    if band_m is not None and not (math.isfinite(float(band_m)) and float(band_m) > 0.0):
        raise IdentificationError(f"band_m = {band_m!r}: it must be a finite number > 0 m")
    return jac


def _frequency_groups(found: Sequence[Mode], group_rtol: float) -> list[list[Mode]]:
    """Modes in frequency order, grouped: a mode within ``group_rtol`` of a group's first
    frequency joins it (a coupled mode of the arm shows on several joints at one frequency)."""
    groups: list[list[Mode]] = []
    for m in found:
        if groups and known(m.freq_hz) <= known(groups[-1][0].freq_hz) * (1.0 + group_rtol):
            groups[-1].append(m)
        else:
            groups.append([m])
    return groups


def _joint_tcp_amplitude(jac: np.ndarray, m: Mode) -> float:
    """|J_v[:, j]| A_j / (2 pi f_j) [m]: one joint's vibration amplitude at the TCP."""
    gain = float(np.linalg.norm(jac[:3, m.joint - 1]))
    return gain * m.amplitude / (2.0 * math.pi * known(m.freq_hz))


def _group_tcp_amplitude(jac: np.ndarray, g: Sequence[Mode]) -> float:
    """A group's TCP vibration amplitude [m].

    The fitted joint vibrations mapped back to the TCP and summed as vectors (eq. 13
    inverted: J qd = v), peak over one period from the window start, over omega; without
    the fit's coefficients the sum of the joints' amplitudes, an upper bound.
    """
    if any(m.c1_c2 is None for m in g):
        return sum(_joint_tcp_amplitude(jac, m) for m in g)
    f_lo = min(known(m.freq_hz) for m in g)
    tt = np.linspace(0.0, 1.0 / f_lo, 257)
    v = sum(
        np.outer(
            free_vibration_velocity(
                tt, 2 * math.pi * known(m.freq_hz), known(m.zeta), *known(m.c1_c2)
            ),
            jac[:3, m.joint - 1],
        )
        for m in g
    )
    f_g = float(np.mean([known(m.freq_hz) for m in g]))
    return float(np.max(np.linalg.norm(v, axis=1))) / (2.0 * math.pi * f_g)


def _group_mode(jac: np.ndarray, g: Sequence[Mode]) -> tuple[float, float]:
    """A group's frequency [Hz] and damping: its joints' means weighted by their TCP
    amplitudes (equal weights where all are zero)."""
    w = np.array([_joint_tcp_amplitude(jac, m) for m in g])
    w = w / w.sum() if w.sum() > 0 else np.full(len(g), 1.0 / len(g))
    f = float(np.dot(w, [known(m.freq_hz) for m in g]))
    z = float(np.dot(w, [known(m.zeta) for m in g]))
    return f, z


def _group_uncertainty(
    g: Sequence[Mode], f: float, z: float, min_uncertainty: float
) -> tuple[tuple[float, float], tuple[float, float] | None]:
    """The band [Hz] and damping range (None: the damping alone) a group is designed over.

    The band is f (1 -+ u), u = max(its half spread, 2 sigma / f with sigma the
    inverse-variance combination of its joints' fit uncertainties, ``min_uncertainty``);
    the damping range is z +- two combined fit uncertainties.
    """
    fs = [known(m.freq_hz) for m in g]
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
    return band, zr


def _shortest_design(
    kinds: Sequence[str],
    f: float,
    z: float,
    band: tuple[float, float],
    zr: tuple[float, float] | None,
    v_k: float,
) -> Design:
    """The shortest of ``kinds`` whose worst residual over the band and damping range
    meets ``v_k``; where none does, the one of the smallest worst residual."""
    from zts_fmu.shaping.design import design

    best: tuple[tuple[bool, float], Design] | None = None
    for kind in kinds:
        ei_vtol = min(v_k, 0.2) if kind.startswith("ei") else None
        d = design(kind, freq=f, zeta=z, band=band, zeta_range=zr, vtol=ei_vtol)
        ok = d.worst_residual <= v_k
        key = (not ok, d.shaper.duration if ok else d.worst_residual)
        if best is None or key < best[0]:
            best = (key, d)
    assert best is not None  # kinds is not empty
    return best[1]
