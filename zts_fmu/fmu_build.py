"""Build FMI 2.0 and 3.0 co-simulation FMUs from one variable table over the shared C glue.

One table of variables (``Variable``) per model generates the value-reference header
(``config.h``), the variable index (``config.c``) and both ``modelDescription.xml`` files,
so value references cannot drift apart (they are kept by hand in the Reference FMUs). The
sources are compiled with the machine's C compiler and the house flags into
``binaries/<platform>/``, and shipped in ``sources/`` (with ``buildDescription.xml`` for
FMI 3) so that an importer can rebuild them.

Models: the zero-time-delay shaper (``build_shaper_fmu``), a discrete linear plant
(``build_lti_fmu``) and a trivial pass-through with the shaper's ports
(``build_passthrough_fmu``, the benchmark's baseline), and a rest-to-rest planner
(``build_planner_fmu``: tau -> s(tau), ds/dtau) for the shaper's external-planner form.
"""

from __future__ import annotations

import hashlib
import math
import platform
import shutil
import sys
import tempfile
import uuid
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from zts_fmu.core import C_SOURCE_DIR, MAX_IMPULSES, CCompilerError, compile_shared
from zts_fmu.errors import ZtsError
from zts_fmu.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper

__all__ = [
    "FmuBuildError",
    "CCompilerError",
    "Field",
    "Variable",
    "ModelSpec",
    "BuiltFmu",
    "MAX_IMPULSES",
    "platform_folder",
    "shaper_spec",
    "lti_spec",
    "passthrough_spec",
    "planner_spec",
    "value_references",
    "render_config_h",
    "render_config_c",
    "render_model_description",
    "render_build_description",
    "build_fmu",
    "build_shaper_fmu",
    "build_lti_fmu",
    "build_passthrough_fmu",
    "build_planner_fmu",
]

GENERATION_TOOL = "zts fmu_build"
_TOKEN_NAMESPACE = uuid.UUID("6f6e8d6e-6b3a-4a5e-9a43-7a7473000001")
_FMI_HEADERS = {
    2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
}
_TYPES = {"Float64": ("Real", "ZV_FLOAT64"), "Int32": ("Integer", "ZV_INT32"),
          "Boolean": ("Boolean", "ZV_BOOLEAN")}  # fmt: skip
_CAUSALITY = {"parameter": "ZV_PARAMETER", "input": "ZV_INPUT", "output": "ZV_OUTPUT",
              "local": "ZV_LOCAL", "independent": "ZV_INDEPENDENT"}  # fmt: skip
_VARIABILITY = {"fixed": "ZV_FIXED", "tunable": "ZV_TUNABLE", "discrete": "ZV_DISCRETE",
                "continuous": "ZV_CONTINUOUS"}  # fmt: skip


class FmuBuildError(ZtsError, ValueError):
    """An FMU cannot be built from the given values (named in the message)."""


@dataclass(frozen=True)
class Field:
    """A member of the generated ``ModelVars`` struct.

    name : C identifier
    ctype : "double" or "int" (Booleans are stored as int)
    length : int >= 1
    array : bool, an array member even with length 1 (always true when length > 1)
    """

    name: str
    ctype: str
    length: int = 1
    array: bool = False

    @property
    def is_array(self) -> bool:
        return self.array or self.length > 1


@dataclass(frozen=True)
class Variable:
    """One FMI variable of the table.

    name : FMI name; an array (count > 1) is ``name`` in FMI 3 and ``name_1`` ..
        ``name_count`` in FMI 2
    type : "Float64", "Int32" or "Boolean"
    causality : "parameter", "input", "output" or "independent"
    variability : "fixed", "tunable", "discrete" or "continuous"
    description : text shown by importers; units in brackets
    field : ModelVars member holding it (None for the independent time)
    index : first element of ``field``
    count : number of elements
    start : tuple of count start values, or None (outputs: calculated)
    depends_on : outputs only: names of the inputs it depends on at the same time
        (direct feedthrough); () for state-only outputs
    """

    name: str
    type: str
    causality: str
    variability: str
    description: str
    field: str | None
    index: int = 0
    count: int = 1
    start: tuple | None = None
    depends_on: tuple[str, ...] = ()


@dataclass(frozen=True)
class ModelSpec:
    """Everything that makes one FMU model, FMI version aside.

    model_identifier : C identifier, the binary's name
    model_name, description : for the modelDescription
    fields : ModelVars members
    variables : the variable table (without time, which the builder adds)
    model_source, model_header : files in zts_fmu/c/models
    extra_sources : files in zts_fmu/c compiled and shipped with the model
    extra_config : C declarations placed in config.h before the model header
    extra_definitions : C definitions placed in config.c
    step : default step [s]; stop_time : default experiment stop [s]
    """

    model_identifier: str
    model_name: str
    description: str
    fields: tuple[Field, ...]
    variables: tuple[Variable, ...]
    model_source: str
    model_header: str
    step: float
    stop_time: float
    extra_sources: tuple[str, ...] = ()
    extra_config: str = ""
    extra_definitions: str = ""


