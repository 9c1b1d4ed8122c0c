"""The variable table an FMU is generated from: variables, units and the derived layout.

One ``ModelSpec`` per model lists its FMI variables; everything else (the ``ModelVars``
struct members, value references of both standards, the unit definitions) is derived from
that list, so no second copy of it is kept by hand.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from zts_fmu.errors import ZtsError

__all__ = [
    "FmuBuildError",
    "Variable",
    "ModelSpec",
    "Member",
    "TYPES",
    "time_variable",
    "value_references",
    "fmi2_scalars",
    "members",
    "unit_exponents",
    "units_used",
    "format_number",
    "check_identifier",
]

# FMI 3 type name -> (FMI 2 element, C type of the ModelVars member, zv_type enumerator)
TYPES = {
    "Float64": ("Real", "double", "ZV_FLOAT64"),
    "Int32": ("Integer", "int", "ZV_INT32"),
    "Boolean": ("Boolean", "int", "ZV_BOOLEAN"),  # stored as int
}
CAUSALITIES = ("parameter", "input", "output", "local", "independent")
VARIABILITIES = ("fixed", "tunable", "discrete", "continuous")

# SI base units of FMI's <BaseUnit> attributes, and derived symbols in terms of them.
_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_DERIVED = {"N": {"kg": 1, "m": 1, "s": -2}, "Hz": {"s": -1}, "W": {"kg": 1, "m": 2, "s": -3}}
_FACTOR = re.compile(r"^([A-Za-z]+)(-?\d+)?$")


class FmuBuildError(ZtsError, ValueError):
    """An FMU cannot be built from the given values (named in the message)."""


@dataclass(frozen=True)
class Variable:
    """One FMI variable of the table.

    name : FMI name; an array (count > 1) is ``name`` in FMI 3 and ``name_1`` ..
        ``name_count`` in FMI 2
    type : "Float64", "Int32" or "Boolean"
    causality : "parameter", "input", "output" or "independent"
    variability : "fixed", "tunable", "discrete" or "continuous"
    description : text shown by importers (units go in ``unit``)
    field : ModelVars member holding it (None for the independent time)
    index : None for a scalar member; the first element of an array member
    count : number of elements (> 1 needs an array member)
    start : tuple of count start values, or None (outputs: calculated)
    depends_on : outputs only: names of the inputs it depends on at the same time
        (direct feedthrough); () for state-only outputs
    unit : Modelica unit string ("s", "rad/s", "1/s2", "1" dimensionless), Float64 only
    derivative : Model Exchange: the name of the continuous state (a local variable of the
        same count) whose derivative this local variable is
    event_indicator : Model Exchange: the variable is an event indicator (FMI 3 lists it)
    """

    name: str
    type: str
    causality: str
    variability: str
    description: str
    field: str | None
    index: int | None = None
    count: int = 1
    start: tuple | None = None
    depends_on: tuple[str, ...] = ()
    unit: str | None = None
    derivative: str | None = None
    event_indicator: bool = False

    def __post_init__(self) -> None:
        check_identifier(self.name, "variable name")
        if self.type not in TYPES:
            raise FmuBuildError(f"variable {self.name}: type {self.type!r} is not one of "
                                f"{', '.join(TYPES)}")  # fmt: skip
        if self.causality not in CAUSALITIES or self.variability not in VARIABILITIES:
            raise FmuBuildError(
                f"variable {self.name}: causality {self.causality!r} / variability "
                f"{self.variability!r} is not an FMI pair this builder knows"
            )
        if self.count < 1 or (self.count > 1 and self.index is None):
            raise FmuBuildError(f"variable {self.name}: count {self.count} needs an array index")
        if self.start is not None and len(self.start) != self.count:
            raise FmuBuildError(
                f"variable {self.name}: {len(self.start)} start values for {self.count} elements"
            )
        if self.unit is not None:
            if self.type != "Float64":
                raise FmuBuildError(f"variable {self.name}: only Float64 variables have units")
            unit_exponents(self.unit)
        if not self.description.strip():
            raise FmuBuildError(f"variable {self.name}: it needs a description")


@dataclass(frozen=True)
class ModelSpec:
    """Everything that makes one FMU model, FMI version aside.

    model_identifier : C identifier, the binary's name
    model_name, description : for the modelDescription
    variables : the variable table (without time, which the builder adds)
    model_source, model_header : files in zts_fmu/c/models
    extra_sources : files in zts_fmu/c compiled and shipped with the model
    extra_config : C declarations placed in config.h before the model header
    extra_definitions : C definitions placed in config.c
    step : fixed internal step [s]; stop_time : default experiment stop [s]
    source_dirs : more folders searched for the model's C files (first), e.g. a plant
        package's own ``c/`` folder
    interface : "co-simulation" (the glue steps the model on its grid) or "model-exchange"
        (the importer integrates it: the model gives derivatives and events, fmu_model.h
        FMU_ME)
    """

    model_identifier: str
    model_name: str
    description: str
    variables: tuple[Variable, ...]
    model_source: str
    model_header: str
    step: float
    stop_time: float
    extra_sources: tuple[str, ...] = ()
    extra_config: str = ""
    extra_definitions: str = ""
    source_dirs: tuple[str, ...] = ()
    interface: str = "co-simulation"

    @property
    def model_exchange(self) -> bool:
        return self.interface == "model-exchange"

    @property
    def n_states(self) -> int:
        """Continuous states: the elements of the variables a derivative names."""
        by = {v.name: v for v in self.variables}
        return sum(by[v.derivative].count for v in self.variables if v.derivative)

    @property
    def n_event_indicators(self) -> int:
        return sum(v.count for v in self.variables if v.event_indicator)


@dataclass(frozen=True)
class Member:
    """A member of the generated ``ModelVars`` struct, derived from the variables on it."""

    name: str
    ctype: str
    length: int
    is_array: bool


# ---- value formatting -------------------------------------------------------------------
def format_number(x: float, what: str) -> str:
    """The shortest text that reads back to the same double; refuses non-finite values."""
    x = float(x)
    if not math.isfinite(x):
        raise FmuBuildError(f"{what} = {x!r}: it must be finite")
    return repr(x)


def check_identifier(name: str, what: str) -> str:
    if not (isinstance(name, str) and name.isidentifier() and name.isascii()):
        raise FmuBuildError(f"{what} {name!r} is not a C identifier (letters, digits, _)")
    return name


# ---- derived from the table -------------------------------------------------------------
def time_variable() -> Variable:
    return Variable(
        "time", "Float64", "independent", "continuous",
        "simulation time: the importer's communication time (the model moves on the "
        "grid t0 + n step_size)", None, unit="s",
    )  # fmt: skip


def value_references(spec: ModelSpec) -> list[tuple[Variable, int]]:
    """(variable, first value reference) for time (0) and the table in order.

    An array takes ``count`` consecutive references: FMI 2 uses them all (``A_1`` ..), FMI 3
    the first one for the whole array, so both descriptions share one numbering.
    """
    out = [(time_variable(), 0)]
    vr = 1
    for var in spec.variables:
        out.append((var, vr))
        vr += var.count
    return out


def fmi2_scalars(spec: ModelSpec) -> list[tuple[str, int, Variable, int]]:
    """FMI 2 scalar variables: (name, value reference, table variable, element)."""
    rows = []
    for var, vr in value_references(spec)[1:]:
        if var.count == 1:
            rows.append((var.name, vr, var, 0))
        else:
            rows += [(f"{var.name}_{e + 1}", vr + e, var, e) for e in range(var.count)]
    return rows


def members(spec: ModelSpec) -> list[Member]:
    """The ModelVars members in first-use order: type and length from the variables on them.

    Raises
    ------
    FmuBuildError
        Two variables of different C types, or a scalar and an array, on one member; two
        variables on the same element.
    """
    order: list[str] = []
    ctype: dict[str, str] = {}
    used: dict[str, set[int]] = {}
    array: dict[str, bool] = {}
    names = set()
    for var in spec.variables:
        if var.name in names:
            raise FmuBuildError(f"variable {var.name} appears twice in the table")
        names.add(var.name)
        if var.field is None:
            continue
        check_identifier(var.field, f"variable {var.name}: field")
        c = TYPES[var.type][1]
        is_array = var.index is not None
        if var.field not in ctype:
            order.append(var.field)
            ctype[var.field], array[var.field], used[var.field] = c, is_array, set()
        elif ctype[var.field] != c or array[var.field] != is_array:
            raise FmuBuildError(f"variable {var.name}: field {var.field} is used with "
                                "another type or shape")  # fmt: skip
        elements = range(var.index or 0, (var.index or 0) + var.count)
        if used[var.field] & set(elements):
            raise FmuBuildError(f"variable {var.name} overlaps another on field {var.field}")
        used[var.field] |= set(elements)
    return [Member(f, ctype[f], max(used[f]) + 1, array[f]) for f in order]


def unit_exponents(unit: str) -> dict[str, int]:
    """SI base-unit exponents of a Modelica unit string ("rad/s2" -> {rad: 1, s: -2}).

    Hand-written: the grammar FMI uses (factors joined by '.', one '/', integer exponents)
    is a few lines, and no dependency of the project parses it.
    """
    if not isinstance(unit, str) or not unit or unit.count("/") > 1:
        raise FmuBuildError(f"unit {unit!r}: write it as Modelica does, e.g. rad/s2 or N.m")
    out: dict[str, int] = {}
    for sign, part in zip((1, -1), unit.split("/"), strict=False):
        for factor in part.split("."):
            if factor == "1":
                continue
            m = _FACTOR.match(factor)
            if m is None or (m.group(1) not in _BASE and m.group(1) not in _DERIVED):
                raise FmuBuildError(
                    f"unit {unit!r}: {factor!r} is not a base unit ({', '.join(_BASE)}) nor "
                    f"one of {', '.join(_DERIVED)}"
                )
            power = sign * int(m.group(2) or 1)
            for base, k in (_DERIVED.get(m.group(1)) or {m.group(1): 1}).items():
                out[base] = out.get(base, 0) + k * power
    return {b: out[b] for b in _BASE if out.get(b)}


def units_used(spec: ModelSpec) -> list[str]:
    """Every unit the variables (and time) name, in first-use order."""
    seen: list[str] = []
    for var, _ in value_references(spec):
        if var.unit is not None and var.unit not in seen:
            seen.append(var.unit)
    return seen
