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
    "scenario_reference",
]

MAX_IMPULSES = 32  # the C core's ZTD_MAX_IMPULSES (zts_fmu.blocks.core.MAX_IMPULSES)

VARIANTS = tuple(_VARIANT_REGISTRY)
"""The variant names a scenario may list (cosim.experiment.variants.VARIANTS, in table order)."""

# keys a scenario may no longer set, with what to do instead
REMOVED = {
    "plant.servo": "the plants always run their motor-side servo (it was read nowhere); "
    "delete the key",
}


# ---------------------------------------------------------------- value checks
# Every number a scenario gives is checked here, in one place: a number (an integer too
# large for a float is refused, not an OverflowError), finite, and within the bounds its
# key states in SPEC. The bounds are far past any robot (100 m/s, 10 km/s^2) and keep every
# computation that follows finite and within seconds.
MAX_LIST = 1000  # points of a path or program, entries of an array
MAX_SEED = 2**32 - 1
MAX_STRING = 4096  # a name, a path, a fault spec


def _number(key, v):
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ScenarioError(f"{key} = {_short(v)}: expected a number")
    try:
        x = float(v)
    except OverflowError:
        raise ScenarioError(f"{key} = {_short(v)}: the number is too large") from None
    if not math.isfinite(x):
        raise ScenarioError(f"{key} = {x!r}: it must be finite")
    return x


def _short(v) -> str:
    text = repr(v)
    return text if len(text) <= 60 else f"{text[:40]}... ({len(text)} characters)"


def _float(lo=None, hi=None, *, lo_open=True, allow_zero=False):
    def check(key, v):
        v = _number(key, v)
        if lo is not None:
            bad = v < lo or (lo_open and v == lo and not (allow_zero and v == 0))
            if bad:
                rel = ">" if lo_open and not allow_zero else ">="
                raise ScenarioError(f"{key} = {v!r}: it must be {rel} {lo:g}")
        if hi is not None and v > hi:
            raise ScenarioError(f"{key} = {v!r}: it must be <= {hi:g}")
        return v

    check.bounds = (lo, hi, "open" if lo_open and not allow_zero else "closed")
    return check


def _int(lo=None, hi=None):
    def check(key, v):
        if isinstance(v, bool) or not isinstance(v, int):
            raise ScenarioError(f"{key} = {_short(v)}: expected an integer")
        if lo is not None and v < lo:
            raise ScenarioError(f"{key} = {_short(v)}: it must be >= {lo}")
        if hi is not None and v > hi:
            raise ScenarioError(f"{key} = {_short(v)}: it must be <= {hi}")
        return int(v)

    check.bounds = (lo, hi, "closed")
    return check


def _bool(key, v):
    if not isinstance(v, bool):
        raise ScenarioError(f"{key} = {_short(v)}: expected true or false")
    return v


def _str(choices=None):
    def check(key, v):
        if not isinstance(v, str):
            raise ScenarioError(f"{key} = {_short(v)}: expected a string")
        if choices is not None and v not in choices:
            raise ScenarioError(f"{key} = {_short(v)}: expected one of {', '.join(choices)}")
        if len(v) > MAX_STRING:
            raise ScenarioError(f"{key}: a string of {len(v)} characters, at most {MAX_STRING}")
        return v

    check.choices = choices
    return check


def _floats(n=None, min_len=0, lo=None, hi=None, *, max_len=MAX_LIST, allow_zero=True):
    item = _float(lo, hi, allow_zero=allow_zero)

    def check(key, v):
        if not isinstance(v, list | tuple):
            raise ScenarioError(f"{key} = {_short(v)}: expected an array of numbers")
        if n is not None and len(v) != n:
            raise ScenarioError(f"{key} = {_short(v)}: expected {n} numbers, got {len(v)}")
        if len(v) < min_len:
            raise ScenarioError(f"{key}: expected at least {min_len} numbers, got {len(v)}")
        if len(v) > max_len:
            raise ScenarioError(f"{key}: {len(v)} numbers, at most {max_len}")
        return [item(f"{key}[{i}]", x) for i, x in enumerate(v)]

    check.bounds = item.bounds
    return check


COORD_M = 100.0  # a point of a path or program: |x|, |y|, |z| <= 100 m
_point3 = _floats(3, lo=-COORD_M, hi=COORD_M, allow_zero=True)


def _points(key, v):
    if not isinstance(v, list) or len(v) < 2:
        raise ScenarioError(f"{key}: expected an array of at least 2 points [x, y, z]")
    if len(v) > MAX_LIST:
        raise ScenarioError(f"{key}: {len(v)} points, at most {MAX_LIST}")
    return [_point3(f"{key}[{i}]", p) for i, p in enumerate(v)]


