"""Plant step costs: the 6-axis flexible robot (RK4 at 1 kHz) and the linear plant FMU.

Prints medians over repeats, each beside its peer: the robot step in C (plant.compiled)
beside the Python step (the reference) and four bare pinocchio ABA calls (the floor of a
Python RK4 step), in CPU time, the plant FMU through fmpy (FMI 2.0 and
3.0 hand loops) beside fmpy's own high-level calls, libcosim (FMI 2.0, pinned to one CPU)
and the Python exact-ZOH block of the same plant.
Targets: robot <= 10 us a step in C, <= 40 us in Python, plant FMU through fmpy <= 3 us
a step.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time

import numpy as np
import pinocchio as pin

from cosim.commands.fmu_plant import build_plant_fmu, move_inputs, run_plant_fmu
from modelica_like_models.axis import LinearPlantBlock
from modelica_like_models.flexible_robot import FlexibleJointRobot, reference_move
from modelica_like_models.robot import build_model

REPEATS = 5
H = 1e-3


def robot_step_us(move, steps: int = 2000, compiled: bool = False) -> float:
    robot = FlexibleJointRobot(H, q_init=move.q[0], compiled=compiled)
    robot.reset()
    last = move.t.size - 1
    q, qd, qdd = move.q, move.qd, move.qdd
    t0 = time.process_time()
    for k in range(steps):
        i = min(k, last)
        robot.set_input("q_ref", q[i])
        robot.set_input("v_ff", qd[i])
        robot.set_input("a_ff", qdd[i])
        robot.step(k, H)
    return (time.process_time() - t0) / steps * 1e6


def aba_floor_us(steps: int = 2000) -> float:
    model = build_model()
    data = model.createData()
    q, v, tau = np.zeros(6), np.zeros(6), np.zeros(6)
    t0 = time.process_time()
    for _ in range(steps):
        for _ in range(4):
            pin.aba(model, data, q, v, tau)
    return (time.process_time() - t0) / steps * 1e6


def fmpy_api_step_us(path, u) -> float:
    # fmpy's high-level calls (new ctypes arrays per call): the peer of the raw-ctypes loop
    import shutil

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    unzip = extract(str(path))
    vin = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    vout = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzip,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="p",
    )
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    rows = u.tolist()
    t0 = time.perf_counter()
    for n, row in enumerate(rows):
        fmu.setReal(vin, row)
        fmu.getReal(vout)
        fmu.doStep(currentCommunicationPoint=n * H, communicationStepSize=H)
    dt = (time.perf_counter() - t0) / len(rows) * 1e6
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
    return dt


def block_step_us(sys_c, u) -> float:
    block = LinearPlantBlock(sys_c, H)
    block.reset()
    t0 = time.perf_counter()
    for k, row in enumerate(u):
        block.set_input("q_ref", row[:6])
        block.set_input("v_ff", row[6:])
        block.step(k, H)
    return (time.perf_counter() - t0) / len(u) * 1e6


def main() -> None:
    move = reference_move(H)
    robot, c_robot = [], []
    for _ in range(REPEATS):  # in turns: a change of the machine's load hits both alike
        robot.append(robot_step_us(move))
        c_robot.append(robot_step_us(move, compiled=True))
    floor = [aba_floor_us() for _ in range(REPEATS)]
    print(f"load average {os.getloadavg()[0]:.1f} (2 cores; other jobs lengthen every figure)")
    c_us, py_us = statistics.median(c_robot), statistics.median(robot)
    print(f"robot step, C (compiled)     median {c_us:7.2f} us CPU (target 10)")
    print(f"robot step, Python (RK4)     median {py_us:7.2f} us CPU (target 40)")
    print(f"  peer: 4 bare pinocchio.aba median {statistics.median(floor):7.2f} us CPU")
    n = 20000
    with tempfile.TemporaryDirectory() as tmp:
        for fmi in (2, 3):
            path, sys_c, _ = build_plant_fmu(fmi, tmp, H)
            u = move_inputs(n, H)
            costs = [
                run_plant_fmu(path, u, H, timer=time.perf_counter)[1] / n * 1e6
                for _ in range(REPEATS)
            ]
            print(
                f"plant FMU FMI {fmi} via fmpy    median {statistics.median(costs):7.2f} us"
                "  (target 3; set + get + doStep, reused ctypes buffers)"
            )
            if fmi == 2:
                api = [fmpy_api_step_us(path, u[:5000]) for _ in range(REPEATS)]
                print(f"  peer: fmpy setReal/getReal median {statistics.median(api):7.2f} us")
            if fmi == 2:
                from cosim.engine.libcosim_ref import run_libcosim

                lc = [
                    run_libcosim({"p": str(path)}, [], H, n, [], timing_only=True)["per_step_us"]
                    for _ in range(REPEATS)
                ]
                print(f"  peer: libcosim (pinned)    median {statistics.median(lc):7.2f} us")
        py = [block_step_us(sys_c, u[:5000]) for _ in range(REPEATS)]
        print(f"  peer: Python ZOH block     median {statistics.median(py):7.2f} us")


if __name__ == "__main__":
    main()
