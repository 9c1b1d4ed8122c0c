"""Variants of a run as objects in one registry: each builds its own command source.

A variant is one entry of :data:`VARIANTS` (name -> object, as python-can's
``can.interfaces.BACKENDS``): the scenario checks names against it, the runner wires and
runs each through it, and the table, JSON, plots, programs and ``zts shape`` iterate it.
Adding a variant is one class (or one instance) and one entry.

Every variant's closed loop at the scenario's step::

    command source --s, s_dot, s_ddot--> command (path map + IK) --q_ref, v_ff, a_ff-->
        [CAN drives] --> plant --q_link--> tracker --p-->

(the joint- and Cartesian-shaped baselines of paper Fig. 1 play their joint command back
instead). Port names are zts_fmu.blocks.contract.PORT_NAMES throughout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any, cast

from zts_fmu.errors import ZtsError

if TYPE_CHECKING:
    import numpy as np

    from cosim.engine.master import Master
    from cosim.experiment.resolved import Setup
    from zts_fmu.blocks.path_shaping import Variant as Fig1Command
    from zts_fmu.modes.map_design import MapDesign
    from zts_fmu.motion.limits import CommandMap, JointMap
    from zts_fmu.motion.paths import Path
    from zts_fmu.motion.profiles import JerkLimitedProfile, Profile
    from zts_fmu.shaping.shaper import Shaper

RunDesign = Any
"""What a variant's run-time design is (``Variant.needs_design``): a Shaper (identified,
settle designs), a (freq_hz, zeta) mode, a MapDesign, or None."""

__all__ = [
    "VariantError",
    "Variant",
    "VARIANTS",
    "IDENTIFIED",
    "variant",
    "fig1_variants",
    "shape_variants",
    "program_variants",
    "ztd_t_acc",
]


class VariantError(ZtsError, RuntimeError):
    """A variant could not be built or its co-simulation failed (names variant and block)."""


def ztd_t_acc(setup: Setup | SimpleNamespace, shaper: Shaper | SimpleNamespace) -> float:
    """t_acc for a shaper designed at run time: the scenario's, or t_n + 20 ms if larger
    (zts_fmu.blocks.t_acc.t_acc_for_shaper; the scenario's ztd.t_acc is a number here)."""
    from zts_fmu.blocks.t_acc import t_acc_for_shaper

    return t_acc_for_shaper(cast(float, setup.t_acc), shaper.duration)


@dataclass(frozen=True)
class Command:
    """The signals a variant's command source offers ('block.port'; None: not offered)."""

    q_ref: str = "command.q_ref"
    v_ff: str | None = "command.v_ff"
    a_ff: str | None = "command.a_ff"
    position: str = "command.position"
    s: str | None = None
    s_dot: str | None = None
    s_ddot: str | None = None


class Variant:
    """One commanded motion of a run.

    Attributes
    ----------
    name : str, the registry key (scenario ``scenario.variants``, summary keys)
    description : str, one line for help texts
    style : dict, matplotlib line style of the run's figures
    needs_design : str or None, the run-time design it needs (IDENTIFIED: made from the
        unshaped run, which the scheduler then runs first)
    fig1 : bool, one of the commands of paper Fig. 1 (zts_fmu.motion.paths.compare_variants)
    offline : bool, ``zts shape`` computes it offline, without a run: the commands of
        Fig. 1 and the paper's fixed-t_acc experiment (the others need a measured move)
    program : bool, it can run the scenario's program (an offline command per move)
    uses_baseline : bool, its command comes from the offline joint/Cartesian baselines
    shaped : bool, it applies a shaper or a design made for the plant's vibration (what
        ``zts run --robustness`` holds fixed and reruns on the grid of plants)
    """

    name = ""
    description = ""
    style: dict = {}
    needs_design: str | None = None
    fig1 = False
    offline = False
    program = False
    uses_baseline = False
    shaped = True
    opt_in = False  # True: run only where the scenario lists it (not in the default list)

    def shaper(self, setup: Setup, design: RunDesign = None) -> Shaper | None:
        """The shaper this variant applies (None: none)."""
        return None

    def run_metrics(self, setup: Setup, design: RunDesign = None) -> dict:
        """Keys this variant adds to its metrics (t_acc and delay of the ztd variants)."""
        return {}

    def add_source(
        self, setup: Setup, m: Master, design: RunDesign = None, scheme: str = "gauss-seidel"
    ) -> Command:
        """Add the command source (blocks 'source' and 'command') to master ``m``."""
        raise NotImplementedError

    def move_profile(self, setup: Setup, length: float) -> Profile:
        """The planned profile of a program move of ``length`` [m] (the scenario's limits)."""
        from zts_fmu.motion.profiles import make_profile

        p = setup.settings.profile
        return make_profile(p.profiles_kind, length, p.v_max, p.a_max, p.j_max)

    def move_command(
        self, setup: Setup, profile: Profile, design: RunDesign = None, path: Path | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, s_dot, s_ddot) sampled at the step for one program move along ``path``."""
        raise VariantError(f"variant {self.name!r} does not run programs")

    def _path_command(self, setup: Setup, m: Master) -> Command:
        from cosim.experiment.adapters import PathIk

        ik = m.add(PathIk(setup.path, setup.kinematics, setup.q_start, name="command"))
        planned = getattr(m.blocks["source"], "planned", None)
        if planned is not None:  # an offline command: its IK at once (adapters.PathIk.plan)
            ik.plan(*planned(setup.n_steps + 1))
        for port in ("s", "s_dot", "s_ddot"):
            m.connect(f"source.{port}", f"command.{port}")
        m.record("source.s", "source.s_dot", "source.s_ddot")
        return Command(s="source.s", s_dot="source.s_dot", s_ddot="source.s_ddot")


class ProfileVariant(Variant):
    """The planned profile itself, or the jerk-limited one with the same limits."""

    program = True
    shaped = False

    def __init__(
        self, name: str, attr: str, description: str, style: dict[str, Any], fig1: bool = False
    ) -> None:
        self.name, self.attr, self.description = name, attr, description
        self.style, self.fig1, self.offline = style, fig1, fig1

    def move_profile(self, setup: Setup, length: float) -> Profile:
        if self.attr == "profile":
            return super().move_profile(setup, length)
        from zts_fmu.motion.profiles import JerkLimitedProfile

        p = setup.settings.profile
        return JerkLimitedProfile(length, p.v_max, p.a_max, p.j_max)

    def add_source(
        self, setup: Setup, m: Master, design: RunDesign = None, scheme: str = "gauss-seidel"
    ) -> Command:
        from cosim.experiment.adapters import ProfileSource

        m.add(ProfileSource(getattr(setup, self.attr), h=setup.h, name="source"))
        return self._path_command(setup, m)

    def move_command(
        self, setup: Setup, profile: Profile, design: RunDesign = None, path: Path | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        import numpy as np

        h = setup.h
        n_move = int(math.ceil(profile.duration / h - 1e-9))
        return profile.evaluate(np.arange(n_move + 1) * h)


class DelayedVariant(Variant):
    """Conventional shaping of s with the scenario's shaper, no compression (ends t_n late)."""

    name = "delayed"
    description = "conventional shaping of s, ends t_n after the unshaped move"
    style = dict(color="tab:brown", lw=1.2, ls="--")
    fig1 = True
    offline = True
    program = True

    def shaper(self, setup: Setup, design: RunDesign = None) -> Shaper:
        return setup.shaper

    def add_source(
        self, setup: Setup, m: Master, design: RunDesign = None, scheme: str = "gauss-seidel"
    ) -> Command:
        import numpy as np

        from cosim.experiment.adapters import ProfileSource
        from zts_fmu.blocks.ztd import delayed_shape

        r = delayed_shape(setup.profile, setup.shaper, setup.h)
        m.add(ProfileSource(samples=np.c_[r.s, r.sd, r.sdd], name="source"))
        return self._path_command(setup, m)

    def move_command(
        self, setup: Setup, profile: Profile, design: RunDesign = None, path: Path | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        from zts_fmu.blocks.ztd import delayed_shape

        r = delayed_shape(profile, self.shaper(setup, design), setup.h)
        return r.s, r.sd, r.sdd


IDENTIFIED = "identified"
"""The design made from the unshaped run's identification (cosim.experiment.designs)."""


@dataclass(frozen=True)
class TAcc:
    """The t_acc a zero-time-delay variant runs with, and what it costs.

    t_acc [s]; delay [s] = max(0, t_n - t_acc), the shaped move's end after the unshaped
    one's; auto: found by zts_fmu.blocks.t_acc.largest_t_acc on the shaped command (else fixed);
    message: the search's one line (or "fixed").
    """

    t_acc: float
    delay: float
    auto: bool
    message: str

    def metrics(self) -> dict:
        return {"t_acc_s": self.t_acc, "delay_s": self.delay, "t_acc_auto": self.auto}


def joint_map_of(setup: Setup, path: Path) -> JointMap:
    """q(S) of a path by IK on a grid (zts_fmu.motion.limits.path_joint_map), once a path."""
    maps = setup.cache.joint_maps
    if id(path) not in maps:
        from zts_fmu.motion.limits import path_joint_map

        maps[id(path)] = (path, path_joint_map(path, setup.kinematics, setup.q_start))
    return maps[id(path)][1]


def sent_map_of(setup: Setup, path: Path) -> CommandMap:
    """How a command along ``path`` reaches the robot: its path map and IK (q(S) once a
    path, ``joint_map_of``) and the rigid-body torque, for the limit check of what is sent
    (zts_fmu.motion.limits.CommandMap)."""
    from zts_fmu.motion.limits import CommandMap

    return CommandMap(path, joint_map_of(setup, path), setup.inverse_dynamics)


def t_acc_for(
    setup: Setup,
    shaper: Shaper,
    profile: Profile | None = None,
    path: Path | None = None,
    fixed: float | None = None,
) -> TAcc:
    """t_acc of ``shaper`` on a move (default: the scenario's line).

    ``fixed`` (a number) or the scenario's ``ztd.t_acc`` when it is a number; with "auto"
    the one search (zts_fmu.blocks.t_acc.largest_t_acc): the largest t_acc in [0, T) whose
    *shaped* command keeps every hard limit (path speed and acceleration, joint speed and
    acceleration, rigid-body torque), checked above t_n on the streaming command too,
    which the clock-driven block runs there. Searched once per shaper, path and move.
    """
    value = setup.t_acc if fixed is None else fixed
    t_n = shaper.duration
    if value != "auto":
        return TAcc(float(value), max(0.0, t_n - float(value)), False, "fixed")
    profile = setup.profile if profile is None else profile
    path = setup.path if path is None else path
    key = (id(shaper), id(path), float(profile.duration))
    if key not in setup.cache.t_acc:
        from zts_fmu.blocks.t_acc import largest_t_acc

        choice = largest_t_acc(profile, shaper, setup.h, setup.limits,
                               sent=sent_map_of(setup, path), streaming=True)  # fmt: skip
        # the shaper and path are kept with the result: their ids stay theirs
        setup.cache.t_acc[key] = (shaper, path, choice)
    choice = setup.cache.t_acc[key][2]
    return TAcc(choice.t_acc, choice.delay, True, choice.message)


class ZtdVariant(Variant):
    """The clock-driven ZeroDelayShaper with its planner in the loop (paper eq. 11-12).

    ``source``: "scenario" (the scenario's shaper), "identified" (designed for the modes
    identification finds on this plant's unshaped run, paper IV-A) or "paper" (the paper's
    SI shaper, IV-B). ``t_acc``: a fixed number, or None for the scenario's ``ztd.t_acc``
    (by default "auto", the largest within the hard limits). Where the limits leave less
    than t_n of compression the command is the offline shaped one with its delay
    (zts_fmu.blocks.ztd.ztd_shape with allow_delay, the exact rule the limits search checked;
    the clock block takes t_acc <= t_n too, but its streaming rule was checked above t_n
    only, so the run keeps the command it checked).
    """

    program = True

    def __init__(
        self,
        name: str,
        description: str,
        style: dict[str, Any],
        source: str = "scenario",
        t_acc: float | None = None,
    ) -> None:
        self.name, self.description, self.style = name, description, style
        self.source = source
        self.fixed_t_acc = t_acc
        self.needs_design = IDENTIFIED if source == "identified" else None
        self.fig1 = source == "scenario"
        self.offline = source in ("scenario", "paper")

    def shaper(self, setup: Setup, design: RunDesign = None) -> Shaper:
        if self.source == "identified":
            return design
        if self.source == "paper":
            from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper

            return Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, name="si (paper)")  # IV-B
        return setup.shaper

    def t_acc(
        self, setup: Setup, shaper: Shaper, profile: Profile | None = None, path: Path | None = None
    ) -> TAcc:
        fixed = self.fixed_t_acc
        if fixed is None and self.source not in ("scenario", "paper"):
            if setup.t_acc != "auto":
                # a fixed scenario t_acc holds for the scenario's shaper; a shaper designed
                # at run time gets one that follows it
                fixed = ztd_t_acc(setup, shaper)
        return t_acc_for(setup, shaper, profile, path, fixed)

    def run_metrics(self, setup: Setup, design: RunDesign = None) -> dict:
        used = self.shaper(setup, design)
        return self.t_acc(setup, used).metrics()

    def add_source(
        self, setup: Setup, m: Master, design: RunDesign = None, scheme: str = "gauss-seidel"
    ) -> Command:
        from cosim.experiment.adapters import ProfilePlanner, ProfileSource
        from zts_fmu.blocks.block import ZeroDelayShaper

        used = self.shaper(setup, design)
        ta = self.t_acc(setup, used)
        if ta.t_acc <= used.duration:
            import numpy as np

            from zts_fmu.blocks.sign_proof import proven_shape

            # a negative impulse only with its proof on this move (zts_fmu.blocks.sign_proof)
            r = proven_shape(setup.profile, used, ta.t_acc, setup.h, setup.limits)
            m.add(ProfileSource(samples=np.c_[r.s, r.sd, r.sdd], name="source"))
            return self._path_command(setup, m)
        # under Jacobi the planner's answer arrives one step late: the block asks one ahead
        latency = 1 if scheme == "jacobi" else 0
        blk = ZeroDelayShaper(
            used, setup.h, ta.t_acc, form="clock", name="source", planner_latency=latency
        )
        blk.begin(setup.profile.duration)
        m.add(blk)
        m.add(ProfilePlanner(setup.profile, name="planner"))
        m.connect("source.tau_request", "planner.tau")
        m.connect("planner.s", "source.s_planner")
        m.connect("planner.s_dot", "source.s_dot_planner")
        return self._path_command(setup, m)

    def move_command(
        self, setup: Setup, profile: Profile, design: RunDesign = None, path: Path | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        from zts_fmu.blocks.sign_proof import proven_shape

        used = self.shaper(setup, design)
        ta = self.t_acc(setup, used, profile, path)
        r = proven_shape(profile, used, ta.t_acc, setup.h, setup.limits)
        return r.s, r.sd, r.sdd


MODE = "mode"
"""The dominant identified mode (frequency, damping) of the unshaped trial move
(cosim.experiment.designs)."""
SETTLE = "settle"
"""The settle-optimal shaper made from the unshaped trial move's measured TCP, polished by
trial moves (cosim.experiment.designs)."""
SETTLE_ROBUST = "settle_robust"
"""The robust settle shaper made from the unshaped trial move and its dominant mode,
widened over the scenario's stated uncertainty (cosim.experiment.designs)."""

SI_MODE_WIDTH = 0.1  # the SI variant's band: the identified frequency +- 10 %
SI_MODE_VTOL = 0.05  # its residual target over that band (paper eq. 9)


class ModeShapedVariant(ZtdVariant):
    """ZTD within the limits with a shaper of ``kind`` designed for the dominant mode.

    ZV, ZVD and EI at the identified frequency and damping (zts_fmu.shaping.design); SI over the
    frequency +- SI_MODE_WIDTH with residual SI_MODE_VTOL, the shortest that meets it.
    """

    def __init__(self, name: str, kind: str, description: str, style: dict[str, Any]) -> None:
        super().__init__(name, description, style, source=MODE)
        self.kind = kind
        self.needs_design = MODE
        self.fig1 = self.offline = False

    def shaper(self, setup: Setup, design: RunDesign = None) -> Shaper:
        made = setup.cache.mode_shapers
        if self.name not in made:
            from zts_fmu.shaping.design import design as make

            f, z = design
            if self.kind == "si":
                band = (f * (1.0 - SI_MODE_WIDTH), f * (1.0 + SI_MODE_WIDTH))
                d = make("si", band=band, zeta=z, vtol=SI_MODE_VTOL, impulses=3)
            else:
                d = make(self.kind, freq=f, zeta=z)
            made[self.name] = d.shaper
        return made[self.name]


class SettleVariant(ZtdVariant):
    """ZTD within the limits with a settle-optimal shaper (LP bisections over every
    positive shaper on a 2 ms grid, from the unshaped trial move's measured trace): for
    the 1 mm band, designed a tracker-noise margin inside it and polished by trial moves
    (cosim.experiment.designs.settle_design_band), for 0.1 mm (``need`` "settle_fine"), or
    robust over the stated uncertainty of the identified mode (``need`` "settle_robust")."""

    def __init__(
        self,
        name: str,
        description: str,
        style: dict[str, Any],
        need: str = SETTLE,
        opt_in: bool = False,
        t_acc: float | None = None,
    ) -> None:
        super().__init__(name, description, style, source=need, t_acc=t_acc)
        self.needs_design = need
        self.fig1 = self.offline = False
        self.opt_in = opt_in

    def shaper(self, setup: Setup, design: RunDesign = None) -> Shaper:
        return design


class JerkTunedVariant(ProfileVariant):
    """A jerk-limited profile tuned to the dominant mode: a/j = 1/f (j = a f), unshaped.

    The acceleration ramps over one period of the mode, which puts the ramp's spectrum
    zero on it; speed and acceleration stay the programmed ones.
    """

    program = False
    shaped = True  # its jerk limit is tuned to the identified mode

    def __init__(self, name: str, description: str, style: dict[str, Any]) -> None:
        super().__init__(name, "jerk_profile", description, style)
        self.needs_design = MODE

    def tuned(self, setup: Setup, design: RunDesign) -> JerkLimitedProfile:
        from zts_fmu.motion.profiles import JerkLimitedProfile, curve_limits

        f, _z = design
        p, L = setup.settings.profile, setup.path.length
        # on a curve, derated for the vector with the tuned jerk itself (j = a_c f), not
        # the jerk_limited variant's j_max: the ramp of one period is what it is tuned for
        v, a = curve_limits("jerk", L, p.v_max, p.a_max, None, setup.path.min_radius,
                            jerk_per_acc=float(f))  # fmt: skip
        return JerkLimitedProfile(L, v, a, a * f)

    def run_metrics(self, setup: Setup, design: RunDesign = None) -> dict:
        return {"j_max": self.tuned(setup, design).jmax}

    def add_source(
        self, setup: Setup, m: Master, design: RunDesign = None, scheme: str = "gauss-seidel"
    ) -> Command:
        from cosim.experiment.adapters import ProfileSource

        m.add(ProfileSource(self.tuned(setup, design), h=setup.h, name="source"))
        return self._path_command(setup, m)


class AxisShapedVariant(Variant):
    """The unshaped joint (or Cartesian) command shaped axis by axis (paper Fig. 1).

    Computed offline once per set-up (zts_fmu.motion.paths.compare_variants) and played back with
    its derivatives (central differences).
    """

    fig1 = True
    offline = True
    uses_baseline = True

    def __init__(self, name: str, description: str, style: dict[str, Any]) -> None:
        self.name, self.description, self.style = name, description, style

    def shaper(self, setup: Setup, design: RunDesign = None) -> Shaper:
        return setup.shaper

    def add_source(
        self, setup: Setup, m: Master, design: RunDesign = None, scheme: str = "gauss-seidel"
    ) -> Command:
        import numpy as np

        from cosim.engine.blocks import Playback

        base = baselines(setup)[self.name]
        qd = np.gradient(base.q, setup.h, axis=0)  # second-order central differences
        qdd = np.gradient(qd, setup.h, axis=0)
        m.add(
            Playback(
                {"q_ref": base.q, "v_ff": qd, "a_ff": qdd, "position": base.positions},
                units={"q_ref": "rad", "v_ff": "rad/s", "a_ff": "rad/s^2", "position": "m"},
                name="command",
            )
        )
        return Command()


class MapVariant(ZtdVariant):
    """A design from the mode map along the path (``shaper.kind = "map"``, ``zts poses``).

    ``design``: "robust" (the robust fixed shaper for the band the path crosses),
    "local" (ZV at the map's mode at the path's end, fixed), "nominal" (the fixed shaper
    the set-up's MapDesign compares with) or "scheduled" (the pose-scheduled shaper,
    docs/ztd-scheduled.md, segment form over the planned profile). The fixed ones run as
    ``ztd`` does (clock-driven, or the offline delayed command where the limits leave
    t_acc <= t_n). With ``ztd.t_acc`` "auto" (the default) each runs at the largest t_acc
    whose *own* shaped command keeps every hard limit (the scheduled one on its scheduled
    command, ``scheduled_t_acc``, t_n the largest met along the move, t_N max r); with a
    fixed number at max(that number, the largest t_n + 20 ms): zero delay.
    """

    opt_in = True

    def __init__(self, name: str, description: str, style: dict[str, Any], design: str) -> None:
        super().__init__(name, description, style, source="map")
        self.design = design
        self.scheduled = design == "scheduled"
        self.fig1 = False
        self.program = False

    def _design(self, setup: Setup):
        if setup.mode_design is None:
            raise VariantError(
                f'variant {self.name!r} needs a mode map: set shaper.kind = "map" '
                "(with shaper.map, or identified in the run)"
            )
        return setup.mode_design

    def shaper(self, setup: Setup, design: RunDesign = None) -> Shaper:
        return getattr(self._design(setup), self.design)

    def _t_max(self, d: MapDesign) -> float:
        """The longest shaper met along the move [s]: t_N max r, or the fixed t_n."""
        if self.scheduled:
            return d.scheduled.duration * max(d.schedule.ratio)
        return getattr(d, self.design).duration

    def t_acc(
        self,
        setup: Setup,
        shaper: Shaper | None = None,
        profile: Profile | None = None,
        path: Path | None = None,
    ) -> TAcc:
        d = self._design(setup)
        if setup.t_acc != "auto":
            from zts_fmu.blocks.t_acc import t_acc_for_shaper

            return TAcc(t_acc_for_shaper(float(setup.t_acc), self._t_max(d)), 0.0, False,
                        "fixed")  # fmt: skip
        if not self.scheduled:
            return t_acc_for(setup, self.shaper(setup) if shaper is None else shaper,
                             profile, path)  # fmt: skip
        return scheduled_t_acc(setup, d)

    def run_metrics(self, setup: Setup, design: RunDesign = None) -> dict:
        return self.t_acc(setup).metrics()

    def add_source(
        self, setup: Setup, m: Master, design: RunDesign = None, scheme: str = "gauss-seidel"
    ) -> Command:
        if not self.scheduled:
            return super().add_source(setup, m, design, scheme)
        from zts_fmu.blocks.scheduling import ScheduledShaper

        d = self._design(setup)
        blk = ScheduledShaper(d.scheduled, d.schedule, setup.h, self.t_acc(setup).t_acc,
                              name="source", allow_delay=True)  # fmt: skip
        blk.load(setup.profile)
        m.add(blk)
        return self._path_command(setup, m)


def scheduled_t_acc(setup: Setup, d: MapDesign) -> TAcc:
    """The largest t_acc whose pose-scheduled command along the scenario's line keeps every
    hard limit (zts_fmu.blocks.scheduling.largest_scheduled_t_acc: the one search on the
    scheduled command, stretched below t_acc = 0 where it must be); searched once a design.

    Raises
    ------
    VariantError
        Not even the most stretched command keeps the limits (the search's message).
    """
    cached = setup.cache.scheduled_t_acc
    if id(d) not in cached:
        from zts_fmu.blocks.scheduling import largest_scheduled_t_acc

        sent = sent_map_of(setup, setup.path)
        choice = largest_scheduled_t_acc(setup.profile, d.scheduled, d.schedule, setup.h,
                                         setup.limits, sent=sent)  # fmt: skip
        cached[id(d)] = (d, choice)
    choice = cached[id(d)][1]
    if not choice.limits_ok:
        raise VariantError(f"ztd_scheduled: {choice.message}")
    return TAcc(choice.t_acc, choice.delay, True, choice.message)


def baselines(setup: Setup) -> dict[str, Fig1Command]:
    """Joint and Cartesian shaping of paper Fig. 1 (zts_fmu.blocks.path_shaping), computed once
    a set-up and shaper.

    The other commands of Fig. 1 run in the loop, so their offline IK is skipped.
    """
    cached = setup.cache.baselines
    if id(setup.shaper) not in cached:
        from zts_fmu.blocks.path_shaping import compare_variants
        from zts_fmu.blocks.t_acc import t_acc_for_shaper

        # the baselines are not compressed: t_acc only has to be valid here
        t_acc = setup.t_acc
        if t_acc == "auto":
            t_acc = t_acc_for_shaper(0.0, setup.shaper.duration)
        on = tuple(v.name for v in VARIANTS.values() if v.uses_baseline)
        made = compare_variants(setup.path, setup.profile, setup.shaper, cast(float, t_acc),
                                setup.h, setup.kinematics, setup.q_start, variants=on)  # fmt: skip
        cached[id(setup.shaper)] = (setup.shaper, made)
    return cached[id(setup.shaper)][1]


VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        ProfileVariant(
            "unshaped",
            "profile",
            "the planned profile (time-optimal under the path limits for the trapezoid)",
            dict(color="0.35", lw=1.4),
            fig1=True,
        ),
        AxisShapedVariant(
            "joint", "the unshaped joint command shaped joint by joint (paper Fig. 1)",
            dict(color="tab:orange", lw=1.2),
        ),
        AxisShapedVariant(
            "cartesian", "the unshaped TCP command shaped axis by axis (paper Fig. 1)",
            dict(color="tab:purple", lw=1.2),
        ),
        DelayedVariant(),
        ZtdVariant(
            "ztd_paper",
            "the paper's experiment: its SI shaper at its fixed t_acc = 0.2 s (IV-C), "
            "whatever the limits",
            dict(color="tab:cyan", lw=1.2, ls="--"),
            source="paper",
            t_acc=0.2,  # paper IV-C
        ),
        ZtdVariant(
            "ztd", "zero time delay within the hard limits: compressed by k, then shaped "
            "(paper eq. 11-12, t_acc auto)",
            dict(color="tab:blue", lw=1.6),
        ),
        ZtdVariant(
            "ztd_identified",
            "zero time delay with a shaper designed for the identified modes (paper IV-A)",
            dict(color="tab:green", lw=1.6),
            source="identified",
        ),
        ProfileVariant(
            "jerk_limited",
            "jerk_profile",
            "a jerk-limited profile with the same speed and acceleration limits",
            dict(color="tab:red", lw=1.2, ls=":"),
        ),
        ModeShapedVariant(
            "zv_identified", "zv", "ZV for the dominant identified mode, t_acc auto",
            dict(color="tab:olive", lw=1.2),
        ),
        ModeShapedVariant(
            "zvd_identified", "zvd", "ZVD for the dominant identified mode, t_acc auto",
            dict(color="tab:olive", lw=1.2, ls="--"),
        ),
        ModeShapedVariant(
            "ei_identified", "ei", "EI for the dominant identified mode, t_acc auto",
            dict(color="tab:pink", lw=1.2),
        ),
        ModeShapedVariant(
            "si_identified", "si", "SI over the dominant identified mode +- 10 %, t_acc auto",
            dict(color="tab:pink", lw=1.2, ls="--"),
        ),
        JerkTunedVariant(
            "jerk_tuned", "jerk-limited with a/j = one period of the dominant mode",
            dict(color="tab:red", lw=1.2, ls="-."),
        ),
        SettleVariant(
            "settle_optimal", "the settle-optimal positive shaper for 1 mm (designed 2.5 "
            "tracker-noise sigmas inside it from a trial move, polished by two more), "
            "t_acc auto",
            dict(color="k", lw=1.6, ls="--"),
        ),
        SettleVariant(
            "settle_optimal_fine",
            "the settle-optimal positive shaper for 0.1 mm, from a trial move polished by "
            "two more",
            dict(color="k", lw=1.2, ls=":"),
            need="settle_fine",
        ),
        SettleVariant(
            "settle_robust",
            "the settle design robust over the stated uncertainty of the identified mode "
            "(frequency x0.8-1.2, damping x0.5-1.5 by default), from one trial move",
            dict(color="tab:gray", lw=1.6, ls="-."),
            need=SETTLE_ROBUST,
        ),
        SettleVariant(
            "settle_anysign", "the settle-optimal shaper with impulses of any sign for 1 mm "
            "(identified mode at rest), proven at load, t_acc 0, from one trial move",
            dict(color="tab:purple", lw=1.6, ls="--"), "settle_anysign", True, 0.0,
        ),
        SettleVariant(
            "settle_anysign_robust", "settle_anysign held over the stated uncertainty of the "
            "identified mode (robust_settle's grid), from one trial move",
            dict(color="tab:purple", lw=1.2, ls="-."), "settle_anysign_robust", True, 0.0,
        ),
        MapVariant(
            "ztd_robust",
            "zero time delay with the shortest shaper meeting 5 % at every pose the path "
            "crosses (mode map)",
            dict(color="tab:olive", lw=1.4), design="robust",
        ),
        MapVariant(
            "ztd_scheduled",
            "zero time delay with impulse times following the mode along the path (mode map)",
            dict(color="tab:cyan", lw=1.6), design="scheduled",
        ),
        MapVariant(
            "ztd_local_zv",
            "zero time delay with ZV at the mode at the path's end (mode map), fixed",
            dict(color="tab:gray", lw=1.2, ls="--"), design="local",
        ),
        MapVariant(
            "ztd_zv",
            "zero time delay with ZV at a reference pose's mode (mode map), fixed",
            dict(color="tab:gray", lw=1.2, ls=":"), design="nominal",
        ),
    )
}  # fmt: skip
"""Variant name -> the object that builds it, in the order tables list them."""


def variant(name: str) -> Variant:
    """The registered variant ``name``; VariantError names the known ones."""
    try:
        return VARIANTS[name]
    except KeyError:
        raise VariantError(f"unknown variant {name!r} (known: {', '.join(VARIANTS)})") from None


def fig1_variants() -> tuple[str, ...]:
    """Variants that are commands of paper Fig. 1 (what ``zts shape`` compares)."""
    return tuple(n for n, v in VARIANTS.items() if v.fig1)


def shape_variants() -> tuple[str, ...]:
    """Variants ``zts shape`` computes offline (Variant.offline), in the registry's order."""
    return tuple(n for n, v in VARIANTS.items() if v.offline)


def program_variants() -> tuple[str, ...]:
    """Variants that can run the scenario's program."""
    return tuple(n for n, v in VARIANTS.items() if v.program)
