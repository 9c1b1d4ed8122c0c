"""Fig. 1 projects the commanded TCP block by block: the same distances as at once."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.engine.traces import MemoryTrace
from cosim.output.figures.run import _projected
from zts_fmu.motion.paths import ArcPath, LinePath, PolylinePath


@pytest.mark.parametrize(
    "path",
    [
        LinePath([1.8, -0.5, 0.8], [1.8, 0.5, 0.8]),
        ArcPath([1.8, -0.5, 0.8], [1.6, 0.0, 0.9], [1.8, 0.5, 0.8]),
        PolylinePath([[1.8, -0.5, 0.8], [1.7, 0.0, 1.0], [1.8, 0.5, 0.8]], radius=0.05),
    ],
    ids=["line", "arc", "polyline"],
)
@pytest.mark.parametrize("rows", [0, 1, 65536, 65537, 200_003])
def test_blockwise_projection_equals_the_whole(path, rows):
    rng = np.random.default_rng(rows)
    pts = np.array([1.8, 0.0, 0.8]) + rng.normal(scale=0.3, size=(rows, 3))
    trace = MemoryTrace(arrays={"p_cmd": pts}, rows=rows, h=1e-3)
    off, s = _projected(path, trace)
    assert off.shape == s.shape == (rows,)
    if rows:
        want_off, want_s = path.project(pts)
        np.testing.assert_array_equal(off, want_off)  # pointwise: bit for bit
        np.testing.assert_array_equal(s, want_s)
