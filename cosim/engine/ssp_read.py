"""Reading SSP archives (SSP 1.0, and 2.0 where it uses only what 1.0 has): nested systems
flattened into one level of components, their connectors resolved through every level.

What is read (sections of the SSP standard, 1.0 and 2.0 number them alike):

- 3 (packaging): ``SystemStructure.ssd`` and the resources it names. A ``source`` that is
  absolute, holds ``..`` or a backslash, has a URI scheme or names no member is refused;
  each FMU is written by this reader under a name of its own into the folder given, and
  only those files are opened afterwards (a Zip-Slip archive reaches no other path).
- 5.2.1 connectors of systems and components (input, output, parameter; their units);
- 5.2.3 parameter bindings at every level, inline (5.2.3.1) or in ``.ssv`` files, with a
  ``prefix`` prepended to every name, and ``.ssm`` parameter mappings (5.2.3.2, inline or
  in files, with linear transformations): names are resolved hierarchically ("sub.comp.k"
  at a system, "k" at a component), a later binding beats an earlier one at one level, and
  a higher level beats a lower one; a name that matches nothing is ignored (5.2.3 says so)
  and listed in ``SspSystem.unused``;
- 5.4 components, co-simulation FMUs or, where ``implementation="ModelExchange"`` asks
  for it or the FMU has nothing else, Model Exchange FMUs under CVODE;
- 5.3.1 elements: components and nested systems (flattened; a component ``c`` of system
  ``s`` becomes ``s/c``);
- 5.3.2 connections, with start or end on the system itself, linear transformations and
  unit conversions (the transformation after the conversion, 5.3.2 and 4 (Units)). A data
  path through system connectors becomes one connection from the component output to the
  component input, its steps (hops) kept in order. A system parameter or input connector
  that drives a component parameter sets it before initialisation (a connection beats a
  binding); the top-level system's inputs, parameters and outputs are ports of a block of
  their own, named after the system.

What is refused names the element and the section: signal dictionaries (5.3.3, 5.5),
components that are not FMUs (5.4), array connections (``startIndices``, 5.3.2), mapping
transformations other than linear (4, Transformation Choice), connections the standard
does not allow (5.3.2.1) or that feed one input twice.
"""

from __future__ import annotations

import os
import posixpath
import re
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from zts_fmu.errors import ZtsError

__all__ = [
    "SspError",
    "SspUnit",
    "SspConnector",
    "SspComponent",
    "Hop",
    "SspConnection",
    "SspSystem",
    "read_ssp",
    "validate_ssd",
    "unit_map",
    "check_source",
    "SCHEMA_DIR",
    "NS",
    "BASE_UNITS",
    "FMU_TYPE",
]

SCHEMA_DIR = Path(__file__).resolve().parent / "ssp_schema"
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary",
}
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
FMU_TYPE = "application/x-fmu-sharedlibrary"
# SSP 1.0 type elements, and SSP 2.0's sized ones, as the 1.0 type they carry
_TYPES = {"Real": "Real", "Float64": "Real", "Float32": "Real", "Integer": "Integer",
          "Boolean": "Boolean", "String": "String", "Enumeration": "Enumeration",
          "Binary": "Binary"}  # fmt: skip
_TYPES.update({f"{s}Int{b}": "Integer" for s in ("", "U") for b in (8, 16, 32, 64)})
_SOURCE_KINDS = {"element": ("output", "calculatedParameter", "constant", "inout"),
                 "system": ("input", "parameter", "structuralParameter", "inout")}  # fmt: skip
_SINK_KINDS = {"element": ("input", "parameter", "structuralParameter", "inout"),
               "system": ("output", "calculatedParameter", "local", "inout")}  # fmt: skip


Value = tuple[str, object, "str | None"]
"""A bound value: (SSP type, value, unit or None)."""


class SspError(ZtsError, ValueError):
    """An SSP archive or SSD that cannot be read, validated or run; names what and where."""


@dataclass(frozen=True)
class SspUnit:
    """An ssc:Unit: SI base-unit exponents, value_SI = factor * value + offset."""

    name: str
    exponents: tuple[int, ...]
    factor: float = 1.0
    offset: float = 0.0


@dataclass
class SspConnector:
    name: str
    kind: str
    type: str | None = None  # Real, Integer, Boolean, String, Enumeration, Binary
    unit: str | None = None


