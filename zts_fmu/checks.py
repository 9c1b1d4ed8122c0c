"""Input checks shared by every package: one wording for a bad value, naming it."""

from __future__ import annotations

import json
import math
import os
from typing import Any

from zts_fmu.errors import ZtdError

__all__ = ["finite_positive", "check_step", "read_json", "parse_json"]

JSON_MAX_BYTES = 16 << 20  # a mode map, a sweep's spec.json, a run's summary.json
JSON_MAX_DEPTH = 64  # nesting of arrays and objects
JSON_MAX_DIGITS = 400  # digits of one number (a double has at most 309 before the point)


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


def _number_guard(text: str) -> float | int:
    if len(text) > JSON_MAX_DIGITS:
        raise ValueError(f"a number of {len(text)} digits (at most {JSON_MAX_DIGITS})")
    return int(text)


def _float_guard(text: str) -> float:
    if len(text) > JSON_MAX_DIGITS:
        raise ValueError(f"a number of {len(text)} characters (at most {JSON_MAX_DIGITS})")
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"{text} is beyond the range of a double")
    return value


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not JSON (RFC 8259 has no NaN or Infinity)")


def _depth_ok(text: str, max_depth: int) -> bool:
    # brackets outside strings, counted before the parser recurses into them
    depth = 0
    in_str = esc = False
    for ch in text:
        if in_str:
            if esc:
                esc = False
            elif ch == "\\":
                esc = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            if depth > max_depth:
                return False
        elif ch in "]}":
            depth -= 1
    return True


def parse_json(
    text: str, what: str, error: type[Exception] = ValueError, max_depth: int = JSON_MAX_DEPTH
) -> Any:
    """Strict JSON text as Python values, guarded: nesting at most ``max_depth``, numbers
    of at most JSON_MAX_DIGITS digits, no NaN or Infinity. Anything else raises ``error``
    naming ``what`` (never a RecursionError, an OverflowError or a 14 TiB allocation)."""
    if not _depth_ok(text, max_depth):
        raise error(f"{what}: nested deeper than {max_depth} levels (not a file zts wrote)")
    try:
        return json.loads(
            text, parse_int=_number_guard, parse_float=_float_guard, parse_constant=_no_constant
        )
    except (ValueError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        raise error(f"{what} is not valid JSON: {' '.join(str(exc).split())}") from None


def read_json(
    path: str | os.PathLike[str],
    what: str,
    error: type[Exception] = ValueError,
    max_bytes: int = JSON_MAX_BYTES,
    max_depth: int = JSON_MAX_DEPTH,
) -> Any:
    """A JSON file read with the guards of :func:`parse_json` and at most ``max_bytes``.

    A missing file is a FileNotFoundError (the caller says what it is for); a file that is
    too large, not UTF-8 or not JSON raises ``error`` naming ``what``.
    """
    with open(path, "rb") as fh:
        data = fh.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise error(f"{what} is larger than {max_bytes >> 20} MB (not a file zts wrote)")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{what} is not UTF-8 text (byte offset {exc.start})") from None
    return parse_json(text, what, error, max_depth)
