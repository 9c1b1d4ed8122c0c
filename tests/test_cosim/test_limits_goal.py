"""What reaches the robot holds the limits: every variant marked limits_ok, recomputed
independently from the joint setpoints it sent.

    variant's command source --> IK --q_ref--> (recorded) --> [this file: Pinocchio's FK and
    RNEA, numpy differences at the step] --> peaks against the hard limits x (1 + 1e-3)

The check below uses no project code but the robot model itself: Pinocchio's forward
kinematics of the sent joint setpoints (frame "tcp") and its RNEA for the rigid-body
torque, with the command held at rest before its first and after its last sample, as a
drive holds it. Scenarios: the default line, the held-out arc (examples/scenarios/arc.toml)
and every line of the pose set of ``zts poses`` with the mode-map variants (the scheduled
shaper included).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ARC = os.path.join(ROOT, "examples", "scenarios", "arc.toml")
MARGIN = 1e-3  # the goal: every limit x (1 + 1e-3)


def independent_peaks(model, q: np.ndarray, h: float) -> dict[str, np.ndarray | float]:
    """Peaks of the joint setpoints q (N, nq) sent every h [s], by Pinocchio and numpy."""
    import pinocchio as pin

    data = model.createData()
    fid = model.getFrameId("tcp")
    Q = np.vstack([q[:1], q, q[-1:]])  # at rest before and after
    P = np.empty((Q.shape[0], 3))
    for i, qi in enumerate(Q):
        pin.forwardKinematics(model, data, qi)
        pin.updateFramePlacement(model, data, fid)
        P[i] = data.oMf[fid].translation
    qdd = np.diff(Q, 2, axis=0) / h**2
    qd_c = (Q[2:] - Q[:-2]) / (2 * h)
    tau = np.array([pin.rnea(model, data, Q[i + 1], qd_c[i], qdd[i]) for i in range(len(qdd))])
    return {
        "path_speed": float(np.max(np.linalg.norm(np.diff(P, axis=0), axis=1)) / h),
        "path_acc": float(np.max(np.linalg.norm(np.diff(P, 2, axis=0), axis=1)) / h**2),
        "joint_speed": np.max(np.abs(np.diff(Q, axis=0)), axis=0) / h,
        "joint_acc": np.max(np.abs(qdd), axis=0),
        "joint_torque": np.max(np.abs(tau), axis=0),
    }


def over_limits(model, q: np.ndarray, h: float, limits) -> list[str]:
    """Every limit the sent setpoints break by more than MARGIN, as text."""
    peaks = independent_peaks(model, q, h)
    bad = []
    for name, peak in peaks.items():
        lim = getattr(limits, name)
        if lim is None:
            continue
        ratio = np.atleast_1d(np.asarray(peak) / lim)
        if ratio.max() > 1 + MARGIN:
            bad.append(f"{name} {ratio.max():.5f} x the limit")
    return bad


def _scenario_runs(path):
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.schedule import execute, workers_for
    from cosim.experiment.setup import build_setup

    sc = load_scenario(path).replace({"program.run": False})
    setup = build_setup(sc)
    runs, _ = execute(setup, list(setup.settings.run.variants), [], workers_for(None), True)
    return setup, runs


@pytest.mark.slow
@pytest.mark.parametrize("scenario", [None, ARC], ids=["default line", "held-out arc"])
def test_every_variant_within_the_limits_holds_them_on_what_it_sent(scenario):
    setup, runs = _scenario_runs(scenario)
    checked = []
    for name, r in runs.items():
        if not r.metrics["limits_ok"]:
            continue
        bad = over_limits(setup.model, r.q_cmd, setup.h, setup.limits)
        assert not bad, f"{name}: marked limits_ok, but {bad}"
        checked.append(name)
    assert len(checked) >= 10, checked  # the check is not empty: most variants hold
    if scenario == ARC:  # on the arc every shaped variant holds, even ztd_paper is close
        assert {"ztd", "delayed", "settle_optimal"} <= set(checked)


def _synthetic_pose_map(tmp_path):
    """A mode map over the pose set's box: a mode falling from 3.2 Hz at x = 1.4 m to 2.0 Hz
    at x = 2.4 m, as the base joint's does (test_poses uses the same)."""
    from cosim.commands.poses import load_pose_set
    from zts_fmu.modes.mode_map import ModeMap, grid_axes

    ps = load_pose_set()
    axes = grid_axes(ps["map"]["box"], 2)
    pts = np.array([[x, y, z] for x in axes[0] for y in axes[1] for z in axes[2]])
    f = 3.2 - 1.2 * (pts[:, 0] - 1.4)
    z = np.full(len(pts), 0.14)
    ones = np.ones((len(pts), 1))
    return ps, ModeMap(positions=pts, q=np.zeros((len(pts), 6)), freq_hz=f[:, None],
                       zeta=z[:, None], freq_std_hz=0 * ones, zeta_std=0 * ones,
                       box=list(ps["map"]["box"]), grid=axes, tcp_freq_hz=np.c_[f, f, f],
                       tcp_zeta=np.c_[z, z, z])  # fmt: skip


@pytest.mark.slow
def test_every_pose_of_the_set_holds_the_limits_scheduled_shaper_included(tmp_path):
    # the command of each variant as it leaves the IK (source and IK in the loop, no plant:
    # the plant does not change what these variants send), its verdict by the run's check
    from cosim.commands.poses import pose_setup
    from cosim.engine.master import Master
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.variants import variant
    from cosim.experiment.wiring import command_limits

    ps, mm = _synthetic_pose_map(tmp_path)
    sc = load_scenario(None)
    names = ["unshaped", "delayed", "ztd", "ztd_zv", "ztd_local_zv", "ztd_robust",
             "ztd_scheduled"]  # fmt: skip
    verdicts = {}
    for pose, start, end in ps["poses"]:
        setup = pose_setup(sc, mm, start, end)
        for name in names:
            m = Master(setup.h)
            cmd = variant(name).add_source(setup, m)
            m.record(cmd.q_ref)
            res = m.run(setup.n_steps)
            assert res.ok, res.error
            q = res[cmd.q_ref]
            rep = command_limits(setup, q)
            verdicts[(pose, name)] = rep.limits_ok
            if rep.limits_ok:
                bad = over_limits(setup.model, q, setup.h, setup.limits)
                assert not bad, f"{pose} {name}: marked limits_ok, but {bad}"
    # the scheduled shaper runs within the limits on every pose (its t_acc is searched on
    # the setpoints it sends), so none of its poses is left out of the check
    assert all(verdicts[(p[0], "ztd_scheduled")] for p in ps["poses"]), verdicts
    assert sum(verdicts.values()) >= 0.9 * len(verdicts)
