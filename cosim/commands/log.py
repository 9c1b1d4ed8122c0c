"""`zts log summary RUN.mcap`: channels, schemas, message counts and time range of a run log."""

from __future__ import annotations

import argparse

from cosim.output import strict_json

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``summary`` under the ``log`` group."""
    p = subparsers.add_parser(
        "summary",
        help="channels, schemas, message counts and time range of an MCAP run log",
        description="Read an MCAP run log (chunk CRCs validated) and print what it holds.",
    )
    p.add_argument("path", metavar="RUN.mcap", help="the MCAP file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the summary of ``args.path``; exit 0."""
    from cosim.output.mcap_log import read_summary

    s = read_summary(args.path)
    s["run_folder"] = _run_folder(args.path)
    if args.json:
        print(strict_json.dumps(s))
        return 0
    if s["start_s"] is None:
        span = "empty"
    elif s["start_utc"] is not None:  # times count from the run's wall-clock start
        span = f"from {s['start_utc']} for {s['duration_s']:.6f} s"
    else:
        span = f"{s['start_s']:.6f} .. {s['end_s']:.6f} s"
    rate = "" if s["log_rate_hz"] is None else f", logged at {s['log_rate_hz']:g} Hz"
    print(
        f"{args.path}: {s['message_count']} messages, time {span}{rate}, written by {s['library']}"
    )
    width = max([len(c["topic"]) for c in s["channels"]] + [5])
    print(f"{'topic':<{width}}  {'schema':<26} {'encoding':<9} {'messages':>9}")
    for c in s["channels"]:
        enc = c["message_encoding"]
        print(f"{c['topic']:<{width}}  {c['schema']:<26} {enc:<9} {c['count']:>9}")
    print("schemas: " + ", ".join(s["schemas"]))
    print("metadata: " + (", ".join(s["metadata"]) or "none"))
    print("attachments: " + (", ".join(s["attachments"]) or "none"))
    return 0


def _run_folder(path: str) -> dict:
    """Whether the MCAP sits in a complete run folder; a warning line on stderr if not."""
    import os
    import sys

    from cosim.output.run_folder import folder_status

    folder = os.path.dirname(os.path.abspath(path))
    complete, reason = folder_status(folder, must_hold=os.path.basename(path))
    if not complete:
        print(f"zts log summary: warning: incomplete run folder: {reason}", file=sys.stderr)
    return {"complete": complete, "reason": reason or None}
