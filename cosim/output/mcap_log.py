"""MCAP run logs in Foxglove's published schemas, and reading them back with CRCs checked.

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
import warnings
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from zts_fmu.checks import finite_positive
from zts_fmu.errors import ZtsError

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


def _rotations(rpy: Sequence[float]) -> Any:
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("xyz", rpy)  # URDF rpy: fixed axes x, y, z


def _attr(el: Any, tag: str, key: str) -> str:
    """Attribute ``key`` of the child ``tag`` of a URDF element (or of el itself, tag "")."""
    child = el.find(tag) if tag else el
    value = None if child is None else child.get(key)
    if value is None:
        raise McapLogError(f"URDF element {el.get('name')!r}: no {tag or el.tag} {key}")
    return str(value)


def _xyz(el: Any, key: str) -> list[float]:
    return [float(v) for v in (el.get(key) or "0 0 0").split()]


def urdf_frames(
    urdf: str, joint_names: Sequence[str], q: np.ndarray, prefix: str = ""
) -> tuple[list[tuple[str, str, np.ndarray, np.ndarray]], dict[str, tuple[np.ndarray, Any]]]:
    """Every URDF joint's child frame in its parent along rows of joint positions.

    What robot_state_publisher does: a fixed joint is its origin; a revolute joint its
    origin turned about its axis by the joint angle.

    Parameters
    ----------
    urdf : URDF text; joint_names : the columns of q; q : array (m, n) [rad]
    prefix : put before every link name (one robot per variant in one scene)

    Returns
    -------
    frames : list of (parent, child, translation (m, 3) [m], quaternion (m, 4) x y z w)
    world : link name -> (position (m, 3) [m], scipy Rotation of m) in the root link
    """
    import xml.etree.ElementTree as ET

    from scipy.spatial.transform import Rotation

    root = ET.fromstring(urdf)
    q = np.asarray(q, dtype=float)
    m = q.shape[0]
    col = {str(n): i for i, n in enumerate(joint_names)}
    links = [_attr(el, "", "name") for el in root.findall("link")]
    children = {_attr(j, "child", "link") for j in root.findall("joint")}
    base = next(name for name in links if name not in children)
    world: dict[str, tuple[np.ndarray, Any]] = {
        base: (np.zeros((m, 3)), Rotation.from_quat(np.tile([0.0, 0.0, 0.0, 1.0], (m, 1))))
    }
    frames = []
    pending = list(root.findall("joint"))
    while pending:  # parents before children, whatever order the file lists them in
        joint = pending.pop(0)
        parent, child = _attr(joint, "parent", "link"), _attr(joint, "child", "link")
        if parent not in world:
            pending.append(joint)
            continue
        origin = joint.find("origin")
        xyz = np.tile(_xyz(origin, "xyz") if origin is not None else [0.0] * 3, (m, 1))
        rot = _rotations(_xyz(origin, "rpy") if origin is not None else [0.0] * 3)
        rot = Rotation.from_quat(np.tile(rot.as_quat(), (m, 1)))
        kind = joint.get("type")
        if kind in ("revolute", "continuous"):
            name = _attr(joint, "", "name")
            if name not in col:
                raise McapLogError(f"URDF joint {name!r} is not among {list(col)}")
            axis = np.asarray(_xyz(joint.find("axis"), "xyz"))
            rot = rot * Rotation.from_rotvec(np.outer(q[:, col[name]], axis))
        elif kind != "fixed":
            raise McapLogError(f"URDF joint {joint.get('name')!r} of type {kind!r}: not logged")
        p_parent, r_parent = world[parent]
        world[child] = (p_parent + r_parent.apply(xyz), r_parent * rot)
        frames.append((prefix + parent, prefix + child, xyz, rot.as_quat()))
    return frames, world


def display_urdf(urdf: str) -> str:
    """The URDF with simple visuals added (the source has inertias only, nothing to draw).

    Each link gets a cylinder from its origin to every child joint, 0.12 m in diameter;
    a link with an inertia but no child joint a sphere at its centre of mass.
    """
    import xml.etree.ElementTree as ET

    from scipy.spatial.transform import Rotation

    root = ET.fromstring(urdf)
    by_link: dict[str, list[list[float]]] = {}
    for joint in root.findall("joint"):
        origin = joint.find("origin")
        by_link.setdefault(_attr(joint, "parent", "link"), []).append(
            _xyz(origin, "xyz") if origin is not None else [0.0] * 3
        )
    for link in root.findall("link"):
        ends = [v for v in by_link.get(_attr(link, "", "name"), []) if np.linalg.norm(v) > 1e-3]
        for v in ends:
            length = float(np.linalg.norm(v))
            # a cylinder lies along its z axis: turn z onto v
            turn, _ = Rotation.align_vectors([v], [[0.0, 0.0, 1.0]])
            with warnings.catch_warnings():  # a vertical link is pitch +-90 deg: still exact
                warnings.simplefilter("ignore", UserWarning)
                rpy = turn.as_euler("xyz")
            mid = np.asarray(v) / 2.0
            vis = ET.SubElement(link, "visual")
            ET.SubElement(
                vis,
                "origin",
                xyz=" ".join(repr(float(x)) for x in mid),
                rpy=" ".join(repr(float(x)) for x in rpy),
            )
            geo = ET.SubElement(vis, "geometry")
            ET.SubElement(geo, "cylinder", radius="0.06", length=repr(length))
        inertial = link.find("inertial")
        if not ends and inertial is not None:
            com = inertial.find("origin")
            vis = ET.SubElement(link, "visual")
            ET.SubElement(
                vis, "origin", xyz=com.get("xyz", "0 0 0") if com is not None else "0 0 0"
            )
            geo = ET.SubElement(vis, "geometry")
            ET.SubElement(geo, "sphere", radius="0.1")
    return ET.tostring(root, encoding="unicode")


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
                out.append((m.log_time, json.loads(m.data)))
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
