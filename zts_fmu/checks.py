"""Input checks shared by every package: one wording for a bad value, naming it."""

from __future__ import annotations

import math

from zts_fmu.errors import ZtdError

__all__ = ["finite_positive", "check_step"]


def finite_positive(
    value: object, what: str, error: type[Exception] = ValueError, unit: str = ""
) -> float:
    """``value`` as a float if it is a finite real number > 0, else raise ``error``.

    Parameters
    ----------
    value : the value to check (anything float() takes, but a bool or a string)
    what : its name in the message, e.g. "step h" or "--band-mm"
    error : the exception class to raise (the caller's own ValueError subclass)
    unit : written after the value in the message, e.g. "s" or "Hz"

    Raises
    ------
    error
        "<what> = <value> [unit]: it must be a finite number > 0" ("--flag <value>" for a
        command-line flag).

    Examples
    --------
    >>> finite_positive(0.001, "step h", unit="s")
    0.001
    >>> finite_positive(float("nan"), "step h", unit="s")
    Traceback (most recent call last):
    ...
    ValueError: step h = nan s: it must be a finite number > 0
    """
    v = math.nan
    if not isinstance(value, bool | str | bytes):
        try:
            v = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            pass
    if not (math.isfinite(v) and v > 0.0):
        shown = f"{value!r} {unit}" if unit else repr(value)
        sep = " " if what.startswith("--") else " = "  # a command-line flag reads "--x 0"
        raise error(f"{what}{sep}{shown}: it must be a finite number > 0")
    return v


def check_step(h: float) -> float:
    """Validate the step h [s]: finite and > 0."""
    return finite_positive(h, "step h", ZtdError, "s")