@dataclass
class SspComponent:
    """A component of the flattened system: its FMU, connectors, bound values.

    ``parameters``: variable name -> (SSP type, value, unit or None), every binding and
    parameter connection applied (parameters and start values of inputs alike);
    ``file``: the FMU as this reader extracted it (None until extracted).
    """

    name: str
    source: str
    connectors: dict[str, SspConnector] = field(default_factory=dict)
    parameters: dict[str, tuple[str, object, str | None]] = field(default_factory=dict)
    file: str | None = None
    implementation: str = "any"  # SSP 5.4: any, CoSimulation or ModelExchange


@dataclass(frozen=True)
class Hop:
    """One SSD connection on a data path: target = factor * convert(source) + offset, the
    unit conversion from ``from_unit`` to ``to_unit`` first (none if suppressed or a unit is
    not declared; the outer units of a path fall back to the FMU variables')."""

    from_unit: str | None
    to_unit: str | None
    factor: float = 1.0
    offset: float = 0.0
    suppress: bool = False


@dataclass(frozen=True)
class SspConnection:
    """A data path of the flattened system: start (component, connector) -> end, through
    ``hops`` (one per SSD connection, in the order the data flows)."""

    start: tuple[str, str]
    end: tuple[str, str]
    hops: tuple[Hop, ...] = (Hop(None, None),)


@dataclass
class SspSystem:
    """A flattened system: components (nested ones named ``sub/comp``), data paths, units,
    the top-level system's own connectors (``boundary``: connector -> (SspConnector, value
    or None)) and the default experiment."""

    name: str
    components: dict[str, SspComponent]
    connections: list[SspConnection]
    units: dict[str, SspUnit]
    start_time: float = 0.0
    stop_time: float | None = None
    step: float | None = None  # not in SSP 1.0: an annotation if the writer left one
    folder: str = ""  # where the archive's FMUs were extracted
    version: str = "1.0"
    system_name: str = ""  # the top-level system (the boundary block's name)
    boundary: dict[str, tuple[SspConnector, Value | None]] = field(default_factory=dict)
    unused: list[str] = field(default_factory=list)  # bound names that matched nothing


# ---------------------------------------------------------------- schema
def validate_ssd(xml: bytes, what: str = "SystemStructure.ssd") -> str:
    """Validate SSD bytes against the SSP 1.0 schema; returns the file's version.

    An SSP 2.0 file (same namespaces) is validated as 1.0: what it uses beyond 1.0 is then
    named in the SspError, with the line."""
    from lxml import etree

    schema = etree.XMLSchema(etree.parse(str(SCHEMA_DIR / "SystemStructureDescription.xsd")))
    # explicit, whatever lxml's defaults: no entity expansion, no DTD or network access
    parser = etree.XMLParser(resolve_entities=False, load_dtd=False, no_network=True)
    try:
        doc = etree.fromstring(xml, parser)
    except etree.XMLSyntaxError as exc:
        raise SspError(f"{what} is not XML: {exc}") from exc
    version = doc.get("version", "")
    if version.startswith("2."):
        doc.set("version", "1.0")
    if not schema.validate(doc):
        problems = "; ".join(
            f"line {e.line}: {e.message}" for e in list(schema.error_log)[:5]
        )
        if version.startswith("2."):
            raise SspError(f"{what} is SSP {version} and uses what SSP 1.0 does not have, "
                           f"which this reader does not read: {problems}")  # fmt: skip
        raise SspError(f"{what} does not follow the SSP 1.0 schema: {problems}")
    return version


# ---------------------------------------------------------------- small readers
def _tag(el: ET.Element) -> str:
    return el.tag.split("}")[-1]


def _required(el: ET.Element, name: str, where: str) -> str:
    v = el.get(name)
    if v is None:
        raise SspError(f"{where}: {_tag(el)} without the required {name!r}")
    return v


def _float_attr(el: ET.Element | None, name: str, default: Any = None, where: str = "") -> Any:
    v = el.get(name) if el is not None else None
    if v is None:
        return default
    try:
        return float(v)
    except ValueError:
        raise SspError(f"{where}: {name} = {v!r} is not a number") from None


