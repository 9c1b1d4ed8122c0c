"""FMI 2.0 / 3.0 FMUs as blocks of the master (through fmpy): co-simulation FMUs directly,
Model Exchange FMUs under an integrator (cosim.engine.me_stepping).

An FMU maps onto the block contract directly (zts_fmu.blocks.contract): the master writes the
input port arrays, which are views of ctypes buffers; for an FMU with feedthrough
outputs ``compute_outputs`` pushes them and reads the outputs at t_n (the FMU evaluates
feedthrough on get), ``step`` pushes the inputs, calls doStep from t_n = n h and reads the
outputs. Before a run the master says which inputs it drives and which outputs it reads
(``prepare``), so transfers nobody needs are skipped.

The ports, their types and feedthrough come from the modelDescription
(cosim.engine.fmu_variables); every type is a parameter too. The FMI standard is chosen
once, at instantiation: a back end (cosim.engine.fmi_backends) holds the functions of its
standard and the buffers values travel in, the block never tests the version.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import tempfile
from collections.abc import Mapping
from collections.abc import Set as AbstractSet
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from cosim.engine.fmi_backends import BACKENDS, ValueGroup, parameter_group
from cosim.engine.fmu_variables import (
    FmuError,
    FmuVar,
    fmu_ports,
    parameter_values,
    port_start,
    port_type_of,
)
from cosim.engine.me_stepping import ME_BACKENDS, SOLVERS
from zts_fmu.blocks.contract import Port, StepStatus

log = logging.getLogger("cosim.engine.fmu_block")

__all__ = ["FmuBlock", "FmuError", "fmu_ports", "port_type_of"]


def _model_description(path: str, validate: bool) -> Any:
    """fmpy's reading of the modelDescription; with ``validate`` False a description that
    fails fmpy's validation is read anyway, its problems logged as a warning."""
    from fmpy import read_model_description

    try:
        return read_model_description(path)
    except Exception as exc:
        if validate:
            raise FmuError(f"cannot read the model description of {path!r}: {exc}") from exc
        try:
            md = read_model_description(path, validate=False)
        except Exception as exc2:
            raise FmuError(f"cannot read the model description of {path!r}: {exc2}") from exc2
        log.warning("FMU %r: its modelDescription fails validation, run anyway: %s", path,
                    " ".join(str(exc).split()))  # fmt: skip
        return md


def _interface(path: str, md: Any, interface: str) -> str:
    """The interface a block runs: co-simulation or Model Exchange."""
    if interface not in ("auto", "co-simulation", "model-exchange"):
        raise FmuError(f"interface {interface!r}: use 'auto', 'co-simulation' or "
                       "'model-exchange'")  # fmt: skip
    if interface == "auto":
        interface = "co-simulation" if md.coSimulation is not None else "model-exchange"
    if interface == "co-simulation" and md.coSimulation is None:
        raise FmuError(f"FMU {path!r} has no co-simulation interface")
    if interface == "model-exchange" and md.modelExchange is None:
        raise FmuError(f"FMU {path!r} has no model-exchange interface")
    return interface


def _check_solver(solver: str, substeps: int, rtol: float, max_step: float) -> None:
    if solver not in SOLVERS:
        raise FmuError(f"solver {solver!r}: use one of {', '.join(SOLVERS)}")
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise FmuError(f"substeps = {substeps!r}: it must be an integer >= 1")
    if not (rtol > 0 and rtol < 1):
        raise FmuError(f"relative_tolerance = {rtol!r}: it must be in (0, 1)")
    if not max_step > 0:
        raise FmuError(f"max_step = {max_step!r} s: it must be > 0")


