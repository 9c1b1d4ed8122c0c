"""The fixed-step block: both forms against the offline function, chunks, contract, errors.

Wiring under test::

    segment:  profile -> [ZeroDelayShaper] -> s, s_dot, s_ddot, done
    clock:    planner(tau) -> s_planner, s_dot_planner -> [ZeroDelayShaper]
                  -> s, s_dot, s_ddot, done;  [ZeroDelayShaper] -> tau_request -> planner
"""

import numpy as np
import pytest
from support import PAPER_SI as SI
from support import cases, refused_by_master

from zts_fmu.blocks.block import ZeroDelayShaper
from zts_fmu.blocks.contract import StepStatus
from zts_fmu.blocks.t_acc import largest_t_acc
from zts_fmu.blocks.ztd import ZtdError, delayed_shape, ztd_shape
from zts_fmu.motion.limits import HardLimits, path_joint_map
from zts_fmu.motion.profiles import JerkLimitedProfile, QuinticProfile, TrapezoidProfile
from zts_fmu.shaping.shaper import Shaper

H = 1e-3
PROFILES = [
    JerkLimitedProfile(1.0, 1.0, 2.0, 10.0),
    QuinticProfile(1.7),
    TrapezoidProfile(1.1, 0.3),
]
SHAPERS = [SI, Shaper([0.25, 0.5, 0.25], [0.0, 0.1, 0.2]), Shaper([0.6, 0.4], [0.0, 0.0004])]


def _run_clock(blk, prof, count=None):
    rows = []
    done = False
    while not done if count is None else len(rows) < count:
        s, sd, _ = prof.eval(blk.tau_next())
        done = blk.push(s, sd)
        rows.append((blk.s, blk.sd, blk.sdd))
    return np.array(rows)


@pytest.mark.parametrize("shaper", SHAPERS, ids=["si", "grid", "sub-step"])
@pytest.mark.parametrize("prof", PROFILES, ids=["jerk", "quintic", "trapezoid"])
def test_segment_form_equals_offline_exact(prof, shaper):
    ref = ztd_shape(prof, shaper, 0.25, H, "exact")
    blk = ZeroDelayShaper(shaper, H, 0.25)
    blk.load(prof)
    rows = []
    done = False
    while not done:
        done = blk.advance()
        rows.append((blk.s, blk.sd, blk.sdd))
    rows = np.array(rows)
    assert rows.shape[0] == ref.n_done + 1
    np.testing.assert_allclose(rows[:, 0], ref.s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows[:, 1], ref.sd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows[:, 2], ref.sdd, rtol=0, atol=1e-12)


@pytest.mark.parametrize("shaper", SHAPERS, ids=["si", "grid", "sub-step"])
@pytest.mark.parametrize("prof", PROFILES, ids=["jerk", "quintic", "trapezoid"])
def test_clock_form_equals_offline_streaming(prof, shaper):
    ref = ztd_shape(prof, shaper, 0.25, H, "streaming")
    blk = ZeroDelayShaper(shaper, H, 0.25, form="clock")
    blk.begin(prof.duration)
    rows = _run_clock(blk, prof)
    assert rows.shape[0] == ref.n_done + 1
    np.testing.assert_allclose(rows[:, 0], ref.s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows[:, 1], ref.sd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows[:, 2], ref.sdd, rtol=0, atol=1e-12)


def test_chunked_run_equals_one_run():
    prof = PROFILES[0]
    whole = ZeroDelayShaper(SI, H, 0.2)
    whole.load(prof)
    one = whole.run(1800)
    parts = ZeroDelayShaper(SI, H, 0.2)
    parts.load(prof)
    chunks = [parts.run(c) for c in (1, 17, 500, 282, 1000)]
    np.testing.assert_array_equal(np.vstack(chunks), one)
    # Clock form, chunked with a snapshot/restore in between.
    a = ZeroDelayShaper(SI, H, 0.2, form="clock")
    a.begin(prof.duration)
    full = _run_clock(a, prof, 1800)
    b = ZeroDelayShaper(SI, H, 0.2, form="clock")
    b.begin(prof.duration)
    first = _run_clock(b, prof, 333)
    snap = b.get_state()
    _run_clock(b, prof, 50)  # wander off, then come back
    b.set_state(snap)
    rest = _run_clock(b, prof, 1800 - 333)
    np.testing.assert_array_equal(np.vstack([first, rest]), full)