def _units(root: ET.Element, where: str, units: dict[str, SspUnit]) -> None:
    for u in root.findall("ssd:Units/ssc:Unit", NS) + root.findall("ssv:Units/ssc:Unit", NS):
        b = u.find("ssc:BaseUnit", NS)
        if b is None:
            raise SspError(f"{where}: unit {u.get('name')!r} has no BaseUnit")
        exps = tuple(int(b.get(k, "0")) for k in BASE_UNITS)
        name = _required(u, "name", where)
        units[name] = SspUnit(name, exps, _float_attr(b, "factor", 1.0, where),
                              _float_attr(b, "offset", 0.0, where))  # fmt: skip


def _connector(c: ET.Element, where: str) -> SspConnector:
    con = SspConnector(_required(c, "name", where), c.get("kind", "input"))
    for child in c:
        t = _tag(child)
        if t == "Clock":
            raise SspError(f"{where}: connector {con.name!r} is a Clock: clocked connectors "
                           "are not read (SSP 2.0 section 5.2.1)")  # fmt: skip
        if t in _TYPES:
            con.type, con.unit = _TYPES[t], child.get("unit")
    return con


def _typed(t: str, text: str | None, where: str) -> object:
    try:
        if t == "Real":
            return float(text)  # type: ignore[arg-type]
        if t == "Enumeration":  # SSV: the item's name (SSP 6); a number from older writers
            return int(text) if text is not None and re.fullmatch(r"-?\d+", text) else text
        if t == "Integer":
            return int(text)  # type: ignore[arg-type]
        if t == "Boolean":
            if text not in ("true", "false", "1", "0"):
                raise ValueError
            return text in ("true", "1")
        return text
    except (TypeError, ValueError):
        raise SspError(f"{where}: value {text!r} is not a {t}") from None


def unit_map(units: dict[str, SspUnit], a: str | None, b: str | None,
             ref: str) -> tuple[float, float]:  # fmt: skip
    """(factor, offset) taking a value in unit a to unit b (SSP section 4, Units: the same
    base units; identity where a unit is not given or not defined)."""
    if not a or not b or a == b or a not in units or b not in units:
        return 1.0, 0.0
    ua, ub = units[a], units[b]
    if ua.exponents != ub.exponents:
        raise SspError(f"{ref}: unit {a!r} cannot be converted to {b!r} (other base units)")
    # SI = fa v + oa = fb w + ob  =>  w = (fa / fb) v + (oa - ob) / fb
    return ua.factor / ub.factor, (ua.offset - ub.offset) / ub.factor


def check_source(source: str | None, where: str, members: set[str]) -> str:
    """A resource ``source`` of the SSD as a member name of the archive, or SspError: an
    absolute path, ``..``, a backslash, a URI scheme or a name that is no member is refused
    (SSP section 3: resources are relative URIs inside the archive)."""
    if source is None:
        raise SspError(f"{where}: no source")
    bad = None
    if "\\" in source:
        bad = "holds a backslash"
    elif source.startswith("/") or re.match(r"^[A-Za-z]:", source):
        bad = "is absolute" if source.startswith("/") or len(source) > 1 else "has a URI scheme"
    elif re.match(r"^[A-Za-z][A-Za-z0-9+.-]*:", source):
        bad = "has a URI scheme"
    elif ".." in source.split("/"):
        bad = "holds '..'"
    if bad is not None:
        raise SspError(f"{where}: source {source!r} {bad}: only members of the archive are "
                       "read (SSP section 3)")  # fmt: skip
    from urllib.parse import unquote

    name = source[2:] if source.startswith("./") else source
    if name not in members and unquote(name) in members:
        name = unquote(name)  # a URI reference: "my%20model.fmu" is "my model.fmu"
    if name not in members:
        raise SspError(f"{where}: source {source!r} is not in the archive")
    return name


# ---------------------------------------------------------------- parameter sets
def _transformation(el: ET.Element, where: str) -> tuple[float, float]:
    lt = el.find("ssc:LinearTransformation", NS)
    for other in ("BooleanMappingTransformation", "IntegerMappingTransformation",
                  "EnumerationMappingTransformation"):  # fmt: skip
        if el.find(f"ssc:{other}", NS) is not None:
            raise SspError(f"{where}: {other} is not read (SSP section 4, Transformation "
                           "Choice; only LinearTransformation is)")  # fmt: skip
    if lt is None:
        return 1.0, 0.0
    return _float_attr(lt, "factor", 1.0, where), _float_attr(lt, "offset", 0.0, where)


