"""Sweeps: grid parsing, failed points kept with their parameters, process pool and Dask.

The job here is analytic and cheap: the paper SI shaper's residual vibration (paper eq. 7)
at the plant's scaled frequency, so the expected table is known exactly.
"""

from __future__ import annotations

import csv
import json
import os

import numpy as np
import pytest

from cosim.scenario import load_scenario
from cosim.sweep import SweepAxis, SweepError, grid_points, parse_vary, run_sweep
from zts_fmu.analysis import residual_vibration
from zts_fmu.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper

SI = Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES)


def job(scenario):
    f = 4.5 * scenario["plant.frequency_scale"]
    z = 0.05 * scenario["plant.damping_scale"]
    if scenario["plant.damping_scale"] > 1.9:
        raise ValueError("damping out of the model's range")
    return {"v": float(residual_vibration(SI, f, z)), "f_hz": f}


def crashing_job(scenario):
    if scenario["plant.frequency_scale"] == 1.0:
        os._exit(3)  # the worker process dies without a word
    return job(scenario)


def expected(points):
    return [
        float(
            residual_vibration(
                SI, 4.5 * p["plant.frequency_scale"], 0.05 * p.get("plant.damping_scale", 1.0)
            )
        )
        for p in points
    ]


def test_parse_vary_and_grid():
    a = parse_vary("plant.frequency_scale=0.8:1.2:5")
    assert a == SweepAxis("plant.frequency_scale", (0.8, 0.9, 1.0, 1.1, 1.2))
    assert parse_vary("ztd.t_acc=0.2:0.9:1").values == (0.2,)
    pts = grid_points([a, parse_vary("plant.damping_scale=0.5:1.0:2")])
    assert len(pts) == 10 and pts[1] == {"plant.frequency_scale": 0.8, "plant.damping_scale": 1.0}
    for bad, match in [
        ("plant.frequency_scale", "expected KEY=LO:HI:N"),
        ("plant.freq=0:1:2", "unknown scenario key 'plant.freq'"),
        ("ztd.t_acc=0.1:x:3", "LO and HI must be numbers"),
        ("ztd.t_acc=0.1:0.3:0", "N = 0 must be >= 1"),
        ("ztd.t_acc=0.1:0.3", "must be LO:HI:N"),
    ]:
        with pytest.raises(SweepError, match=match):
            parse_vary(bad)


def test_bad_point_values_fail_before_anything_runs():
    with pytest.raises(Exception, match=r"plant.frequency_scale = -0.5"):
        run_sweep(load_scenario(), [parse_vary("plant.frequency_scale=-0.5:1:3")], job, workers=1)


