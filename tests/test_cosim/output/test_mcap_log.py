"""MCAP run logs: Foxglove's published schemas, real TCP frames, wall-clock times, read back."""

from __future__ import annotations

import json

import jsonschema
import numpy as np
import pytest
from google.protobuf.descriptor_pb2 import FileDescriptorSet

from cosim.cli import main
from cosim.experiment.scenario import ScenarioError, load_scenario
from cosim.output.mcap_log import (
    log_decimation,
    read_messages,
    read_metadata,
    read_summary,
    write_run_log,
)
from cosim.output.mcap_writer import (
    SCHEMAS,
    TIME_ORIGIN,
    McapLogError,
    RunLog,
    published_schema,
)

START_NS = 1_797_000_000_123_456_789  # a wall-clock start in 2026 [ns since the epoch]


def write_sample(path, compression="zstd"):
    t = np.arange(11) * 0.01
    q = np.outer(t, np.arange(1, 7))
    scenario = {"duration": 0.1, "step": 0.01}
    quat = np.tile([0.0, np.sqrt(0.5), 0.0, np.sqrt(0.5)], (t.size, 1))
    with RunLog(
        path,
        scenario=scenario,
        scenario_toml="step = 0.01\n",
        compression=compression,
        start_ns=START_NS,
    ) as rl:
        rl.joint_states("/ztd/joints", t, [f"a{i}" for i in range(1, 7)], q, velocity=q * 2)
        rl.frame_transforms("/ztd/tcp", t, [("base_link", "tcp/ztd", np.c_[t, 2 * t, 3 * t], quat)])
        rl.poses("/ztd/tcp_setpoint", t, "base_link", np.c_[t, t, t], quat)
        rl.scalars("/ztd/setpoint", t, {"s": t * 10, "ds": np.full(t.size, np.nan)})
        rl.log(0.05, "warning", "drive 3 following error", name="hil")
        rl.metrics("ztd", {"settle_s": 1.25, "overshoot_mm": float("nan")})
    return t, q