@dataclass(frozen=True)
class BuiltFmu:
    """A built FMU: its path, FMI version, model identifier and variables with references."""

    path: Path
    fmi_version: int
    model_identifier: str
    variables: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict:
        """The JSON form ``zts fmu build --json`` prints."""
        return {
            "fmu": str(self.path),
            "fmi_version": str(self.fmi_version) + ".0",
            "model_identifier": self.model_identifier,
            "variables": self.variables,
        }


# ---- value formatting -------------------------------------------------------------------
def _num(x: float, what: str) -> str:
    x = float(x)
    if not math.isfinite(x):
        raise FmuBuildError(f"{what} = {x!r}: it must be finite")
    return repr(x)  # shortest text that reads back to the same double


def _xml_value(var: Variable, value) -> str:
    if var.type == "Boolean":
        return "true" if value else "false"
    if var.type == "Int32":
        return str(int(value))
    return _num(value, var.name)


def _c_value(var: Variable, value) -> str:
    if var.type == "Boolean":
        return "1" if value else "0"
    if var.type == "Int32":
        return str(int(value))
    return _num(value, var.name)


def _check_identifier(name: str, what: str) -> str:
    if not (name.isidentifier() and name.isascii()):
        raise FmuBuildError(f"{what} {name!r} is not a C identifier (letters, digits, _)")
    return name


# ---- the table --------------------------------------------------------------------------
def _time_variable() -> Variable:
    return Variable(
        "time", "Float64", "independent", "continuous", "simulation time t = t0 + n h [s]", None
    )


def value_references(spec: ModelSpec) -> list[tuple[Variable, int]]:
    """(variable, first value reference) for time (0) and the table in order.

    An array takes ``count`` consecutive references: FMI 2 uses them all (``A_1`` ..), FMI 3
    the first one for the whole array, so both descriptions share one numbering.
    """
    out = [(_time_variable(), 0)]
    vr = 1
    for var in spec.variables:
        out.append((var, vr))
        vr += var.count
    return out


def _fmi2_scalars(spec: ModelSpec) -> list[tuple[str, int, Variable, int]]:
    """FMI 2 scalar variables: (name, value reference, table variable, element)."""
    rows = []
    for var, vr in value_references(spec)[1:]:
        if var.count == 1:
            rows.append((var.name, vr, var, 0))
        else:
            rows += [(f"{var.name}_{e + 1}", vr + e, var, e) for e in range(var.count)]
    return rows


def _instantiation_token(spec: ModelSpec, fmi_version: int) -> str:
    h = hashlib.sha256()
    h.update(repr((fmi_version, spec)).encode())
    for name in (spec.model_source, spec.model_header, *spec.extra_sources):
        h.update(_source_path(name).read_bytes())
    return "{" + str(uuid.uuid5(_TOKEN_NAMESPACE, h.hexdigest())) + "}"


def _source_path(name: str) -> Path:
    for base in (C_SOURCE_DIR / "models", C_SOURCE_DIR):
        if (base / name).exists():
            return base / name
    raise FmuBuildError(f"C source {name!r} not found in the zts_fmu/c folder")


# ---- renderers --------------------------------------------------------------------------
def render_config_h(spec: ModelSpec, token: str) -> str:
    """The generated header: model identity, ModelVars, value references, table access."""
    refs = value_references(spec)
    max_vr = max(vr + var.count - 1 for var, vr in refs)
    lines = [
        f"/* {spec.model_identifier}: generated by zts_fmu.fmu_build from the variable table;",
        " * do not edit (value references here and in modelDescription.xml match by build). */",
        "#ifndef CONFIG_H",
        "#define CONFIG_H",
        "",
        f"#define MODEL_IDENTIFIER {spec.model_identifier}",
        f'#define INSTANTIATION_TOKEN "{token}"',
        "",
    ]
    if spec.extra_config:
        lines += [spec.extra_config.rstrip(), ""]
    lines += [f'#include "{spec.model_header}"', "", "typedef struct {"]
    for f in spec.fields:
        suffix = f"[{f.length}]" if f.is_array else ""
        lines.append(f"    {f.ctype} {f.name}{suffix};")
    lines += ["} ModelVars;", "", "enum ValueReference {"]
    for var, vr in refs:
        note = f" /* {var.name}_1 .. {var.name}_{var.count} in FMI 2 */" if var.count > 1 else ""
        lines.append(f"    vr_{var.name} = {vr},{note}")
    lines += [
        "};",
        "",
        f"#define N_VARIABLES {len(refs)}",
        f"#define MAX_VR {max_vr}",
        "",
        "extern const zv_info VARIABLES[N_VARIABLES];",
        "extern const int VR_INDEX[MAX_VR + 1]; /* value reference -> VARIABLES index, or -1 */",
        "void set_start_values(ModelVars *v);",
        "",
        "#endif /* CONFIG_H */",
        "",
    ]
    return "\n".join(lines)


