"""SSP 1.0 (System Structure and Parameterization) in and out: systems of FMUs as archives.

An ``.ssp`` is a zip with ``SystemStructure.ssd`` (components, their connectors,
connections, parameter bindings, units) and resources (the FMUs, parameter files).

- ``read_ssp(path)``: the SSD of any tool, checked against the SSP 1.0 schema (shipped in
  ``cosim/engine/ssp_schema``, BSD-2-Clause, Modelica Association Project SSP), as an
  ``SspSystem``: components, connections (with linear transformations and unit
  conversions), parameter values per component, the default experiment.
- ``Master.from_ssp(path)`` (cosim.engine.master, with ``ssp_blocks`` and ``wire_ssp``
  here): a Master over FmuBlocks, one port per FMI variable (no grouping: connectors name
  variables). A connection whose units differ (same base units, other factor or offset,
  SSP 1.0 section 5.3) or that carries a LinearTransformation gets a feedthrough
  conversion block, so Gauss-Seidel order and values are kept; parameters are bound
  before initialisation, converted to the FMU variable's unit.
- ``write_ssd(system)``: SSD bytes from a plain description (the scenario export,
  cosim.experiment.ssp_export, writes its archives with it).

Only flat systems (components at the top level) are read; a nested system is refused by
name. Hand-written where fmpy's reader stops short: it applies neither the SSD's
parameter bindings nor its transformations when it simulates.
"""

from __future__ import annotations

import io
import os
import re
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, cast

from cosim.engine.blocks import Affine
from zts_fmu.errors import ZtsError

if TYPE_CHECKING:
    from cosim.engine.fmu_block import FmuBlock

__all__ = [
    "SspError",
    "SspSystem",
    "SspComponent",
    "SspConnection",
    "SspUnit",
    "read_ssp",
    "validate_ssd",
    "ssp_blocks",
    "ssp_step",
    "wire_ssp",
    "SspMasterLike",
    "SCHEMA_DIR",
]

SCHEMA_DIR = Path(__file__).resolve().parent / "ssp_schema"
_NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary",
}
_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_FMU_TYPE = "application/x-fmu-sharedlibrary"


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
    """An ssd:Component: its FMU (path inside the archive), connectors, bound parameters."""

    name: str
    source: str
    connectors: dict[str, SspConnector] = field(default_factory=dict)
    parameters: dict[str, tuple[str, object, str | None]] = field(default_factory=dict)


@dataclass(frozen=True)
class SspConnection:
    """start -> end, with end = factor * start + offset (LinearTransformation and units)."""

    start: tuple[str, str]
    end: tuple[str, str]
    factor: float = 1.0
    offset: float = 0.0
    suppress_unit_conversion: bool = False


@dataclass
class SspSystem:
    name: str
    components: dict[str, SspComponent]
    connections: list[SspConnection]
    units: dict[str, SspUnit]
    start_time: float = 0.0
    stop_time: float | None = None
    step: float | None = None  # not in SSP 1.0: an annotation if the writer left one
    folder: str = ""  # where the archive was extracted (FMU sources are relative to it)


# ---------------------------------------------------------------- schema
def validate_ssd(xml: bytes, what: str = "SystemStructure.ssd") -> None:
    """Validate SSD bytes against the SSP 1.0 schema; SspError with every problem."""
    from lxml import etree

    schema = etree.XMLSchema(etree.parse(str(SCHEMA_DIR / "SystemStructureDescription.xsd")))
    try:
        doc = etree.fromstring(xml)
    except etree.XMLSyntaxError as exc:
        raise SspError(f"{what} is not XML: {exc}") from exc
    if not schema.validate(doc):
        problems = "; ".join(
            f"line {e.line}: {e.message}" for e in list(schema.error_log)[:5]
        )
        raise SspError(f"{what} does not follow the SSP 1.0 schema: {problems}")


# ---------------------------------------------------------------- reading
def _required(el: ET.Element, name: str, where: str) -> str:
    """An attribute the SSP schema requires (the SSD is validated before it is read; a
    parameter file is not, so a missing one is still refused by name)."""
    v = el.get(name)
    if v is None:
        raise SspError(f"{where}: {el.tag.split('}')[-1]} without the required {name!r}")
    return v


