"""The mode map: interpolation reproduces linear fields, refuses to extrapolate, survives JSON.

zts modes map --simulate --> MAP.json --> ModeMap.mode_at(position, joint) -> f, zeta
"""

import json

import numpy as np
import pytest

from zts_fmu.modes.mode_map import ModeMap, ModeMapError, grid_axes


def _linear_field(p):
    # trilinear interpolation is exact for a field linear in each coordinate
    return 2.0 + 0.5 * p[0] - 0.2 * p[1] + 0.3 * p[2] + 0.1 * p[0] * p[2]


def _grid_map(box=(1.4, 2.2, -0.5, 0.5, 0.4, 1.3), n=3):
    axes = grid_axes(box, n)
    pts = np.array([[x, y, z] for x in axes[0] for y in axes[1] for z in axes[2]])
    f = np.array([_linear_field(p) for p in pts])
    z = 0.1 + 0.01 * pts[:, 0]
    nan = np.full(len(pts), np.nan)
    return ModeMap(
        positions=pts, q=np.zeros((len(pts), 6)),
        freq_hz=np.c_[f, nan], zeta=np.c_[z, nan],
        freq_std_hz=np.c_[0.01 + 0 * f, nan], zeta_std=np.c_[0.001 + 0 * f, nan],
        box=list(box), grid=axes,
    )  # fmt: skip


def test_grid_interpolation_is_trilinear():
    mm = _grid_map()
    rng = np.random.default_rng(3)
    for _ in range(50):
        p = rng.uniform([1.4, -0.5, 0.4], [2.2, 0.5, 1.3])
        f, z = mm.mode_at(p, 1)
        assert f == pytest.approx(_linear_field(p), abs=1e-12)
        assert z == pytest.approx(0.1 + 0.01 * p[0], abs=1e-12)
    # at a grid point the map answers its own value
    assert mm.mode_at(mm.positions[4], 1)[0] == pytest.approx(mm.freq_hz[4, 0], abs=1e-15)


def test_refuses_to_extrapolate_and_missing_modes():
    mm = _grid_map()
    with pytest.raises(ModeMapError, match=r"outside the map's box x \[1.4, 2.2\].*extrapolate"):
        mm.mode_at([2.3, 0.0, 0.8], 1)
    with pytest.raises(ModeMapError, match="joint 2 has no identified mode"):
        mm.mode_at([1.8, 0.0, 0.8], 2)
    with pytest.raises(ModeMapError, match="joint 7 is outside 1..2"):
        mm.mode_at([1.8, 0.0, 0.8], 7)
    with pytest.raises(ModeMapError, match="grid N = 1"):
        grid_axes((0, 1, 0, 1, 0, 1), 1)
    with pytest.raises(ModeMapError, match="x0 = 2.0 exceeds x1 = 1.0"):
        grid_axes((2, 1, 0, 1, 0, 1), 3)


def test_flat_box_axis_and_json_round_trip(tmp_path):
    mm = _grid_map(box=(1.4, 2.2, 0.0, 0.0, 0.4, 1.3), n=4)
    assert [a.size for a in mm.grid] == [4, 1, 4]
    with pytest.raises(ModeMapError, match="outside the map's box"):
        mm.mode_at([1.8, 0.1, 0.8], 1)
    path = tmp_path / "map.json"
    mm.save(str(path))
    data = json.loads(path.read_text())
    assert data["schema"] == "zts-mode-map/1" and data["interpolation"] == "trilinear"
    assert data["points"][0]["modes"][1]["freq_hz"] is None
    back = ModeMap.load(str(path))
    for p in ([1.5, 0.0, 0.5], [2.0, 0.0, 1.2]):
        assert back.mode_at(p, 1) == mm.mode_at(p, 1)
    bad = dict(data, schema="other/1")
    path.write_text(json.dumps(bad))
    with pytest.raises(ModeMapError, match="schema 'other/1'"):
        ModeMap.load(str(path))


