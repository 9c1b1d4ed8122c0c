"""Shapers designed at run time from measured trial moves: identification, then design.

Every design takes only what a robot integrator can measure: the tracker's trace of
trial moves (cosim.experiment.trials: each a co-simulation of a command, measured with
a noise seed of its own, never the scored run's) and what is identified from it. None
reads the true TCP or the plant object. Each returns its summary with ``trial_moves``,
the number of trial moves it used, and the object the variant applies under "obj" (or
"shaper_obj").

- ``identified`` (ztd_identified): the modes identification (paper IV-A) finds on the
  unshaped trial move, and an SI shaper over their band;
- ``mode`` (zv/zvd/ei/si_identified, jerk_tuned): the dominant identified mode;
- ``settle`` / ``settle_fine``: the settle-optimal positive shaper for 1 mm (a noise margin
  inside) and 0.1 mm from the unshaped trial move, polished by further trial moves;
- ``settle_robust``: the robust settle design from the one unshaped trial move, its
  dominant mode widened over the scenario's stated uncertainty (no polish, no perturbed
  plant);
- ``settle_anysign`` / ``settle_anysign_robust``: the settle-optimal shaper with impulses
  of any sign (zts_fmu.shaping.anysign) from the one unshaped trial move, nominal or held
  over the stated uncertainty, with the bounds beside it (``any_sign_design``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

from zts_fmu.errors import ZtsError

if TYPE_CHECKING:
    import numpy as np

    from cosim.experiment.resolved import Setup
    from cosim.experiment.settings import TrackerSettings
    from cosim.experiment.trials import TrialMove
    from zts_fmu.modes.identification import IdentificationResult
    from zts_fmu.shaping.shaper import Shaper

__all__ = [
    "DESIGNS",
    "identified_design",
    "mode_design",
    "settle_design",
    "settle_design_fine",
    "robust_design",
    "identify",
    "settle_design_band",
    "trial_moves_of",
    "FIT_LEAD_S",
    "FIT_WINDOW_S",
    "FIT_END_MARGIN_S",
    "KEEP_AMPLITUDE_RATIO",
    "BAND_WIDEN",
    "MAX_DESIGN_ZETA",
    "DESIGN_VTOL",
    "WIDE_BAND_RATIO",
    "SETTLE_BAND_M",
    "SETTLE_NOISE_SIGMAS",
    "SETTLE_POLISH_ROUNDS",
    "FINE_DESIGN_BAND_M",
    "FINE_POLISH_ROUNDS",
    "ROBUST_NOISE_SIGMAS",
    "any_sign_design",
    "ANY_SIGN_MAX_DURATION_S",
    "BOUND_BLOCK_S",
]

FIT_LEAD_S = 0.1  # trace handed over from this long before the move end [s]
FIT_WINDOW_S = 2.5  # longest free-vibration window fitted [s]
FIT_END_MARGIN_S = 0.05  # the window stops this long before the record ends [s]
KEEP_AMPLITUDE_RATIO = 0.2  # modes kept: vibration amplitude >= this x the largest
BAND_WIDEN = 0.1  # the design band: the kept modes' frequencies widened by 10 % each side
MAX_DESIGN_ZETA = 0.3  # damping the design assumes at most (a fit above it is not trusted)
DESIGN_VTOL = 0.15  # residual vibration allowed over the band (paper eq. 9, IV-B: 15 %)
WIDE_BAND_RATIO = 1.6  # f_hi / f_lo from which the SI design gets a fourth impulse


def _unshaped_trial(setup: Setup) -> TrialMove:
    from cosim.experiment.trials import trials_of

    return trials_of(setup).unshaped()


def identify(setup: Setup) -> IdentificationResult:
    """identify_modes on the unshaped trial move's measured TCP after its end (cached)."""
    if setup.cache.identification is None:
        from zts_fmu.modes.identification import identify_modes

        trial = _unshaped_trial(setup)
        t_end = trial.move_end_s
        window = float(trial.t[-1] - t_end) - FIT_END_MARGIN_S
        # only the free vibration is fitted: hand over the trace from just before the move
        # end (eq. 13 costs a Jacobian per sample)
        keep = trial.t >= t_end - FIT_LEAD_S
        setup.cache.identification = identify_modes(
            trial.t[keep],
            trial.p_meas[keep],
            trial.q_end,
            setup.kinematics,
            t_start=t_end,
            window_s=min(FIT_WINDOW_S, window),
        )
    return setup.cache.identification


