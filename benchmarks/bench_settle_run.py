"""The settle table of `zts run` at honoured limits, beside the rigid floor and the targets.

Runs the built-in scenario (every variant, no program, no figures) and prints, per
variant, whether its command holds every hard limit, its move end, settle into 1 mm on the
measured and the true TCP, into 0.1 mm on the true TCP, the overshoot past the target, the
rebound and the margins of the true TCP to the 1 mm and 0.1 mm bands' edges; then the
fastest variant within the limits for each band against the targets (1 mm by 1.58 s, goal
1.57 s; 0.1 mm by 1.85 s, goal 1.75 s), with its margin, and the rigid robot's floor.
The settle figures are deterministic (seeded tracker noise); the wall time of each run is
the median over the repeats (a shared machine inflates it).

With ``--seeds N`` the variant fastest to 1 mm on the measured TCP is run again, its
design kept, with tracker seeds 2 .. N: its measured settle over the noise realisations
(median, worst, how many meet the goal), since a design near the band's edge is fragile.

    python benchmarks/bench_settle_run.py [--repeats R] [--scenario FILE] [--seeds N]
"""

from __future__ import annotations

import argparse
import statistics
import time

from cosim.experiment.scenario import load_scenario
from cosim.runner import run_scenario

TARGETS = {"settle_s": 1.58, "settle_true_s": 1.58, "settle_01mm_true_s": 1.85}
GOALS = {"settle_s": 1.57, "settle_true_s": 1.57, "settle_01mm_true_s": 1.75}
MARGINS = {"settle_s": "band_margin_mm", "settle_true_s": "band_margin_mm",
           "settle_01mm_true_s": "band_margin_01mm_mm"}  # fmt: skip


def _f(x, spec="7.3f"):
    return f"{'-':>7}" if x is None else format(x, spec)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--scenario", default=None)
    ap.add_argument("--seeds", type=int, default=1)
    args = ap.parse_args()
    sc = load_scenario(args.scenario).replace({"program.run": False})
    walls, s = [], None
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        s = run_scenario(sc, None, plots=False, mcap=False, quiet=True)
        walls.append(time.perf_counter() - t0)
    v = s["variants"]
    print(f"{sc['scenario.name']}: rigid floor 1 mm {s['rigid_band_s']:.3f} s, "
          f"0.1 mm {s['rigid_band_01mm_s']:.3f} s")  # fmt: skip
    print(f"{'variant':<16}{'limits':>12}{'end':>8}{'1mm':>8}{'1mm tr':>8}{'.1 tr':>8}"
          f"{'past':>8}{'rebound':>8}{'margin':>8}{'.1 marg':>8}")  # fmt: skip
    for n, m in v.items():
        print(
            f"{n:<16}{m['limits']:>12} {_f(m['move_end_s'])} {_f(m['settle_s'])} "
            f"{_f(m['settle_true_s'])} {_f(m['settle_01mm_true_s'])} "
            f"{_f(m['overshoot_past_mm'], '7.2f')} {_f(m['rebound_mm'], '7.2f')} "
            f"{_f(m['band_margin_mm'], '7.3f')} {_f(m.get('band_margin_01mm_mm'), '7.4f')}"
        )
    for key, target in TARGETS.items():
        n = s["fastest"][key]
        got = None if n is None else v[n][key]
        goal = GOALS[key]
        verdict = "-" if got is None else (
            f"{'meets' if got <= target else 'misses'} {target} s, "
            f"{'meets' if got <= goal else 'misses'} the goal {goal} s")  # fmt: skip
        margin = None if n is None else v[n].get(MARGINS[key])
        print(f"fastest within the limits, {key}: {n} {_f(got)} s ({verdict}; true TCP "
              f"{_f(margin, '.4f')} mm inside the band's edge)")  # fmt: skip
    print(f"wall time of the run: median {statistics.median(walls):.1f} s over {len(walls)}")
    if args.seeds > 1 and s["fastest"]["settle_s"] is not None:
        _over_seeds(sc, s["fastest"]["settle_s"], v, args.seeds)
    return 0


def _over_seeds(sc, name: str, v: dict, seeds: int) -> None:
    from cosim.experiment.schedule import design_for
    from cosim.experiment.setup import build_setup
    from cosim.experiment.wiring import run_variant

    setup = build_setup(sc)
    design = design_for(setup, name)  # from its own trial moves, as in the run
    got = [v[name]["settle_s"]]
    for seed in range(2, seeds + 1):
        s2 = build_setup(sc.replace({"tracker.seed": seed}))
        got.append(run_variant(s2, name, design).metrics["settle_s"])
    ok = [g for g in got if g is not None]
    goal = GOALS["settle_s"]
    print(f"{name} over tracker seeds 1..{seeds} (1 mm, measured TCP): median "
          f"{statistics.median(ok) if ok else float('nan'):.3f} s, worst "
          f"{max(ok) if ok else float('nan'):.3f} s, {len(got) - len(ok)} never settled, "
          f"{sum(g <= goal + 1e-9 for g in ok)}/{len(got)} by the goal {goal} s")  # fmt: skip


if __name__ == "__main__":
    raise SystemExit(main())
