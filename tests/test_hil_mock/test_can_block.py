"""The co-simulation block: a run through CAN agrees with the run without it within the
encoder quantisation; frames decode with the exported DBC.

Wiring of the closed loop in these tests (h = 1 ms, Gauss-Seidel: the plant's outputs are
state-only, the block is feedthrough):

    q_ref(t_n) --> CanServoBlock --q_ref--> plant (per axis, ZOH discretised servo) --q_actual--+
                      ^-------------------------------------------------------------------+
"""

import cantools
import numpy as np
import pytest
from scipy import signal
from support import refused_by_master

from hil_mock.block import QUANTISATION_RAD, CanServoBlock
from hil_mock.dbc import build_dbc, export_dbc
from hil_mock.errors import CanConfigError
from hil_mock.od import COUNTS_PER_RAD, JointLimits
from hil_mock.trajectory import demo_trajectory, demo_velocity
from hil_mock.wire import CAN_FRAME_SCHEMA, frame_message
from zts_fmu.blocks.contract import StepStatus

H = 1e-3
AXES = 6
# The demo moves faster than a robot joint (axis 6: 1.2 rad in 0.32-0.96 s, up to 7 rad/s and
# 68 rad/s^2): these tests give the drives the limits of a light, fast axis, well above it,
# so that nothing but the bus acts on the setpoints (the drives' own limits are those of
# the reference robot's joint a6, 3.82 rad/s and 7.64 rad/s^2; see the last tests)
FAST_AXIS = JointLimits(-10.0, 10.0, 20.0, 1000.0)


class ServoPlant:
    """Per-axis critically damped servo, wn = 2 pi 8 rad/s: G(s) = wn^2 / (s + wn)^2,
    discretised with zero-order hold (state x = [q, dq])."""

    def __init__(self, axes):
        wn = 2 * np.pi * 8.0
        a = np.array([[0.0, 1.0], [-(wn**2), -2 * wn]])
        b = np.array([[0.0], [wn**2]])
        c = np.eye(2)
        self.ad, self.bd, *_ = signal.cont2discrete((a, b, c, np.zeros((2, 1))), H, "zoh")
        self.x = np.zeros((axes, 2))

    def output(self):
        return self.x[:, 0].copy(), self.x[:, 1].copy()

    def step(self, u):
        self.x = self.x @ self.ad.T + np.outer(u, self.bd[:, 0])

    def l1_gain(self):
        """sum_k |g_k| of the discrete impulse response input -> position."""
        x, total = self.bd[:, 0].copy(), 0.0
        for _ in range(20000):
            total += abs(x[0])
            x = self.ad @ x
        return total


def closed_loop(use_can, steps=1200, faults=None):
    traj = demo_trajectory(AXES, max(steps * H, 0.6))
    plant = ServoPlant(AXES)
    blk = (
        CanServoBlock(axes=AXES, h=H, faults=faults, seed=3, drive_limits=FAST_AXIS)
        if use_can
        else None
    )
    q_log, cmd_log, status = np.empty((steps, AXES)), np.empty((steps, AXES)), []
    if blk:
        blk.reset()
    try:
        for n in range(steps):
            q_d = np.array(traj(n * H))
            q, dq = plant.output()
            if blk:
                blk.set_input("q_ref", q_d)
                blk.set_input("q_actual", q)
                blk.set_input("qd_actual", dq)
                blk.compute_outputs(n)
                u = blk.outputs["q_ref"].copy()
                status.append(blk.step(n, H))
            else:
                u = q_d
            q_log[n], cmd_log[n] = q, u
            plant.step(u)
        frames = blk.frame_log() if blk else []
        events = blk.events() if blk else []
    finally:
        if blk:
            blk.close()
    return q_log, cmd_log, status, frames, events, plant


