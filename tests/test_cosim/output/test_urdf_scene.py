"""The robot in a run log: URDF frames against Pinocchio's kinematics, visuals to draw."""

from __future__ import annotations

import numpy as np

from cosim.output.urdf_scene import display_urdf, urdf_frames


def test_urdf_frames_match_pinocchio_forward_kinematics():
    from modelica_like_models.robot import (
        JOINT_LOWER,
        JOINT_NAMES,
        JOINT_UPPER,
        Q0,
        R_TOOL_DOWN,
        TCP_Q0,
        build_model,
        urdf_text,
    )
    from zts_fmu.motion.kinematics import Kinematics

    kin = Kinematics(build_model())
    rng = np.random.default_rng(7)
    q = np.vstack([Q0, rng.uniform(JOINT_LOWER, JOINT_UPPER, (20, 6))])
    frames, world = urdf_frames(display_urdf(urdf_text()), JOINT_NAMES, q, prefix="ztd/")
    p, rot = world["tcp"]
    for i in range(q.shape[0]):
        p_ref, r_ref = kin.fk(q[i])
        np.testing.assert_allclose(p[i], p_ref, atol=1e-12)
        np.testing.assert_allclose(rot[i].as_matrix(), r_ref, atol=1e-12)
    # at the reference pose the tool points down: x_tcp = -z_world, and the TCP is TCP_Q0
    np.testing.assert_allclose(rot[0].as_matrix(), R_TOOL_DOWN, atol=1e-9)
    np.testing.assert_allclose(p[0], TCP_Q0, atol=1e-9)
    assert ("ztd/base_link", "ztd/link_1") == frames[0][:2]
    assert ("ztd/weld_gun", "ztd/tcp") in [f[:2] for f in frames]


def test_display_urdf_draws_every_moving_link_and_keeps_the_kinematics():
    import xml.etree.ElementTree as ET

    import pinocchio as pin

    from modelica_like_models.robot import urdf_text

    text = display_urdf(urdf_text())
    links = {el.get("name"): el for el in ET.fromstring(text).findall("link")}
    for name in ("base_link", *(f"link_{i}" for i in range(1, 7)), "weld_gun"):
        assert links[name].find("visual/geometry") is not None, name
    a, b = pin.buildModelFromXML(urdf_text()), pin.buildModelFromXML(text)
    q = np.linspace(-0.5, 0.5, a.nq)
    da, db = a.createData(), b.createData()
    pin.forwardKinematics(a, da, q)
    pin.forwardKinematics(b, db, q)
    for j in range(1, a.njoints):
        np.testing.assert_allclose(da.oMi[j].homogeneous, db.oMi[j].homogeneous, atol=0)