def identified_design(setup: Setup) -> dict[str, Any]:
    """Identify the plant's modes from the unshaped trial move (paper IV-A) and design a shaper.

    The trial's tracker trace after the move end is fitted joint by joint (joint
    velocities through the Jacobian, paper eq. 13; FFT then least squares, eq. 14-16). The
    modes found with a vibration amplitude of at least KEEP_AMPLITUDE_RATIO of the largest
    are kept; an SI shaper (paper eq. 9, DESIGN_VTOL on the band) is designed over their
    frequency band widened by BAND_WIDEN each side, at their smallest damping. With no
    mode found, the scenario's shaper is kept and the summary says so.
    """
    from cosim.experiment.variants import VARIANTS, ZtdVariant
    from zts_fmu.shaping.design import design

    info: dict = {"modes": [], "kept": [], "band_hz": None, "shaper": None, "fallback": "",
                  "trial_moves": 1}  # fmt: skip
    try:
        ident = identify(setup)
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


def mode_design(setup: Setup) -> dict[str, Any]:
    """The dominant identified mode: the found mode with the largest TCP amplitude.

    A joint's TCP amplitude is |J_v[:, j]| A_j / (2 pi f_j) (A_j its fitted peak joint
    speed, J_v the Jacobian's linear rows at the command's end pose). The variants shaped
    for "the identified mode" (ZV, ZVD, EI, SI, a tuned jerk limit, the robust settle
    design) are made from it. Without a found mode the scenario's shaper frequency and
    damping are used, and it says so.
    """
    import numpy as np

    info: dict = {"freq_hz": None, "zeta": None, "joint": None, "fallback": "", "trial_moves": 1}
    try:
        modes = [m for m in identify(setup).modes if m.found]
    except ZtsError as exc:
        modes, info["fallback"] = [], f"identification failed: {exc}"
    if not modes:
        info["fallback"] = info["fallback"] or "no mode found: the scenario's shaper.freq"
        f, z = setup.settings.shaper.freq, setup.settings.shaper.zeta
        return {**info, "freq_hz": f, "zeta": z, "obj": (f, z)}
    jac = setup.kinematics.jacobian(_unshaped_trial(setup).q_end)
    amp = [float(np.linalg.norm(jac[:3, m.joint - 1])) * m.amplitude
           / (2 * np.pi * cast(float, m.freq_hz)) for m in modes]  # fmt: skip  # found modes
    best = modes[int(np.argmax(amp))]
    zeta = max(0.0, min(cast(float, best.zeta), MAX_DESIGN_ZETA))
    info.update(freq_hz=best.freq_hz, zeta=zeta, joint=best.joint, tcp_amplitude_m=max(amp))
    return {**info, "obj": (best.freq_hz, zeta)}


SETTLE_BAND_M = 1e-3  # the band the settle-optimal variant settles into [m] (paper IV-C)
SETTLE_NOISE_SIGMAS = 2.5  # it is designed this many tracker-noise sigmas inside that band
SETTLE_POLISH_ROUNDS = 1  # correction rounds of its first-order model, one trial move each


def settle_design_band(tracker: TrackerSettings, sigmas: float = SETTLE_NOISE_SIGMAS) -> float:
    """The band [m] a 1 mm settle design is made for: SETTLE_BAND_M less ``sigmas``
    standard deviations of the scenario's tracker noise (``tracker``).

    The optimum for a band rides its edge (the first overshoot touches it), so measured
    through a noisy tracker it leaves the band again long after; designed this much inside,
    the measured settle is the true one (0.95 mm at the default 0.02 mm noise).
    """
    noise_mm = float(tracker.noise_mm)
    band = SETTLE_BAND_M - sigmas * noise_mm * 1e-3
    if band <= 0.5 * SETTLE_BAND_M:
        raise ZtsError(
            f"tracker.noise_mm = {noise_mm!r}: {sigmas:g} sigma of it fill half "
            f"the {SETTLE_BAND_M * 1e3:g} mm band, too noisy to design a settle shaper for it"
        )
    return band