def test_clean_bus_output_is_the_setpoint_rounded_to_counts():
    _, cmd, status, _, _, _ = closed_loop(True, steps=600)
    traj = demo_trajectory(AXES, 0.6)
    q_d = np.array([traj(n * H) for n in range(600)])
    assert np.array_equal(cmd, np.round(q_d * COUNTS_PER_RAD) / COUNTS_PER_RAD)
    assert np.max(np.abs(cmd - q_d)) <= QUANTISATION_RAD
    assert QUANTISATION_RAD == pytest.approx(2.996e-6, rel=1e-3)
    assert set(status) == {StepStatus.OK}


def test_cosim_with_and_without_can_agree_within_quantisation():
    q_can, _, _, _, _, plant = closed_loop(True)
    q_ref, _, _, _, _, _ = closed_loop(False)
    bound = QUANTISATION_RAD * plant.l1_gain()  # |y1 - y2| <= ||g||_1 max|u1 - u2|
    assert plant.l1_gain() == pytest.approx(1.0, abs=1e-6)  # critically damped: g >= 0
    diff = np.max(np.abs(q_can - q_ref))
    assert diff <= bound
    # the run's metrics: final error and peak overshoot of each axis
    final = demo_trajectory(AXES, 1.2)(1.2)
    for q in (q_can, q_ref):
        assert np.max(np.abs(q[-1] - final)) < 1e-3
    over_can = np.max(q_can - final, axis=0)
    over_ref = np.max(q_ref - final, axis=0)
    assert np.max(np.abs(over_can - over_ref)) <= bound


# One SPEC per fault kind (the audit's delay and reorder cases among them), and the event
# the stop it must cause starts with (None: frame faults, which may or may not stop it).
FAULT_CASES = {
    "drop": ("drop:p=0.05", None),
    "delay": ("delay:ms=2.5,p=0.05", None),
    "duplicate": ("duplicate:p=0.05", None),
    "reorder": ("reorder:p=0.2", None),
    "silent": ("silent:node=2,t=0.3,dur=0.05", "feedback_lost"),
    "drive_fault": ("drive_fault:node=3,t=0.5", "emcy"),
    "sync_loss": ("sync_loss:t=0.3,dur=0.003", "emcy"),
}


@pytest.fixture(scope="module")
def clean_commands():
    return closed_loop(True, steps=800)[1]


def test_every_fault_kind_is_in_the_table():
    from hil_mock.faults import KINDS

    assert set(FAULT_CASES) == set(KINDS)


@pytest.mark.parametrize("kind", sorted(FAULT_CASES))
def test_faults_reach_the_plant_without_a_jump(kind, clean_commands):
    """A missing target is extrapolated (error |q_n - 2 q_{n-1} + q_{n-2}| <= a_max T^2,
    growing to 6 a_max T^2 over the 3 missed targets a drive rides out before it faults),
    a stale one is never latched, and a stop ramps at 0x6085: so no command step exceeds
    the clean run's largest by more than 6 a_max T^2 and two counts of rounding, and the
    rest-to-rest move (never decreasing) never steps back by more than that."""
    spec, reaction = FAULT_CASES[kind]
    _, cmd, status, _, events, _ = closed_loop(True, steps=800, faults=spec)
    move = 0.8 * 0.8  # demo_trajectory(6, 0.8): axis 6 moves 1.2 rad in 0.64 s
    a_max = 1.2 * (10 / np.sqrt(3)) / move**2  # quintic: max |s''| = 10 / sqrt(3)
    slack = 6 * a_max * H**2 + 2 * 2 * QUANTISATION_RAD
    clean_step = np.max(np.abs(np.diff(clean_commands, axis=0)))
    steps = np.diff(cmd, axis=0)
    assert np.max(np.abs(steps)) <= clean_step + slack, spec
    assert np.min(steps) >= -slack, spec
    injected = [e for e in events if e["kind"] == "fault_injected" or e["kind"] == "drive_fault"]
    assert injected, f"{spec}: the fault happened"
    # the block warns exactly when a drive faulted or the master stopped the axes
    stopped = any(e["kind"] in ("drive_fault", "emcy", "quick_stop") for e in events)
    assert (StepStatus.WARNING in status) == stopped, spec
    if reaction is not None:
        assert StepStatus.WARNING in status and any(e["kind"] == reaction for e in events)


