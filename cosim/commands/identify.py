"""`zts identify`: vibration frequency and damping per joint from a TCP trace (paper IV-A).

    zts identify TRACE.csv [--t-start S] [--json] [--plot PNG]
    zts identify --simulate [--plant linear|robot] [--poses N] [--noise M] [--seed S]
                 [--json] [--plot PNG]

A trace is a CSV file with a header naming the columns t [s], x, y, z [m] (the TCP
positions a laser tracker measures) and q1..q6 [rad], the joint positions at the start
(the first row; further rows may be empty). If the TCP moves by more than 1 cm, the pose
of the residual vibration is found by inverse kinematics of the reference robot at the
final position with the start orientation; the residual vibration starts at --t-start S
[s], or where the end of the move is estimated (see free_vibration_start).

--simulate measures moves of a plant (the Table I linear plant, or the 6-axis flexible
robot) at N poses with tracker noise M [m] and reports the mean mode per joint, its spread
over the poses, the band and, for the linear plant, the true modes.

--json prints one object: "modes" (a list of {"joint", "freq_hz", "zeta", "freq_std_hz"},
null values, "no_mode_found" and the "reason" where no mode was found: a joint whose eq. 13
velocity merely mirrors another's is "not identifiable" with "mirrors" naming that joint;
a fit that contradicts its FFT peak or has a damping above 0.3 is rejected), for a trace
"design" (the shaper for the modes that carry the TCP's vibration, weighted by amplitude,
``tcp_mode_design``), and with --simulate "truth" (linear plant) and "band_hz" [lo, hi].
--plot writes one PNG: the estimated joint velocities with the fitted free vibrations
(paper Fig. 7) and the histogram of the frequencies over the poses (paper Fig. 8).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

from cosim.commands.common import CliError, check_out_file, replace_atomically
from cosim.experiment.mode_survey import pose_for_vibration, read_trace
from cosim.output import strict_json
from cosim.output.figures.identify import identification_figure

if TYPE_CHECKING:

    from modelica_like_models.tracker import TrackerTrace
    from zts_fmu.modes.identification import IdentificationResult, Mode

__all__ = ["register", "run", "simulate"]

PLANTS = ("linear", "robot")
MAX_POSES = 1000  # each pose simulates a move: keep a run within minutes
# --simulate's options and their defaults; None on the parser tells "not given" apart.
SIMULATE_DEFAULTS = {"plant": "linear", "poses": 10, "noise": 5e-5, "seed": 0}


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "identify",
        help="identify vibration modes per joint from a TCP trace (or simulate one)",
        description="Frequency and damping per joint from a measured TCP position trace "
        "(paper eq. 13-16), or from simulated tracker measurements over many poses.",
    )
    p.add_argument("trace", nargs="?", metavar="TRACE.csv", help="columns t, x, y, z, q1..q6")
    p.add_argument("--simulate", action="store_true", help="simulate tracker measurements")
    p.add_argument("--plant", choices=PLANTS, default=None, help="simulated plant (linear)")
    p.add_argument("--poses", type=int, default=None, metavar="N", help="poses to simulate (10)")
    p.add_argument(
        "--noise", type=float, default=None, metavar="M", help="tracker noise std [m] (5e-5)"
    )
    p.add_argument("--seed", type=int, default=None, metavar="S", help="random seed (0)")
    p.add_argument(
        "--t-start",
        type=float,
        metavar="S",
        help="start of the residual vibration in TRACE.csv [s] (default: estimated)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plot", metavar="PNG", help="write Fig. 7 and Fig. 8 to this PNG file")
    p.set_defaults(func=run)


def _truth_linear():
    from modelica_like_models.axis import TABLE_I_FREQ_HZ, TABLE_I_ZETA

    return [
        {"joint": j + 1, "freq_hz": f, "zeta": z, "freq_std_hz": 0.0}
        for j, (f, z) in enumerate(zip(TABLE_I_FREQ_HZ, TABLE_I_ZETA, strict=True))
    ]


def simulate(
    plant: str,
    poses: int,
    noise_m: float,
    seed: int,
    progress: Callable[[str], object] | None = None,
) -> tuple[list[list[Mode]], tuple[list[TrackerTrace], list[IdentificationResult]] | None]:
    """Identify modes over ``poses`` simulated measurements.

    Returns
    -------
    (per_pose, first) : a list of per-pose Mode lists (joints 1..6) and the first pose's
    IdentificationResults (for the Fig. 7 plot)
    """
    import numpy as np

    from modelica_like_models.tracker import (
        linear_plant_traces,
        random_robot_move,
        robot_trace,
    )
    from zts_fmu.modes.identification import identify_modes

    rng = np.random.default_rng(seed)
    per_pose, first = [], None
    if plant == "linear":
        from modelica_like_models.axis import table_one_plant

        model = table_one_plant()
    else:
        from modelica_like_models.flexible_robot import FlexibleJointRobot
        from modelica_like_models.robot import build_model
        from zts_fmu.motion.kinematics import Kinematics

        robot_model = build_model()
        robot = FlexibleJointRobot(1e-3, model=robot_model)
        kin = Kinematics(robot_model, "tcp")
    for k in range(poses):
        if plant == "linear":
            traces = linear_plant_traces(model, noise_m=noise_m, rng=rng)
        else:
            start, end = random_robot_move(rng)
            traces = [
                robot_trace(start, end, noise_m=noise_m, rng=rng, robot=robot, kinematics=kin)
            ]
        results = [
            identify_modes(tr.t, tr.p, tr.q, tr.jacobian, t_start=tr.t_move_end) for tr in traces
        ]
        modes = []
        for tr, res in zip(traces, results, strict=True):
            for j, m in zip(tr.joints, res.modes, strict=True):
                modes.append(m if m.joint == j else _renumber(m, j))
        per_pose.append(modes)
        if first is None:
            first = (traces, results)
        if progress:
            found = sum(m.found for m in modes)
            progress(f"pose {k + 1}/{poses}: {found} of {len(modes)} joints with a mode")
    return per_pose, first


def _renumber(mode, joint):
    from dataclasses import replace

    return replace(mode, joint=joint)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from zts_fmu.errors import ZtsError
    from zts_fmu.modes.identification import identify_modes, mode_spread, tcp_mode_design

    if args.simulate and args.trace:
        raise CliError("give either TRACE.csv or --simulate, not both")
    if not args.simulate and not args.trace:
        raise CliError("give a TRACE.csv to identify, or --simulate")
    if not args.simulate:
        given = [k for k in SIMULATE_DEFAULTS if getattr(args, k) is not None]
        if given:
            raise CliError(f"--{given[0]} applies to --simulate, not to a TRACE.csv")
    for key, default in SIMULATE_DEFAULTS.items():
        if getattr(args, key) is None:
            setattr(args, key, default)
    if not 1 <= args.poses <= MAX_POSES:
        raise CliError(f"--poses must be in 1..{MAX_POSES}, got {args.poses}")
    if args.seed < 0:
        raise CliError(f"--seed must be >= 0, got {args.seed}")
    if args.simulate and args.t_start is not None:
        raise CliError("--t-start applies to a TRACE.csv; --simulate knows its move's end")
    if not (math.isfinite(args.noise) and args.noise >= 0):
        raise CliError(f"--noise must be finite and >= 0 m, got {args.noise}")
    if args.plot:
        check_out_file("--plot", args.plot, ".png")

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    if args.simulate:
        per_pose, first = simulate(args.plant, args.poses, args.noise, args.seed, progress=log)
        assert first is not None  # --poses >= 1
        traces, results = first
        spread = mode_spread(per_pose)
        out = {
            "plant": args.plant,
            "poses": args.poses,
            "noise_m": args.noise,
            "seed": args.seed,
            "modes": [
                {k: m[k] for k in ("joint", "freq_hz", "zeta", "freq_std_hz")}
                | ({"no_mode_found": True} if m.get("no_mode_found") else {})
                | {"poses_found": m["poses_found"]}
                for m in spread["modes"]
            ],
            "band_hz": spread["band_hz"],
            "pose_mean_hz": spread["pose_mean_hz"],
        }
        if args.plant == "linear":
            out["truth"] = _truth_linear()
        else:
            from modelica_like_models.flexible_robot import (
                FlexibleJointRobot,
                linearized_modes,
            )

            lin = linearized_modes(FlexibleJointRobot(1e-3))
            out["linearized_modes_q0"] = [
                {"freq_hz": f, "zeta": z}
                for f, z in zip(lin["freq_hz"][:6], lin["zeta"][:6], strict=True)
            ]
        figure7 = [(tr.joints, res) for tr, res in zip(traces, results, strict=True)]
        title = f"{args.plant} plant, {args.poses} poses, noise {args.noise * 1e3:.3g} mm"
    else:
        t, p, q_start = read_trace(args.trace)
        kin, q = pose_for_vibration(t, p, q_start)
        res = identify_modes(t, p, q, kin, t_start=args.t_start)
        per_pose = [list(res.modes)]
        out = {
            "trace": args.trace,
            "samples": int(t.size),
            "t_start_s": res.t_start,
            "q_vibration": np.asarray(q).tolist(),
            "modes": [m.as_json() for m in res.modes],
        }
        try:  # the shaper for the modes that carry the TCP's vibration, by amplitude
            out["design"] = tcp_mode_design(res.modes, kin.jacobian(q)).to_dict()
        except ZtsError as exc:
            out["design"] = None
            out["design_error"] = str(exc)
        figure7 = [((1, 2, 3, 4, 5, 6), res)]
        title = f"trace {os.path.basename(args.trace)}"
    if args.plot:
        with replace_atomically(args.plot) as tmp:
            identification_figure(tmp, figure7, per_pose, title)
        out["plot"] = args.plot
        log(f"wrote {args.plot}")
    if args.json:
        print(strict_json.dumps(out))
    else:
        for m in out["modes"]:
            if m.get("freq_hz") is None:
                why = f" ({m['reason']})" if m.get("reason") else ""
                print(f"joint {m['joint']}: no mode found{why}")
            else:
                print(
                    f"joint {m['joint']}: {m['freq_hz']:.3f} Hz +- {m['freq_std_hz']:.3f}, "
                    f"zeta {m['zeta']:.3f}"
                )
        if out.get("band_hz"):
            print(f"band: {out['band_hz'][0]:.3f} .. {out['band_hz'][1]:.3f} Hz")
        if out.get("design"):
            d = out["design"]
            for g in d["groups"]:
                print(
                    f"design: joints {g['joints']} at {g['freq_hz']:.3f} Hz, zeta "
                    f"{g['zeta']:.3f}, {g['tcp_amplitude_m'] * 1e3:.3g} mm at the TCP: "
                    f"{g['kind']} (V <= {g['vtol']:.3g}, worst {g['worst_residual']:.3g})"
                )
            print(
                f"design: {d['shaper']['kind']}, {len(d['shaper']['times'])} impulses, "
                f"t_n = {d['shaper']['duration']:.4f} s"
            )
    return 0
