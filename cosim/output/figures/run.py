"""PNG figures of a run, after the seed paper's Fig. 1, 3, 10, 11 and 12 (matplotlib, Agg).

- fig01_paths.png: commanded TCP paths of the variants, drawn as the distance from the
  geometric path against the arc length (paper Fig. 1);
- fig03_arc_velocity.png: path speed [mm/s] (and dS/dt) of every arc-length command, each
  zero-time-delay one with its t_acc (paper Fig. 3: with headroom the shaped command ends
  earlier than the unshaped one);
- fig10_motion.png: motion command and measured TCP of every variant, y [mm] and z off its
  end value [mm] against time (paper Fig. 10);
- fig11_z.png: z error around the end of the move, each variant labelled with when z
  alone stays within 1 mm (paper Fig. 11);
- fig12_y.png: the same for y (paper Fig. 12);
- program.png: the spot-weld program, distance of the TCP to each move's target.

Every figure iterates the variant registry (cosim.experiment.variants.VARIANTS, in its order): a
variant that ran is drawn in each figure whose data it has, in its registry style; a new
variant is one registry entry. Lengths are in mm and times in s; a variant's label names
what the figure shows of it.
"""

from __future__ import annotations

import os
from collections.abc import Collection, Mapping, Sequence
from typing import Any

import numpy as np

from cosim.engine.traces import release_memory
from cosim.experiment.variants import VARIANTS
from cosim.output.figures import pyplot

__all__ = ["write_figures", "FIGURES", "ALL_FIGURES"]

FIGURES = (
    "fig01_paths.png",
    "fig03_arc_velocity.png",
    "fig10_motion.png",
    "fig11_z.png",
    "fig12_y.png",
)
ALL_FIGURES = (*FIGURES, "program.png", "summary.png")
"""Every figure file of a run folder: write_figures' (program.png when the scenario runs a
program) and summary.png (cosim.output.figures.summary)."""


def _style(name: str) -> dict:
    """The registry's line style of a variant (read at drawing time: a variant registered
    after import is drawn in its own style)."""
    v = VARIANTS.get(name)
    return dict(v.style) if v is not None else {}


def _in_registry_order(names: Any) -> list[str]:
    """``names`` (the variants that ran) in the registry's order."""
    have = list(names)
    return [n for n in VARIANTS if n in have] + [n for n in have if n not in VARIANTS]


def _end_window(runs: Sequence[Any], k: int, end: float) -> tuple[float, float, float]:
    """Time window [s] and half-height [mm] that show the settling of coordinate k.

    From 0.3 s before the earliest move end to 0.5 s after the latest settling (or the end
    of the record); the height covers the largest error after any move end, at least
    1.5 mm so the 1 mm band reads as a band.
    """
    t_first = min(r.metrics["move_end_s"] for r in runs)
    settle = [r.metrics.get("settle_s") for r in runs]
    t_end = min(float(r.t[-1]) for r in runs)
    t_last = t_end if any(s is None for s in settle) else max(s for s in settle) + 0.5
    lim = 1.5
    for r in runs:
        after = r.t >= r.metrics["move_end_s"]
        if after.any():
            lim = max(lim, float(np.max(np.abs(r.p_meas[after, k] - end))) * 1e3)
    return max(0.0, t_first - 0.3), min(t_end, max(t_last, t_first + 0.5)), lim


ENVELOPE_POINTS = 4000
"""Buckets a drawn line keeps at most (each its minimum and maximum, in time order): a
figure 7 inches wide at 110 dpi has 770 pixel columns, so a 600 s run's 600,000 samples
draw the same curve, and matplotlib holds 8,000 points instead of 600,000 per line."""