def _via(key, v):
    if not isinstance(v, list):
        raise ScenarioError(f"{key} = {_short(v)}: expected an array of points [x, y, z]")
    if len(v) > MAX_LIST:
        raise ScenarioError(f"{key}: {len(v)} points, at most {MAX_LIST}")
    return [_point3(f"{key}[{i}]", p) for i, p in enumerate(v)]


def _log_rate(key, v):
    # the MCAP log's sample rate: a number of Hz, or "full" for every step
    if v == "full":
        return v
    return _float(0.0, 1e6)(key, v)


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
            raise ScenarioError(f"{key} = {_short(v)}: expected a number > 0 or {word!r}")
        if joints and isinstance(v, list | tuple):
            return _floats(6, lo=0.0, hi=LIMIT_MAX, allow_zero=False)(key, v)
        return _float(0.0, LIMIT_MAX)(key, v)

    return check


LIMIT_MAX = 1e6  # a hard limit [m/s, m/s^2, rad/s, rad/s^2, N m]


def _t_acc(key, v):
    # the range against the move's T is checked once the move is known (bounds.preflight)
    if v == "auto":
        return v
    if isinstance(v, str):
        raise ScenarioError(f"{key} = {_short(v)}: expected a time in seconds >= 0 or 'auto'")
    return _float(0.0, 1e6, lo_open=False)(key, v)


FACTOR_MAX = 10.0  # a robustness factor on a plant scale (itself <= 100)


def _compiled(key, v):
    # the Python robot's step: "auto" (in C where a C compiler is found), true, false
    if v == "auto" or isinstance(v, bool):
        return v
    raise ScenarioError(f"{key} = {v!r}: expected true, false or 'auto'")


def _factors(key, v):
    # the robustness grid's factors on a plant scale: 1 to 20 numbers in (0, 10], none twice
    vals = _floats(min_len=1, hi=FACTOR_MAX)(key, v)
    for i, x in enumerate(vals):
        if not x > 0:
            raise ScenarioError(f"{key}[{i}] = {x!r}: it must be > 0")
    if len(vals) > 20 or len(set(vals)) != len(vals):
        raise ScenarioError(f"{key} = {vals!r}: expected 1 to 20 distinct factors")
    return vals


def _factor_range(key, v):
    # an uncertainty range [lo, hi] of factors with lo <= 1 <= hi, or [] (the grid's)
    vals = _floats(hi=FACTOR_MAX)(key, v)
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
        "duration": (_float(0.0, 1e6), 4.5),
        "step": (_float(1e-6, 0.1), 0.001),
        "variants": (_variants, [n for n in VARIANTS if not _VARIANT_REGISTRY[n].opt_in]),
    },
    "robot": {"model": (_str(("reference",)), "reference")},
    "plant": {
        "kind": (_str(("python", "linear", "fmu")), "python"),
        "fmu": (_str(), ""),
        "frequency_scale": (_float(0.0, 100.0), 1.0),
        "damping_scale": (_float(0.0, 100.0, allow_zero=True), 1.0),
        "absolute": (_bool, False),
        "compiled": (_compiled, "auto"),
        "ports": (_ports, copy.deepcopy(DEFAULT_FMU_PORTS)),
    },
    "path": {
        "kind": (_str(("line", "polyline", "arc")), "line"),
        "start": (_point3, [1.8, -0.5, 0.8]),
        "end": (_point3, [1.8, 0.5, 0.8]),
        "via": (_via, []),
        "radius": (_float(0.0, COORD_M, allow_zero=True), 0.0),
    },
    "profile": {
        "kind": (_str(("trapezoid", "quintic", "jerk_limited")), "trapezoid"),
        "v_max": (_float(0.0, 100.0), 1.0),
        "a_max": (_float(0.0, 1e4), 2.0),
        "j_max": (_float(0.0, 1e6), 10.0),
    },
    "shaper": {
        "kind": (_str(("paper", "si", "zv", "zvd", "zvdd", "ei", "custom", "map")), "paper"),
        "map": (_str(), ""),  # kind "map": a mode map file; "" identifies one in the run
        "freq": (_float(0.0, 1e4), 4.5),
        "zeta": (_float(0.0, 0.99, allow_zero=True), 0.05),
        "band": (_floats(2, lo=0.0, hi=1e4, allow_zero=False), [3.6, 5.4]),
        "vtol": (_float(0.0, 1.0), 0.15),
        "impulses": (_int(2, MAX_IMPULSES), 3),
        "amplitudes": (_floats(min_len=1, max_len=MAX_IMPULSES, lo=-1e3, hi=1e3), []),
        "times": (_floats(min_len=1, max_len=MAX_IMPULSES, lo=0.0, hi=1e3), []),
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
        "bitrate": (_float(10e3, 8e6, lo_open=False), 1_000_000.0),
        "fd": (_bool, True),
        "data_bitrate": (_float(0.0, 20e6, allow_zero=True), 0.0),
        "faults": (_str(), ""),
        "seed": (_int(0, MAX_SEED), 0),
        "strict_load": (_bool, False),
        "velocity_feedforward": (_bool, True),
        "acceleration_feedforward": (_bool, True),
        "rate_hz": (_float(0.0, 1e5, allow_zero=True), 500.0),
        "wire_timing": (_bool, True),
    },
    "tracker": {
        "noise_mm": (_float(0.0, 1000.0, allow_zero=True), 0.02),
        "seed": (_int(0, MAX_SEED), 1),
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
        "dwell": (_floats(lo=0.0, hi=1e4), [0.4, 0.4, 0.4]),
    },
}
"""section -> key -> (check, default): the one table of known keys. Every numeric check
carries its bounds (``check.bounds``: lo, hi, "open" or "closed" at lo); docs/scenario.md's
reference is generated from this table (``scenario_reference``)."""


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
    from cosim.experiment.bounds import move_problem, run_size_problem

    problem = run_size_problem(vals) or move_problem(vals)
    if problem:
        raise ScenarioError(problem)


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


