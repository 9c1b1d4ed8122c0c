"""Cross-check against an independent importer: libcosim (libcosimpy, FMI 2.0, one CPU).

The coupling delay, precisely. Under the sampled-data contract (zts_fmu.blocks.contract) an
output that depends on the state only is valid at t_n before any input of t_n is set, so
a connection from it carries the same value under Gauss-Seidel and Jacobi: a chain of
such connections (shaper -> plant here) needs no accounting at all. libcosim's fixed-step
scheme is Jacobi: after every slave stepped to t_n, each connection copies the output the
source reported then. A feedthrough output (y_n = g(x_n, u_n)) was reported with the
input of t_{n-1} still held, so its destination sees it one step late; our Jacobi scheme
does the same, our Gauss-Seidel order evaluates it after its input at t_n instead. With
a feedthrough gain between shaper and plant, the plant input is therefore 2 S_{n-1}
under libcosim and our Jacobi, 2 S_n under our Gauss-Seidel, and since the plant is
linear and starts at rest: y_libcosim[n] = y_GS[n - 1].

The shaper FMU declares s dependent on its planner inputs, but with those held constant
(built-in profile) the value it reports after doStep to t_n is already S_n, so the first
chain shows no shift either.

Wiring::

    shaper.s --> plant.q_ref                      (no input changes behind the connection)
    shaper.s --> gain.u   gain.y --> plant.q_ref  (gain: y = 2 u, feedthrough)
"""

from __future__ import annotations

import numpy as np
import pytest
from cosim_fmus import H

from cosim.engine.fmu_block import FmuBlock
from cosim.engine.libcosim_ref import LibcosimError, run_libcosim
from cosim.engine.master import GAUSS_SEIDEL, JACOBI, Master

pytest.importorskip("libcosimpy")

N = 1500  # the move (T = 1 s, t_acc = 0.2 s) and 0.5 s of ringing


def ours(fmus, scheme, with_gain):
    m = Master(H, scheme=scheme)
    m.add(FmuBlock(fmus["shaper2"], "shaper"))
    m.add(FmuBlock(fmus["plant2"], "plant"))
    if with_gain:
        m.add(FmuBlock(fmus["gain2"], "gain"))
        m.connect("shaper.s", "gain.u")
        m.connect("gain.y", "plant.q_ref")
    else:
        m.connect("shaper.s", "plant.q_ref")
    m.record("shaper.s", "plant.q_link", "plant.qd_link")
    res = m.run(N)
    assert res.ok
    return res


def theirs(fmus, with_gain):
    slaves = {"shaper": str(fmus["shaper2"]), "plant": str(fmus["plant2"])}
    if with_gain:
        slaves["gain"] = str(fmus["gain2"])
        conns = [("shaper.s", "gain.u"), ("gain.y", "plant.q_ref")]
    else:
        conns = [("shaper.s", "plant.q_ref")]
    out = run_libcosim(slaves, conns, H, N, ["shaper.s", "plant.q_link", "plant.qd_link"], cpu=0)
    # libcosim's rows are t_1 .. t_N (it initialises inside its first step)
    np.testing.assert_allclose(out["t"], np.arange(1, N + 1) * H, rtol=0, atol=1e-12)
    return {k: np.asarray(v) for k, v in out["signals"].items()}


def test_state_only_chain_equals_libcosim_without_any_shift(fmus):
    lc = theirs(fmus, with_gain=False)
    gs = ours(fmus, GAUSS_SEIDEL, with_gain=False)
    assert gs.order == ["shaper", "plant"]
    for sig in ("shaper.s", "plant.q_link", "plant.qd_link"):
        np.testing.assert_allclose(gs[sig][1:, 0], lc[sig], rtol=0, atol=1e-12)
    assert np.max(np.abs(lc["plant.q_link"])) > 0.9  # the plant really moved


def test_feedthrough_connection_carries_libcosims_one_step_delay(fmus):
    lc = theirs(fmus, with_gain=True)
    gs = ours(fmus, GAUSS_SEIDEL, with_gain=True)
    jac = ours(fmus, JACOBI, with_gain=True)
    assert gs.order == ["shaper", "gain", "plant"]
    for sig in ("plant.q_link", "plant.qd_link"):
        # our Jacobi is libcosim's scheme: equal at every t_n
        np.testing.assert_allclose(jac[sig][1:, 0], lc[sig], rtol=0, atol=1e-12)
        # Gauss-Seidel has no coupling delay: libcosim lags it by exactly one step
        np.testing.assert_allclose(gs[sig][:-1, 0], lc[sig], rtol=0, atol=1e-12)
    # and the delay is real: unshifted, the two differ by far more than rounding
    assert np.max(np.abs(gs["plant.q_link"][1:, 0] - lc["plant.q_link"])) > 1e-4


def test_unloadable_fmu_is_an_error_not_a_crash(tmp_path):
    bad = tmp_path / "broken.fmu"
    bad.write_bytes(b"not a zip archive")
    with pytest.raises(LibcosimError):
        run_libcosim({"x": str(bad)}, [], H, 3, [], cpu=0)