def _envelope(x: Any, y: Any, n: int = ENVELOPE_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) thinned to each of ``n`` buckets' minimum and maximum of y, in order; the
    first and last sample kept (short lines are returned as they are)."""
    x, y = np.asarray(x), np.asarray(y)
    m = y.shape[0]
    if m <= 2 * n:
        return x, y
    size = -(-m // n)
    pad = size * n - m
    yy = np.concatenate([y, np.full(pad, y[-1])]).reshape(n, size)
    base = np.arange(n) * size
    a, b = base + yy.argmin(axis=1), base + yy.argmax(axis=1)
    idx = np.minimum(np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1).ravel(), m - 1)
    idx = np.unique(np.concatenate([[0], idx, [m - 1]]))
    return x[idx], y[idx]


def _legend_below(ax: Any, title: str | None = None, ncol: int = 2) -> None:
    # below the axes, where it hides no curve
    ax.legend(
        fontsize=8,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.14),
        ncol=ncol,
        title=title,
        title_fontsize=8,
        frameon=False,
    )


def _mm(x_m: float) -> str:
    return "< 0.001 mm" if abs(x_m) < 1e-6 else f"{x_m * 1e3:.3g} mm"


def _variant_t_acc(setup: Any, name: str, run: Any) -> float | None:
    """The t_acc [s] a zero-time-delay variant ran with (None: not one, or not known).

    A run's metrics carry it (t_acc_s); else the registry's fixed t_acc, or the scenario's
    (a shaper designed at run time follows its duration, cosim.experiment.variants.ztd_t_acc).
    """
    given = run.metrics.get("t_acc_s")
    if given is not None:
        return float(given)
    from cosim.experiment.variants import ZtdVariant, ztd_t_acc

    v = VARIANTS.get(name)
    if not isinstance(v, ZtdVariant):
        return None
    if v.fixed_t_acc is not None:
        return float(v.fixed_t_acc)
    if setup.t_acc == "auto":
        return None  # found per run: a real run's metrics carry it (t_acc_s)
    if v.needs_design is not None:
        if not run.shaper:
            return None
        from types import SimpleNamespace

        return float(ztd_t_acc(setup, SimpleNamespace(duration=run.shaper["duration"])))
    return float(setup.t_acc)


def _axis_settle(run: Any, k: int, end: float) -> tuple[float | None, float]:
    """When coordinate k alone stays within 1 mm of its end value [s], and its peak error
    after the move end [mm] (the 3D settle time in the run table counts every axis)."""
    from cosim.experiment.metrics import settle_time

    t_end = run.metrics["move_end_s"]
    err = run.p_meas[:, k] - end
    after = run.t >= t_end - 1e-12
    peak = float(np.max(np.abs(err[after]))) * 1e3 if after.any() else float("nan")
    return settle_time(run.t, err[:, None], [0.0]), peak


def _path_project(path: Any, p: Any) -> tuple[np.ndarray, np.ndarray]:
    """``path.project`` of positions held in memory, as arrays."""
    o, s = path.project(np.asarray(p))
    return np.asarray(o), np.asarray(s)


def _projected(path: Any, trace: Any) -> tuple[np.ndarray, np.ndarray]:
    """``path.project`` of the trace's commanded TCP, read and projected block by block."""
    offs, near = [], []
    for _lo, _hi, cols in trace.blocks(["p_cmd"], rows=65536):
        o, s = path.project(cols["p_cmd"])
        offs.append(o)
        near.append(s)
    if not offs:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(offs), np.concatenate(near)


def _paths_figure(plt: Any, setup: Any, runs: Mapping[str, Any], names: list[str]) -> Any:
    """Fig. 1: the commanded paths, as the distance from the geometric path."""
    fig, ax = plt.subplots(figsize=(7.0, 4.0 + 0.2 * len(names)))
    for name in names:
        # distance from the geometric path against the arc length of the closest point,
        # projected a block of rows at a time (a 600 s run's whole (m, 3) temporaries were
        # the figures' largest)
        run = runs[name]
        if getattr(run, "trace", None) is None:  # a run made in memory: its p_cmd whole
            off, s_near = _path_project(setup.path, run.p_cmd)
        else:
            off, s_near = _projected(setup.path, run.trace)
        # the largest offset in the label: curves on the path lie on top of each other
        label = f"{name}: off the path by {_mm(off.max())} at most"
        x, y = _envelope(s_near * setup.path.length, off * 1e3)
        del off, s_near
        ax.plot(x, y, label=label, **_style(name))
    ax.set_xlabel("arc length along the path [m]")
    ax.set_ylabel("commanded TCP off the path [mm]")
    ax.set_title("Commanded TCP: distance from the geometric path (paper Fig. 1)")
    ax.grid(True, alpha=0.3)
    _legend_below(ax)
    return fig


