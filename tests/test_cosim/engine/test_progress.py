"""The run's progress: steps counted where the master loops, one bar drawn on a terminal."""

from __future__ import annotations

import os
import pty
import sys
import time

import numpy as np

from cosim.engine import progress
from cosim.engine.blocks import Playback
from cosim.engine.master import Master


def _loop(n):
    m = Master(1e-3)
    m.add(Playback({"y": np.zeros(4)}, name="c"))
    m.record("c.y")
    m.run(n)


def test_without_a_counting_run_nothing_is_counted():
    assert progress.step_callback(100) == (None, 0)
    _loop(10)  # no counters: no cost, no error


def test_every_master_loop_in_the_block_is_counted_whole():
    with progress.counting():
        _loop(1000)
        _loop(333)  # not a multiple of the report interval: the rest counted at the end
        announced, taken = progress._counters
        assert announced.value == 1333 and taken.value == 1333


def test_forked_workers_count_into_the_same_counters():
    import multiprocessing

    with progress.counting():
        ctx = multiprocessing.get_context("fork")
        procs = [ctx.Process(target=_loop, args=(700,)) for _ in range(2)]
        for p in procs:
            p.start()
        for p in procs:
            p.join(60)
        announced, taken = progress._counters
        assert announced.value == 1400 and taken.value == 1400


def test_the_bar_is_drawn_on_a_terminal_and_redrawn_while_nothing_steps(monkeypatch):
    master, slave = pty.openpty()
    tty = os.fdopen(slave, "w")
    monkeypatch.setattr(sys, "stderr", tty)
    with progress.counting(), progress.bar("zts run: test"):
        cb, every = progress.step_callback(4000)
        assert every == progress.STEP_EVERY
        cb(1000, 4000)
        time.sleep(3 * progress.REFRESH_S)
        progress.write("a line above the bar")
        time.sleep(2 * progress.REFRESH_S)
    tty.flush()
    text = os.read(master, 1 << 16).decode("utf-8", "replace")
    tty.close()
    os.close(master)
    assert "zts run: test" in text and "25%" in text and "1.00k/4.00k" in text
    assert "a line above the bar" in text
    # redrawn every REFRESH_S: the elapsed time moves although no step was taken
    assert text.count("zts run: test") >= 3


def test_no_bar_when_stderr_is_no_terminal(capsys):
    with progress.counting(), progress.bar("zts run: test"):
        progress.step_callback(10)[0](10, 10)
        time.sleep(2 * progress.REFRESH_S)
    assert capsys.readouterr().err == ""
