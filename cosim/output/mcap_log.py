"""The MCAP log of a ``zts run``, and reading MCAP files back with CRCs checked.

``write_run_log`` writes, per variant, the joint setpoints and states, the TCP and link
frames, the commanded TCP pose, the setpoint s, the events, the CAN frames and the
metrics, through ``RunLog`` (cosim.output.mcap_writer: the channels, their Foxglove
schemas and the times), with the robot drawn from its URDF (cosim.output.urdf_scene).
``read_summary``, ``read_messages`` and ``read_metadata`` read any MCAP file back.
"""
from __future__ import annotations

import os
import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.output.mcap_writer import (
    LOG_LEVELS,
    SCHEMAS,
    TIME_ORIGIN,
    McapLogError,
    RunLog,
    published_schema,
)
from cosim.output.urdf_scene import display_urdf, urdf_frames
from zts_fmu.checks import finite_positive, parse_json

if TYPE_CHECKING:
    from cosim.experiment.scenario import Scenario

__all__ = [
    "RunLog",
    "McapLogError",
    "read_summary",
    "read_messages",
    "read_metadata",
    "published_schema",
    "write_run_log",
    "log_decimation",
    "LOG_LEVELS",
    "SCHEMAS",
    "TIME_ORIGIN",
]


# ---------------------------------------------------------------------- a run's log
def log_decimation(rate: float | str, step: float) -> tuple[int, float]:
    """Steps between logged samples and the rate that gives, for a log rate and a step.

    Parameters
    ----------
    rate : float > 0 [Hz] or "full" (every step)
    step : float > 0, the co-simulation step [s]

    Returns
    -------
    (every, rate_hz) : log every ``every``-th step, ``rate_hz = 1 / (every * step)``
    """
    if rate == "full":
        return 1, 1.0 / step
    hz = finite_positive(rate, "log rate", McapLogError, "Hz (or 'full')")
    every = max(1, int(round(1.0 / (hz * step))))
    return every, 1.0 / (every * step)


LOG_BLOCK_ROWS = 2000
"""Logged rows written per block by write_run_log (bounds its memory, not its output)."""


def write_run_log(
    path: str | os.PathLike,
    sc: Scenario,
    runs: Mapping[str, Any],
    summary: Mapping[str, Any],
    programs: Mapping[str, Any] | None = None,
    *,
    start_ns: int | None = None,
) -> dict[str, Any]:
    """The MCAP log of one ``zts run``: per variant joints, frames, poses, s; events; metrics.

    Parameters
    ----------
    path : the .mcap file
    sc : the run's scenario (its ``log.rate_hz`` sets the rate, ``scenario.step`` the step)
    runs : variant name -> VariantRun; programs : program variant -> its result dict
    summary : the run summary (``rigid_bound_s``)
    start_ns : the run's wall-clock start [ns since the epoch] (default: now)

    Returns
    -------
    dict with "rate_hz" (the rate logged), "every" (steps per sample), "start_ns"
    """
    from cosim.experiment.setup import settings_of
    from modelica_like_models.robot import JOINT_NAMES, urdf_text

    settings = settings_of(sc)  # the scenario itself is logged as data below
    h = float(settings.run.step)
    every, rate_hz = log_decimation(settings.log.rate_hz, h)
    start = time.time_ns() if start_ns is None else int(start_ns)
    info = {
        "log_rate_hz": repr(rate_hz),
        "log_every_n_steps": str(every),
        "step_s": repr(h),
        "log_rate_requested": str(settings.log.rate_hz),
    }
    urdf = display_urdf(urdf_text())
    sel = slice(None, None, every)
    with RunLog(
        path, scenario=sc.to_dict(), scenario_toml=sc.text, start_ns=start, info=info
    ) as rl:
        rl.robot_description(urdf)
        for name, r in runs.items():
            trace = r.trace
            t_all = trace.times()[sel]
            cols = ["q_link", "q_cmd", "qd_link", "p_meas", *(c for c in ("s", "sd") if c in trace)]
            # Rows in blocks read from the trace: each block's messages are built, written
            # and freed before the next, so memory does not grow with the run's length.
            starts = range(0, t_all.size, LOG_BLOCK_ROWS)
            blocks = trace.blocks(cols, rows=LOG_BLOCK_ROWS * every)
            for b, (_lo, _hi, raw) in zip(starts, blocks, strict=True):
                t = t_all[b : b + LOG_BLOCK_ROWS]
                rows = {k: v[::every] for k, v in raw.items()}
                q_link, q_cmd, qd_link = rows["q_link"], rows["q_cmd"], rows["qd_link"]
                rl.joint_states(f"/{name}/joint_setpoints", t, JOINT_NAMES, q_cmd)
                rl.joint_states(f"/{name}/joint_states", t, JOINT_NAMES, q_link, velocity=qd_link)
                links, world = urdf_frames(urdf, JOINT_NAMES, q_link, prefix=f"{name}/")
                root = (
                    "base_link",
                    f"{name}/base_link",
                    np.zeros((t.size, 3)),
                    np.tile([0.0, 0.0, 0.0, 1.0], (t.size, 1)),
                )
                # the measured TCP: the tracker's position, the orientation of the link angles
                tcp = ("base_link", f"tcp/{name}", rows["p_meas"], world["tcp"][1].as_quat())
                rl.frame_transforms(f"/{name}/tcp", t, [tcp])
                rl.frame_transforms(f"/{name}/links", t, [root, *links])
                _links, world_set = urdf_frames(urdf, JOINT_NAMES, q_cmd)
                p_set, r_set = world_set["tcp"]
                rl.poses(f"/{name}/tcp_setpoint", t, "base_link", p_set, r_set.as_quat())
                if "s" in rows:
                    setpoint = {"s": rows["s"][:, 0], "sd": rows["sd"][:, 0]}
                    rl.scalars(f"/{name}/setpoint", t, setpoint)
            for ev in r.events:
                rl.log(ev["t"], ev["level"], ev["message"], name=f"{name}/{ev['block']}")
            rl.log(r.metrics["move_end_s"], "info", f"{name}: move end", name=name)
            if r.metrics["settle_s"] is not None:
                rl.log(r.metrics["settle_s"], "info", f"{name}: settled within 1 mm", name=name)
            for frames in trace.frame_blocks():  # a long CAN run: never all at once
                rl.can_frames(f"/{name}/can", frames)
            rl.metrics(name, r.metrics)
        for name, pr in (programs or {}).items():
            t = pr["t"][sel]
            q_prog = np.asarray(pr.get("q_link", pr.get("q_cmd")))[sel]
            _links, world = urdf_frames(urdf, JOINT_NAMES, q_prog)
            tcp = ("base_link", f"tcp/program/{name}", pr["p_meas"][sel], world["tcp"][1].as_quat())
            rl.frame_transforms(f"/program/{name}/tcp", t, [tcp])
            for k, mv in enumerate(pr["moves"]):
                rl.log(
                    mv["move_start_s"], "info", f"program {name}: move {k + 1} starts", name=name
                )
        rl.metrics("run", {"rigid_bound_s": summary["rigid_bound_s"]})
    return {"rate_hz": rate_hz, "every": every, "start_ns": start}


