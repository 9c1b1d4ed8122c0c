"""The flexible-joint servo axis and the Table I decoupled plant (python-control checks)."""

import math

import control as ct
import numpy as np
import pytest
from support import refused_by_master

from modelica_like_models.axis import (
    M_II_Q0,
    TABLE_I_FREQ_HZ,
    TABLE_I_ZETA,
    LinearPlantBlock,
    closed_loop_mode,
    design_axis,
    table_one_plant,
)
from modelica_like_models.components import ModelError
from zts_fmu.blocks.contract import StepStatus


@pytest.fixture(scope="module")
def plant():
    return table_one_plant()


@pytest.fixture(scope="module")
def plant_ss(plant):
    return plant.state_space()


def test_closed_loop_modes_equal_table_one(plant_ss):
    wn, zeta, poles = ct.damp(plant_ss, doprint=False)
    osc = np.abs(poles.imag) > 0
    found = sorted(zip(wn[osc] / (2 * math.pi), zeta[osc], strict=True))
    for f, z in zip(TABLE_I_FREQ_HZ, TABLE_I_ZETA, strict=True):
        # every design mode appears as a pole pair to solver precision
        d = [abs(fh - f) / f + abs(zh - z) / z for fh, zh in found]
        assert min(d) < 1e-9, (f, z, found)
    # the servo's other poles are stable and well damped (not ringing near the modes)
    assert np.all(poles.real < 0)
    assert np.all(
        zeta[
            (wn / (2 * math.pi) < 10)
            & ~np.isin(np.round(wn / 2 / math.pi, 6), np.round(TABLE_I_FREQ_HZ, 6))
        ]
        > 0.85
    )


def test_servo_parameters_follow_robot_figures(plant):
    for axis, m in zip(plant.axes, M_II_Q0, strict=True):
        p = axis.params
        assert p.J_motor * p.ratio**2 == pytest.approx(0.5 * m, rel=1e-12)
        assert p.kv / (p.J_motor * p.ratio**2) == pytest.approx(2 * math.pi * 40, rel=1e-12)
        assert p.kp == 15.0

    # the servo lowers the locked-motor mode, so each joint is stiffer than M w^2
    for axis, m, f in zip(plant.axes, M_II_Q0, TABLE_I_FREQ_HZ, strict=True):
        assert axis.params.c > m * (2 * math.pi * f) ** 2
        fh, _ = closed_loop_mode(axis.params, f)
        assert fh == pytest.approx(f, rel=1e-9)


def test_step_response_equals_lsim_and_zoh_block(plant_ss, plant):
    t = np.arange(0.0, 2.0, 1e-3)
    for j in (0, 4):
        step = ct.step_response(plant_ss, T=t, input=j)
        u = np.zeros((plant_ss.ninputs, t.size))
        u[j] = 1.0
        lsim = ct.forced_response(plant_ss, T=t, U=u)
        assert np.max(np.abs(np.squeeze(step.outputs) - lsim.outputs)) < 1e-9
        # exact ZOH discretisation: a held step is exact at the samples
        block = LinearPlantBlock(plant, 1e-3)
        block.reset()
        qs = np.empty((t.size, 6))
        qref = np.zeros(6)
        qref[j] = 1.0
        for n in range(t.size):
            qs[n] = block.outputs["q_link"]
            block.set_input("q_ref", qref)
            assert block.step(n, 1e-3) == StepStatus.OK
        assert np.max(np.abs(qs - lsim.outputs[:6].T)) < 1e-9
    # integral action: the link reaches the setpoint, the motor too (no load)
    dc = ct.dcgain(plant_ss)
    assert dc[:6, :6] == pytest.approx(np.eye(6), abs=1e-9)
    assert dc[12:, :6] == pytest.approx(np.eye(6), abs=1e-9)


def test_block_refuses_other_step_and_bad_h(plant):
    block = LinearPlantBlock(plant, 1e-3)
    block.reset()
    assert "built for the step 0.001 s, but the run's step is h = 0.002 s" in (
        refused_by_master(block, 2e-3)
    )
    with pytest.raises(ModelError, match="-0.001"):
        LinearPlantBlock(plant, -1e-3)


@pytest.mark.parametrize(
    ("args", "word"),
    [
        ((0.0, 0.1, 100.0), "frequency"),
        ((4.0, 1.2, 100.0), "damping"),
        ((4.0, 0.1, -5.0), "inertia"),
    ],
)
def test_design_axis_bad_values(args, word):
    with pytest.raises(ModelError, match=word):
        design_axis(*args)


def test_unequal_lengths_refused():
    with pytest.raises(ModelError, match="equal lengths"):
        table_one_plant(freq_hz=(4.0, 5.0), zeta=(0.1,), J_link=(1.0, 2.0))