class _Archive:
    """The open archive: its members, and the parameter files read from it (as bytes:
    nothing is extracted for them)."""

    def __init__(self, zf: zipfile.ZipFile, path: str) -> None:
        self.zf = zf
        self.path = path
        self.members = set(zf.namelist())

    def xml(self, source: str | None, where: str) -> ET.Element:
        name = check_source(source, where, self.members)
        try:
            return ET.fromstring(self.zf.read(name))
        except ET.ParseError as exc:
            raise SspError(f"{where}: {name} is not XML: {exc}") from None



def _mapping(binding: ET.Element, ar: _Archive, where: str) -> list[ET.Element] | None:
    pm = binding.find("ssd:ParameterMapping", NS)
    if pm is None:
        return None
    if pm.get("type", "application/x-ssp-parameter-mapping") != (
        "application/x-ssp-parameter-mapping"
    ):
        raise SspError(f"{where}: parameter mapping of type {pm.get('type')!r} is not read "
                       "(SSP section 5.2.3.2)")  # fmt: skip
    src = pm.get("source")
    root = ar.xml(src, f"{where}: parameter mapping") if src else pm.find(
        "ssm:ParameterMapping", NS)
    if root is None:
        raise SspError(f"{where}: parameter mapping without a source or content "
                       "(SSP section 5.2.3.2)")  # fmt: skip
    return root.findall("ssm:MappingEntry", NS)


def _binding_values(binding: ET.Element, ar: _Archive, units: dict[str, SspUnit],
                    where: str) -> list[tuple[str, Value]]:  # fmt: skip
    """The (name, value) pairs one ParameterBinding applies, prefix and mapping done."""
    if binding.get("type", "application/x-ssp-parameter-set") != "application/x-ssp-parameter-set":
        raise SspError(f"{where}: parameter binding of type {binding.get('type')!r} is not "
                       "read (SSP section 5.2.3)")  # fmt: skip
    if binding.get("sourceBase", "SSD") != "SSD":
        raise SspError(f"{where}: parameter binding with sourceBase "
                       f"{binding.get('sourceBase')!r} is not read "
                       "(SSP section 5.2.3)")  # fmt: skip
    src = binding.get("source")
    if src is not None:
        psets = [ar.xml(src, f"{where}: parameter binding")]
    else:
        psets = binding.findall("ssd:ParameterValues/ssv:ParameterSet", NS)
    prefix = binding.get("prefix", "")
    values: list[tuple[str, Value]] = []
    for ps in psets:
        _units(ps, where, units)
        for p in ps.findall("ssv:Parameters/ssv:Parameter", NS):
            name = prefix + _required(p, "name", where)
            for child in p:
                t = _TYPES.get(_tag(child))
                if t is not None:
                    values.append((name, (t, _typed(t, child.get("value"), f"{where}: {name}"),
                                          child.get("unit"))))  # fmt: skip
                    break
            else:
                raise SspError(f"{where}: parameter {name!r} has no value this reader knows")
    entries = _mapping(binding, ar, where)
    if entries is None:
        return values
    by_name: dict[str, Value] = dict(values)
    mapped = []
    for e in entries:  # SSP section 7: only mapped values apply, under their new names
        source, target = e.get("source", ""), _required(e, "target", where)
        if source not in by_name:
            continue
        t, v, unit = by_name[source]
        f, o = _transformation(e, f"{where}: mapping {source!r} -> {target!r}")
        if (f, o) != (1.0, 0.0):
            if t != "Real":
                raise SspError(f"{where}: mapping {source!r} -> {target!r}: a "
                               f"LinearTransformation needs a Real, not a {t}")  # fmt: skip
            v = f * float(v) + o  # type: ignore[arg-type]
        mapped.append((target, (t, v, unit)))
    return mapped


# ---------------------------------------------------------------- the hierarchy
@dataclass
class _Node:
    """A system or a component of the hierarchy, by its path from the top."""

    path: tuple[str, ...]
    kind: str  # "system" or "component"
    el: ET.Element
    connectors: dict[str, SspConnector] = field(default_factory=dict)
    elements: dict[str, _Node] = field(default_factory=dict)
    source: str = ""
    implementation: str = "any"

    @property
    def label(self) -> str:
        return "/".join(self.path) or "the top-level system"