def test_streaming_against_exact_on_reference_move():
    prof = PROFILES[0]
    seg = ZeroDelayShaper(SI, H, 0.2)
    seg.load(prof)
    ex = seg.run(1700)
    clk = ZeroDelayShaper(SI, H, 0.2, form="clock")
    clk.begin(prof.duration)
    st = _run_clock(clk, prof, 1700)
    assert np.max(np.abs(ex[:, 0] - st[:, 0])) < 1e-9
    assert np.max(np.abs(ex[:, 1] - st[:, 1])) < 1e-6


def test_contract_segment_and_clock():
    prof = PROFILES[1]
    ref = ztd_shape(prof, SI, 0.2, H)
    blk = ZeroDelayShaper(SI, H, 0.2)
    blk.load(prof)
    blk.reset()
    got = [blk.outputs["s"][0]]
    for n in range(ref.n_done):
        assert blk.step(n, H) == StepStatus.OK
        got.append(blk.outputs["s"][0])
    np.testing.assert_allclose(got, ref.s, atol=1e-12)
    assert blk.outputs["done"][0] == 1.0
    # a block built for one step: the master refuses another, once, at compile
    assert blk.step_size == H
    assert "built for the step 0.001 s, but the run's step is h = 0.002 s" in refused_by_master(
        blk, 2 * H
    )

    sref = ztd_shape(prof, SI, 0.2, H, "streaming")
    clk = ZeroDelayShaper(SI, H, 0.2, form="clock")
    clk.begin(prof.duration)
    clk.reset()
    assert clk.feedthrough["s"] == ("s_planner", "s_dot_planner")
    got = []
    for n in range(sref.n_done + 1):
        s, sd, _ = prof.eval(clk.outputs["tau_request"][0])
        clk.set_input("s_planner", s)
        clk.set_input("s_dot_planner", sd)
        clk.compute_outputs(n)
        clk.compute_outputs(n)  # idempotent
        got.append(clk.outputs["s"][0])
        assert clk.step(n, H) == StepStatus.OK
    np.testing.assert_allclose(got, sref.s, atol=1e-12)


def test_reload_and_policy():
    calls = []

    def policy(profile):
        calls.append(profile.duration)
        return 0.5 * profile.duration

    blk = ZeroDelayShaper(SI, H, policy)
    for prof in PROFILES:
        blk.load(prof)
        blk.run(3000)
        assert blk.done and blk.s == pytest.approx(1.0, abs=1e-12)
        assert blk.t_acc == 0.5 * prof.duration
    assert calls == [p.duration for p in PROFILES]


def test_bad_input_is_caught_at_construction_or_load():
    with pytest.raises(ZtdError, match=r"t_acc = -0.1 s must satisfy 0 <= t_acc < T \(zero delay"):
        ZeroDelayShaper(SI, H, -0.1)
    with pytest.raises(ZtdError, match="t_acc = 'fast': it must be a number"):
        ZeroDelayShaper(SI, H, "fast")
    with pytest.raises(ZtdError, match="t_acc = nan"):
        ZeroDelayShaper(SI, H, float("nan"))
    with pytest.raises(ZtdError, match="step h = 0.0"):
        ZeroDelayShaper(SI, 0.0, 0.2)
    with pytest.raises(ZtdError, match="'turbo'"):
        ZeroDelayShaper(SI, H, 0.2, form="turbo")
    neg = Shaper([1.5, -0.5], [0.0, 0.1], allow_negative=True)
    # a negative impulse: the segment form proves it at load, with the path limits only
    with pytest.raises(ZtdError, match=r"impulse 2 \(A_2 = -0.5 .* needs limits=HardLimits"):
        ZeroDelayShaper(neg, H, 0.2)
    with pytest.raises(ZtdError, match="clock form sees its planner one sample at a time"):
        ZeroDelayShaper(neg, H, 0.2, form="clock")
    blk = ZeroDelayShaper(SI, H, 2.0)
    with pytest.raises(ZtdError, match=r"t_acc = 2.0 s must satisfy 0 <= t_acc < T.*T = 1.7"):
        blk.load(PROFILES[0])
    clk = ZeroDelayShaper(SI, H, 0.2, form="clock")
    with pytest.raises(ZtdError, match="T = inf"):
        clk.begin(float("inf"))
    with pytest.raises(ZtdError, match="segment form"):
        clk.load(PROFILES[0])
    with pytest.raises(ZtdError, match="before reset"):
        ZeroDelayShaper(SI, H, 0.2).reset()


