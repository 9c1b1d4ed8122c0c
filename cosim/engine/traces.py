"""Recorded traces of a variant: streamed to files while the run goes, read back by blocks.

A run records a few dozen numbers a step for every variant (joint commands and states,
the tracker's TCP, the arc-length setpoint) and, with CAN on, every frame on the wire.
Held in memory that grows with the run's length (about 0.35 kB a step without CAN, 6 kB
with it). :class:`TraceWriter` appends each block of rows the master hands over
(``Master.loop(sink=...)``) to one raw file per signal, and the frames the CAN block drains
to two more; :class:`Trace` reads a column whole or any range of rows in blocks, so the
metrics, the MCAP log and the figures read what they need and memory stays flat.
:class:`MemoryTrace` has the same interface over arrays in memory (a run without a trace
folder, as tests and sweeps of short runs make).

Files (raw little-endian C arrays, no header, the layout in the :class:`Trace`):
``<signal>.f64`` rows x width; ``frames.rec`` one record a frame (t [s] float64, id
uint32, flags, dlc, data length uint8); ``frames.dat`` the data bytes one after another.
Rows and frames are read back exactly as written (the same float64 values, bit for bit).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import tempfile
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "BLOCK_ROWS",
    "TraceWriter",
    "Trace",
    "MemoryTrace",
    "trace_folder",
    "release_memory",
    "FRAME_DTYPE",
]

BLOCK_ROWS = 4096
"""Rows the master hands over at a time and the readers read at a time (4096 rows of the
widest signal, 6 float64, are 192 kB)."""

FRAME_DTYPE = np.dtype(
    [("t", "<f8"), ("id", "<u4"), ("flags", "u1"), ("dlc", "u1"), ("n", "u1")]
)
"""One CAN frame's record in ``frames.rec`` (its data bytes go to ``frames.dat``)."""

FRAME_BLOCK = 16384  # frames read back at a time (a few MB as Python tuples)


_TIMES: list[Any] = [None, None]  # (rows, h) and the times of the last trace asked


def release_memory() -> None:
    """Collect garbage and give the C heap's free pages back to the system (glibc).

    Writing a long log makes and frees millions of small objects; glibc keeps the freed
    heap (tens of MB after a 600 s run) unless asked to trim it. Elsewhere: collect only.
    """
    import gc

    gc.collect()
    if sys.platform.startswith("linux"):
        import ctypes
        import ctypes.util

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim(0)


def trace_folder(prefix: str = "zts-traces-") -> str:
    """A new private temporary folder for a run's traces (the caller removes it)."""
    return tempfile.mkdtemp(prefix=prefix)


def _frames_of(records: np.ndarray, data: bytes) -> list[tuple]:
    from hil_mock.wire import FrameRecord

    out: list[tuple] = []
    pos = 0
    for t, fid, flags, dlc, n in records.tolist():
        out.append(FrameRecord(t, fid, flags, dlc, data[pos : pos + n]))
        pos += n
    return out


class _TraceBase:
    """What both traces offer: columns, blocks of rows, frames."""

    rows: int
    h: float

    def __contains__(self, name: str) -> bool:
        raise NotImplementedError

    def column(self, name: str) -> np.ndarray:
        raise NotImplementedError

    def _read(self, name: str, lo: int, hi: int) -> np.ndarray:
        raise NotImplementedError

    def frame_blocks(self, size: int | None = None) -> Iterator[list[tuple]]:
        raise NotImplementedError

    frame_count: int = 0
    has_frames: bool = False

    def times(self) -> np.ndarray:
        """t_n = n h [s] of every row (as the master makes them), read-only.

        The variants of a run share one array (the last one made is kept): figures that
        draw several variants against time hold it once, as they did with the arrays in
        memory.
        """
        key = (self.rows, self.h)
        if _TIMES[0] != key:
            t = np.arange(self.rows) * self.h
            t.flags.writeable = False
            _TIMES[:] = [key, t]
        return _TIMES[1]

    def blocks(
        self, names: Sequence[str], rows: int | None = None, *, halo: int = 0
    ) -> Iterator[tuple[int, int, dict[str, np.ndarray]]]:
        """(lo, hi, {name: rows lo - halo' .. hi + halo'}) over every row, ``rows`` at a time.

        ``rows`` defaults to BLOCK_ROWS. With ``halo`` > 0 each block also holds up to
        ``halo`` rows on either side (fewer at the ends of the trace); ``lo`` and ``hi`` are
        the block's own rows and the arrays start at ``max(0, lo - halo)``.
        """
        rows = BLOCK_ROWS if rows is None else rows
        if rows < 1:
            raise ValueError(f"rows = {rows!r}: it must be >= 1")
        for lo in range(0, self.rows, rows):
            hi = min(lo + rows, self.rows)
            a, b = max(0, lo - halo), min(self.rows, hi + halo)
            yield lo, hi, {n: self._read(n, a, b) for n in names}

    def frame_list(self) -> list[tuple]:
        """Every frame as (t [s], id, flags, dlc, data) (a long CAN run: use frame_blocks)."""
        out: list[tuple] = []
        for chunk in self.frame_blocks():
            out.extend(chunk)
        return out

    def remove(self) -> None:
        """Forget the trace (a trace on disk removes its files)."""


