"""The main job: the seed paper's experiment (section IV-C) as a co-simulation, all variants.

A run is put together from small pieces, each in its own module:

- set-up (cosim.experiment.setup): robot, path, profiles, the scenario's shaper, the plant object
  (cosim.experiment.plants: python robot, linear axes or FMU, one registry);
- variants (cosim.experiment.variants): one registry of named command sources (unshaped, joint,
  cartesian, delayed, ztd, ztd_identified, jerk_limited), wired and run by cosim.experiment.wiring;
  run-time designs from a measured move in cosim.experiment.designs;
- scheduling (cosim.experiment.schedule): the unshaped run first where a design needs it, serial or
  on forked workers;
- reporting (cosim.output.report) and logging (cosim.output.runlog): summary.json, the table, MCAP.

Every variant is measured the same way (cosim.experiment.metrics) on the tracker's TCP trace.
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from collections.abc import Sequence
from typing import Any

from cosim.engine.traces import release_memory, trace_folder
from cosim.experiment.designs import identified_design
from cosim.experiment.scenario import Scenario
from cosim.experiment.schedule import design_for, execute, progress, workers_for
from cosim.experiment.setup import Setup, build_setup
from cosim.experiment.variants import VARIANTS, VariantError, ztd_t_acc
from cosim.experiment.wiring import VariantRun, run_program_variant, run_variant
from cosim.output.report import JSON_METRICS, summary_of
from cosim.output.runlog import write_mcap
from zts_fmu.blocks.t_acc import T_ACC_MARGIN_S

__all__ = [
    "RunnerError",
    "Setup",
    "VariantRun",
    "build_setup",
    "run_variant",
    "run_scenario",
    "sweep_job",
    "identified_design",
    "ztd_t_acc",
    "T_ACC_MARGIN_S",
    "run_program_variant",
    "write_mcap",
    "VARIANTS",
    "nominal_designs",
    "SWEEP_METRIC_KEYS",
]

RunnerError = VariantError  # the runner's error: a variant could not be built or run


def run_scenario(
    sc: Scenario,
    out_dir: str | os.PathLike | None = None,
    *,
    plots: bool = True,
    mcap: bool = True,
    quiet: bool = False,
    variants: list[str] | None = None,
    program: bool = True,
    workers: int | None = None,
) -> dict:
    """Run every variant of a scenario side by side; write the run folder.

    The variants are independent co-simulations: with ``workers`` > 1 (default: 2 where
    the machine has two CPUs and fork) they run in forked worker processes, the unshaped
    run first since identification needs it; results are the same as a serial run.

    Returns
    -------
    dict, the summary: "variants" (name -> metrics), "rigid_bound_s", "run_dir", "mcap",
    and details ("scenario", "shapers", "identification", "timing", "orders").
    """
    t_start = time.perf_counter()
    started_ns = time.time_ns()  # the log's time origin: the run's wall-clock start
    setup = build_setup(sc)  # a plant that does not fit fails here, before any output
    run, can, prog = setup.settings.run, setup.settings.can, setup.settings.program
    names = list(variants or run.variants)
    if can is not None:
        # the bus must carry one cycle a step: say so as zts can demo does (strict: error)
        can_load = can.load(setup.kinematics.nq, 1 / setup.h)
        if can_load.warning:
            print(f"zts run: warning: {can_load.warning}", file=sys.stderr)
    progress(
        f"zts run: {run.name}: {len(names)} variants, "
        f"{run.n_steps} steps of {run.step * 1e3:g} ms each",
        quiet,
    )
    prog_names = list(prog.variants) if program and prog.run else []
    # the recorded traces go to files while the variants run (cosim.engine.traces): memory stays
    # flat however long the run; the folder goes when the run folder is written (or not)
    traces = trace_folder()
    try:
        runs, programs = execute(setup, names, prog_names, workers_for(workers), quiet, traces)
        release_memory()  # what the metrics freed
        return _write_run(
            sc, setup, names, runs, programs, out_dir, plots, mcap, quiet, t_start, started_ns
        )
    finally:
        shutil.rmtree(traces, ignore_errors=True)


def _write_run(
    sc, setup, names, runs, programs, out_dir, plots, mcap, quiet, t_start, started_ns
) -> dict:
    """The run folder: MCAP log and figures first, summary.json last (run_scenario)."""
    out = None
    if out_dir is not None or plots or mcap:
        out = (
            os.fspath(out_dir)
            if out_dir is not None
            else os.path.join("runs", time.strftime("%Y%m%d-%H%M%S"))
        )
        os.makedirs(out, exist_ok=True)
    summary = summary_of(
        sc, setup, names, runs, programs, None if out is None else os.path.abspath(out)
    )
    from cosim.output.figures.run import ALL_FIGURES
    from cosim.output.run_folder import remove_files, write_summary_last

    written = ("run.mcap", *ALL_FIGURES)
    try:  # summary.json last, by a rename: a folder without it is an incomplete run
        if out is not None and mcap:
            mpath = os.path.join(out, "run.mcap")
            summary["log"] = write_mcap(mpath, sc, runs, summary, programs, started_ns)
            summary["mcap"] = os.path.abspath(mpath)
            release_memory()  # the log's freed objects, before the figures need room
        if out is not None and plots:
            from cosim.output.figures.run import write_figures

            summary["figures"] = write_figures(out, setup, runs, programs)
        summary["wall_s"] = time.perf_counter() - t_start
        if out is not None:
            write_summary_last(out, summary, written)
    except BaseException:
        if out is not None:
            remove_files(out, written)
        raise
    progress(
        f"zts run: done in {summary['wall_s']:.1f} s" + (f", results in {out}" if out else ""),
        quiet,
    )
    return summary


SWEEP_METRIC_KEYS = tuple(k for k in JSON_METRICS if k != "failed") + (
    "settle_true_s",
    "settle_01mm_s",
    "settle_01mm_true_s",
    "overshoot_past_mm",
    "rebound_mm",
    "band_margin_mm",
    "t_acc_s",
    "delay_s",
)
"""Per-variant metrics a sweep point may give (those a variant defines; numbers, so
``failed``, a reason or None, is not one: a failed point has no settle metrics)."""


def nominal_designs(sc: Scenario, variants: Sequence[str]) -> dict[str, Any]:
    """The run-time designs the variants need, made once on this (the nominal) scenario.

    ``zts sweep --fixed-shaper`` holds them over the grid: robustness of one design, not
    re-tuning at every point. Returns design name -> what the variant applies (picklable).
    """
    setup = build_setup(sc)
    needs = {VARIANTS[n].needs_design for n in variants} - {None}
    if not needs:
        return {}
    traces = trace_folder()
    try:
        runs = {"unshaped": run_variant(setup, "unshaped", trace_dir=traces)}
        out = {}
        for name in variants:
            need = VARIANTS[name].needs_design
            if need is not None and need not in out:
                out[need] = design_for(setup, name, runs)
        return out
    finally:
        shutil.rmtree(traces, ignore_errors=True)


def sweep_job(
    sc: Scenario, variants: tuple[str, ...] = ("ztd",), designs: dict | None = None
) -> dict:
    """One sweep point: the given variants' metrics as flat "variant.metric" keys.

    ``designs`` (from :func:`nominal_designs`) fixes the run-time designs; without it each
    point identifies and designs on its own plant (re-tuning).
    """
    setup = build_setup(sc)
    out: dict[str, float | None] = {"rigid_bound_s": setup.rigid_bound_s}
    runs: dict[str, VariantRun] = {}
    need = list(variants)
    if designs is None and any(VARIANTS[n].needs_design for n in need) and "unshaped" not in need:
        need.insert(0, "unshaped")
    # traces in memory: a sweep's worker is stopped by a signal, which would leave a
    # folder of trace files behind (the point's memory is what it was before streaming)
    for name in need:
        want = VARIANTS[name].needs_design
        if designs is not None and want is not None:
            design = designs[want]
        else:
            design = design_for(setup, name, runs)
        runs[name] = run_variant(setup, name, design)
    for name in variants:
        for k, v in runs[name].metrics.items():
            out[f"{name}.{k}"] = v
    return out
