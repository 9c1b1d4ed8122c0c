"""Per-step cost of the Python ZeroDelayShaper block (scalar s), beside its peers.

Peers, measured in the same run: the C core through ctypes (one ztd_step call per step
from Python), and a Ruckig 1-DOF online update per step (what a user would run instead
of shaping: a jerk-limited generator). The pose-scheduled block (docs/ztd-scheduled.md,
21 knots) beside the fixed segment form, in Python and in C (benchmarks/c/
bench_scheduled.c, compiled here, ns per ztd_step with no ctypes in the loop). t_acc
"auto": the search's cost at segment start, in C (inside ztd_init) and in Python
(zts_fmu.blocks.t_acc.largest_t_acc). Prints medians over repeats, in microseconds.

    python benchmarks/bench_block.py [--repeats N] [--c-against REV]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from zts_fmu.blocks.block import ZeroDelayShaper
from zts_fmu.motion.profiles import JerkLimitedProfile, QuinticProfile
from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper

H = 1e-3
T_ACC = 0.2


def _per_step(fn, repeats: int) -> float:
    # CPU time of this process (on a shared machine the wall clock counts other jobs' turns)
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        steps = fn()
        times.append((time.process_time() - t0) / steps * 1e6)
    return statistics.median(times)


def _c_scheduled(repeats: int) -> list[tuple[str, float]]:
    """ns per ztd_step of the C core's exact form, fixed and scheduled (a C driver)."""
    import subprocess
    import tempfile
    from pathlib import Path

    from zts_fmu.toolchain import C_FLAGS, C_SOURCE_DIR, find_c_compiler

    try:
        with tempfile.TemporaryDirectory(prefix="zts-bench-") as tmp:
            exe = Path(tmp) / "bench_scheduled"
            flags = [f for f in C_FLAGS if f not in ("-shared", "-fPIC")]
            subprocess.run(
                [find_c_compiler(), *flags, f"-I{C_SOURCE_DIR}", "-o", str(exe),
                 str(Path(__file__).with_name("c") / "bench_scheduled.c"),
                 str(C_SOURCE_DIR / "ztd_core.c"), "-lm"],
                check=True,
            )  # fmt: skip
            out = subprocess.run(
                [str(exe), "2000000", str(min(repeats, 64))], capture_output=True, text=True,
                check=True,
            ).stdout  # fmt: skip
    except Exception as exc:  # no compiler: report and go on
        return [(f"C core driver unavailable ({exc})", float("nan"))]
    ns = {line.split()[0]: float(line.split()[1]) for line in out.splitlines()}
    return [
        ("C core exact form, fixed SI, quintic (C driver)", ns["exact_fixed"] / 1e3),
        ("C core exact form, scheduled 21 knots (C driver)", ns["exact_scheduled"] / 1e3),
        ("  C scheduled / fixed (a ratio, not us)", ns["exact_scheduled"] / ns["exact_fixed"]),
    ]


