"""Identification on the reference robot: mode maps from simulated tracker traces, measured traces.

``simulate_map`` identifies the flexible robot's modes (paper eq. 13-16) at every point of a
grid over a box: at each point three simulated tracker traces end there, 0.4 m lines along
x, y and z; each joint keeps the mode of the trace in which it vibrates most, and each line
gives the mode of the TCP's own vibration along it (eq. 16 on the TCP speed).
``check_against_linearised`` compares a map with the plant's linearised modes off its
points. ``read_trace`` reads a measured trace (CSV of t, x, y, z, q1..q6).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from zts_fmu.errors import ZtsError

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import ArrayLike

    from modelica_like_models.flexible_robot import FlexibleJointRobot
    from modelica_like_models.tracker import TrackerTrace
    from zts_fmu.modes.identification import Mode
    from zts_fmu.modes.mode_map import ModeMap
    from zts_fmu.motion.kinematics import Kinematics

__all__ = [
    "TraceError",
    "simulate_map",
    "robot_and_kinematics",
    "map_from",
    "identify_at",
    "tcp_mode",
    "check_poses",
    "check_against_linearised",
    "read_trace",
    "pose_for_vibration",
    "LINE_M",
]


class TraceError(ZtsError, ValueError):
    """A measured trace file cannot be read (missing, not CSV, a column or number missing)."""


LINE_M = 0.4  # length of each identification move [m]


# the TCP's vibration along a line is the sum of the arm's modes near 3 and 4 Hz (damping
# 0.2-0.3 each): a one-mode fit reads their beat as damping 0.3-0.37, still the mode that
# a move along the line leaves behind (the joint fits keep identification's 0.3)
TCP_MAX_ZETA = 0.45


def robot_and_kinematics() -> tuple[FlexibleJointRobot, Kinematics]:
    """The flexible reference robot at 1 ms and the kinematics of its TCP."""
    from modelica_like_models.flexible_robot import FlexibleJointRobot
    from modelica_like_models.robot import build_model
    from zts_fmu.motion.kinematics import Kinematics

    model = build_model()
    return FlexibleJointRobot(1e-3, model=model), Kinematics(model, "tcp")


AXES = "xyz"


def _starts(position):
    """Starts of the identification lines along x, y and z ending at ``position``."""
    import numpy as np

    from modelica_like_models.tracker import WORKSPACE

    lo = np.array([w[0] for w in WORKSPACE])
    hi = np.array([w[1] for w in WORKSPACE])
    out = []
    for axis in range(3):
        d = np.zeros(3)
        d[axis] = 1.0
        for sign in (1.0, -1.0):
            start = position - sign * LINE_M * d
            if np.all(start >= lo) and np.all(start <= hi):
                break
        out.append((d, start))
    return out


def tcp_mode(tr: TrackerTrace, direction: ArrayLike) -> Mode:
    """The TCP's free vibration along ``direction`` after the move (paper eq. 16 fit)."""
    import numpy as np
    from scipy.signal import savgol_filter

    from zts_fmu.modes.identification import fit_free_vibration

    h = float(tr.t[1] - tr.t[0])
    x = tr.p @ direction
    # a long smoothing window and a band to 10 Hz: the arm modes (3-4 Hz, damping 0.2-0.3)
    # leave a small TCP vibration that the derivative of tracker noise would swamp
    v = savgol_filter(x, 81, 3, deriv=1, delta=h)
    i0 = int(np.searchsorted(tr.t, tr.t_move_end)) + 40
    return fit_free_vibration(tr.t[i0:] - tr.t[i0], v[i0:], joint=0, f_max_hz=10.0,
                              max_zeta=TCP_MAX_ZETA)  # fmt: skip


def identify_at(
    position: ArrayLike,
    robot: FlexibleJointRobot,
    kin: Kinematics,
    *,
    noise_m: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray | None, list[Mode] | None, list[Mode]]:
    """(q, joint modes, TCP modes along x, y, z) at one TCP position.

    Three 0.4 m lines end at the position, along x, y and z; each joint keeps the mode of
    the trace in which it vibrates most, and each line gives the TCP's mode along it.
    """
    from modelica_like_models.tracker import robot_trace
    from zts_fmu.modes.identification import identify_modes

    best = None
    q = None
    tcp = []
    for d, start in _starts(position):
        tr = robot_trace(start, position, noise_m=noise_m, rng=rng, robot=robot, kinematics=kin)
        res = identify_modes(tr.t, tr.p, tr.q, tr.jacobian, t_start=tr.t_move_end)
        tcp.append(tcp_mode(tr, d))
        q = tr.q
        if best is None:
            best = list(res.modes)
            continue
        for j, m in enumerate(res.modes):
            if m.found and (not best[j].found or m.amplitude > best[j].amplitude):
                best[j] = m
    return q, best, tcp


