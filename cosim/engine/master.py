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

import os
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from cosim.engine.stepping import (
    BlockFailure,
    Evaluation,
    RunEvent,
    RunResult,
    Sink,
    StepPlan,
    run_plan,
)
from cosim.engine.topology import (
    WiringError,
    block_order,
    check_wiring,
    port_type,
    split_ref,
)
from zts_fmu.blocks.contract import port_dtype, step_size_problem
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

GAUSS_SEIDEL = "gauss-seidel"
JACOBI = "jacobi"

def _check_port_array(block: str, port: str, arr: Any, spec: Any = None) -> None:
    # the loop copies into and out of these arrays in place for the whole run
    want = port_dtype(port_type(spec)) if spec is not None else np.dtype(np.float64)
    if not (
        isinstance(arr, np.ndarray) and arr.dtype == want and arr.flags.c_contiguous
        and arr.ndim == 1
    ):  # fmt: skip
        raise WiringError(
            f"port {block}.{port} is not a contiguous 1-D {want} array "
            f"(got {type(arr).__name__} {getattr(arr, 'dtype', '')}): the contract needs one"
        )


Incoming = dict[str, list[tuple[np.ndarray, np.ndarray]]]
"""Block name -> its (input array, source output array) connections."""

# The evaluation lists of the two schemes (cosim.engine.stepping.StepPlan.evaluation).
# Copies are slice assignments between the arrays the blocks own and never rebind
# (zts_fmu.blocks.contract): measured faster than np.copyto or ctypes.memmove for the
# small vectors ports carry.


def _gauss_seidel(blocks: list[Any], incoming: Incoming) -> list[Evaluation]:
    """Per block in order: its incoming copies, then its feedthrough evaluation."""
    plan = []
    for b in blocks:
        ft = bool(b.feedthrough)
        cps = tuple(incoming[b.name])
        if cps or ft:
            plan.append((cps, b.compute_outputs if ft else None, b.name))
    return plan


