"""`zts run --out`: a non-empty folder is refused before the run, --force replaces zts's files."""

from __future__ import annotations

import json
import os

import pytest

from cosim.cli import main

SHORT = (
    '[scenario]\nduration = 2.0\nvariants = ["unshaped", "ztd"]\n'
    '[plant]\nkind = "linear"\n[tracker]\nnoise_mm = 0.0\n[program]\nrun = false\n'
)


def test_non_empty_out_is_refused_in_one_line(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "fig11_z.png").write_bytes(b"old")
    assert main(["run", "--out", str(out), "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "the folder is not empty (1 entries: fig11_z.png)" in err[0] and "--force" in err[0]
    assert (out / "fig11_z.png").read_bytes() == b"old"  # nothing touched


@pytest.mark.slow
def test_force_replaces_what_zts_wrote_and_keeps_other_files(tmp_path, capsys):
    sc = tmp_path / "short.toml"
    sc.write_text(SHORT)
    out = tmp_path / "o"
    out.mkdir()
    for name in ("fig11_z.png", "program.png", "summary.json"):
        (out / name).write_text("from an earlier run")
    (out / "notes.txt").write_text("mine")
    args = ["run", str(sc), "--out", str(out), "--json", "--no-plots", "--force"]
    assert main(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "run.mcap", "summary.json"]
    assert (out / "notes.txt").read_text() == "mine"
    assert json.loads((out / "summary.json").read_text())["variants"] == doc["variants"]


# ---------------------------------------------------------------- the --out lock, --force
def test_the_lock_lets_one_writer_in_and_names_itself_to_the_second(tmp_path):
    from cosim.output.run_folder import LOCK, FolderLocked, locked_folder

    folder = str(tmp_path / "run")
    with locked_folder(folder):
        assert (tmp_path / "run" / LOCK).read_text().strip() == str(os.getpid())
        want = rf"--out .* is locked by .*{LOCK}.*process {os.getpid()}"
        with pytest.raises(FolderLocked, match=want), locked_folder(folder):
            pass
    assert not (tmp_path / "run").exists()  # made by the block and left empty: removed


def test_a_lock_left_by_a_killed_run_is_taken_over(tmp_path):
    import subprocess
    import sys

    from cosim.output.run_folder import LOCK, locked_folder

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    (tmp_path / LOCK).write_text(dead.stdout)
    with locked_folder(str(tmp_path)):
        assert (tmp_path / LOCK).read_text().strip() == str(os.getpid())
    assert not (tmp_path / LOCK).exists()


def _old_run(folder):
    from cosim.output.run_folder import write_summary_last

    (folder / "run.mcap").write_bytes(b"old log")
    (folder / "notes.txt").write_text("mine")
    write_summary_last(str(folder), {"run_dir": str(folder), "mcap": str(folder / "run.mcap")},
                       ["run.mcap"])  # fmt: skip


def test_force_replaces_the_old_run_only_once_the_new_one_is_complete(tmp_path):
    import json

    from cosim.output.run_folder import folder_status, staged_run, write_summary_last

    _old_run(tmp_path)
    names = ("summary.json", "run.mcap", "fig01_paths.png")
    with staged_run(str(tmp_path), names) as stage:
        # while the new run writes, the old one is whole
        assert folder_status(str(tmp_path))[0]
        with open(os.path.join(stage, "run.mcap"), "wb") as f:
            f.write(b"new log")
        write_summary_last(stage, {"run_dir": os.path.abspath(stage),
                                   "mcap": os.path.join(os.path.abspath(stage), "run.mcap")},
                           ["run.mcap"])  # fmt: skip
    assert (tmp_path / "run.mcap").read_bytes() == b"new log"
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["run_dir"] == str(tmp_path) and summary["mcap"] == str(tmp_path / "run.mcap")
    assert folder_status(str(tmp_path)) == (True, "")
    assert (tmp_path / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "run.mcap", "summary.json"]


def test_force_keeps_the_old_run_when_the_new_one_fails(tmp_path):
    from cosim.output.run_folder import folder_status, staged_run

    _old_run(tmp_path)
    before = (tmp_path / "summary.json").read_bytes()
    with pytest.raises(RuntimeError), staged_run(str(tmp_path), ("summary.json", "run.mcap")) as st:
        with open(os.path.join(st, "run.mcap"), "wb") as f:
            f.write(b"half a new log")
        raise RuntimeError("the new run failed half-way")
    assert (tmp_path / "summary.json").read_bytes() == before
    assert (tmp_path / "run.mcap").read_bytes() == b"old log"
    assert folder_status(str(tmp_path)) == (True, "")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "run.mcap", "summary.json"]


@pytest.mark.slow
def test_of_two_concurrent_runs_into_one_folder_exactly_one_succeeds(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "cosim", "run", "--variants", "unshaped", "--no-plots",
           "--out", str(out)]  # fmt: skip
    procs = [subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(2)]  # fmt: skip
    results = [(p.wait(timeout=600), p.stderr.read()) for p in procs]
    codes = sorted(rc for rc, _ in results)
    assert codes == [0, 2], results
    (err,) = [e for rc, e in results if rc == 2]
    assert ".zts-lock" in err and err.count("\n") == 1 and "Traceback" not in err
    from cosim.output.run_folder import folder_status

    assert folder_status(str(out)) == (True, "")
