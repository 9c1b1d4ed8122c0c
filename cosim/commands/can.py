"""`zts can demo|drives|eds|dbc`: run the CiA 402 servo mock (master and drives, or drives
alone on any python-can bus), export its EDS and DBC."""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

from cosim.commands.common import CliError, check_out_dir, check_out_file
from cosim.output import strict_json

if TYPE_CHECKING:
    from hil_mock.faults import FaultRule
    from hil_mock.system import CanServoSystem
    from hil_mock.wire import FrameRecord

__all__ = ["register", "run_demo", "run_drives", "run_eds", "run_dbc"]

DEFAULT_RATE_HZ = 250.0  # a rate the default bus carries (6 axes, 1 Mbit/s classic: 62 %)
MAX_CYCLES = 1_000_000  # a virtual run of this many cycles already takes minutes
MAX_REALTIME_S = 3600.0


def _positive(kind: str):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{kind} must be a number, got {text!r}") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{kind} must be a finite number > 0, got {text!r}")
        return value

    return parse


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``demo``, ``drives``, ``eds`` and ``dbc`` to the ``zts can`` group."""
    demo = subparsers.add_parser(
        "demo",
        help="master and CiA 402 drives in CSP on a virtual CAN bus, with faults",
        description="Bring up N CiA 402 drives in cyclic synchronous position mode and run "
        "a rest-to-rest move over a python-can virtual bus, in virtual time (default, "
        "deterministic) or on the wall clock (--realtime).",
    )
    demo.add_argument("--axes", type=int, default=6, help="number of drives (default 6)")
    demo.add_argument(
        "--rate",
        type=_positive("rate"),
        default=DEFAULT_RATE_HZ,
        help=f"SYNC rate [Hz] (default {DEFAULT_RATE_HZ:g}: 6 axes fit 1 Mbit/s classic CAN "
        "at 62 %%; 1000 Hz needs 232 %%, which the demo runs with a warning)",
    )
    demo.add_argument("--duration", type=_positive("duration"), default=2.0, help="run time [s]")
    demo.add_argument("--realtime", action="store_true", help="wall-clock cycle with statistics")
    demo.add_argument(
        "--bitrate", type=_positive("bitrate"), default=1e6, help="modelled bit rate [bit/s]"
    )
    demo.add_argument("--fd", action="store_true", help="model CAN FD with bit-rate switch")
    demo.add_argument(
        "--data-bitrate",
        type=_positive("data bitrate"),
        default=None,
        help="CAN FD data-phase bit rate [bit/s] (default 5e6)",
    )
    demo.add_argument(
        "--faults",
        default=None,
        metavar="SPEC",
        help="e.g. 'drop:node=2,p=0.01;silent:node=4,t=1.0'",
    )
    demo.add_argument("--seed", type=int, default=0, help="seed of the fault decisions")
    demo.add_argument(
        "--velocity-feedforward",
        action="store_true",
        help="send joint velocities as velocity offset 0x60B1 (a second RPDO per drive)",
    )
    demo.add_argument(
        "--strict-load", action="store_true", help="a bus load above 100 %% is an error (exit 2)"
    )
    _bus_arguments(demo, master=True)
    demo.add_argument(
        "--log",
        default=None,
        metavar="FILE",
        help="write the frame log: .log (candump), .asc, .blf, .csv (python-can's writers; "
        "cantools and Wireshark read them)",
    )
    demo.add_argument(
        "--strict",
        action="store_true",
        help="real time: exit 1 when a cycle overran (started more than one period late)",
    )
    _priority_argument(demo, "real time: run the cycle")
    demo.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    demo.set_defaults(func=run_demo)

    drives = subparsers.add_parser(
        "drives",
        help="CiA 402 drives as a process of their own on a python-can bus, until stopped",
        description="Run N CiA 402 drives (node ids 1..N) on any python-can interface on "
        "the wall clock until SIGINT or SIGTERM (or --duration): any CANopen master, ours "
        "(zts can demo --realtime --interface ...) or another, brings them up and drives "
        "them in CSP. On stop the drives enter NMT STOPPED, send a last heartbeat, the "
        "bus is shut down and a summary is printed.",
    )
    drives.add_argument("--axes", type=int, default=6, help="number of drives (default 6)")
    _bus_arguments(drives, master=False)
    drives.add_argument(
        "--faults", default=None, metavar="SPEC", help="faults of the drives' own frames"
    )
    drives.add_argument("--seed", type=int, default=0, help="seed of the fault decisions")
    drives.add_argument(
        "--duration", type=_positive("duration"), default=None, help="stop after this [s]"
    )
    _priority_argument(drives, "serve the drives")
    drives.add_argument("--json", action="store_true", help="print the summary as JSON")
    drives.set_defaults(func=run_drives)

    eds = subparsers.add_parser("eds", help="export the drive's EDS file")
    eds.add_argument("--out", required=True, metavar="DIR", help="directory (or .eds file)")
    eds.set_defaults(func=run_eds)

    dbc = subparsers.add_parser("dbc", help="export a DBC of the PDO mapping")
    dbc.add_argument("--out", required=True, metavar="FILE", help="the .dbc file to write")
    dbc.add_argument("--axes", type=int, default=6, help="number of drives (default 6)")
    # the defaults are what zts run sends: the [can] section's defaults
    dbc.add_argument(
        "--acceleration-feedforward",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="RPDO2 with the acceleration offset 0x2001 too (8 bytes) or without it (4 bytes); "
        "default: as zts run sends (can.acceleration_feedforward's default)",
    )
    dbc.add_argument(
        "--fd",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="CAN FD frames (VFrameFormat StandardCAN_FD) or classic CAN; default: as zts "
        "run sends (can.fd's default)",
    )
    dbc.set_defaults(func=run_dbc)


LOG_SUFFIXES = (".log", ".asc", ".blf", ".csv")


def write_frame_log(path: str, frames: Iterable[FrameRecord]) -> None:
    """Write frame records (t [s], id, flags, dlc, data) with python-can's logger for the
    file's suffix (candump .log, Vector .asc and .blf, .csv)."""
    import can

    from hil_mock.wire import FLAG_EXTENDED, FLAG_FD, FLAG_RTR

    with can.Logger(path) as logger:
        for f in frames:
            logger.on_message_received(
                can.Message(
                    timestamp=f.t,
                    arbitration_id=f.id,
                    is_extended_id=bool(f.flags & FLAG_EXTENDED),
                    is_remote_frame=bool(f.flags & FLAG_RTR),
                    is_fd=bool(f.flags & FLAG_FD),
                    bitrate_switch=bool(f.flags & FLAG_FD),
                    dlc=f.dlc,
                    data=f.data,
                    channel=0,
                )
            )