def _jacobi(blocks: list[Any], incoming: Incoming) -> list[Evaluation]:
    """Every source into a snapshot first, then the snapshot into the inputs, then every
    feedthrough evaluation: each input sees the outputs as they stood at the step's start."""
    pairs = [p for b in blocks for p in incoming[b.name]]
    snapshot = [(dst, src, np.empty_like(src)) for dst, src in pairs]
    plan: list[Evaluation] = []
    if snapshot:  # named "?": a copy is no block's doing
        plan.append((tuple((tmp, src) for _dst, src, tmp in snapshot), None, "?"))
        plan.append((tuple((dst, tmp) for dst, _src, tmp in snapshot), None, "?"))
    plan += [((), b.compute_outputs, b.name) for b in blocks if b.feedthrough]
    return plan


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
        self._plan: StepPlan | None = None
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
        sb, sp = split_ref(src)
        db, dp = split_ref(dst)
        self.connections.append((sb, sp, db, dp))
        self.order = None
        self._plan = None

    def record(self, *signals: str) -> None:
        """Record outputs (or inputs) 'block.port' at every t_n."""
        for s in signals:
            split_ref(s)
            if s not in self.recorded:
                self.recorded.append(s)
                self._plan = None

    # ---------------------------------------------------------------- checks
    def check(self) -> list[str]:
        """Check every connection and find the evaluation order; returns it.

        Raises
        ------
        WiringError
            Naming the ports: unknown block or port, size or unit mismatch, an input
            connected twice, an unconnected input without a default, a recorded signal
            that does not exist, or an algebraic loop (a cycle of feedthrough paths)
            (cosim.engine.topology).
        """
        driven = check_wiring(self.blocks, self.connections, self.recorded)
        self.order = block_order(self.blocks, driven)
        return list(self.order)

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
        incoming = self._incoming(order)
        sources = self._sources()
        self._prepare(blocks)
        self._plan = StepPlan(
            order=list(order),
            scheme=self.scheme,
            blocks=blocks,
            evaluation=(
                _gauss_seidel(blocks, incoming)
                if self.scheme == GAUSS_SEIDEL
                else _jacobi(blocks, incoming)
            ),
            steps=[(b.step, b.name, b) for b in blocks],
            sources=sources,
        )
        return list(order)

    def _incoming(self, order: list[str]) -> Incoming:
        """Per block in order, its (input array, source output array) connections."""
        incoming: Incoming = {n: [] for n in order}
        for sb, sp, db, dp in self.connections:
            _check_port_array(db, dp, self.blocks[db].inputs[dp], self.blocks[db].input_ports[dp])
            _check_port_array(
                sb, sp, self.blocks[sb].outputs[sp], self.blocks[sb].output_ports[sp]
            )
            incoming[db].append((self.blocks[db].inputs[dp], self.blocks[sb].outputs[sp]))
        return incoming

    def _sources(self) -> list[tuple[str, np.ndarray]]:
        """Every recorded signal with the port array it is recorded from."""
        sources = []
        for sig in self.recorded:
            bn, pn = split_ref(sig)
            b = self.blocks[bn]
            if pn in b.outputs:
                src, port = b.outputs[pn], b.output_ports[pn]
            else:
                src, port = b.inputs[pn], b.input_ports[pn]
            _check_port_array(bn, pn, src, port)
            sources.append((sig, src))
        return sources

    def _prepare(self, blocks: list[Any]) -> None:
        """Tell each block with ``prepare`` what is connected, used and the scheme."""
        connected: dict[str, set[str]] = {b.name: set() for b in blocks}
        used: dict[str, set[str]] = {b.name: set() for b in blocks}
        for sb, sp, db, dp in self.connections:
            connected[db].add(dp)
            used[sb].add(sp)
        for sig in self.recorded:
            bn, pn = split_ref(sig)
            used[bn].add(pn)
        for b in blocks:
            prepare = getattr(b, "prepare", None)
            if prepare is not None:  # lets an FMU skip transfers nobody needs
                prepare(
                    connected=frozenset(connected[b.name]),
                    used=frozenset(used[b.name]),
                    scheme=self.scheme,
                )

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
            error. The loop itself is cosim.engine.stepping.run_plan.
        """
        if isinstance(n_steps, bool) or not isinstance(n_steps, int | np.integer) or n_steps < 0:
            raise WiringError(f"n_steps = {n_steps!r}: it must be an integer >= 0")
        if self._plan is None or self.order is None:
            self.compile()
        assert self._plan is not None  # compiled just above
        return run_plan(
            self._plan,
            self.h,
            int(n_steps),
            progress=progress,
            progress_every=progress_every,
            sink=sink,
            sink_rows=sink_rows,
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
        cls, path: str | os.PathLike[str], *, h: float | None = None, scheme: str = GAUSS_SEIDEL,
        validate_fmus: bool = True,
    ) -> Master:
        """A master over an SSP archive's FMUs, wired and parameterised as the SSD says.

        Parameters
        ----------
        path : the .ssp archive
        h : communication step [s]; default: the SSD's fixed-step annotation, else the FMUs'
            common default-experiment step (an error if they differ)
        scheme : "gauss-seidel" or "jacobi"
        validate_fmus : bool, refuse an FMU whose modelDescription fails fmpy's validation
            (False: run it, with a warning)

        Returns
        -------
        Master, with ``ssp`` (the SspSystem, cosim.engine.ssp) and ``stop_time``; every
        connected output is recorded as "component.variable" (nested components are
        "sub/component"), the top-level system's outputs as "system.connector".
        ``close()`` (or ``with``) frees the FMUs and removes the extracted archive.
        """
        import shutil
        import tempfile

        from cosim.engine.ssp import (
            SystemConnectors,
            read_ssp,
            ssp_blocks,
            ssp_step,
            wire_ssp,
        )

        tmp = tempfile.mkdtemp(prefix="zts-ssp-")
        blocks: list[Any] = []
        try:
            sysd = read_ssp(path, extract_to=tmp)
            blocks = ssp_blocks(path, sysd, tmp, validate=validate_fmus)
            m = cls(ssp_step(path, sysd, blocks, h), scheme=scheme)
            for blk in blocks:
                m.add(blk)
            boundary = None
            if sysd.boundary:  # the top-level system's own connectors, named after it
                boundary = sysd.system_name.replace(".", "_") or "system"
                while boundary in m.blocks:
                    boundary += "_"
                m.add(SystemConnectors(boundary, sysd.boundary))
            wire_ssp(m, path, sysd, boundary)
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