def render_config_c(spec: ModelSpec) -> str:
    """The generated table: VARIABLES, VR_INDEX and the start values."""
    refs = value_references(spec)
    fields = {f.name: f for f in spec.fields}
    max_vr = max(vr + var.count - 1 for var, vr in refs)
    index = [-1] * (max_vr + 1)
    rows = []
    starts = []
    for k, (var, vr) in enumerate(refs):
        for e in range(var.count):
            index[vr + e] = k
        if var.field is None:
            offset = "0"
        else:
            f = fields[var.field]
            if var.index + var.count > f.length:
                raise FmuBuildError(f"variable {var.name} overruns field {f.name}")
            size = "sizeof(double)" if f.ctype == "double" else "sizeof(int)"
            offset = f"offsetof(ModelVars, {f.name}) + {var.index} * {size}"
        rows.append(
            f'    {{"{var.name}", {vr}, {_TYPES[var.type][1]}, {_CAUSALITY[var.causality]}, '
            f"{_VARIABILITY[var.variability]}, {offset}, {var.count}}},"
        )
        if var.start is not None and var.field is not None:
            f = fields[var.field]
            for e, value in enumerate(var.start):
                target = f"v->{f.name}[{var.index + e}]" if f.is_array else f"v->{f.name}"
                starts.append(f"    {target} = {_c_value(var, value)};")
    idx = ", ".join(str(i) for i in index)
    lines = [
        f"/* {spec.model_identifier}: generated by zts_fmu.fmu_build; do not edit. */",
        "#include <stddef.h>",
        "",
        '#include "fmu_model.h"',
        "",
        "const zv_info VARIABLES[N_VARIABLES] = {",
        *rows,
        "};",
        "",
        f"const int VR_INDEX[MAX_VR + 1] = {{{idx}}};",
        "",
        "void set_start_values(ModelVars *v)",
        "{",
        *starts,
        "}",
        "",
    ]
    if spec.extra_definitions:
        lines += [spec.extra_definitions.rstrip(), ""]
    return "\n".join(lines)


def _attr(**kw) -> str:
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in kw.items() if v is not None)


def _log_categories() -> list[str]:
    return [
        "  <LogCategories>",
        '    <Category name="logEvents" description="initialisation and other events"/>',
        '    <Category name="logStatusWarning" description="warnings: corrected inputs"/>',
        '    <Category name="logStatusError" description="errors: bad values, bad calls"/>',
        "  </LogCategories>",
    ]


def render_model_description(
    spec: ModelSpec, fmi_version: int, token: str, source_files: Sequence[str]
) -> str:
    """modelDescription.xml for FMI 2.0 or 3.0 co-simulation from the table."""
    if fmi_version not in (2, 3):
        raise FmuBuildError(f"fmi_version = {fmi_version!r}: it must be 2 or 3")
    head = '<?xml version="1.0" encoding="UTF-8"?>'
    experiment = (
        f'  <DefaultExperiment startTime="0.0" stopTime="{_num(spec.stop_time, "stop_time")}"'
        f' stepSize="{_num(spec.step, "step")}"/>'
    )
    if fmi_version == 2:
        return _render_fmi2(spec, token, source_files, head, experiment)
    return _render_fmi3(spec, token, head, experiment)


