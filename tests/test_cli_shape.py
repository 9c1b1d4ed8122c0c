"""`zts shape`: the JSON contract, the figures, and one-line errors with exit status 2."""

import json

import pytest

from cosim.cli import main
from zts_fmu.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES

VARIANTS = ("unshaped", "ztd", "delayed", "joint", "cartesian")


def _run(capsys, *argv):
    rc = main(["shape", *argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_reference_move_json_and_plots(capsys, tmp_path):
    png = tmp_path / "fig1.png"
    rc, out, err = _run(capsys, "--json", "--plot", str(png))
    assert rc == 0
    data = json.loads(out)  # exactly one JSON object on stdout
    assert set(data) == {*VARIANTS, "t_acc", "shaper", "T"}
    for name in VARIANTS:
        assert set(data[name]) >= {"end_time", "path_deviation", "orientation_deviation"}
    T, t_acc, t_n = data["T"], data["t_acc"], data["shaper"]["duration"]
    assert T == pytest.approx(1.7, abs=1e-12) and t_acc == 0.2
    # The paper's SI shaper (re-solved), to its printed digits.
    for got, paper in zip(data["shaper"]["amplitudes"], PAPER_SI_AMPLITUDES, strict=True):
        assert got == pytest.approx(paper, abs=1e-4)
    for got, paper in zip(data["shaper"]["times"], PAPER_SI_TIMES, strict=True):
        assert got == pytest.approx(paper, abs=1e-4)
    assert abs(data["ztd"]["end_time"] - (T - t_acc + t_n)) <= 1e-3
    assert data["ztd"]["end_time"] < data["unshaped"]["end_time"]
    assert data["delayed"]["end_time"] == pytest.approx(T + t_n, abs=1e-3)
    assert data["ztd"]["path_deviation"] <= 1e-6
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
        (["--t-acc", "0.1"], "t_acc = 0.1 s must satisfy t_n < t_acc < T"),
        (["--t-acc", "5"], "T = 1.7"),
        (["--t-acc", "soon"], "--t-acc 'soon'"),
        (["--t-acc", "nan"], "must be finite"),
        (["--path", "arc"], "exactly one --via"),
        (["--from", "1", "1", "1", "--to", "1", "1", "1"], "zero length"),
        (["--to", "5", "0", "0.8"], "out of reach"),
        (["--step", "0"], "step h = 0.0"),
        (["--vmax", "-1"], "vmax = -1.0"),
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
