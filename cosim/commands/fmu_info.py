"""`zts fmu info FMU [--scenario S.toml] [--json]`: what an FMU is and what zts would map.

    zts fmu info plant.fmu
    zts fmu info plant.fmu --scenario my_plant.toml --json

Like ``fmpy info``: the FMI version, model name, interfaces and their capabilities, the
default experiment, the platforms it has binaries for, the unit definitions and every
variable (causality, variability, type, unit, start, description). Then what a run would
bind as its plant: the scenario's ``[plant.ports]`` (the project's plant FMU names without
--scenario) checked against the variables as ``zts run`` checks them (name, causality,
Real type, unit): each signal's variables, or why it does not fit.
"""

from __future__ import annotations

import argparse
import os
import sys
import zipfile
from typing import Any

from cosim.commands.common import CliError
from cosim.output import strict_json

__all__ = ["register", "run", "fmu_info"]

MAX_SHOWN = 200  # variables printed (every one goes into --json)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``info`` to the ``zts fmu`` group."""
    p = subparsers.add_parser(
        "info",
        help="variables, units, capabilities of an FMU, and what zts would map",
        description="Read an FMU's modelDescription.xml (fmpy) and print its FMI version, "
        "interfaces and capabilities, platforms, units and variables, then the [plant.ports] "
        "map a run would bind it with (the scenario's, or the project's plant FMU names) "
        "checked against them.",
    )
    p.add_argument("fmu", metavar="FMU", help="the .fmu file")
    p.add_argument(
        "--scenario",
        metavar="SCENARIO.toml",
        help="check this scenario's [plant.ports] and plant.absolute (default: built in)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def _interfaces(md: Any) -> dict[str, dict[str, Any]]:
    out = {}
    for label, it in (("co-simulation", md.coSimulation), ("model exchange", md.modelExchange)):
        if it is None:
            continue
        caps = {}
        for key in ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate",
                    "canGetAndSetFMUState", "canSerializeFMUstate", "canSerializeFMUState",
                    "providesDirectionalDerivative", "providesDirectionalDerivatives",
                    "needsExecutionTool", "canInterpolateInputs", "maxOutputDerivativeOrder",
                    "canBeInstantiatedOnlyOncePerProcess"):  # fmt: skip
            if hasattr(it, key):
                caps[key] = getattr(it, key)
        out[label] = {"modelIdentifier": it.modelIdentifier, **caps}
    return out


def _platforms(path: str) -> list[str]:
    with zipfile.ZipFile(path) as zf:
        parts = [n.split("/") for n in zf.namelist() if n.startswith("binaries/")]
    return sorted({p[1] for p in parts if len(p) >= 3 and p[1]})


def _mapping(md: Any, path: str, scenario: str | None) -> dict[str, Any]:
    """What a run would bind: signal -> variables, or the reason it does not fit."""
    from cosim.experiment.plant_ports import PLANT_SIGNALS, PlantError
    from cosim.experiment.plants import ports_against
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.setup import settings_of

    sc = load_scenario(scenario)
    plant = settings_of(sc).plant
    ports = {k: dict(v) for k, v in plant.ports.items()}
    result: dict[str, Any] = {
        "scenario": sc.source,
        "absolute": plant.absolute,
        "ports": {s: {"direction": PLANT_SIGNALS[s][0], "unit": p["unit"], "pattern": p["name"]}
                  for s, p in ports.items()},  # fmt: skip
    }
    try:
        names = ports_against(md, ports, path)
    except PlantError as exc:
        result.update(fits=False, problem=" ".join(str(exc).split()))
        return result
    for sig, vars_ in names.items():
        result["ports"][sig]["variables"] = vars_
    result["fits"] = True
    return result


