"""A reader that goes away (``zts ... | head``) stops zts quietly, as it stops any Unix tool."""

from __future__ import annotations

import os
import signal
import subprocess
import sys


def test_closed_stdout_is_a_quiet_sigpipe_exit():
    r, w = os.pipe()
    os.close(r)  # the reader is gone before zts writes a byte: every write fails with EPIPE
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "cosim", "design", "zv", "--freq", "2", "--zeta", "0.1"],
            stdout=w, stderr=subprocess.PIPE, text=True, timeout=120,
        )
    finally:
        os.close(w)
    assert proc.returncode == 128 + signal.SIGPIPE
    assert proc.stderr == ""  # no traceback, no "error" line: the pipe closing is not an error


def test_open_stdout_still_prints():
    proc = subprocess.run(
        [sys.executable, "-m", "cosim", "design", "zv", "--freq", "2", "--zeta", "0.1"],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0
    assert proc.stdout.splitlines()[0].split() == ["shaper", "zv"]
