"""SSP in and out: systems of FMUs as archives, run by the master.

An ``.ssp`` is a zip with ``SystemStructure.ssd`` (systems, components, their connectors,
connections, parameter bindings, units) and resources (the FMUs, parameter files).

- ``read_ssp(path)`` (cosim.engine.ssp_read): the SSD of any tool, checked against the SSP
  1.0 schema (shipped in ``cosim/engine/ssp_schema``, BSD-2-Clause, Modelica Association
  Project SSP; SSP 2.0 files where they use only what 1.0 has), nested systems flattened,
  as an ``SspSystem``: components, data paths (with linear transformations and unit
  conversions), bound values per component, the top-level system's connectors, the
  default experiment.
- ``Master.from_ssp(path)`` (cosim.engine.master, with ``ssp_blocks`` and ``wire_ssp``
  here): a Master over FmuBlocks, one port per FMI variable (no grouping: connectors name
  variables). A data path whose units differ (same base units, other factor or offset) or
  that carries a LinearTransformation gets a feedthrough conversion block, so Gauss-Seidel
  order and values are kept; bound values are set before initialisation, converted to the
  FMU variable's unit (parameters as parameters, inputs as their start values). The
  top-level system's inputs and parameters are outputs of a ``SystemConnectors`` block
  named after the system, its outputs inputs of it (recorded).
- ``write_ssd(system)``: SSD bytes from a plain description (the scenario export,
  cosim.experiment.ssp_export, writes its archives with it).

Hand-written where fmpy's reader stops short: it applies neither the SSD's parameter
bindings nor its transformations when it simulates, and reads no nested system.
"""

from __future__ import annotations

import io
import logging
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol, cast

from cosim.engine.blocks import Affine
from cosim.engine.ssp_read import (
    BASE_UNITS,
    FMU_TYPE,
    NS,
    SCHEMA_DIR,
    Hop,
    SspComponent,
    SspConnection,
    SspConnector,
    SspError,
    SspSystem,
    SspUnit,
    read_ssp,
    unit_map,
    validate_ssd,
)
from zts_fmu.blocks.contract import Block, Port, StepStatus

if TYPE_CHECKING:
    from cosim.engine.fmu_block import FmuBlock

__all__ = [
    "SspError",
    "SspSystem",
    "SspComponent",
    "SspConnection",
    "SspConnector",
    "SspUnit",
    "Hop",
    "read_ssp",
    "validate_ssd",
    "ssp_blocks",
    "ssp_step",
    "wire_ssp",
    "SystemConnectors",
    "SspMasterLike",
    "SCHEMA_DIR",
    "write_ssd",
    "write_flat_ssp",
]

log = logging.getLogger("cosim.engine.ssp")
_NS = NS
_BASE = BASE_UNITS
_FMU_TYPE = FMU_TYPE
_PORT_TYPES = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Int32",
               "Boolean": "Boolean", "String": "String"}  # fmt: skip


class SspMasterLike(Protocol):
    """What wiring an SSP needs of the master (cosim.engine.master.Master)."""

    blocks: dict[str, Any]

    def add(self, block: Any) -> Any: ...
    def connect(self, src: str, dst: str) -> None: ...
    def record(self, *refs: str) -> None: ...


class SystemConnectors(Block):
    """The top-level system's own connectors as a block: its inputs and parameters are
    outputs holding their bound values (0 where none is bound), its outputs are inputs
    (what the system puts out, recorded)."""

    def __init__(self, name: str, boundary: dict[str, tuple[SspConnector, Any]]) -> None:
        outs: dict[str, Port] = {}
        ins: dict[str, Port] = {}
        self._values: dict[str, object] = {}
        for cname, (con, value) in boundary.items():
            ptype = _PORT_TYPES.get(con.type or "Real")
            if ptype is None:
                continue
            if con.kind == "output":
                ins[cname] = Port(1, default=(0,) if ptype != "String" else ("",),
                                  unit=con.unit or "", type=ptype)  # fmt: skip
            elif con.kind in ("input", "parameter", "structuralParameter"):
                outs[cname] = Port(1, unit=con.unit or "", type=ptype)
                # a bound value: (SSP type, value, unit), converted to the connector's unit
                self._values[cname] = None if value is None else value[1]
        super().__init__(name, input_ports=ins, output_ports=outs)

    def reset(self) -> None:
        for cname, value in self._values.items():
            if value is not None:
                self.outputs[cname][0] = value

    def step(self, n: int, h: float) -> int:
        return StepStatus.OK


