"""The signals a plant exchanges with a run, and the ``[plant.ports]`` map of a plant FMU.

Kept free of numerics so that reading a scenario imports nothing heavy.
"""

from __future__ import annotations

import math

from cosim.experiment.errors import ScenarioError
from zts_fmu.errors import ZtsError

__all__ = [
    "PlantError",
    "PLANT_SIGNALS",
    "REQUIRED_SIGNALS",
    "DEFAULT_FMU_PORTS",
    "N_JOINTS",
    "names_of",
    "parse_port_map",
]

N_JOINTS = 6


class PlantError(ZtsError, ValueError):
    """A plant cannot be built or does not offer the ports a run needs (names them)."""


# our signal -> (direction on the plant, SI unit, unit scale to SI by the FMU's unit name)
_ANGLE = {"rad": 1.0, "deg": math.pi / 180.0}
PLANT_SIGNALS: dict[str, tuple[str, str, dict[str, float]]] = {
    "q_ref": ("input", "rad", _ANGLE),
    "v_ff": ("input", "rad/s", {f"{u}/s": f for u, f in _ANGLE.items()}),
    "a_ff": ("input", "rad/s^2", {f"{u}/s^2": f for u, f in _ANGLE.items()}),
    "q_link": ("output", "rad", _ANGLE),
    "qd_link": ("output", "rad/s", {f"{u}/s": f for u, f in _ANGLE.items()}),
}
"""Signals a plant exchanges with the run: direction, unit, units an FMU may use instead."""

REQUIRED_SIGNALS = ("q_ref", "q_link", "qd_link")

DEFAULT_FMU_PORTS = {
    "q_ref": {"name": "j{i}_q_ref", "unit": "rad"},
    "v_ff": {"name": "j{i}_v_ff", "unit": "rad/s"},
    "a_ff": {"name": "", "unit": "rad/s^2"},
    "q_link": {"name": "j{i}_q_link", "unit": "rad"},
    "qd_link": {"name": "j{i}_qd_link", "unit": "rad/s"},
}
"""The project's plant FMU (``zts fmu build-plant``): j<i>_q_ref, j<i>_v_ff in, j<i>_q_link,
j<i>_qd_link out; no acceleration input."""


def names_of(spec: str | list, n: int) -> list[str]:
    if isinstance(spec, list):
        return list(spec)
    return [spec.replace("{i}", str(i + 1)) for i in range(n)]


def parse_port_map(key: str, value: object) -> dict[str, dict[str, str]]:
    """Check a ``[plant.ports]`` table: our signal -> {"name": pattern or list, "unit"}.

    A value may be a string (the variable-name pattern, ``{i}`` the joint number 1..6, ""
    for no such variable), a list of six names, or a table with ``name`` and ``unit``.
    Signals left out keep the project's plant FMU names (DEFAULT_FMU_PORTS).
    """
    if not isinstance(value, dict):
        raise ScenarioError(f"{key} = {value!r}: expected a table of signal = variable name")
    out = {k: dict(v) for k, v in DEFAULT_FMU_PORTS.items()}
    for sig, spec in value.items():
        full = f"{key}.{sig}"
        if sig not in PLANT_SIGNALS:
            raise ScenarioError(
                f"unknown signal {full!r} (signals of [plant.ports]: {', '.join(PLANT_SIGNALS)})"
            )
        _dir, si_unit, units = PLANT_SIGNALS[sig]
        if isinstance(spec, str | list):
            spec = {"name": spec}
        if not isinstance(spec, dict) or set(spec) - {"name", "unit"} or "name" not in spec:
            raise ScenarioError(
                f"{full} = {spec!r}: expected a variable name pattern, a list of "
                f"{N_JOINTS} names or a table {{ name = ..., unit = ... }}"
            )
        name, unit = spec["name"], spec.get("unit", si_unit)
        if isinstance(name, list):
            if len(name) != N_JOINTS or not all(isinstance(x, str) and x for x in name):
                raise ScenarioError(f"{full}.name: expected {N_JOINTS} variable names")
        elif not isinstance(name, str):
            raise ScenarioError(f"{full}.name = {name!r}: expected a string or a list of names")
        elif name and "{i}" not in name:
            raise ScenarioError(
                f"{full}.name = {name!r}: a pattern needs {{i}} for the joint number "
                f"(or give a list of {N_JOINTS} names)"
            )
        if unit not in units:
            raise ScenarioError(
                f"{full}.unit = {unit!r}: {sig} can be given in {', '.join(units)}"
            )
        if sig in REQUIRED_SIGNALS and not name:
            raise ScenarioError(f"{full}: the run needs {sig}; name the FMU's variables")
        out[sig] = {"name": name, "unit": unit}
    return out


