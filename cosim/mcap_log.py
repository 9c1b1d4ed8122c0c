"""MCAP run logs with Foxglove-compatible JSON schemas, and reading them back with CRCs checked.

Channels (JSON message encoding, JSON Schema schemas):

- ``foxglove.FrameTransforms``: TCP poses (parent frame, child frame, translation,
  rotation quaternion x y z w), as Foxglove's built-in schema of that name;
- ``zts.JointStates``: joint name, position [rad], velocity [rad/s] and effort [N m]
  arrays per time, the fields of ROS ``sensor_msgs/JointState`` with a Foxglove timestamp;
- ``zts.Scalars``: named scalar series (setpoint s, its rates, errors), one object a time;
- ``foxglove.Log``: events (warnings, errors, move start and end) with Foxglove's levels;
- ``zts.Metrics``: one message per variant with its scalar metrics;
- ``zts.CanFrame``: frames on the virtual CAN bus (after ROS can_msgs/Frame; Foxglove has
  no CAN schema of its own).

The scenario goes into a metadata record ``scenario`` (TOML text and JSON), the metrics
of every variant into metadata records ``metrics/<variant>``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence

import numpy as np

from zts_fmu.errors import ZtsError

__all__ = [
    "RunLog",
    "McapLogError",
    "read_summary",
    "read_messages",
    "read_metadata",
    "LOG_LEVELS",
]

LOG_LEVELS = {"unknown": 0, "debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}

_TIME = {
    "type": "object",
    "title": "time",
    "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer"}},
}
_VEC3 = {
    "type": "object",
    "properties": {k: {"type": "number"} for k in "xyz"},
}
_QUAT = {
    "type": "object",
    "properties": {k: {"type": "number"} for k in "xyzw"},
}

SCHEMAS: dict[str, dict] = {
    "foxglove.FrameTransforms": {
        "title": "foxglove.FrameTransforms",
        "description": "An array of FrameTransform messages",
        "type": "object",
        "properties": {
            "transforms": {
                "type": "array",
                "items": {
                    "title": "foxglove.FrameTransform",
                    "type": "object",
                    "properties": {
                        "timestamp": _TIME,
                        "parent_frame_id": {"type": "string"},
                        "child_frame_id": {"type": "string"},
                        "translation": _VEC3,
                        "rotation": _QUAT,
                    },
                },
            }
        },
    },
    "zts.JointStates": {
        "title": "zts.JointStates",
        "description": "Joint positions [rad], velocities [rad/s], efforts [N m] at one time",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "name": {"type": "array", "items": {"type": "string"}},
            "position": {"type": "array", "items": {"type": "number"}},
            "velocity": {"type": "array", "items": {"type": "number"}},
            "effort": {"type": "array", "items": {"type": "number"}},
        },
    },
    "zts.Scalars": {
        "title": "zts.Scalars",
        "description": "Named scalar signals at one time",
        "type": "object",
        "properties": {"timestamp": _TIME},
        "additionalProperties": {"type": "number"},
    },
    "foxglove.Log": {
        "title": "foxglove.Log",
        "description": "A log message",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "level": {
                "type": "integer",
                "oneOf": [{"title": k.upper(), "const": v} for k, v in LOG_LEVELS.items()],
            },
            "message": {"type": "string"},
            "name": {"type": "string"},
            "file": {"type": "string"},
            "line": {"type": "integer", "minimum": 0},
        },
    },
    "zts.CanFrame": {
        "title": "zts.CanFrame",
        "description": "A CAN (FD) frame on the wire, after ROS can_msgs/Frame",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "id": {"type": "integer", "minimum": 0},
            "is_extended": {"type": "boolean"},
            "is_rtr": {"type": "boolean"},
            "is_error": {"type": "boolean"},
            "is_fd": {"type": "boolean"},
            "dlc": {"type": "integer", "minimum": 0},
            "data": {"type": "array", "items": {"type": "integer", "minimum": 0, "maximum": 255}},
        },
    },
    "zts.Metrics": {
        "title": "zts.Metrics",
        "description": "Scalar metrics of one variant of a run",
        "type": "object",
        "properties": {"variant": {"type": "string"}},
        "additionalProperties": {"type": ["number", "null", "string"]},
    },
}


class McapLogError(ZtsError, ValueError):
    """A log request is invalid (bad shapes, non-finite time) or a file cannot be read."""


def _stamp(ns: int) -> dict:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _times_ns(t: Sequence[float]) -> np.ndarray:
    t = np.asarray(t, dtype=float).reshape(-1)
    if t.size and (not np.all(np.isfinite(t)) or np.any(t < 0)):
        raise McapLogError("log times must be finite and >= 0 s")
    return np.rint(t * 1e9).astype(np.int64)


def _finite(x: float) -> float | None:
    # JSON has no NaN or infinity: an undefined metric is null
    return float(x) if x is not None and math.isfinite(float(x)) else None


class RunLog:
    """Writes one MCAP file (zstd-compressed chunks, full indexes).

    Parameters
    ----------
    path : str or os.PathLike, the .mcap file to create
    scenario : mapping, written as the ``scenario`` metadata record (values as JSON)
    scenario_toml : str, the scenario's TOML text, kept beside it
    compression : "zstd" (default), "lz4" or "none", for the chunks

    Examples
    --------
    >>> with RunLog("run.mcap") as rl:                          # doctest: +SKIP
    ...     rl.joint_states("/ztd/joints", t, ["a1", "a2"], q)
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        scenario: Mapping | None = None,
        scenario_toml: str | None = None,
        compression: str = "zstd",
    ) -> None:
        from mcap.writer import CompressionType, Writer

        kinds = {
            "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE,
        }
        if compression not in kinds:
            raise McapLogError(f"compression {compression!r}: use one of {sorted(kinds)}")
        self.path = os.fspath(path)
        self._f = open(self.path, "wb")
        self._w = Writer(self._f, compression=kinds[compression])
        self._w.start(profile="", library="zts")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        if scenario is not None or scenario_toml is not None:
            meta = {}
            if scenario is not None:
                meta["json"] = json.dumps(scenario, sort_keys=True, default=str)
            if scenario_toml is not None:
                meta["toml"] = scenario_toml
            self._w.add_metadata("scenario", meta)

    def _channel(self, topic: str, schema: str) -> int:
        if topic in self._channels:
            return self._channels[topic]
        if schema not in self._schemas:
            self._schemas[schema] = self._w.register_schema(
                name=schema, encoding="jsonschema", data=json.dumps(SCHEMAS[schema]).encode()
            )
        cid = self._w.register_channel(
            topic=topic, message_encoding="json", schema_id=self._schemas[schema]
        )
        self._channels[topic] = cid
        self._seq[cid] = 0
        return cid

    def _add(self, cid: int, ns: int, obj: dict) -> None:
        self._w.add_message(
            channel_id=cid,
            log_time=int(ns),
            publish_time=int(ns),
            sequence=self._seq[cid],
            data=json.dumps(obj, separators=(",", ":")).encode(),
        )
        self._seq[cid] += 1

    def joint_states(
        self,
        topic: str,
        t: Sequence[float],
        names: Sequence[str],
        position: np.ndarray,
        velocity: np.ndarray | None = None,
        effort: np.ndarray | None = None,
    ) -> None:
        """Joint states at times t [s]: position (m, n) [rad], velocity, effort optional."""
        ns = _times_ns(t)
        names = [str(x) for x in names]
        pos = np.asarray(position, dtype=float)
        arrays = {"position": pos, "velocity": velocity, "effort": effort}
        for key, arr in arrays.items():
            if arr is None:
                continue
            arr = np.asarray(arr, dtype=float)
            if arr.shape != (ns.size, len(names)):
                raise McapLogError(
                    f"joint states on {topic!r}: {key} has shape {arr.shape}, expected "
                    f"({ns.size}, {len(names)}) for {ns.size} times and {len(names)} joints"
                )
            arrays[key] = arr
        cid = self._channel(topic, "zts.JointStates")
        lists = {k: (v.tolist() if v is not None else None) for k, v in arrays.items()}
        for i, stamp in enumerate(ns.tolist()):
            msg = {"timestamp": _stamp(stamp), "name": names}
            for k, v in lists.items():
                msg[k] = v[i] if v is not None else []
            self._add(cid, stamp, msg)

    def frame_transforms(
        self,
        topic: str,
        t: Sequence[float],
        parent: str,
        child: str,
        translation: np.ndarray,
        rotation: np.ndarray | None = None,
    ) -> None:
        """Poses of ``child`` in ``parent``: translation (m, 3) [m], rotation (m, 4) xyzw."""
        ns = _times_ns(t)
        p = np.asarray(translation, dtype=float)
        if p.shape != (ns.size, 3):
            raise McapLogError(
                f"transforms on {topic!r}: translation shape {p.shape}, expected ({ns.size}, 3)"
            )
        if rotation is None:
            r = np.tile([0.0, 0.0, 0.0, 1.0], (ns.size, 1))
        else:
            r = np.asarray(rotation, dtype=float)
            if r.shape != (ns.size, 4):
                raise McapLogError(
                    f"transforms on {topic!r}: rotation shape {r.shape}, expected ({ns.size}, 4)"
                )
        cid = self._channel(topic, "foxglove.FrameTransforms")
        for stamp, pi, ri in zip(ns.tolist(), p.tolist(), r.tolist(), strict=True):
            tf = {
                "timestamp": _stamp(stamp),
                "parent_frame_id": parent,
                "child_frame_id": child,
                "translation": {"x": pi[0], "y": pi[1], "z": pi[2]},
                "rotation": {"x": ri[0], "y": ri[1], "z": ri[2], "w": ri[3]},
            }
            self._add(cid, stamp, {"transforms": [tf]})

    def scalars(self, topic: str, t: Sequence[float], values: Mapping[str, np.ndarray]) -> None:
        """Named scalar series sampled at times t [s], one message per time."""
        ns = _times_ns(t)
        cols = {}
        for k, v in values.items():
            arr = np.asarray(v, dtype=float).reshape(-1)
            if arr.size != ns.size:
                raise McapLogError(
                    f"scalars on {topic!r}: {k!r} has {arr.size} samples, times {ns.size}"
                )
            cols[str(k)] = arr.tolist()
        cid = self._channel(topic, "zts.Scalars")
        for i, stamp in enumerate(ns.tolist()):
            msg = {"timestamp": _stamp(stamp)}
            for k, v in cols.items():
                msg[k] = _finite(v[i])
            self._add(cid, stamp, msg)

    def log(
        self, t: float, level: str, message: str, name: str = "zts", topic: str = "/log"
    ) -> None:
        """An event as a foxglove.Log message; level one of LOG_LEVELS."""
        if level not in LOG_LEVELS:
            raise McapLogError(f"log level {level!r}: use one of {sorted(LOG_LEVELS)}")
        stamp = int(_times_ns([t])[0])
        cid = self._channel(topic, "foxglove.Log")
        self._add(
            cid,
            stamp,
            {
                "timestamp": _stamp(stamp),
                "level": LOG_LEVELS[level],
                "message": str(message),
                "name": str(name),
                "file": "",
                "line": 0,
            },
        )

    def can_frames(self, topic: str, frames) -> None:
        """CAN frames (t [s], id, flags, dlc, data) as zts.CanFrame messages.

        Flags are bit 0 extended id, bit 1 remote frame, bit 2 error frame, bit 3 CAN FD
        (Foxglove has no CAN schema; this follows ROS can_msgs/Frame).
        """
        cid = self._channel(topic, "zts.CanFrame")
        for t, fid, flags, dlc, data in frames:
            stamp = int(round(float(t) * 1e9))
            if stamp < 0:
                raise McapLogError(f"CAN frame at t = {t!r} s on {topic!r}: time must be >= 0")
            self._add(
                cid,
                stamp,
                {
                    "timestamp": _stamp(stamp),
                    "id": int(fid),
                    "is_extended": bool(flags & 1),
                    "is_rtr": bool(flags & 2),
                    "is_error": bool(flags & 4),
                    "is_fd": bool(flags & 8),
                    "dlc": int(dlc),
                    "data": list(bytes(data)),
                },
            )

    def metrics(self, variant: str, values: Mapping[str, float], t: float = 0.0) -> None:
        """Scalar metrics of one variant: a zts.Metrics message and a metadata record."""
        clean = {k: (_finite(v) if isinstance(v, int | float) else v) for k, v in values.items()}
        stamp = int(_times_ns([t])[0])
        cid = self._channel("/metrics", "zts.Metrics")
        self._add(cid, stamp, {"variant": variant, **clean})
        self._w.add_metadata(f"metrics/{variant}", {k: json.dumps(v) for k, v in clean.items()})

    def close(self) -> None:
        """Write the summary and indexes and close the file."""
        if self._f.closed:
            return
        self._w.finish()
        self._f.close()

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _reader(f):
    from mcap.reader import make_reader

    return make_reader(f, validate_crcs=True)