def test_frames_decode_with_the_dbc(tmp_path):
    _, cmd, _, frames, _, _ = closed_loop(True, steps=50)
    db = cantools.database.load_file(str(export_dbc(tmp_path / "zts.dbc")))
    # SYNC, NMT, per drive 2 RPDO, 2 TPDO, 2 SDO, EMCY, heartbeat; the master's heartbeat
    assert len(db.messages) == len(build_dbc().messages) == 2 + 6 * 8 + 1
    t, can_id, flags, dlc, data = frames[-1]
    assert isinstance(t, float) and flags == 0 and dlc == len(data)
    rpdo = [f for f in frames if f.id == 0x203 and abs(f.t - 49 * H) < 1e-9]
    decoded = db.decode_message(rpdo[0].id, rpdo[0].data)
    assert decoded["Controlword"] == 0x0F
    assert decoded["TargetPosition"] == pytest.approx(cmd[49, 2], abs=1e-12)
    sync = [f for f in frames if f.id == 0x80]
    counters = [db.decode_message(0x80, f.data)["Counter"] for f in sync[:3]]
    assert counters == [1, 2, 3]  # counter 1..240, one per cycle (CiA 301 0x1019)
    # RPDO1 says which SYNC its target is for: the counter of the SYNC sent after it
    sync_49 = [f for f in frames if f.id == 0x80 and abs(f.t - 49 * H) < 1e-9]
    assert decoded["TargetSyncCounter"] == sync_49[0].data[0]
    msg = frame_message(rpdo[0])
    assert msg["id"] == 0x203 and msg["dlc"] == 7 and bytes(msg["data"]) == rpdo[0].data
    assert msg["timestamp"] == {"sec": 0, "nsec": 49_000_000}
    assert set(msg) == set(CAN_FRAME_SCHEMA["properties"])
    tpdo = [f for f in frames if f.id == 0x183 and abs(f.t - 49 * H) < 1e-9]
    sw = db.decode_message(tpdo[0].id, tpdo[0].data)["Statusword"]
    assert sw & 0x6F == 0x27  # OPERATION ENABLED


def test_velocity_feedforward_delivers_dq_d_rounded_to_counts_per_second(tmp_path):
    traj, vel = demo_trajectory(AXES, 0.6), demo_velocity(AXES, 0.6)
    blk = CanServoBlock(axes=AXES, h=H, velocity_feedforward=True, drive_limits=FAST_AXIS)
    blk.reset()
    cmd, dq_cmd, dq_d = np.empty((400, AXES)), np.empty((400, AXES)), np.empty((400, AXES))
    try:
        for n in range(400):
            dq_d[n] = vel(n * H)
            blk.set_input("q_ref", traj(n * H))
            blk.set_input("v_ff", dq_d[n])
            blk.set_input("q_actual", traj(n * H))
            blk.compute_outputs(n)
            assert blk.step(n, H) == StepStatus.OK
            cmd[n], dq_cmd[n] = blk.outputs["q_ref"], blk.outputs["v_ff"]
        frames = blk.frame_log()
    finally:
        blk.close()
    assert np.array_equal(dq_cmd[1:], np.round(dq_d[1:] * COUNTS_PER_RAD) / COUNTS_PER_RAD)
    assert np.max(np.abs(dq_cmd[1:] - dq_d[1:])) <= QUANTISATION_RAD  # [rad/s]
    assert np.max(dq_d) > 2.0  # the check covers real motion
    # 6 RPDO1 + 6 RPDO2 + SYNC + 12 TPDO a cycle
    assert sum(1 for f in frames if 0x301 <= f.id <= 0x306) == 6 * 400
    db = cantools.database.load_file(str(export_dbc(tmp_path / "ff.dbc")))
    last = [f for f in frames if f.id == 0x306][-1]
    assert db.decode_message(last.id, last.data)["VelocityOffset"] == pytest.approx(
        dq_cmd[-1, 5], abs=1e-12
    )


