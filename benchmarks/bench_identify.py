"""Identification cost per joint (eq. 13 velocities, FFT, eq. 16 least-squares fit).

Prints medians over repeats: the time to identify one joint from a 2.5 s window at 1 kHz
of a Table I plant trace (the whole identify_modes call divided by the joints), beside
its peer, scipy's Welch spectrum of the same window (a frequency-only estimate with no
damping and no uncertainty); and eq. 13 with a Jacobian per sample (4500 samples of the
reference robot) beside its peer, one numpy lstsq per sample.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from scipy.signal import welch

from modelica_like_models.axis import table_one_plant
from modelica_like_models.robot import Q0, build_model
from modelica_like_models.tracker import linear_plant_traces
from zts_fmu.modes.identification import (
    _savgol_derivative,
    identify_modes,
    joint_velocities_from_tcp,
)
from zts_fmu.motion.kinematics import Kinematics

REPEATS = 7


def main() -> None:
    traces = linear_plant_traces(table_one_plant(), noise_m=5e-5, rng=np.random.default_rng(1))
    per_joint, welch_us = [], []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        n = 0
        for tr in traces:
            res = identify_modes(tr.t, tr.p, tr.q, tr.jacobian, t_start=tr.t_move_end)
            n += len(res.modes)
        per_joint.append((time.perf_counter() - t0) / n * 1e3)
        res = identify_modes(
            traces[0].t, traces[0].p, traces[0].q, traces[0].jacobian, t_start=traces[0].t_move_end
        )
        t0 = time.perf_counter()
        for k in range(res.qd.shape[1]):
            welch(res.qd[:, k], fs=1000.0, nperseg=1024)
        welch_us.append((time.perf_counter() - t0) / res.qd.shape[1] * 1e3)
    print(f"identify one joint (2.5 s window)  median {statistics.median(per_joint):7.2f} ms")
    print(f"  peer: scipy.signal.welch        median {statistics.median(welch_us):7.2f} ms")

    # eq. 13 along a joint motion: one Jacobian per sample
    kin = Kinematics(build_model())
    m = 4500
    t = np.arange(m) * 1e-3
    q = np.asarray(Q0) + np.outer(np.sin(2 * np.pi * 0.5 * t), [0.3, 0.1, -0.1, 0.2, 0.1, 0.3])
    p = np.array([kin.fk(qi)[0] for qi in q])
    batched, loop = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        joint_velocities_from_tcp(t, p, q, kin)
        batched.append((time.perf_counter() - t0) * 1e3)
        t0 = time.perf_counter()
        v = _savgol_derivative(p, 31, 1e-3)
        twist = np.column_stack([v, np.zeros_like(v)])
        np.array(
            [np.linalg.lstsq(kin.jacobian(qi), twist[i], rcond=None)[0] for i, qi in enumerate(q)]
        )
        loop.append((time.perf_counter() - t0) * 1e3)
    print(f"eq. 13, Jacobian per sample ({m})   median {statistics.median(batched):7.2f} ms")
    print(f"  peer: one numpy lstsq per sample median {statistics.median(loop):7.2f} ms")


if __name__ == "__main__":
    main()
