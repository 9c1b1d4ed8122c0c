"""Scenario files: TOML read with tomllib, every key checked against one table of known keys.

A scenario names the robot, the plant (the Python flexible-joint robot or a plant FMU),
the path (a line or a program of moves with dwells), the unshaped profile and its limits,
the shaper specification, t_acc, CAN on or off, the tracker noise, the duration and the
step. Keys are addressed as ``section.key`` (``plant.frequency_scale``), the same names
``zts sweep --vary`` takes. An unknown section or key, or a value of the wrong type or
range, is a ScenarioError naming the key.
"""

from __future__ import annotations

import copy
import json
import math
import os
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import resources
from typing import Any

from cosim.experiment.errors import ScenarioError
from cosim.experiment.plant_ports import DEFAULT_FMU_PORTS, parse_port_map
from cosim.experiment.variants import VARIANTS as _VARIANT_REGISTRY

__all__ = [
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "parse_scenario",
    "default_scenario_text",
    "VARIANTS",
    "SPEC",
]

VARIANTS = tuple(_VARIANT_REGISTRY)
"""The variant names a scenario may list (cosim.experiment.variants.VARIANTS, in table order)."""

# keys a scenario may no longer set, with what to do instead
REMOVED = {
    "plant.servo": "the plants always run their motor-side servo (it was read nowhere); "
    "delete the key",
}


# ---------------------------------------------------------------- value checks
def _float(lo=None, hi=None, *, lo_open=True, allow_zero=False):
    def check(key, v):
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ScenarioError(f"{key} = {v!r}: expected a number")
        v = float(v)
        if not math.isfinite(v):
            raise ScenarioError(f"{key} = {v!r}: it must be finite")
        if lo is not None:
            bad = v < lo or (lo_open and v == lo and not (allow_zero and v == 0))
            if bad:
                rel = ">" if lo_open and not allow_zero else ">="
                raise ScenarioError(f"{key} = {v!r}: it must be {rel} {lo:g}")
        if hi is not None and v > hi:
            raise ScenarioError(f"{key} = {v!r}: it must be <= {hi:g}")
        return v

    return check


def _int(lo=None):
    def check(key, v):
        if isinstance(v, bool) or not isinstance(v, int):
            raise ScenarioError(f"{key} = {v!r}: expected an integer")
        if lo is not None and v < lo:
            raise ScenarioError(f"{key} = {v!r}: it must be >= {lo}")
        return int(v)

    return check


def _bool(key, v):
    if not isinstance(v, bool):
        raise ScenarioError(f"{key} = {v!r}: expected true or false")
    return v


def _str(choices=None):
    def check(key, v):
        if not isinstance(v, str):
            raise ScenarioError(f"{key} = {v!r}: expected a string")
        if choices is not None and v not in choices:
            raise ScenarioError(f"{key} = {v!r}: expected one of {', '.join(choices)}")
        return v

    return check


def _floats(n=None, min_len=0):
    def check(key, v):
        if not isinstance(v, list | tuple):
            raise ScenarioError(f"{key} = {v!r}: expected an array of numbers")
        if n is not None and len(v) != n:
            raise ScenarioError(f"{key} = {v!r}: expected {n} numbers, got {len(v)}")
        if len(v) < min_len:
            raise ScenarioError(f"{key}: expected at least {min_len} numbers, got {len(v)}")
        return [_float()(f"{key}[{i}]", x) for i, x in enumerate(v)]

    return check


def _points(key, v):
    if not isinstance(v, list) or len(v) < 2:
        raise ScenarioError(f"{key}: expected an array of at least 2 points [x, y, z]")
    return [_floats(3)(f"{key}[{i}]", p) for i, p in enumerate(v)]


def _via(key, v):
    if not isinstance(v, list):
        raise ScenarioError(f"{key} = {v!r}: expected an array of points [x, y, z]")
    return [_floats(3)(f"{key}[{i}]", p) for i, p in enumerate(v)]


