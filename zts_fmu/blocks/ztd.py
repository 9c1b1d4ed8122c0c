"""Zero-time-delay shaping of a rest-to-rest profile at a fixed step (offline function).

Follows docs/ztd-discrete.md: compress the planned s(tau), tau in [0, T], by
k = (T - t_acc) / T (paper eq. 11), then convolve with the shaper's impulses evaluated at
their exact times (paper eq. 12). Two rules: "exact" evaluates the profile at every impulse
time; "streaming" sees the profile only through one planner sample per step (at the
compressed clock) and interpolates between samples with cubic Hermite polynomials, as the
clock-driven block does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zts_fmu.blocks.params import (
    MAX_PLANNER_LATENCY,
    ZtdParams,
    check_planner_latency,
    check_t_acc_range,
)
from zts_fmu.checks import check_step
from zts_fmu.errors import ZtdError
from zts_fmu.motion.profiles import Profile
from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "ZtdError",
    "ZtdResult",
    "time_scale",
    "check_t_acc",
    "check_step",
    "check_planner_latency",
    "done_step",
    "impulse_grid",
    "streaming_weights",
    "ztd_shape",
    "delayed_shape",
    "DONE_TOL",
    "MAX_PLANNER_LATENCY",
]

DONE_TOL = 1e-9
"""Tolerance of the done test, in steps (docs/ztd-discrete.md)."""


def check_t_acc(t_acc: float, t_n: float, T: float, *, allow_delay: bool = False) -> float:
    """Validate t_acc [s] against t_n < t_acc < T (paper eq. 11), naming the three values.

    With ``allow_delay`` the generalised range 0 <= t_acc < T holds instead: the shaped
    move then ends at T - t_acc + t_n, a delay of max(0, t_n - t_acc) (t_acc = 0 is
    conventional shaping). The check of zts_fmu.blocks.params.ZtdParams.validate().
    """
    return check_t_acc_range(t_acc, t_n, T, "allowed" if allow_delay else "zero")


def time_scale(T: float, t_acc: float) -> float:
    """k = (T - t_acc) / T, the time compression of paper eq. 11."""
    return (T - t_acc) / T


def done_step(k: float, T: float, t_n: float, h: float, rule: str) -> int:
    """First step n at which the shaped move is done (docs/ztd-discrete.md)."""
    end = k * T + t_n + (h if rule == "streaming" else 0.0)
    return max(0, math.ceil(end / h - DONE_TOL))


def impulse_grid(shaper: Shaper, h: float) -> tuple[list[int], list[float]]:
    """Per impulse (m_i, f_i) of the streaming rule: t_i / h split into whole and fraction."""
    ms: list[int] = []
    fs: list[float] = []
    for t_i in shaper.times.tolist():
        r = t_i / h
        if abs(r - round(r)) < 1e-9:
            ms.append(round(r))
            fs.append(0.0)
        else:
            m = math.floor(r)
            ms.append(m)
            fs.append(r - m)
    return ms, fs


@dataclass(frozen=True)
class ZtdResult:
    """Shaped samples at t'_n = n h, n = 0 .. n_done (inclusive).

    Attributes
    ----------
    t : array, shaped time n h [s]
    s, sd, sdd : arrays, shaped S, dS/dt [1/s], d2S/dt2 [1/s^2]
    k : float, time compression (paper eq. 11)
    t_acc : float [s]
    n_done : int, first step at which the move is done
    end_time : float, n_done h [s]
    rule : str, "exact" or "streaming"
    """

    t: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    sdd: np.ndarray
    k: float
    t_acc: float
    n_done: int
    end_time: float
    rule: str


def _hermite_weights(u: float) -> tuple[tuple[float, float, float, float], ...]:
    """Weights of (y_j, h d_j, y_j+1, h d_j+1) for p(u), p'(u) and p''(u) (unit interval)."""
    u2, u3 = u * u, u * u * u
    w0 = (2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u, -2 * u3 + 3 * u2, u3 - u2)
    w1 = (6 * u2 - 6 * u, 3 * u2 - 4 * u + 1, -6 * u2 + 6 * u, 3 * u2 - 2 * u)
    w2 = (12 * u - 6, 6 * u - 4, -12 * u + 6, 6 * u - 2)
    return w0, w1, w2


def streaming_weights(shaper: Shaper, h: float) -> list[tuple[float, ...]]:
    """Per impulse the 12 Hermite weights of the streaming rule, derivatives scaled by 1/h.

    Order: p (4 weights), p' / h (4), p'' / h^2 (4), each applied to
    (y_j, h d_j, y_j+1, h d_j+1). An impulse on the step grid (f_i = 0) reads its sample
    as the end (u = 1) of the interval before it.
    """
    _, fs = impulse_grid(shaper, h)
    out = []
    for f in fs:
        u = 1.0 if f == 0.0 else 1.0 - f
        w0, w1, w2 = _hermite_weights(u)
        out.append((*w0, *(x / h for x in w1), *(x / (h * h) for x in w2)))
    return out


