"""FMI 2.0 / 3.0 co-simulation FMUs as blocks of the master (through fmpy's slaves).

An FMU maps onto the block contract directly (zts_fmu.contract): the master writes the
input port arrays, which are views of one ctypes buffer; for an FMU with feedthrough
outputs ``compute_outputs`` pushes them and reads the outputs at t_n (the FMU evaluates
feedthrough on get), ``step`` pushes the inputs, calls doStep from t_n = n h and reads the
outputs. Before a run the master says which inputs it drives and which outputs it reads
(``prepare``), so transfers nobody needs are skipped. Which outputs are feedthrough comes
from the modelDescription's ModelStructure: an output whose listed dependencies include
an input (or that lists none, which FMI reads as "depends on all").

Scalar variables named ``x[1]``, ``x[2]``, ... are gathered into one port ``x`` in index
order (another naming, such as ``j1_x``, ``j2_x``, by a regular expression with groups
``base`` and ``i``); FMI 3.0 array variables are one port.
The hot loop calls the library's C functions directly, with buffers made once, because
fmpy's Python-level getReal/setReal build new ctypes arrays on every call.
"""

from __future__ import annotations

import ctypes
import logging
import math
import os
import re
import shutil
import tempfile
from collections.abc import Mapping, Sequence

import numpy as np

from zts_fmu.contract import Port, StepStatus
from zts_fmu.errors import ZtsError

__all__ = ["FmuBlock", "FmuError", "fmu_ports"]

log = logging.getLogger("cosim.fmu_block")

_INDEXED = re.compile(r"^(?P<base>.+)\[(?P<i>\d+)\]$")
_REAL_TYPES = ("Real", "Float64")


class FmuError(ZtsError, RuntimeError):
    """An FMU could not be loaded or set up, or a requested variable is not usable."""


class _Var:
    __slots__ = ("name", "vr", "size", "start", "unit", "deps", "causality")

    def __init__(self, name, vr, size, start, unit, causality):
        self.name, self.vr, self.size = name, vr, size
        self.start, self.unit, self.causality = start, unit, causality
        self.deps: list[str] | None = None


def _size_of(v) -> int:
    dims = getattr(v, "dimensions", None) or []
    size = 1
    for d in dims:
        if d.start is None:
            raise FmuError(
                f"FMU array variable {v.name!r} has a dimension set by a structural "
                "parameter: only fixed-size arrays are supported"
            )
        size *= int(d.start)
    return size


def _start_values(v, size) -> tuple[float, ...] | None:
    if v.start is None:
        return None
    vals = [float(x) for x in str(v.start).split()]
    if len(vals) == 1 and size > 1:
        vals = vals * size
    return tuple(vals)


def fmu_ports(md, *, group_vectors: bool = True, pattern: str | None = None):
    """Input and output ports of a model description, with their feedthrough.

    Parameters
    ----------
    md : fmpy ModelDescription
    group_vectors : bool, gather indexed scalars into one port
    pattern : regular expression with groups ``base`` and ``i`` (default ``x[i]``)

    Returns
    -------
    inputs, outputs : dict port -> list of (variable name, value reference, size,
        start tuple or None, unit)
    feedthrough : dict output port -> tuple of input ports
    """
    by_name = {}
    for v in md.modelVariables:
        if v.causality not in ("input", "output"):
            continue
        if v.type not in _REAL_TYPES:
            log.debug("FMU variable %r is %s: not a port (only Real ports)", v.name, v.type)
            continue
        size = _size_of(v)
        by_name[v.name] = _Var(
            v.name, v.valueReference, size, _start_values(v, size), v.unit or "", v.causality
        )
    for u in md.outputs:
        if u.variable.name in by_name:
            deps = u.dependencies
            by_name[u.variable.name].deps = None if deps is None else [d.name for d in deps]

    rx = re.compile(pattern) if pattern else _INDEXED

    def group(causality):
        ports: dict[str, list[tuple[int, _Var]]] = {}
        for var in by_name.values():
            if var.causality != causality:
                continue
            m = rx.match(var.name) if group_vectors else None
            if m:
                ports.setdefault(m["base"], []).append((int(m["i"]), var))
            else:
                ports.setdefault(var.name, []).append((0, var))
        out = {}
        for pname, items in ports.items():
            items.sort(key=lambda it: it[0])
            out[pname] = [it[1] for it in items]
        return out

    inputs = group("input")
    outputs = group("output")
    input_of_var = {v.name: p for p, vs in inputs.items() for v in vs}
    feedthrough = {}
    for pname, vs in outputs.items():
        dep_ports: set[str] = set()
        for var in vs:
            if var.deps is None:  # FMI: no dependencies attribute = depends on all knowns
                dep_ports.update(inputs)
            else:
                dep_ports.update(input_of_var[d] for d in var.deps if d in input_of_var)
        if dep_ports:
            feedthrough[pname] = tuple(sorted(dep_ports))
    return inputs, outputs, feedthrough


