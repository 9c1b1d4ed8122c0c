"""Cost of inverse kinematics per sample along the reference move, beside its peers.

The reference robot's tcp along the ZTD-shaped 1 m line at 1 kHz, in CPU time (medians over
repeats, microseconds a moving sample): the closed form (zts_fmu.motion.spherical_wrist)
vectorised over the path (Kinematics.ik_path, the segment form's case: the path known
ahead), the path map + IK block's plan of the whole move (PathIk.plan: poses, IK and the
rates q', q''), the closed form one pose a call (Kinematics.ik), the C IK one pose a call
(through ctypes), beside the warm-started damped-least-squares iteration (method
"numeric", the peer it replaces) and one pinocchio FK / frame Jacobian call for scale.
Goal: at most 15 us a moving sample in Python. Prints the closed form's largest joint
difference from the numeric IK and both position errors; the load average beside.

    python benchmarks/bench_ik.py [--repeats N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
import pinocchio as pin

from cosim.experiment.adapters import PathIk
from modelica_like_models.robot import Q0, R_TOOL_DOWN, build_model
from zts_fmu.blocks.ztd import ztd_shape
from zts_fmu.motion.kinematics import Kinematics
from zts_fmu.motion.paths import LinePath
from zts_fmu.motion.profiles import JerkLimitedProfile
from zts_fmu.motion.spherical_wrist_c import CSphericalWristIk
from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper


def _cpu_per(fn, n: int, repeats: int) -> float:
    """Median CPU microseconds of fn() over repeats, divided by n."""
    ts = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        ts.append((time.process_time() - t0) / n * 1e6)
    return statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    model = build_model()
    kin = Kinematics(model)
    num = Kinematics(model, method="numeric")
    line = LinePath([1.8, -0.5, 0.8], [1.8, 0.5, 0.8], R_TOOL_DOWN)
    shaper = Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES)
    res = ztd_shape(JerkLimitedProfile(1.0, 1.0, 2.0, 10.0), shaper, 0.2, 1e-3)
    P, R = line.positions(res.s), line.rotations(res.s)
    n = P.shape[0]
    q_start = num.ik(P[0], R[0], Q0)

    def numeric_path():
        q = q_start
        for i in range(n):
            q = num.ik(P[i], R[i], q)

    def closed_each():
        q = q_start
        for i in range(n):
            q = kin.ik(P[i], R[i], q)

    c_ik = CSphericalWristIk(kin.closed_form)

    def c_each():
        q = q_start
        for i in range(n):
            q = c_ik.solve_one(P[i], R[i], q)

    block = PathIk(line, kin, q_start)
    sd, sdd = np.asarray(res.sd, dtype=float), np.asarray(res.sdd, dtype=float)

    def plan():
        block.plan(res.s, sd, sdd)

    # in turns: a change of the machine's load hits each alike
    rep = args.repeats
    vec = _cpu_per(lambda: kin.ik_path(P, R, q_start), n, rep)
    planned = _cpu_per(plan, n, rep)
    each = _cpu_per(closed_each, n, rep)
    c_us = _cpu_per(c_each, n, rep)
    dls = _cpu_per(numeric_path, n, max(1, rep // 2))

    q_cf = kin.ik_path(P, R, q_start)
    q_num = num.ik_path(P, R, q_start)
    err_cf = float(np.abs(kin.positions(q_cf) - P).max())
    err_num = float(np.abs(kin.positions(q_num) - P).max())
    data = model.createData()
    fid = model.getFrameId("tcp")
    fk_us = _cpu_per(lambda: [pin.framesForwardKinematics(model, data, Q0) for _ in range(20000)],
                     20000, rep)  # fmt: skip
    jac_us = _cpu_per(
        lambda: [pin.computeFrameJacobian(model, data, Q0, fid, pin.LOCAL_WORLD_ALIGNED)
                 for _ in range(20000)], 20000, rep)  # fmt: skip
    print(f"samples per run: {n} (1 kHz, ZTD-shaped reference move); "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")  # fmt: skip
    print(f"IK per sample, closed form vectorised (ik_path)    {vec:8.2f} us CPU (goal 15)")
    print(f"  path map + IK + rates planned (PathIk.plan)      {planned:8.2f} us CPU")
    print(f"  closed form, one pose a call (Kinematics.ik)     {each:8.2f} us CPU")
    print(f"  C IK, one pose a call through ctypes             {c_us:8.2f} us CPU")
    print(f"  peer: warm-started DLS (method numeric)          {dls:8.2f} us CPU")
    dq = float(np.abs(q_cf - q_num).max())
    print(f"  closed form - numeric: largest joint difference  {dq:8.2e} rad")
    print(f"  worst position error: closed form {err_cf:.2e} m, numeric {err_num:.2e} m")
    print(f"pinocchio framesForwardKinematics   {fk_us:8.2f} us CPU (from Python)")
    print(f"pinocchio computeFrameJacobian      {jac_us:8.2f} us CPU (from Python)")


if __name__ == "__main__":
    main()