def _render_fmi2(spec, token, source_files, head, experiment) -> str:
    lines = [
        head,
        "<fmiModelDescription"
        + _attr(
            fmiVersion="2.0",
            modelName=spec.model_name,
            guid=token,
            description=spec.description,
            generationTool=GENERATION_TOOL,
            variableNamingConvention="flat",
            numberOfEventIndicators=0,
        )
        + ">",
        "  <CoSimulation"
        + _attr(
            modelIdentifier=spec.model_identifier,
            canHandleVariableCommunicationStepSize="true",
            canInterpolateInputs="false",
            maxOutputDerivativeOrder=0,
            canGetAndSetFMUstate="true",
            canSerializeFMUstate="true",
            providesDirectionalDerivative="false",
        )
        + ">",
        "    <SourceFiles>",
        *[f"      <File{_attr(name=n)}/>" for n in source_files if n.endswith(".c")],
        "    </SourceFiles>",
        "  </CoSimulation>",
        *_log_categories(),
        experiment,
        "  <ModelVariables>",
    ]
    scalars = _fmi2_scalars(spec)
    index_of: dict[str, list[int]] = {}
    for i, (name, vr, var, e) in enumerate(scalars, start=1):
        index_of.setdefault(var.name, []).append(i)
        desc = var.description if var.count == 1 else f"{var.description} (element {e + 1})"
        initial = "calculated" if var.causality == "output" else None
        lines.append(
            "    <ScalarVariable"
            + _attr(
                name=name,
                valueReference=vr,
                description=desc,
                causality=var.causality,
                variability=var.variability,
                initial=initial,
            )
            + ">"
        )
        tag = _TYPES[var.type][0]
        start = "" if var.start is None else _attr(start=_xml_value(var, var.start[e]))
        lines.append(f"      <{tag}{start}/>")
        lines.append("    </ScalarVariable>")
    lines += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    outputs = [(i, var) for i, (_, _, var, _) in enumerate(scalars, 1) if var.causality == "output"]
    for i, var in outputs:
        deps = sorted(j for name in var.depends_on for j in index_of[name])
        lines.append(f"      <Unknown{_attr(index=i, dependencies=' '.join(map(str, deps)))}/>")
    lines += ["    </Outputs>", "    <InitialUnknowns>"]
    for i, _ in outputs:
        lines.append(f"      <Unknown{_attr(index=i)}/>")
    lines += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def _render_fmi3(spec, token, head, experiment) -> str:
    lines = [
        head,
        "<fmiModelDescription"
        + _attr(
            fmiVersion="3.0",
            modelName=spec.model_name,
            instantiationToken=token,
            description=spec.description,
            generationTool=GENERATION_TOOL,
            variableNamingConvention="flat",
        )
        + ">",
        "  <CoSimulation"
        + _attr(
            modelIdentifier=spec.model_identifier,
            canGetAndSetFMUState="true",
            canSerializeFMUState="true",
            canHandleVariableCommunicationStepSize="true",
            fixedInternalStepSize=_num(spec.step, "step"),
            maxOutputDerivativeOrder=0,
            hasEventMode="false",
        )
        + "/>",
        *_log_categories(),
        experiment,
        "  <ModelVariables>",
    ]
    refs = value_references(spec)
    vr_of = {var.name: vr for var, vr in refs}
    for var, vr in refs:
        initial = "calculated" if var.causality == "output" else None
        start = None
        if var.start is not None:
            start = " ".join(_xml_value(var, x) for x in var.start)
        attrs = _attr(
            name=var.name,
            valueReference=vr,
            description=var.description,
            causality=var.causality,
            variability=var.variability,
            initial=initial,
            start=start,
        )
        if var.count > 1:
            lines += [
                f"    <{var.type}{attrs}>",
                f'      <Dimension start="{var.count}"/>',
                f"    </{var.type}>",
            ]
        else:
            lines.append(f"    <{var.type}{attrs}/>")
    lines += ["  </ModelVariables>", "  <ModelStructure>"]
    outs = [(var, vr) for var, vr in refs if var.causality == "output"]
    for var, vr in outs:
        deps = " ".join(str(vr_of[n]) for n in var.depends_on)
        lines.append(f"    <Output{_attr(valueReference=vr, dependencies=deps)}/>")
    for _, vr in outs:
        lines.append(f"    <InitialUnknown{_attr(valueReference=vr)}/>")
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def render_build_description(spec: ModelSpec, source_files: Sequence[str]) -> str:
    """sources/buildDescription.xml (FMI 3): how an importer rebuilds the binary."""
    files = [f"      <SourceFile{_attr(name=n)}/>" for n in source_files if n.endswith(".c")]
    return "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            '<fmiBuildDescription fmiVersion="3.0">',
            f"  <BuildConfiguration{_attr(modelIdentifier=spec.model_identifier)}>",
            '    <SourceFileSet language="C99" compilerOptions="-std=c99">',
            *files,
            '      <IncludeDirectory name="."/>',
            "    </SourceFileSet>",
            "  </BuildConfiguration>",
            "</fmiBuildDescription>",
            "",
        ]
    )


# ---- building ---------------------------------------------------------------------------
def platform_folder(fmi_version: int) -> tuple[str, str]:
    """(binaries sub-folder, shared-library suffix) of this machine for an FMI version.

    Raises
    ------
    FmuBuildError
        An operating system or architecture the builder does not know.
    """
    machine = platform.machine().lower()
    arch = {"x86_64": "x86_64", "amd64": "x86_64", "aarch64": "aarch64", "arm64": "aarch64"}
    if machine not in arch:
        raise FmuBuildError(f"machine architecture {machine!r} is not supported by the builder")
    if sys.platform.startswith("linux"):
        system, suffix, fmi2 = "linux", ".so", "linux64"
    elif sys.platform == "darwin":
        system, suffix, fmi2 = "darwin", ".dylib", "darwin64"
    else:
        raise FmuBuildError(
            f"platform {sys.platform!r}: the builder compiles with cc on Linux and macOS only"
        )
    return (fmi2 if fmi_version == 2 else f"{arch[machine]}-{system}"), suffix


