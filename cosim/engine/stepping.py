"""The master's step loop: a compiled plan run from t_0, its rows recorded or streamed.

``run_plan`` resets every block and steps until the last step, a block's request to
terminate, or an error. The hot loop (``_step_until_stop``) works on locals only: no
attribute lookup, allocation or scheme test per step. Gauss-Seidel and Jacobi differ only
in the evaluation list ``Master.compile`` builds (``StepPlan.evaluation``), so one loop runs
both; the rare paths (a warning, a terminate request, a failure, handing rows to a sink)
are functions it calls only when they happen.
"""

from __future__ import annotations

import logging
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cosim.engine.topology import WiringError
from zts_fmu.blocks.contract import StepStatus
from zts_fmu.errors import ZtsError

__all__ = [
    "BlockFailure",
    "RunEvent",
    "RunResult",
    "Sink",
    "StepPlan",
    "Evaluation",
    "Copies",
    "run_plan",
]

# the master's log, wherever its loop lives (users filter on this name)
log = logging.getLogger("cosim.engine.master")


class BlockFailure(ZtsError, RuntimeError):
    """A block reported an error (or raised) during the run; names the block and time."""

    def __init__(self, block: str, n: int, t: float, message: str) -> None:
        super().__init__(f"block {block!r} failed at t = {t:.6g} s (step {n}): {message}")
        self.block = block
        self.n = n
        self.t = t
        self.detail = message


@dataclass(frozen=True)
class RunEvent:
    """A logged event: a block warning or error, at step n (t = n h [s])."""

    n: int
    t: float
    block: str
    level: str
    message: str


@dataclass
class RunResult:
    """What a run leaves behind.

    Attributes
    ----------
    t : ndarray, shape (m,), times t_n = n h [s] of the recorded rows
    signals : dict "block.port" -> ndarray (m, size), the recorded values at each t_n
    order : list of block names in the order they were evaluated each step
    scheme : "gauss-seidel" or "jacobi"
    events : list of RunEvent (warnings and the error, if any)
    error : BlockFailure or None; when set, the arrays hold the rows recorded before it
    wall_s : float, wall-clock time of the stepping loop [s]
    stop_reason : str, why the run ended (its last step, a block's terminate request, or
        the error)
    terminated_by : name of the block that asked to end the run, or None
    """

    t: np.ndarray
    signals: dict[str, np.ndarray]
    order: list[str]
    scheme: str
    h: float
    events: list[RunEvent] = field(default_factory=list)
    error: BlockFailure | None = None
    wall_s: float = 0.0
    stop_reason: str = ""
    terminated_by: str | None = None

    @property
    def ok(self) -> bool:
        """True when the run ended without a block error (its last step or a terminate
        request; ``stop_reason`` says which)."""
        return self.error is None

    def __getitem__(self, signal: str) -> np.ndarray:
        try:
            return self.signals[signal]
        except KeyError:
            raise KeyError(
                f"signal {signal!r} was not recorded (recorded: {sorted(self.signals)})"
            ) from None


Sink = Callable[[int, dict[str, np.ndarray]], None]
"""Where ``Master.loop`` hands the recorded rows: sink(row0, {signal: rows})."""

Copies = tuple[tuple[np.ndarray, np.ndarray], ...]
"""(destination, source) port arrays, copied by slice assignment."""

Evaluation = tuple[Copies, Callable[[int], None] | None, str]
"""One entry of StepPlan.evaluation: copies, then compute_outputs(n) (or None), block name."""


@dataclass
class StepPlan:
    """What ``Master.compile`` builds once and ``run_plan`` runs.

    Attributes
    ----------
    order : block names in evaluation order
    scheme : "gauss-seidel" or "jacobi"
    blocks : the blocks in that order (each is reset before a run)
    evaluation : (copies, compute_outputs or None, block name) in order: the copies are
        made, then the block evaluates its feedthrough outputs. Gauss-Seidel: one entry a
        block, its incoming connections as the copies. Jacobi: every source into a
        snapshot, the snapshot into the inputs, then each feedthrough block's evaluation.
    steps : (step, block name, block) of every block in order
    sources : (signal, port array) of every recorded signal
    """

    order: list[str]
    scheme: str
    blocks: list[Any]
    evaluation: list[Evaluation]
    steps: list[tuple[Callable[[int, float], int], str, Any]]
    sources: list[tuple[str, np.ndarray]]


class _SinkFailed(Exception):
    """The sink raised (its error is the cause): not a block's failure."""


