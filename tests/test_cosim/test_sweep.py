"""Sweeps: grid parsing, failed points kept with their parameters, process pool and Dask.

The job here is analytic and cheap: the paper SI shaper's residual vibration (paper eq. 7)
at the plant's scaled frequency, so the expected table is known exactly.
"""

from __future__ import annotations

import csv
import functools
import json
import os

import numpy as np
import pytest
from support import PAPER_SI as SI

from cosim.experiment.scenario import load_scenario
from cosim.sweep import SweepAxis, SweepError, grid_points, parse_vary, run_sweep
from zts_fmu.shaping.analysis import residual_vibration


def _reject_constant(name):
    raise ValueError(f"non-standard JSON constant {name}")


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
    sc.write_text(
        '[scenario]\nduration = 2.0\nvariants = ["unshaped", "ztd"]\n[tracker]\nnoise_mm = 0.0\n'
        "[can]\nenabled = true\n[program]\nrun = false\n"
    )
    out = tmp_path / "out"
    # a value the scenario's table cannot judge alone fails its point when it is set up: a
    # SYNC every 3.33 ms is no whole number of 1 ms steps (hil_mock.config.CanConfig)
    args = ["sweep", str(sc), "--vary", "can.rate_hz=300:500:2", "--workers", "1"]
    assert main(args + ["--out", str(out), "--json", "--metric", "ztd.overshoot_mm"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out, parse_constant=_reject_constant)
    assert doc["points"] == 2 and doc["metric"] == "ztd.overshoot_mm"
    assert [f["params"] for f in doc["failed"]] == [{"can.rate_hz": 300.0}]
    assert "whole number of steps" in doc["failed"][0]["error"]
    # RFC 8259 has no NaN: the failed point's value is null, with the reason beside it
    assert doc["values"][0] is None and doc["values"][1] > 0
    assert doc["null_reasons"]["values[0]"].startswith("point failed: ")
    assert "whole number of steps" in doc["null_reasons"]["values[0]"]
    assert "point {'can.rate_hz': 300.0} failed" in captured.err
    # a value the table judges is refused before any point runs: t_acc = 1.6 s >= T = 1.5 s
    assert main(["sweep", str(sc), "--vary", "ztd.t_acc=0.25:1.6:2", "--out",
                 str(tmp_path / "o2")]) == 2  # fmt: skip
    assert "ztd.t_acc = 1.6 s must satisfy 0 <= t_acc < T" in capsys.readouterr().err
    assert not (tmp_path / "o2").exists()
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


# ------------------------------------------------------------------ bounds and checks
def test_grid_and_worker_bounds_are_checked_before_anything_is_built():
    from cosim.sweep import MAX_POINTS, check_sweep, max_workers

    big = [parse_vary("plant.frequency_scale=0.5:1.5:10000"), parse_vary("ztd.t_acc=0.2:0.3:10000")]
    with pytest.raises(
        SweepError, match=f"10000 x 10000 = 100000000 points, more than {MAX_POINTS}"
    ):
        grid_points(big)
    axes = [parse_vary("plant.frequency_scale=0.8:1.2:3")]
    with pytest.raises(SweepError, match=f"more than {max_workers()}"):
        check_sweep(load_scenario(), axes, workers=max_workers() + 1)
    with pytest.raises(SweepError, match="exclude each other"):
        check_sweep(load_scenario(), axes, workers=2, dask_address="tcp://127.0.0.1:1")
    assert len(check_sweep(load_scenario(), axes, workers=max_workers())) == 3


def test_a_pool_never_has_more_workers_than_points():
    res = run_sweep(
        load_scenario(), [parse_vary("plant.frequency_scale=0.8:1.2:2")], job, workers=8
    )
    assert res.backend == "process" and res.workers == 2


@pytest.mark.parametrize(
    ("extra", "word"),
    [
        (["--workers", "2", "--dask", "tcp://127.0.0.1:9"], "exclude each other"),
        (["--workers", "100000"], "workers = 100000"),
        (["--metric", "joint.residual_mm"], "--metric 'joint.residual_mm'"),
        (["--metric", "nodot"], "--metric 'nodot'"),
        (["--metric", "ztd.residualmm"], "'residualmm' is not one of move_end_s"),
        (["--vary", "ztd.t_acc=0.2:0.3:100000"], "more than 10000"),
        (
            ["--vary", "plant.frequency_scale=0.5:1.5:400", "--vary", "ztd.t_acc=0.2:0.3:400"],
            "160000 points",
        ),
        (["--vary", "plant.frequency_scale=-1:1:3"], "plant.frequency_scale = -1.0"),
        (["--variants", "nope"], "'nope'"),
        (["--dask-tls-ca", "x.pem"], "--dask-tls-* need --dask"),
        (["--dask", "tcp://127.0.0.1:9", "--dask-tls-ca", "x.pem"], "tls:// address"),
    ],
)
def test_cli_sweep_errors_leave_no_output_folder(tmp_path, capsys, extra, word):
    from cosim.cli import main

    sc = tmp_path / "s.toml"
    sc.write_text("[scenario]\nduration = 2.0\n")
    out = tmp_path / "out"
    argv = ["sweep", str(sc), "--out", str(out)]
    if not any(a == "--vary" for a in extra):
        argv += ["--vary", "plant.frequency_scale=0.9:1.1:2"]
    assert main(argv + extra) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and word in err, err
    assert not out.exists()


def test_cli_sweep_refuses_a_non_empty_out_folder_unless_force(tmp_path, capsys):
    from cosim.cli import main

    sc = tmp_path / "s.toml"
    sc.write_text("[scenario]\nduration = 2.0\n[program]\nrun = false\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "sweep.csv").write_text("an earlier sweep's table")
    (out / "heatmap.png").write_text("an earlier sweep's heat map")
    argv = ["sweep", str(sc), "--vary", "plant.frequency_scale=1:1:1", "--variants", "unshaped"]
    argv += ["--workers", "1", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not empty (3 entries" in err and "--force" in err, err
    assert sorted(p.name for p in out.iterdir()) == ["heatmap.png", "notes.txt", "sweep.csv"]
    assert (out / "sweep.csv").read_text() == "an earlier sweep's table"
    assert main(argv + ["--force", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out, parse_constant=_reject_constant)
    assert doc["points"] == 1 and not doc["failed"]
    assert (out / "notes.txt").read_text() == "mine"  # not zts's: left alone
    assert _csv_rows(out / "sweep.csv")[0]["plant.frequency_scale"] == "1.0"
    assert (out / "heatmap.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len((out / "points.jsonl").read_text().splitlines()) == 1
    # --resume finishes the sweep in its own (full) folder: --force has no meaning there
    assert main(["sweep", "--resume", str(out), "--force"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "do not give --force" in err, err


# ------------------------------------------------------------------ resume
def _cli_sweep(tmp_path, capsys, argv):
    from cosim.cli import main

    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap


def _csv_rows(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r.pop("wall_s")
    return rows


@pytest.mark.slow
def test_resume_runs_only_the_missing_points_and_equals_an_uninterrupted_sweep(tmp_path, capsys):
    sc = tmp_path / "s.toml"
    sc.write_text("[scenario]\nduration = 1.8\n[program]\nrun = false\n")
    vary = ["--vary", "plant.damping_scale=0.5:1.5:3"]
    whole, part = tmp_path / "whole", tmp_path / "part"
    base = ["sweep", str(sc), *vary, "--workers", "1", "--json"]
    rc, cap = _cli_sweep(tmp_path, capsys, base + ["--out", str(whole)])
    assert rc == 0, cap.err
    rc, cap = _cli_sweep(tmp_path, capsys, base + ["--out", str(part)])
    assert rc == 0, cap.err
    # an interrupt after the first point: only its line is on disk, the last one cut short
    lines = (part / "points.jsonl").read_text().splitlines()
    assert len(lines) == 3
    (part / "points.jsonl").write_text(lines[0] + "\n" + lines[1][: len(lines[1]) // 2])
    for name in ("sweep.csv", "sweep.npz", "heatmap.png"):
        (part / name).unlink()
    rc, cap = _cli_sweep(tmp_path, capsys, ["sweep", "--resume", str(part), "--json"])
    assert rc == 0, cap.err
    assert cap.err.count("sweep: ") == 2  # progress lines: points 2 and 3 ran, 1 did not
    assert "sweep: 2/3 runs" in cap.err and "sweep: 3/3 runs" in cap.err
    doc = json.loads(cap.out, parse_constant=_reject_constant)
    assert doc["points"] == 3 and not doc["failed"]
    assert _csv_rows(part / "sweep.csv") == _csv_rows(whole / "sweep.csv")
    assert len((part / "points.jsonl").read_text().splitlines()) == 3


def test_resume_refuses_other_options_and_foreign_folders(tmp_path, capsys):
    from cosim.cli import main

    assert main(["sweep", "--resume", str(tmp_path)]) == 2
    assert "no spec.json there" in capsys.readouterr().err
    assert main(["sweep", "s.toml", "--resume", str(tmp_path)]) == 2
    assert "do not give SCENARIO.toml" in capsys.readouterr().err
    assert main(["sweep"]) == 2
    assert "give SCENARIO.toml" in capsys.readouterr().err


def test_store_rejects_points_of_another_grid(tmp_path):
    from cosim.sweep import SweepStore

    store = SweepStore.create(tmp_path, {"x": 1})
    store.append(
        0, {"plant.frequency_scale": 0.7}, {"ok": True, "metrics": {}, "error": "", "wall_s": 0.0}
    )
    axes = [parse_vary("plant.frequency_scale=0.8:1.2:3")]
    with pytest.raises(SweepError, match="not point 0 of this sweep's grid"):
        run_sweep(load_scenario(), axes, job, workers=1, store=store)


def test_store_keeps_each_finished_point_and_a_resumed_sweep_skips_it(tmp_path):
    from cosim.sweep import SweepStore

    axes = [parse_vary("plant.frequency_scale=0.8:1.2:3")]
    store = SweepStore.create(tmp_path, {})
    first = run_sweep(load_scenario(), axes, job, workers=1, store=store)
    calls = []

    def counting_job(scenario):
        calls.append(scenario["plant.frequency_scale"])
        return job(scenario)

    lines = (tmp_path / "points.jsonl").read_text().splitlines()
    (tmp_path / "points.jsonl").write_text("\n".join(lines[:2]) + "\n")
    again = run_sweep(load_scenario(), axes, counting_job, workers=1, store=store)
    assert calls == [1.2]
    np.testing.assert_array_equal(again.column("v"), first.column("v"))


# ------------------------------------------------------------------ Dask trust
def _garbage_server(payload: bytes | None):
    import socket
    import threading

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen()
    conns = []

    def serve():
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            conns.append(c)
            if payload:
                c.sendall(payload)

    threading.Thread(target=serve, daemon=True).start()
    return srv, conns


@pytest.mark.parametrize(
    ("payload", "word"),
    [
        (b"HTTP/1.1 200 OK\r\n\r\n", "claims"),  # read as a 3.5e18-byte frame without a probe
        (b"\x10\x00\x00\x00\x00\x00\x00\x00" + b"\xc1" * 16, "does not speak the Dask protocol"),
        (None, "no Dask greeting within 0.5 s"),
    ],
    ids=["http", "bad-frame", "silent"],
)
def test_a_peer_that_does_not_speak_dask_is_refused(payload, word):
    from cosim.sweep import probe_dask_scheduler

    srv, conns = _garbage_server(payload)
    try:
        with pytest.raises(SweepError, match=word):
            probe_dask_scheduler(f"tcp://127.0.0.1:{srv.getsockname()[1]}", timeout_s=0.5)
    finally:
        srv.close()
        for c in conns:
            c.close()


def test_cli_sweep_refuses_a_garbage_peer_in_one_line(tmp_path, capsys):
    from cosim.cli import main

    sc = tmp_path / "s.toml"
    sc.write_text("")
    srv, conns = _garbage_server(b"SSH-2.0-OpenSSH_9.6\r\n")
    address = f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    out = tmp_path / "out"
    argv = ["sweep", str(sc), "--vary", "ztd.t_acc=0.2:0.3:2", "--dask", address, "--out", str(out)]
    try:
        rc = main(argv)
    finally:
        srv.close()
        for c in conns:
            c.close()
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "does not speak the Dask protocol" in err, err
    assert not out.exists()


def test_probe_accepts_a_real_scheduler():
    from distributed import LocalCluster

    from cosim.sweep import probe_dask_scheduler

    with LocalCluster(
        n_workers=0, processes=False, protocol="tcp", dashboard_address=None
    ) as cluster:
        probe_dask_scheduler(cluster.scheduler_address, timeout_s=5)


def _tls_files(folder):
    """A CA and one certificate it signs (for both ends), made with openssl."""
    import shutil
    import subprocess

    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")
    ca_key, ca, key, csr, cert = (
        str(folder / n) for n in ("ca.key", "ca.pem", "k.pem", "c.csr", "c.pem")
    )
    run = functools.partial(subprocess.run, check=True, capture_output=True)
    run(
        [
            "openssl",
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-keyout",
            ca_key,
            "-out",
            ca,
            "-days",
            "1",
            "-subj",
            "/CN=zts-test-ca",
        ]
    )
    run(
        [
            "openssl",
            "req",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-keyout",
            key,
            "-out",
            csr,
            "-subj",
            "/CN=localhost",
        ]
    )
    ext = folder / "ext.cnf"
    ext.write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    run(
        [
            "openssl",
            "x509",
            "-req",
            "-in",
            csr,
            "-CA",
            ca,
            "-CAkey",
            ca_key,
            "-CAcreateserial",
            "-out",
            cert,
            "-days",
            "1",
            "-extfile",
            str(ext),
        ]
    )
    return ca, cert, key


@pytest.mark.slow
def test_dask_over_tls_runs_with_certificates_and_refuses_without(tmp_path, capsys):
    from distributed import LocalCluster, Security

    from cosim.cli import main

    ca, cert, key = _tls_files(tmp_path)
    server = Security(
        tls_ca_file=ca,
        tls_scheduler_cert=cert,
        tls_scheduler_key=key,
        tls_worker_cert=cert,
        tls_worker_key=key,
        tls_client_cert=cert,
        tls_client_key=key,
        require_encryption=True,
    )
    axes = [parse_vary("plant.frequency_scale=0.8:1.2:3")]
    with LocalCluster(
        n_workers=1,
        processes=False,
        protocol="tls",
        security=server,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tls://")
        client_sec = Security(
            tls_ca_file=ca, tls_client_cert=cert, tls_client_key=key, require_encryption=True
        )
        res = run_sweep(load_scenario(), axes, job, dask_address=address, dask_security=client_sec)
        np.testing.assert_allclose(res.column("v"), expected(res.points), rtol=1e-12)
        with pytest.raises(SweepError, match="cannot connect to the Dask scheduler"):
            run_sweep(load_scenario(), axes, job, dask_address=address)
        # the command line builds the same Security from its options and checks them first
        sc = tmp_path / "s.toml"
        sc.write_text("")
        argv = [
            "sweep",
            str(sc),
            "--vary",
            "ztd.t_acc=0.2:0.3:2",
            "--dask",
            address,
            "--dask-tls-ca",
            ca,
            "--dask-tls-cert",
            cert,
        ]
        assert main(argv) == 2
        assert "needs --dask-tls-key as well" in capsys.readouterr().err


@pytest.mark.slow
def test_fixed_shaper_holds_the_nominal_design_over_the_grid(tmp_path, capsys):
    # re-tuning designs ZV for each point's identified mode; --fixed-shaper designs it once
    # on the nominal plant: its duration (the delay at t_acc = 0, half a damped period)
    # is then the same at every point, and p95 settle per variant is reported
    from cosim.cli import main

    sc = tmp_path / "s.toml"
    sc.write_text(
        "[scenario]\nduration = 3.0\n[tracker]\nnoise_mm = 0.0\n[program]\nrun = false\n"
    )
    base = ["sweep", str(sc), "--vary", "plant.frequency_scale=0.8:1.2:2", "--workers", "1",
            "--variants", "zv_identified", "--metric", "zv_identified.delay_s",
            "--json"]  # fmt: skip
    assert main([*base, "--out", str(tmp_path / "fixed"), "--fixed-shaper"]) == 0
    fixed = json.loads(capsys.readouterr().out, parse_constant=_reject_constant)
    assert main([*base, "--out", str(tmp_path / "tuned")]) == 0
    tuned = json.loads(capsys.readouterr().out, parse_constant=_reject_constant)
    assert fixed["fixed_shaper"] is True and tuned["fixed_shaper"] is False
    assert fixed["values"][0] == fixed["values"][1]  # one design over the grid
    # re-tuned: ZV's half period follows the mode, 1 / (2 f_d) with f scaled by 0.8, 1.2
    assert tuned["values"][0] > tuned["values"][1] * 1.3
    for doc in (fixed, tuned):
        p95 = doc["p95_settle_s"]["zv_identified"]
        assert p95 is not None and p95 > 1.4
