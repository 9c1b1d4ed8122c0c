"""The bad-day harness: hundreds of bad inputs over every subcommand, 0 tracebacks, 0 hangs.

Generated, not listed by hand, so a new flag or key is covered the day it appears:

- every numeric flag of every subcommand (walked from ``cosim.cli.build_parser``) with
  values no number check may take (nan, inf, -inf, 1e999, a 5000-digit integer, text, an
  empty string; for integer flags also 1.5 and 2^64);
- every numeric key of the scenario table (``cosim.experiment.scenario.SPEC``) with nan,
  inf, -inf, +-1e308, +-10^400 (an integer beyond the float range), a string and a table,
  through ``zts run`` and ``zts sweep``: refused before the run header, naming the key;
- every JSON a command reads (a mode map for ``modes show``, ``shape --map``, ``poses
  --map``; a sweep's spec.json and points.jsonl for ``sweep --resume``; a run's
  summary.json for ``log summary``) nested 100,000 deep, with a 5000-digit number,
  as a list instead of an object, wrongly typed, and too large.

Each case runs in-process (``cosim.cli.main``) under a 20 s alarm: exit 2 and one line on
stderr (0 for the JSON readers that only warn), no traceback, nothing written.
"""

from __future__ import annotations

import argparse
import json
import signal

import pytest

from cosim.cli import build_parser, main
from cosim.commands.common import bounded_int, finite_float

CASE_S = 20  # no bad value may keep a command busy: it is refused before any work


class Hang(Exception):
    pass


def _alarm(_signum, _frame):
    raise Hang(f"no answer within {CASE_S} s")


def _run(capsys, argv):
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(CASE_S)
    try:
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    out, err = capsys.readouterr()
    return rc, out, err


def _one_line(rc, err, word=None):
    assert rc == 2, (rc, err[-2000:])
    assert "Traceback" not in err and "internal error" not in err, err[-2000:]
    assert err.count("\n") == 1 and err.endswith("\n"), err[-2000:]
    if word is not None:
        assert word in err, err


# ---------------------------------------------------------------- every numeric flag
def _subparsers(parser, prefix=()):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _subparsers(sub, (*prefix, name))
    if prefix:
        yield prefix, parser


def _is_numeric(action) -> str | None:
    t = action.type
    if t in (float, finite_float) or getattr(t, "__qualname__", "").startswith(
        ("number.", "_positive.")
    ):
        return "float"
    if t in (int, bounded_int):
        return "int"
    return None


BAD_FLOAT = ["nan", "inf", "-inf", "1e999", "9" * 5000, "abc", ""]
BAD_INT = ["nan", "1.5", "abc", "", str(2**64), "9" * 5000]


def _flag_cases():
    cases = []
    for path, parser in _subparsers(build_parser()):
        for action in parser._actions:
            kind = _is_numeric(action)
            if kind is None or not action.option_strings:
                continue
            flag = action.option_strings[-1]
            n = action.nargs if isinstance(action.nargs, int) else 1
            for bad in BAD_FLOAT if kind == "float" else BAD_INT:
                cases.append(([*path, flag, *([bad] * n)], flag))
    return cases


FLAG_CASES = _flag_cases()


def test_the_harness_covers_every_subcommand_and_hundreds_of_flags():
    commands = {tuple(c[0][: 2 if c[0][0] in ("fmu", "can", "modes", "log", "ssp") else 1])
                for c in FLAG_CASES}  # fmt: skip
    assert len(FLAG_CASES) >= 300, len(FLAG_CASES)
    for must in [("run",), ("sweep",), ("shape",), ("design",), ("identify",), ("poses",),
                 ("can", "demo"), ("fmu", "build"), ("fmu", "build-plant")]:  # fmt: skip
        assert must in commands or must[0] in ("run", "poses"), must