def _log_rate(key, v):
    # the MCAP log's sample rate: a number of Hz, or "full" for every step
    if v == "full":
        return v
    return _float(0.0)(key, v)


def _variants(key, v):
    if not isinstance(v, list) or not v:
        raise ScenarioError(f"{key} = {v!r}: expected a non-empty array of variant names")
    out = []
    for i, name in enumerate(v):
        _str(VARIANTS)(f"{key}[{i}]", name)
        if name in out:
            raise ScenarioError(f"{key}: variant {name!r} is listed twice")
        out.append(name)
    return out


def _limit(word: str, joints: bool):
    """A hard limit: ``word`` (its documented default), a number > 0 or, for a joint
    limit, six numbers > 0 (one per joint)."""

    def check(key, v):
        if v == word:
            return v
        if isinstance(v, str):
            raise ScenarioError(f"{key} = {v!r}: expected a number > 0 or {word!r}")
        if joints and isinstance(v, list | tuple):
            vals = _floats(6)(key, v)
            for i, x in enumerate(vals):
                if not x > 0:
                    raise ScenarioError(f"{key}[{i}] = {x!r}: it must be > 0")
            return vals
        return _float(0.0)(key, v)

    return check


def _t_acc(key, v):
    if v == "auto":
        return v
    if isinstance(v, str):
        raise ScenarioError(f"{key} = {v!r}: expected a time in seconds > 0 or 'auto'")
    return _float(0.0)(key, v)


def _compiled(key, v):
    # the Python robot's step: "auto" (in C where a C compiler is found), true, false
    if v == "auto" or isinstance(v, bool):
        return v
    raise ScenarioError(f"{key} = {v!r}: expected true, false or 'auto'")


def _factors(key, v):
    # the robustness grid's factors on a plant scale: 1 to 20 numbers > 0, none twice
    vals = _floats(min_len=1)(key, v)
    for i, x in enumerate(vals):
        if not x > 0:
            raise ScenarioError(f"{key}[{i}] = {x!r}: it must be > 0")
    if len(vals) > 20 or len(set(vals)) != len(vals):
        raise ScenarioError(f"{key} = {vals!r}: expected 1 to 20 distinct factors")
    return vals


def _factor_range(key, v):
    # an uncertainty range [lo, hi] of factors with lo <= 1 <= hi, or [] (the grid's)
    vals = _floats()(key, v)
    if vals and (len(vals) != 2 or not 0 < vals[0] <= 1.0 <= vals[1]):
        raise ScenarioError(f"{key} = {vals!r}: expected [] or [lo, hi] with 0 < lo <= 1 <= hi")
    return vals


def _ports(key, v):
    return parse_port_map(key, {} if v is None else v)


