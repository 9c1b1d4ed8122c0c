"""The fixed-step co-simulation master over blocks that follow zts_fmu.blocks.contract.

One step of the master at t_n = n h (sampled data, zero-order hold):

    Gauss-Seidel (default): for each block in feedthrough order, copy its connected
        inputs from the sources' outputs, then let it evaluate its feedthrough outputs;
        record; then step every block from t_n to t_{n+1}.
    Jacobi: copy every connection from the outputs as they stand at the start of the
        step (feedthrough outputs still hold their value from t_{n-1}), then evaluate,
        record and step.

A connection whose source output is state-only carries the same value under both
schemes; only a connection from a feedthrough output sees the one-step coupling delay of
Jacobi. The order used is recorded in the result.
"""

from __future__ import annotations

import logging
import os
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from zts_fmu.blocks.contract import StepStatus, port_dtype, step_size_problem
from zts_fmu.checks import finite_positive
from zts_fmu.errors import ZtsError

_B = TypeVar("_B")  # a block: anything with the contract's attributes

__all__ = [
    "Master",
    "RunResult",
    "RunEvent",
    "WiringError",
    "BlockFailure",
    "GAUSS_SEIDEL",
    "JACOBI",
]

log = logging.getLogger("cosim.engine.master")

GAUSS_SEIDEL = "gauss-seidel"
JACOBI = "jacobi"


class WiringError(ZtsError, ValueError):
    """A connection or block set-up is invalid; the message names the ports involved."""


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


_DIMENSIONLESS = {"1", "rad"}  # SI: the radian is a dimensionless derived unit


def _units_compatible(a: str, b: str) -> bool:
    """Equal units, an unspecified one, or two dimensionless ones."""
    return not a or not b or a == b or (a in _DIMENSIONLESS and b in _DIMENSIONLESS)


def _port_type(port) -> str:
    return getattr(port, "type", "Float64")


def _check_port_array(block: str, port: str, arr, spec=None) -> None:
    # the loop copies into and out of these arrays in place for the whole run
    want = port_dtype(_port_type(spec)) if spec is not None else np.dtype(np.float64)
    if not (
        isinstance(arr, np.ndarray) and arr.dtype == want and arr.flags.c_contiguous
        and arr.ndim == 1
    ):  # fmt: skip
        raise WiringError(
            f"port {block}.{port} is not a contiguous 1-D {want} array "
            f"(got {type(arr).__name__} {getattr(arr, 'dtype', '')}): the contract needs one"
        )


def _stopped(name: str, terminating) -> bool:
    # a block that asked to terminate is not evaluated again (FMI: no set after discard)
    return bool(terminating) and any(b == name for b, _, _ in terminating)


def _terminate_reason(terminating, n: int, h: float, *, early: bool) -> str:
    parts = []
    for b, until, msg in terminating:
        at = f" at t = {until:.6g} s" if until is not None else ""
        parts.append(f"block {b!r} requested to terminate{at}: {msg}")
    where = (
        f"rows kept up to t = {n * h:.6g} s (step {n}; the block did not reach the end of "
        "the step)"
        if early
        else f"rows kept up to t = {n * h:.6g} s (step {n})"
    )
    return "; ".join(parts) + "; " + where


Sink = Callable[[int, dict[str, np.ndarray]], None]
"""Where ``Master.loop`` hands the recorded rows: sink(row0, {signal: rows})."""


class _SinkFailed(Exception):
    """The sink raised (its error is the cause): not a block's failure."""


def _hand_over(sink: Sink, row0: int, signals: dict[str, np.ndarray], m: int) -> None:
    try:
        sink(row0, {k: v[:m] for k, v in signals.items()})
    except Exception as exc:
        raise _SinkFailed() from exc


@dataclass
class _Plan:
    """What ``Master.compile`` builds once and ``Master.loop`` runs."""

    order: list[str]
    blocks: list
    gs_plan: list
    jacobi: list
    evals: list
    steps: list
    sources: list