@pytest.mark.parametrize(
    ("argv", "flag"), FLAG_CASES, ids=[" ".join(c[0])[:80] for c in FLAG_CASES]
)
def test_a_bad_number_for_any_flag_is_one_line_naming_it(
    capsys, tmp_path, monkeypatch, argv, flag
):
    monkeypatch.chdir(tmp_path)  # nothing a case might write lands in the repository
    rc, out, err = _run(capsys, argv)
    _one_line(rc, err, flag)
    assert out == ""
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- every numeric scenario key
def _numeric_keys():
    from cosim.experiment.scenario import SPEC

    keys = []
    for section, table in SPEC.items():
        for key, (check, default) in table.items():
            if getattr(check, "bounds", None) is not None or key in ("t_acc", "rate_hz") or (
                isinstance(default, int | float) and not isinstance(default, bool)
            ):
                keys.append((section, key, default))
    return keys


BAD_TOML = ["nan", "inf", "-inf", "1e308", "-1e308", "1" + "0" * 400, "-1" + "0" * 400,
            "'text'", "{ a = 1 }"]  # fmt: skip


def _toml_value(default, bad):
    if isinstance(default, list) and default and isinstance(default[0], list):
        return "[[" + ", ".join([bad] * len(default[0])) + "]" + ", [1.8, 0.5, 0.8]" * (
            len(default) - 1) + "]"  # fmt: skip
    if isinstance(default, list):
        return "[" + ", ".join([bad] * max(1, len(default))) + "]"
    return bad


def _key_cases():
    cases = []
    for section, key, default in _numeric_keys():
        for bad in BAD_TOML:
            cases.append((section, key, _toml_value(default, bad)))
    return cases


KEY_CASES = _key_cases()


# zts sweep reads its scenario through the same checks as zts run: the quick loop runs the
# run half, CI both
@pytest.mark.parametrize("command", ["run", pytest.param("sweep", marks=pytest.mark.slow)])
@pytest.mark.parametrize(("section", "key", "value"), KEY_CASES,
                         ids=[f"{s}.{k}={v[:20]}" for s, k, v in KEY_CASES])  # fmt: skip
def test_a_bad_number_for_any_scenario_key_is_refused_before_any_run(
    capsys, tmp_path, command, section, key, value
):
    scen = tmp_path / "bad.toml"
    scen.write_text(f"[{section}]\n{key} = {value}\n")
    argv = [command, str(scen), "--out", str(tmp_path / "out")]
    if command == "sweep":
        argv += ["--vary", "tracker.seed=1:2:2"]
    rc, out, err = _run(capsys, argv)
    _one_line(rc, err, f"{section}.{key}")
    assert "zts run: spot-weld" not in err  # before the run header
    assert not (tmp_path / "out").exists()


def test_there_are_hundreds_of_key_cases():
    assert len(KEY_CASES) * 2 >= 400


# ---------------------------------------------------------------- every JSON reader
DEEP = "[" * 100_000 + "]" * 100_000
HOSTILE = {
    "deep": DEEP,
    "digits": '{"schema": "' + "x" + '", "n": ' + "9" * 5000 + "}",
    "list": "[1, 2, 3]",
    "typed": '{"schema": 5, "points": {"a": 1}, "scenario_text": 3, "vary": "x", "files": 7}',
    "nan": '{"a": NaN}',
    "garbage": "\x00\xff not json",
}


@pytest.mark.parametrize("what", sorted(HOSTILE))
@pytest.mark.parametrize("reader", ["modes show", "shape --map", "poses --map"])
def test_a_hostile_mode_map_is_one_line(capsys, tmp_path, reader, what):
    path = tmp_path / "map.json"
    path.write_text(HOSTILE[what], encoding="utf-8", errors="surrogateescape")
    argv = {
        "modes show": ["modes", "show", str(path)],
        "shape --map": ["shape", "--map", str(path)],
        "poses --map": ["poses", "--map", str(path)],
    }[reader]
    rc, out, err = _run(capsys, argv)
    _one_line(rc, err)