def _arc_velocity_figure(
    plt: Any, setup: Any, runs: Mapping[str, Any], names: list[str]
) -> Any:
    """Fig. 3: path speed of the arc-length commands (dS/dt times the path length), and
    below it their path acceleration, each against the hard limit ([limits])."""
    arc = [n for n in names if runs[n].sd is not None]
    fig, (ax, ax_acc) = plt.subplots(
        2, 1, figsize=(7.0, 7.0 + 0.2 * len(arc)), sharex=True, height_ratios=(3, 2)
    )
    length = float(setup.path.length)
    for name in arc:
        r = runs[name]
        t_acc = _variant_t_acc(setup, name, r)
        label = name if t_acc is None else f"{name} (t_acc = {t_acc:.3g} s)"
        end = r.metrics["move_end_s"]
        shown = r.t <= setup.profile.duration + 0.5 + 1e-9  # the window drawn
        t_shown = r.t[shown]
        speed = r.sd[shown] * length
        ax.plot(*_envelope(t_shown, speed * 1e3), label=f"{label}, ends {end:.3f} s",
                **_style(name))  # fmt: skip
        if t_shown.size > 1:
            ax_acc.plot(*_envelope(t_shown, np.gradient(speed, t_shown)), **_style(name))
    v_hard, a_hard = setup.limits.path_speed, setup.limits.path_acc
    if v_hard is not None:
        ax.axhline(v_hard * 1e3, color="C3", lw=1.0, ls="--",
                   label=f"hard limit {v_hard:g} m/s")  # fmt: skip
    if a_hard is not None:
        for sign in (1, -1):
            ax_acc.axhline(sign * a_hard, color="C3", lw=1.0, ls="--")
        ax_acc.text(0.01, a_hard, f" hard limit +-{a_hard:g} m/s^2", color="C3", fontsize=8,
                    va="bottom", transform=ax_acc.get_yaxis_transform())  # fmt: skip
    T = setup.profile.duration
    ax.axvline(T, color="0.6", lw=0.8, ls=":", label=f"unshaped end T = {T:.3f} s")
    ax_acc.axvline(T, color="0.6", lw=0.8, ls=":")
    ax.set_xlim(0, T + 0.5)
    ax_acc.set_xlabel("time [s]")
    ax_acc.set_ylabel("path acceleration [m/s^2]")
    ax_acc.grid(True, alpha=0.3)
    ax.set_ylabel("commanded path speed [mm/s]")
    if length > 0:
        right = ax.secondary_yaxis(
            "right", functions=(lambda v: v / (length * 1e3), lambda s: s * length * 1e3)
        )
        right.set_ylabel("dS/dt [1/s]")
    # the paper's point where the run shows it; said plainly where the limits leave no room
    early = [n for n in arc if n != "unshaped" and runs[n].metrics["move_end_s"] < T - 1e-9]
    what = "zero delay ends before T" if early else "no variant ends before T (no headroom)"
    ax.set_title(f"Commanded path speed (paper Fig. 3): {what}")
    ax.grid(True, alpha=0.3)
    _legend_below(ax)
    return fig


def _motion_figure(
    plt: Any, runs: Mapping[str, Any], names: list[str], p_end: np.ndarray
) -> Any:
    """Fig. 10: command and measured motion, y in mm and z off its end value in mm (the
    z motion is a fraction of a millimetre on a 0.8 m height)."""
    fig, axes = plt.subplots(2, 1, figsize=(7.0, 5.5 + 0.2 * len(names)), sharex=True)
    cmd = runs.get("unshaped")
    rows = (
        (axes[0], 1, "y [mm]", 0.0),
        (axes[1], 2, f"z - {p_end[2] * 1e3:.0f} mm [mm]", p_end[2]),
    )
    for ax, k, ylabel, ref in rows:
        if cmd is not None:
            ax.plot(
                *_envelope(cmd.t, (cmd.p_cmd[:, k] - ref) * 1e3),
                color="k",
                lw=0.8,
                ls="--",
                label="unshaped: command",
            )
        for name in names:
            ax.plot(
                *_envelope(runs[name].t, (runs[name].p_meas[:, k] - ref) * 1e3),
                label=f"{name}: measured TCP",
                **_style(name),
            )
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    _legend_below(axes[1])
    axes[1].set_xlabel("time [s]")
    axes[0].set_title("TCP motion, command and measured (paper Fig. 10)")
    return fig


def _settle_label(run: Any, k: int, end: float) -> str:
    """When coordinate k alone settles within 1 mm, and its peak after the move end."""
    settle, peak = _axis_settle(run, k, end)
    if settle is None:
        when = "not within 1 mm in the record"
    elif settle <= run.t[0] + 1e-12:
        when = "within 1 mm throughout"
    else:
        when = f"within 1 mm from {settle:.3f} s"
    return f"{when}, peak {peak:.2f} mm"


