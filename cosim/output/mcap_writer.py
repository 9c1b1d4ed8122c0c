"""The MCAP writer of a run log: channels in Foxglove's published schemas, metadata, CRCs.

Channels, where Foxglove publishes a schema in that schema (protobuf encoding, the message
classes and file descriptors of the ``foxglove-schemas-protobuf`` package):

- ``foxglove.FrameTransforms``: the TCP frame of each variant (``tcp/<variant>`` under
  ``base_link``, position and orientation), and each variant's link frames under the
  prefix ``<variant>/`` (the URDF tree, posed by the link angles) so that a URDF layer
  with that frame prefix draws the arm;
- ``foxglove.PoseInFrame``: the commanded TCP pose in ``base_link``;
- ``foxglove.JointStates``: joint position [rad], velocity [rad/s] (and effort [N m]);
- ``foxglove.Log``: events (warnings, errors, move start and end) with Foxglove's levels.

Where Foxglove has none (JSON encoding, JSON Schema, defined in ``SCHEMAS`` below):

- ``zts.Scalars``: named scalar series (setpoint s, its rates), one object a time;
- ``zts.Metrics``: one message per variant with its scalar metrics;
- ``zts.CanFrame``: raw frames on the virtual CAN bus, the fields of ROS
  ``can_msgs/Frame`` (id, is_rtr, is_extended, is_error, dlc, data) plus ``is_fd``;
- ``std_msgs/String`` on ``/robot_description``: the robot's URDF text, the one topic
  source Foxglove's URDF layer reads (also kept as the attachment ``robot.urdf``).

Times: message times are nanoseconds since the Unix epoch, the run's wall-clock start plus
the simulated time; metadata record ``log`` says so and records the start, the log rate
and the decimation. The scenario goes into a metadata record ``scenario`` (TOML text and
JSON), the metrics of every variant into metadata records ``metrics/<variant>``.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from zts_fmu.errors import ZtsError

__all__ = [
    "RunLog",
    "McapLogError",
    "published_schema",
    "LOG_LEVELS",
    "SCHEMAS",
    "TIME_ORIGIN",
]

LOG_LEVELS = {"unknown": 0, "debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
"""Foxglove's log levels (foxglove.Log.Level) by name."""

TIME_ORIGIN = "wall-clock start of the run (UTC), plus the simulated time"
"""What a message time counts from, as the ``log`` metadata record states it."""

_TIME = {
    "type": "object",
    "title": "time",
    "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer"}},
    "required": ["sec", "nsec"],
}

SCHEMAS: dict[str, dict] = {
    "zts.Scalars": {
        "title": "zts.Scalars",
        "description": "Named scalar signals at one time",
        "type": "object",
        "properties": {"timestamp": _TIME},
        "required": ["timestamp"],
        "additionalProperties": {"type": ["number", "null"]},
    },
    "zts.CanFrame": {
        "title": "zts.CanFrame",
        "description": "A raw CAN (FD) frame on the wire, the fields of ROS can_msgs/Frame",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "id": {"type": "integer", "minimum": 0, "maximum": 0x1FFFFFFF},
            "is_extended": {"type": "boolean"},
            "is_rtr": {"type": "boolean"},
            "is_error": {"type": "boolean"},
            "is_fd": {"type": "boolean"},
            "dlc": {"type": "integer", "minimum": 0, "maximum": 15},
            "data": {
                "type": "array",
                "maxItems": 64,
                "items": {"type": "integer", "minimum": 0, "maximum": 255},
            },
        },
        "required": ["timestamp", "id", "is_extended", "is_rtr", "is_error", "dlc", "data"],
        "additionalProperties": False,
    },
    "zts.Metrics": {
        "title": "zts.Metrics",
        "description": "Scalar metrics of one variant of a run",
        "type": "object",
        "properties": {"variant": {"type": "string"}},
        "required": ["variant"],
        "additionalProperties": {"type": ["number", "null", "string", "boolean"]},
    },
    "std_msgs/String": {
        "title": "std_msgs/String",
        "description": "Text (here the robot description, URDF), as ROS std_msgs/String",
        "type": "object",
        "properties": {"data": {"type": "string"}},
        "required": ["data"],
        "additionalProperties": False,
    },
}
"""JSON Schemas of the channels Foxglove has no published schema for."""


class McapLogError(ZtsError, ValueError):
    """A log request is invalid (bad shapes, non-finite time) or a file cannot be read."""


