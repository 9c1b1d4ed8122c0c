"""The proof a shaper with negative impulses needs before it runs: the Python twin of the C
core's (ztd_core.c, prove_signs; ZTD_SIGN_TOL in ztd_core.h).

With every A_i > 0 the shaped arc length S = sum A_i s_acc(t - t_i) (paper eq. 12) is a
convex combination of the compressed profile: monotone, inside [0, 1], never faster nor
harder than it. A negative impulse loses all three, so a negative-impulse shaper (Singhose's
negative input shapers, the any-sign settle design) runs only on a move where the shaped
command itself was checked, sample by sample at step h, as a drive receives it:

- S_n in [-tol, 1 + tol] and S_n >= S_(n-1) - tol, dS/dt >= -tol: never backwards along
  the path, never past its ends (tol = SIGN_TOL);
- L |dS/dt| <= v_path_max and L |d2S/dt2| <= a_path_max, each within (1 + LIMIT_RTOL).

The check is made where the move becomes known and never in a step: the segment form at
``load``, the C core and the shaper FMU at initialisation (built-in profiles). The clock
form, a pose schedule and t_acc "auto" refuse a negative impulse: they have no move to
prove it on. The refusal names the impulse, the limit, the value and its time, in the same
words in Python and C.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from zts_fmu.blocks.common import format_number
from zts_fmu.blocks.ztd import ZtdResult
from zts_fmu.errors import ZtdError
from zts_fmu.shaping.shaper import Shaper

if TYPE_CHECKING:
    from zts_fmu.motion.limits import HardLimits
    from zts_fmu.motion.profiles import Profile

__all__ = ["SIGN_TOL", "LIMIT_RTOL", "has_negative", "negative_impulse", "prove_signs",
           "refuse_negative", "proven_shape"]  # fmt: skip

SIGN_TOL = 1e-9
"""Slack of the monotonicity and range checks [1, 1/s] (ZTD_SIGN_TOL)."""
LIMIT_RTOL = 1e-6
"""A peak up to (1 + LIMIT_RTOL) x its limit holds it (ZTD_LIMIT_RTOL)."""


def has_negative(shaper: Shaper) -> bool:
    """Whether any amplitude is < 0."""
    return bool(np.any(shaper.amplitudes < 0.0))


def negative_impulse(shaper: Shaper) -> str:
    """Who is refused: "impulse 3 (A_3 = -0.5 at t_3 = 0.07 s; 2 negative)" (the most
    negative amplitude, as ztd_core.c's name_negative)."""
    a = shaper.amplitudes
    i = int(np.argmin(a))
    count = int(np.count_nonzero(a < 0.0))
    return (
        f"impulse {i + 1} (A_{i + 1} = {format_number(float(a[i]))} at t_{i + 1} = "
        f"{format_number(float(shaper.times[i]))} s; {count} negative)"
    )


def refuse_negative(shaper: Shaper, why: str) -> ZtdError:
    """The error of a form that cannot prove a negative impulse: ``why`` says what it needs."""
    return ZtdError(f"{negative_impulse(shaper)} is refused: a negative impulse {why}")


def prove_signs(
    shaper: Shaper,
    command: ZtdResult,
    path_length: float,
    v_path_max: float,
    a_path_max: float,
) -> None:
    """Check a negative-impulse shaper's command sample by sample (module doc).

    Parameters
    ----------
    shaper : Shaper, the shaper that made ``command``
    command : ZtdResult of the exact rule at the run's step (zts_fmu.blocks.ztd.ztd_shape),
        samples 0 .. n_done
    path_length : float > 0, L [m]
    v_path_max, a_path_max : float > 0, path speed [m/s] and acceleration [m/s^2] limits

    Raises
    ------
    ZtdError
        The first sample that leaves [0, 1], runs backwards or breaks a limit, naming the
        impulse, what broke, its value, the time and the limit.
    """
    s, sd, sdd = command.s, command.sd, command.sdd
    L = float(path_length)
    bound = 1.0 + LIMIT_RTOL
    prev = np.concatenate(([0.0], s[:-1]))
    checks = (
        ("leaves [0, 1]: S", ~((s >= -SIGN_TOL) & (s <= 1.0 + SIGN_TOL)), s,
         np.where(s < 0.0, 0.0, 1.0)),
        ("runs backwards: S - S_prev", (np.arange(s.size) > 0) & (s < prev - SIGN_TOL),
         s - prev, np.zeros(s.size)),
        ("runs backwards: dS/dt", sd < -SIGN_TOL, sd, np.zeros(s.size)),
        ("breaks the path speed limit: L |dS/dt|", L * np.abs(sd) / v_path_max > bound,
         L * np.abs(sd), np.full(s.size, v_path_max)),
        ("breaks the path acceleration limit: L |d2S/dt2|",
         L * np.abs(sdd) / a_path_max > bound, L * np.abs(sdd), np.full(s.size, a_path_max)),
    )  # fmt: skip
    # the C core checks sample by sample, the first check that fails at a sample wins
    first = [int(np.argmax(bad)) if np.any(bad) else math.inf for _, bad, _, _ in checks]
    n = min(first)
    if n == math.inf:
        return
    what, _, value, limit = checks[first.index(n)]
    n = int(n)
    raise ZtdError(
        f"{negative_impulse(shaper)} is refused: the shaped command {what} = "
        f"{format_number(float(value[n]))} at t = {format_number(float(command.t[n]))} s "
        f"(limit {format_number(float(limit[n]))})"
    )


def proven_shape(
    profile: Profile, shaper: Shaper, t_acc: float, h: float, limits: HardLimits | None
) -> ZtdResult:
    """The exact rule's command (ztd_shape, delay allowed) of a move known in advance; a
    shaper with a negative impulse only with its proof on this move (``prove_signs`` at
    the path speed and acceleration of ``limits``), else the refusal naming the impulse.

    What a run sends for a shaped command it computes before the move, as the segment form
    proves it at ``load``.
    """
    from zts_fmu.blocks.ztd import ztd_shape

    negative = has_negative(shaper)
    r = ztd_shape(profile, shaper, t_acc, h, "exact", allow_delay=True, allow_negative=negative)
    if negative:
        if limits is None or limits.path_speed is None or limits.path_acc is None:
            raise refuse_negative(shaper, "needs the path speed and acceleration limits for "
                                  "its proof")  # fmt: skip
        prove_signs(shaper, r, profile.length, limits.path_speed, limits.path_acc)
    return r
