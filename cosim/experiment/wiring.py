"""One variant's closed loop: wire the master, run it, measure the TCP trace.

The command source is the variant's (cosim.experiment.variants), the plant the scenario's
(cosim.experiment.plants); between them, with ``can.enabled``, CiA 402 drives on a virtual CAN bus.
Every variant is measured the same way (cosim.experiment.metrics) on the tracker's TCP trace.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.experiment.variants import RunDesign, VariantError, variant

if TYPE_CHECKING:
    from cosim.engine.master import Master
    from cosim.experiment.adapters import TcpTracker
    from cosim.experiment.resolved import Setup
    from hil_mock.block import CanServoBlock
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.limits import LimitReport
    from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "VariantRun",
    "wire",
    "run_variant",
    "run_program_variant",
    "fk_rows",
    "command_limits",
    "limit_metrics",
    "run_failure",
    "PROGRAM_TAIL_S",
]

PROGRAM_TAIL_S = 1.0  # record kept after the last move of a program [s]


# a variant's trace columns by the names the run reads them by
_COLUMNS = {
    "command.q_ref": "q_cmd",
    "command.v_ff": "v_ff",
    "command.a_ff": "a_ff",
    "source.s": "s",
    "source.s_dot": "sd",
    "source.s_ddot": "sdd",
    "can.q_ref": "q_drive",
    "can.enabled": "drive_enabled",
}


@dataclass
class VariantRun:
    """One variant's recorded run and its metrics.

    The recorded traces are in ``trace`` (cosim.engine.traces: in memory, or on disk for a run
    that streams them); the attributes t, q_cmd, p_cmd, p_meas, p_true, q_link, qd_link,
    s, sd and can_frames read them whole (a disk trace reads its files at each access:
    long runs read by blocks, ``trace.blocks``).
    """

    name: str
    trace: Any  # cosim.engine.traces.Trace or MemoryTrace
    metrics: dict
    order: list[str]
    events: list
    wall_s: float
    shaper: dict | None = None
    limits: dict | None = None  # zts_fmu.motion.limits.LimitReport.to_dict() of the command
    cpu_s: float | None = None  # CPU time of the whole run_variant (wiring, loop, metrics)

    @property
    def t(self) -> np.ndarray:
        """Times t_n [s] of the rows."""
        return self.trace.times()

    @property
    def q_cmd(self) -> np.ndarray:
        """Joint command (m, nq) [rad]."""
        return self.trace.column("q_cmd")

    @property
    def p_cmd(self) -> np.ndarray:
        """Commanded TCP (m, 3) [m]: forward kinematics of the joint command."""
        return self.trace.column("p_cmd")

    @property
    def p_meas(self) -> np.ndarray:
        """Measured TCP (m, 3) [m], the tracker's with its noise."""
        return self.trace.column("p_meas")

    @property
    def p_true(self) -> np.ndarray:
        """True TCP (m, 3) [m] of the link angles."""
        return self.trace.column("p_true")

    @property
    def q_link(self) -> np.ndarray:
        """Link angles (m, nq) [rad]."""
        return self.trace.column("q_link")

    @property
    def qd_link(self) -> np.ndarray:
        """Link velocities (m, nq) [rad/s]."""
        return self.trace.column("qd_link")

    @property
    def s(self) -> np.ndarray | None:
        """Arc-length setpoint (m,) (None for a variant without one)."""
        return self.trace.column("s")[:, 0] if "s" in self.trace else None

    @property
    def sd(self) -> np.ndarray | None:
        """Its rate dS/dt (m,) [1/s] (None for a variant without one)."""
        return self.trace.column("sd")[:, 0] if "sd" in self.trace else None

    @property
    def can_frames(self) -> list | None:
        """(t, id, flags, dlc, data) of every frame of a run with CAN on, else None."""
        return self.trace.frame_list() if self.trace.has_frames else None