def build_fmu(spec: ModelSpec, *, fmi_version: int, out_dir: Path | str) -> BuiltFmu:
    """Generate, compile and zip one FMU.

    Parameters
    ----------
    spec : ModelSpec, the model and its variable table
    fmi_version : 2 or 3
    out_dir : folder for ``<model_identifier>-fmi<version>.fmu`` (created if missing)

    Returns
    -------
    BuiltFmu

    Raises
    ------
    FmuBuildError
        A bad identifier, version or value.
    CCompilerError
        No C compiler (the message says what to install) or a compile error.
    """
    if fmi_version not in (2, 3):
        raise FmuBuildError(f"fmi_version = {fmi_version!r}: it must be 2 or 3")
    _check_identifier(spec.model_identifier, "model_identifier")
    plat, suffix = platform_folder(fmi_version)
    token = _instantiation_token(spec, fmi_version)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu_path = out_dir / f"{spec.model_identifier}-fmi{fmi_version}.fmu"
    glue = f"fmi{fmi_version}_glue.c"
    with tempfile.TemporaryDirectory(prefix="zts-fmu-") as tmp:
        stage = Path(tmp)
        src = stage / "sources"
        src.mkdir()
        names = [glue, "config.c", spec.model_source, *spec.extra_sources]
        for name in (glue, "fmu_model.h", "fmu_state.h", spec.model_source, spec.model_header,
                     *spec.extra_sources):  # fmt: skip
            shutil.copy2(_source_path(name), src / name)
        for name in _FMI_HEADERS[fmi_version]:
            shutil.copy2(C_SOURCE_DIR / "fmi" / name, src / name)
        shutil.copy2(C_SOURCE_DIR / "fmi" / "LICENSE.txt", src / "LICENSE-FMI-headers.txt")
        (src / "config.h").write_text(render_config_h(spec, token))
        (src / "config.c").write_text(render_config_c(spec))
        c_files = [n for n in names if n.endswith(".c")]
        if fmi_version == 3:
            (src / "buildDescription.xml").write_text(render_build_description(spec, c_files))
        lib = stage / "binaries" / plat / f"{spec.model_identifier}{suffix}"
        # -fvisibility=hidden: only the FMI functions are exported, so two FMUs (or the
        # ctypes core) in one process never bind to each other's internal symbols.
        compile_shared(
            [src / n for n in c_files],
            lib,
            include_dirs=[src],
            extra_flags=("-fvisibility=hidden",),
        )
        (stage / "modelDescription.xml").write_text(
            render_model_description(spec, fmi_version, token, c_files)
        )
        tmp_fmu = fmu_path.with_suffix(".fmu.part")
        with zipfile.ZipFile(tmp_fmu, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(stage.rglob("*")):
                if path.is_file():
                    zf.write(path, path.relative_to(stage).as_posix())
        tmp_fmu.replace(fmu_path)
    variables = [
        {"name": var.name, "causality": var.causality, "value_reference": vr}
        for var, vr in value_references(spec)
        if fmi_version == 3 or var.causality != "independent"
    ]
    if fmi_version == 2:
        variables = [
            {"name": name, "causality": var.causality, "value_reference": vr}
            for name, vr, var, _ in _fmi2_scalars(spec)
        ]
    return BuiltFmu(fmu_path, fmi_version, spec.model_identifier, variables)


# ---- the shaper -------------------------------------------------------------------------
_PROFILE_CODES = {"external": 0, "quintic": 1, "trapezoid": 2, 0: 0, 1: 1, 2: 2}

_SHAPER_FIELDS = (
    Field("step_size", "double"),
    Field("t_acc", "double"),
    Field("move_duration", "double"),
    Field("ramp_fraction", "double"),
    Field("profile", "int"),
    Field("n_impulses", "int"),
    Field("A", "double", MAX_IMPULSES),
    Field("t", "double", MAX_IMPULSES),
    Field("start", "int"),
    Field("s_planner", "double"),
    Field("s_dot_planner", "double"),
    Field("s", "double"),
    Field("s_dot", "double"),
    Field("s_ddot", "double"),
    Field("tau_request", "double"),
    Field("done", "int"),
    Field("planner_latency", "int"),
)

_START_TEXT = (
    "a move starts where start is true and was false at the previous communication point; "
    "before the first step it counts as false, so true (the default) starts the move at "
    "t = 0 and false waits for a later rising edge; an edge while a move is running is "
    "ignored with a warning, one after it ended starts the next move"
)


def shaper_spec(
    shaper: Shaper | None = None,
    *,
    step: float = 1e-3,
    t_acc: float = 0.2,
    move_duration: float = 1.0,
    profile: str | int = "quintic",
    ramp_fraction: float = 0.25,
    planner_latency: int = 0,
    model_identifier: str = "ztd_shaper",
) -> ModelSpec:
    """The shaper FMU's table with the given values as start values.

    Parameters
    ----------
    shaper : Shaper, default the seed paper's SI shaper (section IV-B)
    step : float > 0, fixed step h [s]
    t_acc : float [s], t_n < t_acc < move_duration (paper eq. 11)
    move_duration : float > 0, T of the unshaped move [s]
    profile : "quintic", "trapezoid" or "external" (or 1, 2, 0)
    ramp_fraction : float in (0, 0.5], trapezoid ramp time over T
    planner_latency : int >= 0, external planner: steps from a tau_request to its answer
        (0 under a Gauss-Seidel master, 1 under a Jacobi importer such as libcosim)
    model_identifier : C identifier

    Raises
    ------
    FmuBuildError
        A profile name that is not known, or more than MAX_IMPULSES impulses. The rest is
        checked where it is used, at initialisation of the FMU, so an FMU with other start
        values can still be built and then configured by the importer.
    """
    if shaper is None:
        shaper = Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, name="si")
    if profile not in _PROFILE_CODES:
        raise FmuBuildError(f"profile = {profile!r}: it must be external, quintic or trapezoid")
    n = shaper.n
    if n > MAX_IMPULSES:
        raise FmuBuildError(
            f"shaper has {n} impulses: the FMU holds at most {MAX_IMPULSES} (ZTD_MAX_IMPULSES)"
        )
    pad = MAX_IMPULSES - n
    amps = tuple(float(a) for a in shaper.amplitudes) + (0.0,) * pad
    times = tuple(float(t) for t in shaper.times) + (0.0,) * pad
    ins = ("start", "s_planner", "s_dot_planner")
    V = Variable
    variables = (
        V("step_size", "Float64", "parameter", "fixed",
          "fixed step h [s] (> 0); doStep takes whole multiples of it", "step_size",
          start=(step,)),
        V("t_acc", "Float64", "parameter", "fixed",
          "time saved by the compression k = (T - t_acc) / T, t_n < t_acc < move_duration [s]"
          " (paper eq. 11)", "t_acc", start=(t_acc,)),
        V("move_duration", "Float64", "parameter", "fixed",
          "duration T of the unshaped move, built-in profile or external planner [s]",
          "move_duration", start=(move_duration,)),
        V("ramp_fraction", "Float64", "parameter", "fixed",
          "trapezoid ramp time over T, in (0, 0.5]", "ramp_fraction", start=(ramp_fraction,)),
        V("profile", "Int32", "parameter", "fixed",
          "0 = external planner (streaming rule), 1 = quintic, 2 = trapezoid (exact rule)",
          "profile", start=(_PROFILE_CODES[profile],)),
        V("n_impulses", "Int32", "parameter", "fixed",
          f"number of impulses used, 1..{MAX_IMPULSES}", "n_impulses", start=(n,)),
        V("A", "Float64", "parameter", "fixed",
          "impulse amplitudes, the first n_impulses sum to 1 (paper eq. 3)", "A",
          count=MAX_IMPULSES, start=amps),
        V("t", "Float64", "parameter", "fixed",
          "impulse times [s], t_1 = 0, strictly increasing over the first n_impulses", "t",
          count=MAX_IMPULSES, start=times),
        V("start", "Boolean", "input", "discrete", _START_TEXT, "start", start=(True,)),
        V("s_planner", "Float64", "input", "discrete",
          "external planner: s at tau_request [1] (ignored by the built-in profiles)",
          "s_planner", start=(0.0,)),
        V("s_dot_planner", "Float64", "input", "discrete",
          "external planner: ds/dtau at tau_request [1/s]", "s_dot_planner", start=(0.0,)),
        V("s", "Float64", "output", "discrete",
          "shaped normalised arc length S (paper eq. 12) [1]", "s", depends_on=ins),
        V("s_dot", "Float64", "output", "discrete", "dS/dt [1/s]", "s_dot", depends_on=ins),
        V("s_ddot", "Float64", "output", "discrete", "d2S/dt2 [1/s^2]", "s_ddot",
          depends_on=ins),
        V("tau_request", "Float64", "output", "discrete",
          "external planner: planner time whose s and ds/dtau the FMU consumes at this "
          "communication point, tau_m = m h / k clamped to T [s]", "tau_request"),
        V("done", "Boolean", "output", "discrete",
          "true once the started move has ended (S = 1 for the built-in profiles)", "done",
          depends_on=ins),
        # last in the table so that the older variables keep their value references
        V("planner_latency", "Int32", "parameter", "fixed",
          "external planner: steps from a tau_request to its answer (0: the same "
          "communication point, Gauss-Seidel; 1: a Jacobi importer); tau_request announces "
          "tau_{n+L} [steps]", "planner_latency", start=(int(planner_latency),)),
    )  # fmt: skip
    return ModelSpec(
        model_identifier=model_identifier,
        model_name="ZeroTimeDelayShaper",
        description=(
            "Zero-time-delay input shaper of the normalised arc length (Zhao, Chen, Tang, "
            "Tomizuka): compression by k = (T - t_acc)/T, then an impulse shaper; fixed step"
        ),
        fields=_SHAPER_FIELDS,
        variables=variables,
        model_source="shaper_model.c",
        model_header="shaper_model.h",
        extra_sources=("ztd_core.c", "ztd_core.h"),
        step=float(step),
        stop_time=float(move_duration) + 0.5,
    )


