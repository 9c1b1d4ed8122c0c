"""The zts command line: one dispatcher, one module per sub-command under cosim.commands.

Each command module defines ``register(subparsers)``, which adds its parser and sets
``func`` (called with the parsed namespace, returns an exit status). Modules import heavy
dependencies inside their functions so that ``zts --help`` stays fast. A ZtsError (bad
input, infeasible request) or an argparse error becomes one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from zts_fmu.errors import ZtsError

__all__ = ["main", "ArgumentParser", "CliError"]

# (group or None, module): groups become `zts GROUP SUB ...`.
COMMAND_MODULES: list[tuple[str | None, str]] = [
    (None, "cosim.commands.design"),
    (None, "cosim.commands.shape"),
    ("fmu", "cosim.commands.fmu_build"),
    ("fmu", "cosim.commands.fmu_plant"),
    (None, "cosim.commands.identify"),
    (None, "cosim.commands.run"),
    ("log", "cosim.commands.log"),
    (None, "cosim.commands.sweep"),
    ("can", "cosim.commands.can"),
]

GROUP_HELP = {
    "fmu": "build the shaper and plant FMUs",
    "log": "inspect MCAP run logs",
    "can": "the virtual-CAN CiA 402 servo mock",
}


class CliError(ZtsError):
    """A bad command-line value found after parsing (exit 2, one line)."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse with a one-line error and exit status 2, no usage dump."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(
        prog="zts",
        description="Zero-time-delay input shaping for rest-to-rest robot motion.",
    )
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
    try:
        return int(func(args) or 0)
    except ZtsError as exc:
        prog = "zts " + " ".join(
            x for x in (args.command, getattr(args, f"{args.command}_command", None)) if x
        )
        msg = " ".join(str(exc).split())  # one line, whatever the message held
        print(f"{prog}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("zts: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