def _foxglove_classes() -> dict[str, Any]:
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
    from foxglove_schemas_protobuf.Log_pb2 import Log
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

    return {
        "foxglove.FrameTransforms": FrameTransforms,
        "foxglove.PoseInFrame": PoseInFrame,
        "foxglove.JointStates": JointStates,
        "foxglove.Log": Log,
    }


def published_schema(name: str) -> tuple[str, bytes]:
    """The published definition of a schema name: (encoding, schema data) as MCAP stores it.

    Foxglove's schemas are the serialised ``FileDescriptorSet`` of the message and its
    dependencies (what ``mcap-protobuf-support`` registers); the others are the JSON
    Schemas of ``SCHEMAS``.

    Raises
    ------
    McapLogError
        If the name is neither.
    """
    classes = _foxglove_classes()
    if name in classes:
        from mcap_protobuf.schema import build_file_descriptor_set

        return "protobuf", build_file_descriptor_set(classes[name]).SerializeToString()
    if name in SCHEMAS:
        return "jsonschema", json.dumps(SCHEMAS[name], sort_keys=True).encode()
    raise McapLogError(f"schema {name!r}: not one of {sorted([*classes, *SCHEMAS])}")


def _stamp(ns: int) -> dict:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _finite(x: Any) -> float | None:
    # JSON has no NaN or infinity: an undefined metric is null
    return float(x) if x is not None and math.isfinite(float(x)) else None


