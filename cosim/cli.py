"""The zts command line: one dispatcher, one module per sub-command under cosim.commands.

Each command module defines ``register(subparsers)``, which adds its parser and sets
``func`` (called with the parsed namespace, returns an exit status). Modules import heavy
dependencies inside their functions so that ``zts --help`` stays fast. A ZtsError (bad
input, infeasible request), an OSError on a file the user named, or an argparse error
becomes one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
from collections.abc import Iterable, Iterator
from typing import NoReturn

from zts_fmu._version import __version__
from zts_fmu.errors import ZtsError

__all__ = [
    "main",
    "ArgumentParser",
    "CliError",
    "check_out_dir",
    "check_out_file",
    "check_run_dir",
    "clear_run_dir",
    "replace_atomically",
]

# (group or None, module): groups become `zts GROUP SUB ...`.
COMMAND_MODULES: list[tuple[str | None, str]] = [
    (None, "cosim.commands.design"),
    (None, "cosim.commands.shape"),
    ("fmu", "cosim.commands.fmu_build"),
    ("fmu", "cosim.commands.fmu_plant"),
    (None, "cosim.commands.identify"),
    ("modes", "cosim.commands.modes"),
    (None, "cosim.commands.poses"),
    (None, "cosim.commands.run"),
    ("log", "cosim.commands.log"),
    (None, "cosim.commands.sweep"),
    ("can", "cosim.commands.can"),
    ("ssp", "cosim.commands.ssp"),
]

GROUP_HELP = {
    "fmu": "build the shaper and plant FMUs",
    "log": "inspect MCAP run logs",
    "modes": "mode maps over the workspace: identify over poses, show",
    "can": "the virtual-CAN CiA 402 servo mock",
    "ssp": "systems of FMUs as SSP 1.0 archives: export a scenario, run an SSP",
}


class CliError(ZtsError):
    """A bad command-line value found after parsing (exit 2, one line)."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse with a one-line error and exit status 2, no usage dump."""

    def error(self, message: str) -> NoReturn:  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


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
    check_out_dir(flag, path)
    if os.path.isdir(path) and not force:
        entries = sorted(os.listdir(path))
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


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(
        prog="zts",
        description="Zero-time-delay input shaping for rest-to-rest robot motion.",
    )
    parser.add_argument("--version", action="version", version=f"zts {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=ArgumentParser)
    groups: dict[str, argparse._SubParsersAction] = {}
    for group, module_name in COMMAND_MODULES:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name == module_name:
                continue  # command not built yet
            raise
        target = sub
        if group is not None:
            if group not in groups:
                gp = sub.add_parser(group, help=GROUP_HELP.get(group, group))
                groups[group] = gp.add_subparsers(
                    dest=f"{group}_command", metavar="SUBCOMMAND", parser_class=ArgumentParser
                )
                gp.set_defaults(func=None, _group_parser=gp)
            target = groups[group]
        module.register(target)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        group_parser = getattr(args, "_group_parser", None)
        (group_parser or parser).print_help(sys.stderr)
        return 2
    prog = "zts " + " ".join(
        x for x in (args.command, getattr(args, f"{args.command}_command", None)) if x
    )
    from cosim.interrupts import sigterm_as_interrupt

    try:
        with sigterm_as_interrupt():  # SIGTERM unwinds like Ctrl-C: workers stopped, files kept
            return int(func(args) or 0)
    except ZtsError as exc:
        msg = " ".join(str(exc).split())  # one line, whatever the message held
        print(f"{prog}: error: {msg}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (`zts log summary | head`): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)  # so the exit flush cannot fail again
        os.dup2(devnull, sys.stdout.fileno())
        return 128 + signal.SIGPIPE  # what a tool killed by SIGPIPE reports to the shell
    except OSError as exc:  # a file that cannot be read or written: the user's to fix
        where = f": {exc.filename!r}" if exc.filename else ""
        print(f"{prog}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print("zts: interrupted", file=sys.stderr)
        return 128 + getattr(exc, "signum", 2)


if __name__ == "__main__":
    sys.exit(main())
