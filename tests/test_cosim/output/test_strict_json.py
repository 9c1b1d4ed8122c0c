"""Strict JSON (RFC 8259): every command's --json output parses without NaN or Infinity.

Each output is parsed with ``json.loads(..., parse_constant=...)`` that rejects the
constants Python writes by default; a value with no number is null, with a reason.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cosim.cli import main
from cosim.output import strict_json


def _reject(name):
    raise ValueError(f"non-standard JSON constant {name}")


def strict_loads(text: str):
    return json.loads(text, parse_constant=_reject)


def _json_of(capsys, argv):
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 0, err
    return strict_loads(out)


def test_the_parser_here_rejects_what_python_writes_by_default():
    with pytest.raises(ValueError, match="NaN"):
        strict_loads(json.dumps({"x": math.nan}))
    with pytest.raises(ValueError, match="Infinity"):
        strict_loads(json.dumps([-math.inf]))


def test_non_finite_values_become_null_with_a_reason():
    doc = strict_loads(
        strict_json.dumps(
            {
                "a": 1.5,
                "nested": {"inf": math.inf, "list": [1, np.float64("nan"), np.float32(2.0)]},
                "arr": np.array([0.0, -np.inf]),
                "ok": np.bool_(True),
                "n": np.int64(3),
            },
            reasons={"nested.inf": "never settled"},
        )
    )
    assert doc["nested"] == {"inf": None, "list": [1, None, 2.0]} and doc["arr"] == [0.0, None]
    assert doc["ok"] is True and doc["n"] == 3 and doc["a"] == 1.5
    assert doc["null_reasons"] == {
        "nested.inf": "never settled",
        "nested.list[1]": "not a finite number (nan)",
        "arr[1]": "not a finite number (-inf)",
    }
    assert "null_reasons" not in strict_loads(strict_json.dumps({"a": 1.0}))
    assert strict_loads(strict_json.dumps([math.nan])) == [None]
    with pytest.raises(TypeError, match="x: object"):
        strict_json.dumps({"x": object()})


@pytest.mark.parametrize(
    "argv",
    [
        ["design", "si", "--json"],
        ["design", "si", "--freq", "1e8", "--zeta", "0.99", "--json"],
        ["design", "zv", "--freq", "1e-300", "--json"],
        ["design", "ei3", "--zeta", "0.2", "--json"],
    ],
    ids=lambda a: " ".join(a[:4]),
)
def test_design_json_is_strict(capsys, argv):
    doc = _json_of(capsys, argv)
    assert doc["kind"] == argv[1]
    assert math.isclose(sum(doc["amplitudes"]), 1.0, rel_tol=1e-9)


def test_design_refuses_a_frequency_no_clock_resolves(capsys):
    # 1e308 Hz once gave impulse times of 4e-309 s and a NaN residual; now one line, exit 2
    assert main(["design", "si", "--freq", "1e308", "--json"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and "frequency 1e+308 Hz" in err and "1e+09 Hz" in err


def test_shape_json_is_strict(capsys):
    doc = _json_of(capsys, ["shape", "--json"])
    # the paper's fixed t_acc ends early; ztd at t_acc auto (no headroom) ends t_n late
    assert doc["ztd_paper"]["end_time"] < doc["unshaped"]["end_time"] < doc["ztd"]["end_time"]


def test_one_cycle_realtime_can_demo_json_is_strict(capsys):
    # one SYNC cycle: no interval to measure a rate from, so rate_hz has no number
    doc = _json_of(
        capsys,
        [
            "can",
            "demo",
            "--realtime",
            "--rate",
            "100",
            "--duration",
            "0.01",
            "--axes",
            "1",
            "--json",
        ],
    )
    assert doc["cycles"] == 1
    assert doc["rate_hz"] is None
    assert doc["null_reasons"]["rate_hz"].startswith("fewer than two cycles")


def test_log_summary_json_is_strict(capsys, tmp_path):
    from cosim.output.mcap_log import RunLog

    path = tmp_path / "run.mcap"
    with RunLog(path) as rl:
        rl.metrics("ztd", {"settle_s": None, "overshoot_mm": 1.0})
    doc = _json_of(capsys, ["log", "summary", str(path), "--json"])
    assert doc["message_count"] >= 1


@pytest.mark.slow
def test_fmu_build_json_is_strict(capsys, tmp_path):
    doc = _json_of(capsys, ["fmu", "build", "--out", str(tmp_path), "--json"])
    assert doc["fmu"].endswith(".fmu")


@pytest.mark.slow
def test_identify_json_is_strict(capsys):
    doc = _json_of(capsys, ["identify", "--simulate", "--poses", "2", "--json"])
    assert doc["modes"]


@pytest.mark.slow
def test_run_with_extreme_tracker_noise_writes_strict_json(capsys, tmp_path):
    text = (
        '[scenario]\nduration = 1.5\nvariants = ["unshaped", "ztd"]\n[plant]\nkind = "linear"\n'
        "[tracker]\nnoise_mm = {}\n[program]\nrun = false\n"
    )
    # a noise past the scenario's bound (1000 mm) is refused at load, one line naming it
    bad = tmp_path / "bad.toml"
    bad.write_text(text.format("1e300"))
    assert main(["run", str(bad), "--out", str(tmp_path / "b"), "--no-plots", "--json"]) == 2
    out_, err = capsys.readouterr()
    assert out_ == "" and err.count("\n") == 1 and "tracker.noise_mm = 1e+300" in err, err
    assert not (tmp_path / "b").exists()
    # the largest noise allowed: every figure finite, strict JSON, the command noise-free
    sc = tmp_path / "noise.toml"
    sc.write_text(text.format("1000.0"))
    out = tmp_path / "o"
    doc = _json_of(capsys, ["run", str(sc), "--out", str(out), "--no-plots", "--json"])
    for name in ("unshaped", "ztd"):
        m = doc["variants"][name]
        # 1 m of noise (sigma) on the measured TCP: the overshoot is metres, not a band's mm
        assert m["overshoot_mm"] is not None and m["overshoot_mm"] > 1000.0
        assert m["path_deviation_m"] < 1e-9  # the command is noise-free
    summary = strict_loads((out / "summary.json").read_text())
    assert summary["variants"]["ztd"]["overshoot_mm"] == doc["variants"]["ztd"]["overshoot_mm"]
