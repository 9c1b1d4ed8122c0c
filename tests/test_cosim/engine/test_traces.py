"""Traces streamed to disk while a run goes (cosim.engine.traces, ``Master.loop(sink=...)``).

What is read back is what was recorded, bit for bit: rows handed over in blocks equal the
rows a master keeps in memory (also after a block failure), frames come back with their
data, and a variant streamed in blocks that do not divide its rows has the metrics, limits,
traces and frames of the same variant held in memory.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from test_cosim.engine.test_master import chain

from cosim.engine import traces
from cosim.engine.master import Master
from cosim.engine.traces import MemoryTrace, TraceWriter


def _streamed(m: Master, n: int, rows: int):
    got: list[tuple[int, dict]] = []

    def sink(row0, arrays):
        got.append((row0, {k: v.copy() for k, v in arrays.items()}))

    res = m.run(n, sink=sink, sink_rows=rows)
    return res, got


@pytest.mark.parametrize("rows", [1, 7, 50, 101, 500])
def test_sink_gets_every_row_in_blocks_as_kept_in_memory(rows):
    whole = chain().run(100)
    res, got = _streamed(chain(), 100, rows)
    assert res.signals == {} and res.t.size == 101
    assert [r0 for r0, _ in got] == list(range(0, 101, rows))
    rec = np.concatenate([b["integ.y"] for _, b in got])
    np.testing.assert_array_equal(rec, whole["integ.y"])


def test_sink_after_a_block_failure_has_the_rows_kept():
    whole = chain(fail_at=42).run(100)
    res, got = _streamed(chain(fail_at=42), 100, 10)
    assert not res.ok and whole.t.size == res.t.size == 43
    rec = np.concatenate([b["integ.y"] for _, b in got])
    np.testing.assert_array_equal(rec, whole["integ.y"])


def test_an_error_of_the_sink_is_raised_as_it_is():
    def sink(row0, arrays):
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        chain().run(100, sink=sink, sink_rows=10)


def test_trace_files_read_back_bit_for_bit(tmp_path):
    rng = np.random.default_rng(3)
    a = rng.standard_normal((1000, 6))
    b = rng.standard_normal((1000, 1)) * 1e300
    w = TraceWriter(str(tmp_path), "v", 0.001, rename={"blk.a": "a"})
    frames = [
        (0.001 * k, 0x180 + k % 7, k % 16, k % 9, bytes(range(k % 65))) for k in range(3000)
    ]
    for lo in range(0, 1000, 333):
        w.write(lo, {"blk.a": a[lo : lo + 333], "b": b[lo : lo + 333]})
        w.write_frames(frames[3 * lo : 3 * lo + 999])
    tr = w.finish(1000)
    np.testing.assert_array_equal(tr.column("a"), a)
    np.testing.assert_array_equal(tr.column("b"), b)
    np.testing.assert_array_equal(tr.times(), np.arange(1000) * 0.001)
    got = [tuple(f) for f in tr.frame_list()]
    assert got == frames and tr.frame_count == 3000
    assert sum(len(c) for c in tr.frame_blocks(size=128)) == 3000
    # blocks with a halo of 2: own rows lo..hi, arrays from max(0, lo - 2)
    for lo, hi, blk in tr.blocks(["a"], rows=300, halo=2):
        start, stop = max(0, lo - 2), min(1000, hi + 2)
        np.testing.assert_array_equal(blk["a"], a[start:stop])
    tr.add_column("c", (blk["a"][:, :3] * 2 for _lo, _hi, blk in tr.blocks(["a"], rows=77)))
    np.testing.assert_array_equal(tr.column("c"), a[:, :3] * 2)
    with pytest.raises(KeyError, match="was not recorded"):
        tr.column("nope")
    tr.remove()
    assert not os.path.exists(tr.folder)


def test_a_writer_refuses_rows_out_of_order(tmp_path):
    w = TraceWriter(str(tmp_path), "v", 0.001)
    w.write(0, {"x": np.zeros((5, 1))})
    with pytest.raises(ValueError, match="rows from 7"):
        w.write(7, {"x": np.zeros((5, 1))})
    with pytest.raises(ValueError, match="the master kept 6 rows"):
        w.finish(6)
    w.abandon()
    assert os.listdir(tmp_path) == []


def _setup(**over):
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.setup import build_setup

    sc = load_scenario().replace({"scenario.duration": 2.5, "program.run": False, **over})
    return build_setup(sc)


def _same_run(mem, disk):
    assert disk.metrics == mem.metrics  # bit for bit: == on floats
    assert disk.limits == mem.limits
    for key in ("t", "q_cmd", "p_cmd", "p_meas", "p_true", "q_link", "qd_link", "s", "sd"):
        a, b = getattr(mem, key), getattr(disk, key)
        if a is None:
            assert b is None
        else:
            np.testing.assert_array_equal(b, a, err_msg=key)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ztd", "joint"])  # a shaped s; a shaped joint command
def test_a_variant_streamed_in_odd_blocks_is_the_variant_in_memory(tmp_path, monkeypatch, name):
    from cosim.experiment.wiring import command_limits, run_variant

    setup = _setup()
    mem = run_variant(setup, name)
    assert isinstance(mem.trace, MemoryTrace)
    monkeypatch.setattr(traces, "BLOCK_ROWS", 733)  # 2501 rows: 3 full blocks and a rest
    disk = run_variant(setup, name, trace_dir=str(tmp_path))
    assert isinstance(disk.trace, traces.Trace) and disk.trace.rows == 2501
    _same_run(mem, disk)
    # the block-wise limits are the whole-array report of zts_fmu.motion.limits
    q = mem.q_cmd
    whole = command_limits(setup, q, mem.p_cmd)
    assert disk.limits == whole.to_dict()
    disk.trace.remove()
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
def test_a_can_variant_streams_its_frames(tmp_path, monkeypatch):
    from cosim.experiment.wiring import run_variant

    setup = _setup(**{"can.enabled": True, "scenario.duration": 0.4})
    mem = run_variant(setup, "ztd")
    monkeypatch.setattr(traces, "BLOCK_ROWS", 97)
    disk = run_variant(setup, "ztd", trace_dir=str(tmp_path))
    _same_run(mem, disk)
    frames = disk.can_frames
    assert disk.trace.frame_count == len(frames) == len(mem.can_frames) > 401
    assert [tuple(f) for f in frames] == [tuple(f) for f in mem.can_frames]
    disk.trace.remove()


def test_run_scenario_leaves_no_trace_folder(tmp_path, monkeypatch):
    import tempfile

    from cosim.experiment.scenario import load_scenario
    from cosim.runner import run_scenario

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    os.makedirs(tmp_path / "tmp")
    sc = load_scenario().replace(
        {"scenario.duration": 2.0, "scenario.variants": ["ztd"], "program.run": False}
    )
    out = run_scenario(sc, tmp_path / "run", plots=False, quiet=True, workers=1)
    assert out["variants"]["ztd"]["move_end_s"] > 1.0  # the move ran
    assert os.listdir(tmp_path / "tmp") == []
