"""zts poses: the pose scenarios, the robust design's residual target, the JSON contract.

    pose set --> per pose: the scenario on the pose's line --> every variant through the
             run machinery (cosim.experiment.schedule) --> settle to 1 mm and 0.1 mm
             --> median / p95
"""

import json

import numpy as np
import pytest

from cosim.commands.poses import (
    MAX_DELAY_S,
    POSE_VARIANTS,
    RECORD_S,
    load_pose_set,
    pose_scenario,
    pose_variants,
)
from zts_fmu.modes.map_design import robust_shaper
from zts_fmu.shaping.analysis import residual_vibration


def test_pose_scenario_is_the_scenario_on_the_pose_line():
    from cosim.experiment.scenario import load_scenario

    sc = load_scenario(None)
    ps = load_pose_set()
    _, a, b = [p for p in ps["poses"] if p[0] == "long"][0]
    pose = pose_scenario(sc, a, b)
    assert pose["path.kind"] == "line"
    assert pose["path.start"] == pytest.approx(a.tolist()) and pose["path.end"] == pytest.approx(
        b.tolist()
    )
    # the record holds the planned trapezoid (L / v + v / a), a delay and RECORD_S after it
    L = float(np.linalg.norm(b - a))
    T = L / sc["profile.v_max"] + sc["profile.v_max"] / sc["profile.a_max"]
    assert pose["scenario.duration"] == pytest.approx(T + MAX_DELAY_S + RECORD_S, abs=1.5e-3)
    assert pose["program.run"] is False
    # everything else is the scenario's: profile, limits, shaper
    for key in ("profile.v_max", "profile.a_max", "limits.path_speed", "shaper.kind"):
        assert pose[key] == sc[key]
    # every variant of the scenario, then the mode-map ones, each once
    listed = sc.replace({"shaper.kind": "map", "scenario.variants": ["unshaped", "ztd", "ztd_zv"]})
    names = pose_variants(listed)
    assert names == ["unshaped", "ztd", *POSE_VARIANTS]
    # a map scenario runs the pose set's map: its shaper is set from it in pose_setup
    assert pose_scenario(listed, a, b)["shaper.kind"] != "map"


def test_robust_design_meets_the_target_at_every_crossed_mode():
    f = np.linspace(2.30, 2.36, 21)  # a short line: a narrow band, ZV meets 5 %
    z = np.linspace(0.13, 0.15, 21)
    sh, worst = robust_shaper(f, z, 0.05)
    assert worst <= 0.05
    assert np.max(residual_vibration(sh, f, z)) == pytest.approx(worst, abs=1e-12)
    assert sh.amplitudes.size == 2
    # a band too wide for ZV: a longer family is chosen, and it still meets the target
    f2 = np.linspace(2.0, 2.6, 21)
    sh2, worst2 = robust_shaper(f2, z, 0.05)
    assert worst2 <= 0.05 and sh2.amplitudes.size == 3 and sh2.duration > sh.duration


def test_shipped_pose_set():
    ps = load_pose_set()
    names = [p[0] for p in ps["poses"]]
    assert len(names) == 8 and "long" in names
    for name, a, b in ps["poses"]:
        if name != "long":
            assert np.linalg.norm(b - a) == pytest.approx(1.0, abs=1e-5)
    box = ps["map"]["box"]
    for _, a, b in ps["poses"]:
        for p in (a, b):
            assert all(box[2 * i] <= p[i] <= box[2 * i + 1] for i in range(3))


