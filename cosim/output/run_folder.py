"""Run folders that are complete or visibly not: summary.json is written last, atomically.

A run writes its MCAP log and figures first and ``summary.json`` last, by a rename, with a
``files`` table (size and SHA-256 of every file the run wrote). A folder whose summary is
missing, or whose files differ from the table, is incomplete: the run was interrupted or
failed, or a file was replaced afterwards. A failing run removes the files it wrote.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from collections.abc import Iterable, Mapping
from typing import Any

from cosim.output import strict_json
from zts_fmu.checks import read_json

__all__ = ["SUMMARY", "file_table", "write_summary_last", "remove_files", "folder_status"]

SUMMARY = "summary.json"


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def file_table(folder: str, names: Iterable[str]) -> dict[str, dict[str, Any]]:
    """name -> {"bytes", "sha256"} of the files of ``names`` present in ``folder``."""
    table = {}
    for name in names:
        path = os.path.join(folder, name)
        if os.path.isfile(path):
            table[name] = {"bytes": os.path.getsize(path), "sha256": _sha256(path)}
    return table


def write_summary_last(folder: str, summary: dict, names: Iterable[str]) -> None:
    """Add the ``files`` table to ``summary`` and write it as summary.json in one rename."""
    summary["files"] = file_table(folder, names)
    final = os.path.join(folder, SUMMARY)
    tmp = os.path.join(folder, f".{SUMMARY}.{os.getpid()}.part")
    try:
        strict_json.dump_file(summary, tmp, indent=2)
        os.replace(tmp, final)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)


def remove_files(folder: str, names: Iterable[str]) -> None:
    """Remove what a failed run wrote (its summary first: the folder is incomplete at once)."""
    for name in [SUMMARY, *names]:
        with contextlib.suppress(FileNotFoundError, IsADirectoryError):
            os.remove(os.path.join(folder, name))


def folder_status(folder: str, must_hold: str | None = None) -> tuple[bool, str]:
    """(complete, reason): whether ``folder`` holds a finished run's files, unchanged.

    ``must_hold``: a file name the summary's table must list (e.g. the MCAP being read).
    """
    path = os.path.join(folder, SUMMARY)
    try:
        summary = read_json(path, SUMMARY)
    except FileNotFoundError:
        return False, f"no {SUMMARY} beside it: the run was interrupted or failed"
    except (OSError, ValueError) as exc:
        return False, f"{SUMMARY} is unreadable ({exc})"
    table = summary.get("files") if isinstance(summary, Mapping) else None
    if not isinstance(table, Mapping):
        return False, f"{SUMMARY} has no files table (written by an older zts, or by hand)"
    if must_hold is not None and must_hold not in table:
        return False, f"{SUMMARY} does not list {must_hold}: it is not this run's file"
    for name, want in table.items():
        if not isinstance(want, Mapping) or os.path.basename(name) != name or name in ("", ".."):
            return False, f"{SUMMARY}'s files table is not one zts wrote (entry {name[:60]!r})"
        full = os.path.join(folder, name)
        if not os.path.isfile(full):
            return False, f"{name} is missing"
        if os.path.getsize(full) != want.get("bytes") or _sha256(full) != want.get("sha256"):
            return False, f"{name} is not the file the run wrote (size or SHA-256 differ)"
    return True, ""
