"""The linear Table I plant as a co-simulation FMU (FMI 2.0 or 3.0), and a driver for it.

The decoupled N-axis plant (``axis.table_one_plant``) is discretised exactly with a
zero-order hold at the step h (python-control ``sample_system``) and compiled into a
discrete linear FMU (``zts_fmu.fmu.lti``) whose inputs are the joint position setpoints
``j<i>_q_ref`` [rad] and velocity feedforwards ``j<i>_v_ff`` [rad/s], and whose outputs are
the link positions ``j<i>_q_link`` [rad], link velocities ``j<i>_qd_link`` [rad/s] and
motor positions ``j<i>_q_motor`` [rad, link units]. Its physical range (``PORT_BOUNDS``)
is compiled in: a deserialised state outside it is refused, naming the field.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import control as ct
    import numpy as np
    from numpy.typing import ArrayLike

    from modelica_like_models.axis import DecoupledPlant

__all__ = [
    "MODEL_IDENTIFIER",
    "PORT_KINDS",
    "PORT_BOUNDS",
    "port_unit",
    "port_description",
    "build_plant_fmu",
    "run_plant_fmu",
    "move_inputs",
]

MODEL_IDENTIFIER = "zts_plant"

# The plant's physical range, per port kind: two turns either way of the start pose, and
# 100 rad/s (ten times the reference robot's fastest joint). A deserialised FMU state
# that puts an input or, inputs held, an output outside it is refused (lti_model.c).
PORT_BOUNDS = {"q_ref": 4 * math.pi, "v_ff": 100.0, "q_link": 4 * math.pi,
               "qd_link": 100.0, "q_motor": 4 * math.pi}  # fmt: skip

# port suffix -> (unit, description of joint {i})
PORT_KINDS = {
    "q_ref": ("rad", "position setpoint of joint {i}"),
    "v_ff": ("rad/s", "velocity feedforward of joint {i} (0 without)"),
    "q_link": ("rad", "link position of joint {i}"),
    "qd_link": ("rad/s", "link velocity of joint {i}"),
    "q_motor": ("rad", "motor position of joint {i} through the gear (link units)"),
}


def _kind(name: str) -> tuple[str, str, str]:
    axis, _, kind = name.partition("_")
    if kind not in PORT_KINDS:
        raise ValueError(f"port {name!r}: not <axis>_<kind> with kind one of {list(PORT_KINDS)}")
    return axis, *PORT_KINDS[kind]


def port_unit(name: str) -> str:
    """The unit of a plant port, e.g. "rad/s" for ``j2_qd_link``."""
    return _kind(name)[1]


def port_description(name: str) -> str:
    """The text of a plant port, e.g. "link velocity of joint j2" for ``j2_qd_link``."""
    axis, _, text = _kind(name)
    return text.format(i=axis)


def build_plant_fmu(
    fmi_version: int = 2,
    out_dir: Path | str = ".",
    h: float = 1e-3,
    plant: DecoupledPlant | None = None,
    *,
    interface: str = "co-simulation",
) -> tuple[Path, ct.StateSpace, ct.StateSpace]:
    """Build the plant FMU; returns (path, continuous python-control system, ZOH system).

    Parameters
    ----------
    fmi_version : 2 or 3
    out_dir : output folder
    h : float > 0, step of the exact zero-order-hold discretisation [s] (Model Exchange:
        the default experiment's output interval)
    plant : a DecoupledPlant, default the Table I plant (``table_one_plant``)
    interface : "co-simulation" (the exact ZOH discretisation stepped inside the FMU) or
        "model-exchange" (the continuous system; the importer integrates it), the file
        ``zts_plant-fmi<v>.fmu`` or ``zts_plant_me-fmi<v>.fmu``
    """
    import control as ct

    from modelica_like_models.axis import table_one_plant
    from zts_fmu.fmu import build_fmu, build_lti_fmu, lti_me_spec

    if interface not in ("co-simulation", "model-exchange"):
        raise ValueError(f"interface {interface!r}: use 'co-simulation' or 'model-exchange'")
    sys_c = (plant or table_one_plant()).state_space()
    sys_d = ct.sample_system(sys_c, h, method="zoh")
    inputs, outputs = list(sys_c.input_labels), list(sys_c.output_labels)
    ports: dict[str, Any] = dict(
        input_names=inputs, output_names=outputs,
        input_units=[port_unit(n) for n in inputs],
        output_units=[port_unit(n) for n in outputs],
        input_descriptions=[port_description(n) for n in inputs],
        output_descriptions=[port_description(n) for n in outputs],
        input_bounds=[PORT_BOUNDS[n.partition("_")[2]] for n in inputs],
        output_bounds=[PORT_BOUNDS[n.partition("_")[2]] for n in outputs],
        stop_time=2.0,
    )  # fmt: skip
    if interface == "model-exchange":
        spec = lti_me_spec(
            sys_c.A, sys_c.B, sys_c.C, sys_c.D, output_interval=h,
            model_identifier=MODEL_IDENTIFIER + "_me",
            description="six-axis flexible-joint servo plant ringing at the paper's Table I "
            "modes, continuous (Model Exchange)", **ports,
        )  # fmt: skip
        return build_fmu(spec, fmi_version=fmi_version, out_dir=out_dir).path, sys_c, sys_d
    path = build_lti_fmu(
        sys_d.A,
        sys_d.B,
        sys_d.C,
        sys_d.D,
        step=h,
        input_names=inputs,
        output_names=outputs,
        input_units=[port_unit(n) for n in inputs],
        output_units=[port_unit(n) for n in outputs],
        input_descriptions=[port_description(n) for n in inputs],
        output_descriptions=[port_description(n) for n in outputs],
        input_bounds=[PORT_BOUNDS[n.partition("_")[2]] for n in inputs],
        output_bounds=[PORT_BOUNDS[n.partition("_")[2]] for n in outputs],
        fmi_version=fmi_version,
        out_dir=out_dir,
        model_identifier=MODEL_IDENTIFIER,
        description="six-axis flexible-joint servo plant ringing at the paper's Table I "
        "modes, exact zero-order-hold discretisation",
        stop_time=2.0,
    )
    return path, sys_c, sys_d


def move_inputs(n_steps: int, h: float, n_axes: int = 6) -> np.ndarray:
    """A test move: quintic setpoints (0.1 i rad on joint i over 0.5 s) with feedforward.

    Returns (n_steps, 2 n_axes): q_ref columns, then v_ff columns.
    """
    import numpy as np

    t = np.arange(n_steps) * h
    u = np.clip(t / 0.5, 0.0, 1.0)
    s = u**3 * (10 - 15 * u + 6 * u * u)
    sd = 30 * u**2 * (1 - u) ** 2 / 0.5
    amp = 0.1 * np.arange(1, n_axes + 1)
    return np.hstack([np.outer(s, amp), np.outer(sd, amp)])


def run_plant_fmu(
    path: str | os.PathLike[str],
    inputs: ArrayLike,
    h: float,
    *,
    timer: Callable[[], float] | None = None,
) -> np.ndarray | tuple[np.ndarray, float]:
    """Run an FMU through fmpy's FMU2Slave/FMU3Slave, the block contract's order.

    At t_n: set the inputs u_n, read the outputs y_n, doStep. Returns (n_steps, n_outputs).
    ``timer`` (a callable returning seconds), if given, makes the function return
    (outputs, seconds spent in the stepping loop) as well.
    """
    import ctypes
    import shutil

    import numpy as np
    from fmpy import extract, read_model_description

    md = read_model_description(str(path))
    unzip = extract(str(path))
    ins = [v for v in md.modelVariables if v.causality == "input"]
    outs = [v for v in md.modelVariables if v.causality == "output"]
    vr_in = [v.valueReference for v in ins]
    vr_out = [v.valueReference for v in outs]
    fmi3 = md.fmiVersion.startswith("3")
    inputs = np.ascontiguousarray(inputs, dtype=float)
    n_in, n_out = len(vr_in), len(vr_out)
    out = np.empty((inputs.shape[0], n_out))
    vr_in_c = (ctypes.c_uint32 * n_in)(*vr_in)
    vr_out_c = (ctypes.c_uint32 * n_out)(*vr_out)
    kwargs = dict(
        guid=md.guid,
        unzipDirectory=unzip,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="plant",
    )
    vp, sz, dbl = ctypes.c_void_p, ctypes.c_size_t, ctypes.c_double
    try:
        if fmi3:
            from fmpy.fmi3 import FMU3Slave

            fmu = FMU3Slave(**kwargs)
            fmu.instantiate()
            fmu.enterInitializationMode(startTime=0.0)
            fmu.exitInitializationMode()
        else:
            from fmpy.fmi2 import FMU2Slave

            fmu = FMU2Slave(**kwargs)
            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
        # The hot loop calls the FMU's C functions through fresh ctypes prototypes that take
        # plain addresses: fmpy's setReal/getReal build new ctypes arrays on every call, and
        # its status wrapper costs about a microsecond a call (statuses are checked below).
        lib = ctypes.CDLL(None, handle=fmu.dll._handle)
        inst = fmu.component
        if fmi3:
            set_f, get_f, do_f = lib.fmi3SetFloat64, lib.fmi3GetFloat64, lib.fmi3DoStep
            set_f.argtypes = get_f.argtypes = [vp, vp, sz, vp, sz]
            do_f.argtypes = [vp, dbl, dbl, ctypes.c_bool, vp, vp, vp, vp]
            flags = (ctypes.c_bool * 3)()
            last_t = ctypes.c_double()
            a_flags = ctypes.addressof(flags)
            extra = (a_flags, a_flags + 1, a_flags + 2, ctypes.addressof(last_t))
        else:
            set_f, get_f, do_f = lib.fmi2SetReal, lib.fmi2GetReal, lib.fmi2DoStep
            set_f.argtypes = get_f.argtypes = [vp, vp, sz, vp]
            do_f.argtypes = [vp, dbl, dbl, ctypes.c_int]
        for f in (set_f, get_f, do_f):
            f.restype = ctypes.c_int
        a_vin, a_vout = ctypes.addressof(vr_in_c), ctypes.addressof(vr_out_c)
        a_u, a_y = inputs.ctypes.data, out.ctypes.data
        su, sy = 8 * n_in, 8 * n_out
        status = 0
        start = timer() if timer else 0.0
        if fmi3:
            for n in range(inputs.shape[0]):
                status |= set_f(inst, a_vin, n_in, a_u + n * su, n_in)
                status |= get_f(inst, a_vout, n_out, a_y + n * sy, n_out)
                status |= do_f(inst, n * h, h, True, *extra)
        else:
            for n in range(inputs.shape[0]):
                status |= set_f(inst, a_vin, n_in, a_u + n * su)
                status |= get_f(inst, a_vout, n_out, a_y + n * sy)
                status |= do_f(inst, n * h, h, 1)
        elapsed = (timer() - start) if timer else 0.0
        if status > 1:  # OK = 0, Warning = 1; Discard/Error/Fatal above
            raise RuntimeError(f"the plant FMU returned status {status} while stepping")
        fmu.terminate()
        fmu.freeInstance()
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    return (out, elapsed) if timer else out