def ztd_shape(
    profile: Profile,
    shaper: Shaper,
    t_acc: float,
    h: float,
    rule: str = "exact",
    *,
    planner_latency: int = 0,
    allow_delay: bool = False,
    allow_negative: bool = False,
) -> ZtdResult:
    """Zero-time-delay shaped profile at a fixed step, per docs/ztd-discrete.md.

    Parameters
    ----------
    profile : Profile, the planned rest-to-rest s(tau), tau in [0, T]
    shaper : Shaper, impulses A_i at t_i; t_n = shaper.duration
    t_acc : float [s], t_n < t_acc < T (0 <= t_acc < T with ``allow_delay``)
    h : float > 0, step [s]
    rule : "exact" (impulses at exact times) or "streaming" (one planner sample per step
        at tau_m = m h / k, cubic Hermite between samples)
    planner_latency : int >= 0, streaming rule only: steps L between a request and its
        answer; samples 1 .. L - 1 are never asked for, so the block holds the planner at
        rest there (y_m = y_0, d_m = 0 for m < L; docs/ztd-discrete.md)
    allow_delay : bool, accept 0 <= t_acc <= t_n too (paper eq. 11 generalised to minimal
        delay): the move then ends at T - t_acc + t_n >= T, a delay of t_n - t_acc; at
        t_acc = 0 it is ``delayed_shape`` exactly

    Returns
    -------
    ZtdResult
        S_n = sum_i A_i s_acc(n h - t_i) and its derivatives (paper eq. 12) for
        n = 0 .. n_done; the move is done at n_done h, about T - t_acc + t_n.

    Raises
    ------
    ZtdError
        t_acc outside (t_n, T) (outside [0, T) with ``allow_delay``), a non-finite or
        non-positive step, an unknown rule, a planner latency that is not a whole number >= 0.
    """
    p = ZtdParams(shaper, h, t_acc, float(profile.duration), planner_latency,
                  delay="allowed" if allow_delay else "zero",
                  negative="prove" if allow_negative else "refuse").validate()  # fmt: skip
    if rule not in ("exact", "streaming"):
        raise ZtdError(f"rule {rule!r} is not 'exact' or 'streaming'")
    assert p.t_acc is not None and p.T is not None  # given above
    h, T, t_acc, latency = p.h, p.T, p.t_acc, p.planner_latency
    t_n = shaper.duration
    k = time_scale(T, t_acc)  # paper eq. 11
    n_done = done_step(k, T, t_n, h, rule)
    n = np.arange(n_done + 1)
    A = shaper.amplitudes
    S = np.zeros(n.size)
    dS = np.zeros(n.size)
    ddS = np.zeros(n.size)
    if rule == "exact":
        for a_i, t_i in zip(A.tolist(), shaper.times.tolist(), strict=True):
            tau = (n * h - t_i) / k  # planner time of the compressed profile
            s, sd, sdd = profile.evaluate(tau)  # rests at 0 before 0 and at 1 after T
            # paper eq. 12: S(t') = sum A_i s_acc(t' - t_i); s_acc' = s'/k, s_acc'' = s''/k^2
            S += a_i * s
            dS += a_i * sd / k
            ddS += a_i * sdd / (k * k)
    else:
        ms, _ = impulse_grid(shaper, h)
        weights = streaming_weights(shaper, h)
        inv_k = 1.0 / k
        off = max(ms) + 2  # index of sample m = 0 in y, hd
        m_all = np.arange(-off, n_done + 1)
        tau_raw = np.maximum(m_all, 0) * h * inv_k
        y, d, _ = profile.evaluate(np.minimum(tau_raw, T))
        d = np.where(tau_raw >= T, 0.0, d)  # the planner is at rest once tau reaches T
        hd = h * (d * inv_k)  # h times the compressed slope
        hd[m_all < 0] = 0.0
        if latency > 0:  # never requested before the first answer: the planner at rest
            early = (m_all > 0) & (m_all < latency)
            y[early] = y[off]
            hd[m_all < latency] = 0.0
        for a_i, m_i, w in zip(A.tolist(), ms, weights, strict=True):
            j = n - m_i - 1 + off
            yj, dj, yk, dk = y[j], hd[j], y[j + 1], hd[j + 1]
            S += a_i * (w[0] * yj + w[1] * dj + w[2] * yk + w[3] * dk)
            dS += a_i * (w[4] * yj + w[5] * dj + w[6] * yk + w[7] * dk)
            ddS += a_i * (w[8] * yj + w[9] * dj + w[10] * yk + w[11] * dk)
    return ZtdResult(
        t=n * h,
        s=S,
        sd=dS,
        sdd=ddS,
        k=k,
        t_acc=t_acc,
        n_done=n_done,
        end_time=n_done * h,
        rule=rule,
    )


def delayed_shape(profile: Profile, shaper: Shaper, h: float) -> ZtdResult:
    """Conventional shaping of s without compression (k = 1): the move ends at T + t_n.

    The baseline of paper Fig. 1 and Fig. 3: S_n = sum_i A_i s(n h - t_i) (paper eq. 12
    with t_acc = 0).
    """
    h = check_step(h)
    T = float(profile.duration)
    n_done = done_step(1.0, T, shaper.duration, h, "exact")
    n = np.arange(n_done + 1)
    S = np.zeros(n.size)
    dS = np.zeros(n.size)
    ddS = np.zeros(n.size)
    for a_i, t_i in zip(shaper.amplitudes.tolist(), shaper.times.tolist(), strict=True):
        s, sd, sdd = profile.evaluate(n * h - t_i)
        S += a_i * s
        dS += a_i * sd
        ddS += a_i * sdd
    return ZtdResult(
        t=n * h,
        s=S,
        sd=dS,
        sdd=ddS,
        k=1.0,
        t_acc=0.0,
        n_done=n_done,
        end_time=n_done * h,
        rule="exact",
    )