@dataclass
class MemoryTrace(_TraceBase):
    """A trace held in memory: name -> array (rows, width), and the frames as a list."""

    arrays: dict[str, np.ndarray]
    rows: int
    h: float
    frames: list | None = None

    def __contains__(self, name: str) -> bool:
        return name in self.arrays

    def column(self, name: str) -> np.ndarray:
        """The whole column (rows, width) of a signal."""
        return self.arrays[name]

    def _read(self, name: str, lo: int, hi: int) -> np.ndarray:
        return self.arrays[name][lo:hi]

    def add_column(self, name: str, blocks: Iterable[np.ndarray]) -> None:
        """A derived column from its blocks in row order."""
        parts = list(blocks)
        self.arrays[name] = np.concatenate(parts) if parts else np.zeros((0, 1))

    @property
    def has_frames(self) -> bool:  # type: ignore[override]
        return self.frames is not None

    @property
    def frame_count(self) -> int:  # type: ignore[override]
        return len(self.frames or ())

    def frame_blocks(self, size: int | None = None) -> Iterator[list[tuple]]:
        """The frames ``size`` (default FRAME_BLOCK) at a time."""
        size = FRAME_BLOCK if size is None else size
        frames = self.frames or []
        for lo in range(0, len(frames), size):
            yield list(frames[lo : lo + size])


@dataclass
class Trace(_TraceBase):
    """A trace on disk (what :meth:`TraceWriter.finish` returns; small, picklable)."""

    folder: str
    rows: int
    h: float
    columns: dict[str, tuple[int, str]] = field(default_factory=dict)  # name -> width, dtype
    frame_count: int = 0
    has_frames: bool = False

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    def _path(self, name: str) -> str:
        return os.path.join(self.folder, f"{name}.f64")

    def _read(self, name: str, lo: int, hi: int) -> np.ndarray:
        width, dtype = self.columns[name]
        dt = np.dtype(dtype)
        count = max(0, hi - lo)
        with open(self._path(name), "rb") as f:
            f.seek(lo * width * dt.itemsize)
            arr = np.fromfile(f, dtype=dt, count=count * width)
        if arr.size != count * width:
            raise OSError(f"trace file {self._path(name)!r} is short: the run's files changed")
        return arr.reshape(count, width)

    def column(self, name: str) -> np.ndarray:
        """The whole column (rows, width) of a signal, read from its file."""
        if name not in self.columns:
            raise KeyError(f"signal {name!r} was not recorded (recorded: {sorted(self.columns)})")
        return self._read(name, 0, self.rows)

    def add_column(self, name: str, blocks: Iterable[np.ndarray]) -> None:
        """A derived column, written block by block in row order."""
        width, dtype, rows = None, "<f8", 0
        with open(self._path(name), "wb") as f:
            for blk in blocks:
                a = np.ascontiguousarray(blk)
                width, dtype = a.shape[1], a.dtype.str
                rows += a.shape[0]
                a.tofile(f)
        if rows != self.rows:
            raise ValueError(f"column {name!r} has {rows} rows, the trace {self.rows}")
        self.columns[name] = (width or 1, dtype)

    def frame_blocks(self, size: int | None = None) -> Iterator[list[tuple]]:
        """The frames ``size`` (default FRAME_BLOCK) at a time, as (t [s], id, flags, dlc,
        data)."""
        size = FRAME_BLOCK if size is None else size
        if not self.frame_count:
            return
        with (
            open(os.path.join(self.folder, "frames.rec"), "rb") as rec,
            open(os.path.join(self.folder, "frames.dat"), "rb") as dat,
        ):
            left = self.frame_count
            while left > 0:
                r = np.fromfile(rec, dtype=FRAME_DTYPE, count=min(size, left))
                if r.size == 0:
                    raise OSError(f"frame file in {self.folder!r} is short")
                left -= r.size
                yield _frames_of(r, dat.read(int(r["n"].sum(dtype=np.int64))))

    def remove(self) -> None:
        """Delete the trace's files (the folder with them)."""
        shutil.rmtree(self.folder, ignore_errors=True)


