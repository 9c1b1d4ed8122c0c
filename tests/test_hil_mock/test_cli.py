"""`zts can demo|eds|dbc`: the command-line contract (names, JSON keys, exit status 2)."""

import json

import canopen
import cantools
import pytest

from cosim.cli import main

KEYS = {"rate_hz", "cycles", "lost_frames", "late_feedback", "jitter_p99_us", "bus_load",
        "events", "final_states"}  # fmt: skip


def run_json(capsys, *argv):
    assert main(["can", "demo", *argv, "--json"]) == 0
    out = capsys.readouterr()
    return json.loads(out.out), out.err


def test_demo_json_contract(capsys):
    d, err = run_json(
        capsys,
        *("--axes", "3", "--rate", "1000", "--duration", "0.6", "--fd"),
        *("--faults", "drive_fault:node=2,t=0.05"),
    )
    assert KEYS <= set(d)
    assert d["cycles"] == 600 and d["rate_hz"] == 1000.0 and d["jitter_p99_us"] is None
    # CAN FD carries 3 axes at 1 kHz (classic CAN would need 113 %, the wire would queue)
    assert d["lost_frames"] == 0 and d["late_feedback"] == 0
    assert d["wire"]["late_cycles"] == 0
    assert d["final_states"] == {
        "1": "OPERATION ENABLED",
        "2": "OPERATION ENABLED",
        "3": "OPERATION ENABLED",
    }
    assert all(set(e) == {"t", "node", "kind", "detail"} for e in d["events"])
    assert any(e["kind"] == "emcy" and e["node"] == 2 for e in d["events"])
    assert d["bus_load"]["axes"] == 3 and "load" in d["bus_load"]
    assert "warning" not in err  # CAN FD 1 / 5 Mbit/s: 52.8 %
    _, err = run_json(capsys, *("--axes", "3", "--rate", "1000", "--duration", "0.01"))
    assert "warning" in err  # 3 axes at 1 kHz on classic CAN: 113 % of 1 Mbit/s


def test_demo_is_deterministic_and_seeded(capsys):
    a, _ = run_json(
        capsys, "--axes", "2", "--duration", "0.2", "--faults", "drop:p=0.05", "--seed", "4"
    )
    b, _ = run_json(
        capsys, "--axes", "2", "--duration", "0.2", "--faults", "drop:p=0.05", "--seed", "4"
    )
    assert a == {**b, "cost_per_cycle_us": a["cost_per_cycle_us"]}
    assert a["lost_frames"] > 0


def test_demo_default_fits_and_1khz_says_what_fits(capsys):
    d, err = run_json(capsys, "--duration", "0.02")
    # 6 axes at 250 Hz: 2 315 bits a cycle and 4 550 bit/s of heartbeats, 62.4 % of 1 Mbit/s
    assert d["rate_hz"] == 250.0 and d["cycles"] == 5 and "warning" not in err
    assert d["bus_load"]["load"] == pytest.approx((2315 * 250 + 7 * 65 / 0.1) / 1e6)
    d, err = run_json(capsys, "--duration", "0.01", "--rate", "1000")  # the overloaded one
    assert d["bus_load"]["load"] > 2.0
    assert 400 < d["bus_load"]["max_rate_hz"] < 450
    assert f"{d['bus_load']['max_rate_hz']:.0f} Hz fits" in err


@pytest.mark.parametrize(
    "argv, named",
    [
        (["--faults", "drop:node=2,p=2"], "p=2.0"),
        (["--faults", "explode:p=1"], "'explode'"),
        (["--axes", "0"], "--axes"),
        (["--rate", "3000", "--strict-load"], "695.0 %"),
        (["--rate", "333"], "0x60C2"),
    ],
)
def test_bad_values_exit_2_with_one_line(capsys, argv, named):
    assert main(["can", "demo", "--duration", "0.01", *argv]) == 2
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if "error" in x]
    assert len(lines) == 1 and named in lines[0]