def command_limits(setup: Setup, q: np.ndarray, tcp: np.ndarray | None = None) -> LimitReport:
    """Peaks of the joint setpoints a variant sent, against the scenario's hard limits.

    The one check on what reaches the robot (zts_fmu.motion.limits.sent_command_report):
    differences of the joint setpoints q (m, nq) at the run's step, the rigid robot's
    inverse dynamics of them (RNEA: the joint torques the drives must give if the joints
    were stiff; the flexible plant needs more near its modes), and the TCP's speed and
    acceleration vector (normal part included) from their forward kinematics ``tcp``
    (m, 3), computed here when not given. Never the command source's own s, s_dot, s_ddot.
    """
    from zts_fmu.motion.limits import sent_command_report

    if tcp is None:
        tcp = fk_rows(setup.kinematics, q)
    return sent_command_report(setup.limits, q, setup.h, tcp=tcp,
                               inverse_dynamics=setup.inverse_dynamics)  # fmt: skip


def limit_metrics(rep: LimitReport) -> dict[str, Any]:
    """The scalar limit keys of a variant's metrics (summary.json, --json, the table)."""
    return {
        "peak_path_speed": rep.peak_path_speed,
        "peak_path_acc": rep.peak_path_acc,
        "peak_path_acc_normal": rep.peak_path_acc_normal,
        "limit_ratio": rep.limit_ratio,
        "limits_ok": rep.limits_ok,
        "limits": rep.worst,
    }


def fk_rows(kin: Kinematics, q: np.ndarray, before: tuple | None = None) -> np.ndarray:
    """TCP positions of joint rows (N, nq), in one vectorised pass (Kinematics.positions).

    ``before`` (joint row, TCP position of the row just before q's first, for a trace read
    in blocks) is accepted for the callers that read in blocks; each row's position is its
    own forward kinematics either way.
    """
    return kin.positions(np.asarray(q, dtype=float))


def _fk_blocks(kin, trace):
    """fk_rows of the joint command, block by block (a trace on disk is never read whole)."""
    before = None
    for _lo, _hi, b in trace.blocks(["q_cmd"]):
        q = b["q_cmd"]
        p = fk_rows(kin, q, before)
        before = (q[-1].copy(), p[-1].copy())
        yield p


def _drive_targets(q_sent: np.ndarray, q_drive: np.ndarray) -> np.ndarray:
    """The drives' latched demand at the setpoints' resolution: a demand within one encoder
    count of the setpoint sent at that step is that setpoint (rounded to counts: half a
    count, plus the feedforward's rounding between SYNCs of a slower CAN cycle), anything
    else (a stale, extrapolated or stopping demand) is taken as it is. Differences of raw
    counts would read the rounding as motion: 1 count in 1 ms^2 is 6 rad/s^2."""
    from hil_mock.block import QUANTISATION_RAD

    same = np.abs(q_drive - q_sent) <= 2.0 * QUANTISATION_RAD
    return np.where(same, q_sent, q_drive)


def _streamed_limits(setup, trace) -> LimitReport:
    """command_limits over a trace read in blocks: the same report, bit for bit.

    The joint setpoints the IK sent (``q_cmd``) and, with CAN, what the drives latched
    (``q_drive``, at the setpoints' resolution, ``_drive_targets``) are each checked by
    zts_fmu.motion.limits.SentCommandCheck, the TCP from their forward kinematics; the
    report is the worse of the two (the larger limit ratio).
    """
    from zts_fmu.motion.limits import SentCommandCheck

    def check():
        return SentCommandCheck(setup.limits, setup.h, inverse_dynamics=setup.inverse_dynamics)

    sent = check()
    for _lo, _hi, b in trace.blocks(["q_cmd", "p_cmd"]):
        sent.add(b["q_cmd"], b["p_cmd"])
    rep = sent.report()
    if "q_drive" not in trace:
        return rep
    latched = check()
    before = None
    for _lo, _hi, b in trace.blocks(["q_cmd", "q_drive"]):
        q = _drive_targets(b["q_cmd"], b["q_drive"])
        p = fk_rows(setup.kinematics, q, before)
        before = (q[-1].copy(), p[-1].copy())
        latched.add(q, p)
    drive = latched.report()
    return drive if drive.limit_ratio > rep.limit_ratio else rep


