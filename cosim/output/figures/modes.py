"""Figure of a mode map: each joint's frequency over the workspace box (``zts modes show
--plot``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from cosim.output.figures import pyplot

if TYPE_CHECKING:
    from zts_fmu.modes.mode_map import ModeMap

__all__ = ["plot_map"]


def plot_map(mm: ModeMap, path: str) -> None:
    """f per joint over the box: one panel per joint with modes and z level (x-y plane)."""
    plt = pyplot()
    import numpy as np

    found = np.isfinite(mm.freq_hz).mean(axis=0)
    joints = [j for j in range(mm.n_joints) if found[j] >= 0.5]
    sparse = [j + 1 for j in range(mm.n_joints) if 0 < found[j] < 0.5]
    # joints whose mode mirrors another's everywhere add nothing to the picture
    shown: list[int] = []
    for j in joints:
        if not any(np.allclose(mm.freq_hz[:, j], mm.freq_hz[:, k], equal_nan=True) for k in shown):
            shown.append(j)
    zs = np.unique(mm.positions[:, 2].round(9))
    fig, axes = plt.subplots(len(shown), len(zs), figsize=(3.4 * len(zs) + 1, 3.0 * len(shown)),
                             squeeze=False)  # fmt: skip
    finite = mm.freq_hz[:, shown][np.isfinite(mm.freq_hz[:, shown])]
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0, 1)
    for r, j in enumerate(shown):
        for c, z in enumerate(zs):
            ax = axes[r][c]
            sel = np.abs(mm.positions[:, 2] - z) < 1e-9
            pts = mm.positions[sel]
            f = mm.freq_hz[sel, j]
            if mm.grid is not None and mm.grid[0].size > 1 and mm.grid[1].size > 1:
                xs, ys = mm.grid[0], mm.grid[1]
                # the map's own interpolation on a fine x-y grid
                fx, fy = np.linspace(xs[0], xs[-1], 41), np.linspace(ys[0], ys[-1], 41)
                img = np.full((fy.size, fx.size), np.nan)
                for iy, yy in enumerate(fy):
                    for ix, xx in enumerate(fx):
                        try:
                            img[iy, ix] = mm.mode_at([xx, yy, z], j + 1)[0]
                        except ValueError:
                            pass
                im = ax.imshow(img, origin="lower", extent=(xs[0], xs[-1], ys[0], ys[-1]),
                               aspect="auto", vmin=vmin, vmax=vmax, cmap="viridis")  # fmt: skip
            else:
                im = ax.scatter(pts[:, 0], pts[:, 1], c=f, vmin=vmin, vmax=vmax, s=80)
            ax.plot(pts[:, 0], pts[:, 1], "k.", ms=4)
            for p_, fv in zip(pts, f, strict=True):
                if np.isfinite(fv):
                    dx = -22 if p_[0] > pts[:, 0].mean() else 3
                    ax.annotate(f"{fv:.2f}", p_[:2], fontsize=7, color="w",
                                xytext=(dx, 3), textcoords="offset points")  # fmt: skip
            ax.set_title(f"joint {j + 1}, z = {z:.2f} m", fontsize=9)
            ax.set_xlabel("x [m]")
            if c == 0:
                ax.set_ylabel("y [m]")
            fig.colorbar(im, ax=ax, label="f [Hz]")
    note = f"; joints {sparse} have a mode at < half the poses (not drawn)" if sparse else ""
    fig.suptitle(
        f"mode map ({mm.source}, {mm.positions.shape[0]} poses, {mm.interpolation}){note}",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)
