"""Scheduling of a run: which variant runs when, serially or on forked workers.

Variants are independent co-simulations except where one needs a run-time design
(``Variant.needs_design``): the designs measure trial moves of their own
(cosim.experiment.trials), made in this process while the workers run the variants that
need none, and the designed variants follow. With workers > 1 the runs go to forked
processes that inherit the set-up; results are the same as a serial run.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from cosim.experiment.variants import VARIANTS, RunDesign, VariantError

if TYPE_CHECKING:
    from cosim.experiment.resolved import Setup

__all__ = ["execute", "workers_for", "design_for", "progress"]

_FORKED_SETUP = None  # the set-up a forked worker inherits
_TRACE_DIR: str | None = None  # where a forked worker streams its variants' traces


def progress(msg: str, quiet: bool) -> None:
    """One progress line on stderr (none when quiet), above the run's bar if one is drawn."""
    if not quiet:
        from cosim.engine.progress import write

        write(msg)


def workers_for(workers: int | None) -> int:
    """The worker count: the given one (checked), else 2 where fork and two CPUs exist."""
    import multiprocessing

    if workers is not None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise VariantError(f"workers = {workers!r}: it must be an integer >= 1")
        return workers
    if "fork" not in multiprocessing.get_all_start_methods():
        return 1
    return min(2, os.cpu_count() or 1)


def design_for(setup: Setup, name: str) -> RunDesign:
    """The run-time design variant ``name`` needs (made once a set-up, from its own trial
    moves: cosim.experiment.designs), or None."""
    from cosim.experiment.designs import DESIGNS

    need = VARIANTS[name].needs_design
    if need is None:
        return None
    made = setup.cache.designs
    if need not in made:
        made[need] = DESIGNS[need](setup)
    d = made[need]
    return d["obj"] if "obj" in d else d["shaper_obj"]


def _task(kind: str, names: list[str], design=None) -> list[tuple]:
    """Worker side: run variants (or program variants) on the inherited set-up."""
    from cosim.experiment.wiring import run_program_variant, run_variant

    setup = _FORKED_SETUP
    assert setup is not None  # set before the workers fork
    out = []
    for name in names:
        t0 = time.perf_counter()
        r: Any  # a VariantRun, or a program's result dict
        if kind == "variant":
            r = run_variant(setup, name, design, trace_dir=_TRACE_DIR)
        else:
            r = run_program_variant(setup, name, design)
        out.append((kind, name, r, time.perf_counter() - t0))
    return out


def _report(kind: str, name: str, r, dt: float, k: int, total: int, quiet: bool) -> None:
    if kind == "variant":
        mt = r.metrics
        if mt.get("failed"):
            progress(f"  [{k}/{total}] {name:<15} FAILED: {mt['failed']} ({dt:.1f} s)", quiet)
            return
        if mt.get("can_axes_moved") is False:
            progress(f"  [{k}/{total}] {name:<15} the axes never moved ({dt:.1f} s)", quiet)
            return
        settle = "never" if mt["settle_s"] is None else f"{mt['settle_s']:.3f} s"
        progress(
            f"  [{k}/{total}] {name:<15} settled {settle}, overshoot "
            f"{mt['overshoot_mm']:.2f} mm ({dt:.1f} s)",
            quiet,
        )
    else:
        last = r["moves"][-1]["settle_s"]
        settle = "never" if last is None else f"{last:.3f} s"
        progress(
            f"  [{k}/{total}] program {name:<15} ends {r['program_end_s']:.3f} s, last weld "
            f"point settled {settle} ({dt:.1f} s)",
            quiet,
        )


def execute(
    setup: Setup,
    names: Sequence[str],
    prog_names: Sequence[str],
    workers: int,
    quiet: bool,
    trace_dir: str | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run the variants and program variants; returns (runs, programs) keyed by name.

    With ``trace_dir`` every variant streams its traces to a folder in it (cosim.engine.traces),
    in this process or a worker; the caller removes ``trace_dir``.
    """
    global _FORKED_SETUP, _TRACE_DIR
    from cosim.experiment.wiring import run_program_variant, run_variant

    designed = {n for n in (*names, *prog_names) if VARIANTS[n].needs_design}
    order = list(names)
    total = len(order) + len(prog_names)
    runs: dict = {}
    programs: dict = {}
    done = 0

    def keep(kind, name, r, dt):
        nonlocal done
        done += 1
        if kind == "variant":
            runs[name] = r
        else:
            programs[name] = r
        _report(kind, name, r, dt, done, total, quiet)

    if workers <= 1 or total <= 1:  # one task: no fork, no copy of its records back
        for name in order:
            t0 = time.perf_counter()
            r: Any = run_variant(setup, name, design_for(setup, name), trace_dir=trace_dir)
            keep("variant", name, r, time.perf_counter() - t0)
        for name in prog_names:
            t0 = time.perf_counter()
            r = run_program_variant(setup, name, design_for(setup, name))
            keep("program", name, r, time.perf_counter() - t0)
        return runs, programs

    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, wait

    from cosim.engine.interrupts import worker_pool

    _FORKED_SETUP, _TRACE_DIR = setup, trace_dir
    # variants on the offline baselines share one task: one baseline computation
    pairs = [n for n in order if VARIANTS[n].uses_baseline]
    rest = [[n] for n in order if n not in designed and not VARIANTS[n].uses_baseline]
    waves = ([pairs] if pairs else []) + rest
    later = [("variant", [n]) for n in order if n in designed]
    prog_now = [("program", [n]) for n in prog_names if n not in designed]
    later += [("program", [n]) for n in prog_names if n in designed]
    try:
        ctx = multiprocessing.get_context("fork")
        with worker_pool(workers, ctx) as pool:  # an interrupt stops the workers at once
            pending = {pool.submit(_task, "variant", w) for w in waves}
            pending |= {pool.submit(_task, k, w) for k, w in prog_now}
            # the designs' trial moves run here while the workers run the rest; each
            # designed variant goes to the pool as soon as its design is made
            for k, w in later:
                pending.add(pool.submit(_task, k, w, design_for(setup, w[0])))
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    for kind, name, r, dt in fut.result():
                        keep(kind, name, r, dt)
    finally:
        _FORKED_SETUP = _TRACE_DIR = None
    # in the serial order, not the order the workers finished in: the log is the same
    return {n: runs[n] for n in order}, {n: programs[n] for n in prog_names}