DRIVE_STOPS = ("drive_fault", "emcy", "quick_stop")
"""CAN events after which the drives no longer follow the command (hil_mock.block)."""
NEVER_MOVED = 0.01  # a TCP that moved less than this share of the path did not move
STOPPED_SHORT = 0.1  # ... and one that ends farther than this share from the end stopped


def run_failure(setup: Setup, trace: Any, can_events: list[dict]) -> str | None:
    """Why a variant's run is no move to measure, or None: its drives faulted, quick-stopped
    or were not all enabled at the end, or its TCP never moved or stopped short of the end.

    Such a run is reported as failed with this reason, never with a settle time or as
    within the limits (its trace shows what a stopped arm does, not the command).
    """
    stops = [e for e in can_events if e.get("kind") in DRIVE_STOPS]
    if stops:
        e = stops[0]
        more = f" (and {len(stops) - 1} more)" if len(stops) > 1 else ""
        return (f"the drives stopped: {e['kind']} at t = {e['t']:.3f} s, node {e['node']}: "
                f"{e['detail']}{more}")  # fmt: skip
    if "drive_enabled" in trace:
        last = trace.column("drive_enabled")[-1]
        off = [i + 1 for i, x in enumerate(last) if x < 0.5]
        if off:
            axes = ", ".join(str(i) for i in off)
            return f"drive(s) {axes} not in OPERATION ENABLED at the end of the run"
    p_true = trace.column("p_true")
    p_end = trace.column("p_cmd")[-1]
    L = setup.path.length
    moved = float(np.max(np.linalg.norm(p_true - p_true[0], axis=1)))
    if moved < NEVER_MOVED * L:
        return f"the TCP never moved: {moved * 1e3:.3g} mm of the {L:.3g} m path"
    short = float(np.linalg.norm(p_true[-1] - p_end))
    if short > STOPPED_SHORT * L:
        return f"the TCP stopped {short * 1e3:.4g} mm short of the end point"
    return None


FAILED_NONE = ("settle_s", "settle_true_s", "settle_01mm_s", "settle_01mm_true_s",
               "overshoot_mm", "overshoot_z_mm", "overshoot_y_mm", "overshoot_past_mm",
               "rebound_mm", "residual_mm", "band_margin_mm", "band_margin_01mm_mm")  # fmt: skip
"""The metrics a failed run does not have: it made no move to settle."""


def _plant_and_sensors(setup, m, cmd) -> tuple[str, str]:
    """CAN drives (if on) and the plant after a joint command; (q_link, qd_link). The
    tracker measures the recorded link angles after the run (:func:`tracker_of`): its
    output feeds nothing in the loop."""
    can = setup.settings.can
    q_ref, v_ff, a_ff = cmd.q_ref, cmd.v_ff, cmd.a_ff
    if can is not None:
        # CiA 402 drives on a virtual CAN bus between the controller and the plant: the
        # position setpoint goes over the bus (CSP, 0x607A), with velocity (0x60B1) and
        # acceleration (0x2001) feedforward, so on a clean bus the plant gets the controller's
        # setpoints apart from the encoder quantisation
        from hil_mock.block import CanServoBlock

        m.add(
            CanServoBlock(
                "can",
                axes=setup.kinematics.nq,
                h=setup.h,
                q0=setup.q_start,
                **can.block_options(),
            )
        )
        m.connect(q_ref, "can.q_ref")
        m.connect(v_ff, "can.v_ff")
        m.connect(a_ff, "can.a_ff")
        q_ref, v_ff, a_ff = "can.q_ref", "can.v_ff", "can.a_ff"
    wired = setup.plant.wire(m, q_ref, v_ff, a_ff)
    if can is not None:
        m.connect(wired.q_link, "can.q_actual")  # the drives' encoders
        m.connect(wired.qd_link, "can.qd_actual")
    return wired.q_link, wired.qd_link


