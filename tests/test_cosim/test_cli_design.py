"""`zts design KIND`: the command-line contract (names, JSON keys, exit status, plot)."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np
import pytest

from cosim.cli import main
from cosim.commands.common import ArgumentParser
from cosim.commands.design import add_design_options, shaper_from_args
from zts_fmu.shaping.analysis import worst_residual
from zts_fmu.shaping.design import design, zvd
from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper

REQUIRED_KEYS = {"kind", "amplitudes", "times", "duration", "worst_residual", "band", "zeta"}


def run_json(capsys, *argv):
    assert main(["design", *argv, "--json"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1  # exactly one JSON object on stdout
    return json.loads(out)


def test_default_is_the_papers_shaper(capsys):
    j = run_json(capsys, "si")
    assert REQUIRED_KEYS <= set(j)
    assert j["kind"] == "si" and j["band"] == pytest.approx([3.6, 5.4]) and j["zeta"] == 0.05
    np.testing.assert_allclose(j["times"], PAPER_SI_TIMES, atol=5e-4)
    np.testing.assert_allclose(j["amplitudes"], PAPER_SI_AMPLITUDES, atol=2e-3)
    assert j["duration"] == pytest.approx(j["times"][-1])
    assert j["worst_residual"] <= 0.1505
    # The printed worst V is what the printed shaper gives on the band (recomputed here).
    s = Shaper(j["amplitudes"], j["times"])
    assert worst_residual(s, j["band"], 0.05) == pytest.approx(j["worst_residual"], abs=1e-9)


def test_readme_command_gives_the_same(capsys):
    args = ["si", "--freq", "4.5", "--zeta", "0.05", "--band", "3.6", "5.4", "--vtol", "0.15"]
    j = run_json(capsys, *args, "--impulses", "3")
    np.testing.assert_allclose(j["times"], PAPER_SI_TIMES, atol=5e-4)


def test_table_output(capsys):
    assert main(["design", "zvd", "--freq", "10", "--zeta", "0"]) == 0
    out = capsys.readouterr().out
    assert "zvd" in out and "worst V" in out
    s = zvd(10.0)
    for t, a in zip(s.times, s.amplitudes, strict=True):
        assert f"{t:10.6f}  {a:10.6f}" in out


@pytest.mark.parametrize("kind", ["zv", "zvd", "zvdd", "ei", "ei2", "ei3"])
def test_every_kind_reports_worst_v_over_pm20_percent(capsys, kind):
    j = run_json(capsys, kind, "--freq", "8")
    assert j["kind"] == kind and j["band"] == pytest.approx([6.4, 9.6])
    ref = design(kind, freq=8.0, zeta=0.05)
    np.testing.assert_allclose(j["times"], ref.shaper.times, rtol=1e-12)
    assert j["worst_residual"] == pytest.approx(ref.worst_residual, rel=1e-12)


def test_ei_vtol_default_and_given(capsys):
    assert run_json(capsys, "ei")["vtol"] == 0.05
    j = run_json(capsys, "ei", "--vtol", "0.1")
    assert j["vtol"] == 0.1 and j["worst_residual"] == pytest.approx(0.1, abs=2e-3)


def test_zeta_range_json_and_surface_plot(capsys, tmp_path):
    png = tmp_path / "si.png"
    j = run_json(capsys, "si", "--zeta-range", "0.0", "0.15", "--plot", str(png))
    assert j["zeta"] == [0.0, 0.15]
    s = Shaper(j["amplitudes"], j["times"])
    assert worst_residual(s, j["band"], (0.0, 0.15), num_zeta=31) <= 0.15 + 1e-3
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_curve_plot(capsys, tmp_path):
    png = tmp_path / "zv.png"
    assert main(["design", "zv", "--plot", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "argv",
    [
        ["si", "--freq", "-1"],
        ["si", "--freq", "0"],
        ["si", "--zeta", "1.0"],
        ["si", "--zeta", "-0.1"],
        ["si", "--band", "5.4", "3.6"],
        ["si", "--zeta-range", "0.2", "0.1"],
        ["si", "--vtol", "0"],
        ["si", "--vtol", "1.5"],
        ["si", "--impulses", "1"],
        ["si", "--impulses", "2", "--vtol", "0.001"],
        ["zvd", "--impulses", "4"],
        ["si", "--plot", "no/such/folder/x.png"],
        ["qq"],
        ["si", "--freq", "abc"],
    ],
)
def test_bad_arguments_exit_2_with_one_line(capsys, argv):
    try:
        status = main(["design", *argv])
    except SystemExit as exc:  # argparse errors
        status = exc.code
    assert status == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], captured.err


def test_infeasible_message_says_so(capsys):
    assert main(["design", "si", "--impulses", "2", "--vtol", "0.001"]) == 2
    assert "infeasible" in capsys.readouterr().err


def test_console_process_exits_2_without_traceback():
    r = subprocess.run(
        [sys.executable, "-m", "cosim", "design", "si", "--band", "5", "4"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_shared_options_for_other_commands():
    p = ArgumentParser(prog="zts other")
    add_design_options(p, shaper_flag=True)
    args = p.parse_args([])
    shaper, info = shaper_from_args(args)
    assert info["kind"] == "si" and info["band"] == pytest.approx([3.6, 5.4])
    np.testing.assert_allclose(shaper.times, PAPER_SI_TIMES, atol=5e-4)
    args = p.parse_args(["--shaper", "zvd", "--freq", "6", "--zeta", "0"])
    shaper, info = shaper_from_args(args)
    assert shaper == zvd(6.0) and info["zeta"] == 0.0
    assert info["worst_residual"] == pytest.approx(worst_residual(zvd(6.0), (4.8, 7.2), 0.0))
    # kind given explicitly wins over the flag
    shaper, info = shaper_from_args(args, "zv")
    assert info["kind"] == "zv" and shaper.n == 2
    # a namespace without the flag falls back to si
    bare = argparse.Namespace(freq=None, band=None, zeta=None)
    assert shaper_from_args(bare)[1]["kind"] == "si"


def test_si_over_the_work_budget_exits_2_saying_the_cost(capsys):
    from zts_fmu.shaping.design import SI_WORK_BUDGET, si_work

    assert si_work(10_000, 32) == 320_000 > SI_WORK_BUDGET
    assert main(["design", "si", "--samples", "10000", "--impulses", "32"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "10000 samples x 32 impulses is work 320000 (about 362 MB" in err[0]
    assert f"the budget is {SI_WORK_BUDGET}" in err[0]
    # a damping range multiplies the work by its 5 damping samples
    assert main(["design", "si", "--samples", "10000", "--zeta-range", "0.02", "0.1"]) == 2
    assert "x 5 damping values is work 150000" in capsys.readouterr().err


def test_si_memory_estimate_matches_the_measured_peaks():
    from zts_fmu.shaping.design import si_memory_mb

    # peak resident memory of a whole `zts design si` process, measured
    measured = ((10_000, 32, 370), (10_000, 8, 152), (3000, 16, 122), (1000, 32, 109), (31, 3, 80))
    for samples, impulses, mb in measured:
        assert si_memory_mb(samples, impulses) == pytest.approx(mb, rel=0.1)