def _bus_arguments(parser, master: bool) -> None:
    """--interface and --channel (and, for the drives, --bitrate / --fd)."""
    parser.add_argument(
        "--interface",
        default=None if master else "udp_multicast",
        help="python-can interface (udp_multicast, socketcan, ...)"
        + (
            "; with it the master drives drives elsewhere (needs --realtime)"
            if master
            else " (default udp_multicast: every process on this host reaches it)"
        ),
    )
    parser.add_argument(
        "--channel",
        default=None,
        help="the interface's channel (multicast group, vcan0, ...; udp_multicast's default: "
        "python-can's group 239.74.163.2)",
    )
    if not master:
        parser.add_argument(
            "--bitrate", type=_positive("bitrate"), default=None, help="bit rate [bit/s]"
        )
        parser.add_argument("--fd", action="store_true", help="CAN FD")


def _priority_argument(parser, what: str) -> None:
    parser.add_argument(
        "--rt-priority",
        type=int,
        default=None,
        metavar="N",
        help=f"{what} under SCHED_FIFO at priority N (1..99; needs CAP_SYS_NICE): on a "
        "host other jobs keep busy, the fair scheduler otherwise takes whole time slices "
        "from it",
    )


def _quiet_canopen() -> None:
    """canopen logs an SDO abort before it raises it: the error the command prints says it
    in one line, so the log record goes nowhere (a handler of its own keeps it from
    Python's last-resort handler on stderr)."""
    import logging

    logging.getLogger("canopen").addHandler(logging.NullHandler())


