"""SIGINT and SIGTERM to real `zts sweep` and `zts run` processes: every worker stops, no
process is left behind, finished work is kept and a resumed sweep completes it."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

psutil = pytest.importorskip("psutil")

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# Liveness bound only (the measured stop time is in benchmarks/bench_sweep.py): a run that
# ignores the signal would hang here for minutes.
GONE_WITHIN_S = 15.0


def _zts(args, **kw):
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return psutil.Popen(
        [sys.executable, "-m", "cosim", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # a process group of its own: the test's Ctrl-C stays ours
        **kw,
    )


def _wait_for(cond, timeout, what):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _descendants(proc):
    try:
        return proc.children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _signal_and_reap(proc, sig):
    kids = _descendants(proc)
    assert kids, "the command has no worker processes to stop"
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=GONE_WITHIN_S)
    _gone, alive = psutil.wait_procs(kids, timeout=GONE_WITHIN_S)
    for p in alive:  # clean up before failing
        p.kill()
    assert not alive, f"orphaned workers: {[p.pid for p in alive]}"
    return proc.returncode, out, err


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_interrupted_sweep_stops_its_workers_keeps_points_and_resumes(tmp_path, sig):
    sc = tmp_path / "s.toml"
    sc.write_text("[scenario]\nduration = 2.5\n[program]\nrun = false\n")
    out = tmp_path / "sweep"
    vary = ["--vary", "plant.damping_scale=0.5:1.5:6"]
    proc = _zts(["sweep", str(sc), *vary, "--workers", "2", "--out", str(out)], cwd=tmp_path)
    points = out / "points.jsonl"
    _wait_for(lambda: points.exists() and points.read_text().count("\n") >= 1, 300, "a point")
    rc, _out, err = _signal_and_reap(proc, sig)
    assert rc == 128 + sig, err
    assert "Traceback" not in err, err
    kept = points.read_text().count("\n")
    assert 1 <= kept < 6
    assert f"{kept} of 6 points kept" in err and "--resume" in err
    assert not (out / "sweep.csv").exists()  # no table claims a finished sweep

    done = _zts(["sweep", "--resume", str(out), "--workers", "2", "--json"], cwd=tmp_path)
    stdout, stderr = done.communicate(timeout=600)
    assert done.returncode == 0, stderr
    assert stderr.count("sweep: ") == 6 - kept  # only the missing points ran
    doc = json.loads(stdout, parse_constant=lambda c: pytest.fail(f"JSON constant {c}"))
    assert doc["points"] == 6 and not doc["failed"]
    assert all(isinstance(v, float) for v in doc["values"])


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_interrupted_run_stops_its_workers_and_claims_no_results(tmp_path, sig):
    out = tmp_path / "run"
    proc = _zts(["run", "--out", str(out), "--no-plots"], cwd=tmp_path)
    since = []

    def workers_busy():
        if len(_descendants(proc)) >= 2:
            since.append(time.monotonic())
            return since[-1] - since[0] > 1.0
        since.clear()
        return False

    _wait_for(workers_busy, 300, "two busy workers")
    rc, _out, err = _signal_and_reap(proc, sig)
    assert rc == 128 + sig, err
    assert "Traceback" not in err, err
    assert not (out / "summary.json").exists() and not (out / "run.mcap").exists()


SHORT = (
    '[scenario]\nduration = 1.5\nvariants = ["unshaped", "ztd"]\n'
    '[plant]\nkind = "linear"\n[tracker]\nnoise_mm = 0.0\n[program]\nrun = false\n'
)


def test_a_run_interrupted_while_writing_removes_what_it_wrote(tmp_path, monkeypatch):
    import cosim.output.figures.run
    from cosim.experiment.scenario import parse_scenario
    from cosim.runner import run_scenario

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cosim.output.figures.run, "write_figures", interrupted)
    out = tmp_path / "o"
    with pytest.raises(KeyboardInterrupt):
        run_scenario(parse_scenario(SHORT), out, plots=True, quiet=True, workers=1)
    assert list(out.iterdir()) == []  # the finished MCAP went with the rest


@pytest.mark.slow
def test_log_summary_tells_a_complete_run_folder_from_an_incomplete_one(tmp_path, capsys):
    from cosim.cli import main
    from cosim.output.mcap_log import RunLog

    sc = tmp_path / "short.toml"
    sc.write_text(SHORT)
    out = tmp_path / "o"
    assert main(["run", str(sc), "--out", str(out), "--no-plots", "--json"]) == 0
    capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["files"]) == {"run.mcap"}
    mcap = str(out / "run.mcap")

    def log_summary():
        assert main(["log", "summary", mcap, "--json"]) == 0
        cap = capsys.readouterr()
        return json.loads(cap.out)["run_folder"], cap.err

    state, err = log_summary()
    assert state == {"complete": True, "reason": None} and err == ""
    # the file replaced by another log: the table no longer matches
    kept = (out / "run.mcap").read_bytes()
    with RunLog(out / "run.mcap") as rl:
        rl.metrics("ztd", {"settle_s": 1.0})
    state, err = log_summary()
    assert not state["complete"] and "run.mcap is not the file the run wrote" in state["reason"]
    assert err.count("\n") == 1 and "warning: incomplete run folder" in err
    # the summary gone (a run stopped before its last write)
    (out / "run.mcap").write_bytes(kept)
    (out / "summary.json").unlink()
    state, err = log_summary()
    assert not state["complete"] and "no summary.json beside it" in state["reason"]