def _trial_trace(setup: Setup) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """The unshaped trial move as the settle designs read it: (t, measured TCP with its
    white noise filtered out, commanded TCP, commanded end, move end [s])."""
    from zts_fmu.shaping.settle_design import denoise_trace

    trial = _unshaped_trial(setup)
    p_end = setup.path.positions([1.0])[0]
    return trial.t, denoise_trace(trial.t, trial.p_meas), trial.p_cmd, p_end, trial.move_end_s


def _polished(setup: Setup, band_m: float, rounds: int, label: str) -> dict[str, Any]:
    """settle-optimal design for band_m from the unshaped trial move, polished by
    ``rounds`` further trial moves (zts_fmu.shaping.settle_design.polish_settle): its summary."""
    from cosim.experiment.trials import trials_of
    from zts_fmu.shaping.settle_design import denoise_trace, polish_settle

    t, p, _p_cmd, p_end, move_end = _trial_trace(setup)
    trials = trials_of(setup)
    used = [_unshaped_trial(setup).index]

    def simulate(shaper: Shaper) -> np.ndarray:
        # a trial move of conventional shaping of the programmed move: it holds the
        # limits, and at t_acc = 0 it is the variant's own command
        trial = trials.shaped(shaper, f"{label} polish {len(used)}")
        used.append(trial.index)
        return denoise_trace(trial.t, trial.p_meas)

    best, steps = polish_settle(t, p, p_end, band_m, simulate, rounds=rounds,
                                move_end_s=move_end)  # fmt: skip
    info = best.design.to_dict()
    info.update(
        band_m=band_m,
        trial_settle_s=best.simulated_settle_s,
        trial_moves=len(used),
        trial_indices=used,
        rounds=[
            {
                "predicted_settle_s": s.design.settle_s,
                "trial_settle_s": s.simulated_settle_s,
                "max_model_error_m": s.max_model_error_m,
                "impulses": s.design.shaper.n,
                "duration_s": s.design.shaper.duration,
            }
            for s in steps
        ],
    )
    return {**info, "obj": best.design.shaper}


def settle_design(setup: Setup) -> dict[str, Any]:
    """The settle-optimal positive shaper (zts_fmu.shaping.settle_design) for the 1 mm band.

    Designed on the unshaped trial move's measured trace (denoised): to first order the
    shaped response is the sum of the unshaped one shifted by t_i and weighted by A_i, so
    the earliest settle is a sequence of LPs. The band is settle_design_band (a margin for
    the tracker's noise inside 1 mm), the command ends at most 0.15 s after the predicted
    settle, and the design is polished by SETTLE_POLISH_ROUNDS further trial moves; the
    summary keeps the band, every round's prediction and trial settle into that band
    (``rounds``), and the trial moves used.
    """
    band = settle_design_band(setup.settings.tracker)
    info = _polished(setup, band, SETTLE_POLISH_ROUNDS, "settle")
    info.update(settle_band_m=SETTLE_BAND_M, noise_sigmas=SETTLE_NOISE_SIGMAS)
    return info


FINE_DESIGN_BAND_M = 1e-4  # the band of the fine settle-optimal variant [m]
FINE_POLISH_ROUNDS = 1  # correction rounds of its first-order model, one trial move each


def settle_design_fine(setup: Setup) -> dict[str, Any]:
    """The settle-optimal shaper for 0.1 mm, polished by trial moves.

    Into a band this narrow the first-order model (superposition of shifted unshaped
    responses) misses the plant's nonlinearity by more than the band, so the design is
    tried (a trial move of conventional shaping of the programmed move, which holds the
    limits, measured with its own noise seed) and redesigned with what superposition
    missed, FINE_POLISH_ROUNDS times (zts_fmu.shaping.settle_design.polish_settle); the
    round whose trial settles earliest is kept, every round's prediction and trial settle
    in the summary.
    """
    return _polished(setup, FINE_DESIGN_BAND_M, FINE_POLISH_ROUNDS, "settle_fine")


ROBUST_NOISE_SIGMAS = 1.0  # the robust design's band: 1 mm less this many noise sigmas


