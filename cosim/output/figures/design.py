"""Figure of a designed shaper: residual vibration over frequency, and over damping (Fig. 9)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from cosim.output.figures import pyplot

if TYPE_CHECKING:
    from zts_fmu.shaping.shaper import Shaper

__all__ = ["shaper_figure"]


def shaper_figure(shaper: Shaper, info: dict, path: str) -> None:
    """Residual vibration of ``shaper`` over the band's neighbourhood at three dampings
    (and the surface over a damping range), written to the PNG ``path``."""
    plt = pyplot()
    import numpy as np

    from zts_fmu.shaping.analysis import sensitivity_curve, sensitivity_surface

    lo, hi = info["band"]
    zlo, zhi = info["zeta_range"]
    f0 = info["freq"]
    f_lo, f_hi = max(0.0, 2 * lo - hi, 0.3 * f0), max(2 * hi - lo, 1.7 * f0)
    surface = zhi > zlo
    fig = plt.figure(figsize=(11 if surface else 6.5, 4.5))
    ax = fig.add_subplot(1, 2 if surface else 1, 1)
    for z in sorted({zlo, 0.5 * (zlo + zhi), zhi}):
        f, v = sensitivity_curve(shaper, f_lo, f_hi, z, num=800)
        ax.plot(f, 100 * v, label=f"zeta = {z:g}")
    ax.axvspan(lo, hi, color="0.9", zorder=0, label="band")
    if info["vtol"] is not None:
        ax.axhline(100 * info["vtol"], color="k", ls="--", lw=0.8, label="V0")
    ax.set_xlabel("natural frequency [Hz]")
    ax.set_ylabel("residual vibration V [%]")
    ax.set_title(f"{info['kind']}: duration {info['duration'] * 1e3:.1f} ms")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    if surface:
        f, z, v = sensitivity_surface(shaper, (f_lo, f_hi), (zlo, zhi), num_f=120, num_zeta=30)
        ax3 = fig.add_subplot(1, 2, 2, projection="3d")
        ff, zz = np.meshgrid(f, z)
        ax3.plot_surface(ff, zz, 100 * v, cmap="viridis", linewidth=0)
        ax3.set_xlabel("frequency [Hz]")
        ax3.set_ylabel("damping ratio")
        ax3.set_zlabel("V [%]")
        ax3.set_title("sensitivity surface (paper Fig. 9)")
    fig.tight_layout()
    fig.savefig(path, format="png", dpi=110)
    plt.close(fig)
