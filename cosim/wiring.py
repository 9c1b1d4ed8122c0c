"""One variant's closed loop: wire the master, run it, measure the TCP trace.

The command source is the variant's (cosim.variants), the plant the scenario's
(cosim.plants); between them, with ``can.enabled``, CiA 402 drives on a virtual CAN bus.
Every variant is measured the same way (cosim.metrics) on the tracker's TCP trace.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.variants import VariantError, variant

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


@dataclass
class VariantRun:
    """One variant's recorded run and its metrics."""

    name: str
    t: np.ndarray
    q_cmd: np.ndarray
    p_cmd: np.ndarray
    p_meas: np.ndarray
    p_true: np.ndarray
    q_link: np.ndarray
    qd_link: np.ndarray
    s: np.ndarray | None
    sd: np.ndarray | None
    metrics: dict
    order: list[str]
    events: list
    wall_s: float
    shaper: dict | None = None
    can_frames: list | None = None  # (t, id, flags, dlc, data) of the run with CAN on
    limits: dict | None = None  # zts_fmu.limits.LimitReport.to_dict() of the command


def command_limits(setup, q, qd, qdd, *, s_dot=None, s_ddot=None, length=None, tcp=None):
    """Peaks of a variant's joint command against the scenario's hard limits.

    The torque is the rigid robot's inverse dynamics of (q, qd, qdd) (RNEA: the joint
    torques the drives must give if the joints were stiff; the flexible plant needs more
    near its modes). Path speed and acceleration: from the arc-length command where there
    is one (length |dS/dt|, length |d2S/dt2|, exact), else from the commanded TCP
    positions by central differences (joint- and Cartesian-shaped baselines).
    """
    from zts_fmu.limits import command_report, joint_command_report

    if s_dot is not None:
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


def limit_metrics(rep) -> dict:
    """The scalar limit keys of a variant's metrics (summary.json, --json, the table)."""
    return {
        "peak_path_speed": rep.peak_path_speed,
        "peak_path_acc": rep.peak_path_acc,
        "limit_ratio": rep.limit_ratio,
        "limits_ok": rep.limits_ok,
        "limits": rep.worst,
    }


def fk_rows(kin, q: np.ndarray) -> np.ndarray:
    """TCP positions of joint rows; a row equal to the one before reuses its position."""
    out = np.empty((q.shape[0], 3))
    same = np.zeros(q.shape[0], dtype=bool)
    same[1:] = np.all(q[1:] == q[:-1], axis=1)  # a command at rest repeats its row
    position = kin.position
    for i in range(q.shape[0]):
        if same[i]:
            out[i] = out[i - 1]
        else:
            position(q[i], out[i])
    return out


def _plant_and_sensors(setup, m, cmd) -> tuple[str, str]:
    """CAN drives (if on), the plant and the tracker after a joint command; (q_link, qd_link)."""
    from cosim.adapters import TcpTracker

    sc = setup.scenario
    q_ref, v_ff, a_ff = cmd.q_ref, cmd.v_ff, cmd.a_ff
    if sc["can.enabled"]:
        # CiA 402 drives on a virtual CAN bus between the controller and the plant: the
        # position setpoint goes over the bus (CSP, 0x607A), with velocity (0x60B1) and
        # acceleration (0x2001) feedforward, so on a clean bus the plant gets the controller's
        # setpoints apart from the encoder quantisation
        from hil_mock.block import CanServoBlock
        from hil_mock.config import CanConfig

        config = CanConfig.from_mapping(sc.section("can"))
        m.add(
            CanServoBlock(
                "can",
                axes=setup.kinematics.nq,
                h=setup.h,
                q0=setup.q_start,
                **config.block_options(),
            )
        )
        m.connect(q_ref, "can.q_ref")
        m.connect(v_ff, "can.v_ff")
        m.connect(a_ff, "can.a_ff")
        q_ref, v_ff, a_ff = "can.q_ref", "can.v_ff", "can.a_ff"
    wired = setup.plant.wire(m, q_ref, v_ff, a_ff)
    if sc["can.enabled"]:
        m.connect(wired.q_link, "can.q_actual")  # the drives' encoders
        m.connect(wired.qd_link, "can.qd_actual")
    m.add(TcpTracker(setup.kinematics, sc["tracker.noise_mm"], sc["tracker.seed"], name="tracker"))
    m.connect(wired.q_link, "tracker.q_link")
    return wired.q_link, wired.qd_link


def wire(setup, name: str, design=None, scheme: str = "gauss-seidel"):
    """The master and blocks of one variant.

    Returns (master, shaper used or None, link-position signal, link-velocity signal).
    """
    from cosim.master import Master

    v = variant(name)
    m = Master(setup.h, scheme=scheme)
    cmd = v.add_source(setup, m, design, scheme)
    q_link, qd_link = _plant_and_sensors(setup, m, cmd)
    m.record(cmd.q_ref, cmd.position, "tracker.p", "tracker.p_true", q_link)
    m.record(qd_link)  # link velocities, for the log
    m.record(*(s for s in (cmd.v_ff, cmd.a_ff) if s is not None))  # rates, for the limits
    return m, v.shaper(setup, design), q_link, qd_link


def _close_all(m) -> None:
    for blk in m.blocks.values():  # CAN buses and FMU instances are released here
        close = getattr(blk, "close", None)
        if close is not None:
            close()


def can_bus_metrics(block) -> dict:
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


