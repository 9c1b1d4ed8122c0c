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


def command_limits(
    setup: Setup,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    *,
    s_dot: np.ndarray | None = None,
    s_ddot: np.ndarray | None = None,
    length: float | None = None,
    tcp: np.ndarray | None = None,
) -> LimitReport:
    """Peaks of a variant's joint command against the scenario's hard limits.

    The torque is the rigid robot's inverse dynamics of (q, qd, qdd) (RNEA: the joint
    torques the drives must give if the joints were stiff; the flexible plant needs more
    near its modes). Path speed and acceleration: from the arc-length command where there
    is one (length |dS/dt|, length |d2S/dt2|, exact), else from the commanded TCP
    positions by central differences (joint- and Cartesian-shaped baselines).
    """
    from zts_fmu.motion.limits import command_report, joint_command_report

    if s_dot is not None:
        assert s_ddot is not None and length is not None  # given with s_dot
        tau = setup.inverse_dynamics(q, qd, qdd)
        return command_report(
            setup.limits,
            path_speed=length * np.abs(s_dot),
            path_acc=length * np.abs(s_ddot),
            qd=qd,
            qdd=qdd,
            tau=tau,
        )
    return joint_command_report(
        setup.limits, q, setup.h, qd=qd, qdd=qdd, tcp=tcp,
        inverse_dynamics=setup.inverse_dynamics,
    )  # fmt: skip


def limit_metrics(rep: LimitReport) -> dict[str, Any]:
    """The scalar limit keys of a variant's metrics (summary.json, --json, the table)."""
    return {
        "peak_path_speed": rep.peak_path_speed,
        "peak_path_acc": rep.peak_path_acc,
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


def _streamed_limits(setup, trace):
    """command_limits over a trace read in blocks: the same report, bit for bit.

    Every figure of the report is a peak |x| (zts_fmu.motion.limits.command_report), and the peak
    of the blocks' peaks is the peak; each block's values are those of the whole (torques
    row by row, the arc-length rates row by row, the TCP's central differences with two
    rows of the neighbours, the threshold of "moving" from a first pass over the speeds).
    """
    from zts_fmu.motion.limits import LIMIT_RTOL, SAMPLED_RTOL, command_report

    def peak(x):
        return np.abs(x).max(axis=0)

    acc: dict[str, list] = {k: [] for k in ("v", "a", "qd", "qdd", "tau")}
    base = ["q_cmd", "v_ff", "a_ff"]
    if "sd" in trace:
        length = setup.path.length
        for _lo, _hi, b in trace.blocks([*base, "sd", "sdd"]):
            q, qd, qdd = b["q_cmd"], b["v_ff"], b["a_ff"]
            tau = np.asarray(setup.inverse_dynamics(q, qd, qdd), dtype=float)
            acc["v"].append(peak(length * np.abs(b["sd"][:, 0])))
            acc["a"].append(peak(length * np.abs(b["sdd"][:, 0])))
            acc["qd"].append(peak(qd))
            acc["qdd"].append(peak(qdd))
            acc["tau"].append(peak(tau))
        rtol = LIMIT_RTOL
    else:  # zts_fmu.motion.limits.joint_command_report with tcp = the commanded TCP
        h = setup.h
        if trace.rows < 2:
            raise VariantError(f"a command of {trace.rows} rows has no rates to check")

        def tcp_rates(lo, hi, p):
            a = max(0, lo - 2)
            vel = np.gradient(p, h, axis=0)
            accel = np.gradient(vel, h, axis=0)
            own = slice(lo - a, hi - a)
            return vel[own], accel[own]

        v_max = 0.0
        for lo, hi, b in trace.blocks(["p_cmd"], halo=2):
            vel, _ = tcp_rates(lo, hi, b["p_cmd"])
            v_max = max(v_max, float(np.linalg.norm(vel, axis=1).max()))
        for lo, hi, b in trace.blocks([*base, "p_cmd"], halo=2):
            own = slice(lo - max(0, lo - 2), hi - max(0, lo - 2))
            q, qd, qdd = b["q_cmd"][own], b["v_ff"][own], b["a_ff"][own]
            vel, accel = tcp_rates(lo, hi, b["p_cmd"])
            v = np.linalg.norm(vel, axis=1)
            moving = v > 1e-9 * max(v_max, 1e-300)
            a_t = np.linalg.norm(accel, axis=1)
            a_t[moving] = np.einsum("ij,ij->i", accel[moving], vel[moving]) / v[moving]
            tau = np.asarray(setup.inverse_dynamics(q, qd, qdd), dtype=float)
            acc["v"].append(peak(v))
            acc["a"].append(peak(a_t))
            acc["qd"].append(peak(qd))
            acc["qdd"].append(peak(qdd))
            acc["tau"].append(peak(tau))
        rtol = SAMPLED_RTOL
    return command_report(
        setup.limits,
        path_speed=np.array(acc["v"]),
        path_acc=np.array(acc["a"]),
        qd=np.array(acc["qd"]),
        qdd=np.array(acc["qdd"]),
        tau=np.array(acc["tau"]),
        rtol=rtol,
    )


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
    m.record(*(s for s in (cmd.v_ff, cmd.a_ff) if s is not None))  # rates, for the limits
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
    try:
        try:
            res = m.run(setup.n_steps, sink=sink, sink_rows=traces.BLOCK_ROWS)
            if can is not None:  # every variant's setpoints on the wire
                if writer is not None:
                    writer.write_frames(can.drain_frames())
                else:
                    frames = can.frame_log()
                can_bus = can_bus_metrics(can)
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
        metrics, rep = _measure(setup, name, design, trace)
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


def _measure(setup, name: str, design, trace) -> tuple[dict, Any]:
    """A variant's metrics from its trace (cosim.experiment.metrics, limits): (metrics,
    LimitReport)."""
    from cosim.experiment.metrics import move_metrics
    from zts_fmu.motion.paths import path_deviation

    # the commanded TCP of a joint command is its forward kinematics (IK error counts too)
    trace.add_column("p_cmd", _fk_blocks(setup.kinematics, trace))
    p_fk = trace.column("p_cmd")
    dev = path_deviation(setup.path, p_fk).position
    metrics = move_metrics(
        trace.times(), trace.column("p_meas"), p_fk, dev, p_true=trace.column("p_true")
    )
    del p_fk
    rep = _streamed_limits(setup, trace)
    metrics.update(limit_metrics(rep))
    metrics.update(variant(name).run_metrics(setup, design))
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
    lengths = np.array([p.length for p in paths])[tl.segment[: res.t.size]]
    rep = command_limits(
        setup,
        res["command.q_ref"],
        res["command.v_ff"],
        res["command.a_ff"],
        s_dot=tl.s_dot[: res.t.size],
        s_ddot=tl.s_ddot[: res.t.size],
        length=lengths,
    )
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