def test_acceleration_feedforward_delivers_ddq_d_rounded(tmp_path):
    move = 0.48  # demo_trajectory(6, 0.6) moves for 80 % of 0.6 s

    def ddq(t):
        u = min(max(t / move, 0.0), 1.0)
        return [0.2 * (i + 1) * 60 * u * (1 - u) * (1 - 2 * u) / move**2 for i in range(AXES)]

    traj, vel = demo_trajectory(AXES, 0.6), demo_velocity(AXES, 0.6)
    blk = CanServoBlock(
        axes=AXES,
        h=H,
        velocity_feedforward=True,
        acceleration_feedforward=True,
        drive_limits=FAST_AXIS,
    )
    blk.reset()
    acc_cmd, acc_d = np.empty((300, AXES)), np.empty((300, AXES))
    try:
        for n in range(300):
            acc_d[n] = ddq(n * H)
            blk.set_input("q_ref", traj(n * H))
            blk.set_input("v_ff", vel(n * H))
            blk.set_input("a_ff", acc_d[n])
            blk.set_input("q_actual", traj(n * H))
            blk.compute_outputs(n)
            assert blk.step(n, H) == StepStatus.OK
            acc_cmd[n] = blk.outputs["a_ff"]
        frames = blk.frame_log()
    finally:
        blk.close()
    assert np.array_equal(acc_cmd[1:], np.round(acc_d[1:] * COUNTS_PER_RAD) / COUNTS_PER_RAD)
    assert np.max(np.abs(acc_d)) > 10.0
    rpdo2 = [f for f in frames if f.id == 0x304]
    assert rpdo2 and all(f.dlc == 8 for f in rpdo2)
    db = cantools.database.load_file(
        str(export_dbc(tmp_path / "acc.dbc", acceleration_feedforward=True))
    )
    sig = db.decode_message(rpdo2[-1].id, rpdo2[-1].data)
    assert sig["AccelerationOffset"] == pytest.approx(acc_cmd[-1, 3], abs=1e-12)
    with pytest.raises(CanConfigError, match="velocity_feedforward"):
        CanServoBlock(axes=2, acceleration_feedforward=True)


def test_step_size_must_match_and_bad_parameters():
    blk = CanServoBlock(axes=2, h=H)
    blk.reset()
    try:
        assert blk.step_size == H
        assert "the run's step is h = 0.002 s" in refused_by_master(blk, 2 * H)
    finally:
        blk.close()
    with pytest.raises(CanConfigError, match="q0"):
        CanServoBlock(axes=2, q0=[0.0])
    with pytest.raises(CanConfigError, match="h"):
        CanServoBlock(axes=2, h=0)


def test_draining_frames_streams_the_same_log():
    def run(drain_every):
        blk = CanServoBlock(axes=2, h=H, faults="drop:p=0.02", seed=5)
        blk.reset()
        got = []
        try:
            for n in range(200):
                blk.set_input("q_ref", [1e-3 * n, -1e-3 * n])
                blk.compute_outputs(n)
                blk.step(n, H)
                if drain_every and n % drain_every == 0:
                    got += blk.drain_frames()
            return got + blk.frame_log()
        finally:
            blk.close()

    whole = run(0)
    assert len(whole) > 200 * 7 and run(7) == whole  # 2 RPDO, SYNC, 4 TPDO a cycle
    blk = CanServoBlock(axes=1, h=H)
    assert blk.step(0, H) == StepStatus.ERROR and "reset" in blk.message


