"""summary.png: the one figure that answers "which variant, how fast, within the limits?".

One row a variant (the variant registry's order): its settle time into 1 mm on the
measured TCP (filled bar) and on the true TCP (outlined bar); where ``--robustness`` ran,
the p95 over the grid of plants beside it (a diamond, the shaper held fixed); the rigid
robot's time into the same band at the same hard limits as a vertical line (the floor no
variant can beat); the limits verdict at the right of each row ("ok" or the limit and how
far over). A variant over a hard limit is drawn hatched and grey: it is not a candidate.
A variant that never settled has an arrow at the right edge. The title names the fastest
within every limit and its margin over the floor.

It reads only the run summary (summary.json's dict): the metrics of each variant
(``settle_s``, ``settle_true_s``, ``limits_ok``, ``limits``), ``rigid_band_s``, ``fastest``
and, where present, the grid's p95 (``robustness`` -> variant -> ``p95_settle_s`` /
``p95_settle_true_s``, or the same keys prefixed ``grid_`` in the variant's metrics).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

from cosim.experiment.variants import VARIANTS
from cosim.output.figures import pyplot

__all__ = ["write_summary_figure", "SUMMARY_FIGURE", "grid_p95"]

SUMMARY_FIGURE = "summary.png"


def grid_p95(summary: Mapping[str, Any], name: str, key: str) -> float | None:
    """The p95 over the robustness grid of ``key`` for variant ``name``, or None."""
    rob = summary.get("robustness")
    if isinstance(rob, Mapping):
        entry = rob.get(name)
        if isinstance(entry, Mapping) and isinstance(entry.get(f"p95_{key}"), int | float):
            return float(entry[f"p95_{key}"])
    m = summary.get("variants", {}).get(name, {})
    v = m.get(f"grid_p95_{key}")
    return float(v) if isinstance(v, int | float) else None


def _order(names: list[str]) -> list[str]:
    return [n for n in VARIANTS if n in names] + [n for n in names if n not in VARIANTS]


def summary_figure(plt: Any, summary: Mapping[str, Any]) -> Any:
    """The figure of :func:`write_summary_figure` (a matplotlib Figure)."""
    variants = summary["variants"]
    names = _order(list(variants))[::-1]  # top row first
    floor = summary.get("rigid_band_s")
    settles = [
        v
        for n in names
        for v in (variants[n].get("settle_s"), variants[n].get("settle_true_s"),
                  grid_p95(summary, n, "settle_s"), grid_p95(summary, n, "settle_true_s"))
        if v is not None
    ]  # fmt: skip
    right = max([*settles, floor or 0.0, 1.0]) * 1.12
    fig, ax = plt.subplots(figsize=(8.5, 1.2 + 0.42 * len(names)))
    h = 0.36
    for y, n in enumerate(names):
        m = variants[n]
        ok = bool(m.get("limits_ok", True))
        style = VARIANTS[n].style if n in VARIANTS else {}
        color = style.get("color", "C0") if ok else "0.6"
        for dy, key, fill in ((h / 2, "settle_s", True), (-h / 2, "settle_true_s", False)):
            v = m.get(key)
            if v is None:  # never settled within the record
                ax.annotate("", xy=(right, y + dy), xytext=(right * 0.9, y + dy),
                            arrowprops={"arrowstyle": "->", "color": color})  # fmt: skip
                continue
            ax.barh(y + dy, v, height=h, color=color if fill else "none", edgecolor=color,
                    hatch=None if ok else "//", lw=1.2)  # fmt: skip
            ax.text(v, y + dy, f" {v:.3f}", va="center", fontsize=7)
            p95 = grid_p95(summary, n, key)
            if p95 is not None:
                ax.plot([p95], [y + dy], marker="D", ms=5, color="k", ls="none")
        verdict = m.get("limits", "ok" if ok else "over")
        ax.text(right * 1.01, y, str(verdict), va="center", fontsize=8,
                color="k" if ok else "C3", clip_on=False)  # fmt: skip
    if floor is not None:
        ax.axvline(floor, color="k", lw=1.0, ls="--")
        ax.text(floor, len(names) - 0.4, f" rigid floor {floor:.3f} s", fontsize=8, va="bottom")
    ax.set_yticks(range(len(names)), names)
    ax.set_ylim(-0.7, len(names) - 0.1)
    ax.set_xlim(0, right)
    ax.set_xlabel("settle time into 1 mm [s] (filled: measured TCP, outlined: true TCP"
                  + (", diamond: p95 over the plant grid)" if _any_p95(summary) else ")"))
    fastest = (summary.get("fastest") or {}).get("settle_s")
    if fastest is not None and variants[fastest].get("settle_s") is not None:
        t = variants[fastest]["settle_s"]
        gap = "" if floor is None else f", {1e3 * (t - floor):.0f} ms above the rigid floor"
        title = f"fastest within every hard limit: {fastest} at {t:.3f} s{gap}"
    else:
        title = "no variant settles into 1 mm within every hard limit"
    ax.set_title(title, fontsize=10)
    ax.grid(True, axis="x", alpha=0.3)
    return fig


def _any_p95(summary: Mapping[str, Any]) -> bool:
    return any(
        grid_p95(summary, n, k) is not None
        for n in summary["variants"]
        for k in ("settle_s", "settle_true_s")
    )


def write_summary_figure(out_dir: str | os.PathLike, summary: Mapping[str, Any]) -> str:
    """Write summary.png into ``out_dir``; returns its file name."""
    plt = pyplot()
    fig = summary_figure(plt, summary)
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, SUMMARY_FIGURE), dpi=110)
    plt.close(fig)
    return SUMMARY_FIGURE
