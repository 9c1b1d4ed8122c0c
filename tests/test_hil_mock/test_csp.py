"""CSP interpolation (hil_mock.csp): the demand at the servo ticks between latched targets,
and the formulas the drive makes it with."""

import pytest

from hil_mock.csp import (
    commanded_slope,
    dead_reckoned,
    extrapolated_target,
    servo_demands,
    target_curvature,
)
from hil_mock.od import COUNTS_PER_RAD
from hil_mock.system import CanServoSystem


@pytest.fixture
def one_drive():
    s = CanServoSystem(1)
    yield s, s.master.nodes[1].sdo, s.drives[0]
    s.close()


def test_csp_interpolates_to_the_servo_rate(one_drive):
    s, sdo, drive = one_drive
    s.bring_up()
    targets = [0, 400, 1000, 1000]
    for n, target in enumerate(targets, start=1):
        s.cycle(n, [target / COUNTS_PER_RAD])
        prev = targets[n - 2] if n > 1 else 0
        k = drive.servo_substeps
        expected = [prev + (j / k) * (target - prev) for j in range(1, k + 1)]
        assert drive.servo_trace == pytest.approx(expected, abs=1e-9)
        assert drive.pos_demand == target  # the servo ticks end on the latched target


def test_the_formulas_of_the_module_docstring():
    target = [120, 100]  # target_{n-1}, target_{n-2} [counts]
    assert extrapolated_target(target) == 140  # the last segment's slope continued
    assert commanded_slope(160, target, 2e-3) == pytest.approx(20_000.0)  # counts/s
    assert servo_demands(120.0, 160, 4) == [130.0, 140.0, 150.0, 160.0]  # ends on the target
    assert dead_reckoned(target, 20_000.0, 1.5e-3) == pytest.approx(150.0)
    assert target_curvature(140, target) == 0 and target_curvature(100, target) == 40