def fmu_info(path: str, scenario: str | None = None) -> dict[str, Any]:
    """The description of :mod:`this command <cosim.commands.fmu_info>` as a dict."""
    from fmpy import read_model_description

    if not os.path.isfile(path):
        raise CliError(f"FMU {path!r}: no such file")
    if not zipfile.is_zipfile(path):
        raise CliError(f"FMU {path!r}: not an FMU (an FMU is a ZIP archive)")
    try:
        md = read_model_description(path, validate=False)
    except Exception as exc:  # fmpy raises what the XML parser and its own checks raise
        raise CliError(f"FMU {path!r}: cannot read its modelDescription.xml: {exc}") from None
    de = md.defaultExperiment
    units = []
    for u in md.unitDefinitions:
        bu = u.baseUnit
        keep = {"factor": 1.0, "offset": 0.0}  # shown where not these defaults
        base = {} if bu is None else {
            k: getattr(bu, k)
            for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")
            if getattr(bu, k, 0) and getattr(bu, k) != keep.get(k)
        }
        units.append({"name": u.name, "base_unit": base})
    variables = [
        {"name": v.name, "valueReference": v.valueReference, "causality": v.causality,
         "variability": v.variability, "type": v.type, "unit": v.unit or v.declaredType
         and getattr(v.declaredType, "unit", None), "start": v.start,
         "description": v.description}  # fmt: skip
        for v in md.modelVariables
    ]
    return {
        "path": path,
        "fmiVersion": md.fmiVersion,
        "modelName": md.modelName,
        "description": md.description,
        "generationTool": md.generationTool,
        "interfaces": _interfaces(md),
        "platforms": _platforms(path),
        "defaultExperiment": None if de is None else {
            "startTime": de.startTime, "stopTime": de.stopTime, "stepSize": de.stepSize},
        "unitDefinitions": units,
        "variables": variables,
        "zts_plant_mapping": _mapping(md, path, scenario),
    }  # fmt: skip


def _lines(info: dict[str, Any]) -> list[str]:
    lines = [
        f"{info['path']}: FMI {info['fmiVersion']}, model {info['modelName']!r}"
        + (f" ({info['generationTool']})" if info["generationTool"] else ""),
    ]
    if info["description"]:
        lines.append(f"  {info['description']}")
    for label, caps in info["interfaces"].items():
        flags = ", ".join(f"{k}={v}" for k, v in caps.items() if k != "modelIdentifier")
        lines.append(f"{label}: {caps['modelIdentifier']}; {flags}")
    lines.append("platforms: " + (", ".join(info["platforms"]) or "none (sources only?)"))
    de = info["defaultExperiment"]
    if de:
        lines.append(f"default experiment: start {de['startTime']}, stop {de['stopTime']}, "
                     f"step {de['stepSize']}")  # fmt: skip
    if info["unitDefinitions"]:
        lines.append("units: " + "; ".join(
            u["name"] + (" = " + " ".join(f"{k}={v}" for k, v in u["base_unit"].items())
                         if u["base_unit"] else "") for u in info["unitDefinitions"]))  # fmt: skip
    vs = info["variables"]
    lines.append(f"{len(vs)} variables:")
    lines.append(f"  {'name':<28} {'causality':<11} {'variability':<11} {'type':<8} "
                 f"{'unit':<8} {'start':<12} description")  # fmt: skip
    for v in vs[:MAX_SHOWN]:
        start = "" if v["start"] is None else str(v["start"])[:12]
        lines.append(f"  {v['name']:<28} {v['causality']:<11} {v['variability']:<11} "
                     f"{v['type']:<8} {v['unit'] or '':<8} {start:<12} "
                     f"{(v['description'] or '')[:60]}")  # fmt: skip
    if len(vs) > MAX_SHOWN:
        lines.append(f"  ... {len(vs) - MAX_SHOWN} more (--json lists every one)")
    m = info["zts_plant_mapping"]
    lines.append(f"as a zts plant ([plant.ports] of {m['scenario']}, absolute = "
                 f"{str(m['absolute']).lower()}):")  # fmt: skip
    for sig, p in m["ports"].items():
        got = p.get("variables")
        shown = ", ".join(got) if got else ("(not mapped)" if not p["pattern"] else "-")
        lines.append(f"  {sig:<8} {p['direction']:<7} [{p['unit']}] {shown}")
    lines.append("  fits: zts run can bind it" if m["fits"] else f"  does not fit: {m['problem']}")
    return lines


def run(args: argparse.Namespace) -> int:
    """Print the FMU's description (or one JSON object); exit 0 (2 for a bad FMU)."""
    info = fmu_info(args.fmu, args.scenario)
    if args.json:
        print(strict_json.dumps(info))
        return 0
    for line in _lines(info):
        print(line)
    sys.stdout.flush()
    return 0