def run_drives(args: argparse.Namespace) -> int:
    """Serve drives until SIGINT/SIGTERM or --duration; print a summary."""
    import signal
    import threading

    from hil_mock.rack import DriveRack

    if not 1 <= args.axes <= 126:
        raise CliError(f"--axes must be in 1..126, got {args.axes}")
    if args.interface == "virtual":
        raise CliError(
            "--interface virtual: python-can's virtual bus reaches only this process, so no "
            "master could drive these drives; use udp_multicast (the default) or socketcan "
            "(a vcan), or hil_mock.DriveRack in the master's own process"
        )
    rack = DriveRack(
        args.axes,
        interface=args.interface,
        channel=args.channel,
        bitrate=args.bitrate,
        fd=args.fd,
        faults=args.faults,
        seed=args.seed,
        priority=args.rt_priority,
    )
    stop = threading.Event()
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, lambda *_: stop.set())
    try:
        rack.start()
        ids = f"1..{args.axes}" if args.axes > 1 else "1"
        print(
            f"zts can drives: {args.axes} drives (node ids {ids}) on {args.interface} "
            f"{args.channel}; stop with Ctrl-C",
            file=sys.stderr,
            flush=True,
        )
        out = rack.run(args.duration, stop)
    finally:
        rack.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    faulted = {
        nid: d["error_code"]
        for nid, d in out["drives"].items()
        if d["state"] in ("FAULT", "FAULT REACTION ACTIVE")
    }
    if args.json:
        out["events"] = out["events"][-200:]
        print(strict_json.dumps(out))
    else:
        print(
            f"drives: {out['uptime_s']:.1f} s, {out['frames_sent']} frames sent, "
            f"{out['frames_received']} received"
        )
        for nid, d in out["drives"].items():
            print(
                f"  node {nid}: {d['nmt']}, {d['state']}, {d['syncs']} SYNCs, "
                f"missed SYNC {d['missed_sync']}, missed RPDO {d['missed_rpdo']}, "
                f"discarded {d['discarded_rpdo']}, bursts {d['sync_bursts']}, "
                f"gaps {d['sync_gaps']}, demand limited {d['demand_limited']}, "
                f"error 0x{d['error_code']:04X}"
            )
    return _faulted_status("drives", faulted)


def _faulted_status(command: str, faulted: dict[str, int]) -> int:
    """1, with one line naming them, when drives ended in FAULT; else 0."""
    if not faulted:
        return 0
    which = ", ".join(f"node {nid} (error code 0x{code:04X})" for nid, code in faulted.items())
    print(f"zts can {command}: error: the run ended with drives in FAULT: {which}", file=sys.stderr)
    return 1


def run_demo(args: argparse.Namespace) -> int:
    """Run the demo; print a summary (or one JSON object with --json)."""
    from hil_mock.busmodel import bus_load
    from hil_mock.faults import parse_faults
    from hil_mock.timing import run_realtime, run_virtual

    _check_demo_args(args)
    _quiet_canopen()
    rules = parse_faults(args.faults)  # a bad SPEC fails here, naming the bad part
    load = bus_load(
        args.axes,
        args.rate,
        args.bitrate,
        fd=args.fd,
        data_bitrate=args.data_bitrate,
        error_above_100=args.strict_load,
        feedforward=args.velocity_feedforward,
    )
    system = _demo_system(args, rules)
    if load.warning:
        print(f"zts can demo: warning: {load.warning}", file=sys.stderr)
    try:
        if args.realtime:
            print(f"zts can demo: real time, {args.duration:g} s ...", file=sys.stderr)
            out = run_realtime(system, args.duration, priority=args.rt_priority)
        else:
            out = run_virtual(system, args.duration)
            out["jitter_p99_us"] = None  # virtual time has no jitter
        if args.log is not None:
            write_frame_log(args.log, system.frame_log())
    finally:
        system.close()
    result = _demo_result(out, args.realtime)
    status = 0
    faulted = out["faulted"]
    if out.get("warning"):
        print(f"zts can demo: warning: {out['warning']}", file=sys.stderr)
        if args.strict and out.get("overruns"):
            print(
                f"zts can demo: error: --strict: {out['overruns']} cycles overran",
                file=sys.stderr,
            )
            status = 1
    if args.json:
        reasons = {"rate_hz": "fewer than two cycles: no interval to measure a rate from"}
        print(strict_json.dumps(result, reasons=reasons))
    else:
        _print_demo(result, args.axes)
    return _faulted_status("demo", faulted) or status


