"""Bad command-line input: exit status 2, one line on stderr naming the value, no traceback.

Every case runs the dispatcher in-process (``cosim.cli.main``); a few end-to-end checks run
the installed entry point in a subprocess. Outputs that exist before a failing command
must come out of it unchanged.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from cosim.cli import main
from cosim.commands.common import replace_atomically


def _fail(capsys, argv):
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse errors exit from inside parse_args
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def _assert_one_line(rc, out, err, word):
    assert rc == 2, (rc, err)
    assert out == ""
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert "Traceback" not in err
    assert word in err, err


@pytest.fixture
def files(tmp_path):
    """Paths the cases refer to: a file, a folder, a binary and a column-less CSV."""
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder\n")
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\xff\xfe\x00garbage\x00\n\x01\x02")
    nocol = tmp_path / "nocol.csv"
    nocol.write_text("t,x,y,q1,q2,q3,q4,q5,q6\n0,1.8,0,0,0,0,0,0,0\n")
    return {
        "FILE": str(a_file),
        "DIR": str(tmp_path),
        "MISSING": str(tmp_path / "no" / "such" / "folder"),
        "BINARY": str(binary),
        "NOCOL": str(nocol),
    }


# (argv with placeholders from the fixture, a word the one line must hold)
CASES = [
    # design
    (["design", "zv", "--vtol", "0.1"], "--vtol"),
    (["design", "si", "--samples", "100000000"], "--samples"),
    (["design", "si", "--impulses", "40"], "--impulses"),
    (["design", "si", "--freq", "nan"], "argument --freq: expected a finite number, got 'nan'"),
    (["design", "si", "--plot", "DIR"], "it is a folder"),
    (["design", "si", "--plot", "DIR/noext"], ".png"),
    (["design", "si", "--plot", "MISSING/v.png"], "not an existing folder"),
    (["design", "si", "--plot", "FILE/v.png"], "not an existing folder"),
    # shape
    (["shape", "--step", "10"], "--step 10.0"),
    (["shape", "--vmax", "1e-9"], "T = 1e+09 s"),
    (["shape", "--t-acc", "-0.1"], "t_acc = -0.1"),
    (["shape", "--t-acc", "5"], "t_acc = 5.0"),
    (["shape", "--profile", "quintic", "--jmax", "nan"], "argument --jmax: expected a finite"),
    (["shape", "--joint-amax", "-1"], "--joint-amax"),
    (["shape", "--plot", "DIR"], "it is a folder"),
    (["shape", "--plot", "MISSING/f1.png"], "not an existing folder"),
    # fmu build, build-plant
    (["fmu", "build", "--out", "MISSING"], "not an existing folder"),
    (["fmu", "build", "--out", "FILE"], "it is a file"),
    (["fmu", "build", "--step", "5"], "--step 5.0"),
    (["fmu", "build", "--profile", "external", "--step", "1e-7", "--out", "DIR"], "buffer"),
    (["fmu", "build", "--move-duration", "1e12", "--out", "DIR"], "1e15 steps"),
    (["fmu", "build-plant", "--step", "1e-12"], "1e-12"),
    (["fmu", "build-plant", "--out", "FILE"], "it is a file"),
    (["fmu", "build-plant", "--out", "MISSING"], "not an existing folder"),
    # identify
    (["identify", "BINARY"], "not a readable CSV"),
    (["identify", "NOCOL"], "'z'"),
    (["identify", "NOCOL", "--poses", "3"], "--poses"),
    (["identify", "NOCOL", "--seed", "1"], "--seed"),
    (["identify", "--simulate", "--seed", "-1"], "--seed"),
    (["identify", "--simulate", "--poses", "100000000"], "--poses"),
    (["identify", "--simulate", "--plot", "MISSING/i.png"], "not an existing folder"),
    (["identify", "--simulate", "--plot", "DIR"], "it is a folder"),
    # can
    (["can", "demo", "--duration", "1e9"], "--duration"),
    (["can", "demo", "--realtime", "--rate", "1", "--duration", "1e5"], "--duration"),
    (["can", "demo", "--data-bitrate", "5e6"], "--fd"),
    (["can", "demo", "--duration", "0.01", "--faults", "drop:node=99,p=0.5"], "node=99"),
    (["can", "eds", "--out", "MISSING"], "not an existing folder"),
    (["can", "eds", "--out", "FILE/x"], "not an existing folder"),
    (["can", "dbc", "--out", "DIR"], "it is a folder"),
    (["can", "dbc", "--out", "DIR/x.txt"], ".dbc"),
    (["can", "dbc", "--out", "MISSING/x.dbc"], "not an existing folder"),
    (["can", "demo", "--bitrate", "1e-308"], "argument --bitrate: 1e-308: it must be >= 10000"),
    (["can", "demo", "--strict"], "--strict judges wall-clock cycles: add --realtime"),
    # the silently accepted and runaway values
    (["shape", "--radius", "-1"], "argument --radius: -1: it must be >= 0"),
    (["shape", "--radius", "nan"], "argument --radius: expected a finite number"),
    (["design", "settle", "--max-duration", "1e9"], "--max-duration 1000000000.0: at most 5 s"),
    (["design", "settle", "--grid-ms", "1e-9"], "--grid-ms 1e-09: at least 0.5 ms"),
    (["design", "settle", "--max-duration", "4", "--grid-ms", "1"], "4000 candidate"),
    (["run", "--variants", "nope"], "--variants: 'nope' is not one of"),
    (["run", "--variants", ","], "--variants: give at least one variant name"),
    (["run", "--variants", "ztd,ztd"], "a variant is listed twice"),
    (["fmu", "info", "MISSING/x.fmu"], "no such file"),
    (["fmu", "info", "BINARY"], "not an FMU"),
]


def _fill(argv, files):
    out = []
    for a in argv:
        for key, value in files.items():
            if a == key or a.startswith(key + "/"):
                a = value + a[len(key) :]
        out.append(a)
    return out


@pytest.mark.parametrize(("argv", "word"), CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_input_is_one_line_and_exit_2(capsys, files, argv, word):
    _assert_one_line(*_fail(capsys, _fill(argv, files)), word)


@pytest.mark.parametrize(
    "argv",
    [
        ["design", "si", "--freq", "-1", "--plot", "OUT.png"],
        ["shape", "--t-acc", "-0.1", "--plot", "OUT.png"],
        ["identify", "--simulate", "--seed", "-1", "--plot", "OUT.png"],
    ],
    ids=["design", "shape", "identify"],
)
def test_failing_command_keeps_an_existing_plot(capsys, tmp_path, argv):
    png = tmp_path / "OUT.png"
    png.write_bytes(b"an earlier figure")
    argv = [str(png) if a == "OUT.png" else a for a in argv]
    rc, out, err = _fail(capsys, argv)
    assert rc == 2, err
    assert png.read_bytes() == b"an earlier figure"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["OUT.png"]


def test_failing_dbc_export_keeps_an_existing_file(capsys, tmp_path):
    dbc = tmp_path / "bus.dbc"
    dbc.write_text("earlier\n")
    rc, _, err = _fail(capsys, ["can", "dbc", "--out", str(dbc), "--axes", "0"])
    assert rc == 2 and "--axes" in err
    assert dbc.read_text() == "earlier\n"


def test_replace_atomically_keeps_the_old_file_when_writing_fails(tmp_path):
    target = tmp_path / "fig.png"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError), replace_atomically(str(target)) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(b"half")
        raise RuntimeError("the plot failed half-way")
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png"]
    with replace_atomically(str(target)) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(b"new")
    assert target.read_bytes() == b"new"


def test_an_os_error_in_a_command_is_one_line(capsys, monkeypatch, tmp_path):
    """The last resort: a file error the checks did not foresee is still one line."""
    import cosim.commands.design as design_cmd

    def unwritable(shaper, info, path):
        raise PermissionError(13, "Permission denied", path)

    monkeypatch.setattr(design_cmd, "shaper_figure", unwritable)
    rc, out, err = _fail(capsys, ["design", "zv", "--plot", str(tmp_path / "v.png")])
    _assert_one_line(rc, out, err, "Permission denied")


def _zts(*args):
    exe = os.path.join(os.path.dirname(sys.executable), "zts")
    cmd = [exe, *args] if os.path.exists(exe) else [sys.executable, "-m", "cosim", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def test_end_to_end_no_arguments_help_and_group_without_subcommand():
    r = _zts()
    assert r.returncode == 2 and "COMMAND" in r.stderr
    r = _zts("--help")
    assert r.returncode == 0 and "design" in r.stdout and "identify" in r.stdout
    r = _zts("fmu")
    assert r.returncode == 2 and "build-plant" in r.stderr and "Traceback" not in r.stderr


def test_end_to_end_bad_value_has_no_traceback():
    r = _zts("design", "si", "--zeta", "inf")
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "argument --zeta: expected a finite number" in r.stderr


def test_building_the_parser_imports_no_numerics():
    """`zts --help` stays fast: the command modules import numpy etc. only when they run."""
    code = (
        "import sys; from cosim.cli import build_parser; build_parser(); "
        "print(sorted(m for m in ('numpy', 'scipy', 'matplotlib', 'pinocchio', 'fmpy', "
        "'can', 'canopen') if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


# --- the runner's commands: checked before any co-simulation runs -----------------------


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["run", "--out", "/nonexistent-zts/deeper/run"], "is not an existing folder"),
        (["sweep", "SCEN", "--vary", "plant.frequency_scale=1.2:0.8:5"], "must be below HI"),
        (["sweep", "SCEN", "--vary", "plant.frequency_scale=0.8:1.2:0"], "must be >= 1"),
        (["log", "summary", "DIR"], "is a folder"),
    ],
)
def test_runner_commands_refuse_bad_arguments_first(tmp_path, capsys, argv, needle):
    from cosim.cli import main

    scen = tmp_path / "s.toml"
    scen.write_text('[scenario]\nname = "x"\n')
    argv = [str(scen) if a == "SCEN" else str(tmp_path) if a == "DIR" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


# --- bad scenario files: one line and exit 2 in `run` and `sweep` ------------------------
BAD_SCENARIO_FILES = {
    "garbage": (bytes(range(256)) * 4, "not UTF-8 text (byte 0x80 at offset 128)"),
    "bad-utf8": (b'[scenario]\nname = "caf' + b"\xe9" + b'"\n', "not UTF-8 text"),
    "utf16": ('[scenario]\nname = "x"\n'.encode("utf-16"), "is UTF-16 text"),
    "nested-500": (
        ("[scenario]\nname = " + "[" * 500 + "]" * 500 + "\n").encode(),
        "nested too deep",
    ),
    "inline-500": (
        ("[scenario]\nname = " + "{a = " * 500 + "1" + "}" * 500).encode(),
        "nested too deep",
    ),
    "nul": (b'[scenario]\nname = "\x00"\n', "not valid TOML"),
}


@pytest.mark.parametrize("command", ["run", "sweep"])
@pytest.mark.parametrize("case", sorted(BAD_SCENARIO_FILES))
def test_bad_scenario_files_are_one_line_and_exit_2(tmp_path, capsys, command, case):
    data, word = BAD_SCENARIO_FILES[case]
    scen = tmp_path / "bad.toml"
    scen.write_bytes(data)
    out = tmp_path / "out"
    argv = [command, str(scen), "--out", str(out)]
    if command == "sweep":
        argv += ["--vary", "ztd.t_acc=0.2:0.3:2"]
    rc, stdout, err = _fail(capsys, argv)
    _assert_one_line(rc, stdout, err, word)
    assert "bad.toml" in err
    assert not out.exists()


CONTRADICTIONS = [
    (["design", "si", "--zeta", "0.1", "--zeta-range", "0", "0.1"], "contradict each other"),
    (["shape", "--zeta", "0.1", "--zeta-range", "0", "0.1"], "contradict each other"),
    (
        [
            "sweep",
            "SCEN",
            "--vary",
            "ztd.t_acc=0.2:0.3:2",
            "--workers",
            "2",
            "--dask",
            "tcp://127.0.0.1:9",
        ],
        "--workers and --dask exclude each other",
    ),
]


@pytest.mark.parametrize(("argv", "word"), CONTRADICTIONS, ids=[c[0][0] for c in CONTRADICTIONS])
def test_contradictory_options_are_refused(tmp_path, capsys, argv, word):
    scen = tmp_path / "s.toml"
    scen.write_text("")
    argv = [str(scen) if a == "SCEN" else a for a in argv]
    _assert_one_line(*_fail(capsys, argv), word)


# --- runaway sizes: refused from the scenario before any co-simulation -------------------
RUNAWAY = [
    ("[scenario]\nstep = 1e-5\nduration = 1e5\n", "scenario.duration = 100000.0 s is 1e+10 steps"),
    ('[shaper]\nkind = "zv"\nfreq = 1e-9\n', "shaper.freq: the shaper lasts at least 5e+08 s"),
    ('[shaper]\nkind = "si"\nband = [1e-10, 1e-9]\n', "shaper.band: the shaper lasts"),
    ("[profile]\nv_max = 1e-9\n", "profile.v_max = 1e-09: the 1 m move takes at least 1e+09 s"),
    ("[profile]\na_max = 1e-12\n", "profile.a_max = 1e-12"),
    ("[profile]\nj_max = 1e-20\n", "profile.j_max = 1e-20"),
    ("[program]\ndwell = [9e3, 9e3, 9e3]\n", "program: its moves and dwells take at least 2.7e+04"),
]


@pytest.mark.parametrize("command", ["run", "sweep"])
@pytest.mark.parametrize(("text", "word"), RUNAWAY, ids=[r[1].split(":")[0] for r in RUNAWAY])
def test_runaway_sizes_are_refused_before_any_run(tmp_path, capsys, command, text, word):
    from cosim.experiment.bounds import MAX_RUN_STEPS

    scen = tmp_path / "big.toml"
    scen.write_text(text)
    argv = [command, str(scen), "--out", str(tmp_path / "out")]
    if command == "sweep":
        argv += ["--vary", "ztd.t_acc=0.2:0.3:2"]
    rc, out, err = _fail(capsys, argv)
    _assert_one_line(rc, out, err, word)
    assert f"more than {MAX_RUN_STEPS} steps" in err
    assert not (tmp_path / "out").exists()


def test_a_sweep_axis_into_a_runaway_size_is_refused_before_any_run(tmp_path, capsys):
    scen = tmp_path / "s.toml"
    scen.write_text("")
    argv = ["sweep", str(scen), "--vary", "scenario.duration=2:1e9:3", "--out", str(tmp_path / "o")]
    _assert_one_line(*_fail(capsys, argv), "scenario.duration = 500000001.0: it must be <= 1e+06")
    assert not (tmp_path / "o").exists()


def test_the_largest_run_that_fits_is_accepted():
    from cosim.experiment.bounds import MAX_RUN_STEPS
    from cosim.experiment.scenario import parse_scenario

    sc = parse_scenario(f"[scenario]\nduration = {MAX_RUN_STEPS * 0.001}\n")
    assert sc.n_steps == MAX_RUN_STEPS


def test_a_run_with_can_has_the_bound_of_any_run(tmp_path, capsys):
    # CAN frames stream to disk as the traces do (cosim.engine.traces): no bound of their own
    from cosim.experiment.bounds import MAX_RUN_STEPS
    from cosim.experiment.scenario import load_scenario

    scen = tmp_path / "can.toml"
    scen.write_text(f"[scenario]\nduration = {MAX_RUN_STEPS * 0.001}\n[can]\nenabled = true\n")
    assert load_scenario(scen).n_steps == MAX_RUN_STEPS
    scen.write_text(
        f"[scenario]\nduration = {MAX_RUN_STEPS * 0.001 + 1}\n[can]\nenabled = true\n"
    )
    rc, out, err = _fail(capsys, ["run", str(scen), "--out", str(tmp_path / "o")])
    _assert_one_line(rc, out, err, f"more than {MAX_RUN_STEPS} steps")