# ---------------------------------------------------------------- a CAN cycle of m steps
def feedforward_run(cycle_period_s=None, wire_timing=False, steps=400, fd=True):
    """The demo move through the block with both offsets; (inputs q, v, a, outputs q, v, a,
    the block's wire figures)."""
    traj, vel = demo_trajectory(AXES, 0.4), demo_velocity(AXES, 0.4)
    move = 0.8 * 0.4

    def acc(t):
        u = min(max(t / move, 0.0), 1.0)
        return [0.2 * (i + 1) * (60 * u - 180 * u**2 + 120 * u**3) / move**2 for i in range(AXES)]

    blk = CanServoBlock(
        axes=AXES,
        h=H,
        velocity_feedforward=True,
        acceleration_feedforward=True,
        fd=fd,
        cycle_period_s=cycle_period_s,
        wire_timing=wire_timing,
        drive_limits=FAST_AXIS,
    )
    ins = np.empty((3, steps, AXES))
    outs = np.empty((3, steps, AXES))
    blk.reset()
    try:
        for n in range(steps):
            t = n * H
            ins[:, n] = traj(t), vel(t), acc(t)
            for port, x in zip(("q_ref", "v_ff", "a_ff"), ins[:, n], strict=True):
                blk.set_input(port, x)
            blk.set_input("q_actual", ins[0, n])
            assert blk.step(n, H) == StepStatus.OK
            outs[:, n] = blk.outputs["q_ref"], blk.outputs["v_ff"], blk.outputs["a_ff"]
        return ins, outs, blk.wire_summary()
    finally:
        blk.close()


def test_steps_between_syncs_hold_the_demand_to_second_order():
    # SYNC every 2 steps: at the SYNC steps the demands are the inputs rounded to counts;
    # one step later q + v h + a h^2 / 2, v + a h, a of those rounded values, exactly
    ins, outs, _ = feedforward_run(cycle_period_s=2 * H)
    quant = np.round(ins * COUNTS_PER_RAD) / COUNTS_PER_RAD
    sync, between = slice(0, None, 2), slice(1, None, 2)
    np.testing.assert_array_equal(outs[:, sync], quant[:, sync])
    q, v, a = quant[:, sync]
    np.testing.assert_allclose(outs[0, between], q + v * H + 0.5 * a * H * H, rtol=0, atol=1e-12)
    np.testing.assert_allclose(outs[1, between], v + a * H, rtol=0, atol=1e-9)
    np.testing.assert_allclose(outs[2, between], a, rtol=0, atol=0)
    # and so within max|q'''| h^3 / 6 of the setpoints plus the roundings (quintic move:
    # |q'''| <= 60 * 1.2 / 0.32^3 rad/s^3 on axis 6)
    jerk = 60 * 1.2 / 0.32**3
    bound = jerk * H**3 / 6 + QUANTISATION_RAD * (1 + H + H * H / 2)
    assert np.max(np.abs(outs[0, between] - ins[0, between])) <= bound


def test_wire_timing_on_a_bus_that_fits_delivers_every_target_in_its_cycle():
    # 6 axes with both offsets at 500 Hz on CAN FD 1 / 5 Mbit/s: 67.5 %, the runner default
    ideal = feedforward_run(cycle_period_s=2 * H)[1]
    _, wired, wire = feedforward_run(cycle_period_s=2 * H, wire_timing=True)
    np.testing.assert_array_equal(wired, ideal)
    # nothing waits but what the last deadline queued (a heartbeat round at 0.4 s)
    assert wire["late_cycles"] == 0 and wire["pending"] <= 7
    assert wire["feedback_latency_max_s"] < 2 * H
    assert wire["measured_load"] == pytest.approx(0.675, abs=0.01)


def test_cycle_period_must_be_whole_steps():
    with pytest.raises(CanConfigError, match="whole number of steps"):
        CanServoBlock(axes=2, h=1e-3, cycle_period_s=2.5e-3)
    with pytest.raises(CanConfigError, match="CAN cycle period"):
        CanServoBlock(axes=2, h=1e-3, cycle_period_s=-1.0)