def tracker_of(setup: Setup) -> TcpTracker:
    """The scenario's laser tracker, reset (its noise from the first row on)."""
    from cosim.experiment.adapters import TcpTracker

    tracker = setup.settings.tracker
    t = TcpTracker(setup.kinematics, tracker.noise_mm, tracker.seed, name="tracker")
    t.reset()
    return t


def _tracked(setup: Setup, trace) -> None:
    """The tracker's columns p_true and p_meas of a run's trace, from its link angles (in
    blocks, row order: the noise as the block draws it row by row)."""
    tracker = tracker_of(setup)
    noise: list[np.ndarray] = []

    def true_blocks():
        for _lo, _hi, b in trace.blocks(["q_link"]):
            p, p_true = tracker.measure(b["q_link"])
            noise.append(p - p_true)
            yield p_true

    trace.add_column("p_true", true_blocks())

    def measured_blocks():
        for i, (_lo, _hi, b) in enumerate(trace.blocks(["p_true"])):
            yield b["p_true"] + noise[i]

    trace.add_column("p_meas", measured_blocks())


def wire(
    setup: Setup, name: str, design: RunDesign = None, scheme: str = "gauss-seidel"
) -> tuple[Master, Shaper | None, str, str]:
    """The master and blocks of one variant.

    Returns (master, shaper used or None, link-position signal, link-velocity signal).
    """
    from cosim.engine.master import Master

    v = variant(name)
    m = Master(setup.h, scheme=scheme)
    cmd = v.add_source(setup, m, design, scheme)
    q_link, qd_link = _plant_and_sensors(setup, m, cmd)
    # cmd.position (the IK's TCP) is not recorded: nothing reads it, the FK of q_ref is
    # the commanded TCP the metrics use
    m.record(cmd.q_ref, q_link)
    m.record(qd_link)  # link velocities, for the log
    m.record(*(s for s in (cmd.v_ff, cmd.a_ff) if s is not None))  # rates, for the log
    if "can" in m.blocks:  # what the drives latched, and whether they still follow
        m.record("can.q_ref", "can.enabled")
    return m, v.shaper(setup, design), q_link, qd_link


def _close_all(m) -> None:
    for blk in m.blocks.values():  # CAN buses and FMU instances are released here
        close = getattr(blk, "close", None)
        if close is not None:
            close()


def can_bus_metrics(block: CanServoBlock) -> dict[str, Any]:
    """What the modelled CAN wire did in a run (none without wire timing): the measured
    load, cycles with late feedback, the longest queueing delay and feedback latency [s]."""
    w = block.wire_summary()
    if w is None:
        return {}

    def finite(x: float) -> float | None:
        return float(x) if np.isfinite(x) else None  # NaN: no cycle's feedback all came

    return {
        "can_bus_load": float(w["measured_load"]),
        "can_late_cycles": int(w["late_cycles"]),
        "can_queue_delay_max_s": float(w["max_queue_delay_s"]),
        "can_feedback_latency_max_s": finite(w["feedback_latency_max_s"]),
    }


