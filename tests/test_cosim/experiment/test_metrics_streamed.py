"""The metrics of a trace read in blocks equal the metrics of the whole trace, exactly."""

from __future__ import annotations

import numpy as np
import pytest
from support import cases

from cosim.engine.traces import MemoryTrace
from cosim.experiment.metrics import move_metrics, move_metrics_streamed


def _trace(rng, m, h=1e-3):
    """A rest-to-rest move with a ringing response, noise, and rows after the end."""
    t = np.arange(m) * h
    T = rng.uniform(0.2, 0.7) * t[-1]
    s = np.clip(t / T, 0, 1)
    s = s * s * (3 - 2 * s)  # smooth 0 -> 1 by T, then at rest
    a, b = rng.normal(size=3), rng.normal(size=3)
    p_cmd = a + s[:, None] * (b - a)
    f, z, amp = rng.uniform(2, 6), rng.uniform(0.01, 0.2), rng.uniform(1e-4, 5e-3)
    ring = amp * np.exp(-z * 2 * np.pi * f * np.maximum(t - T, 0)) * np.sin(2 * np.pi * f * t)
    p_true = p_cmd + ring[:, None] * rng.normal(size=3)
    p_meas = p_true + rng.normal(scale=rng.choice([0.0, 2e-5, 2e-4]), size=p_true.shape)
    return t, {"p_cmd": p_cmd, "p_meas": p_meas, "p_true": p_true}


@pytest.mark.parametrize("seed", range(cases(40)))
def test_streamed_metrics_equal_the_whole_trace_metrics(seed):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(20, 5000))
    t, arrays = _trace(rng, m)
    whole = move_metrics(t, arrays["p_meas"], arrays["p_cmd"], 1e-10, p_true=arrays["p_true"])
    trace = MemoryTrace(dict(arrays), m, 1e-3)
    for rows in (1, 7, int(rng.integers(2, m + 2)), m):
        got = move_metrics_streamed(t, lambda names, r=rows: trace.blocks(names, r), 1e-10)
        assert got == whole, (rows, {k: (got[k], whole[k]) for k in got if got[k] != whole[k]})


def test_a_command_that_never_moves_and_one_without_the_true_trace():
    t = np.arange(100) * 1e-3
    p = np.tile([1.0, 2.0, 3.0], (100, 1))
    trace = MemoryTrace({"p_cmd": p, "p_meas": p + 1e-4, "p_true": p}, 100, 1e-3)
    whole = move_metrics(t, p + 1e-4, p, 0.0, p_true=p)
    assert move_metrics_streamed(t, lambda n: trace.blocks(n, 9), 0.0) == whole
    short = move_metrics_streamed(t, lambda n: trace.blocks(n, 9), 0.0, with_true=False)
    assert short == move_metrics(t, p + 1e-4, p, 0.0)