def test_block_against_c_core():
    # The C core implements the same rule with its built-in quintic and trapezoid.
    core_mod = pytest.importorskip("zts_fmu.blocks.core")
    try:
        core_mod.core_library()
    except core_mod.CCompilerError as exc:  # pragma: no cover - machine without a compiler
        pytest.skip(str(exc))
    for name, prof in (("quintic", QuinticProfile(1.7)), ("trapezoid", TrapezoidProfile(1.7))):
        core = core_mod.CCore(SI, step=H, t_acc=0.2, move_duration=1.7, profile=name)
        s, sd, sdd, done = core.run_exact(1700)
        blk = ZeroDelayShaper(SI, H, 0.2)
        blk.load(prof)
        rows = blk.run(1700)
        np.testing.assert_allclose(rows[:, 0], s, rtol=0, atol=1e-12)
        np.testing.assert_allclose(rows[:, 1], sd, rtol=0, atol=1e-12)
        np.testing.assert_allclose(rows[:, 2], sdd, rtol=0, atol=1e-12)
        assert int(np.argmax(done)) == blk.n_done
        clk = ZeroDelayShaper(SI, H, 0.2, form="clock")
        clk.begin(1.7)
        rows = _run_clock(clk, prof, 1700)
        ext = core_mod.CCore(SI, step=H, t_acc=0.2, move_duration=1.7, profile="external")
        s, sd, sdd, done, _ = ext.run_streaming(lambda t, p=prof: p.eval(t)[:2], 1700)
        np.testing.assert_allclose(rows[:, 0], s, rtol=0, atol=1e-12)
        np.testing.assert_allclose(rows[:, 1], sd, rtol=0, atol=1e-11)
        # Curvature: Hermite second differences carry round-off times 1/h^2 = 1e6, and the
        # two implementations sum in different orders.
        np.testing.assert_allclose(rows[:, 2], sdd, rtol=0, atol=1e-7)
        assert int(np.argmax(done)) == clk.n_done


def test_segment_form_with_path_and_robot_gives_joint_setpoints():
    from modelica_like_models.robot import Q0, R_TOOL_DOWN, build_model
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.paths import LinePath

    kin = Kinematics(build_model())
    line = LinePath([1.8, -0.5, 0.8], [1.8, 0.5, 0.8], R_TOOL_DOWN)
    q_start = kin.ik(line.positions([0.0])[0], R_TOOL_DOWN, Q0)
    prof = PROFILES[0]
    blk = ZeroDelayShaper(SI, H, 0.2, path=line, kinematics=kin, q_warm=q_start)
    assert blk.output_ports["q_ref"].size == 6
    blk.load(prof)
    ref = ztd_shape(prof, SI, 0.2, H)
    done = False
    n = 0
    while not done:
        done = blk.advance()
        assert blk.status == StepStatus.OK
        p = blk.outputs["position"]
        np.testing.assert_allclose(p, line.positions([ref.s[n]])[0], atol=1e-15)
        tcp, _ = kin.fk(blk.outputs["q_ref"])
        assert np.linalg.norm(tcp - p) < 1e-9
        n += 1
    assert n == ref.n_done + 1
    np.testing.assert_allclose(blk.outputs["position"], [1.8, 0.5, 0.8], atol=1e-12)


def test_unreachable_pose_in_step_returns_error_status():
    from modelica_like_models.robot import Q0, R_TOOL_DOWN, build_model
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.paths import LinePath

    kin = Kinematics(build_model())
    far = LinePath([1.8, 0.0, 0.8], [4.5, 0.0, 0.8], R_TOOL_DOWN)
    q_start = kin.ik([1.8, 0.0, 0.8], R_TOOL_DOWN, Q0)
    blk = ZeroDelayShaper(SI, H, 0.5, path=far, kinematics=kin, q_warm=q_start)
    blk.load(QuinticProfile(2.0))
    status = StepStatus.OK
    for n in range(3000):
        status = blk.step(n, H)
        if status != StepStatus.OK:
            break
    assert status == StepStatus.ERROR
    assert "out of reach" in blk.message