def _auto_search(shaper: Shaper, repeats: int) -> list[tuple[str, float]]:
    """t_acc "auto" at segment start: the C core's search inside ztd_init against
    zts_fmu.blocks.t_acc.largest_t_acc (Python), per search in microseconds, and the C core's
    per-step cost with the t_acc it found (the hot path does not change)."""
    from zts_fmu.blocks.core import CCore
    from zts_fmu.blocks.t_acc import largest_t_acc
    from zts_fmu.motion.limits import HardLimits

    def init_fixed():
        for _ in range(20):
            CCore(shaper, step=H, t_acc=T_ACC, move_duration=1.0, profile="quintic")
        return 20

    rows = [("C ztd_init with a fixed t_acc (no search), per init", _per_step(init_fixed, repeats))]
    for label, T, vmax, amax in (("headroom", 1.0, 2.4, 9.0), ("delay left", 1.5, 1.3, 3.0)):
        prof = QuinticProfile(T)
        kw = dict(step=H, t_acc="auto", move_duration=T, profile="quintic",
                  v_path_max=vmax, a_path_max=amax)  # fmt: skip
        core = CCore(shaper, **kw)
        evals = core.auto_evals

        def init_c(kw=kw):
            for _ in range(20):
                CCore(shaper, **kw)
            return 20

        def search_py(prof=prof, vmax=vmax, amax=amax):
            largest_t_acc(prof, shaper, H, HardLimits(path_speed=vmax, path_acc=amax))
            return 1

        what = f"t_acc auto ({label}: t_acc {core.t_acc:.4f} s, delay {core.delay:.4f} s)"
        rows.append((f"{what}, C ztd_init incl. search ({evals} shaped moves), per search",
                     _per_step(init_c, repeats)))  # fmt: skip
        rows.append(("  same search in Python (largest_t_acc), per search",
                     _per_step(search_py, max(3, repeats // 3))))  # fmt: skip
        lib, ref = core._lib, core._ref
        n_steps = round(T / H)

        def run_auto(core=core, lib=lib, ref=ref, n_steps=n_steps):
            core.start()
            step = lib.ztd_step
            for _ in range(n_steps):
                step(ref, 0.0, 0.0)
            return n_steps

        rows.append(("  C core via ctypes per step at that t_acc", _per_step(run_auto, repeats)))
    return rows


def _c_against(rev: str, repeats: int) -> list[tuple[str, float]]:
    """ns per ztd_step (exact form, fixed SI) of this tree's C core and of git revision
    ``rev``'s, the same driver compiled against each, runs alternating."""
    import subprocess
    import tempfile
    from pathlib import Path

    from zts_fmu.toolchain import C_FLAGS, C_SOURCE_DIR, find_c_compiler

    root = Path(__file__).resolve().parents[1]
    flags = [f for f in C_FLAGS if f not in ("-shared", "-fPIC")]
    driver = str(Path(__file__).with_name("c") / "bench_scheduled.c")
    with tempfile.TemporaryDirectory(prefix="zts-bench-") as tmp:
        exes = {}
        for tag in ("this tree", rev):
            src = C_SOURCE_DIR
            if tag == rev:
                src = Path(tmp) / "rev"
                src.mkdir()
                for name in ("ztd_core.c", "ztd_core.h"):
                    text = subprocess.run(
                        ["git", "show", f"{rev}:zts_fmu/c/{name}"], cwd=root, check=True,
                        capture_output=True, text=True,
                    ).stdout  # fmt: skip
                    (src / name).write_text(text)
            exe = Path(tmp) / f"bench_{len(exes)}"
            subprocess.run([find_c_compiler(), *flags, f"-I{src}", "-o", str(exe), driver,
                            str(src / "ztd_core.c"), "-lm"], check=True)  # fmt: skip
            exes[tag] = exe
        ns: dict[str, list[float]] = {tag: [] for tag in exes}
        for _ in range(repeats):
            for tag, exe in exes.items():
                out = subprocess.run([str(exe), "500000", "3"], capture_output=True,
                                     text=True, check=True).stdout  # fmt: skip
                ns[tag].append(float(out.split()[1]))  # exact_fixed median
    return [(f"C core exact form, fixed SI, quintic ({tag})", statistics.median(v) / 1e3)
            for tag, v in ns.items()]  # fmt: skip


def _block_forms(shaper: Shaper, repeats: int) -> list[tuple[str, float]]:
    """The Python block's segment form and clock form (with the planner's share), on a
    quintic and a jerk-limited profile."""
    rows = []
    for name, prof in (
        ("quintic", QuinticProfile(1.7)),
        ("jerk", JerkLimitedProfile(1.0, 1.0, 2.0, 10.0)),
    ):
        seg = ZeroDelayShaper(shaper, H, T_ACC)

        def run_segment(seg=seg, prof=prof):
            seg.load(prof)
            n = 0
            advance = seg.advance
            while not advance():
                n += 1
            return n + 1

        clk = ZeroDelayShaper(shaper, H, T_ACC, form="clock")

        def run_clock(clk=clk, prof=prof):
            clk.begin(prof.duration)
            ev, tau_next, push = prof.eval, clk.tau_next, clk.push
            n = 0
            done = False
            while not done:
                s, sd, _ = ev(tau_next())
                done = push(s, sd)
                n += 1
            return n

        def planner_only(clk=clk, prof=prof):
            ev = prof.eval
            n = round((prof.duration - T_ACC + shaper.duration) / H) + 2
            k = (prof.duration - T_ACC) / prof.duration
            for m in range(n):
                ev(min(m * H / k, prof.duration))
            return n

        # in turns (_paired): a load that drifts weighs on the three alike
        seg_us, clk_us, plan_us = _paired([run_segment, run_clock, planner_only], repeats)
        rows += [
            (f"python block, segment form (exact), {name}", seg_us),
            (f"python block, clock form (streaming) incl. planner, {name}", clk_us),
            (f"  of which the planner's s(tau) evaluation, {name}", plan_us),
        ]
    return rows


def _paired(fns: list, repeats: int) -> list[float]:
    """Per-step CPU medians of several runs measured in turns (fixed, scheduled, fixed,
    ...): a load that drifts during the benchmark weighs on both alike, so their ratio
    holds even where the absolute figures move."""
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            t0 = time.process_time()
            steps = fn()
            times[k].append((time.process_time() - t0) / steps * 1e6)
    return [statistics.median(t) for t in times]


def _scheduled_forms(shaper: Shaper, repeats: int) -> list[tuple[str, float]]:
    """The pose-scheduled blocks (21 knots) beside the fixed ones, segment and clock form,
    each pair measured in turns, with their ratio (the goal: at most 2)."""
    from zts_fmu.blocks.scheduling import ScheduledClockShaper, ScheduledShaper, TimeSchedule

    sched = TimeSchedule(
        tuple(j / 20 for j in range(21)), tuple(1.25 - 0.45 * j / 20 for j in range(21))
    )
    quintic = QuinticProfile(1.7)

    def segment(blk):
        def run_blk():
            blk.load(quintic)
            n = 0
            advance = blk.advance
            while not advance():
                n += 1
            return n + 1

        return run_blk

    def clock(blk):
        def run_clk():
            blk.begin(quintic.duration)
            ev, tau_next, push = quintic.eval, blk.tau_next, blk.push
            n = 0
            done = False
            while not done:
                s, sd, _ = ev(tau_next())
                done = push(s, sd)
                n += 1
            return n

        return run_clk

    fixed, scheduled = _paired(
        [segment(ZeroDelayShaper(shaper, H, 0.3)),
         segment(ScheduledShaper(shaper, sched, H, 0.3))], repeats,
    )  # fmt: skip
    rows = [
        ("python block, segment form (exact), fixed SI, quintic", fixed),
        ("python block, scheduled (exact, 21 knots), SI, quintic", scheduled),
        ("  scheduled / fixed, segment form (a ratio, not us; goal <= 2)", scheduled / fixed),
    ]
    fixed, scheduled = _paired(
        [clock(ZeroDelayShaper(shaper, H, 0.3, form="clock")),
         clock(ScheduledClockShaper(shaper, sched, H, 0.3))], repeats,
    )  # fmt: skip
    rows += [
        ("python block, clock form (streaming), fixed SI, quintic, incl. planner", fixed),
        ("python block, clock form scheduled (21 knots), SI, quintic, incl. planner", scheduled),
        ("  scheduled / fixed, clock form (a ratio, not us; goal <= 2)", scheduled / fixed),
    ]
    return rows


def _c_core_peer(shaper: Shaper, repeats: int) -> list[tuple[str, float]]:
    """Peer: the C core through ctypes, one ztd_step call per step, then t_acc "auto"."""
    rows: list[tuple[str, float]] = []
    try:
        from zts_fmu.blocks.core import CCore

        core = CCore(shaper, step=H, t_acc=T_ACC, move_duration=1.7, profile="quintic")
        lib, ref = core._lib, core._ref

        def run_c():
            core.start()
            n = 1700
            step = lib.ztd_step
            for _ in range(n):
                step(ref, 0.0, 0.0)
            return n

        rows.append(("peer: C core via ctypes, exact, quintic", _per_step(run_c, repeats)))
        rows.extend(_auto_search(shaper, repeats))
    except Exception as exc:  # no compiler: report and go on
        rows.append((f"peer: C core unavailable ({exc})", float("nan")))
    return rows


def _ruckig_peer(repeats: int) -> list[tuple[str, float]]:
    """Peer: a Ruckig 1-DOF online update per step, what a user would run instead."""
    from ruckig import InputParameter, OutputParameter, Result, Ruckig

    def run_ruckig():
        otg = Ruckig(1, H)
        inp = InputParameter(1)
        out = OutputParameter(1)
        inp.current_position = [0.0]
        inp.target_position = [1.0]
        inp.max_velocity = [1.0]
        inp.max_acceleration = [2.0]
        inp.max_jerk = [10.0]
        n = 0
        while otg.update(inp, out) == Result.Working:
            out.pass_to_input(inp)
            n += 1
        return max(n, 1)

    return [("peer: Ruckig 1-DOF online update (Python binding)", _per_step(run_ruckig, repeats))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--c-against", metavar="REV", default=None,
                    help="also time the C core's step of git revision REV beside this "
                         "tree's (alternating runs of one driver)")  # fmt: skip
    args = ap.parse_args()
    shaper = Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, name="si")
    rows = _block_forms(shaper, args.repeats) + _scheduled_forms(shaper, args.repeats)
    rows.extend(_c_scheduled(args.repeats))
    if args.c_against:
        rows.extend(_c_against(args.c_against, args.repeats))
    rows.extend(_c_core_peer(shaper, args.repeats))
    rows.extend(_ruckig_peer(args.repeats))
    width = max(len(r[0]) for r in rows)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"CPU time per step, median of {args.repeats} runs (load average {load:.1f})")
    print(f"{'':<{width}}  [us]")
    for label, us in rows:
        print(f"{label:<{width}}  {us:8.3f}")


if __name__ == "__main__":
    main()
