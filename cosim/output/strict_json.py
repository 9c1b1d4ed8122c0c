"""Strict JSON (RFC 8259) for every command's output: no NaN or Infinity, null and a reason.

Python's ``json`` writes ``NaN``, ``Infinity`` and ``-Infinity`` by default, which strict
parsers (JavaScript's ``JSON.parse``, jq, most other languages) reject. Every command that
prints or writes JSON goes through :func:`dumps`: a non-finite number becomes ``null``, and
the object gets a ``"null_reasons"`` entry mapping the value's path (``variants.ztd.settle_s``,
``values[3]``) to why there is no number. Callers may give their own reasons per path; the
default names the value that was not finite.

Examples
--------
>>> dumps({"a": 1.0, "b": float("nan")})
'{"a": 1.0, "b": null, "null_reasons": {"b": "not a finite number (nan)"}}'
>>> dumps([1.0, float("inf")], reasons={"[1]": "the move never settled"})
'[1.0, null]'
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Mapping
from typing import Any

__all__ = ["REASONS_KEY", "dumps", "dump_file", "to_strict"]

REASONS_KEY = "null_reasons"


def _path(prefix: str, key: object) -> str:
    if isinstance(key, int):
        return f"{prefix}[{key}]"
    return f"{prefix}.{key}" if prefix else str(key)


def to_strict(obj: Any, nulls: dict[str, str] | None = None, prefix: str = "") -> Any:
    """A JSON-ready copy of ``obj`` with every non-finite float replaced by None.

    ``nulls`` (if given) collects path -> the value's repr for each replacement. numpy
    scalars and arrays become Python numbers and lists; tuples become lists.
    """
    if isinstance(obj, bool) or obj is None or isinstance(obj, str | int):
        return obj
    np = sys.modules.get("numpy")  # not imported here: `zts --help` stays free of numpy
    if isinstance(obj, float) or (np is not None and isinstance(obj, np.floating)):
        v = float(obj)
        if math.isfinite(v):
            return v
        if nulls is not None:
            nulls[prefix] = repr(v)
        return None
    if np is not None:
        if isinstance(obj, np.integer):
            return int(obj)
        if isinstance(obj, np.bool_):
            return bool(obj)
        if isinstance(obj, np.ndarray):
            return to_strict(obj.tolist(), nulls, prefix)
    if isinstance(obj, Mapping):
        return {str(k): to_strict(v, nulls, _path(prefix, k)) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_strict(v, nulls, _path(prefix, i)) for i, v in enumerate(obj)]
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"{prefix or 'value'}: {type(obj).__name__} is not JSON-serialisable")


def dumps(obj: Any, *, reasons: Mapping[str, str] | None = None, **kwargs: Any) -> str:
    """``json.dumps`` that never writes NaN or Infinity (RFC 8259).

    Parameters
    ----------
    obj : the value (dicts, lists, numbers, strings, numpy values)
    reasons : path -> why there is no number, for values the caller knows may be missing;
        other non-finite values get "not a finite number (<value>)".
    **kwargs : passed to ``json.dumps`` (indent, sort_keys, ...)

    For a dict, the reasons go under ``"null_reasons"`` (only when something was replaced
    and the caller did not explain it elsewhere); a list or scalar has no room for them.
    """
    nulls: dict[str, str] = {}
    clean = to_strict(obj, nulls)
    if nulls and isinstance(clean, dict):
        given = dict(reasons or {})
        notes = dict(clean.get(REASONS_KEY) or {})
        for path, value in nulls.items():
            notes.setdefault(path, given.get(path) or f"not a finite number ({value})")
        clean[REASONS_KEY] = notes
    return json.dumps(clean, allow_nan=False, **kwargs)


def dump_file(obj: Any, path: str | os.PathLike[str], **kwargs: Any) -> None:
    """Write :func:`dumps` of ``obj`` to ``path`` (UTF-8, newline at the end)."""
    with open(path, "w", encoding="utf-8") as f:
        f.write(dumps(obj, **kwargs) + "\n")