def run_variant(
    setup: Setup,
    name: str,
    design: RunDesign = None,
    *,
    scheme: str = "gauss-seidel",
    trace_dir: str | None = None,
) -> VariantRun:
    """Run one variant's co-simulation and measure it.

    ``design`` is the run-time shaper a variant with ``needs_design`` applies
    (cosim.experiment.designs). With ``trace_dir`` the recorded rows (and CAN frames) are streamed
    to a new folder in it while the run goes (cosim.engine.traces) and the metrics read them back
    in blocks: memory does not grow with the run's length; the caller removes the folder
    (``run.trace.remove()``). Without it the traces stay in memory. The metrics are the same
    either way.

    Raises
    ------
    VariantError
        The co-simulation stopped (naming the block and time) or the variant is unknown.
    """
    from cosim.engine import traces
    from cosim.engine.traces import MemoryTrace, Trace, TraceWriter

    cpu0 = time.process_time()
    m, used, q_link, qd_link = wire(setup, name, design, scheme)
    rename = {**_COLUMNS, q_link: "q_link", qd_link: "qd_link"}
    can = m.blocks.get("can")
    writer = None if trace_dir is None else TraceWriter(trace_dir, name, setup.h, rename)
    sink = None
    if writer is not None:

        def sink(row0, arrays):
            writer.write(row0, arrays)
            if can is not None:  # the frames so far, then forgotten by the block
                writer.write_frames(can.drain_frames())

    frames = None
    can_bus: dict = {}
    can_events: list[dict] = []
    try:
        try:
            res = m.run(setup.n_steps, sink=sink, sink_rows=traces.BLOCK_ROWS)
            if can is not None:  # every variant's setpoints on the wire
                if writer is not None:
                    writer.write_frames(can.drain_frames())
                else:
                    frames = can.frame_log()
                can_bus = can_bus_metrics(can)
                can_events = can.events()
        finally:
            _close_all(m)
        if not res.ok:
            raise VariantError(f"variant {name!r}: {res.error}")
        trace: Trace | MemoryTrace
        if writer is not None:
            trace = writer.finish(res.t.size)
        else:
            sig = {rename.get(k, k): v for k, v in res.signals.items()}
            trace = MemoryTrace(sig, res.t.size, setup.h, frames)
    except BaseException:
        if writer is not None:
            writer.abandon()
        raise
    try:
        _tracked(setup, trace)
        metrics, rep = _measure(setup, name, design, trace, can_events)
        metrics.update(can_bus)
    except BaseException:
        trace.remove()
        raise
    return VariantRun(
        name=name,
        trace=trace,
        metrics=metrics,
        order=res.order,
        events=[e.__dict__ for e in res.events],
        wall_s=res.wall_s,
        shaper=None if used is None else used.to_dict(),
        limits=rep.to_dict(),
        cpu_s=time.process_time() - cpu0,
    )


def _measure(setup, name: str, design, trace, can_events=()) -> tuple[dict, Any]:
    """A variant's metrics from its trace (cosim.experiment.metrics, limits): (metrics,
    LimitReport). A failed run (``run_failure``) has ``failed`` set to its reason, no settle
    metrics and limits_ok false; every run has the key (None: it did not fail)."""
    from cosim.experiment.metrics import move_metrics
    from zts_fmu.motion.paths import path_deviation

    # the commanded TCP of a joint command is its forward kinematics (IK error counts too)
    trace.add_column("p_cmd", _fk_blocks(setup.kinematics, trace))
    p_fk = trace.column("p_cmd")
    dev = path_deviation(setup.path, p_fk).position
    metrics: dict[str, Any] = dict(
        move_metrics(trace.times(), trace.column("p_meas"), p_fk, dev,
                     p_true=trace.column("p_true"))  # fmt: skip
    )
    del p_fk
    rep = _streamed_limits(setup, trace)
    metrics.update(limit_metrics(rep))
    metrics.update(variant(name).run_metrics(setup, design))
    failed = run_failure(setup, trace, list(can_events))
    metrics["failed"] = failed
    if failed is not None:
        metrics.update(dict.fromkeys(FAILED_NONE))
        metrics.update(limits_ok=False, limits="failed")
    return metrics, rep


