"""Shapers designed at run time from a measured move: identification, then design.

:func:`identified_design` is the design behind the ``ztd_identified`` variant: the modes
identification (paper IV-A) finds on the unshaped run, and an SI shaper over their band.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

from zts_fmu.errors import ZtsError

if TYPE_CHECKING:
    import numpy as np

    from cosim.experiment.resolved import Setup
    from cosim.experiment.settings import TrackerSettings
    from cosim.experiment.wiring import VariantRun
    from zts_fmu.modes.identification import IdentificationResult
    from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "identified_design",
    "FIT_LEAD_S",
    "FIT_WINDOW_S",
    "FIT_END_MARGIN_S",
    "KEEP_AMPLITUDE_RATIO",
    "BAND_WIDEN",
    "MAX_DESIGN_ZETA",
    "DESIGN_VTOL",
    "WIDE_BAND_RATIO",
]

FIT_LEAD_S = 0.1  # trace handed over from this long before the move end [s]
FIT_WINDOW_S = 2.5  # longest free-vibration window fitted [s]
FIT_END_MARGIN_S = 0.05  # the window stops this long before the record ends [s]
KEEP_AMPLITUDE_RATIO = 0.2  # modes kept: vibration amplitude >= this x the largest
BAND_WIDEN = 0.1  # the design band: the kept modes' frequencies widened by 10 % each side
MAX_DESIGN_ZETA = 0.3  # damping the design assumes at most (a fit above it is not trusted)
DESIGN_VTOL = 0.15  # residual vibration allowed over the band (paper eq. 9, IV-B: 15 %)
WIDE_BAND_RATIO = 1.6  # f_hi / f_lo from which the SI design gets a fourth impulse


def identified_design(setup: Setup, unshaped: VariantRun) -> dict[str, Any]:
    """Identify the plant's modes from the unshaped run (paper IV-A) and design a shaper.

    The unshaped run's tracker trace after the move end is fitted joint by joint (joint
    velocities through the Jacobian, paper eq. 13; FFT then least squares, eq. 14-16). The
    modes found with a vibration amplitude of at least KEEP_AMPLITUDE_RATIO of the largest
    are kept; an SI shaper (paper eq. 9, DESIGN_VTOL on the band) is designed over their
    frequency band widened by BAND_WIDEN each side, at their smallest damping. With no
    mode found, the scenario's shaper is kept and the summary says so.
    """
    from cosim.experiment.variants import VARIANTS, ZtdVariant
    from zts_fmu.shaping.design import design

    info: dict = {"modes": [], "kept": [], "band_hz": None, "shaper": None, "fallback": ""}
    try:
        ident = identify(setup, unshaped)
    except ZtsError as exc:
        info["fallback"] = f"identification failed: {exc}"
        return {**info, "shaper_obj": setup.shaper}
    info["modes"] = [mo.as_json() for mo in ident.modes]
    found = [mo for mo in ident.modes if mo.found]
    if not found:
        info["fallback"] = "no mode found: the scenario's shaper is used"
        return {**info, "shaper_obj": setup.shaper}
    amp = max(mo.amplitude for mo in found)
    kept = [mo for mo in found if mo.amplitude >= KEEP_AMPLITUDE_RATIO * amp]
    freqs = [float(mo.freq_hz) for mo in kept if mo.freq_hz is not None]  # a found mode has both
    zetas = [float(mo.zeta) for mo in kept if mo.zeta is not None]
    f_lo = min(freqs) * (1.0 - BAND_WIDEN)
    f_hi = max(freqs) * (1.0 + BAND_WIDEN)
    zeta = max(0.0, min(min(zetas), MAX_DESIGN_ZETA))
    d = design(
        "si",
        band=(f_lo, f_hi),
        zeta=zeta,
        vtol=DESIGN_VTOL,
        impulses=3 if f_hi / f_lo < WIDE_BAND_RATIO else 4,
    )
    info.update(
        t_acc_s=cast(ZtdVariant, VARIANTS["ztd_identified"]).t_acc(setup, d.shaper).t_acc,
        kept=[mo.joint for mo in kept],
        band_hz=[f_lo, f_hi],
        zeta=zeta,
        worst_residual=d.worst_residual,
        shaper=d.shaper.to_dict(),
    )
    return {**info, "shaper_obj": d.shaper}


def identify(setup: Setup, unshaped: VariantRun) -> IdentificationResult:
    """identify_modes on the unshaped run's measured TCP after the move end (cached)."""
    if setup.cache.identification is None:
        from zts_fmu.modes.identification import identify_modes

        t_end = unshaped.metrics["move_end_s"]
        window = float(unshaped.t[-1] - t_end) - FIT_END_MARGIN_S
        # only the free vibration is fitted: hand over the trace from just before the move
        # end (eq. 13 costs a Jacobian per sample)
        keep = unshaped.t >= t_end - FIT_LEAD_S
        setup.cache.identification = identify_modes(
            unshaped.t[keep],
            unshaped.p_meas[keep],
            unshaped.q_cmd[-1],
            setup.kinematics,
            t_start=t_end,
            window_s=min(FIT_WINDOW_S, window),
        )
    return setup.cache.identification


