"""`zts fmu build-plant`: the linear Table I plant as a co-simulation FMU (FMI 2.0 or 3.0).

    zts fmu build-plant [--fmi 2|3] [--out DIR] [--step H] [--interface cs|me] [--json]

The decoupled six-axis plant (``modelica_like_models.axis.table_one_plant``) is discretised
exactly with a zero-order hold at the step H and compiled into an FMU by
``modelica_like_models.plant_fmu`` (ports and units are listed there). After building,
the FMU is checked by fmpy's validation and run through fmpy against the Python block on
a test move; --json prints one object with the path, the variable names, the validation
problems and that largest deviation. ``--interface me`` builds the continuous plant as a
Model Exchange FMU instead (the check then runs it under the master's CVODE, rtol 1e-10).
"""

from __future__ import annotations

import argparse
import math
import sys

from cosim.commands.common import CliError, check_out_dir
from cosim.output import strict_json
from modelica_like_models.plant_fmu import (  # re-exported: callers import them from here
    MODEL_IDENTIFIER,
    build_plant_fmu,
    move_inputs,
    run_plant_fmu,
)

__all__ = ["register", "run", "build_plant_fmu", "run_plant_fmu", "move_inputs"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "build-plant",
        help="build the linear Table I plant as an FMU",
        description="Build the six-axis decoupled flexible-joint plant as a C co-simulation "
        "FMU (exact zero-order-hold discretisation), validate it with fmpy and compare it "
        "with the Python model.",
    )
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (2)")
    p.add_argument("--out", default=".", metavar="DIR", help="output folder (.)")
    p.add_argument("--step", type=float, default=1e-3, metavar="H", help="step [s] (1e-3)")
    p.add_argument("--interface", choices=("cs", "me"), default="cs",
                   help="co-simulation (exact ZOH discretisation, cs) or Model Exchange "
                   "(continuous, me)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def _me_outputs(path, inputs, h):
    """The ME plant FMU on the master, its inputs played back (cosim.engine.me_stepping)."""
    import numpy as np

    from cosim.engine.blocks import Playback
    from cosim.engine.fmu_block import FmuBlock
    from cosim.engine.master import Master
    from cosim.experiment.plants import ME_PLANT_RTOL

    with Master(h) as m:
        b = m.add(FmuBlock(path, "plant", relative_tolerance=ME_PLANT_RTOL))
        names = list(b.input_ports)
        m.add(Playback({k: inputs[:, i] for i, k in enumerate(names)}))
        for k in names:
            m.connect(f"playback.{k}", f"plant.{k}")
        outs = list(b.output_ports)
        m.record(*[f"plant.{k}" for k in outs])
        res = m.run(inputs.shape[0] - 1)
    if not res.ok:
        raise CliError(f"the Model Exchange plant failed: {res.error}")
    return np.column_stack([res[f"plant.{k}"][:, 0] for k in outs])


def _python_outputs(sys_c, inputs, h):
    import numpy as np

    from modelica_like_models.axis import LinearPlantBlock

    block = LinearPlantBlock(sys_c, h)
    block.reset()
    n = block.n_axes
    out = np.empty((inputs.shape[0], 3 * n))
    for k, row in enumerate(inputs):
        block.set_input("q_ref", row[:n])
        block.set_input("v_ff", row[n:])
        out[k, :n] = block.outputs["q_link"]
        out[k, n : 2 * n] = block.outputs["qd_link"]
        out[k, 2 * n :] = block.outputs["q_motor"]
        block.step(k, h)
    return out


def run(args: argparse.Namespace) -> int:
    import numpy as np
    from fmpy.validation import validate_fmu

    # the check runs the FMU for 2 s: 1e-5 s keeps that at 2e5 steps
    if not (math.isfinite(args.step) and 1e-5 <= args.step <= 0.1):
        raise CliError(f"--step must be in [1e-05, 0.1] s, got {args.step}")
    check_out_dir("--out", args.out)
    print(f"building the plant FMU (FMI {args.fmi}) in {args.out}", file=sys.stderr)
    me = args.interface == "me"
    path, sys_c, _ = build_plant_fmu(args.fmi, args.out, args.step,
                                     interface="model-exchange" if me else "co-simulation")
    problems = list(validate_fmu(str(path)))
    n_steps = int(round(2.0 / args.step))
    u = move_inputs(n_steps, args.step)
    y_fmu = _me_outputs(path, u, args.step) if me else run_plant_fmu(path, u, args.step)
    y_py = _python_outputs(sys_c, u, args.step)
    err = float(np.max(np.abs(y_fmu - y_py)))
    out = {
        "fmu": str(path),
        "fmi": args.fmi,
        "step": args.step,
        "model_identifier": MODEL_IDENTIFIER + ("_me" if me else ""),
        "interface": "model-exchange" if me else "co-simulation",
        "inputs": list(sys_c.input_labels),
        "outputs": list(sys_c.output_labels),
        "states": int(sys_c.nstates),
        "validation_problems": problems,
        "max_abs_error_vs_python": err,
        "compared_steps": n_steps,
    }
    if args.json:
        print(strict_json.dumps(out))
    else:
        print(f"{path}: {len(problems)} validation problems, max |FMU - Python| = {err:.3g}")
    return 0 if not problems else 1
