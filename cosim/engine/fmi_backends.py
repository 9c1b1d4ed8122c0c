"""The two FMI standards behind one interface, and the buffers values travel in.

A back end (``Fmi2`` or ``Fmi3``) holds the C functions of its standard: instantiation
with a logger of the instance's own, typed set/get, doStep and its status. The FMI
standard is chosen once, at instantiation; the block above never tests the version.

A ``ValueGroup`` is the variables of one type in one direction: one value-reference
buffer and one C call. The hot loop calls the library's C functions directly, with these
buffers made once, because fmpy's Python-level getReal/setReal build new ctypes arrays on
every call.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cosim.engine.fmu_variables import FmuVar
from zts_fmu.blocks.contract import port_dtype

__all__ = ["Backend", "Fmi2", "Fmi3", "BACKENDS", "ValueGroup", "parameter_group", "FmiLog"]

FmiLog = Callable[[int, "bytes | None", "bytes | None"], None]
"""Where a back end sends what the FMU logs: log(status, category, message)."""


class Backend:
    """One FMI standard: instantiation, typed set/get by C function, doStep, status.

    Parameters
    ----------
    model_description : fmpy ModelDescription of the FMU
    unzip_dir : the folder the FMU is extracted to
    on_log : log(status, category, message), called with what the FMU logs
    """

    ctypes_of: dict[str, Any]
    fmi_version: str
    me = False  # Model Exchange (cosim.engine.me_stepping) rather than co-simulation
    do_step_fn: Any = None  # the C doStep of a co-simulation FMU

    def __init__(self, model_description: Any, unzip_dir: str, on_log: FmiLog) -> None:
        self.model_description = model_description
        self.unzip_dir = unzip_dir
        self.on_log = on_log
        # fmpy's slave and its component pointer (fmpy has no type information)
        self.slave: Any = None
        self.comp: Any = None

    def fn(self, name: str) -> Any:
        """The C function ``name`` of the FMU's library."""
        return self.slave._functions[name]

    # what a standard provides
    def instantiate(self, name: str) -> None:
        """Load the library and instantiate the FMU as instance ``name``."""
        raise NotImplementedError

    def call(self, kind: str, g: ValueGroup) -> tuple[Any, tuple[Any, ...]]:
        """(C function, its arguments) that sets (kind "Set") or gets ("Get") one group."""
        raise NotImplementedError

    def initialise(self, push: Callable[[], int]) -> None:
        """Initialise at t = 0, with ``push`` setting the inputs in initialisation mode."""
        raise NotImplementedError

    def reset(self) -> int:
        """Reset the instance to its state after instantiation; returns the FMI status."""
        raise NotImplementedError

    def do_step(self, t: float, h: float) -> tuple[int, bool, float | None]:
        """doStep from t [s] by h [s]; returns (status, terminate requested, last
        successful time [s] or None)."""
        raise NotImplementedError

    def terminate(self) -> None:
        """End the simulation of the instance."""
        self.slave.terminate()

    def free(self) -> None:
        """Free the instance."""
        self.slave.freeInstance()


_LOG_SINK = ctypes.CFUNCTYPE(
    None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p
)


class _LogEnv(ctypes.Structure):
    _fields_ = [("sink", _LOG_SINK)]


_LOGGER_LIB = None


def _fmi2_logger() -> ctypes.CDLL:
    """The compiled FMI 2 logger (cosim/engine/c/fmi2_logger.c), built once into the private cache.

    fmpy's own logger proxy keeps one process-wide Python logger: an FmuBlock that set it
    would take over (and, once collected, crash) fmpy's default logger for every other
    FMU of the process. This one formats the message in C and calls the sink of the
    instance it was given, through componentEnvironment.
    """
    global _LOGGER_LIB
    if _LOGGER_LIB is None:
        from zts_fmu.toolchain import cached_library

        src = Path(__file__).resolve().parent / "c" / "fmi2_logger.c"
        _LOGGER_LIB = cached_library("fmi2_logger", src)
    return _LOGGER_LIB


class Fmi2(Backend):
    """FMI 2.0 co-simulation (fmpy's FMU2Slave, with the C logger of _fmi2_logger)."""

    fmi_version = "2.0"
    # fmi2Boolean is an int, fmi2Integer an int: the wire types differ from the port types
    ctypes_of = {"Float64": ctypes.c_double, "Int32": ctypes.c_int, "Boolean": ctypes.c_int,
                 "String": ctypes.c_char_p}  # fmt: skip
    _names = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}

    def instantiate(self, name: str) -> None:
        """Load the library and instantiate the FMU as instance ``name``."""
        from fmpy import fmi2

        md = self.model_description
        cls, iface = (fmi2.FMU2Model, md.modelExchange) if self.me else (fmi2.FMU2Slave,
                                                                        md.coSimulation)
        slave = cls(
            guid=md.guid, unzipDirectory=self.unzip_dir,
            modelIdentifier=iface.modelIdentifier, instanceName=name,
        )  # fmt: skip
        cb = fmi2.fmi2CallbackFunctions()
        on_log = self.on_log
        self._sink = _LOG_SINK(lambda env, inst, status, cat, msg: on_log(status, cat, msg))
        self._env = _LogEnv(self._sink)
        cb.logger = ctypes.cast(_fmi2_logger().zts_fmi2_logger, fmi2.fmi2CallbackLoggerTYPE)
        cb.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
        cb.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
        cb.componentEnvironment = ctypes.cast(ctypes.pointer(self._env), ctypes.c_void_p)
        self._callbacks = cb  # the FMU may keep the pointer until freeInstance
        slave.instantiate(callbacks=cb, loggingOn=False)
        self.slave, self.comp = slave, slave.component
        self.do_step_fn = None if self.me else self.fn("fmi2DoStep")
        self._bool = ctypes.c_int()
        self._real = ctypes.c_double()

    def call(self, kind: str, g: ValueGroup) -> tuple[Any, tuple[Any, ...]]:
        return self.fn(f"fmi2{kind}{self._names[g.type]}"), (self.comp, g.vr, g.nvr, g.val)

    def initialise(self, push: Callable[[], int]) -> None:
        s = self.slave
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        push()
        s.exitInitializationMode()

    def reset(self) -> int:
        return self.fn("fmi2Reset")(self.comp)

    def do_step(self, t: float, h: float) -> tuple[int, bool, float | None]:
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


