"""A thin uniform driver over fmpy's FMU2Slave / FMU3Slave for the FMU tests.

It keeps the log messages the FMU sends through the importer's callback, and maps the
shaper's arrays (A_1..A_N in FMI 2, A in FMI 3) so that tests read the same for both.
"""

from __future__ import annotations

import ctypes

import fmpy
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave

__all__ = ["Driver"]


class Driver:
    """One loaded FMU (FMI 2 or 3 co-simulation) with its log.

    Parameters
    ----------
    path : .fmu file
    unzip_dir : folder to extract into (extracted once per Driver)
    guid : token to pass instead of the modelDescription's (to test the refusal)
    instantiate : instantiate now
    """

    def __init__(self, path, unzip_dir=None, name="inst", *, guid=None, instantiate=True):
        self.md = fmpy.read_model_description(str(path))
        self.version = int(self.md.fmiVersion[0])
        self.dir = fmpy.extract(str(path), unzipdir=unzip_dir)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log: list[tuple[int, str]] = []
        mid = self.md.coSimulation.modelIdentifier
        guid = guid or self.md.guid
        if self.version == 2:
            self.slave = FMU2Slave(
                guid=guid, unzipDirectory=self.dir, modelIdentifier=mid, instanceName=name
            )
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(self._log2)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
            self._callbacks = cb
        else:
            self.slave = FMU3Slave(
                guid=guid, unzipDirectory=self.dir, modelIdentifier=mid, instanceName=name
            )
        if instantiate:
            self.instantiate()

    # ---- log callbacks -----------------------------------------------------------------
    def _log2(self, env, instance_name, status, category, message):
        self.log.append((int(status), message.decode()))

    def _log3(self, env, status, category, message):
        self.log.append((int(status), message.decode()))

    def messages(self) -> str:
        return "\n".join(m for _, m in self.log)

    # ---- life cycle ----------------------------------------------------------------------
    def instantiate(self):
        if self.version == 2:
            self.slave.instantiate(callbacks=self._callbacks)
        else:
            self.slave.instantiate(logMessage=self._log3)

    def free_instance(self):
        """Free the instance but keep the library loaded (for instantiate/free cycles)."""
        if self.version == 2:
            self.slave.fmi2FreeInstance(self.slave.component)
        else:
            self.slave.fmi3FreeInstance(self.slave.component)

    def enter_init(self, start_time=0.0):
        if self.version == 2:
            self.slave.setupExperiment(startTime=start_time)
            self.slave.enterInitializationMode()
        else:
            self.slave.enterInitializationMode(startTime=start_time)

    def exit_init(self):
        self.slave.exitInitializationMode()

    def initialize(self, values=None, start_time=0.0):
        self.enter_init(start_time)
        for name, value in (values or {}).items():
            self.set(name, value)
        self.exit_init()

    def do_step(self, t, h):
        self.slave.doStep(t, h)

    def do_step_status(self, t, h) -> int:
        """doStep returning the FMI status (0 OK, 1 warning, 3 error) instead of raising."""
        try:
            if self.version == 2:
                return int(self.slave.fmi2DoStep(self.slave.component, t, h, True))
            flags = [ctypes.c_bool(False) for _ in range(3)]
            last = ctypes.c_double(0.0)
            return int(
                self.slave.fmi3DoStep(
                    self.slave.component, t, h, True, *map(ctypes.byref, flags),
                    ctypes.byref(last),
                )
            )  # fmt: skip
        except FMICallException as exc:
            return int(exc.status)

    def close(self):
        try:
            self.slave.terminate()
        except Exception:  # noqa: BLE001 - closing after an error: free regardless
            pass
        self.slave.freeInstance()

    # ---- values by name ------------------------------------------------------------------
    def _type(self, name):
        for v in self.md.modelVariables:
            if v.name == name or (self.version == 2 and v.name == f"{name}_1"):
                return v.type
        raise KeyError(name)

    def set(self, name, value):
        """Set a scalar, or a whole array (FMI 2: name_1 .. name_N)."""
        typ = self._type(name)
        if isinstance(value, list | tuple):
            if self.version == 2:
                vrs = [self.vr[f"{name}_{i + 1}"] for i in range(len(value))]
                {"Real": self.slave.setReal, "Integer": self.slave.setInteger}[typ](vrs, value)
            else:
                self.slave.setFloat64([self.vr[name]], list(value))
            return
        vr = [self.vr[name]]
        if self.version == 2:
            setter = {
                "Real": self.slave.setReal,
                "Integer": self.slave.setInteger,
                "Boolean": self.slave.setBoolean,
            }[typ]
        else:
            setter = {
                "Float64": self.slave.setFloat64,
                "Int32": self.slave.setInt32,
                "Boolean": self.slave.setBoolean,
            }[typ]
        setter(vr, [value])

    def get_real(self, names):
        vrs = [self.vr[n] for n in names]
        if self.version == 2:
            return self.slave.getReal(vrs)
        return self.slave.getFloat64(vrs)

    def get_bool(self, name):
        return bool(self.slave.getBoolean([self.vr[name]])[0])

    def get_state(self):
        return self.slave.getFMUstate() if self.version == 2 else self.slave.getFMUState()

    def set_state(self, state):
        if self.version == 2:
            self.slave.setFMUstate(state)
        else:
            self.slave.setFMUState(state)

    def free_state(self, state):
        if self.version == 2:
            self.slave.freeFMUstate(state)
        else:
            self.slave.freeFMUState(state)

    def serialize(self, state) -> bytes:
        if self.version == 2:
            return self.slave.serializeFMUstate(state)
        return self.slave.serializeFMUState(state)

    def deserialize(self, data: bytes):
        if self.version == 2:
            return self.slave.deSerializeFMUstate(data)
        return self.slave.deserializeFMUState(data)
