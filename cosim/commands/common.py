"""What the sub-commands share: the one-line argument error, output files and folders, and
the shaper-design flags.

A ZtsError (CliError among them) becomes one line on stderr and exit 2 (cosim.cli).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
from collections.abc import Callable, Iterable, Iterator
from typing import TYPE_CHECKING, Any, NoReturn

from zts_fmu.errors import ZtsError

if TYPE_CHECKING:
    from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "ArgumentParser",
    "CliError",
    "check_out_dir",
    "check_out_file",
    "check_run_dir",
    "clear_run_dir",
    "replace_atomically",
    "add_design_options",
    "shaper_from_args",
    "KINDS",
]

# Kept here as well as in zts_fmu.shaping.design so that building the parser imports no numpy.
KINDS = ("zv", "zvd", "zvdd", "ei", "ei2", "ei3", "si")


ZV_FAMILY = ("zv", "zvd", "zvdd")

class CliError(ZtsError):
    """A bad command-line value found after parsing (exit 2, one line)."""


MAX_INT_FLAG = 2**63 - 1  # an integer flag beyond this is a typo, and overflows numpy


def finite_float(text: str) -> float:
    """argparse type of every float flag: a finite number (nan, inf and 1e999 refused)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text[:60]!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text[:60]!r}")
    return value


def bounded_int(text: str) -> int:
    """argparse type of every integer flag: an integer within +-(2^63 - 1)."""
    if len(text) > 24:
        raise argparse.ArgumentTypeError(f"expected an integer, got {len(text)} characters")
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if abs(value) > MAX_INT_FLAG:
        raise argparse.ArgumentTypeError(f"{text}: beyond the range of a 64-bit integer")
    return value


def number(
    lo: float | None = None, hi: float | None = None, *, lo_open: bool = True
) -> Callable[[str], float]:
    """argparse type: a finite number in (lo, hi] (``lo_open``) or [lo, hi]."""

    def parse(text: str) -> float:
        value = finite_float(text)
        if lo is not None and (value < lo or (lo_open and value == lo)):
            rel = ">" if lo_open else ">="
            raise argparse.ArgumentTypeError(f"{text}: it must be {rel} {lo:g}")
        if hi is not None and value > hi:
            raise argparse.ArgumentTypeError(f"{text}: it must be <= {hi:g}")
        return value

    return parse


class ArgumentParser(argparse.ArgumentParser):
    """argparse with a one-line error and exit status 2, no usage dump.

    Every ``type=float`` flag takes finite numbers only and every ``type=int`` flag 64-bit
    integers (a number check in one place for every command; commands bound further).
    """

    def error(self, message: str) -> NoReturn:  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())}\n")

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # argparse looks every type up in this registry first (argument groups share it)
        self.register("type", float, finite_float)
        self.register("type", int, bounded_int)