def read_summary(path: str | os.PathLike) -> dict:
    """Channels, schemas, message counts and the time range of an MCAP file.

    Every message is read with chunk CRCs validated, so a corrupt file raises.

    Returns
    -------
    dict with "channels" (topic, schema, message_encoding, count), "schemas" (names),
    "message_count", "start_s", "end_s", "metadata" (record names), "library"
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
            meta = [m.name for m in reader.iter_metadata()]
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
                "message_encoding": ch.message_encoding,
                "count": counts.get(cid, 0),
            }
        )
    return {
        "channels": channels,
        "schemas": sorted({s.name for s in summary.schemas.values()}),
        "message_count": sum(counts.values()),
        "start_s": None if t_min is None else t_min / 1e9,
        "end_s": None if t_max is None else t_max / 1e9,
        "metadata": meta,
        "library": header.library,
    }


def read_messages(path: str | os.PathLike, topic: str) -> list[tuple[int, dict]]:
    """All messages of one topic as (log time [ns], decoded JSON), CRCs validated."""
    out = []
    with open(os.fspath(path), "rb") as f:
        for _s, _c, m in _reader(f).iter_messages(topics=[topic]):
            out.append((m.log_time, json.loads(m.data)))
    return out


def read_metadata(path: str | os.PathLike) -> dict[str, dict[str, str]]:
    """Every metadata record, name -> key/value strings."""
    with open(os.fspath(path), "rb") as f:
        return {m.name: dict(m.metadata) for m in _reader(f).iter_metadata()}