def ssp_blocks(path: str | os.PathLike[str], sysd: SspSystem, folder: str, *,
               validate: bool = True) -> list[FmuBlock]:  # fmt: skip
    """One FmuBlock per component of an archive read with ``extract_to=folder``, its bound
    values set: parameters before initialisation, inputs as start values, converted to the
    FMU variable's unit (SSP section 4). A bound name the FMU has no settable variable for
    is ignored, as SSP section 5.2.3 says, and listed in ``sysd.unused``.

    ``validate`` False runs FMUs whose modelDescription fails fmpy's validation (logged).
    A failure closes the blocks made so far and raises.
    """
    from cosim.engine.fmu_block import FmuBlock, FmuError, _model_description

    blocks: list[FmuBlock] = []
    try:
        for comp in sysd.components.values():
            if comp.file is None or not os.path.isfile(comp.file):
                raise SspError(f"{path}: component {comp.name!r} was not extracted")
            try:
                md = _model_description(comp.file, validate)
            except FmuError as exc:
                raise SspError(f"{path}: component {comp.name!r} ({comp.source!r}): {exc}"
                               + ("" if not validate else "; --no-fmu-validation runs it "
                                  "anyway")) from exc  # fmt: skip
            variables = {v.name: v for v in md.modelVariables}
            params: dict[str, object] = {}
            starts: dict[str, object] = {}
            for name, (t, value, unit) in comp.parameters.items():
                var = variables.get(name)
                if var is None or var.causality not in ("parameter", "structuralParameter",
                                                        "input"):  # fmt: skip
                    why = "no such variable" if var is None else f"causality {var.causality}"
                    sysd.unused.append(f"{comp.name}: {name} ({why})")
                    continue
                if t == "Real" and unit:
                    f, o = unit_map(sysd.units, unit, var.unit or unit,
                                    f"{path}: parameter {comp.name}.{name}")  # fmt: skip
                    value = f * cast(float, value) + o  # a Real parameter's value
                if t == "Enumeration" and isinstance(value, str):
                    value = _enumeration_value(var, value, f"{path}: {comp.name}.{name}")
                (starts if var.causality == "input" else params)[name] = value
            try:
                iface = "model-exchange" if comp.implementation == "ModelExchange" else "auto"
                blk = FmuBlock(comp.file, comp.name, group_vectors=False, parameters=params,
                               interface=iface, validate=validate)  # fmt: skip
            except FmuError as exc:
                raise SspError(f"{path}: component {comp.name!r}: {exc}") from exc
            blocks.append(blk)
            for name, value in starts.items():
                blk.set_input(name, cast(Any, value))
        for item in sysd.unused:
            log.warning("%s: bound value %s applies to nothing: ignored (SSP section 5.2.3)",
                        path, item)  # fmt: skip
    except BaseException:
        for blk in blocks:
            blk.close()
        raise
    return blocks


def _enumeration_value(var: Any, item: str, ref: str) -> int:
    """An SSV enumeration item name as the FMU variable's number (its declared type)."""
    items = getattr(getattr(var, "declaredType", None), "items", None) or []
    for it in items:
        if it.name == item:
            return int(it.value)
    names = ", ".join(it.name for it in items) or "none declared"
    raise SspError(f"{ref}: enumeration item {item!r} is not one of the variable's ({names})")


def ssp_step(path: str | os.PathLike[str], sysd: SspSystem, blocks: Sequence[Any],
             h: float | None) -> float:  # fmt: skip
    """The communication step: ``h``, else the SSD's fixed-step annotation (zts's own or
    OMSimulator's FixedStepMaster), else the FMUs' common default-experiment step (an
    SspError if they differ or none gives one)."""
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


def _path_map(sysd: SspSystem, hops: tuple[Hop, ...], first: str | None, last: str | None,
              ref: str) -> tuple[float, float]:  # fmt: skip
    """(factor, offset) of a data path: each hop's unit conversion, then its transformation
    (SSP section 5.3.2); the outer units fall back to the FMU variables' (first, last)."""
    f, o = 1.0, 0.0
    n = len(hops)
    for k, hop in enumerate(hops):
        a = hop.from_unit or (first if k == 0 else None)
        b = hop.to_unit or (last if k == n - 1 else None)
        uf, uo = (1.0, 0.0) if hop.suppress else unit_map(sysd.units, a, b, ref)
        # x -> hop.factor (uf x + uo) + hop.offset, after the path so far (f x + o)
        f, o = hop.factor * uf * f, hop.factor * (uf * o + uo) + hop.offset
    return f, o


