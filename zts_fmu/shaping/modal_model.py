"""The linearised TCP model the any-sign settle design works on: command plus identified modes.

A rest-to-rest move along a path of length L with the shaped arc length S(t) puts the TCP,
to first order, at

    p(t) = p_end + u L (S(t) - 1) + sum_k g_k r_k(t),
    r_k'' + 2 zeta_k w_k r_k' + w_k^2 r_k = -L S''(t)        (w_k = 2 pi f_k),

u the path's unit tangent at its end, (f_k, zeta_k) the modes identified from a measured
trial move (paper eq. 14-16, zts_fmu.modes.identification) and g_k their TCP gains fitted
to that move's measured free vibration (zts_fmu.shaping.settle_design.modal_trace). Near
the end of the path, where the settle band lies, the first term is exact for a line and an
upper bound for an arc (a chord is shorter than its arc). Everything is linear in S, so in
the amplitudes of a shaper applied to a planned profile: the design is a linear program.

The modal coordinates are integrated exactly for an acceleration held over each step
(zero-order hold: exact for the piecewise-constant acceleration of a trapezoid whose knots
lie on the step grid, O(h^2) otherwise).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.errors import ShaperError

__all__ = ["ModalModel", "modal_response", "measured_error", "TRACE_CUTOFF_HZ"]


def _check_modes(modes: Sequence[tuple[float, float]]) -> tuple[tuple[float, float], ...]:
    out = []
    for i, mode in enumerate(modes):
        try:
            f, z = (float(x) for x in mode)
        except (TypeError, ValueError):
            raise ShaperError(f"mode {i + 1} = {mode!r}: it must be (freq_hz, zeta)") from None
        if not (math.isfinite(f) and f > 0.0 and math.isfinite(z) and 0.0 <= z < 1.0):
            raise ShaperError(
                f"mode {i + 1}: frequency {f!r} Hz, damping {z!r}: needs f > 0 and "
                "0 <= zeta < 1"
            )
        out.append((f, z))
    if not out:
        raise ShaperError("the model needs at least one identified (freq_hz, zeta) mode")
    return tuple(out)


@dataclass(frozen=True)
class ModalModel:
    """TCP = command + identified modes driven by the path acceleration (module doc).

    Parameters
    ----------
    modes : sequence of (freq_hz > 0, zeta in [0, 1)), the identified modes
    gains : (k, d) array, mode k's TCP displacement per unit modal coordinate [1]
    direction : (d,) array, the path's tangent at its end (normalised here)
    length : float > 0, path length L [m]
    fit_rms_m : float, what the fit to the measured trace left [m] (information)

    Raises
    ------
    ShaperError
        A bad mode, gains of the wrong shape or not finite, a zero direction, a bad length.
    """

    modes: tuple[tuple[float, float], ...]
    gains: np.ndarray = field(repr=False)
    direction: np.ndarray
    length: float
    fit_rms_m: float = math.nan

    def __post_init__(self) -> None:
        modes = _check_modes(self.modes)
        g = np.array(self.gains, dtype=float)
        if g.ndim == 1:
            g = g[:, None]
        u = np.array(self.direction, dtype=float).reshape(-1)
        if g.shape != (len(modes), u.size) or not np.all(np.isfinite(g)):
            raise ShaperError(
                f"gains must be finite, one row per mode ({len(modes)}) and one column per "
                f"coordinate ({u.size}); got shape {g.shape}"
            )
        norm = float(np.linalg.norm(u))
        if not (math.isfinite(norm) and norm > 0.0):
            raise ShaperError(f"direction {u.tolist()} has no length: give the end tangent")
        length = float(self.length)
        if not (math.isfinite(length) and length > 0.0):
            raise ShaperError(f"length = {self.length!r} m: it must be a finite number > 0")
        g.setflags(write=False)
        u = u / norm
        u.setflags(write=False)
        object.__setattr__(self, "modes", modes)
        object.__setattr__(self, "gains", g)
        object.__setattr__(self, "direction", u)
        object.__setattr__(self, "length", length)

    @property
    def dim(self) -> int:
        """Coordinates of the TCP error (3 for a position)."""
        return int(self.direction.size)

    @classmethod
    def from_trace(
        cls,
        t: ArrayLike,
        p_cmd: ArrayLike,
        p_meas: ArrayLike,
        p_end: ArrayLike,
        t_end: float,
        modes: Sequence[tuple[float, float]],
        length: float,
        direction: ArrayLike | None = None,
    ) -> ModalModel:
        """The gains fitted to a measured trial move (``modal_trace``: least squares of its
        free vibration after ``t_end``); ``direction`` defaults to start -> end of p_cmd."""
        from zts_fmu.shaping.settle_design import modal_trace

        fit = modal_trace(t, p_cmd, p_meas, p_end, t_end, modes)
        cmd = np.asarray(p_cmd, dtype=float)
        u = cmd[-1] - cmd[0] if direction is None else np.asarray(direction, dtype=float)
        return cls(tuple(modes), fit.gains, u, length, fit.fit_rms_m)

    def widened(
        self, freq_scales: Sequence[float], damping_scales: Sequence[float]
    ) -> tuple[ModalModel, ...]:
        """The model with every mode's frequency and damping scaled, one model a pair
        (the robust design holds all of them; the nominal 1.0, 1.0 is included by the
        caller's grid). Damping is capped below 1."""
        out = []
        for fs in freq_scales:
            for zs in damping_scales:
                if not (float(fs) > 0.0 and float(zs) >= 0.0):
                    raise ShaperError(f"scales ({fs!r}, {zs!r}): frequency > 0, damping >= 0")
                modes = tuple((f * float(fs), min(z * float(zs), 0.95)) for f, z in self.modes)
                out.append(ModalModel(modes, self.gains, self.direction, self.length))
        return tuple(out)

    def widened_pairs(self, pairs: Sequence[tuple[float, float]]) -> tuple[ModalModel, ...]:
        """``widened`` at the given (frequency factor, damping factor) points only (a grid
        such as robust_settle.uncertainty_grid)."""
        return tuple(m for fs, zs in pairs for m in self.widened([fs], [zs]))

    def to_dict(self) -> dict:
        """JSON-ready: modes, gains, direction, length [m], fit RMS [m]."""
        return {
            "modes": [{"freq_hz": f, "zeta": z} for f, z in self.modes],
            "gains": self.gains.tolist(),
            "direction": self.direction.tolist(),
            "length_m": self.length,
            "fit_rms_m": None if math.isnan(self.fit_rms_m) else self.fit_rms_m,
        }


def _zoh(freq_hz: float, zeta: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma) of r'' + 2 zeta w r' + w^2 r = u with u held over one step h."""
    from scipy.linalg import expm

    w = 2.0 * math.pi * freq_hz
    m = np.zeros((3, 3))
    m[0, 1] = 1.0
    m[1, 0] = -w * w
    m[1, 1] = -2.0 * zeta * w
    m[1, 2] = 1.0
    e = expm(m * h)
    return e[:2, :2], e[:2, 2]


def modal_response(u_held: np.ndarray, freq_hz: float, zeta: float, h: float) -> np.ndarray:
    """(N + 1, 2): modal position and velocity at samples 0..N from rest, driven by
    u_held[n] over [n h, (n + 1) h) (a linear recursion, scipy.signal.lfilter)."""
    from scipy.signal import lfilter

    phi, gam = _zoh(freq_hz, zeta, h)
    # x_{n+1} = Phi x_n + Gamma u_n: each coordinate is u filtered by C (zI - Phi)^-1 Gamma
    a = [1.0, -float(np.trace(phi)), float(np.linalg.det(phi))]
    u = np.append(np.asarray(u_held, dtype=float), 0.0)  # x_N needs u_0 .. u_{N-1} only
    out = np.zeros((u.size, 2))
    for row in range(2):
        c = np.zeros(2)
        c[row] = 1.0
        # numerator of C adj(zI - Phi) Gamma, in powers of z^-1 (one step of delay)
        adj0 = c @ gam
        adj1 = c @ (np.array([[phi[1, 1], -phi[0, 1]], [-phi[1, 0], phi[0, 0]]]) @ gam)
        b = [0.0, adj0, -adj1]
        out[:, row] = lfilter(b, a, u)  # b_0 = 0: out[n] = x_n, x_0 = 0
    return out


TRACE_CUTOFF_HZ = 20.0
"""Low-pass of the measured trace before superposition [Hz]: well above the arm's modes
(2-11 Hz), well below the tracker's 500 Hz Nyquist; zero phase (forward and backward)."""


def measured_error(p_meas: ArrayLike, p_end: ArrayLike, h: float,
                   cutoff_hz: float = TRACE_CUTOFF_HZ) -> np.ndarray:  # fmt: skip
    """The measured trial move's TCP error p_meas - p_end [m], (N, d), tracker noise
    low-passed without phase (4th-order Butterworth, scipy.signal.sosfiltfilt, applied
    about the first sample so the rest before the move stays at rest)."""
    from scipy.signal import butter, sosfiltfilt

    p = np.asarray(p_meas, dtype=float)
    if p.ndim == 1:
        p = p[:, None]
    e = p - np.asarray(p_end, dtype=float).reshape(-1)
    if p.shape[0] < 64 or not np.all(np.isfinite(e)):
        raise ShaperError(f"the measured trace needs >= 64 finite samples, got {p.shape[0]}")
    nyq = 0.5 / float(h)
    if not 0.0 < float(cutoff_hz) < nyq:
        raise ShaperError(f"cutoff_hz = {cutoff_hz!r}: it must lie in (0, {nyq:g}) Hz")
    sos = butter(4, float(cutoff_hz) / nyq, output="sos")
    # pad with the rest value before the move (no edge transient there)
    pad = np.repeat(e[:1], 256, axis=0)
    out = sosfiltfilt(sos, np.vstack([pad, e]), axis=0)[256:]
    return out
