"""Figure of a sweep: one metric over the first two varied keys (a line over one key)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol

import numpy as np

from cosim.output.figures import pyplot

if TYPE_CHECKING:
    import os


class SweepAxis(Protocol):
    """One varied key of a sweep and its values (cosim.sweep.SweepAxis)."""

    @property
    def key(self) -> str: ...
    @property
    def values(self) -> Sequence[float]: ...

__all__ = ["heatmap"]


def _edges(values: Sequence[float]) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def heatmap(
    path: str | os.PathLike, axes: Sequence[SweepAxis], vals: np.ndarray, metric: str, title: str
) -> None:
    """A PNG of ``vals`` (one per sweep point, grid order) over the first two axes; failed
    points (nan) are grey."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=100)
    if len(axes) >= 2:
        a0, a1 = axes[0], axes[1]
        grid = vals.reshape([len(a.values) for a in axes])
        grid = grid.reshape(len(a0.values), len(a1.values), -1)[:, :, 0]
        ax.set_facecolor("0.75")  # failed points show the background
        mesh = ax.pcolormesh(
            _edges(a1.values), _edges(a0.values), np.ma.masked_invalid(grid), shading="flat"
        )
        fig.colorbar(mesh, ax=ax, label=metric)
        ax.set_xlabel(a1.key)
        ax.set_ylabel(a0.key)
    else:
        a0 = axes[0]
        ax.plot(a0.values, vals, "o-")
        ax.set_xlabel(a0.key)
        ax.set_ylabel(metric)
        ax.grid(True, alpha=0.3)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
