"""The runner's ``[can]`` section: a checked configuration (hil_mock.config.CanConfig), the
bus-load warning as ``zts can demo`` gives it, ``strict_load`` an error before any run,
and the frames of every variant in the MCAP."""

from pathlib import Path

import numpy as np
import pytest

from hil_mock.busmodel import bus_load
from hil_mock.config import CanConfig
from hil_mock.errors import BusLoadError, CanConfigError


def test_config_from_a_mapping_checks_every_key():
    cfg = CanConfig.from_mapping(
        {"enabled": True, "bitrate": 5e5, "faults": "drop:p=0.01", "seed": 3}
    )
    assert cfg.block_options()["bitrate"] == 5e5 and cfg.block_options()["seed"] == 3
    assert CanConfig.from_mapping({"fd": True, "data_bitrate": 0.0}).data_bitrate is None
    # the CAN cycle: 500 Hz by default (2 ms), 0 for one SYNC a step, the wire timed
    opts = CanConfig.from_mapping({}).block_options()
    assert opts["cycle_period_s"] == 2e-3 and opts["wire_timing"] is True
    assert CanConfig.from_mapping({"rate_hz": 0}).block_options()["cycle_period_s"] is None
    assert CanConfig.from_mapping({"rate_hz": 250.0}).cycle_rate(1000.0) == 250.0
    for bad, named in [
        ({"bitrate": -1.0}, "can.bitrate"),
        ({"fd": False, "data_bitrate": 5e6}, "can.fd"),
        ({"rate_hz": -5.0}, "can.rate_hz"),
        ({"fd": True, "data_bitrate": 1e5}, "can.data_bitrate"),
        ({"faults": "lose:p=1"}, "'lose'"),
        ({"velocity_feedforward": False}, "velocity_feedforward"),
        ({"rate": 500}, "can.rate"),
    ]:
        with pytest.raises(CanConfigError, match=named):
            CanConfig.from_mapping(bad)


def test_config_load_is_the_bus_model():
    cfg = CanConfig.from_mapping({"fd": True, "data_bitrate": 8e6, "rate_hz": 0})
    want = bus_load(
        6, 1000.0, 1e6, fd=True, data_bitrate=8e6, feedforward=True, acceleration_feedforward=True
    )
    assert cfg.load(6, 1000.0) == want
    assert want.load == pytest.approx(1.153, abs=5e-4)  # one SYNC a millisecond never fits
    # the default fits: CAN FD 1 / 5 Mbit/s at 500 Hz, 67.5 %, below the warning level
    default = CanConfig.from_mapping({}).load(6, 1000.0)
    assert default.rate_hz == 500.0 and default.warning is None
    assert default.load == pytest.approx(
        bus_load(6, 500.0, 1e6, fd=True, feedforward=True, acceleration_feedforward=True).load
    )
    assert round(100 * default.load, 1) == 67.5
    overloaded = {"strict_load": True, "fd": False, "rate_hz": 0}
    with pytest.raises(BusLoadError, match="313.0 %"):
        CanConfig.from_mapping(overloaded).load(6, 1000.0)


@pytest.mark.slow
def test_zts_run_with_can_logs_every_variant_with_wire_times(tmp_path, capsys):
    import json

    from mcap.reader import make_reader

    from cosim.experiment.scenario import load_scenario
    from cosim.runner import run_scenario

    sc = load_scenario().replace(
        {
            "can.enabled": True,
            "scenario.duration": 0.3,
            "scenario.variants": ["unshaped", "ztd"],
            "program.run": False,
        }
    )
    out = run_scenario(sc, tmp_path / "run", plots=False, quiet=True, workers=1)
    assert "bus load" not in capsys.readouterr().err  # the default bus fits: no warning
    for name in ("unshaped", "ztd"):
        m = out["variants"][name]  # what the wire did, measured: 67.5 % modelled
        assert m["can_bus_load"] == pytest.approx(0.675, abs=0.01)
        assert m["can_late_cycles"] == 0 and m["can_feedback_latency_max_s"] < 2e-3
    with open(out["mcap"], "rb") as fh:
        reader = make_reader(fh)
        topics = {c.topic for c in reader.get_summary().channels.values()}
        stamps = [
            json.loads(m.data)["timestamp"] for _, c, m in reader.iter_messages(topics=["/ztd/can"])
        ]
    assert {"/unshaped/can", "/ztd/can"} <= topics
    # frames carry their end-of-frame times: SYNC 2 ms apart, the rest in between, so
    # few stamps fall on whole milliseconds
    ns = np.array([s["sec"] * 1_000_000_000 + s["nsec"] for s in stamps])
    assert np.all(np.diff(ns) >= 0) and np.mean(ns % 1_000_000 != 0) > 0.9


@pytest.mark.slow
def test_overloaded_example_warns_and_shows_late_feedback(tmp_path, capsys):
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.setup import build_setup
    from cosim.experiment.wiring import wire
    from cosim.runner import run_scenario

    path = Path(__file__).parents[2] / "examples" / "scenarios" / "can_overloaded.toml"
    sc = load_scenario(path).replace({"scenario.duration": 0.3})
    out = run_scenario(sc, None, plots=False, quiet=True, workers=1)
    # 6 axes at 1 kHz with both feedforward offsets on 1 Mbit/s classic CAN: 313 %
    assert "zts run: warning: bus load 313.0 %" in capsys.readouterr().err
    assert set(out["variants"]) == {"unshaped", "ztd"}
    with pytest.raises(BusLoadError, match="313.0 %"):
        run_scenario(sc.replace({"can.strict_load": True}), None, plots=False, quiet=True)
    # the summary says what the wire did: every cycle late, the bus full, long queues
    for v in out["variants"].values():
        assert v["can_late_cycles"] == 301 and v["can_bus_load"] >= 0.999
        assert v["can_queue_delay_max_s"] > 0.1
    # ... and the master stops the axes
    m, *_ = wire(build_setup(sc), "ztd")
    try:
        m.run(300)
        blk = m.blocks["can"]
        w, events = blk.wire_summary(), {e["kind"] for e in blk.events()}
    finally:
        for b in m.blocks.values():
            getattr(b, "close", lambda: None)()
    assert w["late_cycles"] == 301 and w["cycles_without_all_feedback"] > 200
    # the master stops every axis; SYNCs stuck in its queue fault the drives (0x8700)
    assert {"feedback_lost", "quick_stop", "drive_fault", "emcy"} <= events