def test_serial_sweep_keeps_failed_points_and_writes_tables(tmp_path):
    axes = [parse_vary("plant.frequency_scale=0.8:1.2:3"), parse_vary("plant.damping_scale=1:2:3")]
    res = run_sweep(load_scenario(), axes, job, workers=1)
    assert len(res.rows) == 9
    failed = res.failed
    assert [f["params"]["plant.damping_scale"] for f in failed] == [2.0, 2.0, 2.0]
    assert all("ValueError: damping out of the model's range" in f["error"] for f in failed)
    ok = [r for r in res.rows if r["ok"]]
    np.testing.assert_allclose(
        [r["metrics"]["v"] for r in ok], expected([r["params"] for r in ok]), rtol=1e-12
    )
    grid = res.grid("v")
    assert grid.shape == (3, 3) and np.isnan(grid[:, 2]).all() and np.isfinite(grid[:, :2]).all()
    res.to_csv(tmp_path / "s.csv")
    res.to_npz(tmp_path / "s.npz")
    res.heatmap(tmp_path / "s.png", "v")
    with open(tmp_path / "s.csv") as f:
        table = list(csv.DictReader(f))
    assert len(table) == 9 and table[2]["ok"] == "0" and "damping" in table[2]["error"]
    assert float(table[0]["v"]) == ok[0]["metrics"]["v"]
    z = np.load(tmp_path / "s.npz")
    np.testing.assert_array_equal(z["metric:v"], res.column("v"))
    assert (tmp_path / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_process_pool_equals_serial_and_survives_a_dead_worker():
    axes = [parse_vary("plant.frequency_scale=0.8:1.2:5")]
    serial = run_sweep(load_scenario(), axes, job, workers=1)
    pooled = run_sweep(load_scenario(), axes, job, workers=2)
    assert pooled.backend == "process" and pooled.workers == 2
    np.testing.assert_array_equal(pooled.column("v"), serial.column("v"))
    crashed = run_sweep(load_scenario(), axes, crashing_job, workers=2)
    assert [f["params"] for f in crashed.failed] == [{"plant.frequency_scale": 1.0}]
    assert "worker process died" in crashed.failed[0]["error"]
    keep = [0, 1, 3, 4]
    np.testing.assert_allclose(crashed.column("v")[keep], serial.column("v")[keep], rtol=0)


def test_dask_local_cluster_two_workers():
    from distributed import Client, LocalCluster

    axes = [parse_vary("plant.frequency_scale=0.8:1.2:3"), parse_vary("plant.damping_scale=1:2:3")]
    serial = run_sweep(load_scenario(), axes, job, workers=1)
    with LocalCluster(
        n_workers=2, processes=False, threads_per_worker=1, dashboard_address=None
    ) as cluster:
        with Client(cluster) as client:
            res = run_sweep(load_scenario(), axes, job, dask_client=client)
        via_address = run_sweep(
            load_scenario(), axes[:1], job, dask_address=cluster.scheduler_address
        )
    assert res.backend == "dask" and res.workers == 2
    np.testing.assert_array_equal(res.column("v"), serial.column("v"))
    assert [f["params"] for f in res.failed] == [f["params"] for f in serial.failed]
    assert len(via_address.rows) == 3 and not via_address.failed


def test_cli_sweep_reports_a_failed_point_and_keeps_the_other(tmp_path, capsys):
    from cosim.cli import main

    sc = tmp_path / "s.toml"
    sc.write_text("[scenario]\nduration = 2.0\n[tracker]\nnoise_mm = 0.0\n")
    out = tmp_path / "out"
    # t_acc = 0.1 s is below the paper shaper's t_n = 0.1766 s: that point must fail
    args = ["sweep", str(sc), "--vary", "ztd.t_acc=0.1:0.25:2", "--workers", "1"]
    assert main(args + ["--out", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert doc["points"] == 2 and doc["metric"] == "ztd.residual_mm"
    assert [f["params"] for f in doc["failed"]] == [{"ztd.t_acc": 0.1}]
    assert "t_acc" in doc["failed"][0]["error"]
    assert np.isnan(doc["values"][0]) and doc["values"][1] > 0
    assert "point {'ztd.t_acc': 0.1} failed" in captured.err
    for name in ("sweep.csv", "sweep.npz", "heatmap.png"):
        assert (out / name).stat().st_size > 0
    assert main(["sweep", str(sc), "--vary", "ztd.tacc=0:1:2"]) == 2
    assert "unknown scenario key 'ztd.tacc'" in capsys.readouterr().err


@pytest.mark.slow
def test_closed_loop_sweep_on_dask_equals_serial():
    # the real job (build the setup, run the ztd variant, measure) on two Dask workers
    import functools

    from distributed import Client, LocalCluster

    from cosim.runner import sweep_job

    sc = load_scenario().replace(
        {"scenario.duration": 1.8, "tracker.noise_mm": 0.0, "program.run": False}
    )
    axes = [parse_vary("plant.damping_scale=0.5:1.5:2")]
    job = functools.partial(sweep_job, variants=("ztd",))
    serial = run_sweep(sc, axes, job, workers=1)
    with LocalCluster(
        n_workers=2, processes=False, threads_per_worker=1, dashboard_address=None
    ) as cl:
        with Client(cl) as client:
            res = run_sweep(sc, axes, job, dask_client=client)
    assert not res.failed and res.workers == 2
    for m in ("ztd.overshoot_mm", "ztd.move_end_s", "ztd.path_deviation_m"):
        np.testing.assert_array_equal(res.column(m), serial.column(m))
    # more joint damping, less overshoot
    assert res.column("ztd.overshoot_mm")[1] < res.column("ztd.overshoot_mm")[0]
