"""Settle table at honoured limits: the settle-optimal LP design beside the shapers an expert tries.

On the built-in scenario (reference line, trapezoid 1 m/s, 2 m/s^2, default flexible robot,
noise-free TCP for the settle; the tracker's 0.02 mm noise for identification), every
shaper is applied to the programmed move without compression (t_acc = 0, conventional
shaping: the hard limits equal the programmed ones, so that is what holds them), and the
co-simulated TCP's time into 1 mm and 0.1 mm is measured. Rows:
- rigid: the command itself (a rigid robot at the limits), the floor;
- unshaped;
- zv / zvd by hand at the plant's dominant mode (2.56 Hz, zeta 0.147, from identification);
- paper si (4.5 Hz, +-20 %);
- tcp modes: ``tcp_mode_design`` from the identification of the unshaped run's measured
  (noisy) trace, for 5 % of the largest amplitude and for each band;
- settle LP for 1 mm and for 0.1 mm: the first-order prediction, the co-simulation of it,
  and after ``polish_settle`` (co-simulation-corrected) rounds; the same from identified
  modes (``modal_trace`` of the measured, noisy trace).
The LP's wall time (median over repeats, machine shared, under load) is printed too.

Run: python benchmarks/bench_settle_design.py [--repeats N] [--rounds R]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

from cosim.experiment.metrics import settle_time
from cosim.experiment.scenario import load_scenario
from cosim.experiment.setup import build_setup
from cosim.runner import run_variant
from zts_fmu.modes.identification import identify_modes, tcp_mode_design
from zts_fmu.shaping.design import zv, zvd
from zts_fmu.shaping.settle_design import modal_trace, polish_settle, settle_optimal
from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper

BANDS = (1e-3, 1e-4)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()

    setup = build_setup(load_scenario(None))
    un = run_variant(setup, "unshaped")
    p_end = setup.path.positions([1.0])[0]
    t = un.t

    def settles(p):
        return [settle_time(t, p, p_end, b) for b in BANDS]

    def simulate(shaper):
        return run_variant(dataclasses.replace(setup, shaper=shaper), "delayed").p_true

    def fmt(x):
        return "  none " if x is None else f"{x:7.3f}"

    rows = [("rigid (command)", None, settles(un.p_cmd)), ("unshaped", None, settles(un.p_true))]
    hand = [
        ("zv 2.56 Hz 0.147", zv(2.56, 0.147)),
        ("zvd 2.56 Hz 0.147", zvd(2.56, 0.147)),
        ("paper si", Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, name="si (paper)")),
    ]
    keep = t >= un.metrics["move_end_s"] - 0.1
    ident = identify_modes(
        t[keep], un.p_meas[keep], un.q_cmd[-1], setup.kinematics, t_start=un.metrics["move_end_s"]
    )
    jac = setup.kinematics.jacobian(un.q_cmd[-1])
    md = tcp_mode_design(ident.modes, jac)
    hand.append(("tcp modes, vtol 5 %", md.shaper))
    for band in BANDS:
        mb = tcp_mode_design(ident.modes, jac, band_m=band)
        hand.append((f"tcp modes, band {band * 1e3:g} mm", mb.shaper))
    for name, sh in hand:
        rows.append((name, sh, settles(simulate(sh))))

    print("settle [s] at honoured limits (t_acc = 0), noise-free TCP")
    print(f"{'design':<28} {'t_n [s]':>8} {'n':>3} {'1 mm':>8} {'0.1 mm':>8}")
    for name, sh, (s1, s01) in rows:
        tn = "" if sh is None else f"{sh.duration:8.3f}"
        n = "" if sh is None else f"{sh.n:3d}"
        print(f"{name:<28} {tn:>8} {n:>3} {fmt(s1):>8} {fmt(s01):>8}")
    print(
        "tcp modes groups:", [(g["joints"], round(g["freq_hz"], 3), g["kind"]) for g in md.groups]
    )

    print("\nsettle LP (2 ms grid up to 0.45 s)")
    print(
        f"{'band':<8} {'round':>5} {'predicted':>10} {'co-sim':>8} {'model err [mm]':>15} "
        f"{'n':>3} {'t_n [s]':>8} {'1 mm':>8} {'0.1 mm':>8}"
    )
    for band in BANDS:
        _, steps = polish_settle(t, un.p_true, p_end, band, simulate, rounds=args.rounds)
        for k, s in enumerate(steps):
            s1, s01 = settles(simulate(s.design.shaper))
            print(
                f"{band * 1e3:5g} mm {k:5d} {s.design.settle_s:10.3f} "
                f"{fmt(s.simulated_settle_s):>8} "
                f"{s.max_model_error_m * 1e3:15.4f} {s.design.shaper.n:3d} "
                f"{s.design.shaper.duration:8.3f} {fmt(s1):>8} {fmt(s01):>8}"
            )
    # from identified modes: the LP on a noise-free modal model of the measured trace
    modes = sorted({(m.freq_hz, m.zeta) for m in ident.modes if m.found})
    model = modal_trace(t, un.p_cmd, un.p_meas, p_end, un.metrics["move_end_s"], modes)
    print(
        f"\nfrom identified modes {[(round(f, 3), round(z, 3)) for f, z in modes]}, "
        f"modal fit RMS {model.fit_rms_m * 1e3:.4f} mm"
    )
    for band in BANDS:
        _, steps = polish_settle(t, model.p, p_end, band, simulate, rounds=args.rounds)
        for k, s in enumerate(steps):
            print(
                f"{band * 1e3:5g} mm round {k}: predicted {s.design.settle_s:.3f} s, "
                f"co-sim {fmt(s.simulated_settle_s)} s, n {s.design.shaper.n}"
            )
    for band in BANDS:
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            d = settle_optimal(t, un.p_true, p_end, band)
            times.append(time.perf_counter() - t0)
        print(
            f"LP {band * 1e3:g} mm: median {statistics.median(times):.2f} s over {args.repeats} "
            f"(min {min(times):.2f}, max {max(times):.2f}; shared machine), {d.lp_solves} LPs"
        )


if __name__ == "__main__":
    main()