def map_from(
    points: Sequence[Any],
    q: Sequence[Any],
    modes: Sequence[Any],
    tcp: Sequence[Any] | None = None,
    **kw: Any,
) -> ModeMap:
    """A ModeMap from per-pose positions, joint angles, joint modes and (optionally) the
    TCP modes along x, y, z; ``kw`` go to ModeMap."""
    import numpy as np

    from zts_fmu.modes.mode_map import ModeMap

    def col(key):
        return np.array(
            [[np.nan if getattr(m, key) is None else getattr(m, key) for m in ms] for ms in modes]
        )

    return ModeMap(
        positions=np.array(points),
        q=np.array(q),
        freq_hz=col("freq_hz"),
        zeta=col("zeta"),
        freq_std_hz=col("freq_std_hz"),
        zeta_std=col("zeta_std"),
        modes_json=[[m.as_json() for m in ms] for ms in modes],
        tcp_freq_hz=None
        if tcp is None
        else np.array([[np.nan if m.freq_hz is None else m.freq_hz for m in ms] for ms in tcp]),
        tcp_zeta=None
        if tcp is None
        else np.array([[np.nan if m.zeta is None else m.zeta for m in ms] for ms in tcp]),
        # the fitted peak speed over 2 pi f: the vibration's amplitude along the line [m]
        tcp_amplitude_m=None
        if tcp is None
        else np.array([[np.nan if m.freq_hz is None else m.amplitude / (2 * math.pi * m.freq_hz)
                        for m in ms] for ms in tcp]),  # fmt: skip
        **kw,
    )


def simulate_map(
    box: Sequence[float],
    n: int,
    *,
    noise_m: float = 5e-5,
    seed: int = 0,
    progress: Callable[[str], object] | None = None,
) -> tuple[ModeMap, FlexibleJointRobot, Kinematics]:
    """A grid mode map of the simulated robot over ``box`` with ``n`` points per axis."""
    import numpy as np

    from modelica_like_models.robot import R_TOOL_DOWN
    from zts_fmu.modes.mode_map import grid_axes

    axes = grid_axes(box, n)
    robot, kin = robot_and_kinematics()
    rng = np.random.default_rng(seed)
    points, qs, modes, tcps = [], [], [], []
    total = int(np.prod([a.size for a in axes]))
    for x in axes[0]:
        for y in axes[1]:
            for z in axes[2]:
                pos = np.array([x, y, z])
                q, ms, tcp = identify_at(pos, robot, kin, noise_m=noise_m, rng=rng)
                points.append(pos)
                qs.append(q)
                modes.append(ms)
                tcps.append(tcp)
                if progress:
                    found = [f"{m.freq_hz:.3f}" if m.found else "-" for m in tcp]
                    progress(f"pose {len(points)}/{total} {pos.round(3).tolist()}: TCP "
                             f"modes along x, y, z {found} Hz")  # fmt: skip
    mm = map_from(points, qs, modes, tcps, source="simulate", box=list(map(float, box)), grid=axes,
                   rotation=np.array(R_TOOL_DOWN))  # fmt: skip
    return mm, robot, kin


def check_poses(mm: ModeMap) -> list[np.ndarray]:
    """Poses off the map's points: grid cell centres, or the centroids of the poses'
    triangles (midpoints of neighbours along a line of poses); at most 8."""
    import itertools

    import numpy as np

    if mm.grid is not None:
        mids = [(a[:-1] + a[1:]) / 2 if a.size > 1 else a for a in mm.grid]
        pts = [np.array(p) for p in itertools.product(*mids)]
    elif getattr(mm, "_tri", None) is None:
        return []
    elif isinstance(mm._tri, str):  # poses along one axis
        order = np.argsort(mm.positions[:, mm._live[0]])
        pts = [
            (mm.positions[a] + mm.positions[b]) / 2
            for a, b in zip(order[:-1], order[1:], strict=True)
        ]
    else:
        pts = [mm.positions[simplex].mean(axis=0) for simplex in mm._tri.simplices]
    if len(pts) > 8:
        pick = np.linspace(0, len(pts) - 1, 8).round().astype(int)
        pts = [pts[i] for i in pick]
    return pts


