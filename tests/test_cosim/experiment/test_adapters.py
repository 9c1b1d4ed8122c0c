"""Adapter blocks: path map + IK rates against finite differences, the tracker's noise,
playback and offsets.

Wiring::

    source (profile) --s, sd, sdd--> path_ik --q, qd, qdd-->  (recorded)
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.engine.blocks import AdapterError, JointOffset, Playback
from cosim.engine.master import Master
from cosim.experiment.adapters import PathIk, ProfileSource, TcpTracker
from modelica_like_models.robot import Q0, R_TOOL_DOWN
from zts_fmu.motion.paths import LinePath
from zts_fmu.motion.profiles import QuinticProfile

H = 1e-3


def tilted_line():
    # the tool tilts by 0.3 rad about x along the move: the orientation rates count too
    c, s = np.cos(0.3), np.sin(0.3)
    R1 = np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) @ R_TOOL_DOWN
    return LinePath([1.8, -0.3, 0.8], [1.7, 0.3, 1.0], R_TOOL_DOWN, R1)


def test_ik_rates_match_finite_differences_of_the_joint_command(kin):
    path = tilted_line()
    q_start = kin.ik(path.pose(0.0)[0], path.pose(0.0)[1], np.array(Q0))
    m = Master(H)
    m.add(ProfileSource(QuinticProfile(0.8), h=H, name="source"))
    m.add(PathIk(path, kin, q_start, name="ik"))
    for p in ("s", "s_dot", "s_ddot"):
        m.connect(f"source.{p}", f"ik.{p}")
    m.record("ik.q_ref", "ik.v_ff", "ik.a_ff", "ik.position")
    res = m.run(900)
    q, qd, qdd = res["ik.q_ref"], res["ik.v_ff"], res["ik.a_ff"]
    # central differences are O(h^2): with joint jerks of order 10 rad/s^3, ~1e-6 here
    fd = (q[2:] - q[:-2]) / (2 * H)
    np.testing.assert_allclose(qd[1:-1], fd, rtol=0, atol=2e-5)
    fdd = (qd[2:] - qd[:-2]) / (2 * H)
    inside = slice(1, 798)  # the stencil straddles the move's end at step 800: skip it
    np.testing.assert_allclose(qdd[1:-1][inside], fdd[inside], rtol=0, atol=2e-4)
    assert np.abs(qd).max() > 0.5  # the check is not vacuous
    # the pose map: positions and the Rodrigues rotation equal the path's own slerp
    ik = m.blocks["ik"]
    for s in (0.0, 0.123, 0.5, 0.987, 1.0):
        p, R, *_ = ik._pose_rates(path, s)
        np.testing.assert_allclose(p, path.positions([s])[0], atol=1e-15)
        np.testing.assert_allclose(R, path.rotations([s])[0], atol=1e-12)
    np.testing.assert_allclose(res["ik.position"][-1], path.positions([1.0])[0], atol=1e-15)


def test_tracker_noise_is_seeded_and_has_its_standard_deviation(kin):
    tr = TcpTracker(kin, noise_mm=0.05, seed=7)
    tr.reset()
    tr.set_input("q_link", Q0)
    draws = []
    for n in range(4000):
        tr.compute_outputs(n)
        draws.append(tr.outputs["p"] - tr.outputs["p_true"])
    d = np.array(draws)
    np.testing.assert_allclose(tr.outputs["p_true"], kin.fk(Q0)[0], atol=0)
    # sample std of 12000 normal draws: within 3 % of 0.05 mm (about 5 sigma)
    assert d.std() == pytest.approx(5e-5, rel=0.03)
    assert abs(d.mean()) < 5e-6
    tr.reset()
    tr.compute_outputs(0)
    np.testing.assert_array_equal(tr.outputs["p"] - tr.outputs["p_true"], d[0])
    with pytest.raises(AdapterError, match="noise_mm = -1"):
        TcpTracker(kin, noise_mm=-1)


def test_playback_offset_and_profile_source():
    pb = Playback({"q": np.arange(6.0).reshape(3, 2), "x": [1.0, 2.0, 3.0]})
    assert pb.output_ports["q"].size == 2
    pb.reset()
    seen = [pb.outputs["x"][0]]
    for n in range(4):
        pb.step(n, H)
        seen.append(pb.outputs["x"][0])
    assert seen == [1.0, 2.0, 3.0, 3.0, 3.0]  # held after the last row
    off = JointOffset([1.0, 2.0], subtract=True)
    off.set_input("u", [1.5, 1.5])
    off.compute_outputs(0)
    np.testing.assert_array_equal(off.outputs["y"], [0.5, -0.5])
    src = ProfileSource(samples=np.array([[0.0, 0, 0], [0.5, 1, 0], [1.0, 2, 0]]))
    src.reset()
    for n in range(3):
        src.step(n, H)
    assert (src.outputs["s"][0], src.outputs["s_dot"][0]) == (1.0, 0.0)  # at rest afterwards
    with pytest.raises(AdapterError, match="needs the step h"):
        ProfileSource(QuinticProfile(1.0))


def _run_ik(kin, path, source, plan: bool, steps: int = 900):
    q_start = kin.ik(path.pose(0.0)[0], path.pose(0.0)[1], np.array(Q0))
    m = Master(H)
    src = m.add(source)
    ik = m.add(PathIk(path, kin, q_start, name="ik"))
    if plan:
        ik.plan(*src.planned(steps + 1))
    for p in ("s", "s_dot", "s_ddot"):
        m.connect(f"source.{p}", f"ik.{p}")
    m.record("ik.q_ref", "ik.v_ff", "ik.a_ff", "ik.position")
    return m.run(steps)


@pytest.mark.parametrize("kind", ["tilted line", "arc", "polyline"])
def test_planned_rows_equal_the_rows_computed_as_they_come(kin, kind):
    """PathIk.plan (IK of the whole path at once, Jacobians and drift batched) gives the
    per-sample outputs: q to 1e-12 rad, rates to 1e-9 of their peaks."""
    from zts_fmu.motion.paths import ArcPath, PolylinePath

    path = {
        "tilted line": tilted_line(),
        "arc": ArcPath([1.8, -0.4, 0.8], [1.9, 0.0, 0.9], [1.8, 0.4, 0.8], R_TOOL_DOWN),
        "polyline": PolylinePath([[1.8, -0.4, 0.8], [1.8, 0.0, 0.9], [1.7, 0.4, 0.8]],
                                 radius=0.05, R_start=R_TOOL_DOWN),
    }[kind]  # fmt: skip
    got = _run_ik(kin, path, ProfileSource(QuinticProfile(0.8), h=H, name="source"), True)
    want = _run_ik(kin, path, ProfileSource(QuinticProfile(0.8), h=H, name="source"), False)
    np.testing.assert_allclose(got["ik.q_ref"], want["ik.q_ref"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got["ik.position"], want["ik.position"], rtol=0, atol=1e-15)
    for k in ("ik.v_ff", "ik.a_ff"):
        peak = np.abs(want[k]).max()
        assert peak > 0.1
        np.testing.assert_allclose(got[k], want[k], rtol=0, atol=1e-9 * peak)


@pytest.mark.parametrize("block", [2, 7, 256])
@pytest.mark.parametrize("kind", ["tilted line", "polyline"])
def test_a_plan_in_blocks_is_the_plan_at_once_bit_for_bit(kin, kind, block, monkeypatch):
    """PathIk.plan solves at most _PLAN_BLOCK rows at once (memory, issue 24): each later
    block from the row before it, so the rows, and the jump check, are those of one solve."""
    import cosim.experiment.adapters as adapters
    from zts_fmu.motion.paths import PolylinePath

    path = tilted_line() if kind == "tilted line" else PolylinePath(
        [[1.8, -0.4, 0.8], [1.8, 0.0, 0.9], [1.7, 0.4, 0.8]], radius=0.05, R_start=R_TOOL_DOWN)
    q_start = kin.ik(path.pose(0.0)[0], path.pose(0.0)[1], np.array(Q0))
    planned = ProfileSource(QuinticProfile(0.8), h=H).planned(1201)
    plans = []
    for size in (10**9, block):
        monkeypatch.setattr(adapters, "_PLAN_BLOCK", size)
        ik = PathIk(path, kin, q_start, name="ik")
        ik.plan(*planned)
        plans.append(ik._plan)
    np.testing.assert_array_equal(plans[1].keys, plans[0].keys)
    # the hold after the move is planned by its first two rows only (the rest cost no IK)
    moving = int(np.flatnonzero(np.abs(np.diff(planned[0])) > 0)[-1]) + 1
    assert plans[0].rows == moving + 2 < 1201
    np.testing.assert_array_equal(plans[1].out, plans[0].out)
    assert np.abs(plans[0].out[:, 6:18]).max() > 0.1  # rates planned: not vacuous


def test_a_row_off_the_plan_is_computed_as_it_comes(kin):
    path = tilted_line()
    other = ProfileSource(QuinticProfile(0.7), h=H, name="source")
    m_plan = _run_ik(kin, path, ProfileSource(QuinticProfile(0.8), h=H, name="source"), False)
    # planned for a 0.8 s move, run with a 0.7 s one: every moving row is off the plan
    q_start = kin.ik(path.pose(0.0)[0], path.pose(0.0)[1], np.array(Q0))
    m = Master(H)
    m.add(other)
    ik = m.add(PathIk(path, kin, q_start, name="ik"))
    ik.plan(*ProfileSource(QuinticProfile(0.8), h=H).planned(901))
    for p in ("s", "s_dot", "s_ddot"):
        m.connect(f"source.{p}", f"ik.{p}")
    m.record("ik.q_ref")
    res = m.run(900)
    want = _run_ik(kin, path, ProfileSource(QuinticProfile(0.7), h=H, name="source"), False)
    np.testing.assert_allclose(res["ik.q_ref"], want["ik.q_ref"], rtol=0, atol=1e-12)
    assert np.abs(res["ik.q_ref"] - m_plan["ik.q_ref"]).max() > 1e-3  # not the planned rows


def test_the_tracker_measures_a_trace_as_the_block_does_row_by_row(kin):
    rng = np.random.default_rng(3)
    q = Q0 + rng.normal(0, 0.1, (700, 6))
    block = TcpTracker(kin, noise_mm=0.02, seed=5)
    block.reset()
    rows_p, rows_true = [], []
    for n in range(q.shape[0]):
        block.set_input("q_link", q[n])
        block.compute_outputs(n)
        rows_p.append(block.outputs["p"].copy())
        rows_true.append(block.outputs["p_true"].copy())
    batch = TcpTracker(kin, noise_mm=0.02, seed=5)
    batch.reset()
    p1, t1 = batch.measure(q[:300])  # two blocks of rows, in order: one noise stream
    p2, t2 = batch.measure(q[300:])
    np.testing.assert_allclose(np.r_[t1, t2], np.array(rows_true), rtol=0, atol=1e-14)
    noise = np.array(rows_p) - np.array(rows_true)
    np.testing.assert_allclose(np.r_[p1, p2] - np.r_[t1, t2], noise, rtol=0, atol=1e-15)
