"""The pose-scheduled ZTD shaper: it reduces to the fixed rule, stays a monotonic convex
combination of the compressed profile, keeps zero delay only with t_acc > t_N max r.

    profile s(tau) --compress k--> s_acc --[ScheduledShaper: r(S_{n-1}) t_i]--> S_n
"""

import numpy as np
import pytest

from zts_fmu.blocks.scheduling import ScheduledShaper, TimeSchedule, scheduled_shape
from zts_fmu.blocks.ztd import ZtdError, ztd_shape
from zts_fmu.motion.profiles import JerkLimitedProfile, QuinticProfile, TrapezoidProfile
from zts_fmu.shaping.design import zv, zvd
from zts_fmu.shaping.shaper import Shaper

H = 1e-3
PROFILES = [JerkLimitedProfile(1.0, 1.0, 2.0, 10.0), QuinticProfile(1.7), TrapezoidProfile(1.3)]


@pytest.mark.parametrize("prof", PROFILES, ids=["jerk", "quintic", "trapezoid"])
@pytest.mark.parametrize("c", [1.0, 0.85, 1.2])
def test_constant_schedule_is_the_fixed_rule_with_scaled_times(prof, c):
    base = zvd(2.5, 0.14)
    scaled = Shaper(base.amplitudes, base.times * c)
    ref = ztd_shape(prof, scaled, 0.6, H, "exact")
    got = scheduled_shape(prof, base, TimeSchedule((0.0, 0.4, 1.0), (c, c, c)), 0.6, H)
    assert got.n_done == ref.n_done
    np.testing.assert_allclose(got.s, ref.s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.sd, ref.sd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.sdd, ref.sdd, rtol=0, atol=1e-11)


def _run(blk, prof):
    blk.load(prof)
    rows = []
    while True:
        done = blk.advance()
        rows.append((blk.s, blk.sd, blk.sdd, blk.ratio))
        if done:
            return np.array(rows)


@pytest.mark.parametrize("ratios", [(0.8, 1.0, 1.3), (1.3, 1.0, 0.75), (1.0, 2.5, 1.0)])
def test_varying_schedule_is_a_monotonic_convex_combination(ratios):
    prof = PROFILES[0]
    base = zv(2.5, 0.14)
    sched = TimeSchedule((0.0, 0.5, 1.0), ratios)
    t_acc = base.duration * max(ratios) + 0.02
    blk = ScheduledShaper(base, sched, H, t_acc)
    rows = _run(blk, prof)
    s, r = rows[:, 0], rows[:, 3]
    assert np.all(np.diff(s) >= 0.0) and s.min() >= 0.0 and s.max() <= 1.0
    assert s[-1] == 1.0 and blk.n_done == rows.shape[0] - 1
    # zero delay: the move ends no later than the unshaped one (t_acc > t_N max r)
    assert blk.n_done * H <= prof.duration + 1e-12
    # the rule: r_n follows the schedule at S_{n-1}, rising by at most h / (2 t_N) a step
    rho = H / (2 * base.duration)
    assert np.max(np.diff(r)) <= rho * (1 + 1e-12)
    for n in range(1, s.size):
        want, _ = sched.at(s[n - 1])
        assert r[n] == want or r[n] == pytest.approx(r[n - 1] + rho, abs=1e-15)
    # each output is the convex combination of compressed samples at the scheduled times
    k = blk.k
    for n in range(0, s.size, 37):
        acc = [prof.eval((n * H - t * r[n]) / k)[0] for t in base.times]
        assert s[n] == pytest.approx(float(base.amplitudes @ acc), abs=1e-15)


def test_derivatives_match_the_samples_on_a_smooth_schedule():
    prof = QuinticProfile(1.7)
    base = zv(2.5, 0.14)
    sched = TimeSchedule((0.0, 1.0), (1.25, 0.8))  # one piece, falling: no rate limit
    r = scheduled_shape(prof, base, sched, 0.5, H)
    fixed = ztd_shape(prof, base, 0.5, H, "exact")

    def mismatch(res):
        # central differences of S against dS and of dS against ddS (O(h^2) where smooth,
        # O(h) at the quintic's ends, where its third derivative jumps)
        return (np.max(np.abs(np.gradient(res.s, H) - res.sd)[2:-2]),
                np.max(np.abs(np.gradient(res.sd, H) - res.sdd)[2:-2]))  # fmt: skip

    (e1, e2), (_, f2) = mismatch(r), mismatch(fixed)
    assert e1 < 2e-5
    assert e2 < 1.01 * f2  # the schedule's r' and r'' terms make dS, ddS the derivatives