def wire_ssp(m: SspMasterLike, path: str | os.PathLike[str], sysd: SspSystem,
             boundary: str | None = None) -> None:  # fmt: skip
    """Connect the flattened system's data paths in ``m`` (whose blocks are the components
    and, named ``boundary``, the SystemConnectors block), each with a conversion block where
    units differ or a LinearTransformation applies; every connected output, and every
    output of the top-level system, is recorded."""
    for k, c in enumerate(sysd.connections):
        sb = c.start[0] or boundary or ""
        eb = c.end[0] or boundary or ""
        s_ref, e_ref = f"{sb}.{c.start[1]}", f"{eb}.{c.end[1]}"
        ref = f"{path}: connection {s_ref} -> {e_ref}"
        src = m.blocks[sb].output_ports.get(c.start[1])
        dst = m.blocks[eb].input_ports.get(c.end[1])
        if src is None:
            raise SspError(f"{ref}: {sb!r} has no output {c.start[1]!r}")
        if dst is None:
            raise SspError(f"{ref}: {eb!r} has no input {c.end[1]!r}")
        f, o = _path_map(sysd, c.hops, src.unit or None, dst.unit or None, ref)
        renamed = bool(src.unit and dst.unit and src.unit != dst.unit)  # "N.m" -> "Nm"
        if f == 1.0 and o == 0.0 and not renamed:
            m.connect(s_ref, e_ref)
        else:
            if src.type not in ("Float64", "Float32"):
                raise SspError(f"{ref}: a transformation or unit conversion needs a Real")
            conv = m.add(Affine(f"ssp_conversion_{k}", f, o, unit=dst.unit))
            m.connect(s_ref, f"{conv.name}.u")
            m.connect(f"{conv.name}.y", e_ref)
        m.record(s_ref)
        if eb == boundary:
            m.record(e_ref)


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


def _parameter_values(parent: ET.Element, name: str, params: list) -> None:
    pb = _el(_el(parent, "ssd:ParameterBindings"), "ssd:ParameterBinding")
    ps = _el(_el(pb, "ssd:ParameterValues"), "ssv:ParameterSet", version="1.0", name=name)
    el = _el(ps, "ssv:Parameters")
    for pname, typ, value, unit in params:
        p = _el(el, "ssv:Parameter", name=pname)
        if typ == "Boolean":
            value = "true" if value else "false"
        elif typ == "Real":
            value = repr(float(value))
        _el(p, f"ssv:{typ}", value=value, unit=unit if typ == "Real" else None)


def write_ssd(system: dict) -> bytes:
    """SSD bytes from a plain description (components, connections, units, parameters).

    ``system``: {"name", "stop_time", "step", "units": [unit strings], "components":
    [{"name", "source", "connectors": [(name, kind, type, unit)], "parameters":
    [(name, type, value, unit)]}], "connections": [(start el, start con, end el, end con)
    or the same with (factor, offset) after them, written as a LinearTransformation with
    unit conversion suppressed; an element "" is the system]}, optionally "connectors"
    and "parameters" of the system itself, as a component's.
    """
    for p, uri in _NS.items():
        ET.register_namespace(p, uri)
    root = ET.Element(f"{{{_NS['ssd']}}}SystemStructureDescription",
                      {"version": "1.0", "name": system["name"],
                       "generationTool": "zts ssp export"})  # fmt: skip
    sysel = _el(root, "ssd:System", name=system["name"])
    if system.get("connectors"):
        cons = _el(sysel, "ssd:Connectors")
        for name, kind, typ, unit in system["connectors"]:
            con = _el(cons, "ssd:Connector", name=name, kind=kind)
            _el(con, f"ssc:{typ}", unit=unit if typ == "Real" else None)
    if system.get("parameters"):
        _parameter_values(sysel, f"{system['name']} parameters", system["parameters"])
    elements = _el(sysel, "ssd:Elements")
    for comp in system["components"]:
        c = _el(elements, "ssd:Component", name=comp["name"], source=comp["source"],
                type=_FMU_TYPE, implementation=comp.get("implementation"))  # fmt: skip
        cons = _el(c, "ssd:Connectors")
        for name, kind, typ, unit in comp["connectors"]:
            con = _el(cons, "ssd:Connector", name=name, kind=kind)
            _el(con, f"ssc:{typ}", unit=unit if typ == "Real" else None)
        if comp.get("parameters"):
            _parameter_values(c, f"{comp['name']} parameters", comp["parameters"])
    conns = _el(sysel, "ssd:Connections") if system["connections"] else None
    for se, sc_, ee, ec, *transform in system["connections"]:
        c = _el(conns, "ssd:Connection", startElement=se or None, startConnector=sc_,
                endElement=ee or None, endConnector=ec)  # fmt: skip
        if transform:
            c.set("suppressUnitConversion", "true")
            f, o = transform[0]
            _el(c, "ssc:LinearTransformation", factor=repr(float(f)), offset=repr(float(o)))
    ann = _el(_el(sysel, "ssd:Annotations"), "ssc:Annotation", type="org.zts.fixed-step")
    fs = ET.SubElement(ann, "FixedStep")
    fs.set("step", repr(float(system["step"])))
    units = _el(root, "ssd:Units")
    for u in sorted(set(system["units"])) or ["1"]:
        exps = _unit_exponents(u)
        unit = _el(units, "ssc:Unit", name=u)
        _el(unit, "ssc:BaseUnit", **{k: e for k, e in zip(_BASE, exps, strict=True) if e})
    _el(root, "ssd:DefaultExperiment", startTime="0.0", stopTime=repr(float(system["stop_time"])))
    buf = io.BytesIO()
    ET.ElementTree(root).write(buf, encoding="UTF-8", xml_declaration=True)
    return buf.getvalue()




