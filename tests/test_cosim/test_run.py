"""The main job: `zts run` end to end, its JSON contract, the run folder, and the metrics.

Wiring of every variant (cosim.runner)::

    source --s, s_dot, s_ddot--> command (path + IK) --q_ref, v_ff, a_ff--> plant --q_link-->
        tracker --p-->
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os

import numpy as np
import pytest

from cosim.cli import main
from cosim.experiment.metrics import (
    MetricsError,
    move_end,
    move_metrics,
    overshoot,
    rigid_band,
    rigid_bound,
    settle_time,
)
from cosim.experiment.scenario import VARIANTS
from cosim.output.figures.run import FIGURES
from cosim.output.mcap_log import read_summary
from zts_fmu.shaping.shaper import PAPER_SI_TIMES

KEYS = {
    "peak_path_speed",
    "peak_path_acc",
    "limit_ratio",
    "limits_ok",
    "move_end_s",
    "settle_s",
    "overshoot_mm",
    "overshoot_z_mm",
    "overshoot_y_mm",
    "residual_mm",
    "path_deviation_m",
    "failed",
}


# ---------------------------------------------------------------- metrics on known traces
def test_metrics_of_a_decaying_oscillation():
    # p_y = 1 + A e^{-a t'} sin(w t') after the command stops at t_end = 1 s
    h, t_end, A, a, w = 1e-3, 1.0, 5e-3, 1.5, 2 * math.pi * 3.0
    t = np.arange(0, 4.0 + h / 2, h)
    cmd = np.zeros((t.size, 3))
    cmd[:, 1] = np.clip(t / t_end, 0, 1)
    meas = cmd.copy()
    tp = np.maximum(t - t_end, 0)
    meas[:, 1] += np.where(t >= t_end, A * np.exp(-a * tp) * np.sin(w * tp), 0)
    assert move_end(t, cmd) == pytest.approx(t_end, abs=h)
    m = move_metrics(t, meas, cmd, 0.0)
    # the first peak: d/dt' = 0 at tan(w t') = w / a
    tpk = math.atan2(w, a) / w
    assert m["overshoot_y_mm"] == pytest.approx(
        1e3 * A * math.exp(-a * tpk) * math.sin(w * tpk), rel=1e-4
    )
    assert m["overshoot_mm"] == m["overshoot_y_mm"] and m["overshoot_z_mm"] == 0.0
    # settled for good once the envelope's peaks stay below 1 mm: the last sample at or
    # above 1 mm is within one period of where the envelope crosses 1 mm
    t_env = t_end + math.log(A / 1e-3) / a
    assert t_env - 1.0 / 3.0 <= m["settle_s"] <= t_env + h
    err = np.abs(meas[:, 1] - 1.0)
    i = np.searchsorted(t, m["settle_s"])
    assert err[i:].max() < 1e-3 and err[i - 1] >= 1e-3
    assert m["residual_mm"] == pytest.approx(1e3 * np.max(err[t >= t_end + 0.5 - 1e-12]), rel=1e-12)


def test_settle_none_when_never_within_tolerance_and_rigid_bound():
    t = np.arange(10) * 0.1
    p = np.zeros((10, 3))
    p[:, 0] = 0.01
    assert settle_time(t, p, np.zeros(3)) is None
    assert settle_time(t, np.zeros((10, 3)), np.zeros(3)) == 0.0
    # cruise reached: L/v + v/a; triangle: 2 sqrt(L/a)
    assert rigid_bound(1.0, 1.0, 2.0) == 1.5
    assert rigid_bound(0.1, 1.0, 2.0) == pytest.approx(2 * math.sqrt(0.05), rel=1e-15)
    with pytest.raises(MetricsError, match="v_max = 0"):
        rigid_bound(1.0, 0, 2.0)
    with pytest.raises(MetricsError, match="no samples at or after"):
        overshoot(t, p, np.zeros(3), 5.0)


def test_rigid_band_overshoot_split_and_band_margin_on_known_traces():
    # rigid floor: the time-optimal 1 m move at 1 m/s, 2 m/s^2 ends at 1.5 s decelerating
    # at 2 m/s^2, so it is within d of the end from 1.5 - sqrt(2 d / 2) on
    assert rigid_band(1.0, 1.0, 2.0, 1e-3) == pytest.approx(1.5 - math.sqrt(1e-3), abs=1e-15)
    assert rigid_band(1.0, 1.25, 3.1, 1e-4) == pytest.approx(
        1.0 / 1.25 + 1.25 / 3.1 - math.sqrt(2e-4 / 3.1), abs=1e-15
    )
    with pytest.raises(MetricsError, match="braking distance"):
        rigid_band(1.0, 1.0, 2.0, 0.3)
    # a move along +y that passes its end by 0.8 mm, swings back 0.3 mm short, then rests
    h = 1e-3
    t = np.arange(0, 3.0 + h / 2, h)
    cmd = np.zeros((t.size, 3))
    cmd[:, 1] = np.clip(t, 0, 1)
    true = cmd.copy()
    tp = t - 1.0
    true[:, 1] += np.where((tp > 0) & (tp < 0.2), 0.8e-3 * np.sin(np.pi * tp / 0.2), 0.0)
    true[:, 1] -= np.where((tp >= 0.2) & (tp < 0.4), 0.3e-3 * np.sin(np.pi * (tp - 0.2) / 0.2), 0)
    m = move_metrics(t, true, cmd, 0.0, p_true=true)
    assert m["overshoot_past_mm"] == pytest.approx(0.8, abs=1e-6)
    assert m["rebound_mm"] == pytest.approx(0.3, abs=1e-6)
    # the TCP enters the 1 mm band on the way in (0.999 s) and stays: the 0.8 mm peak after
    # the move end is what leaves 0.2 mm to the band's edge
    assert m["settle_true_s"] == m["settle_s"] == pytest.approx(1.0 - 1e-3, abs=h + 1e-12)
    assert m["band_margin_mm"] == pytest.approx(1.0 - 0.8, abs=1e-6)
    # 0.1 mm: the last sample at or above 0.1 mm is in the rebound's fall to zero
    s01 = m["settle_01mm_true_s"]
    assert 1.2 < s01 < 1.4
    assert abs(true[t >= s01, 1] - cmd[-1, 1]).max() < 1e-4


def test_fastest_within_limits_skips_overruns_and_unsettled():
    from cosim.output.report import fastest_within_limits

    v = {
        "a": {"settle_s": 1.2, "limits_ok": False},
        "b": {"settle_s": 1.6, "limits_ok": True},
        "c": {"settle_s": 1.5, "limits_ok": True},
        "d": {"settle_s": None, "limits_ok": True},
    }
    assert fastest_within_limits(v) == "c"
    assert fastest_within_limits({"a": v["a"]}) is None


def test_settle_design_band_is_a_noise_margin_inside_1_mm():
    from cosim.experiment.designs import SETTLE_NOISE_SIGMAS, settle_design_band
    from cosim.experiment.settings import TrackerSettings
    from zts_fmu.errors import ZtsError

    def band(noise_mm):
        return settle_design_band(TrackerSettings(noise_mm=noise_mm, seed=1))

    assert band(0.0) == 1e-3  # a noise-free tracker: the band itself
    assert band(0.02) == pytest.approx(1e-3 - SETTLE_NOISE_SIGMAS * 0.02e-3, abs=1e-18)
    assert SETTLE_NOISE_SIGMAS == 2.5 and band(0.02) == pytest.approx(0.95e-3, abs=1e-18)
    with pytest.raises(ZtsError, match="tracker.noise_mm = 0.2"):
        band(0.2)


def test_every_variant_is_one_registry_entry():
    # the scenario, the scheduler, zts shape and the plots look variants up in one table
    from cosim.commands.shape import VARIANTS as SHAPE
    from cosim.experiment.designs import DESIGNS
    from cosim.experiment.variants import VARIANTS as REGISTRY
    from cosim.experiment.variants import fig1_variants, program_variants, shape_variants
    from cosim.output.figures.run import _style
    from zts_fmu.blocks.path_shaping import FIG1_VARIANTS

    assert tuple(REGISTRY) == VARIANTS
    assert set(fig1_variants()) == set(FIG1_VARIANTS)
    assert SHAPE == shape_variants() and set(SHAPE) == {*FIG1_VARIANTS, "ztd_paper"}
    assert all(_style(n) == v.style for n, v in REGISTRY.items())
    assert {"unshaped", "delayed", "ztd", "ztd_identified"} <= set(program_variants())
    for name, v in REGISTRY.items():
        assert v.name == name and v.description and v.style, name
        assert v.needs_design in (None, *DESIGNS), name  # every design is one DESIGNS entry


# ---------------------------------------------------------------- the main job
@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["run", "--out", str(out / "r"), "--json"])
    return code, out / "r", buf.getvalue()


@pytest.mark.slow
def test_zts_run_json_contract_and_run_folder(default_run):
    code, run_dir, out = default_run
    assert code == 0
    doc = json.loads(out)  # exactly one JSON object on stdout (progress went to stderr)
    assert set(doc) >= {"variants", "rigid_bound_s", "run_dir", "mcap"}
    assert set(doc) - {"variants", "rigid_bound_s", "run_dir", "mcap"} <= {
        "rigid_band_s",
        "rigid_band_01mm_s",
        "fastest",
        "columns",
    }
    assert doc["rigid_band_01mm_s"] == pytest.approx(1.5 - math.sqrt(1e-4), abs=1e-12)
    default = set(load_default()["scenario.variants"])  # every variant but the opt-in ones
    assert set(doc["variants"]) == default
    for v in doc["variants"].values():
        assert set(v) >= KEYS  # the contract's keys (and the run's t_acc, delay, ...)
    assert doc["run_dir"] == os.path.abspath(run_dir)
    for name in FIGURES:
        assert (run_dir / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["variants"] == doc["variants"]
    log = read_summary(doc["mcap"])  # CRCs validated
    topics = {c["topic"] for c in log["channels"]}
    for v in default:
        assert {f"/{v}/joint_setpoints", f"/{v}/tcp"} <= topics
    assert "scenario" in log["metadata"] and "metrics/ztd" in log["metadata"]
    assert "/program/ztd/tcp" in topics


@pytest.mark.slow
def test_zts_run_reproduces_the_paper_claims(default_run):
    _code, run_dir, _out = default_run
    s = json.loads((run_dir / "summary.json").read_text())
    v = s["variants"]
    h = s["scenario"]["scenario"]["step"]
    T = s["unshaped_T_s"]
    t_acc = 0.2  # paper IV-C, the ztd_paper variant
    t_n = PAPER_SI_TIMES[-1]
    # the unshaped trapezoid at the limits is the rigid bound: T = L / v + v / a (1 m, 1, 2)
    assert s["rigid_bound_s"] == pytest.approx(1.5, abs=1e-12)
    assert T == pytest.approx(1.5, abs=1e-12)
    # zero time delay: the shaped move ends at T - t_acc + t_n < T (paper III-B)
    assert v["ztd_paper"]["move_end_s"] == pytest.approx(T - t_acc + t_n, abs=h + 1e-9)
    assert v["ztd_paper"]["move_end_s"] < v["unshaped"]["move_end_s"]
    # conventional shaping is delayed by t_n (paper IV-C: "about 0.2 s")
    assert v["delayed"]["move_end_s"] == pytest.approx(T + t_n, abs=h + 1e-9)
    # the path is kept by shaping s; joint-space shaping bends it (paper Fig. 1)
    assert v["ztd_paper"]["path_deviation_m"] < 1e-6
    assert v["joint"]["path_deviation_m"] > 0.5e-3
    # shaping reduces the overshoot; the shaper designed for this plant's modes most
    for name in ("ztd_paper", "ztd", "delayed", "ztd_identified"):
        assert v[name]["overshoot_mm"] < 0.5 * v["unshaped"]["overshoot_mm"], name
    assert v["ztd_identified"]["overshoot_mm"] < v["ztd"]["overshoot_mm"]
    assert v["ztd_identified"]["settle_s"] is not None
    ident = s["identification"]
    assert ident["band_hz"] is not None
    # every shaped move ends at T - t_acc + t_n (eq. 11 generalised, 0 <= t_acc < T)
    t_n_id, t_acc_id = ident["shaper"]["duration"], ident["t_acc_s"]
    assert v["ztd_identified"]["t_acc_s"] == t_acc_id
    assert v["ztd_identified"]["move_end_s"] == pytest.approx(T - t_acc_id + t_n_id, abs=h + 1e-9)
    assert v["ztd_identified"]["delay_s"] == pytest.approx(max(0.0, t_n_id - t_acc_id), abs=1e-15)
    # the spot-weld program: three moves with dwells, each compressed and shaped
    prog = s["program"]
    assert set(prog) == set(s["scenario"]["program"]["variants"])
    for name, pr in prog.items():
        assert len(pr["moves"]) == 3, name
        for mv in pr["moves"]:
            assert mv["path_deviation_m"] < 1e-6
        assert pr["limits_ok"], name  # t_acc auto on every move
    assert prog["unshaped"]["program_end_s"] <= prog["ztd"]["program_end_s"]


@pytest.mark.slow
def test_zts_run_holds_the_limits_it_states(default_run):
    # the built-in scenario has no headroom (hard = programmed 1 m/s, 2 m/s^2): compression
    # by k raises path speed by 1/k and acceleration by 1/k^2 (eq. 11), so the paper's
    # fixed t_acc = 0.2 s breaks them and "auto" finds t_acc = 0, conventional shaping
    _code, run_dir, out = default_run
    s = json.loads((run_dir / "summary.json").read_text())
    v = s["variants"]
    doc = json.loads(out)
    T, t_acc = s["unshaped_T_s"], 0.2
    k = (T - t_acc) / T
    assert s["limits"]["hard"]["path_speed"] == 1.0 and s["limits"]["hard"]["path_acc"] == 2.0
    # measured on the setpoints sent: differences at 1 ms of the IK's joint setpoints and
    # their FK, which carry the IK's 1e-10 m into the second differences (4e-10 / h^2 =
    # 4e-4 m/s^2 at most; SAMPLED_RTOL = 1e-3 of the limit is the margin)
    un = v["unshaped"]
    assert un["limits_ok"] and un["limits"] == "ok"
    assert un["peak_path_speed"] == pytest.approx(1.0, rel=1e-6)
    assert un["peak_path_acc"] == pytest.approx(2.0, abs=4e-4)
    assert un["peak_path_acc_normal"] < 4e-4  # a line: no normal part but the IK's noise
    paper = v["ztd_paper"]
    assert not paper["limits_ok"]
    # a positive shaper averages the compressed profile: its peaks are at most 1/k, 1/k^2
    # times the programmed ones, and the 1 m line cruises long enough to reach the speed
    # (the clock-driven block's streaming rule, cubic Hermite between planner samples, reads
    # up to 7e-6 above 1/k in the setpoints' differences near the acceleration steps)
    assert paper["peak_path_speed"] <= (1.0 / k) * (1 + 2e-5)
    assert paper["peak_path_speed"] > 1.0 / k - 1e-3
    assert 2.0 < paper["peak_path_acc"] <= 2.0 / k**2 + 4e-4
    assert paper["limit_ratio"] == pytest.approx(paper["peak_path_acc"] / 2.0, rel=1e-12)
    assert paper["limits"].startswith("a +")
    ztd = v["ztd"]
    assert ztd["limits_ok"] and ztd["t_acc_auto"] and ztd["t_acc_s"] == 0.0
    assert ztd["delay_s"] == pytest.approx(PAPER_SI_TIMES[-1], abs=1e-15)
    for name in ("delayed", "ztd", "ztd_identified", "jerk_limited", "cartesian"):
        assert v[name]["limits_ok"], name
        assert v[name]["limit_ratio"] <= 1.0 + 2e-4, name  # the IK's noise, above
        assert v[name]["failed"] is None, name
    for name, m in doc["variants"].items():  # --json carries the limit keys too
        assert m["limits_ok"] == v[name]["limits_ok"]
        assert m["limit_ratio"] == v[name]["limit_ratio"]


def test_zts_run_bad_scenario_exits_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant]\nfrequency_scle = 1.1\n")
    assert main(["run", str(bad), "--json", "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown scenario key 'plant.frequency_scle'" in err[0]
    assert main(["run", str(tmp_path / "none.toml")]) == 2
    assert "cannot read scenario file" in capsys.readouterr().err


@pytest.mark.slow
def test_short_scenario_on_the_linear_plant(tmp_path, capsys):
    sc = tmp_path / "short.toml"
    sc.write_text(
        '[scenario]\nduration = 2.0\nvariants = ["unshaped", "ztd_paper"]\n'
        '[plant]\nkind = "linear"\n[tracker]\nnoise_mm = 0.0\n'
    )
    assert main(["run", str(sc), "--json", "--no-plots", "--out", str(tmp_path / "o")]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc["variants"]) == {"unshaped", "ztd_paper"}
    v = doc["variants"]
    assert v["ztd_paper"]["move_end_s"] < v["unshaped"]["move_end_s"]
    assert os.path.isfile(doc["mcap"])


@pytest.mark.slow
def test_plant_fmu_in_the_loop_equals_the_python_plant(tmp_path):
    # the same linear Table I plant as a Python block and as an FMU, one closed loop each
    from cosim.commands.fmu_plant import build_plant_fmu
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.setup import build_setup
    from cosim.runner import run_variant

    path, _, _ = build_plant_fmu(2, tmp_path, 1e-3)
    base = load_scenario().replace(
        {"scenario.duration": 2.0, "tracker.noise_mm": 0.0, "plant.fmu": str(path)}
    )
    runs = {
        k: run_variant(build_setup(base.replace({"plant.kind": k})), "ztd_paper")
        for k in ("linear", "fmu")
    }
    assert runs["fmu"].order == runs["linear"].order
    np.testing.assert_allclose(runs["fmu"].q_link, runs["linear"].q_link, rtol=0, atol=1e-9)
    np.testing.assert_allclose(runs["fmu"].p_meas, runs["linear"].p_meas, rtol=0, atol=1e-9)
    assert np.ptp(runs["fmu"].p_meas[:, 1]) > 0.99  # the TCP made the 1 m move


@pytest.mark.slow
def test_can_bus_between_controller_and_plant():
    # CiA 402 drives on the virtual bus (CSP with velocity and acceleration feedforward,
    # 20-bit encoders): on a clean bus the plant gets the controller's setpoints apart from
    # the encoder quantisation q_s = 0.5 count = 2.996e-6 rad, so the run agrees within it
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.setup import build_setup
    from cosim.runner import run_variant
    from hil_mock.block import QUANTISATION_RAD

    base = load_scenario().replace({"scenario.duration": 2.0, "tracker.noise_mm": 0.0})
    setup = build_setup(base)
    direct = run_variant(setup, "ztd_paper")  # the clock-driven block, ends inside 2 s
    # one SYNC a step on the ideal bus (frames take no time): the bound below is for that;
    # the default bus (500 Hz, wire timing) is checked in tests/test_hil_mock
    ideal = {"can.enabled": True, "can.rate_hz": 0.0, "can.wire_timing": False}
    can = run_variant(build_setup(base.replace(ideal)), "ztd_paper")
    assert can.order.index("command") < can.order.index("can") < can.order.index("plant")
    assert can.metrics["move_end_s"] == direct.metrics["move_end_s"]
    assert can.metrics["path_deviation_m"] == direct.metrics["path_deviation_m"]
    # the bus sits after the controller: the joint commands are the same to the bit
    np.testing.assert_array_equal(can.q_cmd, direct.q_cmd)
    # the servo loop passes a setpoint error on with a gain below 2 (its step overshoot):
    # a bound of 2 q_s per joint, and at the TCP the joints' lever arms times that
    gain = 2.0
    assert np.max(np.abs(can.q_link - direct.q_link)) <= gain * QUANTISATION_RAD
    J = setup.kinematics.jacobian(setup.q_start)[:3]
    tcp_bound_m = gain * QUANTISATION_RAD * float(np.sum(np.linalg.norm(J, axis=0)))
    assert np.max(np.linalg.norm(can.p_true - direct.p_true, axis=1)) <= tcp_bound_m
    for key in ("overshoot_mm", "overshoot_z_mm", "overshoot_y_mm", "residual_mm"):
        assert abs(can.metrics[key] - direct.metrics[key]) <= 1e3 * tcp_bound_m, key


def test_jacobi_on_the_closed_loop_delays_the_robot_by_one_step():
    # delayed variant: source (state-only samples) -> command (IK, feedthrough) -> robot.
    # Under Jacobi the command is the same (its input is state-only), and the robot reads
    # it one step late: the feedthrough connection command -> robot is the only delay.
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.setup import build_setup
    from cosim.runner import run_variant

    st = build_setup(load_scenario().replace({"scenario.duration": 2.0, "tracker.noise_mm": 0.0}))
    gs = run_variant(st, "delayed")
    jac = run_variant(st, "delayed", scheme="jacobi")
    np.testing.assert_array_equal(jac.q_cmd, gs.q_cmd)
    np.testing.assert_allclose(jac.q_link[1:], gs.q_link[:-1], rtol=0, atol=1e-12)
    assert np.max(np.abs(jac.q_link - gs.q_link)) > 1e-4  # unshifted they differ


def test_jacobi_ztd_asks_its_planner_one_step_ahead_and_keeps_the_command():
    # ztd variant: shaper (clock form) <-> planner, then IK -> robot. Under Jacobi the
    # planner answers one step late, so the runner builds the shaper with planner_latency 1:
    # the shaped s then equals the Gauss-Seidel one, and what remains is exactly one step per
    # feedthrough connection downstream (shaper s -> IK, IK -> robot), no distortion.
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.setup import build_setup
    from cosim.runner import run_variant

    st = build_setup(load_scenario().replace({"scenario.duration": 2.0, "tracker.noise_mm": 0.0}))
    gs = run_variant(st, "ztd_paper")  # the clock-driven block (t_acc 0.2 s > t_n)
    jac = run_variant(st, "ztd_paper", scheme="jacobi")
    np.testing.assert_allclose(jac.q_cmd[1:], gs.q_cmd[:-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(jac.q_link[2:], gs.q_link[:-2], rtol=0, atol=1e-12)
    assert np.max(np.abs(jac.q_cmd - gs.q_cmd)) > 1e-4  # unshifted they differ


@pytest.mark.slow
def test_forked_workers_give_the_serial_results():
    from cosim.experiment.scenario import load_scenario
    from cosim.runner import run_scenario

    sc = load_scenario().replace(
        {
            "scenario.duration": 2.0,
            "scenario.variants": ["joint", "cartesian", "ztd_identified"],
            "program.run": False,
        }
    )
    kw = {"plots": False, "mcap": False, "quiet": True}
    serial = run_scenario(sc, None, workers=1, **kw)
    forked = run_scenario(sc, None, workers=2, **kw)
    assert forked["variants"] == serial["variants"]
    assert forked["identification"]["shaper"] == serial["identification"]["shaper"]


@pytest.mark.slow
def test_blended_corner_bends_joint_and_cartesian_shaping_not_ztd(tmp_path, capsys):
    # paper Fig. 1 on a polyline with a blended corner: shaping each Cartesian axis (or
    # joint) cuts the corner; shaping s keeps the path to the IK tolerance
    sc = tmp_path / "corner.toml"
    sc.write_text(
        '[scenario]\nduration = 2.5\nvariants = ["joint", "cartesian", "ztd"]\n'
        '[path]\nkind = "polyline"\nvia = [[1.8, 0.0, 0.8]]\nend = [1.5, 0.3, 0.8]\n'
        "radius = 0.1\n[program]\nrun = false\n[tracker]\nnoise_mm = 0.0\n"
    )
    assert main(["run", str(sc), "--json", "--no-plots", "--out", str(tmp_path / "o")]) == 0
    v = json.loads(capsys.readouterr().out)["variants"]
    assert v["ztd"]["path_deviation_m"] < 1e-6
    assert v["cartesian"]["path_deviation_m"] > 1e-3
    assert v["joint"]["path_deviation_m"] > 1e-3


# ---------------------------------------------------------------- shipped scenarios
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
EXAMPLES = os.path.join(ROOT, "examples", "scenarios")


def _run_json(args, capsys) -> dict:
    assert main(["run", *args, "--json", "--no-plots"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.slow
def test_shipped_plant_fmu_scenario_runs_with_the_fmu_zts_builds(tmp_path, capsys):
    # the example's FMU is built by `zts fmu build-plant` beside the scenario file, which
    # finds it by its relative path; [plant.ports] there spells out the default map
    import shutil

    assert main(["fmu", "build-plant", "--out", str(tmp_path), "--json"]) == 0
    capsys.readouterr()
    shutil.copy(os.path.join(EXAMPLES, "plant_fmu.toml"), tmp_path / "plant_fmu.toml")
    doc = _run_json([str(tmp_path / "plant_fmu.toml"), "--out", str(tmp_path / "o")], capsys)
    v = doc["variants"]
    assert set(v) == {"unshaped", "delayed", "ztd"}
    assert v["ztd"]["move_end_s"] < v["unshaped"]["move_end_s"] < v["delayed"]["move_end_s"]
    assert v["ztd"]["overshoot_mm"] < 0.5 * v["unshaped"]["overshoot_mm"]


def test_plant_ports_map_by_names_equals_the_grouped_ports(tmp_path):
    # the same FMU wired through a map of explicit names (scatter and gather blocks) and
    # through its j<i>_ pattern (vector ports): the same loop, to the last bit
    from cosim.commands.fmu_plant import build_plant_fmu
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.setup import build_setup
    from cosim.runner import run_variant

    path, _, _ = build_plant_fmu(2, tmp_path, 1e-3)
    base = load_scenario().replace(
        {
            "scenario.duration": 2.0,
            "tracker.noise_mm": 0.0,
            "plant.kind": "fmu",
            "plant.fmu": str(path),
        }
    )
    by_name = {
        sig: [f"j{i}_{sig}" for i in range(1, 7)] for sig in ("q_ref", "v_ff", "q_link", "qd_link")
    }
    named = base.replace({"plant.ports": {**by_name, "a_ff": ""}})
    grouped_run = run_variant(build_setup(base), "ztd_paper")
    named_run = run_variant(build_setup(named), "ztd_paper")
    assert "to_plant_q_ref" in named_run.order and "to_plant" in grouped_run.order
    np.testing.assert_array_equal(named_run.q_link, grouped_run.q_link)
    np.testing.assert_array_equal(named_run.p_meas, grouped_run.p_meas)


def test_plant_ports_that_do_not_fit_list_what_the_fmu_offers(tmp_path, capsys):
    from cosim.commands.fmu_plant import build_plant_fmu

    path, _, _ = build_plant_fmu(2, tmp_path, 1e-3)
    sc = tmp_path / "mine.toml"
    sc.write_text(
        f'[plant]\nkind = "fmu"\nfmu = "{os.path.basename(path)}"\n'
        '[plant.ports]\nq_ref = "axis{i}_ref"\nq_link = { name = "j{i}_q_link", unit = "deg" }\n'
    )
    assert main(["run", str(sc), "--json", "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "q_ref: no variable 'axis1_ref'" in err[0]
    assert "The FMU offers inputs: j1_q_ref" in err[0] and "outputs: j1_q_link" in err[0]


def test_plant_ports_check_units_causality_and_type():
    from types import SimpleNamespace as NS

    from cosim.experiment.plant_ports import parse_port_map
    from cosim.experiment.plants import PlantError, ports_against

    def var(name, causality, unit="", type_="Real"):
        return NS(name=name, causality=causality, unit=unit, type=type_)

    md = NS(
        modelVariables=[var(f"a{i}.phi_ref", "input", "deg") for i in range(1, 7)]
        + [var(f"a{i}.phi", "output", "rad") for i in range(1, 7)]
        + [var(f"a{i}.w", "output", "rad/s", "Integer") for i in range(1, 7)]
    )
    good = parse_port_map(
        "plant.ports",
        {"q_ref": {"name": "a{i}.phi_ref", "unit": "deg"}, "v_ff": "", "q_link": "a{i}.phi",
         "qd_link": "a{i}.w"},
    )  # fmt: skip
    with pytest.raises(PlantError) as info:
        ports_against(md, good, "p.fmu")
    msg = str(info.value)
    assert "qd_link: 'a1.w' is Integer, not Real" in msg and "q_ref" not in msg.split(".")[0]
    bad = parse_port_map("plant.ports", {"q_ref": "a{i}.phi_ref", "q_link": "a{i}.phi_ref"})
    with pytest.raises(PlantError) as info:
        ports_against(md, bad, "p.fmu")
    msg = str(info.value)
    assert "q_ref: 'a1.phi_ref' is in 'deg', the map says 'rad'" in msg
    assert "q_link: 'a1.phi_ref' is an input, not an output" in msg
    assert "The FMU offers inputs: a1.phi_ref [deg]" in msg
    good["qd_link"] = {"name": "a{i}.phi", "unit": "rad/s"}
    with pytest.raises(PlantError, match=r"'a1.phi' is in 'rad', the map says 'rad/s'"):
        ports_against(md, good, "p.fmu")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["can.toml", "program.toml"])
def test_shipped_scenarios_run(name, tmp_path, capsys):
    sc = load_example(name)
    doc = _run_json([os.path.join(EXAMPLES, name), "--out", str(tmp_path / "o")], capsys)
    assert set(doc["variants"]) == set(sc["scenario.variants"])
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    if sc["program.run"]:
        assert set(summary["program"]) == set(sc["program.variants"])
        for pr in summary["program"].values():
            assert len(pr["moves"]) == len(sc["program.points"]) - 1
    v = summary["variants"]
    # no headroom in these scenarios: ztd within the limits is conventional shaping
    assert v["ztd"]["limits_ok"] and v["ztd"]["delay_s"] > 0.0
    assert v["ztd"]["overshoot_mm"] < 0.5 * v["unshaped"]["overshoot_mm"]


def load_default():
    from cosim.experiment.scenario import load_scenario

    return load_scenario()


def load_example(name):
    from cosim.experiment.scenario import load_scenario

    return load_scenario(os.path.join(EXAMPLES, name))


@pytest.mark.slow
def test_shipped_headroom_scenario_shows_zero_delay_within_the_limits(tmp_path, capsys):
    # programmed 1 m/s, 2 m/s^2; hard 1.25 m/s, 3.1 m/s^2: "auto" compresses as far as the
    # shaped command keeps every hard limit, and then the shaped move ends no later than
    # the unshaped one (the paper's claim, with the headroom it needs)
    sc = load_example("headroom.toml")
    doc = _run_json([os.path.join(EXAMPLES, "headroom.toml"), "--out", str(tmp_path / "o")], capsys)
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    v = summary["variants"]
    assert summary["limits"]["hard"]["path_speed"] == sc["limits.path_speed"] == 1.25
    for name in ("ztd", "ztd_identified"):
        m = v[name]
        assert m["limits_ok"] and m["t_acc_auto"], name
        assert m["delay_s"] == 0.0
        assert m["move_end_s"] <= v["unshaped"]["move_end_s"], name
        # the search holds the limits on the planned setpoints; the run measures the IK's
        # noise on top (SAMPLED_RTOL)
        assert m["peak_path_speed"] <= 1.25 * (1 + 1e-3) and m["peak_path_acc"] <= 3.1 * (1 + 1e-3)
    # "auto" compresses at least as far as the paper's 0.2 s here, which also holds
    assert v["ztd"]["t_acc_s"] >= 0.2 and v["ztd_paper"]["limits_ok"]
    assert v["ztd"]["move_end_s"] <= v["ztd_paper"]["move_end_s"]
    assert set(doc["variants"]) == set(sc["scenario.variants"])


@pytest.mark.slow
def test_zts_run_names_the_fastest_variant_within_the_limits(default_run):
    # the default plant at honoured limits: the rigid floor into 1 mm is 1.468 s; every
    # shaped variant that holds the limits settles later, and the one named is the fastest
    _code, run_dir, out = default_run
    s = json.loads((run_dir / "summary.json").read_text())
    v = s["variants"]
    assert s["rigid_band_s"] == pytest.approx(1.5 - math.sqrt(1e-3), abs=1e-12)
    assert s["rigid_band_01mm_s"] == pytest.approx(1.5 - math.sqrt(1e-4), abs=1e-12)
    for key in ("settle_s", "settle_true_s", "settle_01mm_true_s"):
        name = s["fastest"][key]
        assert name is not None and v[name]["limits_ok"], key
        best = v[name][key]
        for n, m in v.items():
            if m["limits_ok"] and m[key] is not None:
                assert best <= m[key], (key, n)
        floor = s["rigid_band_01mm_s"] if "01mm" in key else s["rigid_band_s"]
        assert best > floor, key
    assert json.loads(out)["fastest"] == s["fastest"]
    for name in ("zv_identified", "zvd_identified", "ei_identified", "si_identified",
                 "jerk_tuned", "settle_optimal"):  # fmt: skip
        assert v[name]["limits_ok"], name
        assert v[name]["settle_true_s"] is not None, name
    # a/j = 1/f of the dominant mode
    f = s["designs"]["mode"]["freq_hz"]
    assert v["jerk_tuned"]["j_max"] == pytest.approx(2.0 * f, rel=1e-12)
    assert 2.0 < f < 3.2  # the arm's lowest modes (Table I scaled by the weld gun)
    # the settle-optimal design states its band (1 mm less 2.5 sigma of the 0.02 mm tracker
    # noise), its first-order prediction and what each polish round's trial move measured
    d = s["designs"]["settle"]
    assert d["band_m"] == pytest.approx(1e-3 - 2.5 * 0.02e-3, abs=1e-15)
    assert d["settle_band_m"] == 1e-3 and d["predicted_settle_s"] > 0
    assert len(d["rounds"]) == 2 and d["trial_settle_s"] == min(
        r["trial_settle_s"] for r in d["rounds"]
    )
    # designed inside the band, its true TCP keeps a margin to the 1 mm edge once settled
    assert v["settle_optimal"]["band_margin_mm"] > 0.0


@pytest.mark.slow
def test_settle_optimal_fine_scores_what_its_best_trial_move_measured():
    # the 0.1 mm design is polished by trial moves of conventional shaping (delayed); run
    # as a variant at t_acc auto (no headroom: t_acc = 0, the same command by ztd_shape
    # with k = 1) it settles as its best trial did, within the limits. With a noise-free
    # tracker the trial is that run's twin, so they agree to the step
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.schedule import design_for
    from cosim.experiment.setup import build_setup
    from cosim.runner import run_variant

    setup = build_setup(load_scenario().replace({"tracker.noise_mm": 0.0}))
    shaper = design_for(setup, "settle_optimal_fine")
    run = run_variant(setup, "settle_optimal_fine", shaper)
    un = run_variant(setup, "unshaped")
    d = setup.cache.designs["settle_fine"]
    assert d["band_m"] == 1e-4 and run.metrics["limits_ok"] and d["trial_moves"] == 3
    assert run.metrics["t_acc_s"] == 0.0
    assert run.metrics["settle_01mm_true_s"] == pytest.approx(d["trial_settle_s"], abs=1e-3)
    assert run.metrics["settle_01mm_true_s"] < un.metrics["settle_01mm_true_s"]


@pytest.mark.slow
def test_designs_use_trial_moves_and_end_their_command_with_the_settle(default_run):
    # every design's inputs are trial moves measured with seeds of their own; the settle
    # designs' commands end at most 0.15 s after their settle, with no small last impulse
    _code, run_dir, out = default_run
    s = json.loads((run_dir / "summary.json").read_text())
    v = s["variants"]
    trials = s["trials"]
    seeds = [m["seed"] for m in trials["moves"]]
    assert trials["scored_seed"] == s["scenario"]["tracker"]["seed"] not in seeds
    assert len(set(seeds)) == len(seeds) == 5  # unshaped, and two per polished design
    assert all(json.loads(out)["variants"][n]["trial_moves"] == m["trial_moves"]
               for n, m in v.items())  # fmt: skip
    expect = {"unshaped": 0, "ztd": 0, "ztd_paper": 0, "ztd_identified": 1, "zv_identified": 1,
              "jerk_tuned": 1, "settle_optimal": 3, "settle_optimal_fine": 3,
              "settle_robust": 1}  # fmt: skip
    for name, n in expect.items():
        assert v[name]["trial_moves"] == n, name
    for name, band_key in (("settle_optimal", "settle_s"), ("settle_optimal_fine",
                           "settle_01mm_true_s"), ("settle_robust", "settle_s")):  # fmt: skip
        m = v[name]
        assert m["move_end_s"] <= m[band_key] + 0.15 + 1e-9, name
        assert s["shapers"][name]["amplitudes"][-1] >= 0.01, name
    # what the issue measured with designs on the true TCP and the scored run's twin: the
    # measured-trial designs keep within a few ms of it (1.569 s and 1.733 s)
    assert v["settle_optimal"]["settle_s"] <= 1.575
    assert v["settle_optimal_fine"]["settle_01mm_true_s"] <= 1.745


def _synthetic_map_scenario(tmp_path, extra=""):
    """A scenario with shaper.kind = "map": 2.3 Hz at the line's start, 2.5 Hz at its end."""
    from cosim.experiment.scenario import load_scenario
    from zts_fmu.modes.mode_map import ModeMap, grid_axes

    box = [1.6, 2.0, -0.6, 0.6, 0.6, 1.0]
    axes = grid_axes(box, 2)
    pts = np.array([[x, y, z] for x in axes[0] for y in axes[1] for z in axes[2]])
    f = 2.4 + 0.2 * pts[:, 1]
    z = np.full(len(pts), 0.14)
    one = np.ones((len(pts), 1))
    mm = ModeMap(positions=pts, q=np.zeros((len(pts), 6)), freq_hz=f[:, None],
                 zeta=z[:, None], freq_std_hz=0 * one, zeta_std=0 * one, grid=axes, box=box,
                 tcp_freq_hz=np.c_[f, f, f], tcp_zeta=np.c_[z, z, z])  # fmt: skip
    mm.save(str(tmp_path / "m.json"))
    sc = tmp_path / "s.toml"
    sc.write_text(
        '[scenario]\nduration = 3.0\nvariants = ["unshaped", "ztd_robust", "ztd_scheduled"]\n'
        f'[shaper]\nkind = "map"\nmap = "{tmp_path / "m.json"}"\n[program]\nrun = false\n'
        + extra
    )
    return load_scenario(str(sc))


