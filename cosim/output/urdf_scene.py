"""The robot in a run log: URDF link frames posed by joint angles, and visuals to draw.

What a URDF layer of Foxglove needs to draw the arm: every link's frame in its parent
along the run (``urdf_frames``, as robot_state_publisher computes them), and a URDF with
simple shapes on its links (``display_urdf``; the source has inertias only).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from cosim.output.mcap_writer import McapLogError

__all__ = ["urdf_frames", "display_urdf"]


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