def write_flat_ssp(sysd: SspSystem, out: str | os.PathLike[str], *, step: float,
                   stop_time: float) -> None:  # fmt: skip
    """A flattened system (read with ``extract_to``) as a flat SSP 1.0 archive: every
    component at the top with its bound values inline (in the FMU variables' units), every
    data path one connection whose LinearTransformation is the path's conversions and
    transformations composed (unit conversion suppressed), the top-level system's
    connectors and values kept. Running it must give the nested system's traces."""
    import zipfile

    from fmpy import read_model_description

    comps: list[dict[str, Any]] = []
    conns: list[tuple[Any, ...]] = []
    var_units: dict[tuple[str, str], str | None] = {}
    for comp in sysd.components.values():
        assert comp.file is not None, "read the archive with extract_to first"
        params: list[tuple[str, str, Any, None]] = []
        md = read_model_description(comp.file, validate=False)
        variables = {v.name: v for v in md.modelVariables}
        for v in md.modelVariables:
            var_units[(comp.name, v.name)] = v.unit
        for name, (t, value, unit) in comp.parameters.items():
            var = variables.get(name)
            if var is None or var.causality not in ("parameter", "structuralParameter", "input"):
                continue
            if t == "Real" and unit:
                f, o = unit_map(sysd.units, unit, var.unit or unit, f"parameter {name}")
                value = f * cast(float, value) + o
            params.append((name, "Integer" if t == "Enumeration" else t, value, None))
        cons = [(c.name, c.kind, "Integer" if c.type == "Enumeration" else (c.type or "Real"),
                 None) for c in comp.connectors.values()]  # fmt: skip
        comps.append({"name": comp.name, "source": f"resources/{len(comps):03d}.fmu",
                      "connectors": cons, "parameters": params, "file": comp.file,
                      "implementation": None if comp.implementation == "any"
                      else comp.implementation})  # fmt: skip
    for c in sysd.connections:
        first = var_units.get(c.start) or (sysd.boundary[c.start[1]][0].unit if not c.start[0]
                                            else None)  # fmt: skip
        last = var_units.get(c.end) or (sysd.boundary[c.end[1]][0].unit if not c.end[0]
                                        else None)  # fmt: skip
        f, o = _path_map(sysd, c.hops, first, last, f"connection {c.start} -> {c.end}")
        conns.append((c.start[0], c.start[1], c.end[0], c.end[1], (f, o)))
    boundary = [(n, con.kind, "Integer" if con.type == "Enumeration" else (con.type or "Real"),
                 None) for n, (con, _v) in sysd.boundary.items()]  # fmt: skip
    values = [(n, "Integer" if v[0] == "Enumeration" else v[0], v[1], None)
              for n, (_con, v) in sysd.boundary.items() if v is not None]  # fmt: skip
    xml = write_ssd({"name": sysd.system_name or "flat", "stop_time": stop_time, "step": step,
                     "units": [], "components": comps, "connections": conns,
                     "connectors": boundary, "parameters": values})  # fmt: skip
    validate_ssd(xml)
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", xml)
        for entry in comps:
            zf.write(entry["file"], entry["source"])