def _parse(el: ET.Element, path: tuple[str, ...], kind: str, where: str) -> _Node:
    node = _Node(path, kind, el)
    for c in el.findall("ssd:Connectors/ssd:Connector", NS):
        con = _connector(c, f"{where}: {node.label}")
        node.connectors[con.name] = con
    if kind == "component":
        ctype = el.get("type", FMU_TYPE)
        if ctype != FMU_TYPE:
            raise SspError(f"{where}: component {node.label!r} is {ctype!r}: only FMUs are "
                           "read (SSP section 5.4, Component)")  # fmt: skip
        node.implementation = el.get("implementation", "any")
        if node.implementation not in ("any", "CoSimulation", "ModelExchange"):
            raise SspError(f"{where}: component {node.label!r} asks for implementation "
                           f"{node.implementation!r}, which is not run "
                           "(SSP section 5.4)")  # fmt: skip
        node.source = _required(el, "source", where)
        return node
    for child in el.findall("ssd:Elements/*", NS):
        tag = _tag(child)
        name = _required(child, "name", where)
        if tag == "SignalDictionaryReference":
            raise SspError(f"{where}: {node.label}: element {name!r} is a signal dictionary "
                           "reference, which is not read (SSP section 5.5)")  # fmt: skip
        if tag not in ("Component", "System"):
            raise SspError(f"{where}: {node.label}: element {name!r} is a {tag}, which is "
                           "not read (SSP section 5.3.1)")  # fmt: skip
        if name in node.elements:
            raise SspError(f"{where}: {node.label}: two elements are named {name!r}")
        node.elements[name] = _parse(child, (*path, name), tag.lower(), where)
    if el.find("ssd:SignalDictionaries/*", NS) is not None:
        raise SspError(f"{where}: {node.label}: signal dictionaries are not read (SSP "
                       "section 5.3.3)")  # fmt: skip
    return node


def _walk(node: _Node) -> list[_Node]:
    out = [node]
    for e in node.elements.values():
        out.extend(_walk(e))
    return out


Target = tuple[tuple[str, ...], str]
"""(path of a system or component, connector or variable name)."""


def _resolve(node: _Node, name: str) -> list[Target]:
    """Every variable a hierarchical name denotes at ``node`` (punning: all of them,
    SSP section 5.2.3)."""
    if node.kind == "component":
        return [(node.path, name)]
    out: list[Target] = []
    if name in node.connectors:
        out.append((node.path, name))
    for ename, e in node.elements.items():
        if name.startswith(ename + ".") and len(name) > len(ename) + 1:
            out.extend(_resolve(e, name[len(ename) + 1 :]))
    return out


def _assignments(top: _Node, ar: _Archive, units: dict[str, SspUnit], where: str,
                 unused: list[str]) -> dict[Target, Value]:  # fmt: skip
    """Every bound value, precedence applied: a later binding over an earlier one at one
    level, a higher level over a lower one (SSP section 5.2.3)."""
    ranked: dict[Target, tuple[tuple[int, int], Value]] = {}
    for node in _walk(top):
        bindings = node.el.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS)
        for k, b in enumerate(bindings):
            here = f"{where}: {node.label}: parameter binding {k + 1}"
            for name, value in _binding_values(b, ar, units, here):
                targets = _resolve(node, name)
                if not targets:
                    unused.append(f"{node.label}: {name}")
                rank = (-len(node.path), k)
                for t in targets:
                    if t not in ranked or ranked[t][0] <= rank:
                        ranked[t] = (rank, value)
    return {t: v for t, (_, v) in ranked.items()}


# ---------------------------------------------------------------- connections
Endpoint = tuple[tuple[str, ...], str]


