"""The main job: the seed paper's experiment (section IV-C) as a co-simulation, all variants.

A run is put together from small pieces, each in its own module:

- set-up (cosim.experiment.setup): robot, path, profiles, the scenario's shaper, the plant object
  (cosim.experiment.plants: python robot, linear axes or FMU, one registry);
- variants (cosim.experiment.variants): one registry of named command sources (unshaped, joint,
  cartesian, delayed, ztd, ztd_identified, jerk_limited), wired and run by cosim.experiment.wiring;
  run-time designs from a measured move in cosim.experiment.designs;
- scheduling (cosim.experiment.schedule): the unshaped run first where a design needs it, serial or
  on forked workers;
- run-time designs from measured trial moves (cosim.experiment.trials), each with a tracker
  noise seed of its own (never the scored runs'); every variant reports ``trial_moves``;
- robustness (``robustness=True``, ``zts run --robustness``): every shaped variant, its design
  as made on the nominal run, held fixed and rerun on the scenario's [robustness] grid of
  plants (a fixed-shaper sweep, cosim.sweep); its nominal settle beside the grid's p95;
- reporting (cosim.output.report) and logging (cosim.output.runlog): summary.json, the table, MCAP.

Every variant is measured the same way (cosim.experiment.metrics) on the tracker's TCP trace.
"""

from __future__ import annotations

import functools
import math
import os
import shutil
import sys
import time
from collections.abc import Sequence
from typing import Any

from cosim.engine.progress import bar, counting
from cosim.engine.traces import release_memory, trace_folder
from cosim.experiment.designs import identified_design, trial_moves_of
from cosim.experiment.errors import ScenarioError
from cosim.experiment.scenario import Scenario
from cosim.experiment.schedule import design_for, execute, progress, workers_for
from cosim.experiment.setup import Setup, build_setup
from cosim.experiment.variants import VARIANTS, VariantError, ztd_t_acc
from cosim.experiment.wiring import VariantRun, run_program_variant, run_variant
from cosim.output.report import JSON_METRICS, grid_settle_stats, summary_of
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
    "fixed_designs",
    "robustness_grid",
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
    robustness: bool = False,
) -> dict:
    """Run every variant of a scenario side by side; write the run folder.

    The variants are independent co-simulations: with ``workers`` > 1 (default: 2 where
    the machine has two CPUs and fork) they run in forked worker processes while the
    run-time designs measure their trial moves here; results are the same as a serial run.
    With ``robustness`` every shaped variant is then rerun on the [robustness] grid with
    its design held fixed (:func:`robustness_grid`): each gets ``settle_grid_p95_s`` and
    ``settle_grid_max_s``, and the summary a "robustness" section.

    Returns
    -------
    dict, the summary: "variants" (name -> metrics), "rigid_bound_s", "run_dir", "mcap",
    and details ("scenario", "shapers", "identification", "trials", "timing", "orders",
    "robustness").
    """
    t_start = time.perf_counter()
    started_ns = time.time_ns()  # the log's time origin: the run's wall-clock start
    setup = build_setup(sc)  # a plant that does not fit fails here, before any output
    if robustness:
        check_robustness(setup)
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
        n_workers = workers_for(workers)
        # on a terminal a bar counts every variant's steps (cosim.engine.progress)
        with counting(), bar(f"zts run: {len(names)} variants", enabled=not quiet):
            runs, programs = execute(setup, names, prog_names, n_workers, quiet, traces)
        for name in names:  # counted here: the designs were made in this process
            runs[name].metrics["trial_moves"] = trial_moves_of(setup, name)
        release_memory()  # what the metrics freed
        grid = None
        if robustness:
            grid = robustness_grid(sc, setup, names, workers=workers, quiet=quiet)
            for name, stats in grid["variants"].items():
                runs[name].metrics.update(stats)
        return _write_run(
            sc, setup, names, runs, programs, out_dir, plots, mcap, quiet, t_start, started_ns,
            grid, n_workers,
        )  # fmt: skip
    finally:
        shutil.rmtree(traces, ignore_errors=True)