def test_snapshot_restore_and_chunks():
    prof = PROFILES[0]
    base = zv(2.5, 0.14)
    sched = TimeSchedule((0.0, 0.3, 1.0), (0.9, 1.1, 1.2))
    a = ScheduledShaper(base, sched, H, 0.3)
    a.load(prof)
    full = a.run(1500)
    b = ScheduledShaper(base, sched, H, 0.3)
    b.load(prof)
    first = b.run(400)
    snap = b.get_state()
    b.run(77)
    b.set_state(snap)
    rest = b.run(1100)
    np.testing.assert_array_equal(np.vstack([first, rest]), full)


def test_bad_input():
    base = zv(2.5, 0.14)
    sched = TimeSchedule((0.0, 1.0), (1.0, 1.5))
    with pytest.raises(ZtdError, match=r"largest t_n met along the move, t_N max r = 0\.3"):
        ScheduledShaper(base, sched, H, 0.3)
    with pytest.raises(ZtdError, match="rise strictly from 0 to 1"):
        TimeSchedule((0.0, 0.5, 0.5, 1.0), (1, 1, 1, 1))
    with pytest.raises(ZtdError, match="ratio -1.0 must be > 0"):
        TimeSchedule((0.0, 1.0), (1.0, -1.0))
    with pytest.raises(ZtdError, match="2..64 knots"):
        TimeSchedule((0.0,), (1.0,))
    # with delay allowed a slower-than-planned move is fine, and it still ends at s = 1
    r = scheduled_shape(PROFILES[1], base, sched, -0.1, H, allow_delay=True)
    assert r.s[-1] == 1.0 and r.k > 1.0