def build_shaper_fmu(
    shaper: Shaper | None = None,
    *,
    fmi_version: int = 2,
    out_dir: Path | str = ".",
    step: float = 1e-3,
    t_acc: float = 0.2,
    move_duration: float = 1.0,
    profile: str | int = "quintic",
    ramp_fraction: float = 0.25,
    planner_latency: int = 0,
    model_identifier: str = "ztd_shaper",
) -> BuiltFmu:
    """Build the zero-time-delay shaper FMU (arguments as ``shaper_spec``, plus the version
    2 or 3 and the output folder)."""
    spec = shaper_spec(
        shaper,
        step=step,
        t_acc=t_acc,
        move_duration=move_duration,
        profile=profile,
        ramp_fraction=ramp_fraction,
        planner_latency=planner_latency,
        model_identifier=model_identifier,
    )
    return build_fmu(spec, fmi_version=fmi_version, out_dir=out_dir)


# ---- the rest-to-rest planner -----------------------------------------------------------
def planner_spec(
    *,
    step: float = 1e-3,
    move_duration: float = 1.0,
    profile: str | int = "quintic",
    ramp_fraction: float = 0.25,
    model_identifier: str = "ztd_planner",
) -> ModelSpec:
    """The planner FMU's table: input tau, outputs s(tau) and ds/dtau (direct feedthrough).

    Parameters
    ----------
    step : float > 0, fixed step h [s]
    move_duration : float > 0, T of the move [s]
    profile : "quintic" or "trapezoid" (or 1, 2): the C core's built-in profiles
    ramp_fraction : float in (0, 0.5], trapezoid ramp time over T
    model_identifier : C identifier

    Raises
    ------
    FmuBuildError
        A profile that is not quintic or trapezoid.
    """
    if profile not in _PROFILE_CODES or _PROFILE_CODES[profile] == 0:
        raise FmuBuildError(f"profile = {profile!r}: the planner is quintic or trapezoid")
    fields = (
        Field("step_size", "double"),
        Field("move_duration", "double"),
        Field("ramp_fraction", "double"),
        Field("profile", "int"),
        Field("tau", "double"),
        Field("s", "double"),
        Field("s_dot", "double"),
    )
    V = Variable
    variables = (
        V("step_size", "Float64", "parameter", "fixed", "fixed step h [s]", "step_size",
          start=(float(step),)),
        V("move_duration", "Float64", "parameter", "fixed", "duration T of the move [s]",
          "move_duration", start=(float(move_duration),)),
        V("ramp_fraction", "Float64", "parameter", "fixed",
          "trapezoid ramp time over T, in (0, 0.5]", "ramp_fraction",
          start=(float(ramp_fraction),)),
        V("profile", "Int32", "parameter", "fixed", "1 = quintic, 2 = trapezoid", "profile",
          start=(_PROFILE_CODES[profile],)),
        V("tau", "Float64", "input", "discrete", "planner time to evaluate, clamped to "
          "[0, move_duration] [s]", "tau", start=(0.0,)),
        V("s", "Float64", "output", "discrete", "s(tau), normalised arc length [1]", "s",
          depends_on=("tau",)),
        V("s_dot", "Float64", "output", "discrete", "ds/dtau at tau, 0 from T on [1/s]",
          "s_dot", depends_on=("tau",)),
    )  # fmt: skip
    return ModelSpec(
        model_identifier=model_identifier,
        model_name="RestToRestPlanner",
        description="Rest-to-rest segment planner: s(tau) and ds/dtau of a quintic or "
        "trapezoidal profile at the requested planner time",
        fields=fields,
        variables=variables,
        model_source="planner_model.c",
        model_header="planner_model.h",
        extra_sources=("ztd_core.c", "ztd_core.h"),
        step=float(step),
        stop_time=float(move_duration) + 0.5,
    )