def test_argparse_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["can", "demo", "--rate", "-5"])
    assert info.value.code == 2
    assert "rate must be a finite number > 0" in capsys.readouterr().err


def test_eds_and_dbc_export(tmp_path, capsys):
    assert main(["can", "eds", "--out", str(tmp_path / "eds")]) == 0
    eds = capsys.readouterr().out.strip()
    assert canopen.import_od(eds, node_id=1)[0x6502].default == 1 << 7
    assert main(["can", "dbc", "--out", str(tmp_path / "x.dbc"), "--axes", "2"]) == 0
    db = cantools.database.load_file(capsys.readouterr().out.strip())
    assert db.get_message_by_frame_id(0x182).name == "TPDO1_node2"


def test_realtime_overrun_warns_and_strict_exits_1(capsys, monkeypatch):
    import time

    import hil_mock.realtime as realtime

    def stalling(axes, duration_s):
        stalled = []

        def q(t):
            if t > 0.01 and not stalled:
                stalled.append(t)
                time.sleep(0.005)  # this cycle starts late: the next ones overrun
            return [0.0] * axes

        return q

    monkeypatch.setattr(realtime, "demo_trajectory", stalling)
    argv = ["can", "demo", "--realtime", "--axes", "1", "--rate", "1000", "--duration", "0.05"]
    argv += ["--json"]
    assert main(argv) == 0  # without --strict an overrun is a warning
    out = capsys.readouterr()
    assert "warning: achieved" in out.err and json.loads(out.out)["overruns"] >= 1
    assert main([*argv, "--strict"]) == 1
    out = capsys.readouterr()
    assert "--strict" in out.err.splitlines()[-1] and json.loads(out.out)["overruns"] >= 1


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_demo_writes_its_frame_log_for_python_can_and_cantools(tmp_path, capsys, suffix):
    import can

    from hil_mock.dbc import export_dbc

    path = tmp_path / f"frames{suffix}"
    argv = ["--axes", "2", "--duration", "0.02", "--log", str(path)]
    d, _ = run_json(capsys, *argv)
    got = list(can.LogReader(str(path)))
    assert len(got) == d["frames"]  # every frame on the wire, bring-up included
    db = cantools.database.load_file(str(export_dbc(tmp_path / "zts.dbc", axes=2)))
    rpdo = [m for m in got if m.arbitration_id == 0x201]
    assert len(rpdo) == d["cycles"]  # one RPDO1 a cycle
    last = db.decode_message(0x201, bytes(rpdo[-1].data))
    assert last["Controlword"] == 0x0F
    # the log's clock is the run's: the last RPDO1 went out at the last cycle, t = 0.02 s,
    # and is stamped at its end of frame, 125 bits at 1 Mbit/s later
    assert rpdo[-1].timestamp == pytest.approx(0.02 + 125e-6, abs=1e-6)


def test_demo_log_needs_a_known_format(capsys):
    assert main(["can", "demo", "--duration", "0.01", "--log", "frames.txt"]) == 2
    assert "'.txt'" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, named",
    [
        (["can", "demo", "--realtime", "--rt-priority", "0"], "got 0"),
        (["can", "demo", "--rt-priority", "5"], "--rt-priority 5 applies to --realtime"),
        (["can", "drives", "--rt-priority", "100", "--duration", "0.1"], "got 100"),
    ],
)
def test_a_bad_realtime_priority_is_one_line(capsys, argv, named):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and named in err[0]


def test_the_demo_help_states_the_loads_the_bus_model_gives():
    from cosim.commands.can import DEFAULT_RATE_HZ, HELP_LOADS_PERCENT
    from hil_mock.busmodel import bus_load

    assert DEFAULT_RATE_HZ in HELP_LOADS_PERCENT
    for rate, percent in HELP_LOADS_PERCENT.items():
        assert round(100 * bus_load(6, rate, 1_000_000).load, 1) == percent