def _edges(top: _Node, where: str) -> dict[Endpoint, tuple[Endpoint, Hop]]:
    """Every SSD connection as destination -> (source, hop), the data flow found from the
    connectors' owners and kinds (SSP section 5.3.2.1)."""
    incoming: dict[Endpoint, tuple[Endpoint, Hop]] = {}
    for node in _walk(top):
        if node.kind != "system":
            continue
        for c in node.el.findall("ssd:Connections/ssd:Connection", NS):
            se, ee = c.get("startElement") or "", c.get("endElement") or ""
            sc, ec = _required(c, "startConnector", where), _required(c, "endConnector", where)
            ref = f"{where}: {node.label}: connection {se or '(system)'}.{sc} -> " \
                  f"{ee or '(system)'}.{ec}"  # fmt: skip
            if c.get("startIndices") or c.get("endIndices"):
                raise SspError(f"{ref}: array connections (indices) are not read (SSP "
                               "section 5.3.2)")  # fmt: skip
            ends = []
            for el_name, con_name in ((se, sc), (ee, ec)):
                owner = node.elements.get(el_name) if el_name else node
                if owner is None:
                    raise SspError(f"{ref}: no element {el_name!r}")
                con = owner.connectors.get(con_name)
                if con is None:
                    what = f"component {el_name!r}" if el_name else "the system"
                    if el_name and owner.kind == "system":
                        what = f"system {el_name!r}"
                    raise SspError(f"{ref}: {what} has no connector {con_name!r}")
                ends.append(("element" if el_name else "system", owner, con))
            (o1, n1, c1), (o2, n2, c2) = ends
            if c1.kind in _SOURCE_KINDS[o1] and c2.kind in _SINK_KINDS[o2]:
                src, dst = (n1.path, c1), (n2.path, c2)
            elif c2.kind in _SOURCE_KINDS[o2] and c1.kind in _SINK_KINDS[o1]:
                src, dst = (n2.path, c2), (n1.path, c1)
            else:
                raise SspError(f"{ref}: a {o1} {c1.kind} connected to a {o2} {c2.kind} is no "
                               "connection the standard allows (SSP section 5.3.2.1)")  # fmt: skip
            f, o = _transformation(c, ref)
            hop = Hop(src[1].unit, dst[1].unit, f, o,
                      c.get("suppressUnitConversion", "false") == "true")  # fmt: skip
            key = (dst[0], dst[1].name)
            if key in incoming:
                raise SspError(f"{ref}: {'/'.join(key[0]) or 'the system'}.{key[1]} already has "
                               "a connection feeding it (SSP section 5.3.2.1)")  # fmt: skip
            incoming[key] = ((src[0], src[1].name), hop)
    return incoming


def _trace(end: Endpoint, incoming: dict[Endpoint, tuple[Endpoint, Hop]],
           where: str) -> tuple[Endpoint, tuple[Hop, ...]]:  # fmt: skip
    """The ultimate source of a destination and the hops from it, in data-flow order."""
    hops: list[Hop] = []
    seen = {end}
    at = end
    while at in incoming:
        at, hop = incoming[at]
        if at in seen:
            raise SspError(f"{where}: connections form a loop through {'/'.join(at[0])}.{at[1]}")
        seen.add(at)
        hops.append(hop)
    return at, tuple(reversed(hops))


def _apply(hops: tuple[Hop, ...], value: Value, units: dict[str, SspUnit], ref: str) -> Value:
    t, v, unit = value
    if t != "Real":
        if any((h.factor, h.offset) != (1.0, 0.0) for h in hops):
            raise SspError(f"{ref}: a LinearTransformation needs a Real, not a {t}")
        return value
    x = float(v)  # type: ignore[arg-type]
    for h in hops:
        f, o = (1.0, 0.0) if h.suppress else unit_map(units, unit or h.from_unit, h.to_unit, ref)
        x = h.factor * (f * x + o) + h.offset
        unit = h.to_unit or unit
    return t, x, unit


