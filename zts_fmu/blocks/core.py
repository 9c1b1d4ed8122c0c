"""ctypes binding of the C zero-time-delay core (zts_fmu/c/ztd_core.c), compiled on demand.

The core is compiled once per source version, compiler and flag set (the file name holds
a hash of all three) with the machine's C compiler into a private cache directory
(``$ZTS_CACHE_DIR``, else ``$XDG_CACHE_HOME/zts``, else ``~/.cache/zts``; created 0700)
and loaded with ctypes. A cached library that belongs to someone else or that others can
write is refused, never loaded. The compiler helpers (zts_fmu.toolchain) build the FMUs
(zts_fmu.fmu) too.

Examples
--------
>>> from zts_fmu.shaping.shaper import Shaper, PAPER_SI_AMPLITUDES, PAPER_SI_TIMES
>>> core = CCore(Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES), step=1e-3, t_acc=0.2,
...              move_duration=1.0, profile="quintic")
>>> s, s_dot, s_ddot, done = core.run_exact(1000)
>>> float(s[-1]), bool(done[-1])
(1.0, True)
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from zts_fmu.errors import ZtsError
from zts_fmu.shaping.shaper import Shaper
from zts_fmu.toolchain import (
    C_SOURCE_DIR,
    CCompilerError,
    cached_library,
)

if TYPE_CHECKING:
    from zts_fmu.blocks.scheduling import TimeSchedule

__all__ = [
    "MAX_IMPULSES",
    "MAX_BUFFER",
    "PROFILES",
    "T_ACC_FIXED",
    "T_ACC_AUTO",
    "AUTO_SEARCH",
    "CoreParameterError",
    "core_library",
    "CCore",
]


MAX_IMPULSES = 32  # ZTD_MAX_IMPULSES in ztd_core.h
MAX_BUFFER = 4096  # ZTD_MAX_BUFFER in ztd_core.h
MAX_SCHEDULE = 64  # ZTD_MAX_SCHEDULE in ztd_core.h

PROFILES = {"external": 0, "quintic": 1, "trapezoid": 2}

T_ACC_FIXED = 0  # ZTD_T_ACC_FIXED: t_acc as given
T_ACC_AUTO = 1  # ZTD_T_ACC_AUTO: the t_acc search at ztd_init

# The auto search's settings in ztd_core.h (ZTD_AUTO_*, ZTD_LIMIT_RTOL); they must be
# zts_fmu.blocks.t_acc.largest_t_acc's defaults for both to find the same t_acc (a test checks).
AUTO_SEARCH = {"scan": 32, "tol": 1e-4, "min_compressed_steps": 10, "min_samples": 400}
LIMIT_RTOL = 1e-6


class CoreParameterError(ZtsError, ValueError):
    """The C core rejected a parameter set (the message names the value)."""


class _Params(ctypes.Structure):
    _fields_ = [
        ("step_size", ctypes.c_double),
        ("t_acc", ctypes.c_double),
        ("move_duration", ctypes.c_double),
        ("ramp_fraction", ctypes.c_double),
        ("profile", ctypes.c_int),
        ("n_impulses", ctypes.c_int),
        ("A", ctypes.c_double * MAX_IMPULSES),
        ("t", ctypes.c_double * MAX_IMPULSES),
        ("planner_latency", ctypes.c_int),
        ("n_schedule", ctypes.c_int),
        ("schedule_s", ctypes.c_double * MAX_SCHEDULE),
        ("schedule_r", ctypes.c_double * MAX_SCHEDULE),
        ("t_acc_mode", ctypes.c_int),
        ("path_length", ctypes.c_double),
        ("v_path_max", ctypes.c_double),
        ("a_path_max", ctypes.c_double),
    ]


class _Output(ctypes.Structure):
    _fields_ = [
        ("s", ctypes.c_double),
        ("s_dot", ctypes.c_double),
        ("s_ddot", ctypes.c_double),
        ("tau_request", ctypes.c_double),
        ("done", ctypes.c_int),
        ("sample", ctypes.c_int),
        ("sample_value", ctypes.c_double),
        ("sample_ds", ctypes.c_double),
    ]


class _Core(ctypes.Structure):
    _fields_ = [
        ("p", _Params),
        ("k", ctypes.c_double),
        ("inv_k", ctypes.c_double),
        ("n", ctypes.c_int64),
        ("n_done", ctypes.c_int64),
        ("moving", ctypes.c_int),
        ("L", ctypes.c_int),
        ("m", ctypes.c_int * MAX_IMPULSES),
        ("w", (ctypes.c_double * 12) * MAX_IMPULSES),
        ("y", ctypes.c_double * MAX_BUFFER),
        ("hd", ctypes.c_double * MAX_BUFFER),
        ("y_rest", ctypes.c_double),
        ("y_first", ctypes.c_double),
        ("clamp_first", ctypes.c_int64),
        ("clamp_last", ctypes.c_int64),
        ("corrected_last", ctypes.c_int64),
        ("hd_saved_n", ctypes.c_int64),
        ("hd_saved", ctypes.c_double),
        ("out", _Output),
        ("r", ctypes.c_double),
        ("r_max", ctypes.c_double),
        ("rho", ctypes.c_double),
        ("sched_j", ctypes.c_int),
        ("kT_h", ctypes.c_double),
        ("sched_g", ctypes.c_double * MAX_SCHEDULE),
        ("t_acc", ctypes.c_double),
        ("delay", ctypes.c_double),
        ("auto_evals", ctypes.c_int),
        ("peak_path_speed", ctypes.c_double),
        ("peak_path_acc", ctypes.c_double),
    ]


_LIB: ctypes.CDLL | None = None


def core_library() -> ctypes.CDLL:
    """The compiled core, built into the cache on first use and loaded once per process."""
    global _LIB
    if _LIB is not None:
        return _LIB
    lib = cached_library("ztd_core", C_SOURCE_DIR / "ztd_core.c", C_SOURCE_DIR / "ztd_core.h")
    core_p = ctypes.POINTER(_Core)
    lib.ztd_init.argtypes = [core_p, ctypes.POINTER(_Params), ctypes.c_char_p, ctypes.c_size_t]
    lib.ztd_init.restype = ctypes.c_int
    lib.ztd_reset.argtypes = [core_p, ctypes.c_double]
    lib.ztd_reset.restype = None
    lib.ztd_start.argtypes = [core_p]
    lib.ztd_start.restype = None
    lib.ztd_step.argtypes = [core_p, ctypes.c_double, ctypes.c_double]
    lib.ztd_step.restype = None
    lib.ztd_core_sizeof.argtypes = []
    lib.ztd_core_sizeof.restype = ctypes.c_size_t
    lib.ztd_default_params.argtypes = [ctypes.POINTER(_Params)]
    lib.ztd_default_params.restype = None
    dp = ctypes.POINTER(ctypes.c_double)
    lib.ztd_auto_t_acc.argtypes = [
        ctypes.POINTER(_Params), dp, ctypes.POINTER(ctypes.c_int), dp, dp, ctypes.c_char_p,
        ctypes.c_size_t,
    ]  # fmt: skip
    lib.ztd_auto_t_acc.restype = ctypes.c_int
    if lib.ztd_core_sizeof() != ctypes.sizeof(_Core):
        raise CCompilerError(
            f"ztd_core is {lib.ztd_core_sizeof()} bytes in C but {ctypes.sizeof(_Core)} in "
            "the ctypes mirror: update zts_fmu/blocks/core.py to match ztd_core.h"
        )
    _LIB = lib
    return lib


class CCore:
    """One instance of the C core.

    Parameters
    ----------
    shaper : Shaper, at most MAX_IMPULSES impulses
    step : float > 0, step h [s]
    t_acc : float, 0 <= t_acc < move_duration [s] (paper eq. 11 generalised: the move
        ends at T - t_acc + t_n, a delay of max(0, t_n - t_acc)); or "auto" (built-in
        profiles, fixed shaper): the largest t_acc whose shaped command keeps the path
        limits below, found by the core at construction (``ztd_auto_t_acc``)
    move_duration : float > 0, T of the unshaped move [s]
    profile : {"quintic", "trapezoid", "external"} or 0/1/2
    ramp_fraction : float in (0, 0.5], trapezoid ramp time over T
    planner_latency : int >= 0, external profile: steps from a tau_request to its answer
    schedule : zts_fmu.blocks.scheduling.TimeSchedule or None, a pose schedule of the impulse
        times (exact form only, docs/ztd-scheduled.md)
    path_length : float > 0, path length L [m] (auto: path speed is L dS/dt)
    v_path_max, a_path_max : float > 0 or None, path speed [m/s] and acceleration [m/s^2]
        limits of the auto search (None: not limited; at least one with "auto")

    Raises
    ------
    CoreParameterError
        The core's own validation message, naming the bad value.
    """

    def __init__(
        self,
        shaper: Shaper,
        *,
        step: float,
        t_acc: float | str,
        move_duration: float,
        profile: str | int = "quintic",
        ramp_fraction: float = 0.25,
        planner_latency: int = 0,
        schedule: TimeSchedule | None = None,
        path_length: float = 1.0,
        v_path_max: float | None = None,
        a_path_max: float | None = None,
    ) -> None:
        self._lib = core_library()
        if isinstance(profile, str):
            if profile not in PROFILES:
                raise CoreParameterError(
                    f"profile = {profile!r}: it must be one of {sorted(PROFILES)}"
                )
            profile = PROFILES[profile]
        amps = list(shaper.amplitudes)
        times = list(shaper.times)
        if len(amps) > MAX_IMPULSES:
            raise CoreParameterError(
                f"shaper has {len(amps)} impulses: the C core holds at most {MAX_IMPULSES}"
            )
        p = _Params()
        p.step_size = float(step)
        if isinstance(t_acc, str):
            if t_acc != "auto":
                raise CoreParameterError(f"t_acc = {t_acc!r}: it must be a number [s] or 'auto'")
            p.t_acc_mode = T_ACC_AUTO
            p.t_acc = 0.0
        else:
            p.t_acc_mode = T_ACC_FIXED
            p.t_acc = float(t_acc)
        p.path_length = float(path_length)
        p.v_path_max = 0.0 if v_path_max is None else float(v_path_max)
        p.a_path_max = 0.0 if a_path_max is None else float(a_path_max)
        p.move_duration = float(move_duration)
        p.ramp_fraction = float(ramp_fraction)
        p.profile = int(profile)
        p.n_impulses = len(amps)
        p.planner_latency = int(planner_latency)
        for i, (a, t) in enumerate(zip(amps, times, strict=True)):
            p.A[i] = a
            p.t[i] = t
        if schedule is not None:
            if len(schedule.sigma) > MAX_SCHEDULE:
                raise CoreParameterError(
                    f"schedule has {len(schedule.sigma)} knots: the C core holds {MAX_SCHEDULE}"
                )
            p.n_schedule = len(schedule.sigma)
            for j, (sg, r) in enumerate(zip(schedule.sigma, schedule.ratio, strict=True)):
                p.schedule_s[j] = sg
                p.schedule_r[j] = r
        self.params = p
        self._core = _Core()
        self._msg = ctypes.create_string_buffer(256)
        st = self._lib.ztd_init(ctypes.byref(self._core), ctypes.byref(p), self._msg, 256)
        if st != 0:
            raise CoreParameterError(self._msg.value.decode())
        self._ref = ctypes.byref(self._core)
        self._out = self._core.out

    @classmethod
    def from_params(cls, params: _Params) -> CCore:
        """Bypass the Python-side checks: pass a raw parameter struct to ztd_init."""
        obj = cls.__new__(cls)
        obj._lib = core_library()
        obj.params = params
        obj._core = _Core()
        obj._msg = ctypes.create_string_buffer(256)
        st = obj._lib.ztd_init(ctypes.byref(obj._core), ctypes.byref(params), obj._msg, 256)
        if st != 0:
            raise CoreParameterError(obj._msg.value.decode())
        obj._ref = ctypes.byref(obj._core)
        obj._out = obj._core.out
        return obj

    @property
    def k(self) -> float:
        """Time scale (T - t_acc) / T (paper eq. 11)."""
        return float(self._core.k)

    @property
    def t_acc(self) -> float:
        """The t_acc in effect [s]: as given, or the one the auto search found."""
        return float(self._core.t_acc)

    @property
    def delay(self) -> float:
        """max(0, t_n - t_acc) [s]: how much later than the unshaped move the shaped one ends."""
        return float(self._core.delay)

    @property
    def auto_evals(self) -> int:
        """Shaped commands the auto search evaluated (0 with a fixed t_acc): its cost."""
        return int(self._core.auto_evals)

    @property
    def auto_peaks(self) -> tuple[float, float]:
        """Auto: (path speed [m/s], acceleration [m/s^2]) peaks of the shaped command at t_acc."""
        return float(self._core.peak_path_speed), float(self._core.peak_path_acc)

    def reset(self, s_rest: float = 0.0) -> None:
        """At rest before any move, output s_rest."""
        self._lib.ztd_reset(self._ref, float(s_rest))

    def start(self) -> None:
        """Begin a move at the current sample."""
        self._lib.ztd_start(self._ref)

    def step(self, s_planner: float = 0.0, s_dot_planner: float = 0.0) -> None:
        """Advance one step h (the inputs matter only with the external profile)."""
        self._lib.ztd_step(self._ref, s_planner, s_dot_planner)

    def sample_status(self) -> int:
        """The newest planner sample: 0 OK, 1 clamped, 2 not finite, 3 clamped as the
        run of clamped samples before it (ztd_core.h)."""
        return int(self._core.out.sample)

    def outputs(self) -> tuple[float, float, float, float, bool]:
        """(s, s_dot [1/s], s_ddot [1/s^2], tau_request [s], done) of the current sample."""
        o = self._core.out
        return o.s, o.s_dot, o.s_ddot, o.tau_request, bool(o.done)

    def run_exact(self, n_samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """S_0..S_{n-1} of a move started now with the built-in profile.

        Returns
        -------
        s, s_dot [1/s], s_ddot [1/s^2], done (bool) : arrays of n_samples
        """
        out = np.empty((n_samples, 4))
        self.start()
        o = self._core.out
        for n in range(n_samples):
            if n:
                self._lib.ztd_step(self._ref, 0.0, 0.0)
            out[n] = (o.s, o.s_dot, o.s_ddot, o.done)
        return out[:, 0], out[:, 1], out[:, 2], out[:, 3].astype(bool)

    def run_streaming(
        self, planner: Callable[[float], tuple[float, float]], n_samples: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """S_0..S_{n-1} of a move driven through the planner's clock.

        Parameters
        ----------
        planner : tau [s] -> (s(tau), ds/dtau [1/s]), asked at the core's tau_request
        n_samples : number of shaped samples

        The planner's answers reach the core ``planner_latency`` steps after the request
        (a queue); before the first one arrives the planner answers at rest, at tau = 0.

        Returns
        -------
        s, s_dot, s_ddot, done, tau : arrays of n_samples; tau[m] is the planner time
        announced at sample m
        """
        out = np.empty((n_samples, 5))
        latency = int(self.params.planner_latency)
        self.start()
        o = self._core.out
        pending = [planner(0.0)] * latency  # the planner at rest until answers arrive
        for m in range(n_samples):
            tau = o.tau_request
            pending.append(planner(tau))
            y, d = pending.pop(0)
            self._lib.ztd_step(self._ref, y, d)
            out[m] = (o.s, o.s_dot, o.s_ddot, o.done, tau)
        return out[:, 0], out[:, 1], out[:, 2], out[:, 3].astype(bool), out[:, 4]
