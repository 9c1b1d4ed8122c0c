# PYTHON_ARGCOMPLETE_OK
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

from cosim.commands.common import ArgumentParser
from zts_fmu._version import __version__
from zts_fmu.errors import ZtsError

__all__ = ["main", "entry", "build_parser"]

# (group or None, module): groups become `zts GROUP SUB ...`.
COMMAND_MODULES: list[tuple[str | None, str]] = [
    (None, "cosim.commands.design"),
    (None, "cosim.commands.shape"),
    ("fmu", "cosim.commands.fmu_build"),
    ("fmu", "cosim.commands.fmu_plant"),
    ("fmu", "cosim.commands.fmu_info"),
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
    "fmu": "build the shaper and plant FMUs, describe any FMU",
    "log": "inspect MCAP run logs",
    "modes": "mode maps over the workspace: identify over poses, show",
    "can": "the virtual-CAN CiA 402 servo mock",
    "ssp": "systems of FMUs as SSP 1.0 archives: export a scenario, run an SSP",
}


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
    if argv is None and "_ARGCOMPLETE" in os.environ:  # a shell asks for completions
        import argcomplete  # (eval "$(register-python-argcomplete zts)" in bash or zsh)

        argcomplete.autocomplete(parser)
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        group_parser = getattr(args, "_group_parser", None)
        (group_parser or parser).print_help(sys.stderr)
        return 2
    prog = "zts " + " ".join(
        x for x in (args.command, getattr(args, f"{args.command}_command", None)) if x
    )
    from cosim.engine.interrupts import sigterm_as_interrupt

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
    except (Exception, RecursionError, MemoryError) as exc:  # a bug of zts, not of the input
        if os.environ.get("ZTS_DEBUG"):
            raise
        msg = " ".join(str(exc).split())[:300]
        print(
            f"{prog}: internal error: {type(exc).__name__}: {msg} (a bug of zts: please "
            "report it with the command; ZTS_DEBUG=1 shows the traceback)",
            file=sys.stderr,
        )
        return 1


def entry() -> None:
    """The ``zts`` console script: :func:`main`, and after a signal an exit that cannot hang.

    After Ctrl-C or SIGTERM every command has unwound (its workers stopped, its files
    complete or removed); what is left are interpreter-exit joins of pool threads that may
    wait on pipes to killed workers. So the streams are flushed and the process ends at once.
    """
    rc = main()
    if rc >= 128:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(rc)
    sys.exit(rc)


if __name__ == "__main__":
    entry()