# ---------------------------------------------------------------- flattening
def _flatten(top: _Node, ar: _Archive, units: dict[str, SspUnit], where: str,
             system: SspSystem) -> None:  # fmt: skip
    assigned = _assignments(top, ar, units, where, system.unused)
    incoming = _edges(top, where)
    nodes = {n.path: n for n in _walk(top)}
    comps: dict[tuple[str, ...], SspComponent] = {}
    for n in nodes.values():
        if n.kind == "component":
            flat = "/".join(n.path)
            comps[n.path] = SspComponent(flat, n.source, dict(n.connectors),
                                         implementation=n.implementation)  # fmt: skip
    for (path, name), value in assigned.items():
        if path in comps:
            comps[path].parameters[name] = value
    system.boundary = {
        name: (con, assigned.get(((), name)))
        for name, con in top.connectors.items()
    }
    for dst, _ in incoming.items():
        dpath, dname = dst
        owner = nodes[dpath]
        dcon = owner.connectors[dname]
        is_sink = (owner.kind == "component") or (dpath == () and dcon.kind == "output")
        if not is_sink:
            continue  # a system connector on the way
        (spath, sname), hops = _trace(dst, incoming, where)
        sowner = nodes[spath]
        ref = f"{where}: {'/'.join(spath) or system.system_name}.{sname} -> " \
              f"{'/'.join(dpath) or system.system_name}.{dname}"  # fmt: skip
        end = ("/".join(dpath), dname) if dpath else ("", dname)
        if sowner.kind == "component":
            if dcon.kind in ("parameter", "structuralParameter"):
                raise SspError(f"{ref}: a component's {sowner.connectors[sname].kind} "
                               "feeding a parameter is not read (SSP section 5.3.2.1)")  # fmt: skip
            system.connections.append(SspConnection(("/".join(spath), sname), end, hops))
            continue
        bound = assigned.get((spath, sname))
        if spath == () and owner.kind == "component" and dcon.kind not in (
            "parameter", "structuralParameter"
        ):
            system.connections.append(SspConnection(("", sname), end, hops))  # a live port
            continue
        if bound is None:
            continue  # an unbound system connector: the FMU's own start value stays
        if owner.kind == "component":
            comps[dpath].parameters[dname] = _apply(hops, bound, units, ref)
    system.components = {c.name: c for c in comps.values()}


def _fixed_step(root: ET.Element, where: str) -> float | None:
    """The step of an annotation this reader knows: zts's own, or OMSimulator's
    FixedStepMaster of the top-level system."""
    for a in root.iter(f"{{{NS['ssc']}}}Annotation"):
        if a.get("type") == "org.zts.fixed-step":
            fixed = a.find("{*}FixedStep")
            return _float_attr(fixed, "step", None, where)
    system = root.find("ssd:System", NS)
    for a in system.findall("ssd:Annotations/ssc:Annotation", NS) if system is not None else []:
        if a.get("type") == "org.openmodelica":
            fsm = a.find(".//{*}FixedStepMaster")
            if fsm is not None:
                return _float_attr(fsm, "stepSize", None, where)
    return None


def _extract(ar: _Archive, system: SspSystem, folder: str, where: str) -> None:
    """Each component's FMU written under a name of this reader's own into ``folder``."""
    written: dict[str, str] = {}
    for k, comp in enumerate(system.components.values()):
        member = check_source(comp.source, f"{where}: component {comp.name!r}", ar.members)
        if member not in written:
            stem = re.sub(r"[^A-Za-z0-9_.-]", "_", posixpath.basename(member)) or "fmu"
            target = os.path.join(folder, f"{len(written):03d}_{stem}")
            with ar.zf.open(member) as src, open(target, "xb") as dst:
                while chunk := src.read(1 << 20):
                    dst.write(chunk)
            written[member] = target
        comp.file = written[member]
        _ = k


def read_ssp(path: str | os.PathLike[str], *, extract_to: str | None = None) -> SspSystem:
    """Read (and validate) an .ssp archive, its systems flattened; with ``extract_to``, its
    FMUs are written there (``SspComponent.file``)."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise SspError(f"SSP file {path!r} does not exist")
    try:
        zf = zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        raise SspError(f"SSP file {path!r} is not a zip archive") from None
    with zf:
        ar = _Archive(zf, path)
        try:
            xml = zf.read("SystemStructure.ssd")
        except KeyError:
            raise SspError(f"{path}: no SystemStructure.ssd in the archive") from None
        where = f"{path}: SystemStructure.ssd"
        version = validate_ssd(xml, where)
        root = ET.fromstring(xml)
        sys_el = root.find("ssd:System", NS)
        assert sys_el is not None  # the schema requires it
        units: dict[str, SspUnit] = {}
        _units(root, where, units)
        top = _parse(sys_el, (), "system", where)
        de = root.find("ssd:DefaultExperiment", NS)
        system = SspSystem(
            root.get("name", sys_el.get("name", "")), {}, [], units,
            _float_attr(de, "startTime", 0.0, where), _float_attr(de, "stopTime", None, where),
            _fixed_step(root, where), "", version, sys_el.get("name", "system"),
        )  # fmt: skip
        _flatten(top, ar, units, where, system)
        if extract_to is not None:
            _extract(ar, system, extract_to, where)
            system.folder = extract_to
        else:
            for comp in system.components.values():
                check_source(comp.source, f"{where}: component {comp.name!r}", ar.members)
    return system