class FmuBlock:
    r"""A co-simulation FMU (FMI 2.0 or 3.0) as a block of the master.

    Parameters
    ----------
    path : str or os.PathLike, the .fmu file (or a folder it was extracted to)
    name : str, block name (default: the model identifier)
    parameters : mapping variable name -> float, start values set before initialisation
    group_vectors : bool, gather ``x[1]``, ``x[2]``, ... into a port ``x``
    pattern : str, regular expression with groups ``base`` and ``i`` for another naming of
        indexed scalars, e.g. ``r"^j(?P<i>\d+)_(?P<base>.+)$"`` for ``j1_q_ref``

    Attributes
    ----------
    input_ports, output_ports, feedthrough, inputs, outputs : as in zts_fmu.contract.Block
    fmi_version : "2.0" or "3.0"
    messages : list of (status, category, text) that the FMU logged since the last step
    """

    def __init__(
        self,
        path: str | os.PathLike,
        name: str | None = None,
        *,
        parameters: Mapping[str, float] | None = None,
        group_vectors: bool = True,
        pattern: str | None = None,
    ) -> None:
        import fmpy
        from fmpy import read_model_description

        path = os.fspath(path)
        if not os.path.exists(path):
            raise FmuError(f"FMU file {path!r} does not exist")
        try:
            md = read_model_description(path)
        except Exception as exc:
            raise FmuError(f"cannot read the model description of {path!r}: {exc}") from exc
        if md.coSimulation is None:
            raise FmuError(f"FMU {path!r} has no co-simulation interface")
        self.fmi_version = md.fmiVersion
        if self.fmi_version not in ("2.0", "3.0"):
            raise FmuError(f"FMU {path!r} is FMI {md.fmiVersion}: only 2.0 and 3.0 are supported")
        self.model_description = md
        self.name = name or md.coSimulation.modelIdentifier
        self._tmp = None
        if os.path.isdir(path):
            unzip = path
        else:
            self._tmp = tempfile.mkdtemp(prefix="zts-fmu-")
            unzip = fmpy.extract(path, unzipdir=self._tmp)
        self.unzip_dir = unzip

        try:
            ins, outs, ft = fmu_ports(md, group_vectors=group_vectors, pattern=pattern)
        except re.error as exc:
            raise FmuError(f"port pattern {pattern!r} is not a regular expression: {exc}") from exc
        self._in_vars, self._out_vars = ins, outs
        self.input_ports = {
            p: Port(
                sum(v.size for v in vs),
                default=_concat_starts(vs),
                unit=vs[0].unit,
            )
            for p, vs in ins.items()
        }
        self.output_ports = {
            p: Port(sum(v.size for v in vs), unit=vs[0].unit) for p, vs in outs.items()
        }
        self.feedthrough = ft

        variables = {v.name: v for v in md.modelVariables}
        self._params: list[tuple[int, float, str]] = []
        for pname, value in (parameters or {}).items():
            if pname not in variables:
                raise FmuError(f"FMU {self.name!r} has no variable {pname!r} to set")
            var = variables[pname]
            if var.type not in _REAL_TYPES:
                raise FmuError(f"FMU variable {pname!r} is {var.type}: only Real parameters")
            if var.causality != "parameter":
                raise FmuError(
                    f"FMU variable {pname!r} has causality {var.causality!r}: only parameters "
                    "are set here (an input is set through its port)"
                )
            fval = float(value)
            if not math.isfinite(fval):
                raise FmuError(f"parameter {pname!r} = {value!r}: it must be finite")
            self._params.append((var.valueReference, fval, pname))

        # One buffer per direction; the port arrays are views into it.
        def buffers(table):
            vrs: list[int] = []
            for vs in table.values():
                for v in vs:
                    vrs.append(v.vr)  # an FMI 3 array variable is one reference
            nval = sum(v.size for vs in table.values() for v in vs)
            vr_buf = (ctypes.c_uint32 * max(len(vrs), 1))(*vrs)
            val_buf = (ctypes.c_double * max(nval, 1))()
            arr = np.ctypeslib.as_array(val_buf)
            views, off = {}, 0
            for p, vs in table.items():
                size = sum(v.size for v in vs)
                views[p] = arr[off : off + size]
                off += size
            return vr_buf, len(vrs), val_buf, nval, views

        self._in_vr, self._n_in_vr, self._in_val, self._n_in, self.inputs = buffers(ins)
        self._out_vr, self._n_out_vr, self._out_val, self._n_out, self.outputs = buffers(outs)
        self._ft_n = len(ft)
        self._push_needed = True  # until the master says which inputs it drives
        self._pull_needed = True
        self._read_after_step = True
        self._pushed_at = -1
        for p, port in self.input_ports.items():
            if port.default is not None:
                self.inputs[p][...] = port.default

        self.messages: list[tuple[int, str, str]] = []
        self.message = ""
        self._slave = None
        self._instantiated = False
        self._closed = False

    # ------------------------------------------------------------ set-up
    def _log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else ""
        self.messages.append((int(status), cat, text))

    def _make_slave(self):
        from fmpy import fmi2, fmi3
        from fmpy.logging import addLoggerProxy

        md = self.model_description
        cs = md.coSimulation
        common = dict(
            guid=md.guid if self.fmi_version == "2.0" else md.instantiationToken,
            unzipDirectory=self.unzip_dir,
            modelIdentifier=cs.modelIdentifier,
            instanceName=self.name,
        )
        if self.fmi_version == "2.0":
            slave = fmi2.FMU2Slave(**common)
            cb = fmi2.fmi2CallbackFunctions()
            cb.logger = fmi2.fmi2CallbackLoggerTYPE(
                lambda env, inst, status, cat, msg: self._log(status, cat, msg)
            )
            cb.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
            cb.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
            addLoggerProxy(ctypes.byref(cb))  # formats the FMU's printf-style messages
            self._callbacks = cb
            slave.instantiate(callbacks=cb, loggingOn=False)
            f = slave._functions
            self._set = f["fmi2SetReal"]
            self._get = f["fmi2GetReal"]
            self._do_step = f["fmi2DoStep"]
        else:
            slave = fmi3.FMU3Slave(**common)
            slave.instantiate(
                logMessage=lambda env, status, cat, msg: self._log(status, cat, msg),
            )
            f = slave._functions
            self._set = f["fmi3SetFloat64"]
            self._get = f["fmi3GetFloat64"]
            self._do_step = f["fmi3DoStep"]
            self._b_event = ctypes.c_bool()
            self._b_term = ctypes.c_bool()
            self._b_early = ctypes.c_bool()
            self._last_t = ctypes.c_double()
            self._step_refs = tuple(
                ctypes.byref(x) for x in (self._b_event, self._b_term, self._b_early, self._last_t)
            )
        self._comp = slave.component
        self._slave = slave
        self._instantiated = True

    def reset(self) -> None:
        """Instantiate (first call) or reset the FMU, set parameters, initialise at t = 0."""
        if self._closed:
            raise FmuError(f"FMU block {self.name!r} was closed")
        if not self._instantiated:
            self._make_slave()
        else:
            self._check(self._slave.reset(), "reset")
        s = self._slave
        self.messages.clear()
        self._pushed_at = -1
        for vr, value, pname in self._params:
            try:
                if self.fmi_version == "2.0":
                    s.setReal([vr], [value])
                else:
                    s.setFloat64([vr], [value])
            except Exception as exc:
                raise FmuError(
                    f"FMU {self.name!r} refused parameter {pname!r} = {value}: {exc}"
                ) from exc
        try:
            if self.fmi_version == "2.0":
                s.setupExperiment(startTime=0.0)
                s.enterInitializationMode()
                self._push_inputs()
                s.exitInitializationMode()
            else:
                s.enterInitializationMode(startTime=0.0)
                self._push_inputs()
                s.exitInitializationMode()
        except Exception as exc:
            raise FmuError(
                f"FMU {self.name!r} failed to initialise: {exc} {self._last_messages()}"
            ) from exc
        self._pull(self._out_vr, self._n_out_vr, self._out_val, self._n_out, "get outputs")

    def _last_messages(self) -> str:
        return "; ".join(m[2] for m in self.messages[-3:])

    def _check(self, status, what):
        if status:
            raise FmuError(f"FMU {self.name!r}: {what} returned status {status}")

    def _push_inputs(self) -> int:
        if not self._n_in_vr:
            return 0
        if self.fmi_version == "2.0":
            return self._set(self._comp, self._in_vr, self._n_in_vr, self._in_val)
        return self._set(self._comp, self._in_vr, self._n_in_vr, self._in_val, self._n_in)

    def _pull(self, vr, nvr, val, nval, what) -> int:
        if not nvr:
            return 0
        if self.fmi_version == "2.0":
            return self._get(self._comp, vr, nvr, val)
        return self._get(self._comp, vr, nvr, val, nval)

    # ------------------------------------------------------------ contract
    def prepare(self, connected=frozenset(), used=None, scheme: str = "gauss-seidel") -> None:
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
        self._pull_needed = used is None or bool(used)
        state_only_used = any(
            p not in self.feedthrough and (used is None or p in used) for p in self.output_ports
        )
        skip = scheme == "gauss-seidel" and self._ft_n and not state_only_used
        self._read_after_step = self._pull_needed and not skip

    def set_input(self, port: str, value) -> None:
        """Copy a value into an input port (it reaches the FMU on the next evaluation)."""
        self.inputs[port][...] = value

    def compute_outputs(self, n: int) -> None:
        """Push the inputs and read the outputs at t_n (the FMU evaluates feedthrough)."""
        if not self._ft_n:
            return
        st = self._push_inputs() if self._push_needed else 0
        if self._pull_needed:
            # all outputs in one call: the state-only ones read the same as after doStep
            st = max(
                st, self._pull(self._out_vr, self._n_out_vr, self._out_val, self._n_out, "get")
            )
        if st > 1:
            raise FmuError(f"FMU {self.name!r} returned status {st} evaluating outputs at step {n}")
        self._pushed_at = n

    def step(self, n: int, h: float) -> int:
        """Push inputs, doStep from n h to (n + 1) h, read outputs; return a StepStatus."""
        st = 0
        if self._push_needed and self._pushed_at != n:
            st = self._push_inputs()
        if self.fmi_version == "2.0":
            st = max(st, self._do_step(self._comp, n * h, h, 1))
        else:
            st = max(st, self._do_step(self._comp, n * h, h, True, *self._step_refs))
        if st <= 1 and self._read_after_step:
            st = max(
                st, self._pull(self._out_vr, self._n_out_vr, self._out_val, self._n_out, "get")
            )
        if st == 0:
            return StepStatus.OK
        text = self._last_messages() or f"FMI status {st}"
        self.messages.clear()
        self.message = text
        return StepStatus.WARNING if st == 1 else StepStatus.ERROR

    def close(self) -> None:
        """Terminate and free the instance, unload the library, delete the extracted files."""
        if self._closed:
            return
        self._closed = True
        if self._slave is not None:
            try:
                self._slave.terminate()
            except Exception:  # an FMU in error state may refuse terminate; free anyway
                pass
            try:
                self._slave.freeInstance()
            except Exception:
                pass
            self._slave = None
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self) -> FmuBlock:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


def _concat_starts(vs: Sequence[_Var]) -> tuple[float, ...] | None:
    vals: list[float] = []
    for v in vs:
        if v.start is None:
            return None
        vals.extend(v.start)
    return tuple(vals)
