"""FMI 2.0 / 3.0 co-simulation FMUs as blocks of the master (through fmpy's slaves).

An FMU maps onto the block contract directly (zts_fmu.blocks.contract): the master writes the
input port arrays, which are views of ctypes buffers; for an FMU with feedthrough
outputs ``compute_outputs`` pushes them and reads the outputs at t_n (the FMU evaluates
feedthrough on get), ``step`` pushes the inputs, calls doStep from t_n = n h and reads the
outputs. Before a run the master says which inputs it drives and which outputs it reads
(``prepare``), so transfers nobody needs are skipped. Which outputs are feedthrough comes
from the modelDescription's ModelStructure: an output whose listed dependencies include
an input (or that lists none, which FMI reads as "depends on all").

Every FMI value type is a port of that type (``Port.type``, FMI 3's names: FMI 2's Real
is Float64, Integer and Enumeration Int32; FMI 3's Enumeration Int64), so the master can
refuse a connection between two types; every type is a parameter too. What the block
cannot carry (FMI 3 clocks) is logged at warning level and left out.

The FMI standard is chosen once, at instantiation: a back end (``_Fmi2`` or ``_Fmi3``)
holds the functions of its standard, the rest of the block never tests the version.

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
from collections.abc import Mapping
from collections.abc import Set as AbstractSet
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.blocks.contract import Port, StepStatus, port_dtype
from zts_fmu.errors import ZtsError

if TYPE_CHECKING:
    from fmpy.model_description import ModelDescription

__all__ = ["FmuBlock", "FmuError", "fmu_ports", "port_type_of"]

log = logging.getLogger("cosim.engine.fmu_block")

_INDEXED = re.compile(r"^(?P<base>.+)\[(?P<i>\d+)\]$")

# FMI type name (as fmpy reads it) -> port type, per standard
_FMI2_TYPES = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Int32",
               "Boolean": "Boolean", "String": "String"}  # fmt: skip
_FMI3_TYPES = {t: t for t in ("Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32",
                              "UInt32", "Int64", "UInt64", "Boolean", "String", "Binary")}
_FMI3_TYPES["Enumeration"] = "Int64"
_INT_RANGES = {f"{s}Int{b}": ((0, 2**b - 1) if s else (-(2 ** (b - 1)), 2 ** (b - 1) - 1))
               for s in ("", "U") for b in (8, 16, 32, 64)}  # fmt: skip
_SETTABLE = ("parameter", "structuralParameter")


class FmuError(ZtsError, RuntimeError):
    """An FMU could not be loaded or set up, or a requested variable is not usable."""


def port_type_of(fmi_version: str, fmi_type: str) -> str | None:
    """The port type of an FMI variable type, or None when ports cannot carry it."""
    table = _FMI2_TYPES if fmi_version.startswith("2") else _FMI3_TYPES
    return table.get(fmi_type)


class _Var:
    __slots__ = ("name", "vr", "size", "start", "unit", "deps", "causality", "type")

    def __init__(self, name, vr, size, start, unit, causality, type_) -> None:
        self.name, self.vr, self.size = name, vr, size
        self.start, self.unit, self.causality, self.type = start, unit, causality, type_
        self.deps: list[str] | None = None


def _dimension_size(v, by_name, overrides) -> int:
    size = 1
    for d in getattr(v, "dimensions", None) or []:
        if d.start is not None:
            size *= int(d.start)
            continue
        # a structural parameter sets the size: its value given here, or its start
        ref = d.variable
        if ref is None:
            ref = next((x for x in by_name.values() if x.valueReference == d.valueReference), None)
        if ref is None:
            raise FmuError(
                f"FMU array variable {v.name!r}: its dimension names value reference "
                f"{d.valueReference}, which is no variable of the FMU"
            )
        value = overrides.get(ref.name, ref.start)
        try:
            size *= int(value)
        except (TypeError, ValueError):
            raise FmuError(
                f"FMU array variable {v.name!r}: its size parameter {ref.name!r} = "
                f"{value!r} is not an integer"
            ) from None
    return size


def _parse_start(text, ptype: str, size: int):
    if text is None:
        return None
    vals: list[Any]  # the value type follows the FMI type
    if ptype == "String":
        vals = [str(text)]
    elif ptype == "Binary":
        s = str(text).strip()
        vals = [bytes.fromhex(s[2:] if s[:2].lower() == "0x" else s)]
    else:
        items = str(text).split()
        if ptype == "Boolean":
            vals = [x in ("true", "1") for x in items]
        elif ptype.startswith(("Int", "UInt")):
            vals = [int(x) for x in items]
        else:
            vals = [float(x) for x in items]
    if len(vals) == 1 and size > 1:
        vals = vals * size
    return tuple(vals)


def fmu_ports(
    md: ModelDescription,
    *,
    group_vectors: bool = True,
    pattern: str | None = None,
    sizes: Mapping[str, int | np.integer] | None = None,
) -> tuple[dict[str, list[_Var]], dict[str, list[_Var]], dict[str, tuple[str, ...]]]:
    """Input and output ports of a model description, with their feedthrough.

    Parameters
    ----------
    md : fmpy ModelDescription
    group_vectors : bool, gather indexed scalars into one port
    pattern : regular expression with groups ``base`` and ``i`` (default ``x[i]``)
    sizes : mapping parameter name -> value overriding the start of a structural
        parameter that sizes an array

    Returns
    -------
    inputs, outputs : dict port -> list of _Var (name, vr, size, start, unit, type)
    feedthrough : dict output port -> tuple of input ports
    """
    by_name = {v.name: v for v in md.modelVariables}
    ports_of = {}
    for v in md.modelVariables:
        if v.causality not in ("input", "output"):
            continue
        ptype = port_type_of(md.fmiVersion, v.type)
        if ptype is None:
            log.warning(
                "FMU %r: variable %r is of FMI type %s, which the master does not carry: "
                "it is not a port",
                md.modelName, v.name, v.type,
            )  # fmt: skip
            continue
        size = _dimension_size(v, by_name, sizes or {})
        ports_of[v.name] = _Var(
            v.name, v.valueReference, size, _parse_start(v.start, ptype, size),
            v.unit or (v.declaredType.unit if getattr(v, "declaredType", None) else "") or "",
            v.causality, ptype,
        )  # fmt: skip
    for u in md.outputs:
        if u.variable.name in ports_of:
            deps = u.dependencies
            ports_of[u.variable.name].deps = None if deps is None else [d.name for d in deps]

    rx = re.compile(pattern) if pattern else _INDEXED

    def group(causality):
        ports: dict[str, list[tuple[int, _Var]]] = {}
        for var in ports_of.values():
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
            vs = [it[1] for it in items]
            if len({v.type for v in vs}) > 1:
                raise FmuError(
                    f"FMU {md.modelName!r}: port {pname!r} gathers variables of different "
                    f"types ({', '.join(f'{v.name}: {v.type}' for v in vs)}); pass "
                    "group_vectors=False or another pattern"
                )
            out[pname] = vs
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


# ---------------------------------------------------------------- the two standards
class _Backend:
    """One FMI standard: instantiation, typed set/get by C function, doStep, status."""

    ctypes_of: dict[str, type]
    fmi_version: str

    def __init__(self, block: FmuBlock) -> None:
        self.block = block
        # fmpy's slave and its component pointer (fmpy has no type information)
        self.slave: Any = None
        self.comp: Any = None

    def fn(self, name: str):
        return self.slave._functions[name]


_LOG_SINK = ctypes.CFUNCTYPE(
    None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p
)


class _LogEnv(ctypes.Structure):
    _fields_ = [("sink", _LOG_SINK)]


_LOGGER_LIB = None


def _fmi2_logger():
    """The compiled FMI 2 logger (cosim/engine/c/fmi2_logger.c), built once into the private cache.

    fmpy's own logger proxy keeps one process-wide Python logger: an FmuBlock that set it
    would take over (and, once collected, crash) fmpy's default logger for every other
    FMU of the process. This one formats the message in C and calls the sink of the
    instance it was given, through componentEnvironment.
    """
    global _LOGGER_LIB
    if _LOGGER_LIB is None:
        import hashlib

        from zts_fmu.toolchain import C_FLAGS, cache_dir, check_private, compile_shared

        src = os.path.join(os.path.dirname(os.path.abspath(__file__)), "c", "fmi2_logger.c")
        with open(src, "rb") as f:
            digest = hashlib.sha256(f.read() + " ".join(C_FLAGS).encode()).hexdigest()[:16]
        folder = cache_dir()
        lib = folder / f"fmi2_logger-{digest}.so"
        if not os.path.lexists(lib):
            fd, tmp = tempfile.mkstemp(prefix=".fmi2_logger-", suffix=".tmp", dir=folder)
            os.close(fd)
            try:
                compile_shared([src], tmp)
                os.chmod(tmp, 0o700)
                os.replace(tmp, lib)  # atomic: parallel processes may race here
            finally:
                if os.path.exists(tmp):
                    os.remove(tmp)
        check_private(lib)
        _LOGGER_LIB = ctypes.CDLL(str(lib))
    return _LOGGER_LIB


class _Fmi2(_Backend):
    fmi_version = "2.0"
    # fmi2Boolean is an int, fmi2Integer an int: the wire types differ from the port types
    ctypes_of = {"Float64": ctypes.c_double, "Int32": ctypes.c_int, "Boolean": ctypes.c_int,
                 "String": ctypes.c_char_p}  # fmt: skip
    _names = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}

    def instantiate(self) -> None:
        from fmpy import fmi2

        b = self.block
        md = b.model_description
        slave = fmi2.FMU2Slave(
            guid=md.guid, unzipDirectory=b.unzip_dir,
            modelIdentifier=md.coSimulation.modelIdentifier, instanceName=b.name,
        )  # fmt: skip
        cb = fmi2.fmi2CallbackFunctions()
        self._sink = _LOG_SINK(lambda env, inst, status, cat, msg: b._log(status, cat, msg))
        self._env = _LogEnv(self._sink)
        cb.logger = ctypes.cast(_fmi2_logger().zts_fmi2_logger, fmi2.fmi2CallbackLoggerTYPE)
        cb.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
        cb.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
        cb.componentEnvironment = ctypes.cast(ctypes.pointer(self._env), ctypes.c_void_p)
        self._callbacks = cb  # the FMU may keep the pointer until freeInstance
        slave.instantiate(callbacks=cb, loggingOn=False)
        self.slave, self.comp = slave, slave.component
        self.do_step_fn = self.fn("fmi2DoStep")
        self._bool = ctypes.c_int()
        self._real = ctypes.c_double()

    def call(self, kind: str, g: _Group):
        """(C function, its arguments) that sets or gets one group's values."""
        return self.fn(f"fmi2{kind}{self._names[g.type]}"), (self.comp, g.vr, g.nvr, g.val)

    def initialise(self, push) -> None:
        s = self.slave
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        push()
        s.exitInitializationMode()

    def reset(self) -> int:
        return self.fn("fmi2Reset")(self.comp)

    def do_step(self, t: float, h: float):
        """doStep; returns (status, terminate requested, last successful time or None)."""
        st = self.do_step_fn(self.comp, t, h, 1)
        if st != 2:  # fmi2Discard: the step was not completed (FMI 2.0.4, 4.2.2)
            return st, False, None
        get_bool = self.fn("fmi2GetBooleanStatus")
        get_real = self.fn("fmi2GetRealStatus")
        terminated = get_bool(self.comp, 3, ctypes.byref(self._bool)) == 0 and bool(
            self._bool.value
        )  # 3: fmi2Terminated
        last = None
        if get_real(self.comp, 2, ctypes.byref(self._real)) == 0:  # 2: fmi2LastSuccessfulTime
            last = float(self._real.value)
        return st, terminated, last

    def terminate(self) -> None:
        self.slave.terminate()

    def free(self) -> None:
        self.slave.freeInstance()