class RunLog:
    """Writes one MCAP file (zstd-compressed chunks, full indexes, CRCs).

    Parameters
    ----------
    path : str or os.PathLike, the .mcap file to create
    scenario : mapping, written as the ``scenario`` metadata record (values as JSON)
    scenario_toml : str, the scenario's TOML text, kept beside it
    compression : "zstd" (default), "lz4" or "none", for the chunks
    start_ns : int >= 0, the wall-clock time [ns since the Unix epoch] that simulated
        time 0 maps to (default: now); every message time is ``start_ns + t``
    info : mapping of str to str, more entries for the ``log`` metadata record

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
        start_ns: int | None = None,
        info: Mapping[str, str] | None = None,
    ) -> None:
        from mcap.writer import CompressionType, Writer

        kinds = {
            "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE,
        }
        if compression not in kinds:
            raise McapLogError(f"compression {compression!r}: use one of {sorted(kinds)}")
        start = time.time_ns() if start_ns is None else start_ns
        if isinstance(start, bool) or not isinstance(start, int) or start < 0:
            raise McapLogError(f"start_ns = {start_ns!r}: it must be an integer >= 0 [ns]")
        self.start_ns = start
        self.path = os.fspath(path)
        self._classes = _foxglove_classes()
        self._f = open(self.path, "wb")
        self._w = Writer(self._f, compression=kinds[compression])
        self._w.start(profile="", library="zts")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._seq: dict[int, int] = {}
        utc = datetime.datetime.fromtimestamp(start / 1e9, datetime.UTC)
        meta = {
            "time_origin": TIME_ORIGIN,
            "start_ns": str(start),
            "start_utc": utc.isoformat(timespec="microseconds"),
        }
        meta.update({str(k): str(v) for k, v in (info or {}).items()})
        self._w.add_metadata("log", meta)
        if scenario is not None or scenario_toml is not None:
            sc_meta = {}
            if scenario is not None:
                sc_meta["json"] = json.dumps(scenario, sort_keys=True, default=str)
            if scenario_toml is not None:
                sc_meta["toml"] = scenario_toml
            self._w.add_metadata("scenario", sc_meta)

    # ------------------------------------------------------------------ plumbing
    def _times_ns(self, t: Sequence[float] | np.ndarray, what: str) -> list[int]:
        arr = np.asarray(t, dtype=float).reshape(-1)
        if arr.size and (not np.all(np.isfinite(arr)) or np.any(arr < 0)):
            bad = float(arr[~(np.isfinite(arr) & (arr >= 0))][0])
            raise McapLogError(f"{what}: time {bad!r} s, log times must be finite and >= 0 s")
        return (self.start_ns + np.rint(arr * 1e9).astype(np.int64)).tolist()

    def _channel(self, topic: str, schema: str) -> int:
        if topic in self._channels:
            cid, known = self._channels[topic]
            if known != schema:
                raise McapLogError(f"topic {topic!r} has schema {known}, not {schema}")
            return cid
        if schema not in self._schemas:
            encoding, data = published_schema(schema)
            self._schemas[schema] = self._w.register_schema(
                name=schema, encoding=encoding, data=data
            )
        message_encoding = "protobuf" if schema in self._classes else "json"
        cid = self._w.register_channel(
            topic=topic, message_encoding=message_encoding, schema_id=self._schemas[schema]
        )
        self._channels[topic] = (cid, schema)
        self._seq[cid] = 0
        return cid

    def _add(self, cid: int, ns: int, data: bytes) -> None:
        self._w.add_message(
            channel_id=cid, log_time=ns, publish_time=ns, sequence=self._seq[cid], data=data
        )
        self._seq[cid] += 1

    def _add_json(self, cid: int, ns: int, obj: dict) -> None:
        self._add(cid, ns, json.dumps(obj, separators=(",", ":")).encode())

    @staticmethod
    def _rows(topic: str, name: str, arr: Any, shape: tuple[int, int]) -> np.ndarray:
        a = np.asarray(arr, dtype=float)
        if a.shape != shape:
            raise McapLogError(f"{topic!r}: {name} has shape {a.shape}, expected {shape}")
        if not np.all(np.isfinite(a)):
            raise McapLogError(f"{topic!r}: {name} is not finite everywhere")
        return a

    # ------------------------------------------------------------------ channels
    def joint_states(
        self,
        topic: str,
        t: Sequence[float] | np.ndarray,
        names: Sequence[str],
        position: np.ndarray,
        velocity: np.ndarray | None = None,
        effort: np.ndarray | None = None,
    ) -> None:
        """Joint states at times t [s] as foxglove.JointStates.

        Parameters
        ----------
        position : array (m, n) [rad]; velocity [rad/s] and effort [N m] optional, same shape
        """
        ns = self._times_ns(t, f"joint states on {topic!r}")
        names = [str(x) for x in names]
        shape = (len(ns), len(names))
        cols: dict[str, list] = {}
        for key, arr in (("position", position), ("velocity", velocity), ("effort", effort)):
            if arr is not None:
                cols[key] = self._rows(f"joint states on {topic!r}", key, arr, shape).tolist()
        cid = self._channel(topic, "foxglove.JointStates")
        cls = self._classes["foxglove.JointStates"]
        for i, stamp in enumerate(ns):
            msg = cls()
            msg.timestamp.FromNanoseconds(stamp)
            for j, name in enumerate(names):
                joint = msg.joints.add(name=name)
                for key, rows in cols.items():
                    setattr(joint, key, rows[i][j])
            self._add(cid, stamp, msg.SerializeToString())

    def frame_transforms(
        self,
        topic: str,
        t: Sequence[float] | np.ndarray,
        frames: Iterable[tuple[str, str, np.ndarray, np.ndarray]],
    ) -> None:
        """A tree of frames at times t [s] as foxglove.FrameTransforms, one message a time.

        Parameters
        ----------
        frames : iterable of (parent, child, translation (m, 3) [m], rotation (m, 4)
            unit quaternions x y z w)
        """
        ns = self._times_ns(t, f"transforms on {topic!r}")
        m = len(ns)
        rows = []
        for parent, child, p, r in frames:
            where = f"transforms on {topic!r}, frame {child!r}"
            p = self._rows(where, "translation", p, (m, 3))
            r = self._rows(where, "rotation", r, (m, 4))
            norm = np.linalg.norm(r, axis=1)
            if m and np.max(np.abs(norm - 1.0)) > 1e-6:
                raise McapLogError(f"{where}: rotation quaternions must have norm 1")
            rows.append((str(parent), str(child), p.tolist(), r.tolist()))
        cid = self._channel(topic, "foxglove.FrameTransforms")
        cls = self._classes["foxglove.FrameTransforms"]
        for i, stamp in enumerate(ns):
            msg = cls()
            for parent, child, p, r in rows:
                tf = msg.transforms.add(parent_frame_id=parent, child_frame_id=child)
                tf.timestamp.FromNanoseconds(stamp)
                tf.translation.x, tf.translation.y, tf.translation.z = p[i]
                tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = r[i]
            self._add(cid, stamp, msg.SerializeToString())

    def poses(
        self,
        topic: str,
        t: Sequence[float] | np.ndarray,
        frame_id: str,
        position: np.ndarray,
        orientation: np.ndarray,
    ) -> None:
        """Poses in ``frame_id`` at times t [s] as foxglove.PoseInFrame.

        Parameters
        ----------
        position : array (m, 3) [m]; orientation : array (m, 4), unit quaternions x y z w
        """
        ns = self._times_ns(t, f"poses on {topic!r}")
        p = self._rows(f"poses on {topic!r}", "position", position, (len(ns), 3)).tolist()
        r = self._rows(f"poses on {topic!r}", "orientation", orientation, (len(ns), 4)).tolist()
        cid = self._channel(topic, "foxglove.PoseInFrame")
        cls = self._classes["foxglove.PoseInFrame"]
        for i, stamp in enumerate(ns):
            msg = cls(frame_id=frame_id)
            msg.timestamp.FromNanoseconds(stamp)
            pos, ori = msg.pose.position, msg.pose.orientation
            pos.x, pos.y, pos.z = p[i]
            ori.x, ori.y, ori.z, ori.w = r[i]
            self._add(cid, stamp, msg.SerializeToString())

    def scalars(
        self, topic: str, t: Sequence[float] | np.ndarray, values: Mapping[str, np.ndarray]
    ) -> None:
        """Named scalar series sampled at times t [s], one zts.Scalars message per time."""
        ns = self._times_ns(t, f"scalars on {topic!r}")
        cols = {}
        for k, v in values.items():
            arr = np.asarray(v, dtype=float).reshape(-1)
            if arr.size != len(ns):
                raise McapLogError(
                    f"scalars on {topic!r}: {k!r} has {arr.size} samples, times {len(ns)}"
                )
            cols[str(k)] = arr.tolist()
        cid = self._channel(topic, "zts.Scalars")
        for i, stamp in enumerate(ns):
            msg: dict[str, Any] = {"timestamp": _stamp(stamp)}
            for k, col in cols.items():
                msg[k] = _finite(col[i])
            self._add_json(cid, stamp, msg)

    def log(
        self, t: float, level: str, message: str, name: str = "zts", topic: str = "/log"
    ) -> None:
        """An event at simulated time t [s] as foxglove.Log; level one of LOG_LEVELS."""
        if level not in LOG_LEVELS:
            raise McapLogError(f"log level {level!r}: use one of {sorted(LOG_LEVELS)}")
        stamp = self._times_ns([t], f"log on {topic!r}")[0]
        cid = self._channel(topic, "foxglove.Log")
        msg = self._classes["foxglove.Log"](
            level=LOG_LEVELS[level], message=str(message), name=str(name)
        )
        msg.timestamp.FromNanoseconds(stamp)
        self._add(cid, stamp, msg.SerializeToString())

    def can_frames(self, topic: str, frames: Iterable[tuple]) -> None:
        """CAN frames (t [s], id, flags, dlc, data) as zts.CanFrame messages.

        Flags are bit 0 extended id, bit 1 remote frame, bit 2 error frame, bit 3 CAN FD
        (Foxglove has no CAN schema; this follows ROS can_msgs/Frame).
        """
        cid = self._channel(topic, "zts.CanFrame")
        for t, fid, flags, dlc, data in frames:
            stamp = self._times_ns([t], f"CAN frame on {topic!r}")[0]
            self._add_json(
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

    def metrics(self, variant: str, values: Mapping[str, Any], t: float = 0.0) -> None:
        """Scalar metrics of one variant: a zts.Metrics message and a metadata record."""
        clean = {
            k: (_finite(v) if isinstance(v, int | float) and not isinstance(v, bool) else v)
            for k, v in values.items()
        }
        stamp = self._times_ns([t], f"metrics of {variant!r}")[0]
        cid = self._channel("/metrics", "zts.Metrics")
        self._add_json(cid, stamp, {"variant": variant, **clean})
        self._w.add_metadata(f"metrics/{variant}", {k: json.dumps(v) for k, v in clean.items()})

    def robot_description(self, urdf: str, topic: str = "/robot_description") -> None:
        """The robot's URDF: one std_msgs/String message at time 0 and attachment robot.urdf."""
        cid = self._channel(topic, "std_msgs/String")
        self._add_json(cid, self.start_ns, {"data": str(urdf)})
        self._w.add_attachment(
            create_time=self.start_ns,
            log_time=self.start_ns,
            name="robot.urdf",
            media_type="application/xml",
            data=str(urdf).encode(),
        )

    def close(self) -> None:
        """Write the summary and indexes and close the file."""
        if self._f.closed:
            return
        try:
            self._w.finish()
        finally:
            self._f.close()

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
