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
import shutil
from collections.abc import Iterable, Iterator, Mapping
from typing import Any

from cosim.output import strict_json
from zts_fmu.checks import read_json
from zts_fmu.errors import ZtsError

__all__ = [
    "SUMMARY",
    "LOCK",
    "FolderLocked",
    "file_table",
    "write_summary_last",
    "remove_files",
    "folder_status",
    "locked_folder",
    "staged_run",
    "moved_paths",
    "is_run_file",
]

SUMMARY = "summary.json"
LOCK = ".zts-lock"
STAGING = ".zts-new"


class FolderLocked(ZtsError):
    """Another run holds the folder's lock file (exit 2, naming it)."""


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


def _holder(lock: str) -> int | None:
    """The pid written in a lock file, or None (unreadable, or not a number)."""
    try:
        with open(lock, encoding="ascii", errors="replace") as f:
            return int(f.read(32).split()[0])
    except (OSError, ValueError, IndexError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's live process
    return True


@contextlib.contextmanager
def locked_folder(folder: str, flag: str = "--out") -> Iterator[str]:
    """Hold ``folder``'s lock file (created with O_EXCL) for the block; the folder is made.

    A second run into the same folder finds the lock and gets a FolderLocked naming it and
    its holder's pid; a lock left by a run that was killed (its pid is gone) is taken over.
    The lock goes when the block is left, however it is left.
    """
    created = not os.path.isdir(folder)
    os.makedirs(folder, exist_ok=True)
    lock = os.path.join(folder, LOCK)
    for attempt in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            break
        except FileExistsError:
            pid = _holder(lock)
            if attempt == 0 and pid is not None and pid != os.getpid() and not _alive(pid):
                with contextlib.suppress(FileNotFoundError):
                    os.remove(lock)  # a killed run's lock: take it over (once)
                continue
            who = f"process {pid}" if pid is not None else "another run"
            raise FolderLocked(
                f"{flag} {folder!r} is locked by {lock!r} ({who} is writing there): wait for "
                "it to finish, or give another folder"
            ) from None
    try:
        with os.fdopen(fd, "w", encoding="ascii") as f:
            f.write(f"{os.getpid()}\n")
        yield folder
    finally:
        with contextlib.suppress(FileNotFoundError):
            if _holder(lock) in (os.getpid(), None):
                os.remove(lock)
        if created:  # a folder this run made and left empty (it failed): gone again
            with contextlib.suppress(OSError):
                os.rmdir(folder)


def is_run_file(name: str) -> bool:
    """A name zts itself keeps in a run folder beside the results (the lock, staging)."""
    return name == LOCK or name.startswith(STAGING)


@contextlib.contextmanager
def staged_run(folder: str, names: Iterable[str]) -> Iterator[str]:
    """Yield a staging folder inside ``folder`` for a run that replaces an earlier one.

    The new run writes there; only when the block ends normally (the new run is complete,
    its summary.json written) do its files replace the old run's: the old summary goes
    first (the folder reads as incomplete at once), then every file of ``names`` the old
    run wrote, then the new files, the new summary.json last (its ``run_dir`` and ``mcap``
    rewritten to the folder). A failed or interrupted run leaves the old run as it was.
    Files that are not the run's stay.
    """
    staging = os.path.join(folder, f"{STAGING}-{os.getpid()}")
    shutil.rmtree(staging, ignore_errors=True)
    os.makedirs(staging)
    try:
        yield staging
        if not os.path.isfile(os.path.join(staging, SUMMARY)):
            return  # no complete new run: the old one stays
        summary = read_json(os.path.join(staging, SUMMARY), SUMMARY)
        remove_files(folder, names)
        for name in summary.get("files", {}):
            os.replace(os.path.join(staging, name), os.path.join(folder, name))
        summary = moved_paths(summary, os.path.abspath(staging), os.path.abspath(folder))
        tmp = os.path.join(folder, f".{SUMMARY}.{os.getpid()}.part")
        strict_json.dump_file(summary, tmp, indent=2)
        os.replace(tmp, os.path.join(folder, SUMMARY))
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def moved_paths(obj: Any, old: str, new: str) -> Any:
    """``obj`` with every string path under folder ``old`` moved to folder ``new``."""
    if isinstance(obj, str):
        if obj == old or obj.startswith(old + os.sep):
            return new + obj[len(old) :]
        return obj
    if isinstance(obj, dict):
        return {k: moved_paths(v, old, new) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(moved_paths(v, old, new) for v in obj)
    return obj