def robust_design(setup: Setup) -> dict[str, Any]:
    """The robust settle design (zts_fmu.shaping.robust_settle) from one measured move.

    The unshaped trial move (denoised) and its dominant identified mode (``mode_design``)
    are the only inputs; the mode is widened over the scenario's stated uncertainty
    ([robustness] design_frequency / design_damping, default the grid's ranges) and one LP
    over the nominal trace and the widened ones gives the shaper. Its band is 1 mm less
    ROBUST_NOISE_SIGMAS tracker-noise sigmas, with the band's envelope after the settle
    (80 % of it 50 ms on) as the margin for noise and for what the widened traces miss.
    No polish, no perturbed plant: one trial move.
    """
    from zts_fmu.shaping.robust_settle import robust_settle

    made = setup.cache.designs
    if "mode" not in made:  # the dominant mode, shared with the variants made for it
        made["mode"] = mode_design(setup)
    f, z = made["mode"]["obj"]
    t, p, p_cmd, p_end, move_end = _trial_trace(setup)
    rob = setup.settings.robustness
    band = settle_design_band(setup.settings.tracker, ROBUST_NOISE_SIGMAS)
    d = robust_settle(
        t, p, p_cmd, p_end, band, [(float(f), float(z))],
        frequency_range=rob.design_frequency_range, damping_range=rob.design_damping_range,
        move_end_s=move_end,
    )  # fmt: skip
    info = d.to_dict()
    info.update(trial_moves=1, settle_band_m=SETTLE_BAND_M, noise_sigmas=ROBUST_NOISE_SIGMAS)
    return {**info, "obj": d.shaper}


ANY_SIGN_MAX_DURATION_S = 0.2  # longest any-sign shaper [s]: its command ends <= settle + 0.15 s
BOUND_BLOCK_S = 0.01  # the bound's commands: acceleration constant over 10 ms blocks [s]


def _any_sign_limits(setup: Setup) -> Any:
    """The limits the any-sign LP holds on the shaped command: path speed and acceleration
    (the scenario's hard limits, else its profile's), the TCP acceleration vector on arcs,
    joint speed and acceleration along the path where set (torque is checked on the run's
    sent setpoints only)."""
    import math

    import numpy as np

    from cosim.experiment.variants import joint_map_of
    from zts_fmu.motion.time_optimal import _curvature  # kappa(S) of the path's pieces
    from zts_fmu.shaping.settle_lp import CommandLimits

    lim, prof, path = setup.limits, setup.settings.profile, setup.path
    joints = lim.joint_speed is not None or lim.joint_acc is not None
    curved = math.isfinite(path.min_radius)
    return CommandLimits(
        prof.v_max if lim.path_speed is None else lim.path_speed,
        prof.a_max if lim.path_acc is None else lim.path_acc,
        curvature=(lambda s: _curvature(path, np.atleast_1d(s))) if curved else None,
        joint_map=joint_map_of(setup, path) if joints else None,
        joint_speed=lim.joint_speed, joint_acc=lim.joint_acc,
    )  # fmt: skip


