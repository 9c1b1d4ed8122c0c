"""Cost of inverse kinematics per sample along the reference move, beside its parts.

Warm-started damped-least-squares IK of the reference robot's tcp along the ZTD-shaped
1 m line at 1 kHz, with the cost of one forward kinematics and one frame Jacobian call
(pinocchio, from Python) for scale. Prints medians over repeats, in microseconds, plus
the worst position error and the mean number of iterations.

    python benchmarks/bench_ik.py [--repeats N]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import pinocchio as pin

from modelica_like_models.robot import Q0, R_TOOL_DOWN, build_model
from zts_fmu.blocks.ztd import ztd_shape
from zts_fmu.motion.kinematics import Kinematics
from zts_fmu.motion.paths import LinePath
from zts_fmu.motion.profiles import JerkLimitedProfile
from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    model = build_model()
    kin = Kinematics(model)
    line = LinePath([1.8, -0.5, 0.8], [1.8, 0.5, 0.8], R_TOOL_DOWN)
    shaper = Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES)
    res = ztd_shape(JerkLimitedProfile(1.0, 1.0, 2.0, 10.0), shaper, 0.2, 1e-3)
    P, R = line.positions(res.s), line.rotations(res.s)
    q_start = kin.ik(P[0], R[0], Q0)

    ik_times, iters, errs = [], [], 0.0
    for _ in range(args.repeats):
        q = q_start
        it = 0
        t0 = time.perf_counter()
        for i in range(P.shape[0]):
            q = kin.ik(P[i], R[i], q)
            it += kin.last_iterations
        ik_times.append((time.perf_counter() - t0) / P.shape[0] * 1e6)
        iters.append(it / P.shape[0])
    q = q_start
    for i in range(P.shape[0]):
        q = kin.ik(P[i], R[i], q)
        errs = max(errs, float(np.linalg.norm(kin.fk(q)[0] - P[i])))

    data = model.createData()
    fid = model.getFrameId("tcp")

    def per_call(fn, n=20000):
        ts = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            ts.append((time.perf_counter() - t0) / n * 1e6)
        return statistics.median(ts)

    fk_us = per_call(lambda: pin.framesForwardKinematics(model, data, Q0))
    jac_us = per_call(
        lambda: pin.computeFrameJacobian(model, data, Q0, fid, pin.LOCAL_WORLD_ALIGNED)
    )
    print(f"samples per run: {P.shape[0]} (1 kHz, ZTD-shaped reference move)")
    print(f"IK per sample, warm-started DLS     {statistics.median(ik_times):8.2f} us")
    print(f"  mean iterations per sample        {statistics.median(iters):8.2f}")
    print(f"  worst position error              {errs:8.2e} m")
    print(f"pinocchio framesForwardKinematics   {fk_us:8.2f} us (from Python)")
    print(f"pinocchio computeFrameJacobian      {jac_us:8.2f} us (from Python)")


if __name__ == "__main__":
    main()