@pytest.mark.slow
def test_cli_json_contract_on_a_synthetic_map(tmp_path, capsys):
    from cosim.cli import main
    from zts_fmu.modes.mode_map import ModeMap, grid_axes

    ps = load_pose_set()
    axes = grid_axes(ps["map"]["box"], 2)
    pts = np.array([[x, y, z] for x in axes[0] for y in axes[1] for z in axes[2]])
    # a mode falling from 3.2 Hz at x = 1.4 m to 2.0 Hz at x = 2.4 m, as the base joint's
    f = 3.2 - 1.2 * (pts[:, 0] - 1.4)
    z = np.full(len(pts), 0.14)
    ones = np.ones((len(pts), 1))
    mm = ModeMap(positions=pts, q=np.zeros((len(pts), 6)), freq_hz=f[:, None], zeta=z[:, None],
                 freq_std_hz=0 * ones, zeta_std=0 * ones, box=list(ps["map"]["box"]),
                 grid=axes, tcp_freq_hz=np.c_[f, f, f], tcp_zeta=np.c_[z, z, z])  # fmt: skip
    path = tmp_path / "map.json"
    mm.save(str(path))
    scenario = tmp_path / "sc.toml"
    scenario.write_text('[scenario]\nvariants = ["unshaped", "ztd", "zv_identified"]\n')
    args = ["poses", str(scenario), "--map", str(path), "--json", "--out", str(tmp_path / "out"),
            "--pose", "long"]  # fmt: skip
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["poses"] == ["long"]
    # every variant of the scenario (one designed from the unshaped run) and the map ones
    assert list(out["variants"]) == ["unshaped", "ztd", "zv_identified", *POSE_VARIANTS]
    for name in out["variants"]:
        v = out["variants"][name]
        assert set(v) >= {"settle_median_s", "settle_p95_s", "settle01_p95_s", "limits_ok",
                          "per_pose"}  # fmt: skip
        assert v["limits_ok"] is True
        assert v["settle_median_s"] <= v["settle_p95_s"]
        assert set(v["per_pose"]) == {"long"}  # the set's statistics; here of the long move
    # the long move's mode changes by > 25 % along it, as the set promises
    assert out["pose_info"]["long"]["mode_change_pct"] > 25.0
    saved = json.loads((tmp_path / "out" / "poses.json").read_text())
    # the per-pose record is the run's: the long move's settle is the variant's own metric
    long = saved["per_pose"]["long"]["variants"]
    assert out["long_move"]["ztd_scheduled"]["settle_s"] == long["ztd_scheduled"]["settle_s"]
    assert long["unshaped"]["t_acc"] is None and long["ztd_scheduled"]["limits_ok"] is True


def test_a_variant_failing_on_a_pose_is_recorded_and_the_others_still_run(monkeypatch):
    # the run of all variants raises (a design failed); each then runs on its own: the
    # failing one is recorded with its reason, the others measured, the statistics say so
    import types

    import cosim.commands.poses as poses
    import cosim.experiment.schedule
    import cosim.experiment.wiring
    from cosim.experiment.variants import VariantError

    setup = types.SimpleNamespace(mode_design=types.SimpleNamespace(to_dict=lambda: {"m": 1}))
    monkeypatch.setattr(poses, "pose_setup", lambda *a, **k: setup)

    def execute(*a, **k):
        raise VariantError("variant 'ztd_robust': the design failed")

    def run_variant(setup_, name, design=None):
        if name == "ztd_robust":
            raise VariantError("variant 'ztd_robust': the design failed")
        t = np.arange(100) * 0.01
        p_true = np.zeros((100, 3))
        p_true[:60, 0] = 2e-3  # outside 1 mm until 0.6 s
        mt = {"settle_true_s": 0.6, "settle_01mm_true_s": 0.8, "settle_s": 0.6,
              "t_acc_s": 0.0, "limits_ok": True, "limit_ratio": 0.9, "limits": "ok",
              "move_end_s": 0.5}  # fmt: skip
        return types.SimpleNamespace(metrics=mt, p_cmd=np.zeros((100, 3)), t=t,
                                     p_true=p_true, shaper=None)  # fmt: skip

    monkeypatch.setattr(cosim.experiment.schedule, "execute", execute)
    monkeypatch.setattr(cosim.experiment.wiring, "run_variant", run_variant)
    names = ["unshaped", "ztd", "ztd_robust"]
    got = poses.run_pose(None, None, [0, 0, 0], [1, 0, 0], names)
    v = got["variants"]
    assert list(v) == names
    assert v["ztd_robust"] == {"settle_s": None, "settle01_s": None, "limits_ok": False,
                               "error": "variant 'ztd_robust': the design failed"}  # fmt: skip
    assert v["ztd"]["settle_s"] == 0.6 and v["ztd"]["limits_ok"] is True
    # the largest true TCP error from the command's end on: 2 mm until 0.6 s
    assert v["ztd"]["residual_after_command_mm"] == pytest.approx(2.0, abs=1e-12)
    per_pose = {"a": got, "b": got}
    stats = poses.summarise(["a", "b"], per_pose)
    assert stats["ztd_robust"]["failed_poses"] == ["a", "b"]
    assert stats["ztd_robust"]["settle_p95_s"] is None and not stats["ztd_robust"]["limits_ok"]
    assert stats["ztd"]["settle_p95_s"] == pytest.approx(0.6) and "failed_poses" not in stats["ztd"]
