"""MCAP run logs: written with Foxglove schemas, read back with CRCs validated, summarised."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cosim.cli import main
from cosim.mcap_log import (
    SCHEMAS,
    McapLogError,
    RunLog,
    read_messages,
    read_metadata,
    read_summary,
)


def write_sample(path, compression="zstd"):
    t = np.arange(11) * 0.01
    q = np.outer(t, np.arange(1, 7))
    scenario = {"duration": 0.1, "step": 0.01}
    with RunLog(
        path, scenario=scenario, scenario_toml="step = 0.01\n", compression=compression
    ) as rl:
        rl.joint_states("/ztd/joints", t, [f"a{i}" for i in range(1, 7)], q, velocity=q * 2)
        rl.frame_transforms("/ztd/tcp", t, "base_link", "tcp", np.c_[t, 2 * t, 3 * t])
        rl.scalars("/ztd/setpoint", t, {"s": t * 10, "ds": np.full(t.size, np.nan)})
        rl.log(0.05, "warning", "drive 3 following error", name="hil")
        rl.metrics("ztd", {"settle_s": 1.25, "overshoot_mm": float("nan")})
    return t, q


def test_round_trip_with_crc_validation(tmp_path):
    path = tmp_path / "run.mcap"
    t, q = write_sample(path)
    s = read_summary(path)
    counts = {c["topic"]: (c["schema"], c["count"]) for c in s["channels"]}
    assert counts == {
        "/ztd/joints": ("zts.JointStates", 11),
        "/ztd/tcp": ("foxglove.FrameTransforms", 11),
        "/ztd/setpoint": ("zts.Scalars", 11),
        "/log": ("foxglove.Log", 1),
        "/metrics": ("zts.Metrics", 1),
    }
    assert s["message_count"] == 35
    assert s["start_s"] == 0.0 and s["end_s"] == pytest.approx(0.1, abs=1e-9)
    assert set(s["metadata"]) == {"scenario", "metrics/ztd"}

    joints = read_messages(path, "/ztd/joints")
    assert [ns for ns, _ in joints] == [i * 10_000_000 for i in range(11)]
    np.testing.assert_array_equal([m["position"] for _, m in joints], q)  # JSON keeps doubles
    assert joints[3][1]["timestamp"] == {"sec": 0, "nsec": 30_000_000}
    tf = read_messages(path, "/ztd/tcp")[10][1]["transforms"][0]
    assert tf["translation"] == {"x": t[10], "y": 2 * t[10], "z": 3 * t[10]}
    assert tf["rotation"]["w"] == 1.0 and tf["parent_frame_id"] == "base_link"
    sp = read_messages(path, "/ztd/setpoint")[2][1]
    assert sp["ds"] is None  # NaN is not JSON: written as null
    logm = read_messages(path, "/log")[0][1]
    assert logm["level"] == 3 and logm["name"] == "hil"
    meta = read_metadata(path)
    assert json.loads(meta["scenario"]["json"]) == {"duration": 0.1, "step": 0.01}
    assert json.loads(meta["metrics/ztd"]["settle_s"]) == 1.25
    assert json.loads(meta["metrics/ztd"]["overshoot_mm"]) is None


def test_schemas_are_json_schema_with_foxglove_fields():
    fields = SCHEMAS["foxglove.FrameTransforms"]["properties"]["transforms"]["items"]["properties"]
    assert set(fields) == {
        "timestamp",
        "parent_frame_id",
        "child_frame_id",
        "translation",
        "rotation",
    }
    assert set(SCHEMAS["foxglove.Log"]["properties"]) == {
        "timestamp",
        "level",
        "message",
        "name",
        "file",
        "line",
    }


def test_corrupt_chunk_fails_crc(tmp_path):
    path = tmp_path / "run.mcap"
    write_sample(path, compression="none")
    data = bytearray(path.read_bytes())
    # uncompressed chunk: change one digit inside a JSON message, so only the CRC can tell
    i = data.index(b'"position":[0.0') + len(b'"position":[0.')
    data[i] = ord("5")
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(McapLogError, match=r"(?i)crc"):
        read_summary(bad)


def test_bad_shapes_name_the_topic(tmp_path):
    with RunLog(tmp_path / "x.mcap") as rl:
        with pytest.raises(McapLogError, match=r"'/j'.*position has shape \(3, 2\).*\(3, 6\)"):
            rl.joint_states("/j", [0, 1, 2], ["a"] * 6, np.zeros((3, 2)))
        with pytest.raises(McapLogError, match="log level 'loud'"):
            rl.log(0.0, "loud", "x")
    with pytest.raises(McapLogError, match="does not exist"):
        read_summary(tmp_path / "missing.mcap")


def test_cli_log_summary(tmp_path, capsys):
    path = tmp_path / "run.mcap"
    write_sample(path)
    assert main(["log", "summary", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["message_count"] == 35
    assert main(["log", "summary", str(path)]) == 0
    text = capsys.readouterr().out
    assert "/ztd/joints" in text and "zts.JointStates" in text and "35 messages" in text
    assert main(["log", "summary", str(tmp_path / "none.mcap")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_can_frames_round_trip(tmp_path):
    path = tmp_path / "can.mcap"
    frames = [
        (0.001, 0x080, 0, 0, b""),
        (0.001, 0x201, 0, 8, bytes(range(8))),
        (0.002, 0x1ABCDE, 1, 2, b"\xff\x00"),
    ]
    with RunLog(path) as rl:
        rl.can_frames("/can", frames)
    got = read_messages(path, "/can")
    assert [ns for ns, _ in got] == [1_000_000, 1_000_000, 2_000_000]
    assert got[1][1]["data"] == list(range(8)) and got[1][1]["dlc"] == 8
    assert (
        got[2][1]["is_extended"] and got[2][1]["id"] == 0x1ABCDE and got[2][1]["data"] == [255, 0]
    )
    assert not got[0][1]["is_rtr"] and not got[0][1]["is_fd"]
    assert read_summary(path)["channels"][0]["schema"] == "zts.CanFrame"