def _float_attr(el, name, default=None, where: str = ""):
    v = el.get(name)
    if v is None:
        return default
    try:
        return float(v)
    except ValueError:
        raise SspError(f"{where}: {name} = {v!r} is not a number") from None


def _units(root, where) -> dict[str, SspUnit]:
    units = {}
    for u in root.findall("ssd:Units/ssc:Unit", _NS):
        b = u.find("ssc:BaseUnit", _NS)
        if b is None:
            raise SspError(f"{where}: unit {u.get('name')!r} has no BaseUnit")
        exps = tuple(int(b.get(k, "0")) for k in _BASE)
        units[u.get("name")] = SspUnit(
            u.get("name"), exps, _float_attr(b, "factor", 1.0, where),
            _float_attr(b, "offset", 0.0, where),
        )  # fmt: skip
    return units


def _connector(c) -> SspConnector:
    con = SspConnector(c.get("name"), c.get("kind"))
    for t in ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary"):
        el = c.find(f"ssc:{t}", _NS)
        if el is not None:
            con.type, con.unit = t, el.get("unit")
    return con


def _parameter_sets(element, zf: zipfile.ZipFile, where: str) -> list:
    sets = []
    for b in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", _NS):
        if b.get("type", "application/x-ssp-parameter-set") != "application/x-ssp-parameter-set":
            raise SspError(f"{where}: parameter binding of type {b.get('type')!r} is not read")
        if b.find("ssd:ParameterMapping", _NS) is not None:
            raise SspError(f"{where}: parameter mappings (.ssm) are not supported")
        prefix = b.get("prefix", "")
        src = b.get("source")
        if src is not None:
            try:
                root = ET.fromstring(zf.read(src))
            except KeyError:
                raise SspError(f"{where}: parameter file {src!r} is not in the archive") from None
            psets = [root]
        else:
            psets = b.findall("ssd:ParameterValues/ssv:ParameterSet", _NS)
        for ps in psets:
            for p in ps.findall("ssv:Parameters/ssv:Parameter", _NS):
                name = _required(p, "name", where)
                if prefix:
                    if not name.startswith(prefix):
                        continue  # SSP 1.0 5.6: only names with the prefix, prefix removed
                    name = name[len(prefix) :]
                for t in ("Real", "Integer", "Boolean", "String", "Enumeration"):
                    v = p.find(f"ssv:{t}", _NS)
                    if v is not None:
                        sets.append((name, t, v.get("value"), v.get("unit")))
                        break
                else:
                    raise SspError(f"{where}: parameter {name!r} has no value this reader knows")
    return sets


def _typed(t: str, text: str, where: str):
    try:
        if t == "Real":
            return float(text)
        if t in ("Integer", "Enumeration"):
            return int(text)
        if t == "Boolean":
            if text not in ("true", "false", "1", "0"):
                raise ValueError
            return text in ("true", "1")
        return text
    except (TypeError, ValueError):
        raise SspError(f"{where}: value {text!r} is not a {t}") from None


