"""zts modes: a mode map over the workspace (identify over poses) and its picture.

    zts modes map [--simulate] [--box X0 X1 Y0 Y1 Z0 Z1] [--grid N] [TRACE.csv ...]
                  --out MAP.json [--json] [--noise M] [--seed S]
    zts modes show MAP.json [--plot PNG] [--json]

``map --simulate`` identifies the flexible robot's modes (paper eq. 13-16) at every point of
an N x N x N grid over the box (a flat axis of the box gets one point): at each point three
simulated tracker traces end there, 0.4 m lines along x, y and z; each joint keeps the mode
of the trace in which it vibrates most, and each line gives the mode of the TCP's own
vibration along it (the mode a move in that direction leaves behind, eq. 16 on the TCP
speed). With TRACE.csv files instead, each trace is one pose (its residual
vibration at the end of its move). The map is checked against the plant's own linearised
modes at poses off the grid (grid cell centres, or for traces the trace poses themselves):
the reported error is the interpolated map frequency against the nearest linearised mode.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from cosim import strict_json
from cosim.cli import CliError, check_out_file, replace_atomically

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import ArrayLike

    from modelica_like_models.flexible_robot import FlexibleJointRobot
    from modelica_like_models.tracker import TrackerTrace
    from zts_fmu.identification import Mode
    from zts_fmu.kinematics import Kinematics
    from zts_fmu.mode_map import ModeMap

__all__ = ["register", "run_map", "run_show", "simulate_map", "check_against_linearised"]

DEFAULT_BOX = (1.4, 2.2, -0.5, 0.5, 0.4, 1.3)  # the pose set's span [m]
DEFAULT_GRID = 3
_BOX_TEXT = " ".join(map(str, DEFAULT_BOX))
LINE_M = 0.4  # length of each identification move [m]
# the TCP's vibration along a line is the sum of the arm's modes near 3 and 4 Hz (damping
# 0.2-0.3 each): a one-mode fit reads their beat as damping 0.3-0.37, still the mode that
# a move along the line leaves behind (the joint fits keep identification's 0.3)
TCP_MAX_ZETA = 0.45


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "map",
        help="identify the modes over a grid of poses (or one trace per pose): a mode map",
        description="Identify per joint frequency and damping over poses and keep them as a "
        "JSON mode map that answers f(q), zeta(q) between its points.",
    )
    p.add_argument("traces", nargs="*", metavar="TRACE.csv", help="one measured trace per pose")
    p.add_argument("--simulate", action="store_true", help="identify on the simulated robot")
    p.add_argument("--box", nargs=6, type=float, metavar=("X0", "X1", "Y0", "Y1", "Z0", "Z1"),
                   default=None, help=f"workspace box [m] (default {_BOX_TEXT})")  # fmt: skip
    p.add_argument("--grid", type=int, default=None, metavar="N",
                   help=f"points per axis (default {DEFAULT_GRID})")  # fmt: skip
    p.add_argument("--noise", type=float, default=5e-5, metavar="M",
                   help="simulated tracker noise [m] (5e-5)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, metavar="S", help="noise seed (0)")
    p.add_argument("--out", required=True, metavar="MAP.json", help="the map file to write")
    p.add_argument("--json", action="store_true", help="print the map as one JSON object")
    p.set_defaults(func=run_map)
    s = subparsers.add_parser(
        "show",
        help="print a mode map and plot it over its box (paper Fig. 8 as a picture)",
        description="Print a mode map's points and its check; --plot draws f per joint.",
    )
    s.add_argument("map", metavar="MAP.json")
    s.add_argument("--plot", metavar="PNG", help="write the map's picture to this PNG file")
    s.add_argument("--json", action="store_true", help="print the map as one JSON object")
    s.set_defaults(func=run_show)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _robot():
    from modelica_like_models.flexible_robot import FlexibleJointRobot
    from modelica_like_models.robot import build_model
    from zts_fmu.kinematics import Kinematics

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

    from zts_fmu.identification import fit_free_vibration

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
    from zts_fmu.identification import identify_modes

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


def _map_from(points, q, modes, tcp=None, **kw):
    import numpy as np

    from zts_fmu.mode_map import ModeMap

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
    from zts_fmu.mode_map import grid_axes

    axes = grid_axes(box, n)
    robot, kin = _robot()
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
    mm = _map_from(points, qs, modes, tcps, source="simulate", box=list(map(float, box)), grid=axes,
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
    from zts_fmu.mode_map import ModeMapError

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


def _print_map(mm) -> None:
    print(f"mode map: {mm.positions.shape[0]} poses, {mm.interpolation}, {mm.box_text()}")
    for p in range(mm.positions.shape[0]):
        cells = []
        for j in range(mm.n_joints):
            f = mm.freq_hz[p, j]
            if math.isfinite(f):
                sd = mm.freq_std_hz[p, j]
                cells.append(f"j{j + 1} {f:.3f} Hz z {mm.zeta[p, j]:.3f} (+-{sd:.3f})")
        pos = " ".join(f"{v:.3f}" for v in mm.positions[p])
        print(f"  ({pos}) m: " + ("; ".join(cells) or "no mode"))
    if mm.check:
        print(
            f"check against linearised modes at {len(mm.check['poses'])} poses off the points: "
            f"max |f error| {mm.check['max_abs_freq_error_pct']:.2f} %, "
            f"max |zeta error| {mm.check['max_abs_zeta_error']:.4f}"
        )


def run_map(args: argparse.Namespace) -> int:
    from zts_fmu.mode_map import ModeMapError, grid_axes

    if args.simulate and args.traces:
        raise CliError("give TRACE.csv files or --simulate, not both")
    if not args.simulate and not args.traces:
        raise CliError("give TRACE.csv files (one per pose) or --simulate")
    if not args.simulate and (args.box is not None or args.grid is not None):
        raise CliError("--box and --grid apply to --simulate; traces bring their own poses")
    if not (math.isfinite(args.noise) and args.noise >= 0):
        raise CliError(f"--noise {args.noise!r}: it must be a finite number >= 0 m")
    if args.seed < 0:
        raise CliError(f"--seed {args.seed}: it must be >= 0")
    check_out_file("--out", args.out, ".json")
    box = DEFAULT_BOX if args.box is None else tuple(args.box)
    n = DEFAULT_GRID if args.grid is None else args.grid
    try:
        if args.simulate:
            grid_axes(box, n)  # bad box or N: one line before any simulation
            mm, robot, kin = simulate_map(box, n, noise_m=args.noise, seed=args.seed,
                                          progress=_log)  # fmt: skip
        else:
            from cosim.commands.identify import _pose_for_vibration, read_trace
            from zts_fmu.identification import identify_modes

            points, qs, modes = [], [], []
            for path in args.traces:
                t, p, q_start = read_trace(path)
                kin, q = _pose_for_vibration(t, p, q_start)
                res = identify_modes(t, p, q, kin)
                points.append(kin.fk(q)[0])
                qs.append(q)
                modes.append(list(res.modes))
                _log(f"{path}: {sum(m.found for m in res.modes)} joints with a mode")
            robot, kin = _robot()
            mm = _map_from(points, qs, modes, source="traces", rotation=kin.fk(qs[0])[1])
        mm.check = check_against_linearised(mm, robot, kin, check_poses(mm))
    except ModeMapError as exc:
        raise CliError(str(exc)) from None
    with replace_atomically(args.out) as tmp:
        mm.save(tmp)
    _log(f"wrote {args.out}")
    if args.json:
        print(strict_json.dumps(mm.as_json()))
    else:
        _print_map(mm)
    return 0


def plot_map(mm: ModeMap, path: str) -> None:
    """f per joint over the box: one panel per joint with modes and z level (x-y plane)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    found = np.isfinite(mm.freq_hz).mean(axis=0)
    joints = [j for j in range(mm.n_joints) if found[j] >= 0.5]
    sparse = [j + 1 for j in range(mm.n_joints) if 0 < found[j] < 0.5]
    # joints whose mode mirrors another's everywhere add nothing to the picture
    shown: list[int] = []
    for j in joints:
        if not any(np.allclose(mm.freq_hz[:, j], mm.freq_hz[:, k], equal_nan=True) for k in shown):
            shown.append(j)
    zs = np.unique(mm.positions[:, 2].round(9))
    fig, axes = plt.subplots(len(shown), len(zs), figsize=(3.4 * len(zs) + 1, 3.0 * len(shown)),
                             squeeze=False)  # fmt: skip
    finite = mm.freq_hz[:, shown][np.isfinite(mm.freq_hz[:, shown])]
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0, 1)
    for r, j in enumerate(shown):
        for c, z in enumerate(zs):
            ax = axes[r][c]
            sel = np.abs(mm.positions[:, 2] - z) < 1e-9
            pts = mm.positions[sel]
            f = mm.freq_hz[sel, j]
            if mm.grid is not None and mm.grid[0].size > 1 and mm.grid[1].size > 1:
                xs, ys = mm.grid[0], mm.grid[1]
                # the map's own interpolation on a fine x-y grid
                fx, fy = np.linspace(xs[0], xs[-1], 41), np.linspace(ys[0], ys[-1], 41)
                img = np.full((fy.size, fx.size), np.nan)
                for iy, yy in enumerate(fy):
                    for ix, xx in enumerate(fx):
                        try:
                            img[iy, ix] = mm.mode_at([xx, yy, z], j + 1)[0]
                        except ValueError:
                            pass
                im = ax.imshow(img, origin="lower", extent=(xs[0], xs[-1], ys[0], ys[-1]),
                               aspect="auto", vmin=vmin, vmax=vmax, cmap="viridis")  # fmt: skip
            else:
                im = ax.scatter(pts[:, 0], pts[:, 1], c=f, vmin=vmin, vmax=vmax, s=80)
            ax.plot(pts[:, 0], pts[:, 1], "k.", ms=4)
            for p_, fv in zip(pts, f, strict=True):
                if np.isfinite(fv):
                    dx = -22 if p_[0] > pts[:, 0].mean() else 3
                    ax.annotate(f"{fv:.2f}", p_[:2], fontsize=7, color="w",
                                xytext=(dx, 3), textcoords="offset points")  # fmt: skip
            ax.set_title(f"joint {j + 1}, z = {z:.2f} m", fontsize=9)
            ax.set_xlabel("x [m]")
            if c == 0:
                ax.set_ylabel("y [m]")
            fig.colorbar(im, ax=ax, label="f [Hz]")
    note = f"; joints {sparse} have a mode at < half the poses (not drawn)" if sparse else ""
    fig.suptitle(
        f"mode map ({mm.source}, {mm.positions.shape[0]} poses, {mm.interpolation}){note}",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)


def run_show(args: argparse.Namespace) -> int:
    from zts_fmu.mode_map import ModeMap, ModeMapError

    if not os.path.isfile(args.map):
        raise CliError(f"mode map {args.map!r} does not exist")
    if args.plot:
        check_out_file("--plot", args.plot, ".png")
    try:
        mm = ModeMap.load(args.map)
    except ModeMapError as exc:
        raise CliError(str(exc)) from None
    if args.plot:
        with replace_atomically(args.plot) as tmp:
            plot_map(mm, tmp)
        _log(f"wrote {args.plot}")
    if args.json:
        print(strict_json.dumps(mm.as_json()))
    else:
        _print_map(mm)
    return 0
