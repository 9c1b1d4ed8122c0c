"""Figures of ``zts shape --plot``: commanded TCP paths (paper Fig. 1), arc velocity (Fig. 3)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from cosim.output.figures import pyplot

if TYPE_CHECKING:
    from zts_fmu.blocks.path_shaping import Variant
    from zts_fmu.motion.paths import Path
    from zts_fmu.motion.profiles import Profile

__all__ = ["shape_figures"]


def shape_figures(
    png: str,
    fig3: str,
    path: Path,
    variants: Mapping[str, Variant],
    profile: Profile,
    arcs: Mapping[str, Any],
) -> None:
    """Fig. 1 (the commanded TCP paths, deviations magnified) into ``png`` and Fig. 3 (arc
    velocity of every arc-length command) into ``fig3``."""
    plt = pyplot()
    import numpy as np

    from cosim.experiment.variants import VARIANTS, ZtdVariant

    # Fig. 1: the commanded TCP paths, in the plane that holds most of the move.
    P = variants["unshaped"].positions
    centre = P.mean(axis=0)
    _, _, vt = np.linalg.svd(P - centre, full_matrices=False)
    e1, e2 = vt[0], vt[1]
    if abs(np.dot(P[-1] - P[0], e1)) < 1e-12:
        e1, e2 = e2, e1
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.8))
    s_dense = np.linspace(0.0, 1.0, 2001)
    G = path.positions(s_dense) - centre
    # Deviations are sub-millimetre on a metre-long move: draw them magnified across the path.
    gain = 100.0
    for name, v in variants.items():
        d, s_near = path.project(v.positions)
        base = path.positions(s_near)
        off = (v.positions - base) * gain + base - centre
        style = VARIANTS[name].style
        ax.plot(off @ e1, off @ e2, label=f"{name}: {v.deviation.position * 1e3:.3g} mm", **style)
        ax2.semilogy(v.t, np.maximum(d, 1e-13), label=name, **style)
    ax.plot(G @ e1, G @ e2, color="0.6", lw=4, alpha=0.4, zorder=0, label="geometric path")
    ax.set_xlabel("along the move [m]")
    # the axis holds the path in metres plus its deviation drawn 100 times larger: say so
    ax.set_ylabel(f"across [m], deviation from the path x{gain:g}")
    ax.set_title(f"Fig. 1: commanded TCP paths (deviation x{gain:g})")
    ax.axis("equal")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("distance from the path [m]")
    ax2.set_title("path deviation of each command")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(png, format="png", dpi=110)
    plt.close(fig)

    # Fig. 3: arc velocity against time, every arc-length command of the registry; each
    # compressed one (k < 1) with the compressed profile it shapes
    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    T = profile.duration
    for name, r in arcs.items():
        if r is None:  # the planned profile itself
            t = np.linspace(0.0, T, 2001)
            ax.plot(t, profile.evaluate(t)[1], label=f"{name} (ends {T:.3f} s)",
                    **VARIANTS[name].style)  # fmt: skip
            continue
        if r.k < 1.0:
            tc = np.linspace(0.0, r.k * T, 2001)
            ax.plot(tc, profile.evaluate(tc / r.k)[1] / r.k, color=VARIANTS[name].style.get(
                "color", "0.6"), lw=0.8, ls=(0, (1, 2)), label=f"{name}: compressed, k = {r.k:.3f}")
        what = f", t_acc = {r.t_acc:.3g} s" if isinstance(VARIANTS[name], ZtdVariant) else ""
        ax.plot(r.t, r.sd, label=f"{name}{what} (ends {r.end_time:.3f} s)",
                **VARIANTS[name].style)  # fmt: skip
    ax.set_xlabel("time [s]")
    ax.set_ylabel("arc velocity ds/dt [1/s]")
    ax.set_title("Fig. 3: shape of arc velocity")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(fig3, format="png", dpi=110)
    plt.close(fig)