def build_planner_fmu(
    *,
    fmi_version: int = 2,
    out_dir: Path | str = ".",
    step: float = 1e-3,
    move_duration: float = 1.0,
    profile: str | int = "quintic",
    ramp_fraction: float = 0.25,
    model_identifier: str = "ztd_planner",
) -> BuiltFmu:
    """Build the rest-to-rest planner FMU (arguments as ``planner_spec``)."""
    spec = planner_spec(
        step=step,
        move_duration=move_duration,
        profile=profile,
        ramp_fraction=ramp_fraction,
        model_identifier=model_identifier,
    )
    return build_fmu(spec, fmi_version=fmi_version, out_dir=out_dir)


# ---- the trivial pass-through -----------------------------------------------------------
def passthrough_spec(*, step: float = 1e-3, model_identifier: str = "passthrough") -> ModelSpec:
    """The shaper's ports over a model that copies inputs to outputs (benchmark baseline)."""
    V = Variable
    fields = (
        Field("step_size", "double"),
        Field("start", "int"),
        Field("s_planner", "double"),
        Field("s_dot_planner", "double"),
        Field("s", "double"),
        Field("s_dot", "double"),
        Field("s_ddot", "double"),
        Field("tau_request", "double"),
        Field("done", "int"),
    )
    variables = (
        V("step_size", "Float64", "parameter", "fixed", "fixed step h [s]", "step_size",
          start=(step,)),
        V("start", "Boolean", "input", "discrete", "copied to done", "start", start=(True,)),
        V("s_planner", "Float64", "input", "discrete", "copied to s", "s_planner",
          start=(0.0,)),
        V("s_dot_planner", "Float64", "input", "discrete", "copied to s_dot", "s_dot_planner",
          start=(0.0,)),
        V("s", "Float64", "output", "discrete", "s_planner at the last step", "s"),
        V("s_dot", "Float64", "output", "discrete", "s_dot_planner at the last step", "s_dot"),
        V("s_ddot", "Float64", "output", "discrete", "always 0", "s_ddot"),
        V("tau_request", "Float64", "output", "discrete", "always 0", "tau_request"),
        V("done", "Boolean", "output", "discrete", "start at the last step", "done"),
    )  # fmt: skip
    return ModelSpec(
        model_identifier=model_identifier,
        model_name="PassThrough",
        description="Trivial pass-through with the shaper's ports, built like the shaper",
        fields=fields,
        variables=variables,
        model_source="passthrough_model.c",
        model_header="passthrough_model.h",
        step=float(step),
        stop_time=1.0,
    )