def any_sign_design(
    setup: Setup,
    band_m: float,
    robust: bool = False,
    bounds: bool = True,
    max_duration_s: float = ANY_SIGN_MAX_DURATION_S,
) -> dict[str, Any]:
    """The any-sign settle design (zts_fmu.shaping.anysign) from the unshaped trial move.

    The trial move's measured TCP (tracker noise low-passed, ``measured_error``) is
    superposed; its dominant identified mode (``mode_design``), with TCP gains fitted to
    the move's free vibration (``ModalModel.from_trace``), is held at rest from the
    settle on. ``robust``: the mode widened over the scenario's stated uncertainty (the
    [robustness] design ranges, robust_settle's grid of points), every model held.
    With ``bounds`` the summary has, on the same model and limits, the best positive
    shaper, the bound over every command within the limits (acceleration on BOUND_BLOCK_S
    blocks) and the rigid floor into the band. One trial move; design_cost_s is the
    any-sign design's wall time.
    """
    import time

    from zts_fmu.motion.profiles import TrapezoidProfile
    from zts_fmu.shaping.anysign import rigid_floor, settle_any_sign
    from zts_fmu.shaping.modal_model import ModalModel, measured_error
    from zts_fmu.shaping.robust_settle import DEFAULT_SAMPLES, uncertainty_grid

    made = setup.cache.designs
    if "mode" not in made:  # the dominant mode, shared with the variants made for it
        made["mode"] = mode_design(setup)
    f, z = made["mode"]["obj"]
    un = _unshaped_trial(setup)
    p_end = setup.path.positions([1.0])[0]
    L = setup.path.length
    model = ModalModel.from_trace(un.t, un.p_cmd, un.p_meas, p_end, un.move_end_s,
                                  [(float(f), float(z))], L)  # fmt: skip
    models: tuple = (model,)
    if robust:
        rob = setup.settings.robustness
        grid = uncertainty_grid(rob.design_frequency_range, rob.design_damping_range,
                                DEFAULT_SAMPLES)  # fmt: skip
        models = (model, *model.widened_pairs([p for p in grid if p != (1.0, 1.0)]))
    limits = _any_sign_limits(setup)
    trace = measured_error(un.p_meas, p_end, setup.h)
    t0 = time.perf_counter()
    d = settle_any_sign(setup.profile, models, band_m, limits, setup.h, trace=trace,
                        max_duration_s=max_duration_s)  # fmt: skip
    info = d.to_dict()
    info.update(trial_moves=1, design_cost_s=time.perf_counter() - t0, model=model.to_dict(),
                limits=limits.to_dict())  # fmt: skip
    if robust:
        info["uncertainty"] = {"frequency_range": list(rob.design_frequency_range),
                               "damping_range": list(rob.design_damping_range),
                               "points": len(models)}  # fmt: skip
    if bounds:
        pos = settle_any_sign(setup.profile, models, band_m, limits, setup.h, trace=trace,
                              positive=True, max_duration_s=max_duration_s)  # fmt: skip
        base = TrapezoidProfile(2 * BOUND_BLOCK_S, 0.5, length=L)
        every = settle_any_sign(base, models, band_m, limits, setup.h, grid_s=BOUND_BLOCK_S,
                                max_duration_s=float(setup.profile.duration) + 0.25)  # fmt: skip
        info["bounds"] = {
            "all_commands_s": every.settle_s,
            "positive_shaper_s": pos.settle_s,
            "rigid_floor_s": rigid_floor(setup.profile, L, band_m, setup.h),
            "all_commands_block_s": BOUND_BLOCK_S,
        }
        info["positive"] = pos.to_dict()
    return {**info, "obj": d.shaper}


def anysign_design(setup: Setup) -> dict[str, Any]:
    """settle_anysign: the any-sign design for 1 mm (the settle_optimal band: a margin for
    the tracker's noise inside it), nominal, with its bounds."""
    info = any_sign_design(setup, settle_design_band(setup.settings.tracker))
    info.update(settle_band_m=SETTLE_BAND_M, noise_sigmas=SETTLE_NOISE_SIGMAS)
    return info


def anysign_robust_design(setup: Setup) -> dict[str, Any]:
    """settle_anysign_robust: the any-sign design for 1 mm held over the stated
    uncertainty of the dominant mode (the settle_robust band), with its bounds."""
    band = settle_design_band(setup.settings.tracker, ROBUST_NOISE_SIGMAS)
    info = any_sign_design(setup, band, robust=True)
    info.update(settle_band_m=SETTLE_BAND_M, noise_sigmas=ROBUST_NOISE_SIGMAS)
    return info


DESIGNS = {
    "identified": identified_design,
    "mode": mode_design,
    "settle": settle_design,
    "settle_fine": settle_design_fine,
    "settle_robust": robust_design,
    "settle_anysign": anysign_design,
    "settle_anysign_robust": anysign_robust_design,
}
"""Run-time design name (Variant.needs_design) -> the function that makes it."""


def trial_moves_of(setup: Setup, name: str) -> int | None:
    """How many trial moves variant ``name``'s design used (0: none, it is designed offline
    from the scenario; None: not counted here, a mode map's identification moves)."""
    from cosim.experiment.variants import VARIANTS

    v = VARIANTS[name]
    if v.needs_design is not None:
        d = setup.cache.designs.get(v.needs_design)
        return None if d is None else int(d["trial_moves"])
    return None if getattr(v, "source", None) == "map" else 0