class Fmi3(Backend):
    """FMI 3.0 co-simulation (fmpy's FMU3Slave)."""

    fmi_version = "3.0"
    ctypes_of = {
        "Float64": ctypes.c_double, "Float32": ctypes.c_float,
        "Int8": ctypes.c_int8, "UInt8": ctypes.c_uint8, "Int16": ctypes.c_int16,
        "UInt16": ctypes.c_uint16, "Int32": ctypes.c_int32, "UInt32": ctypes.c_uint32,
        "Int64": ctypes.c_int64, "UInt64": ctypes.c_uint64, "Boolean": ctypes.c_bool,
        "String": ctypes.c_char_p, "Binary": ctypes.POINTER(ctypes.c_uint8),
    }  # fmt: skip

    def instantiate(self, name: str) -> None:
        """Load the library and instantiate the FMU as instance ``name``."""
        from fmpy import fmi3

        md = self.model_description
        cls, iface = (fmi3.FMU3Model, md.modelExchange) if self.me else (fmi3.FMU3Slave,
                                                                        md.coSimulation)
        slave = cls(
            guid=md.instantiationToken, unzipDirectory=self.unzip_dir,
            modelIdentifier=iface.modelIdentifier, instanceName=name,
        )  # fmt: skip
        on_log = self.on_log
        slave.instantiate(logMessage=lambda env, status, cat, msg: on_log(status, cat, msg))
        self.slave, self.comp = slave, slave.component
        self.do_step_fn = None if self.me else self.fn("fmi3DoStep")
        self._flags = [ctypes.c_bool() for _ in range(3)]  # event, terminate, early return
        self._last_t = ctypes.c_double()
        cells: list[Any] = [*self._flags, self._last_t]
        self._refs = tuple(ctypes.byref(x) for x in cells)

    def call(self, kind: str, g: ValueGroup) -> tuple[Any, tuple[Any, ...]]:
        f = self.fn(f"fmi3{kind}{g.type}")
        if g.type == "Binary":
            return f, (self.comp, g.vr, g.nvr, g.sizes, g.val, g.nval)
        return f, (self.comp, g.vr, g.nvr, g.val, g.nval)

    def initialise(self, push: Callable[[], int]) -> None:
        s = self.slave
        s.enterInitializationMode(startTime=0.0)
        push()
        s.exitInitializationMode()

    def configure(self, values: Callable[[], None]) -> None:
        """Set structural parameters in Configuration Mode (FMI 3.0, 5.1), before
        initialisation."""
        self.slave.enterConfigurationMode()
        values()
        self.slave.exitConfigurationMode()

    def reset(self) -> int:
        return self.fn("fmi3Reset")(self.comp)

    def do_step(self, t: float, h: float) -> tuple[int, bool, float | None]:
        st = self.do_step_fn(self.comp, t, h, True, *self._refs)
        terminate = bool(self._flags[1].value)
        last = float(self._last_t.value) if (terminate or self._flags[2].value) else None
        return st, terminate, last


BACKENDS: dict[str, type[Backend]] = {"2.0": Fmi2, "3.0": Fmi3}
"""The back end of each FMI version."""


class ValueGroup:
    """The variables of one type in one direction: one value-reference buffer, one call.

    Numbers whose port dtype equals the wire type are views of the ctypes buffer; the rest
    (FMI 2 Booleans, which are ints, strings, binaries) are converted on each transfer.
    """

    def __init__(self, ptype: str, ctype: Any, vars_by_port: dict[str, list[FmuVar]]) -> None:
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
        self._keep: list[Any] = []  # encoded strings and binaries live until the next push

    def to_wire(self) -> None:
        """The port values into the wire buffer, where they are not a view of it."""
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
        """The wire buffer into the port values, where they are not a view of it."""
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


def parameter_group(ptype: str, ctype: Any, vr: int, vals: Sequence[Any]) -> ValueGroup:
    """One parameter's values (already checked, fmu_variables.parameter_values) in a
    group of their own, ready for one set call; the group keeps the encoded texts and
    binaries alive."""
    g = ValueGroup(ptype, ctype, {})
    g.vr = (ctypes.c_uint32 * 1)(vr)
    g.nvr, g.nval = 1, len(vals)
    g.val = (ctype * len(vals))()
    g.sizes = (ctypes.c_size_t * len(vals))()
    if ptype == "String":
        g._keep = [str(x).encode("utf-8") for x in vals]
        for k, e in enumerate(g._keep):
            g.val[k] = e
    elif ptype == "Binary":
        g._keep = [ctypes.create_string_buffer(x, max(len(x), 1)) for x in vals]
        for k, (b, x) in enumerate(zip(g._keep, vals, strict=True)):
            g.val[k] = ctypes.cast(b, ctypes.POINTER(ctypes.c_uint8))
            g.sizes[k] = len(x)
    else:
        for k, x in enumerate(vals):
            g.val[k] = x
    return g
