"""The SSP joint-map FMU (path map + closed-form IK in C) against the Python PathIk.

Topology::

    s, s_dot --> [joint-map FMU: path, ik_sw_solve, J^-1 twist] --> q_ref - q_start, v_ff
    s, s_dot --> [PathIk (Python): path, Kinematics.ik, J^-1 twist] --> q_ref, v_ff
"""

import numpy as np
import pytest

from cosim.engine.fmu_block import FmuBlock
from cosim.experiment.adapters import PathIk
from cosim.experiment.scenario import load_scenario
from cosim.experiment.setup import build_setup
from cosim.experiment.ssp_export import joint_map_spec
from zts_fmu.fmu import build_fmu

H = 1e-3


def _setup(tmp_path, text=""):
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return build_setup(load_scenario(path))


def _map_block(setup, tmp_path, fmi=2):
    spec = joint_map_spec(setup.path, setup.kinematics, setup.q_start, step=H)
    fmu = build_fmu(spec, fmi_version=fmi, out_dir=tmp_path / f"fmu{fmi}")
    blk = FmuBlock(str(fmu.path), name="map", pattern=r"^j(?P<i>\d+)_(?P<base>.+)$")
    blk.reset()
    return blk


def _both(setup, blk, s, s_dot):
    ik = PathIk(setup.path, setup.kinematics, setup.q_start, name="ik")
    ik.reset()
    rows = []
    for k, (x, xd) in enumerate(zip(s, s_dot, strict=True)):
        blk.set_input("s", x)
        blk.set_input("s_dot", xd)
        blk.compute_outputs(k)
        ik.inputs["s"][0], ik.inputs["s_dot"][0] = x, xd
        ik.compute_outputs(k)
        rows.append((blk.outputs["q_ref"] + setup.q_start, blk.outputs["v_ff"].copy(),
                     ik.outputs["q_ref"].copy(), ik.outputs["v_ff"].copy()))  # fmt: skip
    return [np.array(c) for c in zip(*rows, strict=True)]


@pytest.mark.slow
@pytest.mark.parametrize("fmi", [2, 3])
def test_the_joint_map_fmu_computes_the_python_ik_on_the_line(tmp_path, fmi):
    setup = _setup(tmp_path)
    blk = _map_block(setup, tmp_path, fmi)
    try:
        s = np.linspace(0.0, 1.0, 2001)
        q_c, v_c, q_py, v_py = _both(setup, blk, s, np.full(s.size, 0.7))
    finally:
        blk.close()
    np.testing.assert_allclose(q_c, q_py, rtol=0, atol=1e-12)
    # PathIk's dp/ds is a central difference (exact on a line up to rounding, ~1e-12)
    np.testing.assert_allclose(v_c, v_py, rtol=0, atol=1e-10 * np.abs(v_py).max())
    assert np.abs(q_py[-1] - q_py[0]).max() > 0.3  # a real move


@pytest.mark.slow
def test_the_joint_map_fmu_on_an_arc_against_the_exact_rates(tmp_path):
    setup = _setup(
        tmp_path,
        '[path]\nkind = "arc"\nstart = [1.8, -0.4, 0.8]\nvia = [[1.9, 0.0, 0.9]]\n'
        "end = [1.8, 0.4, 0.8]\n",
    )
    blk = _map_block(setup, tmp_path)
    try:
        s = np.linspace(0.0, 1.0, 801)
        q_c, v_c, q_py, _ = _both(setup, blk, s, np.ones(s.size))
    finally:
        blk.close()
    np.testing.assert_allclose(q_c, q_py, rtol=0, atol=1e-12)
    # the exact q' at unit path speed: J^-1 (dp/dS, w), dp/dS of the arc analytically
    arc = setup.path._pieces[0]
    chain = setup.kinematics.chain
    L = setup.path.length
    th = s * L / arc.r
    dp = L * (-np.sin(th)[:, None] * arc.e1 + np.cos(th)[:, None] * arc.e2)
    twist = np.concatenate([dp, np.broadcast_to(setup.path.angular_rate, dp.shape)], axis=1)
    v_exact = np.linalg.solve(chain.jacobians(q_py), twist[:, :, None])[:, :, 0]
    np.testing.assert_allclose(v_c, v_exact, rtol=0, atol=1e-11 * np.abs(v_exact).max())


def test_a_robot_without_closed_form_cannot_export_the_joint_map(tmp_path):
    from cosim.engine.ssp import SspError
    from zts_fmu.motion.kinematics import Kinematics

    setup = _setup(tmp_path)
    numeric = Kinematics(setup.model, "tcp", method="numeric")
    with pytest.raises(SspError, match="no spherical wrist"):
        joint_map_spec(setup.path, numeric, setup.q_start, step=H)