def test_seeded_random_cases():
    # Random positive shapers, moves and t_acc; ZTS_CASES_SCALE scales the count.

    n_cases = cases(40)
    rng = np.random.default_rng(20240607)
    for case in range(n_cases):
        n_imp = int(rng.integers(1, 6))
        amps = rng.uniform(0.05, 1.0, n_imp)
        amps /= amps.sum()
        amps[-1] = 1.0 - amps[:-1].sum()
        times = np.concatenate(([0.0], np.cumsum(rng.uniform(0.0003, 0.08, n_imp - 1))))
        shaper = Shaper(amps, times)
        kind = case % 3
        if kind == 0:
            prof = QuinticProfile(rng.uniform(0.4, 2.0))
        elif kind == 1:
            prof = TrapezoidProfile(rng.uniform(0.4, 2.0), rng.uniform(0.05, 0.5))
        else:
            prof = JerkLimitedProfile(rng.uniform(0.01, 2.0), 1.0, 2.0, 10.0)
        T, t_n = prof.duration, shaper.duration
        if T <= t_n + 0.01:
            continue
        t_acc = rng.uniform(t_n + 1e-3, T - 0.01)
        h = float(rng.choice([5e-4, 1e-3, 2e-3]))
        info = f"case {case}: A={amps.tolist()} t={times.tolist()} T={T} t_acc={t_acc} h={h}"
        ex = ztd_shape(prof, shaper, t_acc, h, "exact")
        assert np.all(np.diff(ex.s) >= -1e-14), info
        assert ex.s.min() >= -1e-15 and ex.s.max() <= 1 + 1e-12, info
        assert 0.0 <= ex.end_time - (T - t_acc + t_n) <= h + 1e-12, info
        blk = ZeroDelayShaper(shaper, h, t_acc)
        blk.load(prof)
        rows = blk.run(ex.n_done + 1)
        np.testing.assert_allclose(rows[:, 0], ex.s, rtol=0, atol=1e-12, err_msg=info)
        st = ztd_shape(prof, shaper, t_acc, h, "streaming")
        clk = ZeroDelayShaper(shaper, h, t_acc, form="clock")
        clk.begin(T)
        got = _run_clock(clk, prof)
        np.testing.assert_allclose(got[:, 0], st.s, rtol=0, atol=1e-12, err_msg=info)
        np.testing.assert_allclose(got[:, 1], st.sd, rtol=0, atol=1e-12 / h, err_msg=info)


def test_one_block_runs_a_program_of_paths():
    from zts_fmu.motion.paths import LinePath

    a = LinePath([1.8, -0.5, 0.8], [1.8, 0.0, 0.8])
    b = LinePath([1.8, 0.0, 0.8], [1.6, 0.3, 0.9])
    blk = ZeroDelayShaper(SI, H, 0.25, path=a)
    ends = []
    for path in (a, b):
        blk.load(QuinticProfile(1.0), path=path)
        while not blk.advance():
            pass
        ends.append(blk.outputs["position"].copy())
    np.testing.assert_allclose(ends[0], [1.8, 0.0, 0.8], atol=1e-12)
    np.testing.assert_allclose(ends[1], [1.6, 0.3, 0.9], atol=1e-12)
    with pytest.raises(ZtdError, match="built without a path"):
        ZeroDelayShaper(SI, H, 0.25).load(QuinticProfile(1.0), path=a)


# ---- t_acc generalised (0 <= t_acc < T) and t_acc "auto" --------------------------------
def _run_segment(blk, prof):
    blk.load(prof)
    rows = []
    done = False
    while not done:
        done = blk.advance()
        rows.append((blk.s, blk.sd, blk.sdd))
    return np.array(rows)


def _assert_rows(rows, ref, tol=1e-12):
    assert rows.shape[0] == ref.n_done + 1
    for col, want in enumerate((ref.s, ref.sd, ref.sdd)):
        np.testing.assert_allclose(rows[:, col], want, rtol=0, atol=tol)


@pytest.mark.parametrize("t_acc", [0.0, 0.1, SI.duration, 0.3], ids=["0", "below", "t_n", "zero"])
@pytest.mark.parametrize("prof", PROFILES, ids=["jerk", "quintic", "trapezoid"])
def test_both_forms_take_any_t_acc_in_0_T_with_the_delay_left(prof, t_acc):
    # paper eq. 11 generalised: the move ends at T - t_acc + t_n, delay max(0, t_n - t_acc)
    T, t_n = prof.duration, SI.duration
    seg = ZeroDelayShaper(SI, H, t_acc)
    rows = _run_segment(seg, prof)
    _assert_rows(rows, ztd_shape(prof, SI, t_acc, H, "exact", allow_delay=True))
    assert seg.delay == max(0.0, t_n - t_acc)
    assert 0.0 <= seg.n_done * H - (T - t_acc + t_n) < H + 1e-12
    assert seg.end_time == T - t_acc + t_n
    clk = ZeroDelayShaper(SI, H, t_acc, form="clock")
    clk.begin(T)
    crow = _run_clock(clk, prof)
    _assert_rows(crow, ztd_shape(prof, SI, t_acc, H, "streaming", allow_delay=True))
    assert clk.delay == seg.delay
    if t_acc == 0.0:  # conventional delayed shaping, bit for bit
        d = delayed_shape(prof, SI, H)
        np.testing.assert_array_equal(rows, np.column_stack([d.s, d.sd, d.sdd]))