def _map_command_report(setup, scheduled: bool, t_acc: float):
    """Limit report of a map variant's own shaped command at t_acc (allow_delay), as sent."""
    from cosim.experiment.variants import sent_map_of
    from zts_fmu.blocks.scheduling import scheduled_shape
    from zts_fmu.blocks.ztd import ztd_shape

    d = setup.mode_design
    if scheduled:
        r = scheduled_shape(setup.profile, d.scheduled, d.schedule, t_acc, setup.h,
                            allow_delay=True)  # fmt: skip
    else:
        r = ztd_shape(setup.profile, d.robust, t_acc, setup.h, "exact", allow_delay=True)
    return sent_map_of(setup, setup.path).report(setup.limits, r.s, setup.h)


@pytest.mark.slow
def test_map_variants_take_t_acc_from_the_limits_search(tmp_path):
    # ztd_robust and ztd_scheduled at t_acc auto: the largest t_acc whose own command keeps
    # every hard limit (the edge of the feasible interval: 2 ms more breaks one), the delay
    # max(0, t_n - t_acc) reported; a fixed t_acc: max(it, the largest t_n + 20 ms)
    from cosim.experiment.setup import build_setup
    from cosim.experiment.variants import VARIANTS as REGISTRY
    from zts_fmu.blocks.t_acc import T_ACC_MARGIN_S

    for extra in ("", "[limits]\npath_speed = 1.25\npath_acc = 3.1\n"):
        setup = build_setup(_synthetic_map_scenario(tmp_path, extra))
        d = setup.mode_design
        for name in ("ztd_robust", "ztd_scheduled"):
            m = REGISTRY[name].run_metrics(setup)
            sched = name == "ztd_scheduled"
            t_max = d.scheduled.duration * max(d.schedule.ratio) if sched else d.robust.duration
            assert m["t_acc_auto"], name
            assert m["delay_s"] == pytest.approx(max(0.0, t_max - m["t_acc_s"]), abs=1e-12)
            assert _map_command_report(setup, sched, m["t_acc_s"]).limits_ok, name
            assert not _map_command_report(setup, sched, m["t_acc_s"] + 2e-3).limits_ok, name
        if extra:  # the headroom pays for the scheduled shaper: zero delay
            assert REGISTRY["ztd_scheduled"].run_metrics(setup)["delay_s"] == 0.0
    setup = build_setup(_synthetic_map_scenario(tmp_path).replace({"ztd.t_acc": 0.2}))
    d = setup.mode_design
    m = REGISTRY["ztd_scheduled"].run_metrics(setup)
    t_max = d.scheduled.duration * max(d.schedule.ratio)
    assert m["t_acc_s"] == max(0.2, t_max + T_ACC_MARGIN_S) and m["delay_s"] == 0.0
    assert not m["t_acc_auto"]


