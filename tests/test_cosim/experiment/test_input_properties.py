"""Seeded property tests over every input parser: each input is accepted or refused with
one clear error (exit 2 and one line on the command line), never a traceback.

The example counts scale with ZTS_CASES_SCALE (tests/support.py; default 1: the counts below).
"""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support import cases_scale

from cosim.cli import main
from cosim.experiment.scenario import SPEC, ScenarioError, load_scenario, parse_scenario
from hil_mock.faults import KINDS, FaultSpecError, parse_faults

SCALE = cases_scale()


def _settings(n):
    return settings(
        max_examples=max(1, round(n * SCALE)),
        derandomize=True,  # seeded: the same inputs on every run
        database=None,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    )


# ---------------------------------------------------------------- scenario files
numbers = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),
    st.floats(min_value=-1e3, max_value=1e3),
    st.sampled_from([0.0, -0.0, 1e-9, 1e-300, 1e12, 1e308, -1.0]),
    st.integers(min_value=-(10**20), max_value=10**20),
)
toml_scalars = st.one_of(numbers, st.booleans(), st.text(max_size=8))
toml_values = st.recursive(toml_scalars, lambda inner: st.lists(inner, max_size=4), max_leaves=12)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if v != v else ("inf" if v > 0 else "-inf"))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string is a JSON string for these characters
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


keys = st.sampled_from(
    [(s, k) for s in SPEC for k in SPEC[s]] + [("scenario", "nope"), ("nosection", "x")]
)


@st.composite
def scenario_texts(draw):
    entries = draw(st.lists(st.tuples(keys, toml_values), max_size=6, unique_by=lambda e: e[0]))
    by_section: dict[str, list[str]] = {}
    for (section, key), value in entries:
        by_section.setdefault(section, []).append(f"{key} = {_toml_value(value)}")
    return "".join(f"[{s}]\n" + "\n".join(lines) + "\n" for s, lines in by_section.items())


@_settings(300)
@given(scenario_texts())
def test_scenario_parser_accepts_or_names_the_problem(text):
    try:
        sc = parse_scenario(text, "prop.toml")
    except ScenarioError as exc:
        msg = str(exc)
        assert msg.startswith("prop.toml: ") and len(msg) < 2000
        return
    assert sc["scenario.step"] < sc["scenario.duration"]


@_settings(100)
@given(st.binary(max_size=200))
def test_scenario_file_of_any_bytes_is_read_or_refused(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("bytes") / "s.toml"
    path.write_bytes(data)
    try:
        load_scenario(path)
    except ScenarioError as exc:
        assert "s.toml" in str(exc)


# ---------------------------------------------------------------- fault specs
fault_parts = st.one_of(
    st.text(max_size=30),
    st.builds(
        lambda kind, items: f"{kind}:" + ",".join(f"{k}={v}" for k, v in items),
        st.sampled_from(sorted(KINDS) + ["nope"]),
        st.lists(
            st.tuples(
                st.sampled_from(["node", "p", "n", "t", "dur", "ms", "x"]),
                st.one_of(
                    numbers.map(repr), st.sampled_from(["nan", "inf", "-1", "", "1e999", "a"])
                ),
            ),
            max_size=4,
        ),
    ),
)


@_settings(300)
@given(st.lists(fault_parts, max_size=4).map(";".join))
def test_fault_spec_parser_accepts_or_names_the_problem(spec):
    try:
        rules = parse_faults(spec)
    except FaultSpecError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    assert all(r.kind in KINDS for r in rules)


# ---------------------------------------------------------------- numeric CLI options
option_values = st.one_of(
    numbers.map(repr),
    st.sampled_from(["nan", "inf", "-inf", "1e999", "0", "-0", "x", "", "1e-320"]),
)


def _outcome(capsys, argv):
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own refusals
        rc = exc.code
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    if rc == 0:
        json.loads(out, parse_constant=lambda c: pytest.fail(f"JSON constant {c} in {argv}"))
    else:
        assert rc == 2, (argv, rc, err)
        assert err.count("\n") == 1 and err.endswith("\n"), (argv, err)
    return rc


@_settings(60)
@given(
    st.sampled_from(["zv", "zvd", "zvdd", "ei", "ei2", "si"]),
    st.lists(
        st.tuples(st.sampled_from(["--freq", "--zeta", "--vtol"]), option_values),
        max_size=3,
        unique_by=lambda t: t[0],
    ),
    st.one_of(st.none(), st.integers(-3, 8).map(str), st.sampled_from(["x", "1e3", "40"])),
    st.one_of(st.none(), st.integers(-3, 120).map(str), st.sampled_from(["x", "nan"])),
)
def test_design_numeric_options_run_or_exit_2_in_one_line(capsys, kind, opts, impulses, samples):
    argv = ["design", kind, "--json"]
    for flag, value in opts:
        argv += [f"{flag}={value}"]
    if impulses is not None:
        argv += [f"--impulses={impulses}"]
    if samples is not None:
        argv += [f"--samples={samples}"]
    _outcome(capsys, argv)


@_settings(12)
@given(
    st.lists(
        st.tuples(st.sampled_from(["--vmax", "--amax", "--t-acc", "--step"]), option_values),
        min_size=1,
        max_size=2,
        unique_by=lambda t: t[0],
    )
)
def test_shape_numeric_options_run_or_exit_2_in_one_line(capsys, opts):
    _outcome(capsys, ["shape", "--json", *(f"{f}={v}" for f, v in opts)])


@_settings(12)
@given(
    st.lists(
        st.tuples(st.sampled_from(["--rate", "--duration", "--axes", "--seed"]), option_values),
        min_size=1,
        max_size=2,
        unique_by=lambda t: t[0],
    )
)
def test_can_demo_numeric_options_run_or_exit_2_in_one_line(capsys, opts):
    argv = ["can", "demo", "--json", "--duration=0.02", *(f"{f}={v}" for f, v in opts)]
    _outcome(capsys, argv)


class _WouldRun(Exception):
    """Raised instead of running: every check passed."""


@_settings(40)
@given(
    st.lists(
        st.tuples(
            st.sampled_from(["plant.frequency_scale", "ztd.t_acc", "scenario.duration"]),
            option_values,
            option_values,
            st.one_of(st.integers(-2, 4).map(str), st.sampled_from(["x", "1e9", "100001"])),
        ),
        min_size=1,
        max_size=2,
    ),
    st.one_of(st.none(), st.integers(-2, 400).map(str), st.sampled_from(["x", "1e3"])),
)
def test_sweep_options_are_checked_before_any_run(
    capsys, monkeypatch, tmp_path_factory, axes, workers
):
    import cosim.sweep

    def would_run(*args, **kwargs):
        raise _WouldRun

    monkeypatch.setattr(cosim.sweep, "run_sweep", would_run)
    folder = tmp_path_factory.mktemp("sweep")
    sc = folder / "s.toml"
    sc.write_text("")
    argv = ["sweep", str(sc), "--out", str(folder / "out"), "--json"]
    for key, lo, hi, n in axes:
        argv += ["--vary", f"{key}={lo}:{hi}:{n}"]
    if workers is not None:
        argv += [f"--workers={workers}"]
    try:
        rc = _outcome(capsys, argv)
    except _WouldRun:
        return
    assert rc == 2 and not (folder / "out").exists()
