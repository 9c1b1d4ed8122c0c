"""`zts run --out`: a non-empty folder is refused before the run, --force replaces zts's files."""

from __future__ import annotations

import json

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
