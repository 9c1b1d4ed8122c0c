"""Design every shaper kind for the paper's 4.5 Hz mode and compare them on the 3.6-5.4 Hz band.

Prints each shaper's duration, worst residual vibration on the band and I(5 %); then the
paper's SI shaper on a 12 ms controller step, with impulse times rounded and with the
project's split rule; then a shaper for two modes (a product). Run:

    python examples/design_shapers.py
"""

from __future__ import annotations

from zts_fmu.shaping.analysis import discretised_worst_residual, insensitivity, worst_residual
from zts_fmu.shaping.design import KINDS, design, zvd

FREQ, ZETA, BAND = 4.5, 0.05, (3.6, 5.4)  # paper IV-B

print(f"{'kind':6s} {'n':>2s} {'duration [s]':>12s} {'periods':>8s} {'worst V':>8s} {'I(5%)':>7s}")
period = 1.0 / (FREQ * (1 - ZETA**2) ** 0.5)
for kind in KINDS:
    d = design(kind, freq=FREQ, zeta=ZETA, band=BAND)
    s = d.shaper
    width = insensitivity(s, 0.05, FREQ, ZETA)
    print(
        f"{kind:6s} {s.n:2d} {s.duration:12.4f} {s.duration / period:8.3f} "
        f"{100 * d.worst_residual:7.1f}% {width:7.3f}"
    )

si = design("si").shaper  # the paper's case is the default
for rule in ("round", "split"):
    v = discretised_worst_residual(si, 0.012, BAND, ZETA, rule=rule)
    print(f"paper SI on a 12 ms step, times {rule:5s}: worst V {100 * v:.1f} %")

two_modes = si * zvd(11.0, 0.03)  # a second mode at 11 Hz
print(
    f"SI x ZVD(11 Hz): {two_modes.n} impulses, {two_modes.duration:.4f} s, "
    f"worst V {100 * worst_residual(two_modes, BAND, ZETA):.1f} % near 4.5 Hz, "
    f"{100 * worst_residual(two_modes, (10.0, 12.0), 0.03):.1f} % near 11 Hz"
)