@pytest.mark.parametrize("what", sorted(HOSTILE))
def test_a_hostile_sweep_spec_is_one_line(capsys, tmp_path, what):
    folder = tmp_path / "sweep"
    folder.mkdir()
    (folder / "spec.json").write_text(HOSTILE[what], encoding="utf-8")
    rc, out, err = _run(capsys, ["sweep", "--resume", str(folder)])
    _one_line(rc, err, "spec.json")


def test_a_wrongly_typed_sweep_spec_names_the_field(capsys, tmp_path):
    folder = tmp_path / "sweep"
    folder.mkdir()
    spec = {"scenario_text": "", "scenario_source": "s.toml", "vary": [3], "variants": "ztd",
            "metric": None, "points": 2, "fixed_shaper": False}  # fmt: skip
    (folder / "spec.json").write_text(json.dumps(spec))
    rc, out, err = _run(capsys, ["sweep", "--resume", str(folder)])
    _one_line(rc, err, "'vary'")
    spec["vary"], spec["points"] = ["tracker.seed=1:2:2"], "two"
    (folder / "spec.json").write_text(json.dumps(spec))
    rc, out, err = _run(capsys, ["sweep", "--resume", str(folder)])
    _one_line(rc, err, "'points' is a str")


@pytest.mark.parametrize("what", sorted(HOSTILE))
def test_a_hostile_summary_json_is_reported_not_raised(capsys, tmp_path, what):
    # log summary reads the run folder's summary.json to say whether the run is complete
    from cosim.output.run_folder import folder_status

    (tmp_path / "summary.json").write_text(HOSTILE[what], encoding="utf-8")
    complete, reason = folder_status(str(tmp_path))
    assert not complete and reason


# ---------------------------------------------------------------- finite but absurd values
ABSURD = [
    (["shape", "--from", "1e9", "1e9", "1e9"], "--from"),  # was a ruckig error, exit 1
    (["shape", "--to", "0", "-101", "0"], "--to"),
    (["shape", "--via", "1e9", "0", "0", "--path", "arc"], "--via"),
    (["shape", "--freq", "1e-9"], "t_n = 7.94693e+08 s"),  # was a 5.78 TiB allocation
    (["shape", "--vmax", "1e9"], "--vmax"),
    (["shape", "--amax", "1e5"], "--amax"),
    (["shape", "--jmax", "1e7"], "--jmax"),
    (["shape", "--hard-vmax", "101"], "--hard-vmax"),
    (["shape", "--hard-amax", "1e300"], "--hard-amax"),
]


@pytest.mark.parametrize(("argv", "word"), ABSURD, ids=[" ".join(a)[:60] for a, _ in ABSURD])
def test_a_finite_but_absurd_value_is_one_line_before_any_work(
    capsys, tmp_path, monkeypatch, argv, word
):
    monkeypatch.chdir(tmp_path)
    rc, out, err = _run(capsys, argv)
    _one_line(rc, err, word)
    assert out == "" and list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- list keys of numbers
LIST_KEYS = [("robustness", k) for k in ("frequency_scale", "damping_scale", "design_frequency",
                                          "design_damping")]  # fmt: skip
LIST_BAD = ["[nan]", "[1e300]", "[-1]", "[1" + "0" * 400 + "]", "[0.5, inf]", "['x']", "7"]


@pytest.mark.parametrize("bad", LIST_BAD, ids=[b[:12] for b in LIST_BAD])
@pytest.mark.parametrize(("section", "key"), LIST_KEYS, ids=[k for _s, k in LIST_KEYS])
def test_a_bad_number_in_a_list_key_is_refused_before_any_run(capsys, tmp_path, section, key,
                                                             bad):  # fmt: skip
    scen = tmp_path / "bad.toml"
    scen.write_text(f"[{section}]\n{key} = {bad}\n")
    rc, out, err = _run(capsys, ["run", str(scen), "--robustness", "--out", str(tmp_path / "o")])
    _one_line(rc, err, f"{section}.{key}")
    assert not (tmp_path / "o").exists()