class TraceWriter:
    """Appends blocks of rows (and CAN frames) to a new folder of trace files.

    Parameters
    ----------
    parent : folder to make the trace's own folder in
    name : a label for it (the variant)
    rename : signal name -> the name to store it under (others keep theirs)
    h : the step [s], for the trace's times
    """

    def __init__(
        self, parent: str, name: str, h: float, rename: Mapping[str, str] | None = None
    ) -> None:
        self.folder = tempfile.mkdtemp(prefix=f"{name}-", dir=parent)
        self.h = float(h)
        self.rename = dict(rename or {})
        self.rows = 0
        self.columns: dict[str, tuple[int, str]] = {}
        self._files: dict[str, Any] = {}
        self._rec: Any = None
        self._dat: Any = None
        self.frame_count = 0
        self.has_frames = False

    def write(self, row0: int, arrays: Mapping[str, np.ndarray]) -> None:
        """Rows row0 .. row0 + m of every recorded signal (the master's sink)."""
        if row0 != self.rows:
            raise ValueError(f"rows from {row0}: the trace has {self.rows}")
        m = None
        for sig, a in arrays.items():
            name = self.rename.get(sig, sig)
            f = self._files.get(name)
            if f is None:
                f = self._files[name] = open(os.path.join(self.folder, f"{name}.f64"), "wb")
                self.columns[name] = (int(a.shape[1]), a.dtype.str)
            np.ascontiguousarray(a).tofile(f)
            m = a.shape[0]
        self.rows += 0 if m is None else m

    def write_frames(self, frames: Sequence[tuple]) -> None:
        """CAN frames (t [s], id, flags, dlc, data) in the order they were on the wire."""
        self.has_frames = True
        if not frames:
            return
        if self._rec is None:
            self._rec = open(os.path.join(self.folder, "frames.rec"), "wb")
            self._dat = open(os.path.join(self.folder, "frames.dat"), "wb")
        rec = np.empty(len(frames), dtype=FRAME_DTYPE)
        rec["t"] = [f[0] for f in frames]
        rec["id"] = [f[1] for f in frames]
        rec["flags"] = [f[2] for f in frames]
        rec["dlc"] = [f[3] for f in frames]
        rec["n"] = [len(f[4]) for f in frames]
        rec.tofile(self._rec)
        self._dat.write(b"".join(bytes(f[4]) for f in frames))
        self.frame_count += len(frames)

    def close(self) -> None:
        """Close the files (idempotent)."""
        for f in [*self._files.values(), self._rec, self._dat]:
            if f is not None:
                with contextlib.suppress(OSError):
                    f.close()
        self._files = {}
        self._rec = self._dat = None

    def finish(self, rows: int) -> Trace:
        """Close the files and give the reader (``rows``: what the master kept)."""
        self.close()
        if rows != self.rows:
            raise ValueError(f"the master kept {rows} rows, the trace has {self.rows}")
        return Trace(
            folder=self.folder,
            rows=rows,
            h=self.h,
            columns=dict(self.columns),
            frame_count=self.frame_count,
            has_frames=self.has_frames,
        )

    def abandon(self) -> None:
        """Close and delete what was written (a run that failed)."""
        self.close()
        shutil.rmtree(self.folder, ignore_errors=True)
