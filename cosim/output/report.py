"""Reporting of a run: the summary dict (summary.json, ``zts run --json``) and its table."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cosim.experiment.resolved import Setup
    from cosim.experiment.scenario import Scenario

__all__ = [
    "cost_of",
    "summary_of",
    "JSON_METRICS",
    "ROBUSTNESS_METRICS",
    "format_table",
    "fastest_within_limits",
    "grid_settle_stats",
    "settle_p95",
    "COLUMNS_MEASURED_ON",
    "columns_measured_on",
]

PROGRAM_KEYS = (
    "moves",
    "program_end_s",
    "settled_end_s",
    "peak_path_speed",
    "peak_path_acc",
    "limit_ratio",
    "limits_ok",
    "limits",
)

JSON_METRICS = (
    "move_end_s",
    "settle_s",
    "overshoot_mm",
    "overshoot_z_mm",
    "overshoot_y_mm",
    "residual_mm",
    "path_deviation_m",
    "peak_path_speed",
    "peak_path_acc",
    "limit_ratio",
    "limits_ok",
    "failed",
    "trial_moves",
)
"""Per-variant keys of ``zts run --json`` (the contract; summary.json holds every metric).
``failed`` is None, or why the run made no move to measure (its drives faulted,
quick-stopped or never moved: cosim.experiment.wiring.run_failure); such a run has no
settle time and limits_ok false. ``trial_moves``: the measured trial moves the variant's
design used (0: designed offline, null: not counted, a mode map's)."""

ROBUSTNESS_METRICS = ("settle_grid_p95_s", "settle_grid_max_s")
"""Per-variant keys a ``--robustness`` run adds for every shaped variant: the settle into
1 mm on the measured TCP over the grid of plants with the design held fixed, its 95th
percentile and its largest [s] (null when more than 5 %, or any, of the plants never
settled)."""

COLUMNS_MEASURED_ON = (
    "settle: 1 mm on the measured (tracker) TCP, nominal plant; true: 1 mm on the true TCP; "
    "0.1 true: 0.1 mm on the true TCP; trials: measured trial moves the design used"
)
"""What each settle column of the table is measured on (the table's header says it)."""
GRID_COLUMNS_MEASURED_ON = (
    "; grid p95 / grid max: 1 mm on the measured TCP, 95th percentile / largest over the "
    "grid of plants, design held fixed"
)
"""What the --robustness columns are measured on."""


def columns_measured_on(grid: dict | None) -> str:
    """The table's header line: what each column is measured on (with the grid's, if any)."""
    if grid is None:
        return COLUMNS_MEASURED_ON
    g = grid["grid"]
    return (COLUMNS_MEASURED_ON + GRID_COLUMNS_MEASURED_ON
            + f" (frequency x{'/'.join(f'{x:g}' for x in g['frequency_factors'])}, "
            f"damping x{'/'.join(f'{x:g}' for x in g['damping_factors'])})")  # fmt: skip


def settle_p95(values: Iterable[float | None]) -> float | None:
    """95th percentile of settle times [s] (numpy's "higher": a sample, never an
    interpolation); a value None or NaN (never settled, or the point failed) counts as
    infinite, so the result is None when more than 5 % never settled."""
    import numpy as np

    x = np.array([np.inf if v is None else float(v) for v in values], dtype=float)
    if x.size == 0:
        return None
    x = np.where(np.isnan(x), np.inf, x)
    p = float(np.percentile(x, 95, method="higher"))
    return p if np.isfinite(p) else None


def grid_settle_stats(values: Iterable[float | None]) -> dict[str, float | None]:
    """``settle_grid_p95_s`` and ``settle_grid_max_s`` of a variant's settles over the grid
    (None where it never settled)."""
    p95 = settle_p95(values)
    vals = [None if v is None or v != v else float(v) for v in values]
    worst = None if not vals or any(v is None for v in vals) else max(vals)  # type: ignore[type-var]
    return {"settle_grid_p95_s": p95, "settle_grid_max_s": worst}


def fastest_within_limits(variants: dict, key: str = "settle_s") -> str | None:
    """The variant that settles first (``key``) among those that hold every limit (a
    failed run holds none)."""
    ok = [
        (m[key], n)
        for n, m in variants.items()
        if m.get("limits_ok") and not m.get("failed") and m.get(key) is not None
    ]
    return min(ok)[1] if ok else None


def cost_of(setup: Setup, names: Sequence[str], runs: dict[str, Any]) -> dict[str, Any]:
    """What each variant's run cost: CPU time [s] of its co-simulation and metrics (in the
    process that ran it) and its real-time factor, simulated over CPU time; the plant's
    step ("C" or "python", for the Python robot)."""
    sim = setup.n_steps * setup.h
    cpu = {n: runs[n].cpu_s for n in names if getattr(runs[n], "cpu_s", None)}
    plant = setup.plant
    step = None
    if hasattr(plant, "compiled"):
        step = "C" if plant.compiled else "python"
    return {
        "simulated_s": sim,
        "cpu_s": cpu,
        "real_time_factor": {n: sim / c for n, c in cpu.items()},
        "plant_step": step,
    }


def summary_of(
    sc: Scenario,
    setup: Setup,
    names: Sequence[str],
    runs: dict[str, Any],
    programs: dict[str, Any],
    run_dir: str | None,
    grid: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The run summary: "variants" (name -> metrics), "rigid_bound_s", details; with the
    robustness ``grid`` (cosim.runner.robustness_grid) its section and the fastest by grid
    p95."""
    from cosim.experiment.metrics import FINE_TOL_M, SETTLE_TOL_M, rigid_floor
    from cosim.experiment.variants import joint_map_of

    # the floor of each settle: the rigid robot's time-optimal move at every hard limit
    # (path speed, the TCP's acceleration vector on arcs too, joint speed, acceleration and
    # torque) along the path, into the band
    floor = rigid_floor(setup.path, setup.limits, joint_map=joint_map_of(setup, setup.path),
                        inverse_dynamics=setup.inverse_dynamics)  # fmt: skip
    variants = {n: runs[n].metrics for n in names}
    keys = ["settle_s", "settle_true_s", "settle_01mm_true_s"]
    if grid is not None:
        keys.append("settle_grid_p95_s")
    trials = setup.cache.trials
    return {
        "variants": variants,
        "rigid_bound_s": floor["move_end_s"],
        "rigid_band_s": floor["band_s"][SETTLE_TOL_M],
        "rigid_band_01mm_s": floor["band_s"][FINE_TOL_M],
        "fastest": {key: fastest_within_limits(variants, key) for key in keys},
        "columns": columns_measured_on(grid),
        "run_dir": run_dir,
        "mcap": None,
        "scenario": sc.to_dict(),
        "shapers": {n: runs[n].shaper for n in names if runs[n].shaper},
        "identification": None
        if setup.identified is None
        else {k: v for k, v in setup.identified.items() if k != "shaper_obj"},
        "designs": {
            k: {kk: vv for kk, vv in d.items() if kk not in ("obj", "shaper_obj")}
            for k, d in setup.cache.designs.items()
        },
        "trials": {
            "scored_seed": setup.settings.tracker.seed,
            "moves": [] if trials is None else trials.summary(),
        },
        "robustness": grid,
        "orders": {n: runs[n].order for n in names},
        "unshaped_T_s": setup.profile.duration,
        "timing": {n: runs[n].wall_s for n in names},
        "cost": cost_of(setup, names, runs),
        "limits": {
            "hard": setup.limits.to_dict(),
            "variants": {n: runs[n].limits for n in names},
        },
        "program": {
            n: {k: v for k, v in r.items() if k in PROGRAM_KEYS}
            for n, r in sorted(programs.items(), key=lambda kv: _order(setup, kv[0]))
        },
    }


def _order(setup: Setup, name: str) -> int:
    names = setup.settings.program.variants
    return names.index(name) if name in names else len(names)


def _fmt(x, spec: str) -> str:
    width = int(spec.split(".")[0])
    return f"{'-':>{width}}" if x is None else format(x, spec)


# the variant rows: (header, unit, width, metric key, format); "grid" columns only with
# --robustness. Overshoot (measured TCP) is split on the true TCP into past the target
# and rebound.
_COLUMNS = (
    ("move end", "[s]", 9, "move_end_s", "9.3f"),
    ("settle", "[s]", 8, "settle_s", "8.3f"),
    ("grid p95", "[s]", 9, "settle_grid_p95_s", "9.3f"),
    ("grid max", "[s]", 9, "settle_grid_max_s", "9.3f"),
    ("true", "[s]", 8, "settle_true_s", "8.3f"),
    ("0.1 true", "[s]", 8, "settle_01mm_true_s", "8.3f"),
    ("overshoot", "[mm]", 10, "overshoot_mm", "10.2f"),
    ("z", "[mm]", 7, "overshoot_z_mm", "7.2f"),
    ("y", "[mm]", 7, "overshoot_y_mm", "7.2f"),
    ("past", "[mm]", 7, "overshoot_past_mm", "7.2f"),
    ("rebound", "[mm]", 8, "rebound_mm", "8.2f"),
    ("residual", "[mm]", 9, "residual_mm", "9.2f"),
    ("path dev", "[m]", 10, "path_deviation_m", "10.2e"),
    ("trials", "", 6, "trial_moves", "6d"),
    ("limits", "", 12, "limits", "s"),
)


def _variant_rows(summary: dict) -> list[str]:
    grid = summary.get("robustness") is not None
    cols = [c for c in _COLUMNS if grid or not c[3].startswith("settle_grid")]
    nw = max([15, *(len(n) for n in summary["variants"])])
    lines = [
        f"{'variant':<{nw}} " + " ".join(f"{c[0]:>{c[2]}}" for c in cols),
        f"{'':<{nw}} " + " ".join(f"{c[1]:>{c[2]}}" for c in cols),
    ]
    for n, m in summary["variants"].items():
        cells = []
        for _head, _unit, width, key, spec in cols:
            v = m.get(key)
            if v is None or spec == "s":
                cells.append(f"{'-' if v is None else v:>{width}}")
            else:
                cells.append(format(int(v) if spec.endswith("d") else v, spec))
        lines.append(f"{n:<{nw}} " + " ".join(cells))
    return lines


def _design_lines(summary: dict) -> list[str]:
    """One line a settle design: its band, its impulses, its prediction and trials."""
    lines = []
    designs = summary.get("designs") or {}
    for key, name, band_key in (
        ("settle", "settle_optimal", "settle_true_s"),
        ("settle_fine", "settle_optimal_fine", "settle_01mm_true_s"),
        ("settle_robust", "settle_robust", "settle_s"),
    ):
        d = designs.get(key)
        if not d or name not in summary["variants"]:
            continue
        m = summary["variants"][name]
        got = m.get(band_key)
        trial = d.get("trial_settle_s")
        where = "measured TCP" if band_key == "settle_s" else "true TCP"
        lines.append(
            f"{name}: designed for {d['band_m'] * 1e3:g} mm from {d.get('trial_moves', '?')} "
            f"trial move(s), {d['impulses']} impulses over {d['duration']:.3f} s (last "
            f"{100 * d['last_amplitude']:.1f} %); predicted {d['predicted_settle_s']:.3f} s"
            + ("" if d.get("predicted_set_settle_s") is None
               else f" ({d['predicted_set_settle_s']:.3f} s over the uncertainty set)")
            + ("" if trial is None else f", trial {trial:.3f} s")
            + (", never settled" if got is None else f", settled at {got:.3f} s ({where})")
            + ("" if m.get("move_end_s") is None or got is None
               else f", command ends {m['move_end_s'] - got:+.3f} s after")
        )  # fmt: skip
    return lines


def _fastest_lines(summary: dict) -> list[str]:
    lines = []
    fast = summary.get("fastest") or {}
    v = summary["variants"]
    for key, what, margin_key in (
        ("settle_s", "1 mm (measured, nominal plant)", "band_margin_mm"),
        ("settle_true_s", "1 mm (true TCP)", "band_margin_mm"),
        ("settle_01mm_true_s", "0.1 mm (true TCP)", "band_margin_01mm_mm"),
        ("settle_grid_p95_s", "1 mm by grid p95 (measured, design held fixed)", None),
    ):
        n = fast.get(key)
        if n is not None:
            m = v[n]
            margin = None if margin_key is None else m.get(margin_key)
            # the margin: how far the true TCP stays inside the band's edge once settled
            extra = "" if margin is None else f", true TCP {margin:.3f} mm inside the band's edge"
            if key == "settle_grid_p95_s":
                extra = f" (nominal {_fmt(m.get('settle_s'), '5.3f')} s)"
            elif "settle_grid_p95_s" in m:
                extra += f" (grid p95 {_fmt(m.get('settle_grid_p95_s'), '5.3f')} s)"
            lines.append(f"fastest within every limit to {what}: {n} at {m[key]:.3f} s{extra}")
    return lines


def format_table(summary: dict) -> list[str]:
    """The printed table of ``zts run``: one line per variant, then designs and programs."""
    given = summary["scenario"]  # the summary's copy of the scenario's values
    lines = [f"{given['scenario']['name']}: rigid-robot bound {summary['rigid_bound_s']:.3f} s"]
    hard = (summary.get("limits") or {}).get("hard")
    if hard:
        lines.append(
            f"hard limits: path {hard['path_speed']:g} m/s, {hard['path_acc']:g} m/s^2; "
            "joint speed, acceleration and rigid-body torque of the robot file"
            + ("" if given["limits"]["joint_speed"] == "robot" else " (overridden)")
        )
        lines.append(
            "limits: checked on the joint setpoints sent (with CAN also on what the drives "
            "latched), differences at the step; TCP speed and acceleration vector (normal "
            "part included) from their forward kinematics"
        )
    grid = summary.get("robustness")
    lines.append(f"columns: {columns_measured_on(grid)}")
    lines += _variant_rows(summary)
    for n, m in summary["variants"].items():
        if m.get("failed"):
            lines.append(f"{n}: FAILED, no move to measure: {m['failed']}")
    for n, m in summary["variants"].items():
        if m.get("t_acc_s") is not None and not m.get("failed"):
            how = "auto, within the hard limits" if m.get("t_acc_auto") else "fixed"
            cost = (
                "zero delay" if m["delay_s"] == 0.0 else f"delay {m['delay_s']:.3f} s left"
            )
            held = "" if m.get("limits_ok", True) else f", over the hard limits ({m['limits']})"
            lines.append(f"{n}: t_acc = {m['t_acc_s']:.3f} s ({how}): {cost}{held}")
    ident = summary.get("identification")
    if ident and ident.get("band_hz"):
        lo, hi = ident["band_hz"]
        joints = ", ".join(str(j) for j in ident["kept"])
        lines.append(f"ztd_identified: shaper designed for {lo:.2f}-{hi:.2f} Hz (joints {joints})")
    elif ident and ident.get("fallback"):
        lines.append(f"ztd_identified: {ident['fallback']}")
    for name, pr in summary.get("program", {}).items():
        settles = []
        for k, mv in enumerate(pr["moves"]):
            st = mv["settle_s"]
            settles.append(
                f"{k + 1}: " + ("-" if st is None else f"{st - mv['move_end_s']:+.3f} s")
            )
        lines.append(
            f"program {name:<15} ends {pr['program_end_s']:.3f} s; settle after each move "
            + ", ".join(settles)
            + f"; limits {pr.get('limits', '-')}"
        )
    lines += _design_lines(summary)
    trials = (summary.get("trials") or {}).get("moves") or []
    if trials:
        seeds = ", ".join(str(m["seed"]) for m in trials)
        lines.append(
            f"trial moves: {len(trials)}, tracker seeds {seeds} (the scored runs' seed "
            f"{summary['trials']['scored_seed']} is none of them)"
        )
    if grid is not None:
        lines.append(
            f"robustness: {len(grid['settle_s'])} shaped variants on {len(grid['points'])} "
            f"plants in {grid['wall_s']:.1f} s, {len(grid['failed'])} points failed"
        )
    spent = summary.get("cost") or {}
    if spent.get("real_time_factor"):
        rtf = ", ".join(f"{n} {x:.0f}x" for n, x in spent["real_time_factor"].items())
        step = f", plant step in {spent['plant_step']}" if spent.get("plant_step") else ""
        lines.append(f"real-time factor (simulated over CPU time{step}): {rtf}")
    if "rigid_band_s" in summary:
        lines.append(
            f"rigid robot at the hard limits: within 1 mm from {summary['rigid_band_s']:.3f} s, "
            f"0.1 mm from {summary['rigid_band_01mm_s']:.3f} s (the floor)"
        )
    lines += _fastest_lines(summary)
    lines.append(f"run folder: {summary['run_dir']}")
    return lines
