"""What a run loads (issue 24, memory): a CAN run without figures never imports matplotlib
(its import alone is tens of MB of the run's peak resident memory). Checked on the modules
the process holds at its end, not on a figure in MB."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

PROBE = """
import json, runpy, sys
sys.argv = ["zts", "run", sys.argv[1], "--out", sys.argv[2], "--no-plots"]
try:
    runpy.run_module("cosim", run_name="__main__", alter_sys=True)
except SystemExit as exc:
    if exc.code not in (0, None):
        raise
finally:
    print(json.dumps(sorted({m.split(".")[0] for m in sys.modules})))
"""


@pytest.mark.slow
def test_a_can_run_without_figures_does_not_import_matplotlib(tmp_path):
    sc = tmp_path / "can.toml"
    sc.write_text(
        '[scenario]\nduration = 3.0\nvariants = ["ztd"]\n[can]\nenabled = true\n'
        "[program]\nrun = false\n"
    )
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    got = subprocess.run(
        [sys.executable, "-c", PROBE, str(sc), str(tmp_path / "out")],
        capture_output=True, text=True, env=env, timeout=600, check=False,
    )  # fmt: skip
    assert got.returncode == 0, got.stderr[-2000:]
    modules = json.loads(got.stdout.strip().splitlines()[-1])
    assert "hil_mock" in modules and "cosim" in modules  # the CAN path did run
    assert "matplotlib" not in modules
    assert (tmp_path / "out" / "summary.json").is_file()
