"""`zts shape`: the JSON contract, the figures, and one-line errors with exit status 2."""

import json

import pytest

from cosim.cli import main
from cosim.commands.shape import VARIANTS as SHAPE_VARIANTS
from cosim.experiment.variants import VARIANTS as REGISTRY
from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES

VARIANTS = ("unshaped", "ztd", "delayed", "joint", "cartesian", "ztd_paper")
LIMIT_KEYS = {"peak_path_speed", "peak_path_acc", "limit_ratio", "limits_ok", "limits",
              "peak_joint_speed", "peak_joint_acc", "peak_joint_torque", "worst_limit"}  # fmt: skip


def test_shape_compares_the_registry_s_offline_variants():
    # zts shape iterates the variant registry: its commands of paper Fig. 1 and the
    # paper's fixed-t_acc experiment, in the registry's order
    assert SHAPE_VARIANTS == tuple(n for n in REGISTRY if n in VARIANTS)
    assert all(REGISTRY[n].offline for n in SHAPE_VARIANTS)
    assert all(REGISTRY[n].fig1 for n in SHAPE_VARIANTS if n != "ztd_paper")


def _run(capsys, *argv):
    rc = main(["shape", *argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_reference_move_json_and_plots(capsys, tmp_path):
    png = tmp_path / "fig1.png"
    rc, out, err = _run(capsys, "--json", "--plot", str(png))
    assert rc == 0
    data = json.loads(out)  # exactly one JSON object on stdout
    assert set(data) == {
        *VARIANTS, "t_acc", "shaper", "T", "delay", "hard_limits", "t_acc_auto"
    }
    for name in VARIANTS:
        assert set(data[name]) >= {"end_time", "path_deviation", "orientation_deviation"}
        assert set(data[name]) >= LIMIT_KEYS
    # programmed = hard path limits (1 m/s, 2 m/s^2): compression by k = (T - t_acc) / T
    # breaks them (eq. 11: speed 1/k, acceleration 1/k^2), conventional shaping does not.
    # The default t_acc is auto: with no headroom it is 0, ztd is conventional shaping
    # with the delay t_n; the paper's fixed 0.2 s is ztd_paper, over the limits.
    assert data["hard_limits"]["path_speed"] == 1.0 and data["hard_limits"]["path_acc"] == 2.0
    assert data["unshaped"]["limits_ok"] and data["delayed"]["limits_ok"]
    # per joint: six peaks each, within the robot file's figures where the limits hold
    for name in VARIANTS:
        for key in ("peak_joint_speed", "peak_joint_acc", "peak_joint_torque"):
            assert len(data[name][key]) == 6, (name, key)
    for key, lim in (("peak_joint_speed", "joint_speed"), ("peak_joint_acc", "joint_acc"),
                     ("peak_joint_torque", "joint_torque")):  # fmt: skip
        for peak, limit in zip(data["delayed"][key], data["hard_limits"][lim], strict=True):
            assert abs(peak) <= limit * (1 + 1e-6), key
    T, t_acc, t_n = data["T"], data["t_acc"], data["shaper"]["duration"]
    assert T == pytest.approx(1.7, abs=1e-12)
    assert t_acc == 0.0 and data["delay"] == t_n and data["ztd"]["limits_ok"]
    assert data["ztd"]["t_acc_auto"] and data["ztd"]["delay"] == t_n
    assert data["ztd"]["end_time"] == pytest.approx(data["delayed"]["end_time"], abs=1e-12)
    paper = data["ztd_paper"]
    assert paper["t_acc"] == 0.2 and paper["delay"] == 0.0 and not paper["t_acc_auto"]
    assert not paper["limits_ok"] and paper["limit_ratio"] > 1.0
    # eq. 11: acceleration 1/k^2 of the unshaped one's (2 m/s^2 at 1 m), k = (T - 0.2)/T;
    # the paper's SI shaper (positive impulses) does not raise it
    k = (T - 0.2) / T
    assert paper["peak_path_acc"] <= 2.0 / k**2 * (1 + 1e-6)
    assert paper["peak_path_acc"] > 2.0 * (1 + 1e-3)
    # The paper's SI shaper (re-solved), to its printed digits.
    for got, printed in zip(data["shaper"]["amplitudes"], PAPER_SI_AMPLITUDES, strict=True):
        assert got == pytest.approx(printed, abs=1e-4)
    for got, printed in zip(data["shaper"]["times"], PAPER_SI_TIMES, strict=True):
        assert got == pytest.approx(printed, abs=1e-4)
    assert abs(data["ztd"]["end_time"] - (T - t_acc + t_n)) <= 1e-3
    t_n_paper = PAPER_SI_TIMES[-1]
    assert abs(paper["end_time"] - (T - 0.2 + t_n_paper)) <= 1e-3
    assert paper["end_time"] < data["unshaped"]["end_time"]
    assert data["delayed"]["end_time"] == pytest.approx(T + t_n, abs=1e-3)
    assert data["ztd"]["path_deviation"] <= 1e-6 and paper["path_deviation"] <= 1e-6
    assert data["joint"]["path_deviation"] > 0.5e-3
    for f in (png, tmp_path / "fig1-fig3.png"):
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_polyline_quintic_zv(capsys):
    rc, out, _ = _run(
        capsys,
        "--path",
        "polyline",
        "--via",
        "1.8",
        "0.0",
        "1.1",
        "--to",
        "1.5",
        "0.4",
        "0.8",
        "--radius",
        "0.1",
        "--profile",
        "quintic",
        "--shaper",
        "zv",
        "--t-acc",
        "0.3",
        "--json",
    )
    assert rc == 0
    data = json.loads(out)
    assert data["ztd"]["path_deviation"] <= 1e-6
    assert data["cartesian"]["path_deviation"] > 100 * data["ztd"]["path_deviation"]
    assert data["shaper"]["kind"] == "zv"


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--t-acc", "-0.1"], "t_acc = -0.1 s must satisfy 0 <= t_acc < T"),
        (["--t-acc", "5"], "T = 1.7"),
        (["--t-acc", "soon"], "--t-acc 'soon'"),
        (["--t-acc", "nan"], "must be finite"),
        (["--path", "arc"], "exactly one --via"),
        (["--from", "1", "1", "1", "--to", "1", "1", "1"], "zero length"),
        (["--to", "5", "0", "0.8"], "out of reach"),
        (["--step", "0"], "step h = 0.0"),
        (["--vmax", "-1"], "--vmax: -1: it must be > 0"),
        (["--profile", "cubic"], "invalid choice"),
        (["--radius", "9", "--path", "polyline", "--via", "1.8", "0", "1.1"], "too large"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(capsys, argv, match):
    import re

    try:
        rc = main(["shape", *argv])
    except SystemExit as exc:  # argparse errors
        rc = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert re.search(match, err[-1]), err
    assert err[-1].startswith("zts shape: error:")


def test_auto_t_acc_keeps_every_hard_limit_and_reports_the_delay(capsys):
    # no headroom: the largest t_acc within the limits is 0 (conventional shaping, delay
    # t_n); with 25 % speed and 55 % acceleration headroom zero delay comes back. auto is
    # the default: --t-acc auto gives the same
    rc, out, err = _run(capsys, "--json", "--t-acc", "auto")
    assert rc == 0
    data = json.loads(out)
    t_n = data["shaper"]["duration"]
    assert data["t_acc"] == 0.0 and data["delay"] == pytest.approx(t_n, abs=1e-15)
    assert data["ztd"]["limits_ok"] and "delay" in err
    rc, out, _ = _run(capsys, "--json", "--hard-vmax", "1.25", "--hard-amax", "3.1")
    data = json.loads(out)
    assert data["t_acc"] > t_n and data["delay"] == 0.0
    assert data["ztd"]["limits_ok"] and data["ztd"]["end_time"] < data["unshaped"]["end_time"]
    assert data["ztd"]["peak_path_speed"] <= 1.25 * (1 + 1e-6)
    assert data["ztd"]["peak_path_acc"] <= 3.1 * (1 + 1e-6)
    assert data["ztd"]["limit_ratio"] > 0.99  # the search went up to a limit
    # with this headroom the paper's t_acc = 0.2 s holds the limits too, and auto
    # compresses at least as far
    assert data["ztd_paper"]["limits_ok"] and data["t_acc"] >= 0.2


def test_fixed_t_acc_below_t_n_keeps_the_delay_it_leaves(capsys):
    # eq. 11 generalised: 0 <= t_acc < T; the shaped move ends at T - t_acc + t_n
    rc, out, _ = _run(capsys, "--json", "--t-acc", "0.1")
    assert rc == 0
    data = json.loads(out)
    T, t_n = data["T"], data["shaper"]["duration"]
    assert data["t_acc"] == 0.1 and "t_acc_auto" not in data
    assert data["delay"] == pytest.approx(t_n - 0.1, abs=1e-15)
    assert abs(data["ztd"]["end_time"] - (T - 0.1 + t_n)) <= 1e-3
    assert not data["ztd"]["t_acc_auto"]


def test_table_names_each_t_acc_and_what_it_costs(capsys):
    rc, out, _ = _run(capsys)
    assert rc == 0
    lines = out.splitlines()
    assert any(ln.startswith("ztd_paper: t_acc = 0.200 s (fixed): zero delay, over the hard "
                             "limits (a +") for ln in lines), out  # fmt: skip
    assert any(ln.startswith("ztd: t_acc = 0.000 s (auto, within the hard limits): delay")
               for ln in lines), out  # fmt: skip
    # the registry's variants that need a measured move are named, not silently left out
    later = [ln for ln in lines if ln.startswith("not computed offline")]
    assert len(later) == 1 and "ztd_identified" in later[0] and "settle_optimal" in later[0]