def check_out_dir(flag: str, path: str) -> str:
    """An output folder: it exists, or its parent does (then it is created when written).

    A typo deep in a path is an error here rather than a tree of new folders.
    """
    full = os.path.abspath(path)
    if os.path.exists(full) and not os.path.isdir(full):
        raise CliError(f"{flag} {path!r}: it is a file, not a folder")
    parent = full if os.path.isdir(full) else os.path.dirname(full)
    if not os.path.isdir(parent):
        raise CliError(f"{flag} {path!r}: {parent!r} is not an existing folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise CliError(f"{flag} {path!r}: folder {parent!r} is not writable")
    return path


def check_run_dir(flag: str, path: str, *, force: bool = False) -> str:
    """A run folder: as ``check_out_dir``, and empty unless ``force``.

    Results of an earlier run left beside new ones would be read as the new run's, so a
    folder with anything in it is refused; with ``force`` the run replaces what zts wrote
    there (see ``clear_run_dir``) and leaves every other file alone.
    """
    from cosim.output.run_folder import is_run_file

    check_out_dir(flag, path)
    if os.path.isdir(path) and not force:
        entries = sorted(n for n in os.listdir(path) if not is_run_file(n))
        if entries:
            shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
            raise CliError(
                f"{flag} {path!r}: the folder is not empty ({len(entries)} entries: {shown}); "
                "give a new or empty folder, or --force to replace the results zts wrote there"
            )
    return path


def clear_run_dir(path: str, names: Iterable[str]) -> list[str]:
    """Remove the files of ``names`` that zts wrote in folder ``path``; return those removed."""
    removed = []
    for name in names:
        full = os.path.join(path, name)
        if os.path.isfile(full) or os.path.islink(full):
            os.remove(full)
            removed.append(name)
    return removed


def check_out_file(flag: str, path: str, suffix: str | None = None) -> str:
    """An output file: its folder exists and is writable, it is no folder itself."""
    full = os.path.abspath(path)
    if os.path.isdir(full):
        raise CliError(f"{flag} {path!r}: it is a folder; give a file name")
    if suffix is not None and not full.lower().endswith(suffix):
        raise CliError(f"{flag} {path!r}: the file name must end in {suffix}")
    parent = os.path.dirname(full)
    if not os.path.isdir(parent):
        raise CliError(f"{flag} {path!r}: {parent!r} is not an existing folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise CliError(f"{flag} {path!r}: folder {parent!r} is not writable")
    return path


@contextlib.contextmanager
def replace_atomically(path: str) -> Iterator[str]:
    """Yield a temporary name beside ``path``; on success it replaces ``path`` in one step.

    A failure half-way leaves an existing ``path`` as it was.
    """
    stem, ext = os.path.splitext(path)
    tmp = f"{stem}.part-{os.getpid()}{ext}"
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)


# Bounds that keep a design within seconds and memory: the dense grid has 10 x the samples
# points per damping sample, and the C core and FMUs hold at most 32 impulses; SI also keeps
# samples x damping samples x impulses within zts_fmu.shaping.design.SI_WORK_BUDGET.
MAX_IMPULSES = 32


MAX_SAMPLES = 10_000


def add_design_options(parser: argparse.ArgumentParser, *, shaper_flag: bool = False) -> None:
    """Add the shaper-design flags to a parser.

    Flags: --freq F [Hz], --band LO HI [Hz], --zeta Z, --zeta-range LO HI, --vtol V,
    --impulses N, --samples M; with ``shaper_flag`` also --shaper KIND (default "si").
    Defaults are None so that ``shaper_from_args`` applies the paper's case.
    """
    g = parser.add_argument_group("shaper design")
    if shaper_flag:
        g.add_argument(
            "--shaper",
            choices=KINDS,
            default="si",
            metavar="KIND",
            help=f"shaper kind, one of {', '.join(KINDS)} (default si)",
        )
    g.add_argument("--freq", type=float, metavar="F", help="design frequency [Hz] (4.5)")
    g.add_argument(
        "--band",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        help="frequency band [Hz] for SI and the worst V (default freq +-20 %%)",
    )
    g.add_argument("--zeta", type=float, metavar="Z", help="damping ratio (0.05)")
    g.add_argument(
        "--zeta-range",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        help="damping range: SI is designed for its worst case",
    )
    g.add_argument(
        "--vtol",
        type=float,
        metavar="V",
        help="tolerable residual vibration V0 (si 0.15, ei family 0.05)",
    )
    g.add_argument("--impulses", type=int, metavar="N", help="number of SI impulses (3)")
    g.add_argument(
        "--samples", type=int, metavar="M", help="SI frequency samples (paper eq. 9; 31)"
    )


def shaper_from_args(
    args: argparse.Namespace, kind: str | None = None
) -> tuple[Shaper, dict[str, Any]]:
    """Design the shaper the parsed flags ask for.

    Parameters
    ----------
    args : namespace from a parser that had ``add_design_options``
    kind : str or None, shaper kind; default ``args.shaper`` or ``args.kind``, else "si"

    Returns
    -------
    (Shaper, dict): the dict has kind, amplitudes, times [s], duration [s], centroid [s],
    worst_residual, band [Hz], zeta (a number, or [lo, hi] for a range), zeta_range, freq
    [Hz], vtol, impulses, samples, verify_points.
    """
    from zts_fmu.shaping.design import design

    if kind is None:
        kind = getattr(args, "shaper", None) or getattr(args, "kind", None) or "si"
    vtol = getattr(args, "vtol", None)
    if kind in ZV_FAMILY and vtol is not None:
        raise CliError(f"--vtol {vtol!r} applies to si and the ei family, not {kind}")
    zeta, zeta_range = getattr(args, "zeta", None), getattr(args, "zeta_range", None)
    if zeta is not None and zeta_range is not None:
        raise CliError(
            f"--zeta {zeta!r} and --zeta-range {zeta_range[0]!r} {zeta_range[1]!r} contradict "
            "each other: give one"
        )
    impulses = getattr(args, "impulses", None)
    if impulses is not None and impulses > MAX_IMPULSES:
        raise CliError(f"--impulses {impulses}: at most {MAX_IMPULSES} impulses")
    samples = getattr(args, "samples", None)
    if samples is not None and samples > MAX_SAMPLES:
        raise CliError(f"--samples {samples}: at most {MAX_SAMPLES} frequency samples")
    if kind == "si":
        from zts_fmu.shaping.design import DEFAULT_SAMPLES, SI_WORK_BUDGET, si_memory_mb, si_work

        m = DEFAULT_SAMPLES if samples is None else samples
        n = 3 if impulses is None else impulses
        ranged = getattr(args, "zeta_range", None) is not None
        work = si_work(m, n, zeta_range=ranged)
        if work > SI_WORK_BUDGET:
            raise CliError(
                f"si with {m} samples x {n} impulses{' x 5 damping values' if ranged else ''}"
                f" is work {work} (about {si_memory_mb(m, n, zeta_range=ranged):.0f} MB and "
                f"minutes): the budget is {SI_WORK_BUDGET}; 31 samples suffice (the design "
                "adds samples where its dense check needs them)"
            )
    d = design(
        kind,
        freq=getattr(args, "freq", None),
        zeta=getattr(args, "zeta", None),
        band=getattr(args, "band", None),
        zeta_range=getattr(args, "zeta_range", None),
        vtol=getattr(args, "vtol", None),
        impulses=getattr(args, "impulses", None),
        samples=getattr(args, "samples", None),
    )
    return d.shaper, d.to_dict()