def check_against_linearised(
    mm: ModeMap, robot: FlexibleJointRobot, kin: Kinematics, positions: Sequence[ArrayLike]
) -> dict[str, Any]:
    """Interpolated map modes against the plant's linearised modes at ``positions``.

    Per joint with a mode: the map's f and zeta against the linearised mode nearest in
    frequency; reports each pose and the largest errors.
    """
    import numpy as np

    from modelica_like_models.flexible_robot import linearized_modes
    from zts_fmu.modes.mode_map import ModeMapError

    rot = mm.rotation if mm.rotation is not None else kin.fk(mm.q[0])[1]
    rows = []
    worst_f, worst_z = 0.0, 0.0
    for pos in positions:
        i_near = int(np.argmin(np.linalg.norm(mm.positions - pos, axis=1)))
        q = kin.ik(np.asarray(pos), rot, mm.q[i_near])
        lin = linearized_modes(robot, q)
        lf, lz = np.array(lin["freq_hz"]), np.array(lin["zeta"])
        joints = []
        for j in range(1, mm.n_joints + 1):
            try:
                f, z = mm.mode_at(pos, j)
            except ModeMapError:
                continue
            k = int(np.argmin(np.abs(lf - f)))
            ef = 100.0 * (f - lf[k]) / lf[k]
            ez = z - lz[k]
            worst_f = max(worst_f, abs(ef))
            worst_z = max(worst_z, abs(ez))
            joints.append(
                {"joint": j, "freq_hz": f, "zeta": z, "linearised_freq_hz": float(lf[k]),
                 "linearised_zeta": float(lz[k]), "freq_error_pct": ef, "zeta_error": ez}
            )  # fmt: skip
        rows.append({"position": np.asarray(pos).tolist(), "joints": joints})
    return {
        "method": "map interpolated at poses off its points vs the nearest linearised mode",
        "poses": rows,
        "max_abs_freq_error_pct": worst_f,
        "max_abs_zeta_error": worst_z,
    }


def read_trace(path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read a trace CSV: (t [s], p (m, 3) [m], q_start (6,) [rad]).

    Raises
    ------
    TraceError
        Missing file or column, unreadable number, or no finite q1..q6 in the first row.
    """
    import csv

    import numpy as np

    if not os.path.isfile(path):
        raise TraceError(f"trace file {path!r} does not exist")
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            try:
                header = [h.strip().lower() for h in next(reader)]
            except StopIteration:
                raise TraceError(f"trace file {path!r} is empty") from None
            rows = [r for r in reader if any(c.strip() for c in r)]
    except (UnicodeDecodeError, csv.Error) as exc:
        raise TraceError(f"trace file {path!r} is not a readable CSV text file ({exc})") from None
    need = ["t", "x", "y", "z"] + [f"q{i}" for i in range(1, 7)]
    missing = [c for c in need if c not in header]
    if missing:
        raise TraceError(f"trace {path!r} lacks the columns {missing} (header: {header})")
    idx = [header.index(c) for c in need]

    def num(row_no, row, i):
        cell = row[i].strip() if i < len(row) else ""
        if cell == "":
            return math.nan
        try:
            return float(cell)
        except ValueError:
            raise TraceError(
                f"trace {path!r} row {row_no + 2} column {header[i]!r}: {cell!r} is no number"
            ) from None

    data = np.array([[num(k, r, i) for i in idx] for k, r in enumerate(rows)], dtype=float)
    if data.size == 0:
        raise TraceError(f"trace {path!r} has no data rows")
    q0 = data[0, 4:10]
    if not np.all(np.isfinite(q0)):
        raise TraceError(f"trace {path!r}: q1..q6 of the first row must be numbers, got {q0}")
    return data[:, 0], data[:, 1:4], q0


def pose_for_vibration(
    t: np.ndarray, p: np.ndarray, q_start: np.ndarray
) -> tuple[Kinematics, np.ndarray]:
    """(kinematics, q) at the end pose of a measured move: IK of the trace's end position
    with the start's tool orientation (the paper's moves keep it), else q_start."""
    import numpy as np

    from modelica_like_models.robot import build_model
    from zts_fmu.motion.kinematics import Kinematics

    kin = Kinematics(build_model(), "tcp")
    finite = np.all(np.isfinite(p), axis=1)
    if not finite.any():
        return kin, q_start
    p_end = np.median(p[finite][-max(finite.sum() // 10, 1) :], axis=0)
    p_start = p[np.flatnonzero(finite)[0]]
    if np.linalg.norm(p_end - p_start) <= 0.01:
        return kin, q_start
    # the tool keeps its orientation over a rest-to-rest line (the paper's moves)
    _, rot = kin.fk(q_start)
    return kin, kin.ik(p_end, rot, q_start)