def test_table_names_the_fastest_per_band_with_its_margin():
    from cosim.output.report import fastest_within_limits, format_table

    def metrics(settle, true, fine, margin, fine_margin, ok=True):
        return {"move_end_s": 1.7, "settle_s": settle, "settle_true_s": true,
                "settle_01mm_true_s": fine, "overshoot_mm": 0.9, "overshoot_z_mm": 0.1,
                "overshoot_y_mm": 0.9, "overshoot_past_mm": 0.6, "rebound_mm": 0.9,
                "residual_mm": 0.1, "path_deviation_m": 1e-10, "limits_ok": ok,
                "limits": "ok" if ok else "a +33 %", "band_margin_mm": margin,
                "band_margin_01mm_mm": fine_margin}  # fmt: skip

    variants = {
        "fast_over": metrics(1.40, 1.40, 1.50, 0.5, 0.05, ok=False),  # over a limit: skipped
        "coarse": metrics(1.569, 1.569, 2.7, 0.052, 0.0007),
        "fine": metrics(1.665, 1.664, 1.733, 0.901, 0.0006),
    }
    summary = {
        "scenario": {"scenario": {"name": "s"}, "limits": {"joint_speed": "robot"}},
        "rigid_bound_s": 1.5, "rigid_band_s": 1.468, "rigid_band_01mm_s": 1.49,
        "variants": variants, "run_dir": None,
        "fastest": {k: fastest_within_limits(variants, k)
                    for k in ("settle_s", "settle_true_s", "settle_01mm_true_s")},
    }  # fmt: skip
    lines = format_table(summary)
    assert ("fastest within every limit to 1 mm (measured, nominal plant): coarse at 1.569 s, "
            "true TCP 0.052 mm inside the band's edge") in lines  # fmt: skip
    assert ("fastest within every limit to 0.1 mm (true TCP): fine at 1.733 s, true TCP "
            "0.001 mm inside the band's edge") in lines  # fmt: skip
    header = next(ln for ln in lines if ln.startswith("variant"))
    assert "past" in header.split() and "rebound" in header.split()