class _Recording:
    """The recorded rows: arrays for the whole run, or one block of rows for a sink.

    With a sink, the rows are handed over ``sink_rows`` at a time as the buffer fills
    (``full`` is the buffer row that fills it; -1, never, without a sink) and the rest
    when the run ends.
    """

    def __init__(
        self,
        sources: Sequence[tuple[str, np.ndarray]],
        rows: int,
        sink: Sink | None,
        sink_rows: int,
    ) -> None:
        if sink is not None:
            if isinstance(sink_rows, bool) or not isinstance(sink_rows, int) or sink_rows < 1:
                raise WiringError(f"sink_rows = {sink_rows!r}: it must be an integer >= 1")
            rows = min(rows, sink_rows)  # one block of rows, handed over when full
        self.sink = sink
        self.full = rows - 1 if sink is not None else -1
        self.base = 0  # the step of the buffer's first row
        self.signals: dict[str, np.ndarray] = {}
        self.rows: list[tuple[np.ndarray, np.ndarray]] = []  # (record array, source port)
        for sig, src in sources:
            arr = np.zeros((rows, src.size), dtype=src.dtype)
            self.signals[sig] = arr
            self.rows.append((arr, src))

    def hand_over(self, row0: int, m: int) -> None:
        """The first m buffer rows, rows row0 .. row0 + m - 1 of the run, to the sink."""
        assert self.sink is not None  # only called with one
        try:
            self.sink(row0, {k: v[:m] for k, v in self.signals.items()})
        except Exception as exc:
            raise _SinkFailed() from exc

    def take(self, n: int) -> None:
        """Record row n (the hot loop does the same inline)."""
        row = n - self.base
        for arr, src in self.rows:
            arr[row] = src
        if row == self.full:
            self.hand_over(self.base, self.full + 1)
            self.base += self.full + 1

    def kept(self, rows: int) -> dict[str, np.ndarray]:
        """The first ``rows`` rows of the run, the rest handed to the sink (then none)."""
        if self.sink is None:
            return {k: v[:rows] for k, v in self.signals.items()}
        if rows > self.base:
            self.hand_over(self.base, rows - self.base)
        return {}


class _Run:
    """Where a run stands when the hot loop leaves it (also after an exception)."""

    def __init__(self, plan: StepPlan, h: float, n_steps: int) -> None:
        self.plan, self.h, self.n_steps = plan, h, n_steps
        self.n = 0
        self.last_row = -1  # rows recorded before a failure stay valid
        self.current = "?"  # the block being evaluated or stepped
        self.terminating: list[tuple[str, float | None, str]] = []  # block, valid until, why
        self.early = False  # a block stopped inside the step: no row at its end
        self.events: list[RunEvent] = []
        self.error: BlockFailure | None = None


def _on_status(status: int, block: Any, name: str, n: int, h: float, run: _Run) -> None:
    """A block's step returned a non-OK status: log a warning, note a terminate request,
    or raise the failure."""
    msg = getattr(block, "message", "") or "no message"
    if status == StepStatus.WARNING:
        run.events.append(RunEvent(n, n * h, name, "warning", msg))
        log.warning("block %r at t = %.6g s (step %d): %s", name, n * h, n, msg)
        block.message = ""
    elif status == StepStatus.TERMINATE:
        until = getattr(block, "terminated_at", None)
        run.terminating.append((name, until, msg))
        run.events.append(RunEvent(n + 1, (n + 1) * h, name, "terminate", msg))
    else:
        raise BlockFailure(name, n, n * h, msg)


def _step_until_stop(
    run: _Run, rec: _Recording, progress: Callable[[int, int], None], every: int
) -> None:
    """Evaluate, record and step from t_0 until the last row or a terminate request.

    ``progress(n, n_steps)`` is called at every n that is a multiple of ``every`` (0: never).

    The hot loop: everything it touches per step is a local. Where it stands is left in
    ``run`` and ``rec`` however it ends, an exception included.
    """
    evaluation, steps, h, n_steps = run.plan.evaluation, run.plan.steps, run.h, run.n_steps
    record, full, base = rec.rows, rec.full, 0
    terminating = run.terminating
    next_progress = every or -1  # n >= 1 where it is compared: -1 never matches
    n, last_row, current = 0, -1, "?"
    try:
        while True:
            for cps, compute, current in evaluation:  # noqa: B007 - read on error
                for dst, src in cps:
                    dst[:] = src
                if compute is not None:
                    compute(n)
            row = n - base
            for arr, src in record:
                arr[row] = src
            last_row = n
            if row == full:
                rec.hand_over(base, full + 1)
                base += full + 1
            if n == n_steps:
                return
            for step, current, b in steps:
                status = step(n, h)
                if status:
                    _on_status(status, b, current, n, h, run)
            if terminating:
                return
            n += 1
            if n == next_progress:
                progress(n, n_steps)
                next_progress += every
    finally:
        run.n, run.last_row, run.current, rec.base = n, last_row, current, base


