"""Bring-up from the master's side (hil_mock.bringup): a node that is no servo drive is
refused, the interpolation period as 0x60C2 writes it."""

import pytest

from hil_mock.bringup import interpolation_period
from hil_mock.errors import BringUpError, CanConfigError
from hil_mock.system import CanServoSystem


def test_bring_up_refuses_a_node_that_is_no_servo_drive():
    s = CanServoSystem(2)
    try:
        s.drives[1].node.object_dictionary[0x1000].default = 0x00010191  # a CiA 401 device
        with pytest.raises(BringUpError, match="node 2: device type 0x00010191"):
            s.bring_up()
    finally:
        s.close()


def test_the_interpolation_period_is_0x60c2s_value_times_ten_to_its_index():
    assert interpolation_period(1e-3) == (1, -3)
    assert interpolation_period(250e-6) == (25, -5)
    assert interpolation_period(4e-3) == (4, -3)
    with pytest.raises(CanConfigError, match="0x60C2"):
        interpolation_period(1 / 3000)