# Checked by hand, not with pydantic or msgspec: this one flat table drives parsing, the
# `section.key` overrides of zts sweep --vary, the defaults and their docs, and every check
# names its key; a model library would be a second description of the same keys.
# section -> key -> (check, default). One table: parsing, overrides and docs use it. The
# defaults are the built-in scenario's values (a test keeps default.toml equal to them).
SPEC: dict[str, dict[str, tuple[Callable[[str, Any], Any], Any]]] = {
    "scenario": {
        "name": (_str(), "spot-weld line"),
        "duration": (_float(0.0), 4.5),
        "step": (_float(0.0, 0.1), 0.001),
        "variants": (_variants, [n for n in VARIANTS if not _VARIANT_REGISTRY[n].opt_in]),
    },
    "robot": {"model": (_str(("reference",)), "reference")},
    "plant": {
        "kind": (_str(("python", "linear", "fmu")), "python"),
        "fmu": (_str(), ""),
        "frequency_scale": (_float(0.0), 1.0),
        "damping_scale": (_float(0.0, allow_zero=True), 1.0),
        "absolute": (_bool, False),
        "compiled": (_compiled, "auto"),
        "ports": (_ports, copy.deepcopy(DEFAULT_FMU_PORTS)),
    },
    "path": {
        "kind": (_str(("line", "polyline", "arc")), "line"),
        "start": (_floats(3), [1.8, -0.5, 0.8]),
        "end": (_floats(3), [1.8, 0.5, 0.8]),
        "via": (_via, []),
        "radius": (_float(0.0, allow_zero=True), 0.0),
    },
    "profile": {
        "kind": (_str(("trapezoid", "quintic", "jerk_limited")), "trapezoid"),
        "v_max": (_float(0.0), 1.0),
        "a_max": (_float(0.0), 2.0),
        "j_max": (_float(0.0), 10.0),
    },
    "shaper": {
        "kind": (_str(("paper", "si", "zv", "zvd", "zvdd", "ei", "custom", "map")), "paper"),
        "map": (_str(), ""),  # kind "map": a mode map file; "" identifies one in the run
        "freq": (_float(0.0), 4.5),
        "zeta": (_float(0.0, 0.99, allow_zero=True), 0.05),
        "band": (_floats(2), [3.6, 5.4]),
        "vtol": (_float(0.0, 1.0), 0.15),
        "impulses": (_int(2), 3),
        "amplitudes": (_floats(min_len=1), []),
        "times": (_floats(min_len=1), []),
    },
    "limits": {
        "path_speed": (_limit("programmed", False), "programmed"),
        "path_acc": (_limit("programmed", False), "programmed"),
        "joint_speed": (_limit("robot", True), "robot"),
        "joint_acc": (_limit("robot", True), "robot"),
        "joint_torque": (_limit("robot", True), "robot"),
    },
    "ztd": {"t_acc": (_t_acc, "auto")},
    # the bus between controller and plant (hil_mock.config.CanConfig checks the rest)
    "can": {
        "enabled": (_bool, False),
        "bitrate": (_float(0.0), 1_000_000.0),
        "fd": (_bool, True),
        "data_bitrate": (_float(0.0, allow_zero=True), 0.0),
        "faults": (_str(), ""),
        "seed": (_int(0), 0),
        "strict_load": (_bool, False),
        "velocity_feedforward": (_bool, True),
        "acceleration_feedforward": (_bool, True),
        "rate_hz": (_float(0.0, allow_zero=True), 500.0),
        "wire_timing": (_bool, True),
    },
    "tracker": {
        "noise_mm": (_float(0.0, allow_zero=True), 0.02),
        "seed": (_int(0), 1),
    },
    "log": {"rate_hz": (_log_rate, 100.0)},
    # zts run --robustness: the grid of plants (factors on plant.frequency_scale and
    # plant.damping_scale) and the uncertainty settle_robust is designed for ([] = the grid's)
    "robustness": {
        "frequency_scale": (_factors, [0.8, 1.0, 1.2]),
        "damping_scale": (_factors, [0.5, 1.0, 1.5]),
        "design_frequency": (_factor_range, []),
        "design_damping": (_factor_range, []),
    },
    "program": {
        "run": (_bool, True),
        "variants": (_variants, ["unshaped", "ztd", "ztd_identified"]),
        "points": (
            _points,
            [[1.8, -0.5, 0.8], [1.8, 0.0, 0.8], [1.6, 0.3, 0.9], [1.8, 0.5, 0.8]],
        ),
        "dwell": (_floats(), [0.4, 0.4, 0.4]),
    },
}


