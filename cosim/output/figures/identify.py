"""Figure of ``zts identify --plot``: free-vibration fits (paper Fig. 7), frequencies (Fig. 8)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from cosim.output.figures import pyplot

if TYPE_CHECKING:
    from zts_fmu.modes.identification import IdentificationResult

__all__ = ["identification_figure"]


def identification_figure(
    path: str,
    figure7: Sequence[tuple[Sequence[int], IdentificationResult]],
    per_pose: Sequence[Sequence[Any]],
    title: str,
) -> None:
    """Fig. 7 (each joint's free-vibration fit, at most six panels) and Fig. 8 (the
    frequencies found per joint and pose) into the PNG ``path``."""
    plt = pyplot()
    import numpy as np

    fig = plt.figure(figsize=(12, 8), constrained_layout=True)
    grid = fig.add_gridspec(3, 3)
    panels = [(res, k, tr_joint) for tr, res in figure7 for k, tr_joint in enumerate(tr)]
    for idx, (res, k, joint) in enumerate(panels[:6]):
        ax = fig.add_subplot(grid[idx // 3, idx % 3])
        ax.plot(res.t, res.qd[:, k], lw=0.8, label="estimated (eq. 13)")
        fit = res.fitted(k + 1)
        m = res.modes[k]
        if fit is not None:
            ax.plot(res.t, fit, lw=1.2, label=f"fit: {m.freq_hz:.2f} Hz, zeta {m.zeta:.3f}")
        else:
            ax.set_title(f"joint {joint}: no mode found", fontsize=9)
        if fit is not None:
            ax.set_title(f"joint {joint}", fontsize=9)
        ax.set_xlabel("time after move [s]")
        ax.set_ylabel("joint speed [rad/s]")
        ax.legend(fontsize=7)
    ax = fig.add_subplot(grid[2, :])
    freqs = [m.freq_hz for modes in per_pose for m in modes if m.found]
    means = [
        np.mean([m.freq_hz for m in modes if m.found])
        for modes in per_pose
        if any(m.found for m in modes)
    ]
    if freqs:
        bins = np.linspace(min(freqs) * 0.95, max(freqs) * 1.05, 25).tolist()
        ax.hist(freqs, bins=bins, alpha=0.5, label="per joint and pose")
        ax.hist(means, bins=bins, alpha=0.8, label="mean over joints, per pose (Fig. 8)")
        ax.legend(fontsize=8)
    ax.set_xlabel("natural frequency [Hz]")
    ax.set_ylabel("count")
    fig.suptitle(title)
    fig.savefig(path, format="png", dpi=110)
    plt.close(fig)