def run_program_variant(setup: Setup, name: str, design: RunDesign = None) -> dict[str, Any]:
    """Run the scenario's program (moves with dwells) for one variant; metrics per move.

    Each move is a line between consecutive program points, timed like the scenario's
    line (same profile kind and limits). Its arc-length command is computed offline (the
    variant's ``move_command``: ``ztd_shape``, ``delayed_shape`` or the profile itself, all
    at exact impulse times) and played back; path map, IK, plant and tracker run in the
    loop as for the line. Per move: the metrics of cosim.experiment.metrics on the window from its
    start to the next move's start (the dwell is where the weld waits for the settling).
    """
    from cosim.engine.blocks import Playback
    from cosim.engine.master import Master
    from cosim.experiment.adapters import PathIk
    from cosim.experiment.metrics import move_metrics
    from cosim.experiment.variants import Command
    from modelica_like_models.robot import R_TOOL_DOWN
    from zts_fmu.motion.paths import LinePath, path_deviation, program_timeline

    cpu0 = time.process_time()
    v = variant(name)
    if not v.program:
        raise VariantError(
            f"program variant {name!r}: programs run "
            + ", ".join(n for n, x in _variants().items() if x.program)
        )
    h = setup.h
    pts = setup.settings.program.points
    dwell = setup.settings.program.dwells
    paths, commands = [], []
    for i in range(len(pts) - 1):
        path = LinePath(pts[i], pts[i + 1], R_TOOL_DOWN, R_TOOL_DOWN)
        prof = v.move_profile(setup, path.length)
        commands.append(v.move_command(setup, prof, design, path))
        paths.append(path)
    # the one program builder (zts_fmu.motion.paths), the same dwell rule as run_program
    tl = program_timeline(commands, dwell[:-1], h, PROGRAM_TAIL_S)
    starts, ends = tl.starts, tl.ends
    table = np.c_[tl.s, tl.s_dot, tl.s_ddot, tl.segment.astype(float)]
    m = Master(h)
    m.add(
        Playback(
            {"s": table[:, 0], "s_dot": table[:, 1], "s_ddot": table[:, 2], "segment": table[:, 3]},
            name="source",
        )
    )
    ik = m.add(PathIk(paths, setup.kinematics, setup.q_start, name="command"))
    ik.plan(table[:, 0], table[:, 1], table[:, 2], table[:, 3])  # the whole program, at once
    for port in ("s", "s_dot", "s_ddot", "segment"):
        m.connect(f"source.{port}", f"command.{port}")
    q_link, _qd_link = _plant_and_sensors(setup, m, Command())
    m.record("command.q_ref", "command.v_ff", "command.a_ff", q_link)
    try:
        res = m.run(table.shape[0] - 1)
    finally:
        _close_all(m)
    if not res.ok:
        raise VariantError(f"program variant {name!r}: {res.error}")
    p_meas = tracker_of(setup).measure(res[q_link])[0]
    p_fk = fk_rows(setup.kinematics, res["command.q_ref"])
    rep = command_limits(setup, res["command.q_ref"], p_fk)
    moves = []
    for i, path in enumerate(paths):
        lo = starts[i]
        hi = starts[i + 1] if i + 1 < len(paths) else res.t.size
        win = slice(lo, hi)
        dev = path_deviation(path, p_fk[win]).position
        mt = move_metrics(res.t[win], p_meas[win], p_fk[win], dev)
        mt["move_start_s"] = float(res.t[lo])
        mt["move_time_s"] = float(res.t[ends[i]] - res.t[lo])
        moves.append(mt)
    return {
        "moves": moves,
        "program_end_s": float(res.t[ends[-1]]),
        **limit_metrics(rep),
        "settled_end_s": moves[-1]["settle_s"],
        "wall_s": res.wall_s,
        "cpu_s": time.process_time() - cpu0,
        "t": res.t,
        "p_meas": p_meas,
        "p_cmd": p_fk,
        "q_link": res[q_link],
    }


def _variants():
    from cosim.experiment.variants import VARIANTS

    return VARIANTS