def _write_run(
    sc, setup, names, runs, programs, out_dir, plots, mcap, quiet, t_start, started_ns, grid,
    workers=1,
) -> dict:
    """The run folder: MCAP log and figures first, summary.json last (run_scenario). With
    ``workers`` > 1 the figures are drawn in forked processes while this one writes the log
    (the same files, :func:`_draw_figures`)."""
    out = None
    if out_dir is not None or plots or mcap:
        out = (
            os.fspath(out_dir)
            if out_dir is not None
            else os.path.join("runs", time.strftime("%Y%m%d-%H%M%S"))
        )
        os.makedirs(out, exist_ok=True)
    summary = summary_of(
        sc, setup, names, runs, programs, None if out is None else os.path.abspath(out), grid
    )
    from cosim.output.figures.run import ALL_FIGURES
    from cosim.output.run_folder import remove_files, write_summary_last

    written = ("run.mcap", *ALL_FIGURES)
    drawing = None
    try:  # summary.json last, by a rename: a folder without it is an incomplete run
        if out is not None and plots and workers > 1:
            drawing = _draw_figures(out, setup, runs, programs)  # while the log is written
        if out is not None and mcap:
            mpath = os.path.join(out, "run.mcap")
            summary["log"] = write_mcap(mpath, sc, runs, summary, programs, started_ns)
            summary["mcap"] = os.path.abspath(mpath)
            release_memory()  # the log's freed objects, before the figures need room
        if drawing is not None and out is not None:  # drawing starts only with a folder
            from cosim.output.figures.summary import write_summary_figure

            summary["figures"] = drawing.result()
            summary["figures"].append(write_summary_figure(out, summary))
        elif out is not None and plots:
            from cosim.output.figures.run import write_figures
            from cosim.output.figures.summary import write_summary_figure

            summary["figures"] = write_figures(out, setup, runs, programs)
            summary["figures"].append(write_summary_figure(out, summary))
        summary["wall_s"] = time.perf_counter() - t_start
        if out is not None:
            write_summary_last(out, summary, written)
    except BaseException:
        if drawing is not None:
            drawing.stop()
        if out is not None:
            remove_files(out, written)
        raise
    progress(
        f"zts run: done in {summary['wall_s']:.1f} s" + (f", results in {out}" if out else ""),
        quiet,
    )
    return summary


FIGURE_GROUPS = (
    ("fig01_paths.png", "fig03_arc_velocity.png", "fig10_motion.png"),
    ("fig11_z.png", "fig12_y.png", "program.png"),
)
"""The figures each drawing process draws (about 1.3 s of CPU a group, measured)."""


class _Drawing:
    """Figures being drawn by forked processes: ``result()`` waits for them (their file
    names in ALL_FIGURES order), ``stop()`` ends them."""

    def __init__(self, procs: list, conns: list) -> None:
        self.procs, self.conns = procs, conns

    def result(self) -> list[str]:
        from cosim.output.figures.run import ALL_FIGURES

        names: list[str] = []
        errors = []
        for proc, conn in zip(self.procs, self.conns, strict=True):
            status, value = conn.recv() if conn.poll(None) else ("error", "no answer")
            proc.join()
            if status == "ok":
                names += value
            else:
                errors.append(value)
        if errors:
            raise RunnerError(f"drawing the figures failed: {errors[0]}")
        return [n for n in ALL_FIGURES if n in names]

    def stop(self) -> None:
        for proc in self.procs:
            if proc.is_alive():
                proc.terminate()
            proc.join()


def _draw_group(conn, out, setup, runs, programs, group) -> None:
    """A drawing process: its group of figures; sends ("ok", names) or ("error", why)."""
    from cosim.output.figures.run import write_figures

    try:
        conn.send(("ok", write_figures(out, setup, runs, programs, only=group)))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, which raises
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def _draw_figures(out, setup, runs, programs) -> _Drawing | None:
    """Start the figure groups in forked processes (matplotlib draws one figure a core;
    the runs are inherited, not copied); None where fork is not available. Each process
    imports matplotlib itself: this one, writing the log meanwhile, never holds it (its
    tens of MB on top of the run's peak, issue 24)."""
    import multiprocessing

    if "fork" not in multiprocessing.get_all_start_methods():
        return None
    ctx = multiprocessing.get_context("fork")
    procs, conns = [], []
    for group in FIGURE_GROUPS:
        recv, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_draw_group, args=(send, out, setup, runs, programs, group))
        proc.start()
        send.close()
        procs.append(proc)
        conns.append(recv)
    return _Drawing(procs, conns)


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


def fixed_designs(setup: Setup, variants: Sequence[str]) -> dict[str, Any]:
    """Design name -> what the variant applies (picklable), for the run-time designs the
    ``variants`` need, made on ``setup`` (once: cached) from its own trial moves."""
    out: dict[str, Any] = {}
    for name in variants:
        need = VARIANTS[name].needs_design
        if need is not None and need not in out:
            out[need] = design_for(setup, name)
    return out


def nominal_designs(sc: Scenario, variants: Sequence[str]) -> dict[str, Any]:
    """The run-time designs the variants need, made once on this (the nominal) scenario.

    ``zts sweep --fixed-shaper`` holds them over the grid: robustness of one design, not
    re-tuning at every point. Returns design name -> what the variant applies (picklable).
    """
    return fixed_designs(build_setup(sc), variants)