def _no_progress(n: int, n_steps: int) -> None:
    """Stands in for an absent progress callback (never called: ``every`` is 0)."""


def _last_row_after_terminate(
    run: _Run, rec: _Recording, progress: Callable[[int, int], None] | None, progress_every: int
) -> None:
    """After a terminate request at step n: the row at t_{n+1}, from every block that did
    not ask to stop (FMI: no set after discard), unless a block stopped inside the step
    (its outputs at t_{n+1} do not exist)."""
    n, h, terminating = run.n, run.h, run.terminating
    if any(u is not None and u < (n + 1) * h - 1e-6 * h for _, u, _ in terminating):
        run.early = True
        return
    n += 1
    run.n = n
    if progress is not None and progress_every and n % progress_every == 0:
        progress(n, run.n_steps)
    stopped = {b for b, _, _ in terminating}
    for cps, compute, name in run.plan.evaluation:
        run.current = name
        for dst, src in cps:
            dst[:] = src
        if compute is not None and name not in stopped:
            compute(n)
    rec.take(n)
    run.last_row = n


def _failure(exc: Exception, block: str, n: int, h: float) -> BlockFailure:
    """A block's exception as the run's failure, naming the block and the step."""
    if isinstance(exc, BlockFailure):
        return exc
    if isinstance(exc, ZtsError):
        return BlockFailure(block, n, n * h, str(exc))
    return BlockFailure(block, n, n * h, f"{type(exc).__name__}: {exc}")


def _terminate_reason(run: _Run) -> str:
    n, h = run.n, run.h
    parts = []
    for b, until, msg in run.terminating:
        at = f" at t = {until:.6g} s" if until is not None else ""
        parts.append(f"block {b!r} requested to terminate{at}: {msg}")
    where = (
        f"rows kept up to t = {n * h:.6g} s (step {n}; the block did not reach the end of "
        "the step)"
        if run.early
        else f"rows kept up to t = {n * h:.6g} s (step {n})"
    )
    return "; ".join(parts) + "; " + where


def _stop_reason(run: _Run) -> str:
    """Why the run ended (logged when it is not its last step)."""
    error = run.error
    if error is not None:
        run.events.append(RunEvent(error.n, error.t, error.block, "error", error.detail))
        log.error("%s", error)
        return f"error: {error}"
    if run.terminating:
        reason = _terminate_reason(run)
        log.info("%s", reason)
        return reason
    return f"completed {run.n_steps} steps (t = {run.n_steps * run.h:.6g} s)"


def run_plan(
    plan: StepPlan,
    h: float,
    n_steps: int,
    *,
    progress: Callable[[int, int], None] | None = None,
    progress_every: int = 0,
    sink: Sink | None = None,
    sink_rows: int = 4096,
) -> RunResult:
    """Reset every block of the plan and run n_steps steps of h [s]; rows at t_0 .. t_N.

    The arguments are those of ``Master.loop``, which checks ``n_steps``.
    """
    rec = _Recording(plan.sources, n_steps + 1, sink, sink_rows)
    for b in plan.blocks:
        b.reset()
    run = _Run(plan, h, n_steps)
    # n % progress_every == 0, counted (an int: its multiples are those of its size)
    every = abs(progress_every) if progress is not None and progress_every else 0
    t0 = _time.perf_counter()
    try:
        _step_until_stop(run, rec, progress or _no_progress, every)
        if run.terminating:
            _last_row_after_terminate(run, rec, progress, progress_every)
    except _SinkFailed as exc:
        raise exc.__cause__ from None  # type: ignore[misc]
    except Exception as exc:  # a block raised: stop, name it, keep the rows so far
        run.error = _failure(exc, run.current, run.n, h)
    wall = _time.perf_counter() - t0
    stop_reason = _stop_reason(run)
    kept = run.last_row + 1  # rows recorded before a failure stay valid
    try:
        signals = rec.kept(kept)
    except _SinkFailed as exc:
        raise exc.__cause__ from None  # type: ignore[misc]
    return RunResult(
        t=np.arange(kept) * h,
        signals=signals,
        order=list(plan.order),
        scheme=plan.scheme,
        h=h,
        events=run.events,
        error=run.error,
        wall_s=wall,
        stop_reason=stop_reason,
        terminated_by=run.terminating[0][0] if run.terminating and run.error is None else None,
    )