def build_passthrough_fmu(
    *, fmi_version: int = 2, out_dir: Path | str = ".", step: float = 1e-3,
    model_identifier: str = "passthrough",
) -> BuiltFmu:  # fmt: skip
    """Build the trivial pass-through FMU."""
    spec = passthrough_spec(step=step, model_identifier=model_identifier)
    return build_fmu(spec, fmi_version=fmi_version, out_dir=out_dir)


# ---- the discrete linear plant ----------------------------------------------------------
def _c_array(name: str, values: np.ndarray) -> str:
    flat = [_num(x, name) for x in np.asarray(values, dtype=float).ravel()] or ["0.0"]
    return f"const double {name}[{len(flat)}] = {{{', '.join(flat)}}};"


def lti_spec(
    Ad, Bd, Cd, Dd, *, step: float, input_names: Sequence[str], output_names: Sequence[str],
    model_identifier: str = "lti_plant", description: str = "discrete linear plant",
    x0=None, stop_time: float = 1.0, model_name: str | None = None,
) -> ModelSpec:  # fmt: skip
    """The table of x[n+1] = Ad x + Bd u, y = Cd x + Dd u with constant matrices.

    Parameters
    ----------
    Ad : (nx, nx), Bd : (nx, nu), Cd : (ny, nx), Dd : (ny, nu) array-likes, finite
    step : float > 0, the sample time h of the discretisation [s]
    input_names, output_names : FMI names of the nu inputs and ny outputs (C identifiers)
    x0 : (nx,) initial state, default zeros (a parameter ``x0``, FMI 2 ``x0_1`` ..)

    Raises
    ------
    FmuBuildError
        Shapes that do not fit, non-finite entries, bad or repeated names, no inputs or
        no outputs, a non-positive step.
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
    if not (math.isfinite(step) and step > 0):
        raise FmuBuildError(f"step = {step!r} s: it must be finite and > 0")
    names = list(input_names) + list(output_names)
    for name in names:
        _check_identifier(name, "port name")
    if len(set(names) | {"step_size", "x0", "time"}) != len(names) + 3:
        raise FmuBuildError(f"port names must be unique and not step_size, x0 or time: {names}")
    x0 = np.zeros(nx) if x0 is None else np.asarray(x0, dtype=float).reshape(nx)
    V = Variable
    variables = [
        V("step_size", "Float64", "parameter", "fixed",
          "sample time h of the discretisation [s]; doStep takes whole multiples of it",
          "step_size", start=(float(step),)),
    ]  # fmt: skip
    if nx:
        variables.append(
            V("x0", "Float64", "parameter", "fixed", "initial state x[0]", "x0",
              count=nx, start=tuple(float(v) for v in x0))
        )  # fmt: skip
    for i, name in enumerate(input_names):
        variables.append(V(name, "Float64", "input", "discrete", f"input u[{i}]", "u", i,
                           start=(0.0,)))  # fmt: skip
    for j, name in enumerate(output_names):
        deps = tuple(input_names[i] for i in range(nu) if Dd[j, i] != 0.0)
        variables.append(V(name, "Float64", "output", "discrete",
                           f"output y[{j}] = Cd x + Dd u", "y", j, depends_on=deps))  # fmt: skip
    nxa = max(nx, 1)
    fields = (
        Field("step_size", "double"),
        Field("x0", "double", nxa, array=True),
        Field("u", "double", nu, array=True),
        Field("y", "double", ny, array=True),
    )
    extra_config = "\n".join(
        [
            f"#define LTI_NX {nx}",
            f"#define LTI_NU {nu}",
            f"#define LTI_NY {ny}",
            "extern const double LTI_AD[]; /* row major, nx x nx */",
            "extern const double LTI_BD[]; /* nx x nu */",
            "extern const double LTI_CD[]; /* ny x nx */",
            "extern const double LTI_DD[]; /* ny x nu */",
        ]
    )
    extra_definitions = "\n".join(
        [_c_array("LTI_AD", Ad), _c_array("LTI_BD", Bd), _c_array("LTI_CD", Cd),
         _c_array("LTI_DD", Dd)]
    )  # fmt: skip
    return ModelSpec(
        model_identifier=model_identifier,
        model_name=model_name or model_identifier,
        description=description,
        fields=fields,
        variables=tuple(variables),
        model_source="lti_model.c",
        model_header="lti_model.h",
        step=float(step),
        stop_time=float(stop_time),
        extra_config=extra_config,
        extra_definitions=extra_definitions,
    )


def build_lti_fmu(
    Ad, Bd, Cd, Dd, *, step: float, input_names: Sequence[str], output_names: Sequence[str],
    fmi_version: int = 2, out_dir: Path | str = ".", model_identifier: str = "lti_plant",
    description: str = "discrete linear plant", x0=None, stop_time: float = 1.0,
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
        stop_time=stop_time,
    )  # fmt: skip
    return build_fmu(spec, fmi_version=fmi_version, out_dir=out_dir).path
