"""Frequency and damping of the residual vibration from a measured TCP trace (paper IV-A).

The steps follow the seed paper: joint velocities from the TCP velocity through the
Jacobian with the angular velocity taken as zero (eq. 13, here); a rough frequency per
joint from an FFT of the residual vibration and a least-squares fit of the free-vibration
velocity of a second-order system (eq. 14-16) for frequency and damping, with an
uncertainty from the fit's Jacobian (:mod:`zts_fmu.modes.free_vibration`); repeated over
poses for the spread of frequencies (Fig. 8) and the band a robust shaper should cover
(:func:`mode_spread`, here). A shaper for the modes that move the TCP is
:mod:`zts_fmu.modes.tcp_design`. This module re-exports the names of both, so
``zts_fmu.modes.identification`` remains the one place to import identification from.

The robot is passed in as a Jacobian (a callable ``q -> (6, n)`` array, linear rows first,
world-aligned, or an object with a ``jacobian`` method), so this module needs no model.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.checks import finite_positive
from zts_fmu.modes.free_vibration import (
    FFT_AGREEMENT,
    MAX_ZETA,
    MIN_SAMPLES,
    IdentificationError,
    Mode,
    check_time,
    fit_free_vibration,
    free_vibration_velocity,
    known,
)
from zts_fmu.modes.tcp_design import ModeDesign, shaper_product, tcp_mode_design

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
    "shaper_product",
    "MIN_SAMPLES",
    "MAX_ZETA",
    "MIRROR_CORRELATION",
    "FFT_AGREEMENT",
]


MIRROR_CORRELATION = 0.999
"""Two joints' eq. 13 velocities correlated at least this much (|r|) carry one signal: the
later joint mirrors the earlier and is not identifiable on its own."""


class _HasJacobian(Protocol):
    def jacobian(self, q: np.ndarray) -> ArrayLike: ...


Kinematics = Callable[[np.ndarray], ArrayLike] | _HasJacobian
"""A Jacobian callable ``q -> (6, n)`` (linear rows first) or an object with ``jacobian(q)``."""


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
        w0 = known(m.freq_hz) * 2 * math.pi
        return free_vibration_velocity(self.t, w0, known(m.zeta), *known(m.c1_c2))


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
    t, h = check_time(t)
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
    t, _ = check_time(t)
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
    t, h = check_time(t)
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
                    else float(known(found[0].freq_std_hz)),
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
