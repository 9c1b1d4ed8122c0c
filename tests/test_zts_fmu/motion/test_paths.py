"""Paths, deviation, the Fig. 1 baselines, automatic t_acc and programs on the reference robot."""

import math

import numpy as np
import pytest
from support import PAPER_SI as SI

from modelica_like_models.robot import Q0, R_TOOL_DOWN
from zts_fmu.blocks.path_shaping import compare_variants
from zts_fmu.blocks.ztd import ztd_shape
from zts_fmu.errors import KinematicsError, PathError
from zts_fmu.motion.paths import (
    ArcPath,
    LinePath,
    PolylinePath,
    dwell_steps,
    path_deviation,
    program_timeline,
)
from zts_fmu.motion.profiles import JerkLimitedProfile, QuinticProfile

H = 1e-3
START, END = [1.8, -0.5, 0.8], [1.8, 0.5, 0.8]


def _rz(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _numerical_length(path, n=200001):
    P = path.positions(np.linspace(0, 1, n))
    return float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1)))


def test_line_geometry_and_slerp():
    R1 = _rz(0.4) @ R_TOOL_DOWN
    line = LinePath(START, END, R_TOOL_DOWN, R1)
    assert line.length == 1.0
    p, R = line.pose(0.25)
    np.testing.assert_allclose(p, [1.8, -0.25, 0.8], atol=1e-15)
    # Slerp about the world z axis: a quarter of the way is a quarter of the angle.
    np.testing.assert_allclose(R, _rz(0.1) @ R_TOOL_DOWN, atol=1e-14)
    np.testing.assert_allclose(line.pose(1.0)[1], R1, atol=1e-14)
    d, s = line.project(np.array([[1.8, 0.1, 0.9], [1.8, 0.7, 0.8]]))
    np.testing.assert_allclose(d, [0.1, 0.2], atol=1e-15)
    np.testing.assert_allclose(s, [0.6, 1.0], atol=1e-15)


def test_polyline_blends_are_tangent_arcs_of_radius_r():
    pts = [[1.8, -0.5, 0.8], [1.8, 0.0, 1.1], [1.5, 0.4, 0.8], [1.5, 0.6, 0.8]]
    R = 0.08
    pl = PolylinePath(pts, R, R_TOOL_DOWN)
    # Analytic length: segments minus the cut tangents plus the arcs R theta.
    seg = [np.linalg.norm(np.subtract(pts[i + 1], pts[i])) for i in range(3)]
    total = sum(seg)
    for i in (1, 2):
        u = np.subtract(pts[i], pts[i - 1]) / seg[i - 1]
        v = np.subtract(pts[i + 1], pts[i]) / seg[i]
        th = math.acos(float(np.dot(u, v)))
        total += R * th - 2 * R * math.tan(th / 2)
        # The blend passes the waypoint at R (1/cos(th/2) - 1).
        d, _ = pl.project(np.array([pts[i]]))
        assert d[0] == pytest.approx(R * (1 / math.cos(th / 2) - 1), abs=1e-12)
    assert pl.length == pytest.approx(total, abs=1e-14)
    assert _numerical_length(pl) == pytest.approx(pl.length, abs=1e-9)
    # C1: the tangent is continuous everywhere (finite steps stay small).
    s = np.linspace(0, 1, 20001)
    t = pl.tangent(s)
    t /= np.linalg.norm(t, axis=1)[:, None]
    assert np.max(np.linalg.norm(np.diff(t, axis=0), axis=1)) < 0.01
    np.testing.assert_allclose(pl.positions([0.0, 1.0]), [pts[0], pts[-1]], atol=1e-15)
    # Radius 0 keeps the sharp polyline.
    assert PolylinePath(pts, 0.0).length == pytest.approx(sum(seg), abs=1e-14)


def test_arc_through_three_points():
    arc = ArcPath([1.8, -0.5, 0.8], [2.0, 0.0, 0.8], [1.8, 0.5, 0.8], R_TOOL_DOWN)
    # Circle through the three points: centre on the x axis at x = 1.275, r = 0.725.
    assert arc.radius == pytest.approx(0.725, abs=1e-14)
    np.testing.assert_allclose(arc.centre, [1.275, 0.0, 0.8], atol=1e-14)
    assert arc.length == pytest.approx(0.725 * 2 * math.asin(0.5 / 0.725), abs=1e-14)
    assert _numerical_length(arc) == pytest.approx(arc.length, abs=1e-9)
    d, s = arc.project(np.array([[2.0, 0.0, 0.8]]))
    assert d[0] < 1e-15 and s[0] == pytest.approx(0.5, abs=1e-14)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: LinePath(START, START), "zero length"),
        (lambda: LinePath(START, [1.8, float("nan"), 0.8]), "not finite"),
        (lambda: LinePath(START, [1.8, 0.5]), "3 coordinates"),
        (lambda: LinePath(START, END, np.ones((3, 3))), "not a rotation"),
        (lambda: ArcPath(START, [1.8, 0.0, 0.8], END), "collinear"),
        (lambda: ArcPath(START, START, END), "coincide"),
        (lambda: PolylinePath([START], 0.1), "at least 2 points"),
        (lambda: PolylinePath([START, START, END], 0.1), "zero-length segment"),
        (lambda: PolylinePath([START, [1.8, 0, 1.0], END], 5.0), "R = 5.0 m is too large"),
        (lambda: PolylinePath([START, END], -0.1), "R = -0.1"),
    ],
)
def test_bad_paths(make, match):
    with pytest.raises(PathError, match=match):
        make()


