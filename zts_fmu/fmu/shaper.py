"""The zero-time-delay shaper FMU's variable table (model: c/models/shaper_model.c)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, cast

from zts_fmu.blocks.core import MAX_IMPULSES, MAX_SCHEDULE
from zts_fmu.blocks.params import ZtdParams
from zts_fmu.blocks.sign_proof import has_negative, prove_signs, refuse_negative
from zts_fmu.blocks.ztd import ztd_shape
from zts_fmu.errors import ShaperError, ZtdError
from zts_fmu.fmu.package import BuiltFmu, build_fmu
from zts_fmu.fmu.table import FmuBuildError, ModelSpec, Variable
from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper

if TYPE_CHECKING:
    from zts_fmu.blocks.scheduling import TimeSchedule

__all__ = ["PROFILE_CODES", "AMPLITUDE_NORMALISE_TOL", "shaper_spec", "build_shaper_fmu"]

PROFILE_CODES = {"external": 0, "quintic": 1, "trapezoid": 2, 0: 0, 1: 1, 2: 2}

# |sum A_i - 1| up to this is normalised by the FMU with a warning (SHAPER_NORMALISE_TOL in
# shaper_model.c): hand-typed amplitudes rounded to four digits stay well inside it.
AMPLITUDE_NORMALISE_TOL = 1e-3

_START_TEXT = (
    "a move starts where start is true and was false at the previous communication point; "
    "before the first step it counts as false, so true (the default) starts the move at "
    "t = 0 and false waits for a later rising edge; an edge while a move is running is "
    "ignored with a warning, one after it ended starts the next move"
)


def shaper_spec(
    shaper: Shaper | None = None,
    *,
    step: float = 1e-3,
    t_acc: float | str = 0.2,
    move_duration: float = 1.0,
    profile: str | int = "quintic",
    ramp_fraction: float = 0.25,
    planner_latency: int = 0,
    model_identifier: str = "ztd_shaper",
    schedule: TimeSchedule | None = None,
    path_length: float = 1.0,
    v_path_max: float | None = None,
    a_path_max: float | None = None,
) -> ModelSpec:
    """The shaper FMU's table with the given values as start values.

    Parameters
    ----------
    shaper : Shaper, default the seed paper's SI shaper (section IV-B)
    step : float > 0, fixed step h [s]
    t_acc : float [s], 0 <= t_acc < move_duration (paper eq. 11 generalised: the move
        ends at T - t_acc + t_n, output ``delay`` = max(0, t_n - t_acc)); or "auto"
        (start value t_acc_mode = 1; built-in profiles): the FMU finds at initialisation
        the largest t_acc whose shaped command keeps the path limits below
    move_duration : float > 0, T of the unshaped move [s]
    profile : "quintic", "trapezoid" or "external" (or 1, 2, 0)
    ramp_fraction : float in (0, 0.5], trapezoid ramp time over T
    planner_latency : int >= 0, external planner: steps from a tau_request to its answer
        (0 under a Gauss-Seidel master, 1 under a Jacobi importer such as libcosim)
    model_identifier : C identifier
    schedule : zts_fmu.blocks.scheduling.TimeSchedule or None, a pose schedule of the impulse
        times (docs/ztd-scheduled.md; built-in profiles only): start values of n_schedule,
        schedule_s and schedule_r (n_schedule = 0: the fixed shaper)
    path_length : float > 0, path length L [m] (the FMU shapes S; path speed is L dS/dt)
    v_path_max, a_path_max : float > 0 or None, path speed [m/s] and acceleration
        [m/s^2] limits of t_acc "auto" (start values; None: 0, not limited); a shaper with
        a negative amplitude needs both: initialisation proves its shaped command monotone,
        inside [0, 1] and within them (and so does this build, for the start values)

    Raises
    ------
    FmuBuildError
        A profile name that is not known, more than MAX_IMPULSES impulses, or start values
        that the blocks would refuse: the zero-time-delay parameters (positive shaper, step,
        move duration, t_acc, planner latency) are checked by the blocks' one
        ``ZtdParams.validate()`` (zts_fmu.blocks.params), with its wording. An importer may
        still set other values before initialisation; the FMU checks them there, as the C
        core does (ztd_core.c).
    """
    if shaper is None:
        shaper = Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, name="si")
    mode = 1 if isinstance(t_acc, str) and t_acc == "auto" else 0  # any other: validate()
    if profile not in PROFILE_CODES:
        raise FmuBuildError(f"profile = {profile!r}: it must be external, quintic or trapezoid")
    n = shaper.n
    if n > MAX_IMPULSES:
        raise FmuBuildError(
            f"shaper has {n} impulses: the FMU holds at most {MAX_IMPULSES} (ZTD_MAX_IMPULSES)"
        )
    knots = () if schedule is None else tuple(float(v) for v in schedule.sigma)
    if len(knots) > MAX_SCHEDULE:
        raise FmuBuildError(f"schedule has {len(knots)} knots: the FMU holds {MAX_SCHEDULE}")
    negative = has_negative(shaper)
    try:
        ZtdParams(
            shaper, step, None if mode else cast(float, t_acc), move_duration, planner_latency,
            t_n=None if schedule is None else shaper.duration * schedule.max_ratio,
            delay="allowed" if schedule is None else "zero",
            negative="prove" if negative else "refuse",
        ).validate()  # fmt: skip
        if negative:
            _prove_start_values(shaper, step, t_acc, move_duration, profile, ramp_fraction,
                                schedule, path_length, v_path_max, a_path_max)  # fmt: skip
    except (ZtdError, ShaperError) as exc:
        raise FmuBuildError(f"shaper FMU start values: {exc}") from None
    variables = _variables(
        shaper, step=step, t_acc=0.0 if mode else float(t_acc), mode=mode,
        move_duration=move_duration, profile=PROFILE_CODES[profile], ramp_fraction=ramp_fraction,
        planner_latency=planner_latency, schedule=schedule, path_length=path_length,
        v_path_max=v_path_max, a_path_max=a_path_max,
    )  # fmt: skip
    return ModelSpec(
        model_identifier=model_identifier,
        model_name="ZeroTimeDelayShaper",
        description=(
            "Zero-time-delay input shaper of the normalised arc length (Zhao, Chen, Tang, "
            "Tomizuka): compression by k = (T - t_acc)/T, then an impulse shaper; fixed step"
        ),
        variables=variables,
        model_source="shaper_model.c",
        model_header="shaper_model.h",
        extra_sources=("ztd_core.c", "ztd_core.h"),
        step=float(step),
        stop_time=float(move_duration) + 0.5,
    )


def _prove_start_values(
    shaper: Shaper,
    step: float,
    t_acc: float | str,
    move_duration: float,
    profile: str | int,
    ramp_fraction: float,
    schedule: TimeSchedule | None,
    path_length: float,
    v_path_max: float | None,
    a_path_max: float | None,
) -> None:
    """A negative-impulse shaper's start values proven as the FMU's initialisation will
    (the C core's prove_signs; zts_fmu.blocks.sign_proof), so a bad design fails the build
    with the same words; an importer's own values are proven at initialisation."""
    from zts_fmu.motion.profiles import QuinticProfile, TrapezoidProfile

    code = PROFILE_CODES[profile]
    why = None
    if code == 0:
        why = "needs a built-in profile (1 or 2): an external planner's profile is unknown " \
              "at init, so nothing proves it monotone and within the limits"  # fmt: skip
    elif schedule is not None:
        why = "needs the fixed shaper (n_schedule = 0): no proof for a pose schedule"
    elif isinstance(t_acc, str):
        why = "needs a given t_acc (t_acc_mode = 0): auto is for positive shapers"
    elif not (v_path_max and a_path_max and path_length > 0):
        why = "needs path_length, v_path_max and a_path_max > 0 for its proof at init"
    if why is not None:
        raise refuse_negative(shaper, why)
    assert v_path_max is not None and a_path_max is not None and not isinstance(t_acc, str)
    T = float(move_duration)
    prof = QuinticProfile(T) if code == 1 else TrapezoidProfile(T, ramp_fraction)
    r = ztd_shape(prof, shaper, float(t_acc), step, "exact", allow_delay=True,
                  allow_negative=True)  # fmt: skip
    prove_signs(shaper, r, path_length, v_path_max, a_path_max)


def _variables(
    shaper: Shaper,
    *,
    step: float,
    t_acc: float,
    mode: int,
    move_duration: float,
    profile: int,
    ramp_fraction: float,
    planner_latency: int,
    schedule: TimeSchedule | None,
    path_length: float,
    v_path_max: float | None,
    a_path_max: float | None,
) -> tuple[Variable, ...]:
    """The shaper FMU's variables with their start values, in value-reference order.

    A table, one row a variable: the model's config.h value-reference enum and both model
    descriptions are generated from it, so a new variable goes at the end.
    """
    n = shaper.n
    pad = MAX_IMPULSES - n
    amps = tuple(float(a) for a in shaper.amplitudes) + (0.0,) * pad
    times = tuple(float(t) for t in shaper.times) + (0.0,) * pad
    knots = () if schedule is None else tuple(float(v) for v in schedule.sigma)
    ratios = () if schedule is None else tuple(float(v) for v in schedule.ratio)
    spad = (0.0,) * (MAX_SCHEDULE - len(knots))
    ins = ("start", "s_planner", "s_dot_planner")
    V = Variable
    return (
        V("step_size", "Float64", "parameter", "fixed",
          "fixed internal step h (> 0): the model moves on the grid t0 + n h; a "
          "communication step of any length is taken (see the FMU's documentation)",
          "step_size", start=(float(step),), unit="s"),
        V("t_acc", "Float64", "parameter", "fixed",
          "time saved by the compression k = (T - t_acc) / T, 0 <= t_acc < move_duration"
          " (paper eq. 11; zero delay for t_acc >= t_n, else a delay t_n - t_acc); ignored "
          "with t_acc_mode = 1", "t_acc", start=(float(t_acc),), unit="s"),
        V("move_duration", "Float64", "parameter", "fixed",
          "duration T of the unshaped move, built-in profile or external planner",
          "move_duration", start=(float(move_duration),), unit="s"),
        V("ramp_fraction", "Float64", "parameter", "fixed",
          "trapezoid ramp time over T, in (0, 0.5]", "ramp_fraction",
          start=(float(ramp_fraction),), unit="1"),
        V("profile", "Int32", "parameter", "fixed",
          "0 = external planner (streaming rule), 1 = quintic, 2 = trapezoid (exact rule)",
          "profile", start=(profile,)),
        V("n_impulses", "Int32", "parameter", "fixed",
          f"number of impulses used, 1..{MAX_IMPULSES}", "n_impulses", start=(n,)),
        V("A", "Float64", "parameter", "fixed",
          "impulse amplitudes, the first n_impulses sum to 1 (paper eq. 3); a sum off by "
          f"at most {AMPLITUDE_NORMALISE_TOL:g} is normalised with a warning", "A", 0,
          count=MAX_IMPULSES, start=amps, unit="1"),
        V("t", "Float64", "parameter", "fixed",
          "impulse times, t_1 = 0, strictly increasing over the first n_impulses", "t", 0,
          count=MAX_IMPULSES, start=times, unit="s"),
        V("start", "Boolean", "input", "discrete", _START_TEXT, "start", start=(True,)),
        V("s_planner", "Float64", "input", "discrete",
          "external planner: s at tau_request (ignored by the built-in profiles)",
          "s_planner", start=(0.0,), unit="1"),
        V("s_dot_planner", "Float64", "input", "discrete",
          "external planner: ds/dtau at tau_request", "s_dot_planner", start=(0.0,),
          unit="1/s"),
        V("s", "Float64", "output", "discrete",
          "shaped normalised arc length S (paper eq. 12)", "s", depends_on=ins, unit="1"),
        V("s_dot", "Float64", "output", "discrete", "shaped path speed dS/dt", "s_dot",
          depends_on=ins, unit="1/s"),
        V("s_ddot", "Float64", "output", "discrete", "shaped path acceleration d2S/dt2",
          "s_ddot", depends_on=ins, unit="1/s2"),
        V("tau_request", "Float64", "output", "discrete",
          "external planner: planner time whose s and ds/dtau the FMU consumes at this "
          "communication point, tau_m = m h / k clamped to T", "tau_request", unit="s"),
        V("done", "Boolean", "output", "discrete",
          "true once the started move has ended (S = 1 for the built-in profiles)", "done",
          depends_on=ins),
        # last in the table so that the older variables keep their value references
        V("planner_latency", "Int32", "parameter", "fixed",
          "external planner: steps from a tau_request to its answer (0: the same "
          "communication point, Gauss-Seidel; 1: a Jacobi importer); tau_request announces "
          "tau_{n+L}", "planner_latency", start=(int(planner_latency),)),
        # the pose schedule (docs/ztd-scheduled.md), after the older variables
        V("n_schedule", "Int32", "parameter", "fixed",
          f"pose schedule knots used, 0 (fixed shaper) or 2..{MAX_SCHEDULE}: impulse times "
          "r t_i with r(S) linear between knots, read at the previous output",
          "n_schedule", start=(len(knots),)),
        V("schedule_s", "Float64", "parameter", "fixed",
          "schedule knots in S, rising strictly from 0 to 1 over the first n_schedule",
          "schedule_s", 0, count=MAX_SCHEDULE, start=knots + spad, unit="1"),
        V("schedule_r", "Float64", "parameter", "fixed",
          "time scale r > 0 of the impulse times at the knots (t_acc > t_N max r)",
          "schedule_r", 0, count=MAX_SCHEDULE, start=ratios + spad, unit="1"),
        # t_acc generalised and t_acc "auto" (docs/ztd-discrete.md), after the older ones
        V("t_acc_mode", "Int32", "parameter", "fixed",
          "0: t_acc as given; 1 (auto, built-in profiles, fixed shaper): at initialisation "
          "the largest t_acc in [0, move_duration) whose shaped command on the step grid "
          "keeps path_length |s_dot| <= v_path_max and path_length |s_ddot| <= a_path_max",
          "t_acc_mode", start=(mode,)),
        V("path_length", "Float64", "parameter", "fixed",
          "length L > 0 of the path whose normalised arc length the FMU shapes (path speed "
          "= L s_dot), for t_acc_mode = 1", "path_length", start=(float(path_length),),
          unit="m"),
        V("v_path_max", "Float64", "parameter", "fixed",
          "path speed limit of t_acc_mode = 1, >= 0 (0: not limited)", "v_path_max",
          start=(0.0 if v_path_max is None else float(v_path_max),), unit="m/s"),
        V("a_path_max", "Float64", "parameter", "fixed",
          "path acceleration limit of t_acc_mode = 1, >= 0 (0: not limited)", "a_path_max",
          start=(0.0 if a_path_max is None else float(a_path_max),), unit="m/s2"),
        V("t_acc_used", "Float64", "output", "discrete",
          "the t_acc in effect: t_acc, or the one t_acc_mode = 1 found", "t_acc_used",
          unit="s"),
        V("delay", "Float64", "output", "discrete",
          "max(0, t_n - t_acc_used): how much later than the unshaped move (at "
          "move_duration) the shaped one ends; 0 is zero delay", "delay", unit="s"),
    )  # fmt: skip


def build_shaper_fmu(
    shaper: Shaper | None = None,
    *,
    fmi_version: int = 2,
    out_dir: Path | str = ".",
    step: float = 1e-3,
    t_acc: float | str = 0.2,
    move_duration: float = 1.0,
    profile: str | int = "quintic",
    ramp_fraction: float = 0.25,
    planner_latency: int = 0,
    model_identifier: str = "ztd_shaper",
    schedule: TimeSchedule | None = None,
    path_length: float = 1.0,
    v_path_max: float | None = None,
    a_path_max: float | None = None,
) -> BuiltFmu:
    """Build the zero-time-delay shaper FMU (arguments as ``shaper_spec``, plus the version
    2 or 3 and the output folder)."""
    spec = shaper_spec(
        shaper,
        step=step,
        t_acc=t_acc,
        move_duration=move_duration,
        profile=profile,
        ramp_fraction=ramp_fraction,
        planner_latency=planner_latency,
        model_identifier=model_identifier,
        schedule=schedule,
        path_length=path_length,
        v_path_max=v_path_max,
        a_path_max=a_path_max,
    )
    return build_fmu(spec, fmi_version=fmi_version, out_dir=out_dir)