# ---------------------------------------------------------------------- reading
def _reader(f: Any) -> Any:
    from mcap.reader import make_reader

    return make_reader(f, validate_crcs=True)


def read_summary(path: str | os.PathLike) -> dict:
    """Channels, schemas, message counts and the time range of an MCAP file.

    Every message is read with chunk CRCs validated, so a corrupt file raises.

    Returns
    -------
    dict with "channels" (topic, schema, schema_encoding, message_encoding, count),
    "schemas" (names), "message_count", "start_s", "end_s" (message log times [s since the
    epoch]), "duration_s", "metadata" (record names), "attachments" (names), "library",
    and from the ``log`` record, where the file has one, "start_utc", "log_rate_hz"
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise McapLogError(f"{path!r} is a folder: give the MCAP file in it (run.mcap)")
    if not os.path.isfile(path):
        raise McapLogError(f"MCAP file {path!r} does not exist")
    counts: dict[int, int] = {}
    t_min, t_max = None, None
    try:
        with open(path, "rb") as f:
            reader = _reader(f)
            header = reader.get_header()
            for _schema, channel, message in reader.iter_messages():
                counts[channel.id] = counts.get(channel.id, 0) + 1
                lt = message.log_time
                t_min = lt if t_min is None or lt < t_min else t_min
                t_max = lt if t_max is None or lt > t_max else t_max
            summary = reader.get_summary()
            meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            attachments = [a.name for a in reader.iter_attachments()]
    except McapLogError:
        raise
    except Exception as exc:
        raise McapLogError(f"cannot read MCAP file {path!r}: {type(exc).__name__}: {exc}") from exc
    if summary is None:
        raise McapLogError(f"MCAP file {path!r} has no summary section (not finished?)")
    channels = []
    for cid, ch in sorted(summary.channels.items()):
        sch = summary.schemas.get(ch.schema_id)
        channels.append(
            {
                "topic": ch.topic,
                "schema": sch.name if sch else "",
                "schema_encoding": sch.encoding if sch else "",
                "message_encoding": ch.message_encoding,
                "count": counts.get(cid, 0),
            }
        )
    log = meta.get("log", {})
    rate = log.get("log_rate_hz")
    return {
        "channels": channels,
        "schemas": sorted({s.name for s in summary.schemas.values()}),
        "message_count": sum(counts.values()),
        "start_s": None if t_min is None else t_min / 1e9,
        "end_s": None if t_max is None else t_max / 1e9,
        "duration_s": None if t_min is None else (t_max - t_min) / 1e9,
        "metadata": list(meta),
        "attachments": attachments,
        "library": header.library,
        "start_utc": log.get("start_utc"),
        "log_rate_hz": None if rate is None else float(rate),
    }


def read_messages(path: str | os.PathLike, topic: str) -> list[tuple[int, dict]]:
    """All messages of one topic as (log time [ns], message as a dict), CRCs validated.

    JSON messages are decoded as they are; protobuf messages into their fields by
    protobuf's JSON mapping with the field names of the schema (every field printed,
    a timestamp as RFC 3339 text).
    """
    from google.protobuf.json_format import MessageToDict
    from mcap_protobuf.decoder import DecoderFactory

    factory = DecoderFactory()
    decoders: dict[int, Any] = {}
    out = []
    with open(os.fspath(path), "rb") as f:
        for schema, channel, m in _reader(f).iter_messages(topics=[topic]):
            if channel.message_encoding == "json":
                text = m.data.decode("utf-8", errors="replace")  # guarded: depth, numbers
                out.append((m.log_time, parse_json(text, f"{path}: a {topic} message")))
                continue
            if schema.id not in decoders:
                decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
            msg = decoders[schema.id](m.data)
            d = MessageToDict(
                msg, preserving_proto_field_name=True, always_print_fields_with_no_presence=True
            )
            out.append((m.log_time, d))
    return out


def read_metadata(path: str | os.PathLike) -> dict[str, dict[str, str]]:
    """Every metadata record, name -> key/value strings."""
    with open(os.fspath(path), "rb") as f:
        return {m.name: dict(m.metadata) for m in _reader(f).iter_metadata()}