def _variants(kin, path, t_acc=0.2):
    prof = JerkLimitedProfile(path.length, 1.0, 2.0, 10.0)
    q_start = kin.ik(path.positions([0.0])[0], path.rotations([0.0])[0], Q0)
    return prof, compare_variants(path, prof, SI, t_acc, H, kin, q_start)


@pytest.fixture(scope="module")
def reference(kin):
    return _variants(kin, LinePath(START, END, R_TOOL_DOWN))


def test_reference_move_variants(reference):
    prof, v = reference
    T, t_n = prof.duration, SI.duration
    assert v["unshaped"].end_time == pytest.approx(T, abs=H)
    assert abs(v["ztd"].end_time - (T - 0.2 + t_n)) <= H
    assert v["ztd"].end_time < v["unshaped"].end_time
    assert v["delayed"].end_time == pytest.approx(T + t_n, abs=H)
    assert v["ztd"].deviation.position <= 1e-6
    assert v["ztd"].deviation.orientation <= 1e-6
    # Paper Fig. 1: shaping the joints bends the line (measured about 1.4 mm).
    assert v["joint"].deviation.position > 0.5e-3
    # On a straight line, shaping x, y, z separately keeps the line (a convex combination of
    # points of a segment stays on it), so it is at IK round-off like the ZTD command.
    assert v["cartesian"].deviation.position < 1e-9
    s = v["ztd"].s
    assert np.all(np.diff(s) >= -1e-15) and s.min() >= -1e-15 and s.max() <= 1 + 1e-12


def test_selected_variants_equal_the_full_comparison(kin, reference):
    prof, full = reference
    path = LinePath(START, END, R_TOOL_DOWN)
    q_start = kin.ik(path.positions([0.0])[0], path.rotations([0.0])[0], Q0)
    some = compare_variants(path, prof, SI, 0.2, H, kin, q_start, variants=("joint", "cartesian"))
    assert list(some) == ["joint", "cartesian"]
    for name, v in some.items():
        np.testing.assert_array_equal(v.t, full[name].t)
        np.testing.assert_array_equal(v.q, full[name].q)
        assert v.end_time == full[name].end_time
        assert v.deviation == full[name].deviation
    with pytest.raises(PathError, match="unknown variant.*'jont'"):
        compare_variants(path, prof, SI, 0.2, H, kin, q_start, variants=("jont",))


def test_curved_paths_ztd_keeps_them_cartesian_does_not(kin):
    paths = [
        PolylinePath([START, [1.8, 0.0, 1.1], [1.5, 0.4, 0.8]], 0.1, R_TOOL_DOWN),
        ArcPath(START, [2.0, 0.0, 0.8], END, R_TOOL_DOWN, _rz(0.3) @ R_TOOL_DOWN),
    ]
    for path in paths:
        _, v = _variants(kin, path)
        assert v["ztd"].deviation.position <= 1e-6
        assert v["ztd"].deviation.orientation <= 1e-6
        assert v["cartesian"].deviation.position > 1e-3  # corners and arcs are cut
        assert v["cartesian"].deviation.position > 100 * v["ztd"].deviation.position
        assert v["joint"].deviation.position > 0.5e-3


def test_path_deviation_measures_offsets():
    line = LinePath(START, END, R_TOOL_DOWN)
    P = line.positions(np.linspace(0, 1, 11)) + np.array([0.0, 0.0, 0.003])
    R = np.repeat((_rz(0.02) @ R_TOOL_DOWN)[None], 11, axis=0)
    dev = path_deviation(line, P, R)
    assert dev.position == pytest.approx(0.003, abs=1e-15)
    assert dev.orientation == pytest.approx(0.02, abs=1e-12)


def test_unreachable_path_is_reported(kin):
    far = LinePath([1.8, 0.0, 0.8], [5.0, 0.0, 0.8], R_TOOL_DOWN)
    with pytest.raises(KinematicsError, match="out of reach"):
        _variants(kin, far)


def test_program_timeline_plays_moves_back_to_back_with_dwells():
    # Two shaped moves of the reference robot's spot-weld line, dwells of 0.3 s at 1 ms.
    prof = [QuinticProfile(0.8), QuinticProfile(1.0)]
    cmds = []
    for p in prof:
        r = ztd_shape(p, SI, 0.25, H, "exact")
        k = r.n_done + 1
        cmds.append((r.s[:k], r.sd[:k], r.sdd[:k]))
    tl = program_timeline(cmds, [0.3], H, tail_s=0.2)
    n0, n1 = cmds[0][0].size - 1, cmds[1][0].size - 1
    assert tl.starts == [0, n0 + 300] and tl.ends == [n0, n0 + 300 + n1]
    assert tl.s.size == tl.ends[-1] + 200 + 1
    # the dwell holds move 1's end at rest; move 2's first sample is that rest
    assert np.all(tl.s[n0 : n0 + 300] == cmds[0][0][-1])
    assert np.all(tl.s_dot[n0 + 1 : n0 + 300] == 0.0)
    assert np.all(tl.segment[: n0 + 300] == 0) and np.all(tl.segment[n0 + 300 :] == 1)
    np.testing.assert_array_equal(tl.s[tl.starts[1] : tl.ends[1] + 1], cmds[1][0])
    assert dwell_steps(0.4, 1e-3) == 400 and dwell_steps(0.4001, 1e-3) == 401
    with pytest.raises(PathError, match="a program of 2 moves needs 1 dwells, got 0"):
        program_timeline(cmds, [], H)