def test_auto_segment_form_is_the_limits_search_on_the_shaped_command():
    t_n = SI.duration
    cases = [  # (profile, limits, what the headroom allows)
        (QuinticProfile(1.0, length=1.2), HardLimits(path_speed=3.0, path_acc=12.0), "zero"),
        (QuinticProfile(1.0, length=1.0), HardLimits(path_speed=1.9), "delay"),
        (TrapezoidProfile(1.1, 0.3, length=1.0), HardLimits(path_speed=1 / (1.1 * 0.7)), "none"),
    ]
    for prof, lim, kind in cases:
        blk = ZeroDelayShaper(SI, H, "auto", limits=lim)
        rows = _run_segment(blk, prof)
        want = largest_t_acc(prof, SI, H, lim)
        assert blk.t_acc == want.t_acc and blk.t_acc_choice == want
        assert blk.delay == want.delay == max(0.0, t_n - want.t_acc)
        _assert_rows(rows, ztd_shape(prof, SI, want.t_acc, H, allow_delay=True))
        # the block's own command holds the limits (path speed L S', acceleration L S'')
        if lim.path_speed is not None:
            assert prof.length * np.max(np.abs(rows[:, 1])) <= lim.path_speed * (1 + 1e-6)
        if lim.path_acc is not None:
            assert prof.length * np.max(np.abs(rows[:, 2])) <= lim.path_acc * (1 + 1e-6)
        if kind == "zero":
            assert want.t_acc > t_n and blk.delay == 0.0
        elif kind == "delay":
            assert 0.0 < want.t_acc < t_n and blk.delay > 0.0
        else:  # the trapezoid cruises at its speed limit: no compression holds it
            assert want.t_acc == 0.0 and blk.delay == t_n


def test_auto_refusals_name_what_is_missing():
    with pytest.raises(ZtdError, match=r"needs limits=HardLimits"):
        ZeroDelayShaper(SI, H, "auto")
    with pytest.raises(ZtdError, match="at least one limit"):
        ZeroDelayShaper(SI, H, "auto", limits=HardLimits())
    with pytest.raises(ZtdError, match="joint limits needs path= and kinematics="):
        ZeroDelayShaper(SI, H, "auto", limits=HardLimits(joint_speed=[1.0] * 6))
    with pytest.raises(ZtdError, match="clock form does not see"):
        ZeroDelayShaper(SI, H, "auto", form="clock")
    with pytest.raises(ZtdError, match="limits are for t_acc = 'auto'"):
        ZeroDelayShaper(SI, H, 0.2, limits=HardLimits(path_speed=1.0))
    blk = ZeroDelayShaper(SI, H, "auto", limits=HardLimits(path_speed=1.0))
    with pytest.raises(ZtdError, match=r"even conventional shaping .* v \+\d+ %"):
        blk.load(QuinticProfile(1.0))  # peak 1.875 m/s over a 1 m/s limit


def test_auto_with_joint_limits_uses_the_joint_map():
    from modelica_like_models.robot import Q0, R_TOOL_DOWN, build_model
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.limits import CommandMap
    from zts_fmu.motion.paths import LinePath

    kin = Kinematics(build_model())
    line = LinePath([1.8, -0.5, 0.8], [1.8, 0.5, 0.8], R_TOOL_DOWN)
    q_start = kin.ik(line.positions([0.0])[0], R_TOOL_DOWN, Q0)
    prof = QuinticProfile(1.0, length=1.0)
    jmap = path_joint_map(line, kin, q_start)
    _, q1, _ = jmap(np.linspace(0.0, 1.0, 201))
    # a joint speed limit that binds before the (loose) path limits (a4 and a6 stay still
    # on this tool-down line: the closed-form IK holds them at 0, so they get a floor)
    qd_peak = np.maximum(np.max(np.abs(q1), axis=0) * 1.875, 1e-3)
    lim = HardLimits(path_speed=10.0, path_acc=100.0, joint_speed=qd_peak * 1.1)
    blk = ZeroDelayShaper(SI, H, "auto", path=line, kinematics=kin, q_warm=q_start, limits=lim)
    blk.load(prof)
    want = largest_t_acc(prof, SI, H, lim, sent=CommandMap(line, jmap))
    assert blk.t_acc == want.t_acc
    assert want.report.worst_limit is not None and want.report.worst_limit.startswith("joint")
    path_only = largest_t_acc(prof, SI, H, HardLimits(path_speed=10.0, path_acc=100.0))
    assert want.t_acc < path_only.t_acc  # the joint limit is the one that binds