def _check_demo_args(args: argparse.Namespace) -> None:
    """The demo's options checked before anything runs (CliError names the bad one)."""
    if not 1 <= args.axes <= 126:
        raise CliError(f"--axes must be in 1..126, got {args.axes}")
    if args.rate * args.duration > MAX_CYCLES:
        raise CliError(
            f"--duration {args.duration:g} s at --rate {args.rate:g} Hz is "
            f"{args.rate * args.duration:.3g} cycles, more than {MAX_CYCLES:g}"
        )
    if args.data_bitrate is not None and not args.fd:
        raise CliError(f"--data-bitrate {args.data_bitrate:g} applies to CAN FD: add --fd")
    if args.interface is not None and not args.realtime:
        raise CliError(
            f"--interface {args.interface}: drives on another bus run on the wall clock, "
            "add --realtime"
        )
    if args.channel is not None and args.interface is None:
        raise CliError(f"--channel {args.channel} needs --interface")
    if args.interface == "virtual":
        raise CliError(
            "--interface virtual: python-can's virtual bus reaches only this process, where "
            "no drives run on it; leave out --interface (master and drives in this process), "
            "or run zts can drives on udp_multicast or socketcan (a vcan)"
        )
    if args.rt_priority is not None:
        from hil_mock.priority import check_priority

        if not args.realtime:
            raise CliError(f"--rt-priority {args.rt_priority} applies to --realtime")
        check_priority(args.rt_priority)
    if args.realtime and args.duration > MAX_REALTIME_S:
        raise CliError(f"--duration {args.duration:g} s: a real-time run lasts at most 1 h")
    if args.log is not None:
        suffix = os.path.splitext(args.log)[1].lower()
        if suffix not in LOG_SUFFIXES:
            raise CliError(
                f"--log {args.log}: unknown frame log format {suffix or '(none)'!r}, "
                f"expected one of {', '.join(LOG_SUFFIXES)}"
            )
        check_out_file("--log", args.log, suffix)


def _demo_system(args: argparse.Namespace, rules: list[FaultRule]) -> CanServoSystem:
    """The demo's system, its fault rules' nodes checked against it."""
    from hil_mock.faults import FAULT_KINDS
    from hil_mock.system import CanServoSystem

    system = CanServoSystem(
        args.axes,
        period_s=1.0 / args.rate,
        bitrate=args.bitrate,
        fd=args.fd,
        data_bitrate=args.data_bitrate,
        faults=rules,
        seed=args.seed,
        realtime=args.realtime,
        velocity_feedforward=args.velocity_feedforward,
        interface=args.interface,
        bus_channel=args.channel,
        wire_timing=not args.realtime,  # virtual time: frames take their bit time
    )
    # warn once the system and its faults are checked: a bad value is then the only line
    for rule in rules:
        master_node = (
            rule.node == system.master.master_id and FAULT_KINDS[rule.kind].scope != "drive"
        )
        if rule.node is not None and rule.node > args.axes and not master_node:
            system.close()
            raise CliError(
                f"--faults {rule.kind}:node={rule.node}: no such node "
                f"(drives 1..{args.axes}, master {system.master.master_id})"
            )
    return system


def _demo_result(out: dict[str, Any], realtime: bool) -> dict[str, Any]:
    """The demo's JSON object from a run's summary: the common figures, the wire's in
    virtual time, the statistics in real time."""
    out["mode"] = "realtime" if realtime else "virtual"
    if out["rate_hz"] is not None:
        out["rate_hz"] = float(out["rate_hz"])
    result = {
        "mode": out["mode"],
        "rate_hz": out["rate_hz"],
        "cycles": out["cycles"],
        "lost_frames": out["lost_frames"],
        "late_feedback": out["late_feedback"],
        "jitter_p99_us": out["jitter_p99_us"],
        "bus_load": out["bus_load"],
        "events": out["events"],
        "final_states": out["final_states"],
        "faulted": out["faulted"],
        "frames": out["frames"],
        "faults_injected": out["faults_injected"],
    }
    result["discarded_rpdo"] = out["discarded_rpdo"]
    if out.get("wire") is not None:
        result["wire"] = out["wire"]  # virtual time: what the modelled wire did
    for extra in (
        "cost_per_cycle_us",
        "feedback_p99_us",
        "jitter_max_us",
        "cycle_cost_p50_us",
        "cycle_cost_p99_us",
    ):
        if extra in out:
            result[extra] = None if out[extra] is None else float(out[extra])
    for extra in (
        "overruns",
        "skipped_cycles",
        "late_cycles",
        "requested_rate_hz",
        "release_delay_s",
        "warning",
    ):
        if extra in out:
            result[extra] = out[extra]
    return result


