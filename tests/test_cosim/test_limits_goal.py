"""What reaches the robot holds the limits: every variant marked limits_ok, recomputed
independently from the joint setpoints it sent.

    variant's command source --> IK --q_ref--> (recorded) --> [this file: Pinocchio's FK and
    RNEA, numpy differences at the step] --> peaks against the hard limits x (1 + 1e-3)

The check below uses no project code but the robot model itself: Pinocchio's forward
kinematics of the sent joint setpoints (frame "tcp") and its RNEA for the rigid-body
torque, with the command held at rest before its first and after its last sample, as a
drive holds it. Scenarios: the default line, the held-out arc (examples/scenarios/arc.toml)
and every line of the pose set of ``zts poses`` with every variant it runs (the scenario's
and the mode-map ones, the scheduled shaper included). The run's own worst ratio must equal
this one's, so a variant the run finds over a limit is over here too: the check can fail.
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


def _worst_ratio(model, q: np.ndarray, h: float, limits) -> float:
    """The largest peak / limit of the sent setpoints q over every limit set."""
    peaks = independent_peaks(model, q, h)
    return max(float(np.max(np.asarray(peak) / getattr(limits, name)))
               for name, peak in peaks.items() if getattr(limits, name) is not None)  # fmt: skip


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
        assert not r.metrics.get("failed"), (name, r.metrics["failed"])  # every run moved
        # the run's check and this one read the same setpoints: the same worst ratio, so a
        # variant over a limit is over here too (this check is no formality)
        ratio = _worst_ratio(setup.model, r.q_cmd, setup.h, setup.limits)
        assert ratio == pytest.approx(r.metrics["limit_ratio"], rel=2e-4), name
        if not r.metrics["limits_ok"]:
            assert over_limits(setup.model, r.q_cmd, setup.h, setup.limits), name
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


def _pose_designs(mm, end):
    """What the run-time designs hand their variants on a pose, made from the map's mode at
    the line's end (the pose test runs no plant, so no trial move): the dominant mode
    (f, zeta) for the mode-shaped variants and jerk_tuned, an SI shaper over f +- 20 % for
    ztd_identified, and for the settle designs a positive shaper with many impulses (EI over
    the same mode). A settle design is a positive shaper like these: its command is the one
    t_acc search on its own shaped setpoints (cosim.experiment.variants.t_acc_for); the
    designs made from trial moves on every pose are measured by a full pose run."""
    from zts_fmu.shaping.design import design

    f, z = mm.mode_at(np.asarray(end, dtype=float), 1)
    si = design("si", band=(0.8 * f, 1.2 * f), zeta=z, vtol=0.05, impulses=3).shaper
    ei = design("ei", freq=f, zeta=z).shaper
    return {"mode": (f, z), "identified": si, "settle": ei, "settle_fine": ei,
            "settle_robust": ei}  # fmt: skip


@pytest.mark.slow
def test_every_pose_of_the_set_holds_the_limits_scheduled_shaper_included(tmp_path):
    # the command of each variant ``zts poses`` runs (the scenario's variants and the
    # mode-map ones) as it leaves the IK (source and IK in the loop, no plant: the plant
    # does not change what these variants send), its verdict by the run's check
    from cosim.commands.poses import pose_setup, pose_variants
    from cosim.engine.master import Master
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.variants import variant
    from cosim.experiment.wiring import command_limits
    from zts_fmu.shaping.design import zv

    ps, mm = _synthetic_pose_map(tmp_path)
    sc = load_scenario(None)
    names = pose_variants(sc)
    assert {"jerk_tuned", "settle_optimal", "ztd_scheduled", "joint"} <= set(names)
    nominal = zv(*mm.mode_at(np.asarray(sc["path.end"], dtype=float), 1))  # as zts poses
    verdicts = {}
    for pose, start, end in ps["poses"]:
        setup = pose_setup(sc, mm, start, end, nominal=nominal)
        designs = _pose_designs(mm, end)
        for name in names:
            v = variant(name)
            m = Master(setup.h)
            cmd = v.add_source(setup, m, designs.get(v.needs_design) if v.needs_design else None)
            m.record(cmd.q_ref)
            res = m.run(setup.n_steps)
            assert res.ok, res.error
            q = res[cmd.q_ref]
            rep = command_limits(setup, q)
            verdicts[(pose, name)] = rep.limits_ok
            peaks_ratio = _worst_ratio(setup.model, q, setup.h, setup.limits)
            # the run's check and this one read the same setpoints: the same worst ratio
            assert peaks_ratio == pytest.approx(rep.limit_ratio, rel=2e-4), (pose, name)
            if rep.limits_ok:
                bad = over_limits(setup.model, q, setup.h, setup.limits)
                assert not bad, f"{pose} {name}: marked limits_ok, but {bad}"
    # the scheduled shaper runs within the limits on every pose (its t_acc is searched on
    # the setpoints it sends), so none of its poses is left out of the check
    assert all(verdicts[(p[0], "ztd_scheduled")] for p in ps["poses"]), verdicts
    # ztd_paper (its fixed t_acc = 0.2 s) is over on every pose: the check is not empty
    assert not any(verdicts[(p[0], "ztd_paper")] for p in ps["poses"]), verdicts
    assert sum(verdicts.values()) >= 0.85 * len(verdicts)