class FmuBlock:
    r"""A co-simulation FMU (FMI 2.0 or 3.0) as a block of the master.

    Parameters
    ----------
    path : str or os.PathLike, the .fmu file (or a folder it was extracted to)
    name : str, block name (default: the model identifier)
    parameters : mapping variable name -> value, set before initialisation: a float
        (Float32/Float64), an int (integer types, range-checked), a bool, a str, bytes
        (Binary), or a sequence of them for an FMI 3 array
    group_vectors : bool, gather ``x[1]``, ``x[2]``, ... into a port ``x``
    pattern : str, regular expression with groups ``base`` and ``i`` for another naming of
        indexed scalars, e.g. ``r"^j(?P<i>\d+)_(?P<base>.+)$"`` for ``j1_q_ref``
    interface : "auto" (co-simulation if the FMU has it), "co-simulation", "model-exchange"
    solver : "cvode", "euler" or "rk4": a Model Exchange FMU's (cosim.engine.me_stepping)
    substeps : int >= 1, sub-steps a communication step of the fixed-step solvers
    validate : bool, refuse a modelDescription that fails fmpy's validation (else warn)
    relative_tolerance, max_step : CVODE's (1e-5; inf [s]; fmpy: 1e-5, stop / 50)

    FMI 3 structural parameters are set in Configuration Mode; the arrays they size resize.

    Attributes
    ----------
    input_ports, output_ports, feedthrough, inputs, outputs : as in zts_fmu.blocks.contract.Block
    fmi_version : "2.0" or "3.0"
    messages : list of (status, category, text) that the FMU logged since the last step
    terminated_at : float or None, after a step that returned StepStatus.TERMINATE: the
        time up to which the FMU's outputs are valid [s] (None: the end of that step)
    """

    def __init__(
        self,
        path: str | os.PathLike,
        name: str | None = None,
        *,
        parameters: Mapping[str, object] | None = None,
        group_vectors: bool = True,
        pattern: str | None = None,
        interface: str = "auto",
        solver: str = "cvode",
        substeps: int = 1,
        relative_tolerance: float = 1e-5,
        max_step: float = float("inf"),
        validate: bool = True,
    ) -> None:

        self._tmp: str | None = None
        self._closed = False
        self._slave_ready = False
        self.backend: Any = None  # a cosim.engine.fmi_backends.Backend once loaded
        path = os.fspath(path)
        if not os.path.exists(path):
            raise FmuError(f"FMU file {path!r} does not exist")
        md = _model_description(path, validate)
        if md.fmiVersion not in BACKENDS:
            raise FmuError(f"FMU {path!r} is FMI {md.fmiVersion}: only 2.0 and 3.0 are supported")
        self.interface = _interface(path, md, interface)
        _check_solver(solver, substeps, relative_tolerance, max_step)
        self._solver = (solver, int(substeps), float(relative_tolerance), float(max_step))
        self.fmi_version = md.fmiVersion
        self.model_description = md
        iface = md.coSimulation if self.interface == "co-simulation" else md.modelExchange
        self.name = name or iface.modelIdentifier
        try:
            self._setup(path, md, parameters or {}, group_vectors, pattern)
        except BaseException:
            self.close()  # a failed constructor leaves no extracted folder behind
            raise

    def _setup(
        self,
        path: str,
        md: Any,
        parameters: Mapping[str, object],
        group_vectors: bool,
        pattern: str | None,
    ) -> None:
        self.unzip_dir = self._extract(path)
        table = ME_BACKENDS if self.interface == "model-exchange" else BACKENDS
        self.backend = table[self.fmi_version](md, self.unzip_dir, self._log)
        if self.interface == "model-exchange":
            be = self.backend
            be.solver_name, be.substeps, be.relative_tolerance, be.max_step = self._solver
        variables = {v.name: v for v in md.modelVariables}
        sizes = {k: v for k, v in parameters.items() if isinstance(v, int | np.integer)
                 and getattr(variables.get(k), "causality", "") == "structuralParameter"}
        self._params = [
            parameter_values(self.name, variables, self.fmi_version, k, v, sizes=sizes)
            for k, v in parameters.items()
        ]
        self._structural = {k for k in sizes}
        try:
            ins, outs, ft = fmu_ports(
                md, group_vectors=group_vectors, pattern=pattern, sizes=sizes
            )
        except re.error as exc:
            raise FmuError(f"port pattern {pattern!r} is not a regular expression: {exc}") from exc
        self._in_vars, self._out_vars = ins, outs
        self.input_ports = {
            p: Port(
                sum(v.size for v in vs), default=port_start(vs), unit=vs[0].unit,
                type=vs[0].type,
            )
            for p, vs in ins.items()
        }  # fmt: skip
        self.output_ports = {
            p: Port(sum(v.size for v in vs), unit=vs[0].unit, type=vs[0].type)
            for p, vs in outs.items()
        }
        self.feedthrough = ft
        ctypes_of = self.backend.ctypes_of

        def groups(table: dict[str, list[FmuVar]]) -> list[ValueGroup]:
            by_type: dict[str, dict[str, list[FmuVar]]] = {}
            for p, vs in table.items():
                by_type.setdefault(vs[0].type, {})[p] = vs
            return [ValueGroup(t, ctypes_of[t], ports) for t, ports in by_type.items()]

        self._in_groups = groups(ins)
        self._out_groups = groups(outs)
        self.inputs = {p: a for g in self._in_groups for p, a in g.views.items()}
        self.outputs = {p: a for g in self._out_groups for p, a in g.views.items()}
        self._ft_n = len(ft)
        self._push_needed = True  # until the master says which inputs it drives
        self._pull_needed = True
        self._read_after_step = True
        self._pushed_at = -1
        self._connected: frozenset[str] | None = None  # None: every input (until prepare)
        self._used: frozenset[str] | None = None
        for p, port in self.input_ports.items():
            if port.default is not None:
                self.inputs[p][...] = port.default
        self.messages: list[tuple[int, str, str]] = []
        self.message = ""
        self.terminated_at: float | None = None
        self._terminated = False

    # ------------------------------------------------------------ set-up
    def _extract(self, path: str) -> str:
        """The folder of the FMU's files: ``path`` itself, or a private temporary copy."""
        import fmpy

        if os.path.isdir(path):
            return path
        self._tmp = tempfile.mkdtemp(prefix="zts-fmu-")
        try:
            return fmpy.extract(path, unzipdir=self._tmp)
        except Exception as exc:
            raise FmuError(f"cannot extract FMU {path!r}: {exc}") from exc

    def _log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else ""
        self.messages.append((int(status), cat, text))

    def _make_slave(self) -> None:
        be = self.backend
        try:
            be.instantiate(self.name)
        except Exception as exc:
            raise FmuError(
                f"FMU {self.name!r} could not be instantiated: {exc} {self._last_messages()}"
            ) from exc
        self._slave_ready = True
        self._slave = be.slave
        self._select_transfers()

    def _select_transfers(self) -> None:
        # the hot path: a group of numbers in their wire type is one C call, no conversion;
        # in the loop only groups holding a connected input or a used output are moved
        if not self._slave_ready:
            return
        be = self.backend
        conn, used = self._connected, self._used

        def pick(
            groups: list[ValueGroup], kind: str, wanted: frozenset[str] | None
        ) -> tuple[list[Any], list[Any]]:
            fast: list[Any] = []
            slow: list[Any] = []
            for g in groups:
                if wanted is not None and not (wanted & g.views.keys()):
                    continue
                f, args = be.call(kind, g)
                (fast if g.direct else slow).append((f, args, g))
            return fast, slow

        self._all_in = pick(self._in_groups, "Set", None)
        self._all_out = pick(self._out_groups, "Get", None)
        self._fast_in, self._slow_in = pick(self._in_groups, "Set", conn)
        self._fast_out, self._slow_out = pick(self._out_groups, "Get", used)

    def reset(self) -> None:
        """Instantiate (first call) or reset the FMU, set parameters, initialise at t = 0."""
        if self._closed:
            raise FmuError(f"FMU block {self.name!r} was closed")
        if not self._slave_ready:
            self._make_slave()
        else:
            st = self.backend.reset()
            if st > 1:
                raise FmuError(
                    f"FMU {self.name!r}: reset returned status {st} {self._last_messages()}"
                )
        self.messages.clear()
        self._pushed_at = -1
        self.terminated_at = None
        self._terminated = False
        be = self.backend
        structural = [p for p in self._params if p[3] in self._structural]
        if structural:  # FMI 3.0 5.1: structural parameters in Configuration Mode
            try:
                be.configure(lambda: self._set_parameters(structural))
            except FmuError:
                raise
            except Exception as exc:
                raise FmuError(f"FMU {self.name!r}: Configuration Mode failed: {exc} "
                               f"{self._last_messages()}") from exc  # fmt: skip
        self._set_parameters([p for p in self._params if p[3] not in self._structural])
        try:
            be.initialise(self._push_all)
        except Exception as exc:
            raise FmuError(
                f"FMU {self.name!r} failed to initialise: {exc} {self._last_messages()}"
            ) from exc
        st = self._pull(*self._all_out)
        if st > 1:
            raise FmuError(
                f"FMU {self.name!r}: reading the outputs after initialisation returned status "
                f"{st} {self._last_messages()}"
            )

    def _set_parameters(self, params: list[Any]) -> None:
        be = self.backend
        for vr, ptype, vals, pname in params:
            g = parameter_group(ptype, be.ctypes_of[ptype], vr, vals)
            f, args = be.call("Set", g)
            st = f(*args)
            if st > 1:
                shown = vals[0] if len(vals) == 1 else vals
                raise FmuError(
                    f"FMU {self.name!r} refused parameter {pname!r} = {shown!r} (status {st})"
                    + (f": {self._last_messages()}" if self.messages else "")
                )

    def _last_messages(self) -> str:
        return "; ".join(m[2] for m in self.messages[-3:])

    def _push_all(self) -> int:
        st = self._push(*self._all_in)
        if st > 1:
            raise FmuError(f"setting the inputs returned status {st}")
        return st

    def _push(self, fast: list[Any] | None = None, slow: list[Any] | None = None) -> int:
        st = 0
        for f, args, _ in self._fast_in if fast is None else fast:
            st = max(st, f(*args))
        for f, args, g in self._slow_in if slow is None else slow:
            g.to_wire()
            st = max(st, f(*args))
        return st

    def _pull(self, fast: list[Any] | None = None, slow: list[Any] | None = None) -> int:
        st = 0
        for f, args, _ in self._fast_out if fast is None else fast:
            st = max(st, f(*args))
        for f, args, g in self._slow_out if slow is None else slow:
            st = max(st, f(*args))
            g.from_wire()
        return st

    # ------------------------------------------------------------ contract
    def prepare(
        self,
        connected: AbstractSet[str] = frozenset(),
        used: AbstractSet[str] | None = None,
        scheme: str = "gauss-seidel",
    ) -> None:
        """Called by the master before reset: the inputs it drives, the outputs it reads.

        Inputs nobody drives keep the values pushed at initialisation, so they are not
        pushed again each step; outputs nobody reads (no connection, not recorded) are not
        fetched (``used`` None: all are). Under Gauss-Seidel a feedthrough FMU's outputs are
        read in ``compute_outputs`` at every t_n, so ``step`` need not read them again, unless
        a state-only output is used: a block ordered before this one reads it at t_n before
        ``compute_outputs`` runs (a shaper's tau_request feeding its planner), so it must be
        fresh from doStep.
        """
        self._push_needed = bool(connected)
        if self.interface == "model-exchange":
            self.backend.held_inputs = bool(connected)
        self._pull_needed = used is None or bool(used)
        self._connected = frozenset(connected)
        self._used = None if used is None else frozenset(used)
        self._select_transfers()
        state_only_used = any(
            p not in self.feedthrough and (used is None or p in used) for p in self.output_ports
        )
        skip = scheme == "gauss-seidel" and self._ft_n and not state_only_used
        self._read_after_step = self._pull_needed and not skip

    def set_input(self, port: str, value: ArrayLike) -> None:
        """Copy a value into an input port (it reaches the FMU on the next evaluation)."""
        self.inputs[port][...] = value

    def compute_outputs(self, n: int) -> None:
        """Push the inputs and read the outputs at t_n (the FMU evaluates feedthrough)."""
        if not self._ft_n or self._terminated:
            return
        st = self._push() if self._push_needed else 0
        if self._pull_needed:
            # all outputs in one call: the state-only ones read the same as after doStep
            st = max(st, self._pull())
        if st > 1:
            raise FmuError(
                f"FMU {self.name!r} returned status {st} evaluating outputs at step {n} "
                f"{self._last_messages()}"
            )
        self._pushed_at = n

    def step(self, n: int, h: float) -> int:
        """Push inputs, doStep from n h to (n + 1) h, read outputs; return a StepStatus.

        A terminate request (FMI 3 terminateSimulation, FMI 2 fmi2Discard with
        fmi2Terminated) returns StepStatus.TERMINATE: the outputs are read once more (the
        standards allow getting values then), ``terminated_at`` is the last successful
        time, and ``message`` what the FMU logged.
        """
        st = 0
        if self._push_needed and self._pushed_at != n:
            st = self._push()
        if st > 1:
            return self._fail(st, f"setting the inputs at t = {n * h:.6g} s")
        try:
            st, terminate, last = self.backend.do_step(n * h, h)
        except Exception as exc:  # an integrator or event-update failure (Model Exchange)
            return self._fail(3, f"the step from t = {n * h:.6g} s failed: {exc}")
        if terminate and st <= 2:
            self._terminated = True
            self.terminated_at = last
            self._pull(*self._all_out)
            text = self._last_messages() or "the FMU asked to stop"
            self.messages.clear()
            self.message = text
            return StepStatus.TERMINATE
        if st == 2:
            at = f" (it computed up to t = {last:.6g} s)" if last is not None else ""
            return self._fail(st, f"doStep from t = {n * h:.6g} s was discarded{at}")
        if st <= 1 and self._read_after_step:
            st = max(st, self._pull())
        if st == 0:
            return StepStatus.OK
        if st == 1:
            self.message = self._last_messages() or "FMI status 1 (warning)"
            self.messages.clear()
            return StepStatus.WARNING
        return self._fail(st, "doStep")

    def _fail(self, st: int, what: str) -> int:
        names = {2: "discard", 3: "error", 4: "fatal", 5: "pending"}
        text = self._last_messages()
        self.messages.clear()
        self.message = f"{what}: FMI status {st} ({names.get(st, '?')})" + (
            f": {text}" if text else ""
        )
        return StepStatus.ERROR

    def close(self) -> None:
        """Terminate and free the instance, unload the library, delete the extracted files."""
        if self._closed:
            return
        self._closed = True
        if self._slave_ready:
            try:
                self.backend.terminate()
            except Exception:  # an FMU in error state may refuse terminate; free anyway
                pass
            try:
                self.backend.free()
            except Exception:
                pass
            self._slave_ready = False
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __enter__(self) -> FmuBlock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
