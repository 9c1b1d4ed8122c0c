"""The discrete linear plant FMU's table (model: c/models/lti_model.c)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.checks import finite_positive
from zts_fmu.fmu.package import build_fmu
from zts_fmu.fmu.table import FmuBuildError, ModelSpec, Variable, check_identifier, format_number

__all__ = ["lti_spec", "lti_me_spec", "build_lti_fmu"]


def _c_array(name: str, values: np.ndarray) -> str:
    flat = [format_number(x, name) for x in np.asarray(values, dtype=float).ravel()] or ["0.0"]
    return f"const double {name}[{len(flat)}] = {{{', '.join(flat)}}};"


def _bounds(values, n: int, what: str) -> str:
    """Per-port largest magnitudes as C numbers (HUGE_VAL: no bound)."""
    vals = _per_port(values, n, what, lambda i: math.inf)
    out = []
    for i, v in enumerate(vals):
        v = math.inf if v is None else float(v)
        if not v > 0:  # nan or <= 0
            raise FmuBuildError(f"{what}[{i}] = {v!r}: a bound must be > 0 (inf: none)")
        out.append("HUGE_VAL" if math.isinf(v) else format_number(v, what))
    return ", ".join(out)


def _per_port(values, n: int, what: str, default) -> list:
    if values is None:
        return [default(i) for i in range(n)]
    values = list(values)
    if len(values) != n:
        raise FmuBuildError(f"{what}: {len(values)} given for {n} ports")
    return values


def lti_spec(
    Ad: ArrayLike, Bd: ArrayLike, Cd: ArrayLike, Dd: ArrayLike, *, step: float,
    input_names: Sequence[str], output_names: Sequence[str],
    model_identifier: str = "lti_plant", description: str = "discrete linear plant",
    x0: ArrayLike | None = None, stop_time: float = 1.0, model_name: str | None = None,
    input_units: Sequence[str | None] | None = None,
    output_units: Sequence[str | None] | None = None,
    input_descriptions: Sequence[str] | None = None,
    output_descriptions: Sequence[str] | None = None,
    input_bounds: Sequence[float | None] | None = None,
    output_bounds: Sequence[float | None] | None = None,
) -> ModelSpec:  # fmt: skip
    """The table of x[n+1] = Ad x + Bd u, y = Cd x + Dd u with constant matrices.

    Parameters
    ----------
    Ad : (nx, nx), Bd : (nx, nu), Cd : (ny, nx), Dd : (ny, nu) array-likes, finite
    step : float > 0, the sample time h of the discretisation [s]
    input_names, output_names : FMI names of the nu inputs and ny outputs (C identifiers)
    x0 : (nx,) initial state, default zeros (a parameter ``x0``, FMI 2 ``x0_1`` ..)
    input_units, output_units : a Modelica unit string (or None) per port
    input_descriptions, output_descriptions : a text per port (default: "input u[i]" and
        "output y[j] = Cd x + Dd u")
    input_bounds, output_bounds : per port the largest magnitude of the model's physical
        range (None or inf: none). A deserialised FMU state is refused when an input is
        outside it, or when its state, inputs held, would take an output outside it
        within the next LTI_CHECK_STEPS steps (c/models/lti_model.c).

    Raises
    ------
    FmuBuildError
        Shapes that do not fit, non-finite entries, bad or repeated names, no inputs or
        no outputs, a non-positive step, a unit that is not a Modelica unit string.
    """
    Ad = np.atleast_2d(np.asarray(Ad, dtype=float)) if np.size(Ad) else np.zeros((0, 0))
    nx = Ad.shape[0]
    nu, ny = len(input_names), len(output_names)
    if nu < 1 or ny < 1:
        raise FmuBuildError(
            f"the plant has {nu} inputs and {ny} outputs: it needs at least one of each"
        )
    Bd = np.asarray(Bd, dtype=float).reshape(nx, nu) if nx else np.zeros((0, nu))
    Cd = np.asarray(Cd, dtype=float).reshape(ny, nx) if nx else np.zeros((ny, 0))
    Dd = np.asarray(Dd, dtype=float)
    if Ad.shape != (nx, nx):
        raise FmuBuildError(f"Ad has shape {Ad.shape}: it must be square")
    if Dd.shape != (ny, nu):
        raise FmuBuildError(f"Dd has shape {Dd.shape}: it must be ({ny}, {nu}) for the names")
    for label, m in (("Ad", Ad), ("Bd", Bd), ("Cd", Cd), ("Dd", Dd)):
        if not np.all(np.isfinite(m)):
            raise FmuBuildError(f"{label} has a non-finite entry: {m.tolist()}")
    step = finite_positive(step, "step", FmuBuildError, "s")
    names = list(input_names) + list(output_names)
    for name in names:
        check_identifier(name, "port name")
    if len(set(names) | {"step_size", "x0", "time"}) != len(names) + 3:
        raise FmuBuildError(f"port names must be unique and not step_size, x0 or time: {names}")
    in_units = _per_port(input_units, nu, "input_units", lambda i: None)
    out_units = _per_port(output_units, ny, "output_units", lambda j: None)
    in_desc = _per_port(input_descriptions, nu, "input_descriptions",
                        lambda i: f"input u[{i}]")  # fmt: skip
    out_desc = _per_port(output_descriptions, ny, "output_descriptions",
                         lambda j: f"output y[{j}] = Cd x + Dd u")  # fmt: skip
    x0 = np.zeros(nx) if x0 is None else np.asarray(x0, dtype=float).reshape(nx)
    V = Variable
    variables = [
        V("step_size", "Float64", "parameter", "fixed",
          "sample time h of the discretisation, the fixed internal step", "step_size",
          start=(float(step),), unit="s"),
    ]  # fmt: skip
    if nx:
        variables.append(
            V("x0", "Float64", "parameter", "fixed", "initial state x[0] of the discretised "
              "plant", "x0", 0, count=nx, start=tuple(float(v) for v in x0))
        )  # fmt: skip
    for i, name in enumerate(input_names):
        variables.append(V(name, "Float64", "input", "discrete", in_desc[i], "u", i,
                           start=(0.0,), unit=in_units[i]))  # fmt: skip
    for j, name in enumerate(output_names):
        deps = tuple(input_names[i] for i in range(nu) if Dd[j, i] != 0.0)
        variables.append(V(name, "Float64", "output", "discrete", out_desc[j], "y", j,
                           depends_on=deps, unit=out_units[j]))  # fmt: skip
    extra_config = "\n".join(
        [
            f"#define LTI_NX {nx}",
            f"#define LTI_NU {nu}",
            f"#define LTI_NY {ny}",
            "extern const double LTI_AD[]; /* row major, nx x nx */",
            "extern const double LTI_BD[]; /* nx x nu */",
            "extern const double LTI_CD[]; /* ny x nx */",
            "extern const double LTI_DD[]; /* ny x nu */",
            "extern const double LTI_U_MAX[]; /* physical range |u_i| <= LTI_U_MAX[i] */",
            "extern const double LTI_Y_MAX[]; /* physical range |y_j| <= LTI_Y_MAX[j] */",
        ]
    )
    extra_definitions = "\n".join(
        ["#include <math.h> /* HUGE_VAL: no bound */", _c_array("LTI_AD", Ad),
         _c_array("LTI_BD", Bd), _c_array("LTI_CD", Cd), _c_array("LTI_DD", Dd),
         f"const double LTI_U_MAX[{nu}] = {{{_bounds(input_bounds, nu, 'input_bounds')}}};",
         f"const double LTI_Y_MAX[{ny}] = {{{_bounds(output_bounds, ny, 'output_bounds')}}};"]
    )  # fmt: skip
    return ModelSpec(
        model_identifier=model_identifier,
        model_name=model_name or model_identifier,
        description=description,
        variables=tuple(variables),
        model_source="lti_model.c",
        model_header="lti_model.h",
        step=float(step),
        stop_time=float(stop_time),
        extra_config=extra_config,
        extra_definitions=extra_definitions,
    )


def build_lti_fmu(
    Ad: ArrayLike, Bd: ArrayLike, Cd: ArrayLike, Dd: ArrayLike, *, step: float,
    input_names: Sequence[str], output_names: Sequence[str],
    fmi_version: int = 2, out_dir: Path | str = ".", model_identifier: str = "lti_plant",
    description: str = "discrete linear plant", x0: ArrayLike | None = None,
    stop_time: float = 1.0,
    input_units: Sequence[str | None] | None = None,
    output_units: Sequence[str | None] | None = None,
    input_descriptions: Sequence[str] | None = None,
    output_descriptions: Sequence[str] | None = None,
    input_bounds: Sequence[float | None] | None = None,
    output_bounds: Sequence[float | None] | None = None,
) -> Path:  # fmt: skip
    """Build a discrete linear plant FMU, x[n+1] = Ad x + Bd u, y = Cd x + Dd u.

    The matrices are compiled in as constants; the initial state is a parameter ``x0``.
    Outputs list the inputs they depend on directly (the non-zero columns of Dd), so a
    master orders the plant after its sources only where Dd needs it.

    Parameters
    ----------
    Ad, Bd, Cd, Dd : array-likes (nx, nx), (nx, nu), (ny, nx), (ny, nu); nx may be 0
    step : float > 0, sample time [s]
    input_names, output_names : FMI names of the inputs and outputs
    fmi_version : 2 or 3
    out_dir : output folder
    model_identifier : C identifier, also the FMU's file stem
    description : modelDescription text
    x0 : (nx,) initial state, default zeros
    stop_time : default experiment stop time [s]
    input_units, output_units, input_descriptions, output_descriptions : per port, as
        ``lti_spec``
    input_bounds, output_bounds : per port, the physical range, as ``lti_spec``

    Returns
    -------
    Path : the .fmu file

    Raises
    ------
    FmuBuildError, CCompilerError
    """
    spec = lti_spec(
        Ad, Bd, Cd, Dd, step=step, input_names=input_names, output_names=output_names,
        model_identifier=model_identifier, description=description, x0=x0,
        stop_time=stop_time, input_units=input_units, output_units=output_units,
        input_descriptions=input_descriptions, output_descriptions=output_descriptions,
        input_bounds=input_bounds, output_bounds=output_bounds,
    )  # fmt: skip
    return build_fmu(spec, fmi_version=fmi_version, out_dir=out_dir).path


def lti_me_spec(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, *,
    input_names: Sequence[str], output_names: Sequence[str],
    model_identifier: str = "lti_plant_me", description: str = "continuous linear plant",
    x0: ArrayLike | None = None, stop_time: float = 1.0, output_interval: float = 1e-3,
    input_units: Sequence[str | None] | None = None,
    output_units: Sequence[str | None] | None = None,
    input_descriptions: Sequence[str] | None = None,
    output_descriptions: Sequence[str] | None = None,
    input_bounds: Sequence[float | None] | None = None,
    output_bounds: Sequence[float | None] | None = None,
) -> ModelSpec:  # fmt: skip
    """The Model Exchange table of x' = A x + B u, y = C x + D u (model:
    c/models/lti_me_model.c): the importer integrates the states ``x`` (derivatives
    ``der_x``); the parameters and ports are those of ``lti_spec`` (no ``step_size``:
    ``output_interval`` is only the default experiment's step).

    Raises
    ------
    FmuBuildError
        As ``lti_spec``; also a plant without states.
    """
    # the port table, checks and C arrays of the discrete form, then the continuous parts
    base = lti_spec(
        A, B, C, D, step=output_interval, input_names=input_names, output_names=output_names,
        model_identifier=model_identifier, description=description, x0=x0,
        stop_time=stop_time, input_units=input_units, output_units=output_units,
        input_descriptions=input_descriptions, output_descriptions=output_descriptions,
        input_bounds=input_bounds, output_bounds=output_bounds,
    )  # fmt: skip
    nx = np.atleast_2d(np.asarray(A, dtype=float)).shape[0] if np.size(A) else 0
    if nx < 1:
        raise FmuBuildError("a Model Exchange plant needs at least one state")
    V = Variable
    variables = [v for v in base.variables if v.name != "step_size"] + [
        V("x", "Float64", "local", "continuous", "continuous state x of the plant", "xs", 0,
          count=nx),
        V("der_x", "Float64", "local", "continuous", "derivative dx/dt = A x + B u", "dxs", 0,
          count=nx, derivative="x"),
    ]  # fmt: skip
    config = base.extra_config.replace("LTI_AD", "LTI_A").replace("LTI_BD", "LTI_B")
    config = config.replace("LTI_CD", "LTI_C").replace("LTI_DD", "LTI_D")
    config += f"\n#define LTI_ME_STEP {format_number(output_interval, 'output_interval')}"
    defs = base.extra_definitions.replace("LTI_AD", "LTI_A").replace("LTI_BD", "LTI_B")
    defs = defs.replace("LTI_CD", "LTI_C").replace("LTI_DD", "LTI_D")
    return ModelSpec(
        model_identifier=model_identifier, model_name=base.model_name,
        description=description, variables=tuple(variables),
        model_source="lti_me_model.c", model_header="lti_me_model.h",
        step=float(output_interval), stop_time=float(stop_time), extra_config=config,
        extra_definitions=defs, interface="model-exchange",
    )  # fmt: skip
