"""Every example runs as a user would run it, in a fresh folder, and the help text is current.

Each ``examples/*.py`` runs in a subprocess whose working folder is a new empty folder
(an example that needs an output folder gets a new one inside it); it must exit 0 without a
traceback and leave nothing in the repository. examples/ztd_controller.c is compiled and
checked by tests/test_zts_fmu/blocks/test_c_core.py. The help of ``zts run`` must name
every variant of the built-in scenario and their number.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted(p.name for p in (ROOT / "examples").glob("*.py"))

# arguments of the examples that write files: a folder that does not exist yet (made by
# the example), and for the robustness map a 2 x 1 grid instead of 5 x 3
ARGS = {
    "robustness_map.py": ["{tmp}/new/map", "2", "1"],
    "own_plant_fmu.py": ["{tmp}/new/own"],
}
# what each example's output must show (a figure the example computes)
SHOWS = {
    "own_plant_fmu.py": "fits: True",
    "robustness_map.py": "2 runs in",
    "shape_reference_move.py": "auto t_acc = 0.000 s",
    "run_scenario.py": "ztd_identified",
}


def _git_status() -> str:
    try:
        r = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=ROOT,
                           capture_output=True, text=True, timeout=30)  # fmt: skip
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return r.stdout if r.returncode == 0 else ""


def test_every_example_is_tested():
    assert set(EXAMPLES) >= set(ARGS) | set(SHOWS)
    assert len(EXAMPLES) >= 8


@pytest.mark.slow
@pytest.mark.parametrize("name", EXAMPLES)
def test_example_runs_in_a_fresh_folder(tmp_path, name):
    before = _git_status()
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    args = [a.format(tmp=tmp_path) for a in ARGS.get(name, [])]
    env = dict(os.environ, MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, str(ROOT / "examples" / name), *args], cwd=cwd,
                       capture_output=True, text=True, timeout=600, env=env)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Traceback" not in r.stderr
    if name in SHOWS:
        assert SHOWS[name] in r.stdout, r.stdout[-2000:]
    if name in ARGS:
        assert any((tmp_path / "new").iterdir()), "the example wrote nothing into its folder"
    assert _git_status() == before, "the example wrote into the repository"


def test_run_help_names_every_variant_of_the_built_in_scenario(capsys):
    import tomllib

    from cosim.cli import main
    from cosim.experiment.scenario import default_scenario_text

    names = tomllib.loads(default_scenario_text())["scenario"]["variants"]
    with pytest.raises(SystemExit):
        main(["run", "-h"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"with its {len(names)} variants" in text
    for name in names:
        assert name in text, name