def mode_design(setup: Setup, unshaped: VariantRun) -> dict[str, Any]:
    """The dominant identified mode: the found mode with the largest TCP amplitude.

    A joint's TCP amplitude is |J_v[:, j]| A_j / (2 pi f_j) (A_j its fitted peak joint
    speed, J_v the Jacobian's linear rows at the rest pose). The variants shaped for "the
    identified mode" (ZV, ZVD, EI, SI, a tuned jerk limit) are made from it. Without a
    found mode the scenario's shaper frequency and damping are used, and it says so.
    """
    import numpy as np

    info: dict = {"freq_hz": None, "zeta": None, "joint": None, "fallback": ""}
    try:
        modes = [m for m in identify(setup, unshaped).modes if m.found]
    except ZtsError as exc:
        modes, info["fallback"] = [], f"identification failed: {exc}"
    if not modes:
        info["fallback"] = info["fallback"] or "no mode found: the scenario's shaper.freq"
        f, z = setup.settings.shaper.freq, setup.settings.shaper.zeta
        return {**info, "freq_hz": f, "zeta": z, "obj": (f, z)}
    jac = setup.kinematics.jacobian(unshaped.q_cmd[-1])
    amp = [float(np.linalg.norm(jac[:3, m.joint - 1])) * m.amplitude
           / (2 * np.pi * cast(float, m.freq_hz)) for m in modes]  # fmt: skip  # found modes
    best = modes[int(np.argmax(amp))]
    zeta = max(0.0, min(cast(float, best.zeta), MAX_DESIGN_ZETA))
    info.update(freq_hz=best.freq_hz, zeta=zeta, joint=best.joint, tcp_amplitude_m=max(amp))
    return {**info, "obj": (best.freq_hz, zeta)}


SETTLE_BAND_M = 1e-3  # the band the settle-optimal variant settles into [m] (paper IV-C)
SETTLE_NOISE_SIGMAS = 2.5  # it is designed this many tracker-noise sigmas inside that band
SETTLE_POLISH_ROUNDS = 1  # co-simulated correction rounds of its first-order model


def settle_design_band(tracker: TrackerSettings) -> float:
    """The band [m] the settle-optimal variant is designed for: SETTLE_BAND_M less
    SETTLE_NOISE_SIGMAS standard deviations of the scenario's tracker noise (``tracker``).

    The optimum for a band rides its edge (the first overshoot touches it), so measured
    through a noisy tracker it leaves the band again long after; designed this much inside,
    the measured settle is the true one (0.95 mm at the default 0.02 mm noise).
    """
    noise_mm = float(tracker.noise_mm)
    band = SETTLE_BAND_M - SETTLE_NOISE_SIGMAS * noise_mm * 1e-3
    if band <= 0.5 * SETTLE_BAND_M:
        raise ZtsError(
            f"tracker.noise_mm = {noise_mm!r}: {SETTLE_NOISE_SIGMAS:g} sigma of it fill half "
            f"the {SETTLE_BAND_M * 1e3:g} mm band, too noisy to design settle_optimal for it"
        )
    return band