# ---------------------------------------------------------------- the reference
_ACCEPTS = {
    "_bool": "true or false",
    "_variants": "array of variant names (each once)",
    "_points": f"array of 2 to {MAX_LIST} points [x, y, z] [m], |x|, |y|, |z| <= {COORD_M:g}",
    "_via": f"array of at most {MAX_LIST} points [x, y, z] [m]",
    "_log_rate": "a rate in (0, 1e6] Hz, at most the step rate, or \"full\"",
    "_t_acc": "\"auto\" or a time in [0, T) s (T: the unshaped move; checked at load)",
    "_ports": "table signal = variable pattern (see the plant FMU page)",
}


def _accepts(check: Callable[[str, Any], Any]) -> str:
    """What a SPEC check accepts, in words (from its bounds or choices)."""
    name = getattr(check, "__name__", "")
    qual = getattr(check, "__qualname__", "")
    if name in _ACCEPTS:
        return _ACCEPTS[name]
    if qual.startswith("_limit"):
        return "a number in (0, 1e6], or its default word; joint limits: one number or six"
    choices = getattr(check, "choices", None)
    if choices:
        return "one of " + ", ".join(f"`{c}`" for c in choices)
    bounds = getattr(check, "bounds", None)
    if bounds is not None:
        lo, hi, kind = bounds
        left = "-inf" if lo is None else f"{lo:g}"
        right = "inf" if hi is None else f"{hi:g}"
        what = "integer" if qual.startswith("_int") else "number"
        if qual.startswith("_floats"):
            what = "array of numbers, each"
        return f"{what} in {'(' if kind == 'open' else '['}{left}, {right}]"
    if qual.startswith("_str"):
        return f"a string (at most {MAX_STRING} characters)"
    return ""


def _key_comments(text: str) -> dict[str, str]:
    """``section.key`` -> the trailing comment of its line in the built-in scenario file."""
    out: dict[str, str] = {}
    section = ""
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("[") and not stripped.startswith("[["):
            section = stripped.strip("[]").split(".")[0]
            continue
        if "=" in stripped and not stripped.startswith("#") and "#" in stripped:
            key = stripped.split("=", 1)[0].strip()
            out[f"{section}.{key}"] = stripped.split("#", 1)[1].strip()
    return out


def scenario_reference() -> str:
    """The scenario reference (Markdown) generated from SPEC, the one table of known keys:
    per section every key, its default, what it accepts; the description is the key's
    comment in the built-in scenario file (cosim/scenarios/default.toml)."""
    comments = _key_comments(default_scenario_text())
    lines = [
        "<!-- generated from cosim.experiment.scenario.SPEC by scenario_reference() -->",
        "",
    ]
    for section, keys in SPEC.items():
        lines += [f"## [{section}]", "", "| key | default | accepts | meaning |"]
        lines.append("|---|---|---|---|")
        for key, (check, default) in keys.items():
            shown = json.dumps(default)
            if len(shown) > 60:
                shown = shown[:57] + "..."
            cell = lambda t: t.replace("|", "\\|")  # noqa: E731 - a table cell
            lines.append(
                f"| `{key}` | `{cell(shown)}` | {cell(_accepts(check))} | "
                f"{cell(comments.get(f'{section}.{key}', ''))} |"
            )
        lines.append("")
    return "\n".join(lines)