def test_scattered_poses_interpolate_on_a_triangulation():
    rng = np.random.default_rng(5)
    pts = rng.uniform([1.4, -0.5, 0.4], [2.2, 0.5, 1.3], (12, 3))
    f = 2.0 + 0.5 * pts[:, 0] - 0.2 * pts[:, 1] + 0.3 * pts[:, 2]  # linear: exact on simplices
    ones = np.ones((12, 1))
    mm = ModeMap(positions=pts, q=np.zeros((12, 6)), freq_hz=f[:, None], zeta=0.1 * ones,
                 freq_std_hz=0.0 * ones, zeta_std=0.0 * ones, source="traces")  # fmt: skip
    assert mm.interpolation == "delaunay"
    c = pts.mean(axis=0)
    assert mm.mode_at(c, 1)[0] == pytest.approx(
        2.0 + 0.5 * c[0] - 0.2 * c[1] + 0.3 * c[2], abs=1e-12
    )
    with pytest.raises(ModeMapError, match="convex hull"):
        mm.mode_at([3.0, 0.0, 0.8], 1)


@pytest.mark.slow
def test_cli_map_simulated_against_linearised_modes(tmp_path, capsys):
    from cosim.cli import main

    out = tmp_path / "map.json"
    png = tmp_path / "map.png"
    rc = main(["modes", "map", "--simulate", "--box", "1.4", "2.2", "0", "0", "0.4", "1.3",
               "--grid", "2", "--out", str(out), "--json"])  # fmt: skip
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["points"]) == 4
    check = data["check"]
    assert len(check["poses"]) == 1 and check["poses"][0]["joints"]
    # base-joint mode at the box centre: interpolated from the corners within 5 % of the
    # plant's own linearised mode (the field is not linear over 0.8 m x 0.9 m)
    j1 = [j for j in check["poses"][0]["joints"] if j["joint"] == 1][0]
    assert abs(j1["freq_error_pct"]) < 5.0
    assert main(["modes", "show", str(out), "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["modes", "map", "--simulate", "--grid", "1", "--out", str(out)]) == 2


def test_partial_neighbours_renormalise_only_when_asked():
    mm = _grid_map()
    mm.freq_hz[0, 0] = np.nan  # corner (1.4, -0.5, 0.4) without a mode
    near = [1.45, -0.45, 0.45]
    with pytest.raises(ModeMapError, match="no identified mode at the map points"):
        mm.mode_at(near, 1)
    idx, w = mm._weights(near)
    keep = idx != 0
    want = float(w[keep] @ mm.freq_hz[idx[keep], 0] / w[keep].sum())
    # the corner carries (0.875)^3 = 0.67 of the weight here: too much to leave out at 0.5
    with pytest.raises(ModeMapError):
        mm.mode_at(near, 1, min_weight=0.5)
    assert mm.mode_at(near, 1, min_weight=0.3)[0] == pytest.approx(want, abs=1e-12)


@pytest.mark.slow
def test_cli_map_from_traces(tmp_path, capsys):
    # one measured trace per pose (TCP x y z, q1..q6 at the start): a triangulated map,
    # checked at the triangles' centroids against the plant's linearised modes
    from cosim.cli import main
    from cosim.experiment.mode_survey import robot_and_kinematics
    from modelica_like_models.tracker import robot_trace

    robot, kin = robot_and_kinematics()
    files = []
    for i, end in enumerate([[1.6, 0.3, 0.6], [2.0, 0.3, 0.6], [1.6, 0.3, 1.0], [2.0, 0.3, 1.0]]):
        end = np.array(end)
        start = end - [0.0, 0.4, 0.0]
        tr = robot_trace(start, end, noise_m=5e-5, rng=np.random.default_rng(i), robot=robot,
                         kinematics=kin)  # fmt: skip
        q0 = kin.ik(start, kin.fk(tr.q)[1], tr.q)
        path = tmp_path / f"trace{i}.csv"
        rows = ["t,x,y,z,q1,q2,q3,q4,q5,q6"]
        for k in range(tr.t.size):
            qs = ",".join(f"{v:.12g}" for v in q0) if k == 0 else ",,,,,"
            rows.append(f"{tr.t[k]:.6f},{tr.p[k, 0]:.9f},{tr.p[k, 1]:.9f},{tr.p[k, 2]:.9f},{qs}")
        path.write_text("\n".join(rows) + "\n")
        files.append(str(path))
    out = tmp_path / "map.json"
    assert main(["modes", "map", *files, "--out", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["source"] == "traces" and data["interpolation"] == "delaunay"
    assert len(data["check"]["poses"]) == 2  # two triangles in the x-z plane of the poses
    assert data["check"]["max_abs_freq_error_pct"] < 5.0
    assert main(["modes", "map", files[0], "--grid", "3", "--out", str(out)]) == 2


def test_tcp_amplitudes_weight_the_axis_a_path_follows(tmp_path):
    # the map's TCP modes along x, y, z with their vibration amplitudes; a path follows the
    # axis whose mode carries most of its TCP vibration: |d_a| a_a (zts_fmu.modes.map_design)
    from modelica_like_models.robot import R_TOOL_DOWN
    from zts_fmu.modes.map_design import path_band, tcp_axis_weights
    from zts_fmu.motion.paths import LinePath

    box = (1.4, 2.2, -0.5, 0.5, 0.4, 1.3)
    mm = _grid_map(box, 2)
    P = mm.positions.shape[0]
    fx, fy, fz = 4.0 + 0 * mm.positions[:, 0], 2.0 + 0.5 * mm.positions[:, 1], np.full(P, 3.0)
    z = np.full((P, 3), 0.15)
    amp = np.c_[np.full(P, 1e-3), np.full(P, 8e-3), np.full(P, 2e-3)]  # y carries most
    mm = ModeMap(positions=mm.positions, q=mm.q, freq_hz=mm.freq_hz, zeta=mm.zeta,
                 freq_std_hz=mm.freq_std_hz, zeta_std=mm.zeta_std, box=list(box),
                 grid=mm.grid, tcp_freq_hz=np.c_[fx, fy, fz], tcp_zeta=z,
                 tcp_amplitude_m=amp)  # fmt: skip
    mm.save(str(tmp_path / "m.json"))
    back = ModeMap.load(str(tmp_path / "m.json"))
    np.testing.assert_array_equal(back.tcp_amplitude_m, amp)
    assert back.tcp_amplitude_at([1.8, 0.0, 0.8], "z") == pytest.approx(2e-3, abs=1e-15)
    R = np.array(R_TOOL_DOWN)
    # a line mostly along x, partly along y: y's amplitude outweighs x's direction share
    diag = LinePath(np.array([1.5, -0.2, 0.8]), np.array([2.1, 0.2, 0.8]), R)
    w = tcp_axis_weights(back, diag)
    d = np.array([0.6, 0.4, 0.0]) / np.hypot(0.6, 0.4)
    assert w["x"] == pytest.approx(d[0] * 1e-3, rel=1e-12)
    assert w["y"] == pytest.approx(d[1] * 8e-3, rel=1e-12) and w["z"] == 0.0
    source, sig, f, _ = path_band(back, diag)
    assert source.startswith("tcp_y")
    np.testing.assert_allclose(f, 2.0 + 0.5 * np.linspace(-0.2, 0.2, sig.size), atol=1e-12)
    # the x mode carries 19 % of y's weight (>= SECOND_SHARE): the scheduled base shapes it
    # too, a ZV at 4 Hz times the ZV at the followed mode
    from zts_fmu.modes.map_design import SECOND_SHARE, map_design, secondary_mode
    from zts_fmu.shaping.design import zv

    second = secondary_mode(back, diag, "y")
    assert w["x"] / w["y"] >= SECOND_SHARE and second["axes"] == ["x"]
    assert second["freq_hz"] == pytest.approx(4.0, abs=1e-12)
    assert second["zeta"] == pytest.approx(0.15, abs=1e-15)
    d = map_design(back, diag)
    want = zv(f[-1], 0.15) * zv(4.0, 0.15)
    np.testing.assert_allclose(d.scheduled.times, want.times, atol=1e-12)
    np.testing.assert_allclose(d.scheduled.amplitudes, want.amplitudes, atol=1e-12)
    assert d.local.times.size == 2  # the fixed comparison stays ZV at the end's mode
    assert d.base == "followed" and d.to_dict()["scheduled"]["base"] == "followed"
    # a narrow band falling toward the end (2.025 -> 1.975 Hz along -y): the robust ZV
    # meets 5 % over it and is shorter than the ZV at the end's (lowest) mode, the shortest
    # ZV that meets 5 % (designed above the band) shorter still: the scheduled design runs
    # that one under the constant schedule r = 1
    from zts_fmu.modes.map_design import shortest_zv
    from zts_fmu.shaping.analysis import residual_vibration

    narrow = LinePath(np.array([1.8, 0.05, 0.8]), np.array([1.8, -0.05, 0.8]), R)
    d = map_design(back, narrow)
    assert d.base == "shortest_zv" and d.worst_residual <= 0.05
    short, worst = shortest_zv(d.freq_hz, d.zeta, 0.05)
    assert short.duration < d.robust.duration < d.local.duration
    np.testing.assert_array_equal(d.scheduled.times, short.times)
    assert d.schedule.ratio == (1.0, 1.0)
    v = residual_vibration(short, d.freq_hz, d.zeta)
    assert worst == pytest.approx(float(v.max()), abs=1e-15) and worst <= 0.05
    assert worst == pytest.approx(0.05, abs=1e-6)  # the edge: a shorter ZV misses 5 %
    # rising toward the end (1.975 -> 2.025 Hz): the schedule is constant and the followed
    # base is the ZV at the map's own end mode; with a target of 0.1 % no fixed ZV meets
    # it over the band, so the followed base runs
    rising = LinePath(narrow.pose(1.0)[0], narrow.pose(0.0)[0], R)
    assert map_design(back, rising).base == "shortest_zv"
    d = map_design(back, rising, target=1e-3)
    assert d.base == "followed" and set(d.schedule.ratio) == {1.0}
    np.testing.assert_allclose(d.scheduled.times, zv(2.025, 0.15).times, atol=1e-12)
    # without amplitudes the direction alone decides: x
    plain = ModeMap(positions=mm.positions, q=mm.q, freq_hz=mm.freq_hz, zeta=mm.zeta,
                    freq_std_hz=mm.freq_std_hz, zeta_std=mm.zeta_std, box=list(box),
                    grid=mm.grid, tcp_freq_hz=np.c_[fx, fy, fz], tcp_zeta=z)  # fmt: skip
    assert path_band(plain, diag)[0].startswith("tcp_x")
    with pytest.raises(ModeMapError, match="no TCP vibration amplitudes"):
        plain.tcp_amplitude_at([1.8, 0.0, 0.8], "x")


def test_scheduled_choice_takes_the_shortest_base_that_meets_the_target():
    # zts_fmu.modes.map_design.scheduled_choice: a fixed base (robust, shortest ZV) replaces the
    # followed one only if it is shorter than t_N max r, meets the target and leaves
    # V <= target at the secondary modes the followed base shapes
    from zts_fmu.blocks.scheduling import TimeSchedule
    from zts_fmu.modes.map_design import scheduled_choice
    from zts_fmu.shaping.analysis import residual_vibration
    from zts_fmu.shaping.design import zv, zvd

    flat = TimeSchedule((0.0, 1.0), (1.0, 1.0))
    base, robust = zv(2.0, 0.15), zv(2.1, 0.15)  # robust 1/(2 fd): 4.8 % shorter
    assert scheduled_choice(base, flat, robust, 0.03, None) == "robust"
    assert scheduled_choice(base, flat, robust, 0.06, None) == "followed"  # misses 5 %
    assert scheduled_choice(base, flat, zvd(2.1, 0.15), 0.01, None) == "followed"  # longer
    assert scheduled_choice(base, flat, base, 0.0, None) == "followed"  # a tie keeps it
    # the delay is t_N max r: a shorter base stretched by its schedule can lose
    short = zv(2.2, 0.15)
    assert scheduled_choice(short, flat, robust, 0.03, None) == "followed"
    up = TimeSchedule((0.0, 1.0), (1.2, 1.0))
    assert short.duration * 1.2 > robust.duration
    assert scheduled_choice(short, up, robust, 0.03, None) == "robust"
    # a secondary mode at 4 Hz: ZV at 2.1 Hz leaves most of it (V ~ 0.9), at 2.1 Hz none
    far = {"freq_hz": 4.0, "zeta": 0.15}
    assert float(residual_vibration(robust, 4.0, 0.15)) > 0.5
    assert scheduled_choice(base, flat, robust, 0.03, far) == "followed"
    near = {"freq_hz": 2.1, "zeta": 0.15}
    assert float(residual_vibration(robust, 2.1, 0.15)) < 1e-12
    assert scheduled_choice(base, flat, robust, 0.03, near) == "robust"
    # a shorter ZV that meets the target wins over the robust one; one that misses it,
    # or no shorter, does not
    shorter = zv(2.15, 0.15)
    assert scheduled_choice(base, flat, robust, 0.03, None, 0.05, (shorter, 0.05)) == (
        "shortest_zv")
    assert scheduled_choice(base, flat, robust, 0.03, None, 0.05, (shorter, 0.051)) == (
        "robust")
    assert scheduled_choice(base, flat, robust, 0.03, None, 0.05, (robust, 0.03)) == "robust"
    assert scheduled_choice(base, flat, robust, 0.06, None, 0.05, (shorter, 0.04)) == (
        "shortest_zv")
