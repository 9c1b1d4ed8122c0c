"""FMUs the co-simulation tests share: the paper's shaper, a one-axis plant, a gain, a ramp.

Built from the project's C sources with the machine's compiler (zts_fmu.fmu).
"""

from __future__ import annotations

import numpy as np
from support import PAPER_SI as SI

from modelica_like_models.axis import LinearPlantBlock, table_one_plant
from zts_fmu.fmu import build_lti_fmu, build_shaper_fmu

H = 1e-3  # step [s]
T = 1.0  # unshaped quintic move [s]
T_ACC = 0.2  # paper IV-C [s]
AXIS_MODE = ((4.5,), (0.05,), (649.96,))  # one axis ringing at 4.5 Hz, zeta 0.05, M_11(q0)


def axis_block(name: str = "plant") -> LinearPlantBlock:
    """The one-axis plant in Python (exact ZOH at H)."""
    return LinearPlantBlock(table_one_plant(*AXIS_MODE), H, name=name)


def build_test_fmus(out) -> dict:
    """Build every FMU into ``out`` (a pathlib.Path); returns name -> .fmu path."""
    axis = axis_block()
    d = {}
    for v in (2, 3):
        folder = out / str(v)
        d[f"shaper{v}"] = build_shaper_fmu(
            SI, fmi_version=v, out_dir=folder, step=H, t_acc=T_ACC, move_duration=T
        ).path
        d[f"plant{v}"] = build_lti_fmu(
            axis.Ad,
            axis.Bd,
            axis.C,
            np.zeros((3, 2)),
            step=H,
            input_names=["q_ref", "v_ff"],
            output_names=["q_link", "qd_link", "q_motor"],
            out_dir=folder,
            model_identifier="axis",
            fmi_version=v,
        )
    lti = {"step": H, "input_names": ["u"], "output_names": ["y"], "out_dir": out / "2"}
    # y = 2 u: no state, direct feedthrough
    d["gain2"] = build_lti_fmu(
        np.zeros((0, 0)),
        np.zeros((0, 1)),
        np.zeros((1, 0)),
        [[2.0]],
        model_identifier="gain",
        **lti,
    )
    # x_{n+1} = x_n + u, y = x: a discrete integrator (a ramp for u = 1)
    d["ramp2"] = build_lti_fmu([[1.0]], [[1.0]], [[1.0]], [[0.0]], model_identifier="ramp", **lti)
    return d