def _end_error_figure(
    plt: Any, runs: Mapping[str, Any], names: list[str], k: int, lab: str, end: float
) -> Any:
    """Fig. 11 (z, k = 2) or 12 (y, k = 1): the error near the end, zoomed on the
    overshoot and the 1 mm band (the approach from far away, hundreds of mm in y, would
    flatten the residual vibration)."""
    fig, ax = plt.subplots(figsize=(7.0, 4.0 + 0.22 * (len(names) + 2)))
    t0, t1, lim = _end_window([runs[n] for n in names], k, end)
    clipped = 0.0
    for name in names:
        r = runs[name]
        sel = (r.t >= t0) & (r.t <= t1)
        err = (r.p_meas[sel, k] - end) * 1e3
        far = err[np.abs(err) > 1.3 * lim]
        if far.size:
            clipped = max(clipped, float(np.max(np.abs(far))))
        label = f"{name}: {_settle_label(r, k, end)}"
        ax.plot(*_envelope(r.t[sel], err), label=label, **_style(name))
    ax.axhspan(-1.0, 1.0, color="tab:green", alpha=0.12, label="within 1 mm")
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_xlim(t0, t1)
    ax.set_ylim(-1.3 * lim, 1.3 * lim)
    if clipped:
        ax.text(
            0.01,
            0.02,
            f"approach clipped (up to {clipped:.0f} mm away)",
            transform=ax.transAxes,
            fontsize=8,
            color="0.3",
        )
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{lab} - {lab}_end [mm]")
    ax.set_title(
        f"TCP {lab} error near the move end (paper Fig. {11 if k == 2 else 12}): "
        "residual vibration"
    )
    ax.grid(True, alpha=0.3)
    _legend_below(ax, title=f"{lab} alone (peak after the move end)", ncol=1)
    return fig


def _target_distance(pr: Mapping[str, Any], h: float) -> np.ndarray:
    """A program's distance to the target of the move under way [m], at every row."""
    t, p, cmd = pr["t"], pr["p_meas"], pr["p_cmd"]
    err = np.zeros(t.size)
    for k, mv in enumerate(pr["moves"]):
        lo = int(round(mv["move_start_s"] / h))
        hi = (
            int(round(pr["moves"][k + 1]["move_start_s"] / h))
            if k + 1 < len(pr["moves"])
            else t.size
        )
        err[lo:hi] = np.linalg.norm(p[lo:hi] - cmd[hi - 1], axis=1)
    return err


def _program_figure(plt: Any, setup: Any, programs: Mapping[str, Mapping[str, Any]]) -> Any:
    """The spot-weld program: distance to the move's target, move ends marked."""
    fig, ax = plt.subplots(figsize=(7.0, 4.0))
    for name in _in_registry_order(programs):
        pr = programs[name]
        err = _target_distance(pr, setup.h)
        ax.semilogy(pr["t"], np.maximum(err, 1e-5) * 1e3, label=name, **_style(name))
        for mv in pr["moves"]:
            ax.axvline(
                mv["move_end_s"],
                color=_style(name).get("color", "k"),
                lw=0.5,
                alpha=0.5,
            )
    ax.axhline(1.0, color="tab:green", lw=0.8, ls="--", label="1 mm")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("distance to the move's target [mm]")
    ax.set_title("Spot-weld program: moves with dwells (vertical lines: move ends)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def write_figures(
    out_dir: str | os.PathLike,
    setup: Any,
    runs: Mapping[str, Any],
    programs: Mapping[str, Mapping[str, Any]] | None = None,
    only: Collection[str] | None = None,
) -> list[str]:
    """Write the figures into out_dir; returns their file names (those drawn).

    Parameters
    ----------
    out_dir : the run folder (it exists)
    setup : the run's Setup (path, unshaped profile, t_acc, step)
    runs : variant name -> VariantRun (t, p_cmd, p_meas, sd, metrics, shaper)
    programs : program variant -> its result (t, p_meas, p_cmd, moves), or None
    only : names of ALL_FIGURES to draw (None: all), for drawing them in several processes
    """
    plt = pyplot()
    p_end = np.asarray(setup.path.positions([1.0])[0])
    written: list[str] = []
    wanted = set(ALL_FIGURES if only is None else only)

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        fig.savefig(os.path.join(out_dir, name), dpi=110)
        plt.close(fig)
        release_memory()  # a long run's figure frees tens of MB: give them back now
        written.append(name)

    names = _in_registry_order(runs)
    # one figure at a time, its lines (tens of MB on a long run) freed before the next
    if "fig01_paths.png" in wanted:
        save(_paths_figure(plt, setup, runs, names), "fig01_paths.png")
        release_memory()
    if "fig03_arc_velocity.png" in wanted:
        save(_arc_velocity_figure(plt, setup, runs, names), "fig03_arc_velocity.png")
        release_memory()
    if "fig10_motion.png" in wanted:
        save(_motion_figure(plt, runs, names, p_end), "fig10_motion.png")
        release_memory()
    if names:
        for fig_name, k, lab in (("fig11_z.png", 2, "z"), ("fig12_y.png", 1, "y")):
            if fig_name in wanted:
                save(_end_error_figure(plt, runs, names, k, lab, p_end[k]), fig_name)
    if programs and "program.png" in wanted:
        save(_program_figure(plt, setup, programs), "program.png")
    return written
