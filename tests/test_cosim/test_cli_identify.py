"""`zts identify`: the command-line contract (JSON keys, CSV traces, errors, plots)."""

import csv
import json

import numpy as np
import pytest

from cosim.cli import main
from modelica_like_models.axis import TABLE_I_FREQ_HZ, TABLE_I_ZETA


def _json(capsys, argv):
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 0, err
    return json.loads(out), err


def test_simulate_linear_json_recovers_table_one(capsys):
    out, err = _json(capsys, ["identify", "--simulate", "--poses", "2", "--seed", "3", "--json"])
    assert "pose 2/2" in err
    assert [m["joint"] for m in out["modes"]] == [1, 2, 3, 4, 5, 6]
    assert [t["freq_hz"] for t in out["truth"]] == list(TABLE_I_FREQ_HZ)
    for m, f, z in zip(out["modes"], TABLE_I_FREQ_HZ, TABLE_I_ZETA, strict=True):
        assert set(m) >= {"joint", "freq_hz", "zeta", "freq_std_hz"}
        # the README's figures for 0.05 mm tracker noise: 0.5 % and 5 %
        assert m["freq_hz"] == pytest.approx(f, rel=0.005)
        assert m["zeta"] == pytest.approx(z, rel=0.05)
    lo, hi = out["band_hz"]
    assert min(TABLE_I_FREQ_HZ) * 0.98 < lo <= hi < max(TABLE_I_FREQ_HZ) * 1.02


def test_simulate_robot_with_plot(capsys, tmp_path):
    png = tmp_path / "fig.png"
    out, _ = _json(
        capsys,
        [
            "identify",
            "--simulate",
            "--plant",
            "robot",
            "--poses",
            "2",
            "--json",
            "--plot",
            str(png),
        ],
    )
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "truth" not in out and len(out["linearized_modes_q0"]) == 6
    found = [m for m in out["modes"] if m["freq_hz"] is not None]
    assert found, out
    lo, hi = out["band_hz"]
    # the arm's coupled modes lie between 2 and 11 Hz (linearised figures)
    assert 2.0 < lo <= hi < 11.0
    for m in out["modes"]:
        assert (m["freq_hz"] is None) == bool(m.get("no_mode_found"))


def test_csv_trace_round_trip(capsys, tmp_path):
    from modelica_like_models.tracker import robot_trace
    from zts_fmu.modes.identification import identify_modes

    rng = np.random.default_rng(5)
    tr = robot_trace((1.8, -0.2, 0.8), (1.8, 0.2, 0.8), rng=rng)
    from modelica_like_models.flexible_robot import reference_move

    q_start = reference_move(start=(1.8, -0.2, 0.8), end=(1.8, 0.2, 0.8)).q[0]
    path = tmp_path / "trace.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "x", "y", "z", "q1", "q2", "q3", "q4", "q5", "q6"])
        for k in range(tr.t.size):
            w.writerow([tr.t[k], *tr.p[k], *(q_start if k == 0 else [""] * 6)])
    out, _ = _json(capsys, ["identify", str(path), "--json", "--t-start", "1.2"])
    assert out["t_start_s"] == pytest.approx(1.2)
    # the pose of the vibration comes from IK at the measured (noisy) end: near the true one
    assert out["q_vibration"] == pytest.approx(tr.q.tolist(), abs=1e-4)
    direct = identify_modes(tr.t, tr.p, tr.q, tr.jacobian, t_start=1.2)
    for m, d in zip(out["modes"], direct.modes, strict=True):
        if d.found:
            assert m["freq_hz"] == pytest.approx(d.freq_hz, rel=1e-3)
        else:
            assert m["freq_hz"] is None and m["no_mode_found"] and m["reason"] == d.reason
    # tool down: eq. 13 turns joint 1's motion into joint 6's too; joint 6 is no mode
    assert out["modes"][5]["mirrors"] == 1 and "not identifiable" in out["modes"][5]["reason"]
    groups = out["design"]["groups"]
    assert groups and all(g["meets_vtol"] for g in groups)
    assert 6 not in [j for g in groups for j in g["joints"]]


def _one_line_error(capsys, argv, word):
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse errors exit from inside parse_args
        rc = exc.code
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and word in err, err


def test_errors_exit_2_with_one_line(capsys, tmp_path):
    _one_line_error(capsys, ["identify", str(tmp_path / "none.csv")], "does not exist")
    _one_line_error(capsys, ["identify"], "--simulate")
    _one_line_error(capsys, ["identify", "--simulate", "--poses", "0"], "--poses")
    _one_line_error(capsys, ["identify", "--simulate", "--noise", "-1"], "--noise")
    _one_line_error(capsys, ["identify", "--simulate", "--t-start", "1"], "--t-start")
    _one_line_error(capsys, ["identify", "--simulate", "--plant", "crane"], "crane")
    bad = tmp_path / "bad.csv"
    rows = ["t,x,y,z,q1,q2,q3,q4,q5,q6", "0,1.8,0,0.8,0,-0.09,0.4,0,1.26,0"]
    rows += [f"{k * 1e-3},1.8,{'nan' if k == 50 else 0},0.8,,,,,," for k in range(1, 200)]
    bad.write_text("\n".join(rows) + "\n")
    _one_line_error(capsys, ["identify", str(bad)], "sample 50")
    short = tmp_path / "short.csv"
    short.write_text("\n".join(rows[:20]) + "\n")
    _one_line_error(capsys, ["identify", str(short)], "samples")
    nocol = tmp_path / "nocol.csv"
    nocol.write_text("t,x,y\n0,1,2\n")
    _one_line_error(capsys, ["identify", str(nocol)], "lacks the columns")