def run_variant(setup, name: str, design=None, *, scheme: str = "gauss-seidel") -> VariantRun:
    """Run one variant's co-simulation and measure it.

    ``design`` is the run-time shaper a variant with ``needs_design`` applies (cosim.designs).

    Raises
    ------
    VariantError
        The co-simulation stopped (naming the block and time) or the variant is unknown.
    """
    from cosim.metrics import move_metrics
    from zts_fmu.paths import path_deviation

    m, used, q_link, qd_link = wire(setup, name, design, scheme)
    frames = None
    can_bus: dict = {}
    try:
        res = m.run(setup.n_steps)
        if "can" in m.blocks:
            frames = m.blocks["can"].frame_log()  # every variant's setpoints on the wire
            can_bus = can_bus_metrics(m.blocks["can"])
    finally:
        _close_all(m)
    if not res.ok:
        raise VariantError(f"variant {name!r}: {res.error}")
    q_cmd = res["command.q_ref"]
    # the commanded TCP of a joint command is its forward kinematics (IK error counts too)
    p_fk = fk_rows(setup.kinematics, q_cmd)
    dev = path_deviation(setup.path, p_fk).position
    metrics = move_metrics(res.t, res["tracker.p"], p_fk, dev, p_true=res["tracker.p_true"])
    s_dot = res.signals.get("source.s_dot")
    rep = command_limits(
        setup,
        q_cmd,
        res["command.v_ff"],
        res["command.a_ff"],
        s_dot=None if s_dot is None else s_dot[:, 0],
        s_ddot=None if s_dot is None else res["source.s_ddot"][:, 0],
        length=setup.path.length,
        tcp=p_fk,
    )
    metrics.update(limit_metrics(rep))
    metrics.update(variant(name).run_metrics(setup, design))
    metrics.update(can_bus)
    return VariantRun(
        name=name,
        t=res.t,
        q_cmd=q_cmd,
        p_cmd=p_fk,
        p_meas=res["tracker.p"],
        p_true=res["tracker.p_true"],
        q_link=res[q_link],
        qd_link=res[qd_link],
        s=res.signals["source.s"][:, 0] if "source.s" in res.signals else None,
        sd=res.signals["source.s_dot"][:, 0] if "source.s_dot" in res.signals else None,
        metrics=metrics,
        order=res.order,
        events=[e.__dict__ for e in res.events],
        wall_s=res.wall_s,
        shaper=None if used is None else used.to_dict(),
        can_frames=frames,
        limits=rep.to_dict(),
    )


def run_program_variant(setup, name: str, design=None) -> dict:
    """Run the scenario's program (moves with dwells) for one variant; metrics per move.

    Each move is a line between consecutive program points, timed like the scenario's
    line (same profile kind and limits). Its arc-length command is computed offline (the
    variant's ``move_command``: ``ztd_shape``, ``delayed_shape`` or the profile itself, all
    at exact impulse times) and played back; path map, IK, plant and tracker run in the
    loop as for the line. Per move: the metrics of cosim.metrics on the window from its
    start to the next move's start (the dwell is where the weld waits for the settling).
    """
    from cosim.adapters import PathIk, Playback
    from cosim.master import Master
    from cosim.metrics import move_metrics
    from cosim.variants import Command
    from modelica_like_models.robot import R_TOOL_DOWN
    from zts_fmu.paths import LinePath, path_deviation, program_timeline

    v = variant(name)
    if not v.program:
        raise VariantError(
            f"program variant {name!r}: programs run "
            + ", ".join(n for n, x in _variants().items() if x.program)
        )
    sc = setup.scenario
    h = setup.h
    pts = sc["program.points"]
    dwell = sc["program.dwell"] or [0.0] * (len(pts) - 1)
    paths, commands = [], []
    for i in range(len(pts) - 1):
        path = LinePath(pts[i], pts[i + 1], R_TOOL_DOWN, R_TOOL_DOWN)
        prof = v.move_profile(setup, path.length)
        commands.append(v.move_command(setup, prof, design, path))
        paths.append(path)
    # the one program builder (zts_fmu.paths), the same dwell rule as run_program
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
    m.add(PathIk(paths, setup.kinematics, setup.q_start, name="command"))
    for port in ("s", "s_dot", "s_ddot", "segment"):
        m.connect(f"source.{port}", f"command.{port}")
    q_link, _qd_link = _plant_and_sensors(setup, m, Command())
    m.record("command.q_ref", "command.v_ff", "command.a_ff", "tracker.p", q_link)
    try:
        res = m.run(table.shape[0] - 1)
    finally:
        _close_all(m)
    if not res.ok:
        raise VariantError(f"program variant {name!r}: {res.error}")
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
        mt = move_metrics(res.t[win], res["tracker.p"][win], p_fk[win], dev)
        mt["move_start_s"] = float(res.t[lo])
        mt["move_time_s"] = float(res.t[ends[i]] - res.t[lo])
        moves.append(mt)
    return {
        "moves": moves,
        "program_end_s": float(res.t[ends[-1]]),
        **limit_metrics(rep),
        "settled_end_s": moves[-1]["settle_s"],
        "wall_s": res.wall_s,
        "t": res.t,
        "p_meas": res["tracker.p"],
        "p_cmd": p_fk,
        "q_link": res[q_link],
    }


def _variants():
    from cosim.variants import VARIANTS

    return VARIANTS
