"""Settle table at honoured limits: the settle-optimal LP design beside the shapers an expert tries.

On the built-in scenario (reference line, trapezoid 1 m/s, 2 m/s^2, default flexible robot),
every design takes what a user measures: the unshaped trial move's tracker trace (0.02 mm
noise, a seed of its own; denoised for the LP) and what identification finds on it;
polish rounds are further trial moves (cosim.experiment.trials). Every shaper is applied
to the programmed move without compression (t_acc = 0, conventional shaping: the hard
limits equal the programmed ones, so that is what holds them), and the co-simulated true
TCP's time into 1 mm and 0.1 mm is measured (the score, never a design input). Rows:
- rigid: the command itself (a rigid robot at the limits), the floor;
- unshaped;
- zv / zvd by hand at the plant's dominant mode (2.56 Hz, zeta 0.147, from identification);
- paper si (4.5 Hz, +-20 %);
- tcp modes: ``tcp_mode_design`` from the identification of the unshaped run's measured
  (noisy) trace, for 5 % of the largest amplitude and for each band;
- settle LP for 1 mm and for 0.1 mm: the first-order prediction, the trial move of it,
  and after ``polish_settle`` (trial-move-corrected) rounds; the same from identified
  modes (``modal_trace`` of the measured, noisy trace).
The wall time of the LP and of the robust LP (settle_robust's, 16 traces; median over
repeats, machine shared, under load) is printed too.

Any-sign rows (issue 21; ``--any-sign-only`` runs them alone): the wall time of ZV (closed
form), the positive settle LP (settle_optimal), the any-sign design (settle_any_sign on the
measured trace, the dominant mode at rest, the scenario's limits as settle_anysign runs
it), the positive shaper on the same any-sign LP, and a warm re-design (``warm=``) after a
small change of the move (1 m -> 1.01 m, on the model alone), each the median over
repeats, with the machine's load average printed beside them.

Run: python benchmarks/bench_settle_design.py [--repeats N] [--rounds R] [--any-sign-only]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time

from cosim.experiment.metrics import settle_time
from cosim.experiment.scenario import load_scenario
from cosim.experiment.setup import build_setup
from cosim.experiment.trials import trials_of
from cosim.runner import run_variant
from zts_fmu.modes.identification import identify_modes, tcp_mode_design
from zts_fmu.shaping.design import zv, zvd
from zts_fmu.shaping.robust_settle import robust_settle
from zts_fmu.shaping.settle_design import (
    denoise_trace,
    modal_trace,
    polish_settle,
    settle_optimal,
)
from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper

BANDS = (1e-3, 1e-4)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--any-sign-only", action="store_true")
    args = ap.parse_args()

    setup = build_setup(load_scenario(None))
    if args.any_sign_only:
        any_sign_rows(setup, args.repeats)
        return
    un = run_variant(setup, "unshaped")  # scored: its true TCP is the unshaped row
    trials = trials_of(setup)
    tr = trials.unshaped()  # what the designs measure
    p_meas = denoise_trace(tr.t, tr.p_meas)
    p_end = setup.path.positions([1.0])[0]
    t = un.t
    end = tr.move_end_s

    def settles(p):
        return [settle_time(t, p, p_end, b) for b in BANDS]

    def simulate(shaper):  # the score: the true TCP of a co-simulation of the command
        return run_variant(dataclasses.replace(setup, shaper=shaper), "delayed").p_true

    def trial(shaper):  # a polish round: a further trial move, measured and denoised
        m = trials.shaped(shaper, "polish")
        return denoise_trace(m.t, m.p_meas)

    def fmt(x):
        return "  none " if x is None else f"{x:7.3f}"

    rows = [("rigid (command)", None, settles(un.p_cmd)), ("unshaped", None, settles(un.p_true))]
    hand = [
        ("zv 2.56 Hz 0.147", zv(2.56, 0.147)),
        ("zvd 2.56 Hz 0.147", zvd(2.56, 0.147)),
        ("paper si", Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, name="si (paper)")),
    ]
    keep = t >= end - 0.1
    ident = identify_modes(t[keep], tr.p_meas[keep], tr.q_end, setup.kinematics, t_start=end)
    jac = setup.kinematics.jacobian(tr.q_end)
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
        f"{'band':<8} {'round':>5} {'predicted':>10} {'trial':>8} {'model err [mm]':>15} "
        f"{'n':>3} {'t_n [s]':>8} {'1 mm':>8} {'0.1 mm':>8}"
    )
    for band in BANDS:
        _, steps = polish_settle(t, p_meas, p_end, band, trial, rounds=args.rounds,
                                 move_end_s=end)  # fmt: skip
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
    model = modal_trace(t, tr.p_cmd, tr.p_meas, p_end, end, modes)
    print(
        f"\nfrom identified modes {[(round(f, 3), round(z, 3)) for f, z in modes]}, "
        f"modal fit RMS {model.fit_rms_m * 1e3:.4f} mm"
    )
    for band in BANDS:
        _, steps = polish_settle(t, model.p, p_end, band, trial, rounds=args.rounds,
                                 move_end_s=end)  # fmt: skip
        for k, s in enumerate(steps):
            print(
                f"{band * 1e3:5g} mm round {k}: predicted {s.design.settle_s:.3f} s, "
                f"trial {fmt(s.simulated_settle_s)} s, n {s.design.shaper.n}"
            )
    for band in BANDS:
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            d = settle_optimal(t, p_meas, p_end, band, move_end_s=end)
            times.append(time.perf_counter() - t0)
        print(
            f"LP {band * 1e3:g} mm: median {statistics.median(times):.2f} s over {args.repeats} "
            f"(min {min(times):.2f}, max {max(times):.2f}; shared machine), {d.lp_solves} LPs"
        )
    from cosim.experiment.designs import mode_design

    f, z = mode_design(setup)["obj"]  # the dominant mode of the same trial move
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        r = robust_settle(t, p_meas, tr.p_cmd, p_end, 0.98e-3, [(f, z)], move_end_s=end)
        times.append(time.perf_counter() - t0)
    s1, _ = settles(simulate(r.shaper))
    print(
        f"robust LP 0.98 mm at ({f:.3f} Hz, {z:.3f}) x (0.8-1.2, 0.5-1.5): median "
        f"{statistics.median(times):.2f} s over {args.repeats}, {r.lp_solves} LPs; predicted "
        f"{r.settle_s:.3f} s ({r.set_settle_s:.3f} s over the set), true TCP {fmt(s1)} s"
    )

    any_sign_rows(setup, args.repeats)


def _median(fn, repeats: int) -> tuple[float, float, float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times), max(times), out


def any_sign_rows(setup, repeats: int) -> None:
    """The any-sign design's cost beside ZV and the positive LP (module doc)."""
    from cosim.experiment.designs import _any_sign_limits, mode_design, settle_design_band
    from zts_fmu.motion.profiles import TrapezoidProfile
    from zts_fmu.shaping.anysign import settle_any_sign
    from zts_fmu.shaping.modal_model import ModalModel, measured_error

    tr = trials_of(setup).unshaped()
    p_end = setup.path.positions([1.0])[0]
    f, z = mode_design(setup)["obj"]
    L = setup.path.length
    model = ModalModel.from_trace(tr.t, tr.p_cmd, tr.p_meas, p_end, tr.move_end_s,
                                  [(float(f), float(z))], L)  # fmt: skip
    trace = measured_error(tr.p_meas, p_end, setup.h)
    limits = _any_sign_limits(setup)
    band = settle_design_band(setup.settings.tracker)
    p_meas = denoise_trace(tr.t, tr.p_meas)
    settle_any_sign(setup.profile, model, band, limits, setup.h, trace=trace)  # imports warm
    prof2 = TrapezoidProfile.from_limits(1.01 * L, setup.settings.profile.v_max,
                                         setup.settings.profile.a_max)  # fmt: skip
    model2 = dataclasses.replace(model, length=1.01 * L)
    first = settle_any_sign(setup.profile, model, band, limits, setup.h)
    rows = [
        ("zv (closed form)", lambda: zv(float(f), float(z))),
        ("positive LP (settle_optimal)", lambda: settle_optimal(
            tr.t, p_meas, p_end, band, move_end_s=tr.move_end_s)),
        ("any-sign LP", lambda: settle_any_sign(
            setup.profile, model, band, limits, setup.h, trace=trace)),
        ("positive on the any-sign LP", lambda: settle_any_sign(
            setup.profile, model, band, limits, setup.h, trace=trace, positive=True)),
        ("any-sign, model, 1.01 m cold", lambda: settle_any_sign(
            prof2, model2, band, limits, setup.h)),
        ("any-sign, model, 1.01 m warm", lambda: settle_any_sign(
            prof2, model2, band, limits, setup.h, warm=first)),
    ]  # fmt: skip
    print(f"\nany-sign design cost, band {band * 1e3:g} mm, median over {repeats} "
          f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")  # fmt: skip
    print(f"{'design':<30} {'median [s]':>10} {'min':>7} {'max':>7} {'LPs':>4} {'settle':>7}")
    for name, fn in rows:
        med, lo, hi, d = _median(fn, repeats)
        lps = getattr(d, "lp_solves", "")
        st = getattr(d, "settle_s", None)
        print(f"{name:<30} {med:10.3f} {lo:7.3f} {hi:7.3f} {lps!s:>4} "
              + ("" if st is None else f"{st:7.3f}"))  # fmt: skip


if __name__ == "__main__":
    main()
