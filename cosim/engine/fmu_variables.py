"""An FMU's variables as ports and parameters, read from its modelDescription.

Every FMI value type is a port of that type (``Port.type``, FMI 3's names: FMI 2's Real
is Float64, Integer and Enumeration Int32; FMI 3's Enumeration Int64). Scalar variables
named ``x[1]``, ``x[2]``, ... are gathered into one port ``x`` in index order (another
naming, such as ``j1_x``, ``j2_x``, by a regular expression with groups ``base`` and
``i``); FMI 3.0 array variables are one port. Which outputs are feedthrough comes from the
ModelStructure: an output whose listed dependencies include an input (or that lists none,
which FMI reads as "depends on all"). What ports cannot carry (FMI 3 clocks) is logged at
warning level and left out.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from zts_fmu.errors import ZtsError

if TYPE_CHECKING:
    from fmpy.model_description import ModelDescription

__all__ = [
    "FmuError",
    "FmuVar",
    "port_type_of",
    "fmu_ports",
    "port_start",
    "dimension_size",
    "parameter_values",
]

log = logging.getLogger("cosim.engine.fmu_block")  # the FMU block's log (users filter on it)

_INDEXED = re.compile(r"^(?P<base>.+)\[(?P<i>\d+)\]$")

# FMI type name (as fmpy reads it) -> port type, per standard
_FMI2_TYPES = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Int32",
               "Boolean": "Boolean", "String": "String"}  # fmt: skip
_FMI3_TYPES = {t: t for t in ("Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32",
                              "UInt32", "Int64", "UInt64", "Boolean", "String", "Binary")}
_FMI3_TYPES["Enumeration"] = "Int64"
_INT_RANGES = {f"{s}Int{b}": ((0, 2**b - 1) if s else (-(2 ** (b - 1)), 2 ** (b - 1) - 1))
               for s in ("", "U") for b in (8, 16, 32, 64)}  # fmt: skip
_SETTABLE = ("parameter", "structuralParameter")

Ports = dict[str, list["FmuVar"]]
"""Port name -> its variables, in index order."""


class FmuError(ZtsError, RuntimeError):
    """An FMU could not be loaded or set up, or a requested variable is not usable."""


def port_type_of(fmi_version: str, fmi_type: str) -> str | None:
    """The port type of an FMI variable type, or None when ports cannot carry it."""
    table = _FMI2_TYPES if fmi_version.startswith("2") else _FMI3_TYPES
    return table.get(fmi_type)


class FmuVar:
    """One input or output variable of a port: value reference, size, start, unit, type."""

    __slots__ = ("name", "vr", "size", "start", "unit", "deps", "causality", "type")

    def __init__(
        self,
        name: str,
        vr: int,
        size: int,
        start: tuple[Any, ...] | None,
        unit: str,
        causality: str,
        type_: str,
    ) -> None:
        self.name, self.vr, self.size = name, vr, size
        self.start, self.unit, self.causality, self.type = start, unit, causality, type_
        self.deps: list[str] | None = None


def dimension_size(v: Any, by_name: Mapping[str, Any], overrides: Mapping[str, Any]) -> int:
    """The number of elements of a variable (1 for a scalar; an FMI 3 array's product of
    dimensions, a structural parameter's value from ``overrides`` or its start)."""
    size = 1
    for d in getattr(v, "dimensions", None) or []:
        if d.start is not None:
            size *= int(d.start)
            continue
        # a structural parameter sets the size: its value given here, or its start
        ref = d.variable
        if ref is None:
            ref = next((x for x in by_name.values() if x.valueReference == d.valueReference), None)
        if ref is None:
            raise FmuError(
                f"FMU array variable {v.name!r}: its dimension names value reference "
                f"{d.valueReference}, which is no variable of the FMU"
            )
        value = overrides.get(ref.name, ref.start)
        try:
            size *= int(value)
        except (TypeError, ValueError):
            raise FmuError(
                f"FMU array variable {v.name!r}: its size parameter {ref.name!r} = "
                f"{value!r} is not an integer"
            ) from None
    return size


def _parse_start(text: Any, ptype: str, size: int) -> tuple[Any, ...] | None:
    if text is None:
        return None
    vals: list[Any]  # the value type follows the FMI type
    if ptype == "String":
        vals = [str(text)]
    elif ptype == "Binary":
        s = str(text).strip()
        vals = [bytes.fromhex(s[2:] if s[:2].lower() == "0x" else s)]
    else:
        items = str(text).split()
        if ptype == "Boolean":
            vals = [x in ("true", "1") for x in items]
        elif ptype.startswith(("Int", "UInt")):
            vals = [int(x) for x in items]
        else:
            vals = [float(x) for x in items]
    if len(vals) == 1 and size > 1:
        vals = vals * size
    if len(vals) != size:
        # an array resized by a structural parameter: its start no longer fits, it starts
        # at zero (the importer sets it, FMI 3.0 2.4.7.1)
        zero: Any = "" if ptype == "String" else b"" if ptype == "Binary" else (
            False if ptype == "Boolean" else 0.0 if ptype.startswith("Float") else 0)
        return tuple([zero] * size)
    return tuple(vals)


def _variables(md: ModelDescription, sizes: Mapping[str, Any]) -> dict[str, FmuVar]:
    """Every input and output the ports can carry, with its dependencies."""
    by_name = {v.name: v for v in md.modelVariables}
    ports_of = {}
    for v in md.modelVariables:
        if v.causality not in ("input", "output"):
            continue
        ptype = port_type_of(md.fmiVersion, v.type)
        if ptype is None:
            log.warning(
                "FMU %r: variable %r is of FMI type %s, which the master does not carry: "
                "it is not a port",
                md.modelName, v.name, v.type,
            )  # fmt: skip
            continue
        size = dimension_size(v, by_name, sizes)
        ports_of[v.name] = FmuVar(
            v.name, v.valueReference, size, _parse_start(v.start, ptype, size),
            v.unit or (v.declaredType.unit if getattr(v, "declaredType", None) else "") or "",
            v.causality, ptype,
        )  # fmt: skip
    for u in md.outputs:
        if u.variable.name in ports_of:
            deps = u.dependencies
            ports_of[u.variable.name].deps = None if deps is None else [d.name for d in deps]
    return ports_of


def _group(
    md: ModelDescription,
    variables: dict[str, FmuVar],
    causality: str,
    rx: re.Pattern[str] | None,
) -> Ports:
    """The variables of one causality as ports: indexed names gathered (``rx``, None: no)."""
    ports: dict[str, list[tuple[int, FmuVar]]] = {}
    for var in variables.values():
        if var.causality != causality:
            continue
        m = rx.match(var.name) if rx is not None else None
        if m:
            ports.setdefault(m["base"], []).append((int(m["i"]), var))
        else:
            ports.setdefault(var.name, []).append((0, var))
    out = {}
    for pname, items in ports.items():
        items.sort(key=lambda it: it[0])
        vs = [it[1] for it in items]
        if len({v.type for v in vs}) > 1:
            raise FmuError(
                f"FMU {md.modelName!r}: port {pname!r} gathers variables of different "
                f"types ({', '.join(f'{v.name}: {v.type}' for v in vs)}); pass "
                "group_vectors=False or another pattern"
            )
        out[pname] = vs
    return out


def _feedthrough(inputs: Ports, outputs: Ports) -> dict[str, tuple[str, ...]]:
    """Output port -> the input ports it depends on directly (feedthrough outputs only)."""
    input_of_var = {v.name: p for p, vs in inputs.items() for v in vs}
    feedthrough = {}
    for pname, vs in outputs.items():
        dep_ports: set[str] = set()
        for var in vs:
            if var.deps is None:  # FMI: no dependencies attribute = depends on all knowns
                dep_ports.update(inputs)
            else:
                dep_ports.update(input_of_var[d] for d in var.deps if d in input_of_var)
        if dep_ports:
            feedthrough[pname] = tuple(sorted(dep_ports))
    return feedthrough


def fmu_ports(
    md: ModelDescription,
    *,
    group_vectors: bool = True,
    pattern: str | None = None,
    sizes: Mapping[str, int | np.integer] | None = None,
) -> tuple[Ports, Ports, dict[str, tuple[str, ...]]]:
    """Input and output ports of a model description, with their feedthrough.

    Parameters
    ----------
    md : fmpy ModelDescription
    group_vectors : bool, gather indexed scalars into one port
    pattern : regular expression with groups ``base`` and ``i`` (default ``x[i]``)
    sizes : mapping parameter name -> value overriding the start of a structural
        parameter that sizes an array

    Returns
    -------
    inputs, outputs : dict port -> list of FmuVar (name, vr, size, start, unit, type)
    feedthrough : dict output port -> tuple of input ports
    """
    variables = _variables(md, sizes or {})
    rx = re.compile(pattern) if pattern else _INDEXED  # checked even when not grouping
    inputs = _group(md, variables, "input", rx if group_vectors else None)
    outputs = _group(md, variables, "output", rx if group_vectors else None)
    return inputs, outputs, _feedthrough(inputs, outputs)


def port_start(vs: list[FmuVar]) -> tuple[Any, ...] | None:
    """A port's start value, its variables' starts in order (None if one has none)."""
    vals: list[Any] = []
    for v in vs:
        if v.start is None:
            return None
        vals.extend(v.start)
    return tuple(vals)


def _check_value(pname: str, ptype: str, x: Any) -> Any:
    if ptype in ("Float64", "Float32"):
        if isinstance(x, bool) or not isinstance(x, int | float | np.integer | np.floating):
            raise FmuError(f"parameter {pname!r} = {x!r}: a {ptype} needs a number")
        f = float(x)
        if not math.isfinite(f):
            raise FmuError(f"parameter {pname!r} = {x!r}: it must be finite")
        return f
    if ptype in _INT_RANGES:
        if isinstance(x, bool) or not (
            isinstance(x, int | np.integer) or (isinstance(x, float) and x.is_integer())
        ):
            raise FmuError(f"parameter {pname!r} = {x!r}: a {ptype} needs an integer")
        lo, hi = _INT_RANGES[ptype]
        if not lo <= int(x) <= hi:
            raise FmuError(f"parameter {pname!r} = {x!r}: outside the {ptype} range [{lo}, {hi}]")
        return int(x)
    if ptype == "Boolean":
        if not isinstance(x, bool | np.bool_) and x not in (0, 1):
            raise FmuError(f"parameter {pname!r} = {x!r}: a Boolean needs true or false")
        return bool(x)
    if ptype == "String":
        if not isinstance(x, str):
            raise FmuError(f"parameter {pname!r} = {x!r}: a String needs text")
        return x
    if not isinstance(x, bytes | bytearray):
        raise FmuError(f"parameter {pname!r} = {x!r}: a Binary needs bytes")
    return bytes(x)


def _settable(block: str, variables: Mapping[str, Any], pname: str, fmi_version: str) -> str:
    """The port type of a parameter that may be set; raises if it may not."""
    if pname not in variables:
        raise FmuError(f"FMU {block!r} has no variable {pname!r} to set")
    var = variables[pname]
    if var.causality not in _SETTABLE:
        raise FmuError(
            f"FMU variable {pname!r} has causality {var.causality!r}: only parameters "
            "are set here (an input is set through its port)"
        )
    if var.variability == "constant":
        raise FmuError(f"FMU variable {pname!r} is a constant: it cannot be set")
    ptype = port_type_of(fmi_version, var.type)
    if ptype is None:
        raise FmuError(f"FMU variable {pname!r} is of FMI type {var.type}: not settable here")
    return ptype


def parameter_values(
    block: str, variables: Mapping[str, Any], fmi_version: str, pname: str, value: Any,
    *, sizes: Mapping[str, Any] | None = None,
) -> tuple[int, str, list[Any], str]:
    """A parameter value checked against its variable: (vr, port type, values, name).

    Parameters
    ----------
    block : the block's name (for the messages)
    variables : variable name -> fmpy ModelVariable
    value : one value (repeated over an array) or one per element
    sizes : structural parameter name -> the value it is given (sizes arrays by it)

    Raises
    ------
    FmuError
        If the variable does not exist, is no settable parameter, or a value does not fit
        its type, range or size.
    """
    ptype = _settable(block, variables, pname, fmi_version)
    var = variables[pname]
    size = dimension_size(var, variables, sizes or {})
    many = (
        isinstance(value, list | tuple | np.ndarray)
        and not isinstance(value, bytes | str)
    )  # fmt: skip
    items = list(value) if many else [value]
    if many and len(items) != size:
        raise FmuError(f"parameter {pname!r} has {size} elements: {len(items)} values were given")
    if not many and size != 1:
        items = items * size
    vals = [_check_value(pname, ptype, x) for x in items]
    return var.valueReference, ptype, vals, pname
