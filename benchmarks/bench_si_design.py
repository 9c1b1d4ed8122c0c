"""Time the SI design of the paper's case (paper eq. 9) against a plain multi-start SLSQP.

Spec (paper IV-B): 4.5 Hz, zeta 0.05, band 3.6-5.4 Hz, V0 = 0.15, 3 impulses, 31 samples.
Rows, measured in one run:
- zts si(): SLSQP with analytic gradients from ZV-D / EI starts, dense-grid check;
- zts si(use_gradients=False): the same starts, finite-difference gradients;
- plain multi-start SLSQP: no gradients, 8 evenly spread starts (equal amplitudes, equally
  spaced times, t_n from 0.3 to 1.5 damped periods), the shortest feasible result kept.
Each prints the median wall time over repeats and the duration it found.

A second table times zts si() on wide bands (a robot's modes spread over its poses), where
local optima multiply: 1-10 Hz with 8 impulses (V0 0.15 and 0.05), 2-8 Hz with 4, 3-6 Hz
with 3, and a truly infeasible spec (2 impulses, V0 0.01, +-40 %, zeta 0), with the SLSQP
solves each took.

Run: python benchmarks/bench_si_design.py [--repeats N]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np
from scipy.optimize import minimize

from zts_fmu.errors import ShaperError
from zts_fmu.shaping.analysis import worst_residual
from zts_fmu.shaping.design import si

F0, ZETA, BAND, V0, N, M = 4.5, 0.05, (3.6, 5.4), 0.15, 3, 31
# Wide-band specs: (label, band [Hz], impulses, zeta, V0).
WIDE = [
    ("1-10 Hz, n 8, V0 0.15", (1.0, 10.0), 8, 0.05, 0.15),
    ("1-10 Hz, n 8, V0 0.05", (1.0, 10.0), 8, 0.05, 0.05),
    ("2-8 Hz, n 4, zeta 0.1", (2.0, 8.0), 4, 0.1, 0.15),
    ("3-6 Hz, n 3", (3.0, 6.0), 3, 0.05, 0.15),
    ("2.7-6.3 Hz, n 2, V0 0.01, zeta 0", (2.7, 6.3), 2, 0.0, 0.01),
]


def plain_multistart() -> tuple[float, float]:
    """Textbook eq. 9 with SLSQP: V on the samples, no gradients, several naive starts."""
    w = 2 * math.pi * np.linspace(*BAND, M)
    wd = w * math.sqrt(1 - ZETA**2)
    td = 1 / (F0 * math.sqrt(1 - ZETA**2))

    def v(x):
        a, t = x[:N], np.concatenate(([0.0], x[N:]))
        e = np.exp(-ZETA * w[:, None] * (t[-1] - t))
        c = (e * np.cos(wd[:, None] * t)) @ a
        s = (e * np.sin(wd[:, None] * t)) @ a
        return np.hypot(c, s)

    cons = [
        {"type": "eq", "fun": lambda x: np.sum(x[:N]) - 1},
        {"type": "ineq", "fun": lambda x: np.diff(np.concatenate(([0.0], x[N:]))) - 1e-6},
        {"type": "ineq", "fun": lambda x: V0 - v(x)},
    ]
    best = (math.inf, math.nan)
    for tn in np.linspace(0.3, 1.5, 8) * td:
        x0 = np.concatenate((np.full(N, 1 / N), np.linspace(0, tn, N)[1:]))
        r = minimize(
            lambda x: x[-1],
            x0,
            method="SLSQP",
            bounds=[(1e-9, 1)] * N + [(1e-6, 10)] * (N - 1),
            constraints=cons,
            options={"maxiter": 300, "ftol": 1e-12},
        )
        if r.success and np.max(v(r.x)) <= V0 + 1e-6 and r.x[-1] < best[0]:
            best = (float(r.x[-1]), float(np.max(v(r.x))))
    return best


def median_time(fn, repeats: int) -> tuple[float, object]:
    out = fn()  # warm-up (imports, caches)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=21, help="repeats of the fast rows")
    args = p.parse_args()
    slow = max(3, args.repeats // 4)

    t_fast, d = median_time(
        lambda: si(F0, ZETA, V0, band=BAND, impulses=N, samples=M), args.repeats
    )
    t_fd, dfd = median_time(
        lambda: si(F0, ZETA, V0, band=BAND, impulses=N, samples=M, use_gradients=False), slow
    )
    t_plain, (tn_plain, v_plain) = median_time(plain_multistart, slow)

    print(f"SI design, paper spec ({F0} Hz, zeta {ZETA}, {BAND[0]}-{BAND[1]} Hz, V0 {V0}, n {N})")
    print(f"{'method':44s} {'median [ms]':>12s} {'repeats':>8s} {'t_n [s]':>10s} {'worst V':>9s}")
    rows = [
        ("zts si(), analytic gradients", t_fast, args.repeats, d.shaper.duration, d.worst_residual),
        (
            "zts si(use_gradients=False)",
            t_fd,
            slow,
            dfd.shaper.duration,
            dfd.worst_residual,
        ),
        ("plain multi-start SLSQP, no gradients (8)", t_plain, slow, tn_plain, v_plain),
    ]
    for name, t, r, tn, wv in rows:
        print(f"{name:44s} {1e3 * t:12.2f} {r:8d} {tn:10.5f} {wv:9.4f}")
    print(
        f"dense-grid worst V of zts si() (1000 points): "
        f"{worst_residual(d.shaper, BAND, ZETA, num=1000):.5f}"
    )

    print()
    print("zts si() on wide bands")
    print(f"{'spec':44s} {'median [ms]':>12s} {'repeats':>8s} {'t_n [s]':>10s} {'worst V':>9s}")
    for label, band, n, zeta, v0 in WIDE:

        def run(band=band, n=n, zeta=zeta, v0=v0):
            try:
                return si(zeta=zeta, vtol=v0, band=band, impulses=n)
            except ShaperError as exc:
                return exc

        t, out = median_time(run, slow)
        if isinstance(out, ShaperError):
            tried = str(out).split(" after ")[1].split(";")[0]
            tail = f"{'infeasible':>10s} {'-':>9s}  ({tried})"
        else:
            solves = out.info["solves"]
            tail = f"{out.shaper.duration:10.5f} {out.worst_residual:9.4f}  ({solves} solves)"
        print(f"{label:44s} {1e3 * t:12.2f} {slow:8d} {tail}")


if __name__ == "__main__":
    main()