@pytest.mark.parametrize("profile", ["quintic", "trapezoid"])
@pytest.mark.parametrize("ratios", [(0.8, 1.0, 1.3), (1.3, 1.05, 0.75), (1.0, 2.5, 1.0)])
def test_block_against_c_core(profile, ratios):
    # the C core's exact form with a schedule follows the same rule (1e-12)
    core_mod = pytest.importorskip("zts_fmu.blocks.core")
    try:
        core_mod.core_library()
    except core_mod.CCompilerError as exc:  # pragma: no cover - machine without a compiler
        pytest.skip(str(exc))
    base = zvd(2.5, 0.14)
    sched = TimeSchedule((0.0, 0.3, 1.0), ratios)
    T = 1.7
    t_acc = base.duration * max(ratios) + 0.05
    prof = QuinticProfile(T) if profile == "quintic" else TrapezoidProfile(T)
    ref = scheduled_shape(prof, base, sched, t_acc, H)
    core = core_mod.CCore(base, step=H, t_acc=t_acc, move_duration=T, profile=profile,
                          schedule=sched)  # fmt: skip
    n = ref.n_done + 50
    s, sd, sdd, done = core.run_exact(n)
    blk = ScheduledShaper(base, sched, H, t_acc)
    blk.load(prof)
    rows = blk.run(n)
    np.testing.assert_allclose(s, rows[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(sd, rows[:, 1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(sdd, rows[:, 2], rtol=0, atol=1e-12)
    assert int(np.argmax(done)) == ref.n_done and done[-1]
    with pytest.raises(core_mod.CoreParameterError, match=r"t_N max r = "):
        core_mod.CCore(base, step=H, t_acc=base.duration * max(ratios) * 0.99,
                       move_duration=T, schedule=sched)  # fmt: skip
    with pytest.raises(core_mod.CoreParameterError, match="exact form"):
        core_mod.CCore(base, step=H, t_acc=t_acc, move_duration=T, profile="external",
                       schedule=sched)  # fmt: skip


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_follows_the_rule(version, tmp_path):
    # the shaper FMU with a pose schedule (its n_schedule, schedule_s, schedule_r) against
    # the Python block, through fmpy: 1e-12
    pytest.importorskip("fmpy")
    from fmu_helpers import Driver

    from zts_fmu.fmu import build_shaper_fmu

    base = zvd(2.5, 0.14)
    sched = TimeSchedule((0.0, 0.3, 1.0), (0.8, 1.0, 1.3))
    T, t_acc = 1.7, base.duration * 1.3 + 0.05
    built = build_shaper_fmu(base, fmi_version=version, out_dir=tmp_path, step=H,
                             t_acc=t_acc, move_duration=T, profile="trapezoid",
                             schedule=sched, model_identifier=f"ztd_sched{version}")  # fmt: skip
    drv = Driver(built.path, tmp_path / "unzip")
    drv.initialize()
    blk = ScheduledShaper(base, sched, H, t_acc)
    blk.load(TrapezoidProfile(T))
    n = 2000
    got, want = np.empty((n, 4)), np.empty((n, 4))
    for k in range(n):
        got[k, :3] = drv.get_real(["s", "s_dot", "s_ddot"])
        got[k, 3] = drv.get_bool("done")
        drv.do_step(k * H, H)
        blk.advance()
        want[k] = (blk.s, blk.sd, blk.sdd, blk.done)
    drv.close()
    np.testing.assert_allclose(got[:, :3], want[:, :3], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(got[:, 3], want[:, 3])
    assert want[-1, 3] == 1.0 and want[:, 3].sum() < n


def test_scenario_needs_a_map_for_the_map_variants():
    from cosim.experiment.scenario import ScenarioError, parse_scenario

    text = '[scenario]\nvariants = ["unshaped", "ztd_scheduled"]\n'
    with pytest.raises(ScenarioError, match="'ztd_scheduled' designs from a mode map"):
        parse_scenario(text)
    sc = parse_scenario(text + '[shaper]\nkind = "map"\nmap = "m.json"\n')
    assert sc["shaper.map"] == "m.json"
    # the map variants are opt-in: a scenario without a variant list does not run them
    assert "ztd_scheduled" not in parse_scenario("")["scenario.variants"]


@pytest.mark.slow
def test_zts_run_with_a_map_scenario(tmp_path, capsys):
    # zts run: shaper.kind = "map" with a map file; the scheduled variant runs in the loop
    import json

    from cosim.cli import main
    from zts_fmu.modes.mode_map import ModeMap, grid_axes

    axes = grid_axes((1.6, 2.0, -0.6, 0.6, 0.6, 1.0), 2)
    pts = np.array([[x, y, z] for x in axes[0] for y in axes[1] for z in axes[2]])
    f = 2.4 + 0.2 * pts[:, 1]  # 2.3 Hz at the line's start, 2.5 Hz at its end
    z = np.full(len(pts), 0.14)
    one = np.ones((len(pts), 1))
    mm = ModeMap(positions=pts, q=np.zeros((len(pts), 6)), freq_hz=f[:, None],
                 zeta=z[:, None], freq_std_hz=0 * one, zeta_std=0 * one, grid=axes,
                 box=[1.6, 2.0, -0.6, 0.6, 0.6, 1.0], tcp_freq_hz=np.c_[f, f, f],
                 tcp_zeta=np.c_[z, z, z])  # fmt: skip
    mm.save(str(tmp_path / "m.json"))
    sc = tmp_path / "s.toml"
    sc.write_text(
        '[scenario]\nduration = 3.0\nvariants = ["unshaped", "ztd_robust", "ztd_scheduled"]\n'
        f'[shaper]\nkind = "map"\nmap = "{tmp_path / "m.json"}"\n[program]\nrun = false\n'
    )
    assert main(["run", str(sc), "--json", "--out", str(tmp_path / "runs")]) == 0
    out = json.loads(capsys.readouterr().out)
    unshaped = out["variants"]["unshaped"]
    for name in ("ztd_robust", "ztd_scheduled"):
        v = out["variants"][name]
        # path exact and far less vibration than the unshaped move
        assert v["path_deviation_m"] < 1e-9
        assert v["residual_mm"] < 0.25 * unshaped["residual_mm"]


@pytest.mark.slow
def test_zts_shape_with_a_map(tmp_path, capsys):
    import json

    from cosim.cli import main
    from zts_fmu.modes.mode_map import ModeMap, grid_axes

    box = [1.6, 2.0, -0.6, 0.6, 0.6, 1.0]
    axes = grid_axes(box, 2)
    pts = np.array([[x, y, z] for x in axes[0] for y in axes[1] for z in axes[2]])
    f = 2.4 + 0.3 * pts[:, 1]
    z = np.full(len(pts), 0.14)
    one = np.ones((len(pts), 1))
    mm = ModeMap(positions=pts, q=np.zeros((len(pts), 6)), freq_hz=f[:, None],
                 zeta=z[:, None], freq_std_hz=0 * one, zeta_std=0 * one, grid=axes, box=box,
                 tcp_freq_hz=np.c_[f, f, f], tcp_zeta=np.c_[z, z, z])  # fmt: skip
    mm.save(str(tmp_path / "m.json"))
    # a fixed t_acc: each map variant at max(t_acc, its largest t_n + 20 ms), zero delay
    assert main(["shape", "--map", str(tmp_path / "m.json"), "--t-acc", "0.2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    sched = out["ztd_scheduled"]
    assert sched["path_deviation"] < 1e-9  # the path stays exact
    # zero delay: the scheduled move ends before the unshaped one
    assert sched["end_time"] < out["unshaped"]["end_time"]
    # along y from -0.5 to 0.5 the map's mode runs 2.25 -> 2.55 Hz: ratio 1 at the end
    lo, hi = out["mode_map"]["freq_hz_range"]
    assert lo == pytest.approx(2.25, abs=1e-9) and hi == pytest.approx(2.55, abs=1e-9)
    assert out["mode_map"]["scheduled"]["ratio_range"][0] == pytest.approx(1.0, abs=1e-12)
    assert main(["shape", "--map", str(tmp_path / "none.json")]) == 2


# ---- the clock (streaming) form --------------------------------------------------------
def _clock_run(blk, prof, latency=0):
    """Drive a clock-form block with its planner: the answer to each announced tau."""
    from zts_fmu.blocks.scheduling import ScheduledClockShaper

    assert isinstance(blk, ScheduledClockShaper) or blk.form == "clock"
    blk.begin(prof.duration)
    asked = []
    rows = []
    while True:
        asked.append(blk.tau_next())
        tau = asked[-1 - latency] if len(asked) > latency else 0.0
        s, sd, _ = prof.eval(tau)
        done = blk.push(s, sd)
        rows.append((blk.s, blk.sd, blk.sdd, getattr(blk, "ratio", 1.0)))
        if done:
            return np.array(rows)


@pytest.mark.parametrize("prof", PROFILES, ids=["jerk", "quintic", "trapezoid"])
@pytest.mark.parametrize("c", [1.0, 0.85, 1.2])
@pytest.mark.parametrize("latency", [0, 1])
def test_clock_form_constant_schedule_is_the_streaming_rule(prof, c, latency):
    # r = c: the streaming rule of docs/ztd-discrete.md with impulse times c t_i. The
    # scheduled form evaluates the cubic Hermite factored (y_j - y_j+1 first), the fixed
    # rule with its weights over h and h^2: that one loses up to ~1e-12 in s_dot and
    # ~1.3e-9 in s_ddot to cancellation (the factored form ~7e-12; measured against long
    # double on 20,000 random intervals), so the bounds are the fixed rule's rounding
    from zts_fmu.blocks.scheduling import ScheduledClockShaper

    base = zvd(2.5, 0.14)
    scaled = Shaper(base.amplitudes, base.times * c)
    ref = ztd_shape(prof, scaled, 0.6, H, "streaming", planner_latency=latency)
    blk = ScheduledClockShaper(base, TimeSchedule((0.0, 0.4, 1.0), (c, c, c)), H, 0.6,
                               planner_latency=latency)  # fmt: skip
    rows = _clock_run(blk, prof, latency)
    assert blk.n_done == ref.n_done == rows.shape[0] - 1
    np.testing.assert_allclose(rows[:, 0], ref.s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows[:, 1], ref.sd, rtol=0, atol=1e-11)
    np.testing.assert_allclose(rows[:, 2], ref.sdd, rtol=0, atol=3e-9)


@pytest.mark.parametrize("ratios", [(0.8, 1.0, 1.3), (1.3, 1.05, 0.75), (1.0, 2.5, 1.0)])
def test_clock_form_follows_the_segment_form(ratios):
    # a varying schedule: the same r rule; the cubic Hermite between planner samples is
    # exact on the trapezoid's quadratic pieces, so with its compressed acceleration steps
    # on the step grid (T = 1.5 s, k T / 5 a whole number of steps) S and dS agree with
    # the exact form to round-off (ddS jumps at the steps in the exact form only)
    base = zvd(2.5, 0.14)
    sched = TimeSchedule((0.0, 0.3, 1.0), ratios)
    t_acc = 0.6 if base.duration * max(ratios) < 0.6 else 1.05  # k = 0.6 or 0.3
    prof = TrapezoidProfile(1.5, 1.0 / 3.0)  # ramps of 0.5 s
    seg = scheduled_shape(prof, base, sched, t_acc, H)
    clk = scheduled_shape(prof, base, sched, t_acc, H, rule="streaming")
    assert clk.rule == "scheduled streaming"
    assert clk.n_done in (seg.n_done, seg.n_done + 1)  # the streaming end: one step later
    n = seg.n_done + 1
    s_clk = np.r_[clk.s, np.ones(max(0, n - clk.s.size))][:n]
    np.testing.assert_allclose(s_clk, seg.s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(clk.sd[: n - 1], seg.sd[: n - 1], rtol=0, atol=1e-9)
    # monotonic, inside [0, 1], ends at 1 (convex combination of the planner's samples)
    assert np.all(np.diff(clk.s) >= 0.0) and clk.s.min() >= 0.0 and clk.s[-1] == 1.0
    # a smooth profile: agreement to the Hermite interpolation error, O(h^4 s_acc^(4))
    q = QuinticProfile(1.5)
    a = scheduled_shape(q, base, sched, t_acc, H)
    b = scheduled_shape(q, base, sched, t_acc, H, rule="streaming")
    m = a.s.size
    assert np.max(np.abs(b.s[:m] - a.s)) < 1e-10 and np.max(np.abs(b.sd[:m] - a.sd)) < 5e-7


def test_clock_form_snapshot_restore_and_repeated_outputs():
    from zts_fmu.blocks.scheduling import ScheduledClockShaper

    base = zv(2.5, 0.14)
    sched = TimeSchedule((0.0, 0.3, 1.0), (0.9, 1.1, 1.2))
    prof = PROFILES[0]
    full = _clock_run(ScheduledClockShaper(base, sched, H, 0.3), prof)
    b = ScheduledClockShaper(base, sched, H, 0.3)
    b.begin(prof.duration)
    rows = []

    def push(blk):
        s, sd, _ = prof.eval(blk.tau_next())
        blk.push(s, sd)
        return (blk.s, blk.sd, blk.sdd, blk.ratio)

    for _ in range(400):
        rows.append(push(b))
    snap = b.get_state()
    for _ in range(77):
        push(b)
    b.set_state(snap)
    while len(rows) < full.shape[0]:
        rows.append(push(b))
    np.testing.assert_array_equal(np.array(rows), full)
    # the block contract: compute_outputs twice at one step gives the same outputs
    c = ScheduledClockShaper(base, sched, H, 0.3)
    c.begin(prof.duration)
    c.reset()
    for n in range(600):
        s, sd, _ = prof.eval(c.outputs["tau_request"][0])
        c.inputs["s_planner"][0], c.inputs["s_dot_planner"][0] = s, sd
        c.compute_outputs(n)
        first = (c.s, c.sd, c.sdd)
        c.compute_outputs(n)
        assert (c.s, c.sd, c.sdd) == first
        assert first == tuple(full[n, :3])
        c.step(n, H)
    with pytest.raises(ZtdError, match=r"t_N max r = 0\.3"):
        ScheduledClockShaper(base, TimeSchedule((0.0, 1.0), (1.0, 1.5)), H, 0.3)


# ---- the schedule from a mode map and its t_acc at the limits ---------------------------
def test_schedule_from_modes_smooths_and_never_shrinks_the_delay():
    from zts_fmu.blocks.scheduling import schedule_from_modes

    sig = np.linspace(0.0, 1.0, 21)
    f = 2.0 + 0.5 * np.abs(sig - 0.5)  # a kink at the middle, as a map's grid cell edge
    z = np.full(sig.size, 0.14)
    raw, f_raw, _ = schedule_from_modes(sig, f, z, degree=None, rising=False)
    fd = f * np.sqrt(1 - z * z)
    np.testing.assert_allclose(raw.ratio, fd[-1] / fd, rtol=0, atol=1e-15)
    assert f_raw == f[-1]
    sch, f_ref, z_ref = schedule_from_modes(sig, f, z)
    r = np.array(sch.ratio)
    assert r[-1] == 1.0 and np.all(np.diff(r) >= 0.0)
    # the cubic fit of the damped frequency, then the running minimum from the end
    from numpy.polynomial import Polynomial

    fit = Polynomial.fit(sig, fd, 3)(sig)
    want = np.minimum.accumulate((fit[-1] / fit)[::-1])[::-1]
    np.testing.assert_allclose(r, want, rtol=0, atol=1e-14)
    assert f_ref == pytest.approx(fit[-1] / np.sqrt(1 - 0.14**2), abs=1e-12)
    assert z_ref == pytest.approx(0.14, abs=1e-12)


@pytest.mark.parametrize("ratios", [(0.8, 1.0, 1.3), (1.3, 1.0, 0.75)])
@pytest.mark.parametrize("t_acc", [0.05, 0.45])
def test_scheduled_delay_and_end_time_are_the_scheduled_ones(ratios, t_acc):
    # the move ends when n h - t_N r_n >= k T: end_time = T - t_acc + t_N r at that step,
    # not the unscaled T - t_acc + t_N of the fixed form (within one step of the done step)
    prof = PROFILES[2]
    base = zv(2.5, 0.14)
    sched = TimeSchedule((0.0, 0.5, 1.0), ratios)
    blk = ScheduledShaper(base, sched, H, t_acc, allow_delay=True)
    blk.load(prof)
    assert blk.end_time == pytest.approx(prof.duration - t_acc + base.duration * max(ratios))
    _run(blk, prof)
    r_end = blk.ratio
    assert r_end == pytest.approx(ratios[-1], abs=1e-3)  # read at S_{n-1}, just short of 1
    assert blk.end_time == pytest.approx(prof.duration - t_acc + base.duration * r_end, abs=1e-12)
    assert abs(blk.n_done * H - blk.end_time) <= H
    assert blk.delay == pytest.approx(max(0.0, base.duration * r_end - t_acc), abs=1e-12)


@pytest.mark.parametrize("t_acc", [0.05, 0.45])
def test_scheduled_clock_form_delay_and_end_time(t_acc):
    # the clock form ends one step after the exact rule's end (docs/ztd-scheduled.md)
    from zts_fmu.blocks.scheduling import ScheduledClockShaper

    prof = PROFILES[2]
    base = zv(2.5, 0.14)
    blk = ScheduledClockShaper(base, TimeSchedule((0.0, 0.5, 1.0), (0.8, 1.0, 1.3)), H, t_acc,
                               allow_delay=True)  # fmt: skip
    _clock_run(blk, prof)
    want = prof.duration - t_acc + base.duration * blk.ratio
    assert blk.end_time == pytest.approx(want, abs=1e-12)
    assert 0.0 <= blk.n_done * H - blk.end_time <= 2 * H
    assert blk.delay == pytest.approx(max(0.0, want - prof.duration), abs=1e-12)


def test_schedule_read_from_the_last_interval_is_at2_to_the_bit():
    # the clock form's at2_from (scan from the last call's interval) against at2 (scan
    # from knot 0): the same interval, the same operations, so the same floats
    from support import cases

    rng = np.random.default_rng(25)
    for _ in range(cases(20)):
        k = int(rng.integers(2, 9))
        sigma = np.r_[0.0, np.sort(rng.uniform(0.01, 0.99, k - 2)), 1.0]
        sched = TimeSchedule(tuple(sigma), tuple(rng.uniform(0.5, 2.0, k)))
        j = 0
        for sig in np.r_[-0.1, np.sort(rng.uniform(0, 1, 50)), 1.0, 1.2, rng.uniform(0, 1, 5)]:
            r, g, g2, j = sched.at2_from(float(sig), j)
            assert (r, g, g2) == sched.at2(float(sig))
            assert 0 <= j < k - 1