def _print_demo(result: dict[str, Any], axes: int) -> None:
    """The demo's summary as text: cycles and frames, timing, bus load, events, states."""
    bl = result["bus_load"]
    print(
        f"{result['mode']}: {axes} axes, {result['cycles']} cycles at "
        f"{result['rate_hz'] or float('nan'):.1f} Hz, {result['frames']} frames, "
        f"lost {result['lost_frames']}, "
        f"late feedback {result['late_feedback']}"
    )
    if result["jitter_p99_us"] is not None:
        print(f"period jitter p99 {result['jitter_p99_us']:.0f} us")
    if result.get("late_cycles") is not None and result.get("cycle_cost_p50_us") is not None:
        fb = result.get("feedback_p99_us")
        print(
            f"late cycles {result['late_cycles']} (feedback not all in by 0.8 T), SYNC to all "
            f"feedback p99 {'-' if fb is None else f'{fb:.0f} us'}, cycle cost p50 "
            f"{result['cycle_cost_p50_us']:.0f} us, p99 {result['cycle_cost_p99_us']:.0f} us"
        )
    if result["discarded_rpdo"]:
        print(
            f"discarded RPDOs (stale, outside the window, implausible): {result['discarded_rpdo']}"
        )
    print(
        f"bus load {bl['load_percent']:.1f} % (fits up to {bl['max_rate_hz']:.0f} Hz at 100 %, "
        f"{bl['max_rate_warn_hz']:.0f} Hz at 70 %)"
    )
    w = result.get("wire")
    if w is not None:
        print(
            f"wire: {100 * w['measured_load']:.1f} % busy, late cycles {w['late_cycles']}, "
            f"queueing max {1e3 * w['max_queue_delay_s']:.3f} ms, SYNC latency max "
            f"{1e3 * w['sync_latency_max_s']:.3f} ms, feedback max "
            f"{1e3 * w['feedback_latency_max_s']:.3f} ms, {w['pending']} frames still queued, "
            f"{w['tx_overflow']} refused by a full send queue"
        )
    notable = [e for e in result["events"] if e["kind"] not in ("configured", "fault_injected")]
    for e in notable[:40]:
        print(f"  t={e['t']:.4f} node {e['node']}: {e['kind']} {e['detail']}")
    if len(notable) > 40:
        print(f"  ... {len(notable) - 40} more events")
    print("final states: " + ", ".join(f"{k}: {v}" for k, v in result["final_states"].items()))


def run_eds(args: argparse.Namespace) -> int:
    """Export the EDS; print its path."""
    from hil_mock.od import export_eds

    if args.out.lower().endswith(".eds"):
        check_out_file("--out", args.out)
    else:
        check_out_dir("--out", args.out)
    print(export_eds(args.out))
    return 0


def run_dbc(args: argparse.Namespace) -> int:
    """Export the DBC; print its path."""
    from hil_mock.dbc import export_dbc

    if not 1 <= args.axes <= 126:
        raise CliError(f"--axes must be in 1..126, got {args.axes}")
    check_out_file("--out", args.out, ".dbc")
    acceleration, fd = args.acceleration_feedforward, args.fd
    if acceleration is None or fd is None:
        from hil_mock.config import CanConfig

        runner = CanConfig()  # the runner's [can] defaults: what zts run sends
        acceleration = runner.acceleration_feedforward if acceleration is None else acceleration
        fd = runner.fd if fd is None else fd
    print(export_dbc(args.out, axes=args.axes, acceleration_feedforward=acceleration, fd=fd))
    return 0