class _Fmi3(_Backend):
    fmi_version = "3.0"
    ctypes_of = {
        "Float64": ctypes.c_double, "Float32": ctypes.c_float,
        "Int8": ctypes.c_int8, "UInt8": ctypes.c_uint8, "Int16": ctypes.c_int16,
        "UInt16": ctypes.c_uint16, "Int32": ctypes.c_int32, "UInt32": ctypes.c_uint32,
        "Int64": ctypes.c_int64, "UInt64": ctypes.c_uint64, "Boolean": ctypes.c_bool,
        "String": ctypes.c_char_p, "Binary": ctypes.POINTER(ctypes.c_uint8),
    }  # fmt: skip

    def instantiate(self) -> None:
        from fmpy import fmi3

        b = self.block
        md = b.model_description
        slave = fmi3.FMU3Slave(
            guid=md.instantiationToken, unzipDirectory=b.unzip_dir,
            modelIdentifier=md.coSimulation.modelIdentifier, instanceName=b.name,
        )  # fmt: skip
        slave.instantiate(logMessage=lambda env, status, cat, msg: b._log(status, cat, msg))
        self.slave, self.comp = slave, slave.component
        self.do_step_fn = self.fn("fmi3DoStep")
        self._flags = [ctypes.c_bool() for _ in range(3)]  # event, terminate, early return
        self._last_t = ctypes.c_double()
        cells: list[Any] = [*self._flags, self._last_t]
        self._refs = tuple(ctypes.byref(x) for x in cells)

    def call(self, kind: str, g: _Group):
        f = self.fn(f"fmi3{kind}{g.type}")
        if g.type == "Binary":
            return f, (self.comp, g.vr, g.nvr, g.sizes, g.val, g.nval)
        return f, (self.comp, g.vr, g.nvr, g.val, g.nval)

    def initialise(self, push) -> None:
        s = self.slave
        s.enterInitializationMode(startTime=0.0)
        push()
        s.exitInitializationMode()

    def reset(self) -> int:
        return self.fn("fmi3Reset")(self.comp)

    def do_step(self, t: float, h: float):
        st = self.do_step_fn(self.comp, t, h, True, *self._refs)
        terminate = bool(self._flags[1].value)
        last = float(self._last_t.value) if (terminate or self._flags[2].value) else None
        return st, terminate, last

    def terminate(self) -> None:
        self.slave.terminate()

    def free(self) -> None:
        self.slave.freeInstance()