def _split(ref: str) -> tuple[str, str]:
    if not isinstance(ref, str) or ref.count(".") < 1:
        raise WiringError(f"port reference {ref!r} must be 'block.port'")
    block, port = ref.split(".", 1)
    return block, port


class Master:
    """A fixed-step master over contract blocks (Python blocks and FMU blocks alike).

    Parameters
    ----------
    h : float > 0, communication step [s]
    scheme : "gauss-seidel" (feedthrough order, no coupling delay) or "jacobi"

    Examples
    --------
    >>> m = Master(0.001)                                    # doctest: +SKIP
    >>> m.add(shaper); m.add(plant)                          # doctest: +SKIP
    >>> m.connect("shaper.s", "plant.u"); m.record("plant.y")  # doctest: +SKIP
    >>> res = m.run(1000)                                    # doctest: +SKIP
    >>> m.close()        # or: with Master(0.001) as m: ...  # doctest: +SKIP

    ``run`` is ``compile`` (check, order, step plan, once) then ``loop`` (reset and step);
    a caller that runs one wiring several times compiles once and loops.
    """

    def __init__(self, h: float, *, scheme: str = GAUSS_SEIDEL) -> None:
        finite_positive(h, "step h", WiringError, "s")
        if scheme not in (GAUSS_SEIDEL, JACOBI):
            raise WiringError(f"scheme {scheme!r}: use {GAUSS_SEIDEL!r} or {JACOBI!r}")
        self.h = float(h)
        self.scheme = scheme
        self.ssp: Any = None  # the SspSystem of a master made by from_ssp
        self.stop_time: float | None = None  # the SSD's stop time (from_ssp) [s]
        self.blocks: dict[str, Any] = {}  # duck-typed: anything with the block contract
        self.connections: list[tuple[str, str, str, str]] = []  # src, sport, dst, dport
        self.recorded: list[str] = []
        self.order: list[str] | None = None
        self._plan: _Plan | None = None
        self._cleanup: list[Callable[[], None]] = []  # run by close() after the blocks

    # ---------------------------------------------------------------- wiring
    def add(self, block: _B) -> _B:
        """Add a block (anything with the contract's attributes); returns it."""
        name = getattr(block, "name", None)
        if not isinstance(name, str) or not name or "." in name:
            raise WiringError(f"block name {name!r}: it must be a non-empty string without '.'")
        if name in self.blocks:
            raise WiringError(f"block name {name!r} is used twice")
        for attr in ("input_ports", "output_ports", "feedthrough", "inputs", "outputs"):
            if not hasattr(block, attr):
                raise WiringError(
                    f"block {name!r} has no {attr!r}: it does not follow the contract"
                )
        self.blocks[name] = block
        self.order = None
        self._plan = None
        return block

    def connect(self, src: str, dst: str) -> None:
        """Connect output 'block.port' to input 'block.port' (checked in ``check``)."""
        sb, sp = _split(src)
        db, dp = _split(dst)
        self.connections.append((sb, sp, db, dp))
        self.order = None
        self._plan = None

    def record(self, *signals: str) -> None:
        """Record outputs (or inputs) 'block.port' at every t_n."""
        for s in signals:
            _split(s)
            if s not in self.recorded:
                self.recorded.append(s)
                self._plan = None

    # ---------------------------------------------------------------- checks
    def _port(self, block: str, port: str, kind: str, ref: str):
        if block not in self.blocks:
            raise WiringError(f"{ref}: no block named {block!r} (blocks: {sorted(self.blocks)})")
        b = self.blocks[block]
        table = b.output_ports if kind == "output" else b.input_ports
        if port not in table:
            raise WiringError(
                f"{ref}: block {block!r} has no {kind} port {port!r} ({kind}s: {sorted(table)})"
            )
        return table[port]

    def check(self) -> list[str]:
        """Check every connection and find the evaluation order; returns it.

        Raises
        ------
        WiringError
            Naming the ports: unknown block or port, size or unit mismatch, an input
            connected twice, an unconnected input without a default, a recorded signal
            that does not exist, or an algebraic loop (a cycle of feedthrough paths).
        """
        driven: dict[tuple[str, str], tuple[str, str]] = {}
        for sb, sp, db, dp in self.connections:
            ref = f"connection {sb}.{sp} -> {db}.{dp}"
            so = self._port(sb, sp, "output", ref)
            di = self._port(db, dp, "input", ref)
            if so.size != di.size:
                raise WiringError(
                    f"{ref}: size mismatch, output {sb}.{sp} has {so.size} entries, "
                    f"input {db}.{dp} has {di.size}"
                )
            if _port_type(so) != _port_type(di):
                raise WiringError(
                    f"{ref}: type mismatch, output {sb}.{sp} is {_port_type(so)}, "
                    f"input {db}.{dp} is {_port_type(di)}"
                )
            if not _units_compatible(so.unit, di.unit):
                raise WiringError(
                    f"{ref}: unit mismatch, output {sb}.{sp} is in {so.unit!r}, "
                    f"input {db}.{dp} in {di.unit!r}"
                )
            if (db, dp) in driven:
                other = driven[(db, dp)]
                raise WiringError(
                    f"input {db}.{dp} is connected twice: from {other[0]}.{other[1]} "
                    f"and from {sb}.{sp}"
                )
            driven[(db, dp)] = (sb, sp)
        for bname, b in self.blocks.items():
            for pname, port in b.input_ports.items():
                if (bname, pname) not in driven and port.default is None:
                    raise WiringError(
                        f"input {bname}.{pname} is not connected and has no default value"
                    )
            for out, ins in b.feedthrough.items():
                if out not in b.output_ports:
                    raise WiringError(
                        f"block {bname!r} declares feedthrough of unknown output {out!r}"
                    )
                for i in ins:
                    if i not in b.input_ports:
                        raise WiringError(
                            f"block {bname!r}: feedthrough output {out!r} names unknown input {i!r}"
                        )
        for s in self.recorded:
            bn, pn = _split(s)
            if bn not in self.blocks:
                raise WiringError(f"recorded signal {s}: no block named {bn!r}")
            b = self.blocks[bn]
            if pn not in b.output_ports and pn not in b.input_ports:
                raise WiringError(f"recorded signal {s}: block {bn!r} has no port {pn!r}")
        self._check_algebraic_loops(driven)
        self.order = self._block_order(driven)
        return list(self.order)

    def _check_algebraic_loops(self, driven) -> None:
        # Port graph: output (B, y) depends on output (A, x) when y is feedthrough of an
        # input of B driven by A.x. A cycle there has no evaluation order at all.
        deps: dict[tuple[str, str], list[tuple[str, str]]] = {}
        for bname, b in self.blocks.items():
            for out, ins in b.feedthrough.items():
                deps[(bname, out)] = [driven[(bname, i)] for i in ins if (bname, i) in driven]
        state: dict[tuple[str, str], int] = {}

        def visit(node, stack):
            state[node] = 1
            stack.append(node)
            for src in deps.get(node, ()):
                if state.get(src) == 1:
                    cyc = stack[stack.index(src) :] + [src]
                    path = " <- ".join(f"{b}.{p}" for b, p in cyc)
                    raise WiringError(f"algebraic loop through feedthrough outputs: {path}")
                if state.get(src) is None:
                    visit(src, stack)
            stack.pop()
            state[node] = 2

        for node in deps:
            if state.get(node) is None:
                visit(node, [])

    def _block_order(self, driven) -> list[str]:
        # Block A must run before block B when B reads an output of A that A computes
        # from its own inputs in the same step (a feedthrough output). Other connections
        # only set a preference (data-flow order reads better in logs), never a constraint.
        names = list(self.blocks)
        hard: dict[str, set[str]] = {n: set() for n in names}
        soft: dict[str, set[str]] = {n: set() for n in names}
        for (db, _dp), (sb, sp) in driven.items():
            if sb == db:
                continue
            soft[db].add(sb)
            if sp in self.blocks[sb].feedthrough:
                hard[db].add(sb)
        order: list[str] = []
        done: set[str] = set()
        pending = list(names)
        while pending:
            ready = [n for n in pending if hard[n] <= done]
            if not ready:
                raise WiringError(
                    "blocks " + ", ".join(pending) + " depend on each other's feedthrough "
                    "outputs in a cycle (no port-level loop): split a block so that "
                    "its outputs can be evaluated in one pass"
                )
            preferred = [n for n in ready if soft[n] <= done]
            pick = (preferred or ready)[0]
            order.append(pick)
            done.add(pick)
            pending.remove(pick)
        return order

    # ---------------------------------------------------------------- run
    def compile(self) -> list[str]:
        """Check the wiring and build the step plan once; returns the evaluation order.

        Every block with a ``prepare(connected, used, scheme)`` method is told which of its
        inputs are connected, which of its outputs are connected or recorded, and the
        scheme (an FMU block skips the transfers nobody needs). ``loop`` runs the plan; a
        change of the wiring (``add``, ``connect``, ``record``) asks for a new compile.
        """
        for name, block in self.blocks.items():  # a block built for one step: once, here
            problem = step_size_problem(name, getattr(block, "step_size", None), self.h)
            if problem:
                raise WiringError(problem)
        order = self.check()
        blocks = [self.blocks[n] for n in order]
        incoming: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {n: [] for n in order}
        for sb, sp, db, dp in self.connections:
            _check_port_array(db, dp, self.blocks[db].inputs[dp], self.blocks[db].input_ports[dp])
            _check_port_array(
                sb, sp, self.blocks[sb].outputs[sp], self.blocks[sb].output_ports[sp]
            )
            incoming[db].append((self.blocks[db].inputs[dp], self.blocks[sb].outputs[sp]))
        sources = []
        for sig in self.recorded:
            bn, pn = _split(sig)
            b = self.blocks[bn]
            if pn in b.outputs:
                src, port = b.outputs[pn], b.output_ports[pn]
            else:
                src, port = b.inputs[pn], b.input_ports[pn]
            _check_port_array(bn, pn, src, port)
            sources.append((sig, src))
        # Copies are slice assignments between the arrays the blocks own and never rebind
        # (zts_fmu.blocks.contract): measured faster than np.copyto or ctypes.memmove for the
        # small vectors ports carry.
        plan = []  # Gauss-Seidel: per block in order, its copies, then its evaluation
        for b, name in zip(blocks, order, strict=True):
            ft = bool(b.feedthrough)
            cps = tuple(incoming[name])
            if cps or ft:
                plan.append((cps, b.compute_outputs if ft else None, name))
        all_copies = [p for name in order for p in incoming[name]]
        connected: dict[str, set[str]] = {name: set() for name in order}
        used: dict[str, set[str]] = {name: set() for name in order}
        for sb, sp, db, dp in self.connections:
            connected[db].add(dp)
            used[sb].add(sp)
        for sig in self.recorded:
            bn, pn = _split(sig)
            used[bn].add(pn)
        for b in blocks:
            prepare = getattr(b, "prepare", None)
            if prepare is not None:  # lets an FMU skip transfers nobody needs
                prepare(
                    connected=frozenset(connected[b.name]),
                    used=frozenset(used[b.name]),
                    scheme=self.scheme,
                )
        self._plan = _Plan(
            order=list(order),
            blocks=blocks,
            gs_plan=plan,
            # Jacobi: every source into a snapshot first, then the snapshot into the inputs
            jacobi=[(dst, src, np.empty_like(src)) for dst, src in all_copies],
            evals=[(b.compute_outputs, b.name) for b in blocks if b.feedthrough],
            steps=[(b.step, b.name, b) for b in blocks],
            sources=sources,
        )
        return list(order)

    def run(
        self,
        n_steps: int,
        *,
        progress: Callable[[int, int], None] | None = None,
        progress_every: int = 0,
        sink: Sink | None = None,
        sink_rows: int = 4096,
    ) -> RunResult:
        """Compile, reset every block and run n_steps steps (``compile`` then ``loop``)."""
        self.compile()
        return self.loop(
            n_steps,
            progress=progress,
            progress_every=progress_every,
            sink=sink,
            sink_rows=sink_rows,
        )

    def loop(
        self,
        n_steps: int,
        *,
        progress: Callable[[int, int], None] | None = None,
        progress_every: int = 0,
        sink: Sink | None = None,
        sink_rows: int = 4096,
    ) -> RunResult:
        """Reset every block and run n_steps steps of the compiled plan; rows at t_0 .. t_N.

        Parameters
        ----------
        n_steps : int >= 0, number of steps; N + 1 rows are recorded
        progress : callable(n, n_steps) or None, called every ``progress_every`` steps
        sink : callable(row0, {signal: rows}) or None: the recorded rows are handed to it
            ``sink_rows`` at a time (views, valid during the call; the rest when the run
            ends, also after a block failure) and not kept, so memory does not grow with
            the run; ``RunResult.signals`` is then empty. An error of the sink ends the
            run and is raised as it is.

        Returns
        -------
        RunResult
            With ``error`` set (and the rows recorded so far) if a block failed, and
            ``stop_reason`` saying why the run ended: its last step, a block's request
            to terminate (the rows up to the last time every block is valid at), or the
            error.
        """
        if isinstance(n_steps, bool) or not isinstance(n_steps, int | np.integer) or n_steps < 0:
            raise WiringError(f"n_steps = {n_steps!r}: it must be an integer >= 0")
        if self._plan is None or self.order is None:
            self.compile()
        p = self._plan
        assert p is not None  # compiled just above
        n_steps = int(n_steps)
        h = self.h
        rows = n_steps + 1
        if sink is not None:
            if isinstance(sink_rows, bool) or not isinstance(sink_rows, int) or sink_rows < 1:
                raise WiringError(f"sink_rows = {sink_rows!r}: it must be an integer >= 1")
            rows = min(rows, sink_rows)  # one block of rows, handed over when full
        base = 0  # the step of the buffer's first row
        signals: dict[str, np.ndarray] = {}
        rec: list[tuple[np.ndarray, np.ndarray]] = []  # (record array, source port)
        for sig, src in p.sources:
            arr = np.zeros((rows, src.size), dtype=src.dtype)
            signals[sig] = arr
            rec.append((arr, src))
        gs = self.scheme == GAUSS_SEIDEL
        plan, jac, evals, steps = p.gs_plan, p.jacobi, p.evals, p.steps
        events: list[RunEvent] = []
        error: BlockFailure | None = None
        for b in p.blocks:
            b.reset()
        n = 0
        last_row = -1
        current = "?"
        stop_reason = ""
        terminating: list[tuple[str, float | None, str]] = []  # block, valid until, why
        t0 = _time.perf_counter()
        try:
            while True:
                if gs:
                    for cps, compute, current in plan:  # noqa: B007 - read on error
                        for dst, src in cps:
                            dst[:] = src
                        if compute is not None and not _stopped(current, terminating):
                            compute(n)
                else:
                    for _dst, src, tmp in jac:
                        tmp[:] = src
                    for dst, _src, tmp in jac:
                        dst[:] = tmp
                    for compute, current in evals:  # noqa: B007 - read on error
                        if not _stopped(current, terminating):
                            compute(n)
                row = n - base
                for arr, src in rec:
                    arr[row] = src
                last_row = n
                if sink is not None and row == rows - 1:
                    _hand_over(sink, base, signals, rows)
                    base += rows
                if terminating:
                    break
                if n == n_steps:
                    stop_reason = f"completed {n_steps} steps (t = {n_steps * h:.6g} s)"
                    break
                for step, current, b in steps:
                    status = step(n, h)
                    if status:
                        msg = getattr(b, "message", "") or "no message"
                        if status == StepStatus.WARNING:
                            events.append(RunEvent(n, n * h, current, "warning", msg))
                            log.warning(
                                "block %r at t = %.6g s (step %d): %s", current, n * h, n, msg
                            )
                            b.message = ""
                        elif status == StepStatus.TERMINATE:
                            until = getattr(b, "terminated_at", None)
                            terminating.append((current, until, msg))
                            events.append(RunEvent(n + 1, (n + 1) * h, current, "terminate", msg))
                        else:
                            raise BlockFailure(current, n, n * h, msg)
                if terminating and any(
                    u is not None and u < (n + 1) * h - 1e-6 * h for _, u, _ in terminating
                ):
                    # a block stopped inside the step: its outputs at t_{n+1} do not exist
                    stop_reason = _terminate_reason(terminating, n, h, early=True)
                    break
                n += 1
                if terminating:
                    stop_reason = _terminate_reason(terminating, n, h, early=False)
                if progress is not None and progress_every and n % progress_every == 0:
                    progress(n, n_steps)
        except _SinkFailed as exc:
            raise exc.__cause__ from None  # type: ignore[misc]
        except BlockFailure as exc:
            error = exc
        except ZtsError as exc:
            error = BlockFailure(current, n, n * h, str(exc))
        except Exception as exc:  # a block raised: stop, name it, keep the rows so far
            error = BlockFailure(current, n, n * h, f"{type(exc).__name__}: {exc}")
        wall = _time.perf_counter() - t0
        if error is not None:
            events.append(RunEvent(error.n, error.t, error.block, "error", error.detail))
            log.error("%s", error)
            stop_reason = f"error: {error}"
        elif terminating:
            log.info("%s", stop_reason)
        kept = last_row + 1  # rows recorded before a failure stay valid
        if sink is not None:
            if kept > base:
                try:
                    _hand_over(sink, base, signals, kept - base)
                except _SinkFailed as exc:
                    raise exc.__cause__ from None  # type: ignore[misc]
            signals = {}
        t = np.arange(kept) * h
        return RunResult(
            t=t,
            signals={k: v[:kept] for k, v in signals.items()},
            order=list(p.order),
            scheme=self.scheme,
            h=h,
            events=events,
            error=error,
            wall_s=wall,
            stop_reason=stop_reason,
            terminated_by=terminating[0][0] if terminating and error is None else None,
        )

    # ---------------------------------------------------------------- life cycle
    def close(self) -> None:
        """Close every block that has a ``close`` method (FMUs free their instances)."""
        errors = []
        for name, b in self.blocks.items():
            close = getattr(b, "close", None)
            if close is None:
                continue
            try:
                close()
            except Exception as exc:  # close the others anyway, then say which failed
                errors.append(f"{name}: {exc}")
        self._plan = None
        while self._cleanup:
            self._cleanup.pop()()
        if errors:
            raise ZtsError("closing blocks failed: " + "; ".join(errors))

    @classmethod
    def from_ssp(
        cls, path: str | os.PathLike[str], *, h: float | None = None, scheme: str = GAUSS_SEIDEL
    ) -> Master:
        """A master over an SSP 1.0 archive's FMUs, wired and parameterised as the SSD says.

        Parameters
        ----------
        path : the .ssp archive
        h : communication step [s]; default: the SSD's fixed-step annotation, else the FMUs'
            common default-experiment step (an error if they differ)
        scheme : "gauss-seidel" or "jacobi"

        Returns
        -------
        Master, with ``ssp`` (the SspSystem, cosim.engine.ssp) and ``stop_time``; every
        connected output is recorded as "component.variable". ``close()`` (or ``with``) frees
        the FMUs and removes the extracted archive.
        """
        import shutil
        import tempfile

        from cosim.engine.ssp import read_ssp, ssp_blocks, ssp_step, wire_ssp

        tmp = tempfile.mkdtemp(prefix="zts-ssp-")
        blocks: list[Any] = []
        try:
            sysd = read_ssp(path, extract_to=tmp)
            blocks = ssp_blocks(path, sysd, tmp)
            m = cls(ssp_step(path, sysd, blocks, h), scheme=scheme)
            for blk in blocks:
                m.add(blk)
            wire_ssp(m, path, sysd)
            m.ssp = sysd
            m.stop_time = sysd.stop_time
            m._cleanup.append(lambda: shutil.rmtree(tmp, ignore_errors=True))
            return m
        except BaseException:
            for blk in blocks:
                blk.close()
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    def __enter__(self) -> Master:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
