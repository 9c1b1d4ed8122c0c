"""The clock-driven form of the zero-time-delay shaper block: the streaming rule.

Difference equation (docs/ztd-discrete.md, streaming rule; k = (T - t_acc) / T, paper
eq. 11): the block asks the planner for s and ds/dtau at tau_n = n h / k (a speed override
of 1/k), keeps the samples in a ring buffer of m_N + 2 entries and outputs
S_n = sum_i A_i p_i, p_i the cubic Hermite interpolant of the samples at n h - t_i. With a
planner latency L it announces tau_{n+L} at step n and consumes y_n then; until the first
answer it holds y_0. State: the step count, the ring buffer and ``SampleChecks``.

Wiring::

    s_planner, s_dot_planner -> [ClockShaper] -> s, s_dot, s_ddot, done (feedthrough)
                       [ClockShaper] -> tau                (state only)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from zts_fmu.blocks.common import (
    SAMPLE_TOL,
    TAccArg,
    ZtdBlockBase,
    format_number,
    scalar_ports,
)
from zts_fmu.blocks.contract import Port, StepStatus
from zts_fmu.blocks.sign_proof import has_negative, refuse_negative
from zts_fmu.blocks.ztd import ZtdError, impulse_grid, streaming_weights
from zts_fmu.shaping.shaper import Shaper

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from zts_fmu.motion.paths import Path
    from zts_fmu.motion.profiles import Profile

__all__ = ["ClockShaper", "ClockState", "SampleChecks"]


@dataclass
class SampleChecks:
    """Bookkeeping of the planner-sample checks (docs/ztd-discrete.md); None: no such sample.

    y_first : sample 0 of the running move
    clamp_first, clamp_last : first and last sample of the latest run of clamped samples
    corrected_last : latest sample clamped or held (not taken as it came)
    hd_saved_n, hd_saved : the sample whose evaluation limited the slope of the one before
        it, and that slope as it was (undone when the sample is evaluated again)
    """

    y_first: float = 0.0
    clamp_first: int | None = None
    clamp_last: int | None = None
    corrected_last: int | None = None
    hd_saved_n: int | None = None
    hd_saved: float = 0.0

    def clear(self) -> None:
        self.clamp_first = self.clamp_last = self.corrected_last = self.hd_saved_n = None


@dataclass(frozen=True)
class ClockState:
    """A snapshot of the clock form: step count, outputs, ring buffer and sample checks."""

    n: int
    s: float
    sd: float
    sdd: float
    done: bool
    y: tuple[float, ...]
    hd: tuple[float, ...]
    checks: SampleChecks


class ClockShaper(ZtdBlockBase):
    """Zero-time-delay shaper that drives its planner's clock (streaming rule).

    Parameters
    ----------
    shaper : Shaper, impulses A_i > 0 at t_i [s]
    h : float > 0, step [s]
    t_acc : float [s] with 0 <= t_acc < T (the move ends at T - t_acc + t_n, a delay
        ``delay`` = max(0, t_n - t_acc)), or a callable ``policy(T) -> t_acc`` called at
        each begin(T). Not "auto": the limits search needs the planned profile, which this
        form does not see; a policy can run ``largest_t_acc`` on the planner's profile
    planner_latency : int >= 0, steps between announcing a planner time and receiving its
        answer (0: the same step, a Gauss-Seidel master; 1: a Jacobi importer such as
        libcosim). The block announces tau_{n+L} at step n.
    name : str, block name

    Raises
    ------
    ZtdError, ShaperError
        Bad step, shaper or latency, a negative or non-finite t_acc, or "auto".
    """

    form = "clock"
    rule = "streaming"

    def __init__(
        self,
        shaper: Shaper,
        h: float,
        t_acc: TAccArg,
        *,
        planner_latency: int = 0,
        name: str = "ztd_shaper",
    ) -> None:
        if isinstance(t_acc, str) and t_acc == "auto":
            # the search needs the planned profile, which this form only sees sample by sample
            raise ZtdError(
                "t_acc = 'auto' needs the planned profile, which the clock form does not see: "
                "use the segment form, or pass a policy(T) -> t_acc that runs "
                "zts_fmu.blocks.t_acc.largest_t_acc on the planner's profile"
            )
        if has_negative(shaper) if isinstance(shaper, Shaper) else False:
            raise refuse_negative(shaper, "needs a planned segment (the segment form) or a "
                                  "built-in profile (the C core) for its proof: the clock "
                                  "form sees its planner one sample at a time")  # fmt: skip
        outputs = scalar_ports()
        outputs["tau_request"] = Port(1, unit="s", description="planner time to evaluate now")
        inputs = {
            "s_planner": Port(1, default=(0.0,), unit="1", description="planner s(tau)"),
            "s_dot_planner": Port(1, default=(0.0,), unit="1/s", description="planner ds/dtau"),
        }
        feedthrough: dict[str, tuple[str, ...]] = {
            key: ("s_planner", "s_dot_planner") for key in ("s", "s_dot", "s_ddot", "done")
        }
        super().__init__(
            shaper, h, t_acc, name=name, inputs=inputs, outputs=outputs,
            feedthrough=feedthrough, planner_latency=planner_latency,
        )  # fmt: skip
        self.path = None
        self.kinematics = None
        self.profile = None
        ms, _ = impulse_grid(self.shaper, self.h)
        self._m = ms
        self._len = max(ms) + 2  # ring length L = m_N + 2
        # Hermite weights per impulse, fixed at construction (u does not change with n).
        self._w = streaming_weights(self.shaper, self.h)
        self._y = [0.0] * self._len  # ring of samples y_m
        self._hd = [0.0] * self._len  # ring of h d_m (h times the compressed slope)
        self._checks = SampleChecks()
        self._sample_status = StepStatus.OK  # what the newest planner sample looked like
        self._sample_message = ""
        self._edge_message = ""  # a begin() ignored while a move runs (a warning)

    def load(
        self, profile: Profile, *, path: Path | None = None, q_warm: ArrayLike | None = None
    ) -> None:
        """Not this form: the segment form loads a planned move."""
        raise ZtdError("load() is the segment form; the clock form starts with begin(T)")

    def begin(self, duration: float) -> None:
        """Start a move of planned duration T [s] (validates t_acc).

        Raises
        ------
        ZtdError
            A non-finite or non-positive T, or t_acc outside [0, T).
        """
        T = self._checked_duration(duration)
        t_acc = self._resolve_t_acc(T, T)
        if self._loaded and self.n > 0 and not self.done:
            # a drive does not jump back to the start of a path mid-move (as the FMU's start)
            self._edge_message = (
                f"t = {self.n * self.h!r} s (step {self.n}): a new move (T = {T!r} s) was "
                "begun while the move is still running: it is ignored"
            )
            return
        self._begin(T, t_acc)
        self.outputs["tau_request"][0] = self.tau_next()

    def _begin(self, T: float, t_acc: float) -> None:
        self._checks.clear()
        super()._begin(T, t_acc)

    # ---- streaming rule -----------------------------------------------------------------
    def tau_next(self) -> float:
        """Planner time [s] to announce at the current step.

        With planner latency L this is tau_{n+L}: the push() L steps later needs its answer
        (L = 0: the next push() itself).
        """
        tau = (self.n + self.planner_latency) * self.h * self._inv_k
        return tau if tau < self.duration else self.duration

    def push(self, s_tau: float, sd_tau: float) -> bool:
        """Take the planner's answer due now and shape one step.

        The answer due at step n is s and ds/dtau at the tau_next() announced L steps
        before (L = planner_latency; with L = 0 the one just read); at steps n < L no
        answer is due and the inputs are ignored except at n = 0 (the planner at rest).
        Returns True with the sample at which the move is done. Reads ``self.s``,
        ``self.sd``, ``self.sdd`` afterwards; the samples match
        ``ztd_shape(..., rule="streaming", planner_latency=L)``. ``self.status`` says
        whether the sample was taken as it came (StepStatus.OK), clamped
        (WARNING) or not finite (ERROR), with ``self.message``.
        """
        self._shape_sample(self.n, s_tau, sd_tau)
        self.status = self._clock_status()
        self.n += 1
        return self.done

    def _store_sample(self, n: int, s_tau: float, sd_tau: float) -> None:
        """Check sample n, write it into the ring, limit slopes around a corrected one."""
        L = self._len
        y = self._y
        hd = self._hd
        ck = self._checks
        if ck.hd_saved_n == n:  # evaluated again: undo what the last evaluation did
            hd[(n - 1) % L] = ck.hd_saved
            ck.hd_saved_n = None
        status = StepStatus.OK
        if n < self.planner_latency:  # no answer yet: the planner at rest at y_0
            if n > 0:
                s_tau = y[0]
            sd_tau = 0.0
        else:
            status, s_tau, sd_tau = self._check_sample(n, s_tau, sd_tau)
        corrected = status != StepStatus.OK
        if corrected:
            status = self._report_clamp_runs_once(n, status)
        elif ck.clamp_last == n:
            ck.clamp_last = None
        self._sample_status = status
        if n * self.h * self._inv_k >= self.duration:
            sd_tau = 0.0  # the planner is at rest once tau reaches T
        if n == 0:  # samples before the start: the planner at rest at y_0
            for i in range(L):
                y[i] = s_tau
                hd[i] = 0.0
            ck.y_first = s_tau
        slot = n % L
        y[slot] = s_tau
        hd[slot] = self.h * (sd_tau * self._inv_k)
        if n > 0:
            # around a corrected sample (slope 0) limit the neighbours' slopes to 3 times
            # the rise of their interval (Fritsch-Carlson): the Hermite pieces stay monotonic
            prev = (n - 1) % L
            bound = 3.0 * (y[slot] - y[prev])
            if corrected:
                ck.hd_saved = hd[prev]
                ck.hd_saved_n = n
                if hd[prev] > bound:
                    hd[prev] = bound
                ck.corrected_last = n
            else:
                if ck.corrected_last == n:
                    ck.corrected_last = None
                if ck.corrected_last == n - 1 and hd[slot] > bound:
                    hd[slot] = bound
        else:
            ck.corrected_last = 0 if corrected else None

    def _shape_sample(self, n: int, s_tau: float, sd_tau: float) -> None:
        self._store_sample(n, s_tau, sd_tau)
        L = self._len
        y = self._y
        hd = self._hd
        S = 0.0
        dS = 0.0
        ddS = 0.0
        for i in range(self._ni):
            a_i = self._a[i]
            w = self._w[i]
            # Held samples before the start sit in slots not yet overwritten: j >= n - L + 1.
            j = n - self._m[i] - 1
            ja = j % L
            jb = (j + 1) % L
            yj, dj, yk, dk = y[ja], hd[ja], y[jb], hd[jb]
            S += a_i * (w[0] * yj + w[1] * dj + w[2] * yk + w[3] * dk)
            dS += a_i * (w[4] * yj + w[5] * dj + w[6] * yk + w[7] * dk)
            ddS += a_i * (w[8] * yj + w[9] * dj + w[10] * yk + w[11] * dk)
        self.s = S
        self.sd = dS
        self.sdd = ddS
        self.done = n >= self.n_done

    def _report_clamp_runs_once(self, n: int, status: int) -> int:
        """A run of clamped samples warns at its first sample only (as ZTD_SAMPLE_HELD);
        re-evaluating one sample gives the same answer."""
        ck = self._checks
        if status == StepStatus.WARNING:
            if ck.clamp_last != n:
                if ck.clamp_last != n - 1:
                    ck.clamp_first = n
                ck.clamp_last = n
            if ck.clamp_first != n:
                return StepStatus.OK
        elif ck.clamp_last == n:
            ck.clamp_last = None
        return status

    def _check_sample(self, n: int, s_tau: float, sd_tau: float) -> tuple[int, float, float]:
        """Planner sample n as the drive takes it: (status, s, ds/dtau) (as ztd_core.c).

        Not finite: an error, the previous sample held with slope 0. Outside
        [s_0 - 1e-9, 1 + 1e-9] or backwards by more than 1e-9: a warning, clamped to
        [y_{n-1}, 1] with slope 0, so that S stays monotonic and inside [0, 1].
        """
        tol = SAMPLE_TOL
        num = format_number
        if not (math.isfinite(s_tau) and math.isfinite(sd_tau)):
            held = 0.0 if n == 0 else self._y[(n - 1) % self._len]
            self._sample_message = (
                f"t = {num(n * self.h)} s (step {n}): s_planner = {num(s_tau)}, "
                f"s_dot_planner = {num(sd_tau)}: the planner's answer must be finite"
            )
            return StepStatus.ERROR, held, 0.0
        if n == 0:
            if -tol <= s_tau <= 1.0 + tol:
                return StepStatus.OK, s_tau, sd_tau
            clamped = 0.0 if s_tau < 0.0 else 1.0
        else:
            prev = self._y[(n - 1) % self._len]
            if self._checks.y_first - tol <= s_tau <= 1.0 + tol and s_tau >= prev - tol:
                return StepStatus.OK, s_tau, sd_tau
            clamped = prev if s_tau < prev else min(s_tau, 1.0)
        self._sample_message = (
            f"t = {num(n * self.h)} s (step {n}): s_planner = {num(s_tau)} is outside "
            f"[s_0 - 1e-9, 1 + 1e-9] or runs backwards by more than 1e-9; clamped to "
            f"{num(clamped)}"
        )
        return StepStatus.WARNING, clamped, 0.0

    # ---- block contract (zts_fmu.blocks.contract) ----------------------------------------------
    def reset(self) -> None:
        """Back to step 0 of begin(T): ``outputs["tau_request"]`` holds the planner time of
        step 0; set s_planner and s_dot_planner, then ``compute_outputs(0)``."""
        self._check_reset()
        self.n = 0
        self._checks.clear()
        self.done = False
        self.outputs["tau_request"][0] = self.tau_next()

    def compute_outputs(self, n: int) -> None:
        """Shape step n from the planner's answer in s_planner and s_dot_planner.

        Idempotent for the same inputs (the newest sample only overwrites its own slot).
        """
        self._shape_sample(
            self.n, float(self.inputs["s_planner"][0]), float(self.inputs["s_dot_planner"][0])
        )
        self._write_scalars()

    def step(self, n: int, h: float) -> int:
        """Advance to step n + 1 (contract step); returns a StepStatus, never raises."""
        self.n += 1
        self.outputs["tau_request"][0] = self.tau_next()
        return self._clock_status()

    def _clock_status(self) -> int:
        """The worst of the consumed sample's status and an ignored begin(), with message."""
        status = self._sample_status
        message = self._sample_message if status else ""
        if self._edge_message:
            if status == StepStatus.OK:
                status = StepStatus.WARNING
                message = self._edge_message
            self._edge_message = ""
        self._sample_status = StepStatus.OK
        if status:
            self.message = message
        return status

    # ---- state --------------------------------------------------------------------------
    def get_state(self) -> ClockState:
        """A snapshot of the discrete state (step count, ring buffer, sample checks)."""
        return ClockState(
            self.n, self.s, self.sd, self.sdd, self.done, tuple(self._y), tuple(self._hd),
            replace(self._checks),
        )  # fmt: skip

    def set_state(self, state: ClockState) -> None:
        """Restore a snapshot from ``get_state`` (same move begun)."""
        self.n = state.n
        self.s, self.sd, self.sdd, self.done = state.s, state.sd, state.sdd, state.done
        self._y[:] = state.y
        self._hd[:] = state.hd
        self._checks = replace(state.checks)