def sweep_job(
    sc: Scenario, variants: tuple[str, ...] = ("ztd",), designs: dict | None = None
) -> dict:
    """One sweep point: the given variants' metrics as flat "variant.metric" keys.

    ``designs`` (from :func:`nominal_designs`) fixes the run-time designs; without it each
    point designs on its own plant from its own trial moves (re-tuning), and
    ``variant.trial_moves`` says how many.
    """
    setup = build_setup(sc)
    out: dict[str, float | None] = {"rigid_bound_s": setup.rigid_bound_s}
    # traces in memory: a sweep's worker is stopped by a signal, which would leave a
    # folder of trace files behind (the point's memory is what it was before streaming)
    for name in variants:
        want = VARIANTS[name].needs_design
        if designs is not None and want is not None:
            design = designs[want]
        else:
            design = design_for(setup, name)
        run = run_variant(setup, name, design)
        for k, v in run.metrics.items():
            out[f"{name}.{k}"] = v
        if designs is None:
            out[f"{name}.trial_moves"] = trial_moves_of(setup, name)
    return out


def check_robustness(setup: Setup) -> None:
    """Refuse a --robustness run the grid cannot vary (before anything runs).

    Raises
    ------
    ScenarioError
        The plant is an FMU (it carries its own modes: plant.frequency_scale and
        plant.damping_scale do not apply), or the grid has more than 100 plants.
    """
    if setup.settings.plant.kind == "fmu":
        raise ScenarioError(
            "--robustness varies plant.frequency_scale and plant.damping_scale, which apply "
            "to the python and linear plants; plant.kind = 'fmu' carries its own modes"
        )
    points = setup.settings.robustness.points
    if points > 100:
        raise ScenarioError(f"[robustness]: a grid of {points} plants is more than 100")


def robustness_grid(
    sc: Scenario,
    setup: Setup,
    names: Sequence[str],
    *,
    workers: int | None = None,
    quiet: bool = False,
) -> dict[str, Any]:
    """Every shaped variant of ``names``, its design as made on ``setup`` (the nominal run),
    held fixed and rerun on the [robustness] grid of plants: a fixed-shaper sweep
    (cosim.sweep.run_sweep, :func:`sweep_job` with the nominal designs).

    Each grid plant is the scenario's with plant.frequency_scale and plant.damping_scale
    multiplied by the grid's factors; its settle times are measured like the nominal
    run's (1 mm on the tracker's TCP, the scenario's tracker seed). A point that fails or
    never settles counts as not settled.

    Returns
    -------
    dict: "grid" (the factors and the plant scales), "points" (each point's scales),
    "settle_s" (variant -> the settle at every point, None where none), "variants"
    (variant -> settle_grid_p95_s, settle_grid_max_s), "failed", "wall_s", "workers" (the
    summary names the fastest by grid p95, cosim.output.report.summary_of).
    """
    from cosim.sweep import SweepAxis, run_sweep

    rob, plant = setup.settings.robustness, setup.settings.plant
    shaped = tuple(n for n in names if VARIANTS[n].shaped)
    axes = [
        SweepAxis("plant.frequency_scale", tuple(plant.frequency_scale * f
                                                 for f in rob.frequency_scale)),
        SweepAxis("plant.damping_scale", tuple(plant.damping_scale * d
                                               for d in rob.damping_scale)),
    ]  # fmt: skip
    total = rob.points
    progress(f"zts run: robustness: {len(shaped)} shaped variants held fixed on {total} "
             "plants", quiet)  # fmt: skip
    job = functools.partial(sweep_job, variants=shaped, designs=fixed_designs(setup, shaped))

    def report(done: int, total: int) -> None:
        progress(f"  robustness: {done}/{total} plants", quiet)

    res = run_sweep(sc, axes, job, workers=workers, progress=report)
    settles: dict[str, list[float | None]] = {}
    stats: dict[str, dict[str, float | None]] = {}
    for name in shaped:
        col = res.column(f"{name}.settle_s")
        settles[name] = [None if math.isnan(v) else float(v) for v in col]
        stats[name] = grid_settle_stats(settles[name])
    progress(f"zts run: robustness done in {res.wall_s:.1f} s on {res.workers} worker(s)", quiet)
    return {
        "grid": {
            "frequency_factors": list(rob.frequency_scale),
            "damping_factors": list(rob.damping_scale),
            "frequency_scale": list(axes[0].values),
            "damping_scale": list(axes[1].values),
            "measured_on": "tracker TCP (measured), 1 mm, the scenario's tracker seed",
        },
        "points": [dict(p) for p in res.points],
        "settle_s": settles,
        "variants": stats,
        "failed": res.failed,
        "wall_s": res.wall_s,
        "workers": res.workers,
    }