def read_ssp(path: str | os.PathLike, *, extract_to: str | None = None) -> SspSystem:
    """Read (and validate) an .ssp archive; FMUs are extracted to ``extract_to`` if given."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise SspError(f"SSP file {path!r} does not exist")
    try:
        zf = zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        raise SspError(f"SSP file {path!r} is not a zip archive") from None
    with zf:
        try:
            xml = zf.read("SystemStructure.ssd")
        except KeyError:
            raise SspError(f"{path}: no SystemStructure.ssd in the archive") from None
        validate_ssd(xml, f"{path}: SystemStructure.ssd")
        root = ET.fromstring(xml)
        where = f"{path}: SystemStructure.ssd"
        system = root.find("ssd:System", _NS)
        assert system is not None  # the schema requires it
        units = _units(root, where)
        comps: dict[str, SspComponent] = {}
        for c in system.findall("ssd:Elements/*", _NS):
            tag = c.tag.split("}")[1]
            if tag != "Component":
                raise SspError(
                    f"{where}: element {c.get('name')!r} is a {tag}: only components of a "
                    "flat system are read"
                )
            ctype = c.get("type", _FMU_TYPE)
            if ctype != _FMU_TYPE:
                raise SspError(f"{where}: component {c.get('name')!r} is {ctype!r}, not an FMU")
            comp = SspComponent(_required(c, "name", where), _required(c, "source", where))
            for con in c.findall("ssd:Connectors/ssd:Connector", _NS):
                comp.connectors[_required(con, "name", where)] = _connector(con)
            for name, t, value, unit in _parameter_sets(c, zf, f"{where}: {comp.name}"):
                comp.parameters[name] = (t, _typed(t, value, f"{where}: {comp.name}.{name}"),
                                         unit)  # fmt: skip
            comps[comp.name] = comp
        # system-level bindings name "component.variable"
        for name, t, value, unit in _parameter_sets(system, zf, where):
            cname, _, var = name.partition(".")
            if cname not in comps or not var:
                raise SspError(f"{where}: system parameter {name!r} names no component")
            comps[cname].parameters[var] = (t, _typed(t, value, f"{where}: {name}"), unit)
        for con in system.findall("ssd:Connectors/ssd:Connector", _NS):
            raise SspError(
                f"{where}: the system has connector {con.get('name')!r}: system-level inputs "
                "and outputs are not supported (connect components directly)"
            )
        conns = []
        for c in system.findall("ssd:Connections/ssd:Connection", _NS):
            keys = ("startElement", "startConnector", "endElement", "endConnector")
            se, sc_, ee, ec = (c.get(k) for k in keys)
            ref = f"{where}: connection {se}.{sc_} -> {ee}.{ec}"
            for el, cn in ((se, sc_), (ee, ec)):
                if el not in comps:
                    raise SspError(f"{ref}: no component {el!r}")
                if cn not in comps[el].connectors:
                    raise SspError(f"{ref}: component {el!r} has no connector {cn!r}")
            assert se is not None and sc_ is not None and ee is not None and ec is not None
            factor, offset = 1.0, 0.0
            lt = c.find("ssc:LinearTransformation", _NS)
            if lt is not None:
                factor = _float_attr(lt, "factor", 1.0, ref)
                offset = _float_attr(lt, "offset", 0.0, ref)
            for other in ("BooleanMappingTransformation", "IntegerMappingTransformation",
                          "EnumerationMappingTransformation"):  # fmt: skip
                if c.find(f"ssc:{other}", _NS) is not None:
                    raise SspError(f"{ref}: {other} is not supported")
            suppress = c.get("suppressUnitConversion", "false") == "true"
            conns.append(SspConnection((se, sc_), (ee, ec), factor, offset, suppress))
        de = root.find("ssd:DefaultExperiment", _NS)
        start = _float_attr(de, "startTime", 0.0, where) if de is not None else 0.0
        stop = _float_attr(de, "stopTime", None, where) if de is not None else None
        step = None
        for a in root.iter(f"{{{_NS['ssc']}}}Annotation"):
            if a.get("type") == "org.zts.fixed-step":
                fixed = a.find("{*}FixedStep")
                step = _float_attr(fixed, "step", None, where) if fixed is not None else None
        folder = ""
        if extract_to is not None:
            for comp in comps.values():
                if comp.source is None or re.match(r"^[a-z]+:", comp.source):
                    raise SspError(
                        f"{where}: component {comp.name!r} source {comp.source!r}: only FMUs "
                        "inside the archive are read"
                    )
                try:
                    zf.extract(comp.source, extract_to)
                except KeyError:
                    raise SspError(
                        f"{where}: component {comp.name!r}: {comp.source!r} is not in the archive"
                    ) from None
            folder = extract_to
    return SspSystem(root.get("name", system.get("name", "")), comps, conns, units,
                     start, stop, step, folder)  # fmt: skip


# ---------------------------------------------------------------- units
def _unit_map(units, a: str | None, b: str | None, ref: str) -> tuple[float, float]:
    """(factor, offset) taking a value in unit a to unit b (SSP 1.0 5.3: same base units)."""
    if not a or not b or a == b:
        return 1.0, 0.0
    if a not in units or b not in units:
        return 1.0, 0.0  # a unit without a definition: its name is all there is
    ua, ub = units[a], units[b]
    if ua.exponents != ub.exponents:
        raise SspError(f"{ref}: unit {a!r} cannot be converted to {b!r} (other base units)")
    # SI = fa v + oa = fb w + ob  =>  w = (fa / fb) v + (oa - ob) / fb
    return ua.factor / ub.factor, (ua.offset - ub.offset) / ub.factor


class SspMasterLike(Protocol):
    """What wiring an SSP needs of the master (cosim.engine.master.Master)."""

    blocks: dict[str, Any]

    def add(self, block: Any) -> Any: ...
    def connect(self, src: str, dst: str) -> None: ...
    def record(self, *refs: str) -> None: ...


def ssp_blocks(path: str | os.PathLike[str], sysd: SspSystem, folder: str) -> list[FmuBlock]:
    """One FmuBlock per component of an archive extracted into ``folder``, its SSD parameter
    values bound (converted to the FMU variable's unit, SSP 1.0 section 5.3).

    A failure closes the blocks made so far and raises.
    """
    from cosim.engine.fmu_block import FmuBlock

    blocks: list[FmuBlock] = []
    try:
        for comp in sysd.components.values():
            fmu_path = os.path.join(folder, comp.source)
            blk = FmuBlock(fmu_path, comp.name, group_vectors=False)
            blocks.append(blk)
            variables = {v.name: v for v in blk.model_description.modelVariables}
            params = {}
            for name, (t, value, unit) in comp.parameters.items():
                var = variables.get(name)
                if var is None:
                    raise SspError(f"{path}: parameter {comp.name}.{name}: the FMU has no "
                                   "such variable")  # fmt: skip
                if t == "Real" and unit:
                    f, o = _unit_map(sysd.units, unit, var.unit or unit,
                                     f"{path}: parameter {comp.name}.{name}")  # fmt: skip
                    value = f * cast(float, value) + o  # a Real parameter's value
                params[name] = value
            blk.close()
            blocks.pop()
            blk = FmuBlock(fmu_path, comp.name, group_vectors=False, parameters=params)
            blocks.append(blk)
    except BaseException:
        for blk in blocks:
            blk.close()
        raise
    return blocks


def ssp_step(path: str | os.PathLike[str], sysd: SspSystem, blocks: Sequence[FmuBlock],
             h: float | None) -> float:  # fmt: skip
    """The communication step: ``h``, else the SSD's fixed-step annotation, else the FMUs'
    common default-experiment step (an SspError if they differ or none gives one)."""
    if h is not None:
        return h
    if sysd.step is not None:
        return sysd.step
    steps = []
    for blk in blocks:
        de = blk.model_description.defaultExperiment
        if de is not None and de.stepSize is not None:
            steps.append(float(de.stepSize))
    if not steps:
        raise SspError(f"{path}: no step size in the SSD or the FMUs: give one")
    if max(steps) - min(steps) > 1e-12 * max(steps):
        raise SspError(f"{path}: the FMUs' default steps differ ({sorted(set(steps))} s):"
                       " give one")  # fmt: skip
    return steps[0]


def wire_ssp(m: SspMasterLike, path: str | os.PathLike[str], sysd: SspSystem) -> None:
    """Connect the SSD's connections in ``m`` (whose blocks are the components), each with a
    conversion block where units differ or a LinearTransformation applies; every connected
    output is recorded as "component.variable"."""
    for k, c in enumerate(sysd.connections):
        sc = sysd.components[c.start[0]].connectors[c.start[1]]
        ec = sysd.components[c.end[0]].connectors[c.end[1]]
        ref = f"{path}: connection {c.start[0]}.{c.start[1]} -> {c.end[0]}.{c.end[1]}"
        src = m.blocks[c.start[0]].output_ports.get(c.start[1])
        dst = m.blocks[c.end[0]].input_ports.get(c.end[1])
        f, o = c.factor, c.offset
        if not c.suppress_unit_conversion:
            su = sc.unit or (src.unit if src is not None else None)
            eu = ec.unit or (dst.unit if dst is not None else None)
            uf, uo = _unit_map(sysd.units, su, eu, ref)
            # the transformation works in the start connector's unit (SSP 1.0 5.3.3)
            f, o = f * uf, o * uf + uo
        s_ref = f"{c.start[0]}.{c.start[1]}"
        e_ref = f"{c.end[0]}.{c.end[1]}"
        if f == 1.0 and o == 0.0:
            m.connect(s_ref, e_ref)
        else:
            if src is None or src.type != "Float64":
                raise SspError(f"{ref}: a transformation or unit conversion needs a Real")
            conv = m.add(Affine(f"ssp_conversion_{k}", f, o,
                                 unit=dst.unit if dst is not None else ""))  # fmt: skip
            m.connect(s_ref, f"{conv.name}.u")
            m.connect(f"{conv.name}.y", e_ref)
        m.record(s_ref)


# ---------------------------------------------------------------- writing
def _el(parent, tag, **attrs):
    prefix, name = tag.split(":")
    e = ET.SubElement(parent, f"{{{_NS[prefix]}}}{name}")
    for k, v in attrs.items():
        if v is not None:
            e.set(k, str(v))
    return e


def _unit_exponents(unit: str) -> tuple[int, ...]:
    from zts_fmu.fmu.table import unit_exponents

    exps = unit_exponents(unit)
    return tuple(int(exps.get(k, 0)) for k in _BASE)


def write_ssd(system: dict) -> bytes:
    """SSD bytes from a plain description (components, connections, units, parameters).

    ``system``: {"name", "stop_time", "step", "units": [unit strings], "components":
    [{"name", "source", "connectors": [(name, kind, type, unit)], "parameters":
    [(name, type, value, unit)]}], "connections": [(start el, start con, end el, end con)]}
    """
    for p, uri in _NS.items():
        ET.register_namespace(p, uri)
    root = ET.Element(f"{{{_NS['ssd']}}}SystemStructureDescription",
                      {"version": "1.0", "name": system["name"],
                       "generationTool": "zts ssp export"})  # fmt: skip
    sysel = _el(root, "ssd:System", name=system["name"])
    elements = _el(sysel, "ssd:Elements")
    for comp in system["components"]:
        c = _el(elements, "ssd:Component", name=comp["name"], source=comp["source"],
                type=_FMU_TYPE)  # fmt: skip
        cons = _el(c, "ssd:Connectors")
        for name, kind, typ, unit in comp["connectors"]:
            con = _el(cons, "ssd:Connector", name=name, kind=kind)
            _el(con, f"ssc:{typ}", unit=unit if typ == "Real" else None)
        if comp.get("parameters"):
            pb = _el(_el(c, "ssd:ParameterBindings"), "ssd:ParameterBinding")
            ps = _el(_el(pb, "ssd:ParameterValues"), "ssv:ParameterSet", version="1.0",
                     name=f"{comp['name']} parameters")  # fmt: skip
            params = _el(ps, "ssv:Parameters")
            for name, typ, value, unit in comp["parameters"]:
                p = _el(params, "ssv:Parameter", name=name)
                if typ == "Boolean":
                    value = "true" if value else "false"
                elif typ == "Real":
                    value = repr(float(value))
                _el(p, f"ssv:{typ}", value=value, unit=unit if typ == "Real" else None)
    conns = _el(sysel, "ssd:Connections")
    for se, sc_, ee, ec in system["connections"]:
        _el(conns, "ssd:Connection", startElement=se, startConnector=sc_, endElement=ee,
            endConnector=ec)  # fmt: skip
    ann = _el(_el(sysel, "ssd:Annotations"), "ssc:Annotation", type="org.zts.fixed-step")
    fs = ET.SubElement(ann, "FixedStep")
    fs.set("step", repr(float(system["step"])))
    units = _el(root, "ssd:Units")
    for u in sorted(set(system["units"])):
        exps = _unit_exponents(u)
        unit = _el(units, "ssc:Unit", name=u)
        _el(unit, "ssc:BaseUnit", **{k: e for k, e in zip(_BASE, exps, strict=True) if e})
    _el(root, "ssd:DefaultExperiment", startTime="0.0", stopTime=repr(float(system["stop_time"])))
    buf = io.BytesIO()
    ET.ElementTree(root).write(buf, encoding="UTF-8", xml_declaration=True)
    return buf.getvalue()