def test_round_trip_with_crc_validation(tmp_path):
    path = tmp_path / "run.mcap"
    t, q = write_sample(path)
    s = read_summary(path)
    counts = {c["topic"]: (c["schema"], c["message_encoding"], c["count"]) for c in s["channels"]}
    assert counts == {
        "/ztd/joints": ("foxglove.JointStates", "protobuf", 11),
        "/ztd/tcp": ("foxglove.FrameTransforms", "protobuf", 11),
        "/ztd/tcp_setpoint": ("foxglove.PoseInFrame", "protobuf", 11),
        "/ztd/setpoint": ("zts.Scalars", "json", 11),
        "/log": ("foxglove.Log", "protobuf", 1),
        "/metrics": ("zts.Metrics", "json", 1),
    }
    assert s["message_count"] == 46
    # times count from the wall-clock start: simulated 0 .. 0.1 s after START_NS
    assert s["start_s"] == START_NS / 1e9 and s["duration_s"] == pytest.approx(0.1, abs=1e-9)
    assert s["start_utc"].startswith("2026-12-11T")  # START_NS is 2026-12-11 UTC
    assert set(s["metadata"]) == {"log", "scenario", "metrics/ztd"}

    joints = read_messages(path, "/ztd/joints")
    assert [ns for ns, _ in joints] == [START_NS + i * 10_000_000 for i in range(11)]
    got = np.array([[j["position"] for j in m["joints"]] for _, m in joints])
    np.testing.assert_array_equal(got, q)  # protobuf doubles keep every bit
    assert [j["name"] for j in joints[3][1]["joints"]] == [f"a{i}" for i in range(1, 7)]
    assert joints[3][1]["joints"][1]["velocity"] == 2 * q[3, 1]
    tf = read_messages(path, "/ztd/tcp")[10][1]["transforms"][0]
    assert tf["translation"] == {"x": t[10], "y": 2 * t[10], "z": 3 * t[10]}
    assert tf["rotation"]["w"] == np.sqrt(0.5) and tf["child_frame_id"] == "tcp/ztd"
    pose = read_messages(path, "/ztd/tcp_setpoint")[4][1]
    assert pose["frame_id"] == "base_link" and pose["pose"]["position"]["z"] == t[4]
    sp = read_messages(path, "/ztd/setpoint")[2][1]
    assert sp["ds"] is None  # NaN is not JSON: written as null
    assert sp["timestamp"] == {"sec": START_NS // 10**9, "nsec": START_NS % 10**9 + 20_000_000}
    logm = read_messages(path, "/log")[0][1]
    assert logm["level"] == "WARNING" and logm["name"] == "hil"
    meta = read_metadata(path)
    assert meta["log"]["time_origin"] == TIME_ORIGIN and meta["log"]["start_ns"] == str(START_NS)
    assert json.loads(meta["scenario"]["json"]) == {"duration": 0.1, "step": 0.01}
    assert json.loads(meta["metrics/ztd"]["settle_s"]) == 1.25
    assert json.loads(meta["metrics/ztd"]["overshoot_mm"]) is None


def check_schemas_against_published(path):
    """Every channel's schema is the published one; every JSON message validates against it."""
    from foxglove_schemas_protobuf import (
        FrameTransforms_pb2,
        JointStates_pb2,
        Log_pb2,
        PoseInFrame_pb2,
    )
    from mcap.reader import make_reader

    foxglove = {
        m.DESCRIPTOR.full_name: m
        for m in (
            FrameTransforms_pb2.FrameTransforms,
            JointStates_pb2.JointStates,
            Log_pb2.Log,
            PoseInFrame_pb2.PoseInFrame,
        )
    }
    seen = set()
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for schema, channel, message in reader.iter_messages():
            seen.add(schema.name)
            if schema.name in foxglove:
                assert schema.encoding == "protobuf" and channel.message_encoding == "protobuf"
                fds = FileDescriptorSet.FromString(schema.data)
                # the package's own descriptor of that message file, built here independently
                own = {}
                cls = foxglove[schema.name]
                stack = [cls.DESCRIPTOR.file]
                while stack:
                    fd = stack.pop()
                    own[fd.name] = fd.serialized_pb
                    stack.extend(fd.dependencies)
                assert {f.name: f.SerializeToString() for f in fds.file} == own, schema.name
                cls.FromString(message.data)  # decodes with the published class
            else:
                assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
                assert json.loads(schema.data) == SCHEMAS[schema.name]
                jsonschema.validate(json.loads(message.data), SCHEMAS[schema.name])
            assert published_schema(schema.name) == (
                schema.encoding,
                bytes(schema.data),
            )
    return seen


def test_each_channel_has_its_published_schema(tmp_path):
    path = tmp_path / "run.mcap"
    write_sample(path)
    seen = check_schemas_against_published(path)
    assert seen == {
        "foxglove.JointStates",
        "foxglove.FrameTransforms",
        "foxglove.PoseInFrame",
        "foxglove.Log",
        "zts.Scalars",
        "zts.Metrics",
    }
    with pytest.raises(McapLogError, match="schema 'zts.JointStates'"):
        published_schema("zts.JointStates")


def test_corrupt_chunk_fails_crc(tmp_path):
    path = tmp_path / "run.mcap"
    write_sample(path, compression="none")
    data = bytearray(path.read_bytes())
    # uncompressed chunk: change one digit inside a JSON message, so only the CRC can tell
    i = data.index(b'"s":0.0') + len(b'"s":')
    data[i] = ord("5")
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(McapLogError, match=r"(?i)crc"):
        read_summary(bad)


def test_bad_input_names_the_topic(tmp_path):
    with RunLog(tmp_path / "x.mcap") as rl:
        with pytest.raises(McapLogError, match=r"'/j'.*position has shape \(3, 2\).*\(3, 6\)"):
            rl.joint_states("/j", [0, 1, 2], ["a"] * 6, np.zeros((3, 2)))
        with pytest.raises(McapLogError, match="log level 'loud'"):
            rl.log(0.0, "loud", "x")
        with pytest.raises(McapLogError, match=r"'/p'.*norm 1"):
            rl.frame_transforms("/p", [0.0], [("a", "b", np.zeros((1, 3)), np.ones((1, 4)))])
        with pytest.raises(McapLogError, match=r"time -1.0 s.*>= 0"):
            rl.log(-1.0, "info", "x")
    with pytest.raises(McapLogError, match="start_ns = -5"):
        RunLog(tmp_path / "y.mcap", start_ns=-5)
    with pytest.raises(McapLogError, match="does not exist"):
        read_summary(tmp_path / "missing.mcap")


def test_cli_log_summary(tmp_path, capsys):
    path = tmp_path / "run.mcap"
    write_sample(path)
    assert main(["log", "summary", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["message_count"] == 46
    assert main(["log", "summary", str(path)]) == 0
    text = capsys.readouterr().out
    assert "/ztd/joints" in text and "foxglove.JointStates" in text and "46 messages" in text
    assert "2026-12-11T" in text and "0.100000 s" in text
    assert main(["log", "summary", str(tmp_path / "none.mcap")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_can_frames_round_trip(tmp_path):
    path = tmp_path / "can.mcap"
    frames = [
        (0.001, 0x080, 0, 0, b""),
        (0.001, 0x201, 0, 8, bytes(range(8))),
        (0.002, 0x1ABCDE, 1, 2, b"\xff\x00"),
    ]
    with RunLog(path, start_ns=0) as rl:
        rl.can_frames("/can", frames)
    got = read_messages(path, "/can")
    assert [ns for ns, _ in got] == [1_000_000, 1_000_000, 2_000_000]
    assert got[1][1]["data"] == list(range(8)) and got[1][1]["dlc"] == 8
    assert (
        got[2][1]["is_extended"] and got[2][1]["id"] == 0x1ABCDE and got[2][1]["data"] == [255, 0]
    )
    assert not got[0][1]["is_rtr"] and not got[0][1]["is_fd"]
    assert read_summary(path)["channels"][0]["schema"] == "zts.CanFrame"
    assert check_schemas_against_published(path) == {"zts.CanFrame"}


def test_log_rate_decimation_and_scenario_key():
    assert log_decimation(100.0, 0.001) == (10, pytest.approx(100.0, rel=1e-12))
    assert log_decimation("full", 0.001) == (1, pytest.approx(1000.0, rel=1e-12))
    assert log_decimation(300.0, 0.001) == (3, pytest.approx(1000.0 / 3, rel=1e-12))
    with pytest.raises(McapLogError, match="log rate = 0 Hz"):
        log_decimation(0, 0.001)
    sc = load_scenario()
    assert sc["log.rate_hz"] == 100.0
    assert sc.replace({"log.rate_hz": "full"})["log.rate_hz"] == "full"
    with pytest.raises(ScenarioError, match=r"log.rate_hz = 2000.0 is above .* 1000 Hz"):
        sc.replace({"log.rate_hz": 2000.0})
    with pytest.raises(ScenarioError, match="log.rate_hz = 'fast'"):
        sc.replace({"log.rate_hz": "fast"})


def fake_run(name, n, h, q0):
    from cosim.engine.traces import MemoryTrace
    from cosim.experiment.wiring import VariantRun

    t = np.arange(n) * h
    q = q0 + np.outer(np.sin(t), [0.1, 0.05, 0.05, 0.0, 0.1, 0.0])
    p = np.c_[np.full(n, 1.8), t, np.full(n, 0.8)]
    metrics = {"move_end_s": 0.05, "settle_s": 0.08}
    cols = {
        "q_cmd": q, "q_link": q + 1e-3, "qd_link": np.gradient(q, h, axis=0), "p_cmd": p,
        "p_meas": p, "s": (t / t[-1])[:, None], "sd": np.full((n, 1), 1 / t[-1]),
    }  # fmt: skip
    return VariantRun(
        name=name,
        trace=MemoryTrace(cols, n, h),
        metrics=metrics,
        order=[],
        events=[{"t": 0.01, "level": "warning", "message": "x", "block": "plant"}],
        wall_s=0.0,
    )


@pytest.mark.parametrize(("rate", "every"), [(100.0, 10), ("full", 1)])
def test_run_log_frames_per_variant_rate_and_robot(tmp_path, rate, every):
    from modelica_like_models.robot import Q0

    h, n = 0.001, 101
    sc = load_scenario().replace(
        {"scenario.duration": 0.1, "log.rate_hz": rate, "program.run": False}
    )
    runs = {v: fake_run(v, n, h, Q0) for v in ("unshaped", "ztd")}
    path = tmp_path / "run.mcap"
    info = write_run_log(path, sc, runs, {"rigid_bound_s": 1.5}, start_ns=START_NS)
    assert info["every"] == every
    s = read_summary(path)
    assert s["log_rate_hz"] == pytest.approx(1.0 / (every * h), rel=1e-12)
    assert s["attachments"] == ["robot.urdf"]
    counts = {c["topic"]: c["count"] for c in s["channels"]}
    m = len(range(0, n, every))
    assert counts["/ztd/tcp"] == counts["/unshaped/joint_states"] == m
    assert counts["/robot_description"] == 1
    meta = read_metadata(path)["log"]
    assert meta["log_every_n_steps"] == str(every) and meta["start_ns"] == str(START_NS)
    # each variant its own TCP frame, with the orientation of its link angles (tool down)
    for v in runs:
        tf = read_messages(path, f"/{v}/tcp")[0][1]["transforms"][0]
        assert tf["child_frame_id"] == f"tcp/{v}" and tf["parent_frame_id"] == "base_link"
        quat = [tf["rotation"][k] for k in "xyzw"]
        assert abs(quat[3]) < 0.99  # not the identity: the tool points down
        links = read_messages(path, f"/{v}/links")[0][1]["transforms"]
        assert {f"{v}/link_6", f"{v}/tcp"} <= {x["child_frame_id"] for x in links}
    first = read_messages(path, "/ztd/tcp")
    assert first[0][0] == START_NS and first[1][0] == START_NS + every * 1_000_000
    urdf = read_messages(path, "/robot_description")[0][1]["data"]
    assert "<robot" in urdf and "<visual>" in urdf
    check_schemas_against_published(path)