_BACKENDS = {"2.0": _Fmi2, "3.0": _Fmi3}


class _Group:
    """The variables of one type in one direction: one value-reference buffer, one call.

    Numbers whose port dtype equals the wire type are views of the ctypes buffer; the rest
    (FMI 2 Booleans, which are ints, strings, binaries) are converted on each transfer.
    """

    def __init__(self, ptype: str, ctype, vars_by_port: dict[str, list[_Var]]) -> None:
        self.type = ptype
        vrs = [v.vr for vs in vars_by_port.values() for v in vs]
        self.nvr = len(vrs)
        self.nval = sum(v.size for vs in vars_by_port.values() for v in vs)
        self.vr = (ctypes.c_uint32 * max(self.nvr, 1))(*vrs)
        self.val = (ctype * max(self.nval, 1))()
        self.sizes: Any = (ctypes.c_size_t * max(self.nval, 1))() if ptype == "Binary" else None
        dtype = port_dtype(ptype)
        self.direct = dtype != np.object_ and np.dtype(ctype) == dtype
        wire: Any = np.ctypeslib.as_array(self.val) if dtype != np.object_ else None
        self.views: dict[str, np.ndarray] = {}
        self.copies: list[tuple[np.ndarray, slice]] = []
        off = 0
        for p, vs in vars_by_port.items():
            size = sum(v.size for v in vs)
            if self.direct:
                self.views[p] = wire[off : off + size]
            else:
                arr = np.zeros(size, dtype=dtype)
                if dtype == np.object_:
                    arr[:] = b"" if ptype == "Binary" else ""
                self.views[p] = arr
                self.copies.append((arr, slice(off, off + size)))
            off += size
        self.wire = wire
        self._keep: list = []  # encoded strings and binaries live until the next push

    def to_wire(self) -> None:
        if self.direct:
            return
        if self.wire is not None:  # numbers of another width (FMI 2 Boolean)
            for arr, sl in self.copies:
                self.wire[sl] = arr
            return
        self._keep = []
        for arr, sl in self.copies:
            for k, x in enumerate(arr, start=sl.start):
                if self.type == "String":
                    data = str(x).encode("utf-8")
                    self._keep.append(data)
                    self.val[k] = data
                else:
                    buf = ctypes.create_string_buffer(bytes(x), max(len(x), 1))
                    self._keep.append(buf)
                    self.val[k] = ctypes.cast(buf, ctypes.POINTER(ctypes.c_uint8))
                    self.sizes[k] = len(x)

    def from_wire(self) -> None:
        if self.direct:
            return
        if self.wire is not None:
            for arr, sl in self.copies:
                arr[:] = self.wire[sl]
            return
        for arr, sl in self.copies:
            for j, k in enumerate(range(sl.start, sl.stop)):
                if self.type == "String":
                    raw = self.val[k]
                    arr[j] = raw.decode("utf-8", "replace") if raw is not None else ""
                else:
                    ptr, n = self.val[k], self.sizes[k]
                    arr[j] = ctypes.string_at(ptr, n) if ptr else b""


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
    ) -> None:
        from fmpy import read_model_description

        self._tmp: str | None = None
        self._closed = False
        self._slave_ready = False
        self.backend: Any = None  # an _Fmi2 or _Fmi3 once the FMU is loaded
        path = os.fspath(path)
        if not os.path.exists(path):
            raise FmuError(f"FMU file {path!r} does not exist")
        try:
            md = read_model_description(path)
        except Exception as exc:
            raise FmuError(f"cannot read the model description of {path!r}: {exc}") from exc
        if md.coSimulation is None:
            raise FmuError(f"FMU {path!r} has no co-simulation interface")
        if md.fmiVersion not in _BACKENDS:
            raise FmuError(f"FMU {path!r} is FMI {md.fmiVersion}: only 2.0 and 3.0 are supported")
        self.fmi_version = md.fmiVersion
        self.model_description = md
        self.name = name or md.coSimulation.modelIdentifier
        try:
            self._setup(path, md, parameters or {}, group_vectors, pattern)
        except BaseException:
            self.close()  # a failed constructor leaves no extracted folder behind
            raise

    def _setup(self, path, md, parameters, group_vectors, pattern) -> None:
        import fmpy

        if os.path.isdir(path):
            unzip = path
        else:
            self._tmp = tempfile.mkdtemp(prefix="zts-fmu-")
            try:
                unzip = fmpy.extract(path, unzipdir=self._tmp)
            except Exception as exc:
                raise FmuError(f"cannot extract FMU {path!r}: {exc}") from exc
        self.unzip_dir = unzip
        self.backend = _BACKENDS[self.fmi_version](self)
        variables = {v.name: v for v in md.modelVariables}
        self._params = [self._parameter(variables, k, v) for k, v in parameters.items()]
        sizes = {k: v for k, v in parameters.items() if isinstance(v, int | np.integer)}
        try:
            ins, outs, ft = fmu_ports(
                md, group_vectors=group_vectors, pattern=pattern, sizes=sizes
            )
        except re.error as exc:
            raise FmuError(f"port pattern {pattern!r} is not a regular expression: {exc}") from exc
        self._in_vars, self._out_vars = ins, outs
        self.input_ports = {
            p: Port(
                sum(v.size for v in vs), default=_concat_starts(vs), unit=vs[0].unit,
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

        def groups(table) -> list[_Group]:
            by_type: dict[str, dict[str, list[_Var]]] = {}
            for p, vs in table.items():
                by_type.setdefault(vs[0].type, {})[p] = vs
            return [_Group(t, ctypes_of[t], ports) for t, ports in by_type.items()]

        self._in_groups = groups(ins)
        self._out_groups = groups(outs)
        self.inputs = {p: a for g in self._in_groups for p, a in g.views.items()}
        self.outputs = {p: a for g in self._out_groups for p, a in g.views.items()}
        self._ft_n = len(ft)
        self._push_needed = True  # until the master says which inputs it drives
        self._pull_needed = True
        self._read_after_step = True
        self._pushed_at = -1
        self._connected: frozenset | None = None  # None: every input (until prepare)
        self._used: frozenset | None = None
        for p, port in self.input_ports.items():
            if port.default is not None:
                self.inputs[p][...] = port.default
        self.messages: list[tuple[int, str, str]] = []
        self.message = ""
        self.terminated_at: float | None = None
        self._terminated = False

    def _parameter(self, variables, pname: str, value):
        if pname not in variables:
            raise FmuError(f"FMU {self.name!r} has no variable {pname!r} to set")
        var = variables[pname]
        if var.causality not in _SETTABLE:
            raise FmuError(
                f"FMU variable {pname!r} has causality {var.causality!r}: only parameters "
                "are set here (an input is set through its port)"
            )
        if var.variability == "constant":
            raise FmuError(f"FMU variable {pname!r} is a constant: it cannot be set")
        ptype = port_type_of(self.fmi_version, var.type)
        if ptype is None:
            raise FmuError(f"FMU variable {pname!r} is of FMI type {var.type}: not settable here")
        by_name = variables
        size = _dimension_size(var, by_name, {})
        many = (
            isinstance(value, list | tuple | np.ndarray)
            and not isinstance(value, bytes | str)
        )  # fmt: skip
        items = list(value) if many else [value]
        if many and len(items) != size:
            raise FmuError(
                f"parameter {pname!r} has {size} elements: {len(items)} values were given"
            )
        if not many and size != 1:
            items = items * size
        vals = [_check_value(pname, ptype, x) for x in items]
        return var.valueReference, ptype, vals, pname

    # ------------------------------------------------------------ set-up
    def _log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else ""
        self.messages.append((int(status), cat, text))

    def _make_slave(self) -> None:
        be = self.backend
        try:
            be.instantiate()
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

        def pick(groups, kind, wanted):
            fast, slow = [], []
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
        for vr, ptype, vals, pname in self._params:
            g = _Group(ptype, be.ctypes_of[ptype], {})
            g.vr = (ctypes.c_uint32 * 1)(vr)
            g.nvr, g.nval = 1, len(vals)
            g.val = (be.ctypes_of[ptype] * len(vals))()
            g.sizes = (ctypes.c_size_t * len(vals))()
            if ptype == "String":
                enc = [str(x).encode("utf-8") for x in vals]
                for k, e in enumerate(enc):
                    g.val[k] = e
            elif ptype == "Binary":
                bufs = [ctypes.create_string_buffer(x, max(len(x), 1)) for x in vals]
                for k, (b, x) in enumerate(zip(bufs, vals, strict=True)):
                    g.val[k] = ctypes.cast(b, ctypes.POINTER(ctypes.c_uint8))
                    g.sizes[k] = len(x)
            else:
                for k, x in enumerate(vals):
                    g.val[k] = x
            f, args = be.call("Set", g)
            st = f(*args)
            if st > 1:
                shown = vals[0] if len(vals) == 1 else vals
                raise FmuError(
                    f"FMU {self.name!r} refused parameter {pname!r} = {shown!r} (status {st})"
                    + (f": {self._last_messages()}" if self.messages else "")
                )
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

    def _last_messages(self) -> str:
        return "; ".join(m[2] for m in self.messages[-3:])

    def _push_all(self) -> int:
        st = self._push(*self._all_in)
        if st > 1:
            raise FmuError(f"setting the inputs returned status {st}")
        return st

    def _push(self, fast=None, slow=None) -> int:
        st = 0
        for f, args, _ in self._fast_in if fast is None else fast:
            st = max(st, f(*args))
        for f, args, g in self._slow_in if slow is None else slow:
            g.to_wire()
            st = max(st, f(*args))
        return st

    def _pull(self, fast=None, slow=None) -> int:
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
        st, terminate, last = self.backend.do_step(n * h, h)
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


def _check_value(pname: str, ptype: str, x):
    if ptype in ("Float64", "Float32"):
        if isinstance(x, bool) or not isinstance(x, int | float | np.integer | np.floating):
            raise FmuError(f"parameter {pname!r} = {x!r}: a {ptype} needs a number")
        f = float(x)
        if not math.isfinite(f):
            raise FmuError(f"parameter {pname!r} = {x!r}: it must be finite")
        return f
    if ptype in _INT_RANGES:
        if isinstance(x, bool) or not (
            isinstance(x, int | np.integer) or (isinstance(x, float) and x.is_integer())
        ):
            raise FmuError(f"parameter {pname!r} = {x!r}: a {ptype} needs an integer")
        lo, hi = _INT_RANGES[ptype]
        if not lo <= int(x) <= hi:
            raise FmuError(f"parameter {pname!r} = {x!r}: outside the {ptype} range [{lo}, {hi}]")
        return int(x)
    if ptype == "Boolean":
        if not isinstance(x, bool | np.bool_) and x not in (0, 1):
            raise FmuError(f"parameter {pname!r} = {x!r}: a Boolean needs true or false")
        return bool(x)
    if ptype == "String":
        if not isinstance(x, str):
            raise FmuError(f"parameter {pname!r} = {x!r}: a String needs text")
        return x
    if not isinstance(x, bytes | bytearray):
        raise FmuError(f"parameter {pname!r} = {x!r}: a Binary needs bytes")
    return bytes(x)


def _concat_starts(vs) -> tuple | None:
    vals: list = []
    for v in vs:
        if v.start is None:
            return None
        vals.extend(v.start)
    return tuple(vals)