@dataclass(frozen=True)
class Scenario:
    """A checked scenario: every section of SPEC with every key filled in.

    Read values as ``scenario["plant.frequency_scale"]`` or ``scenario.section("plant")``.
    ``text`` keeps the TOML it came from (None for built from a mapping), ``source`` its
    file name, ``overrides`` the ``section.key`` values set on top of it, ``base_dir`` the
    folder of the file (a relative ``plant.fmu`` is found from there).
    """

    values: Mapping[str, Mapping[str, Any]]
    source: str = "<built-in>"
    text: str | None = None
    overrides: Mapping[str, Any] | None = None
    base_dir: str | None = None

    def __getitem__(self, key: str) -> Any:
        section, name = _split_key(key)
        return copy.deepcopy(self.values[section][name])

    def section(self, name: str) -> dict[str, Any]:
        """A copy of one section's values."""
        if name not in self.values:
            raise ScenarioError(f"unknown scenario section {name!r} (known: {', '.join(SPEC)})")
        return copy.deepcopy(dict(self.values[name]))

    def replace(self, overrides: Mapping[str, Any]) -> Scenario:
        """A new scenario with ``section.key`` values replaced (each checked)."""
        vals = copy.deepcopy({k: dict(v) for k, v in self.values.items()})
        for key, value in overrides.items():
            section, name = _split_key(key)
            check, _default = SPEC[section][name]
            vals[section][name] = check(key, value)
        _cross_check(vals)
        merged = dict(self.overrides or {})
        merged.update(overrides)
        return Scenario(vals, self.source, self.text, merged, self.base_dir)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Plain nested dict (JSON-ready)."""
        return json.loads(json.dumps(self.values))

    @property
    def n_steps(self) -> int:
        """Steps of one variant run: round(duration / step)."""
        return int(round(self["scenario.duration"] / self["scenario.step"]))


def _split_key(key: str) -> tuple[str, str]:
    if not isinstance(key, str) or key.count(".") != 1:
        raise ScenarioError(f"scenario key {key!r}: expected 'section.key', e.g. 'ztd.t_acc'")
    section, name = key.split(".")
    if key in REMOVED:
        raise ScenarioError(f"scenario key {key!r} was removed: {REMOVED[key]}")
    if section not in SPEC:
        raise ScenarioError(
            f"unknown scenario section {section!r} in {key!r} (known: {', '.join(SPEC)})"
        )
    if name not in SPEC[section]:
        raise ScenarioError(
            f"unknown scenario key {key!r} (keys of [{section}]: {', '.join(SPEC[section])})"
        )
    return section, name


def _cross_check(vals) -> None:
    band = vals["shaper"]["band"]
    if not band[0] < band[1]:
        raise ScenarioError(f"shaper.band = {band!r}: the lower edge must be below the upper")
    if vals["shaper"]["kind"] == "custom":
        a, t = vals["shaper"]["amplitudes"], vals["shaper"]["times"]
        if not a or len(a) != len(t):
            raise ScenarioError(
                f"shaper.kind = 'custom' needs shaper.amplitudes and shaper.times of one length "
                f"(got {len(a)} and {len(t)})"
            )
    if vals["plant"]["kind"] == "fmu" and not vals["plant"]["fmu"]:
        raise ScenarioError("plant.kind = 'fmu' needs plant.fmu, the path of the plant FMU")
    need_map = [v for v in vals["scenario"]["variants"]
                if v in ("ztd_robust", "ztd_scheduled", "ztd_local_zv", "ztd_zv")]  # fmt: skip
    if need_map and vals["shaper"]["kind"] != "map":
        raise ScenarioError(
            f"variant {need_map[0]!r} designs from a mode map: it needs shaper.kind = 'map' "
            f"(got {vals['shaper']['kind']!r})"
        )
    path = vals["path"]
    if path["start"] == path["end"] and path["kind"] in ("line", "arc"):
        raise ScenarioError(
            f"path.start = path.end = {path['start']!r}: a zero-length {path['kind']}"
        )
    if path["kind"] == "arc" and len(path["via"]) != 1:
        raise ScenarioError(f"path.kind = 'arc' needs one path.via point, got {len(path['via'])}")
    if path["kind"] == "polyline" and not path["via"]:
        raise ScenarioError("path.kind = 'polyline' needs at least one path.via point")
    pts, dwell = vals["program"]["points"], vals["program"]["dwell"]
    if dwell and len(dwell) != len(pts) - 1:
        raise ScenarioError(
            f"program.dwell has {len(dwell)} entries: expected one per move, {len(pts) - 1}"
        )
    for i, d in enumerate(dwell):
        if d < 0:
            raise ScenarioError(f"program.dwell[{i}] = {d!r}: it must be >= 0")
    rate = vals["log"]["rate_hz"]
    if rate != "full" and rate * vals["scenario"]["step"] > 1.0 + 1e-9:
        raise ScenarioError(
            f"log.rate_hz = {rate!r} is above the step rate 1 / scenario.step = "
            f"{1.0 / vals['scenario']['step']:g} Hz: use 'full' to log every step"
        )
    if vals["scenario"]["step"] >= vals["scenario"]["duration"]:
        raise ScenarioError(
            f"scenario.step = {vals['scenario']['step']!r} s is not below "
            f"scenario.duration = {vals['scenario']['duration']!r} s"
        )
    from cosim.experiment.bounds import run_size_problem

    too_big = run_size_problem(vals)
    if too_big:
        raise ScenarioError(too_big)


def parse_scenario(text: str, source: str = "<string>") -> Scenario:
    """Parse and check TOML text; missing keys take their defaults.

    Raises
    ------
    ScenarioError
        On a TOML syntax error (with its line), an unknown section or key, a wrong type
        or an out-of-range value, naming the key.
    """
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from exc
    except RecursionError:  # tomllib recurses per nesting level of arrays and inline tables
        raise ScenarioError(
            f"{source}: arrays or inline tables nested too deep to read (not a scenario)"
        ) from None
    vals: dict[str, dict[str, Any]] = {
        s: {k: copy.deepcopy(d) for k, (_c, d) in keys.items()} for s, keys in SPEC.items()
    }
    for section, table in raw.items():
        if section not in SPEC:
            raise ScenarioError(
                f"{source}: unknown scenario section [{section}] (known: {', '.join(SPEC)})"
            )
        if not isinstance(table, dict):
            raise ScenarioError(f"{source}: {section} must be a table [{section}], got {table!r}")
        for key, value in table.items():
            full = f"{section}.{key}"
            if full in REMOVED:
                raise ScenarioError(f"{source}: scenario key {full!r} was removed: {REMOVED[full]}")
            if key not in SPEC[section]:
                raise ScenarioError(
                    f"{source}: unknown scenario key {full!r} "
                    f"(keys of [{section}]: {', '.join(SPEC[section])})"
                )
            check, _d = SPEC[section][key]
            try:
                vals[section][key] = check(full, value)
            except ScenarioError as exc:
                raise ScenarioError(f"{source}: {exc}") from None
    try:
        _cross_check(vals)
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    return Scenario(vals, source, text, None)


def default_scenario_text() -> str:
    """The TOML text of the built-in scenario (cosim/scenarios/default.toml)."""
    return resources.files("cosim.scenarios").joinpath("default.toml").read_text("utf-8")


def decode_scenario_bytes(data: bytes, path: str) -> str:
    """The text of a scenario file: UTF-8 (TOML's encoding), else a ScenarioError saying why."""
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ScenarioError(
            f"scenario file {path!r} is UTF-16 text: TOML files are UTF-8; save it as UTF-8"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"scenario file {path!r} is not UTF-8 text (byte {data[exc.start]:#04x} at "
            f"offset {exc.start}): TOML files are UTF-8"
        ) from None


def load_scenario(path: str | os.PathLike | None = None) -> Scenario:
    """Read a scenario file; None gives the built-in default scenario."""
    if path is None:
        return parse_scenario(default_scenario_text(), "default.toml")
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            text = decode_scenario_bytes(f.read(), path)
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario file {path!r}: {exc.strerror}") from exc
    sc = parse_scenario(text, os.path.basename(path))
    return Scenario(sc.values, sc.source, sc.text, None, os.path.dirname(os.path.abspath(path)))