def _polished(setup: Setup, unshaped: VariantRun, band_m: float, rounds: int) -> dict[str, Any]:
    """settle-optimal design for band_m from the unshaped noise-free TCP, polished on the
    co-simulation ``rounds`` times (zts_fmu.shaping.settle_design.polish_settle): its summary."""
    import dataclasses

    from cosim.experiment.wiring import run_variant
    from zts_fmu.shaping.settle_design import polish_settle

    p_end = setup.path.positions([1.0])[0]

    def simulate(shaper: Shaper) -> np.ndarray:
        # conventional shaping of the programmed move: it holds the limits, and at
        # t_acc = 0 it is the variant's own command
        return run_variant(dataclasses.replace(setup, shaper=shaper), "delayed").p_true

    best, steps = polish_settle(
        unshaped.t, unshaped.p_true, p_end, band_m, simulate, rounds=rounds
    )
    info = best.design.to_dict()
    info.update(
        band_m=band_m,
        simulated_settle_s=best.simulated_settle_s,
        rounds=[
            {
                "predicted_settle_s": s.design.settle_s,
                "simulated_settle_s": s.simulated_settle_s,
                "max_model_error_m": s.max_model_error_m,
            }
            for s in steps
        ],
    )
    return {**info, "obj": best.design.shaper}


def settle_design(setup: Setup, unshaped: VariantRun) -> dict[str, Any]:
    """The settle-optimal positive shaper (zts_fmu.shaping.settle_design) for the 1 mm band.

    Designed on the noise-free TCP trace of the unshaped co-simulation: to first order the
    shaped response is the sum of the unshaped one shifted by t_i and weighted by A_i, so
    the earliest settle is a sequence of LPs. The band is settle_design_band (a margin for
    the tracker's noise inside 1 mm), and the design is polished on the co-simulation
    SETTLE_POLISH_ROUNDS times; the summary keeps the band, every round's prediction and
    co-simulated settle into that band (``rounds``), and the margin aimed at.
    """
    band = settle_design_band(setup.settings.tracker)
    info = _polished(setup, unshaped, band, SETTLE_POLISH_ROUNDS)
    info.update(settle_band_m=SETTLE_BAND_M, noise_sigmas=SETTLE_NOISE_SIGMAS)
    return info


FINE_DESIGN_BAND_M = 1e-4  # the band of the fine settle-optimal variant [m]
FINE_POLISH_ROUNDS = 1  # co-simulated correction rounds of its first-order model


def settle_design_fine(setup: Setup, unshaped: VariantRun) -> dict[str, Any]:
    """The settle-optimal shaper for 0.1 mm, polished on the co-simulation.

    Into a band this narrow the first-order model (superposition of shifted unshaped
    responses) misses the plant's nonlinearity by more than the band, so the design is
    co-simulated (conventional shaping of the programmed move, which holds the limits) and
    redesigned with what superposition missed, FINE_POLISH_ROUNDS times
    (zts_fmu.shaping.settle_design.polish_settle); the round whose co-simulated settle is earliest
    is kept, every round's prediction and co-simulated settle in the summary (two LP
    bisections and two co-simulations).
    """
    return _polished(setup, unshaped, FINE_DESIGN_BAND_M, FINE_POLISH_ROUNDS)


DESIGNS = {
    "identified": identified_design,
    "mode": mode_design,
    "settle": settle_design,
    "settle_fine": settle_design_fine,
}
"""Run-time design name (Variant.needs_design) -> the function that makes it."""
