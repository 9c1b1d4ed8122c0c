"""Model Exchange FMUs as fixed-step blocks: an integrator between communication points.

A Model Exchange FMU gives derivatives, event indicators and event updates; the block
integrates it from t_n to t_{n+1} = (n + 1) h with its inputs held, the way fmpy's
``simulate_fmu`` does (fmpy.simulation.simulateME), so the two agree to the solver's
round-off with the same solver and step:

- the integrator runs to the next communication point, or to the FMU's next time event
  if that comes first (time events, FMI 2.0 3.2.2 / FMI 3.0 3.1);
- inputs the master drives are held over the step: CVODE starts afresh at each
  communication point (an input jump is a discontinuity of the right-hand side; an FMU
  without driven inputs keeps its history, as in fmpy);
- a zero crossing of an event indicator stops it there (state events: CVODE's root
  finding; the fixed-step solvers test the sign at the end of each sub-step);
- after each accepted step, ``completedIntegratorStep`` may ask for event mode (step
  events);
- at an event: event mode, ``newDiscreteStates`` (FMI 2) / ``updateDiscreteStates``
  (FMI 3) until no new discrete states are needed, continuous-time mode, the integrator
  re-initialised; a terminate request ends the run at that time.

Solvers, chosen per block: "cvode" (fmpy's binding of SUNDIALS CVODE, BDF, relative
tolerance 1e-5 and maximum step as fmpy sets them unless given), "euler" (fmpy's
ForwardEuler, at ``substeps`` sub-steps a communication step) and "rk4" (the classic
explicit Runge-Kutta scheme at ``substeps`` sub-steps: four lines that no well-kept
library offers at a fixed step over FMU callbacks; scipy's are adaptive).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from cosim.engine.fmi_backends import Backend, Fmi2, Fmi3
from zts_fmu.errors import ZtsError

__all__ = ["Fmi2Me", "Fmi3Me", "ME_BACKENDS", "SOLVERS", "MeError", "Rk4"]

SOLVERS = ("cvode", "euler", "rk4")


class MeError(ZtsError, ValueError):
    """A Model Exchange block set up with bad solver settings; names the value."""


def _isclose(a: float, b: float) -> bool:
    # fmpy.simulation.isclose: the same test, so events and grid points fall alike
    return math.isclose(a, b)


class Rk4:
    """Classic fourth-order Runge-Kutta over the FMU's callbacks, the interface of fmpy's
    solvers: ``step(t, t_next)`` -> (state event, roots, time reached)."""

    def __init__(self, nx: int, nz: int, get_x: Any, set_x: Any, get_dx: Any, get_z: Any,
                 set_time: Any) -> None:  # fmt: skip
        self.get_x, self.set_x, self.get_dx, self.get_z, self.set_time = (
            get_x, set_x, get_dx, get_z, set_time)  # fmt: skip
        self.x = np.zeros(nx)
        self.dx = np.zeros(nx)
        self.z = np.zeros(nz)
        self.prez = np.zeros(nz)
        self._px = self.x.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._pdx = self.dx.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._pz = self.z.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        if nz:
            self.get_z(self._pz, nz)

    def _f(self, t: float, x: np.ndarray) -> np.ndarray:
        self.set_time(t)
        self.x[:] = x
        self.set_x(self._px, self.x.size)
        self.get_dx(self._pdx, self.dx.size)
        return self.dx.copy()

    def step(self, t: float, t_next: float) -> tuple[bool, np.ndarray, float]:
        self.get_x(self._px, self.x.size)
        x0 = self.x.copy()
        dt = t_next - t
        k1 = self._f(t, x0)
        k2 = self._f(t + dt / 2, x0 + dt / 2 * k1)
        k3 = self._f(t + dt / 2, x0 + dt / 2 * k2)
        k4 = self._f(t_next, x0 + dt * k3)
        self.set_time(t_next)
        self.x[:] = x0 + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.set_x(self._px, self.x.size)
        self.prez[:] = self.z
        if self.z.size:
            self.get_z(self._pz, self.z.size)
        roots = np.where((self.prez < 0) & (self.z >= 0), -1,
                         np.where((self.prez > 0) & (self.z <= 0), 1, 0)).astype(np.int32)
        return bool(np.any(roots != 0)), roots, t_next

    def reset(self, time: float) -> None:
        if self.z.size:
            self.get_z(self._pz, self.z.size)


class _MeLoop:
    """The integration and event loop shared by FMI 2 and 3 (mixed into their back ends)."""

    me = True
    solver_name = "cvode"
    substeps = 1
    relative_tolerance = 1e-5
    max_step = math.inf
    held_inputs = False  # the master drives inputs: each step is a new initial-value problem
    slave: Any
    model_description: Any

    def _event_update(self) -> tuple[bool, bool, float | None]:
        raise NotImplementedError

    def _get_dx(self) -> Callable[..., Any]:
        raise NotImplementedError

    def _settle_events(self) -> bool:
        """Update discrete states until none is needed; True if termination is asked."""
        more, terminate = True, False
        while more and not terminate:
            more, terminate, self._next_event = self._event_update()
        return terminate

    def _start_solver(self, t0: float) -> None:
        md, s = self.model_description, self.slave
        nx, nz = md.numberOfContinuousStates, md.numberOfEventIndicators
        args = dict(nx=nx, nz=nz, get_x=s.getContinuousStates, set_x=s.setContinuousStates,
                    get_dx=self._get_dx(), get_z=s.getEventIndicators)  # fmt: skip
        if self.solver_name == "cvode":
            from fmpy.sundials import CVodeSolver

            self.solver = CVodeSolver(
                get_nominals=s.getNominalsOfContinuousStates, set_time=s.setTime,
                startTime=t0, maxStep=self.max_step, relativeTolerance=self.relative_tolerance,
                input=_NoInput(), **args,
            )  # fmt: skip
        elif self.solver_name == "euler":
            from fmpy.simulation import ForwardEuler

            self.solver = ForwardEuler(input=_NoInput(), **args)
        else:
            self.solver = Rk4(set_time=s.setTime, **args)

    def initialise_me(self, terminate: bool) -> None:
        if terminate:
            raise RuntimeError("the model asked to terminate during its initial event update")
        self.slave.enterContinuousTimeMode()
        self._start_solver(0.0)
        self.time = 0.0

    def do_step(self, t: float, h: float) -> tuple[int, bool, float | None]:
        """Integrate from t to t + h with the inputs held, handling every event on the way
        (fmpy.simulation.simulateME's loop); returns (status, terminate, last time)."""
        s = self.slave
        target = t + h
        if self.held_inputs and t > 0.0:
            # an input set at t_n is a jump of the right-hand side (zero-order hold): the
            # multistep history before it must not carry over
            self.solver.reset(self.time)
        fixed = self.solver_name != "cvode"
        sub = h / self.substeps
        time = self.time
        needs_step_event = self.model_description.modelExchange.needsCompletedIntegratorStep
        while not (time > target or _isclose(time, target)):
            nxt = target
            if fixed:  # the next sub-step of the fixed grid inside this step
                k = math.floor((time - t) / sub + 1e-9) + 1
                nxt = min(target, t + k * sub)
            ne = self._next_event
            time_event = False
            if ne is not None and nxt > ne and not _isclose(nxt, ne):
                nxt = ne
            if ne is not None and _isclose(nxt, ne):
                time_event = True
            state_event, _roots, time = self.solver.step(time, nxt)
            s.setTime(time)
            step_event, terminate = False, False
            if needs_step_event:
                step_event, terminate = s.completedIntegratorStep()
                if terminate:
                    self.time = time
                    return 0, True, time
            if time_event or state_event or step_event:
                s.enterEventMode()
                if self._settle_events():
                    self.time = time
                    return 0, True, time
                s.enterContinuousTimeMode()
                self.solver.reset(time)
        self.time = target
        return 0, False, None


class _NoInput:
    """fmpy's solvers call input.apply(t): the block's inputs are held in the FMU."""

    def apply(self, *args: Any, **kwargs: Any) -> None:
        return None


class Fmi2Me(_MeLoop, Fmi2):
    """FMI 2.0 Model Exchange (fmpy's FMU2Model) under an integrator."""

    def _get_dx(self) -> Callable[..., Any]:
        return self.slave.getDerivatives

    def _event_update(self) -> tuple[bool, bool, float | None]:
        more, term, _nom, _val, defined, nxt = self.slave.newDiscreteStates()
        return bool(more), bool(term), (float(nxt) if defined else None)

    def initialise(self, push: Callable[[], int]) -> None:
        s = self.slave
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        push()
        s.exitInitializationMode()
        self.initialise_me(self._settle_events())

    def reset(self) -> int:
        return self.fn("fmi2Reset")(self.comp)


class Fmi3Me(_MeLoop, Fmi3):
    """FMI 3.0 Model Exchange (fmpy's FMU3Model) under an integrator."""

    def _get_dx(self) -> Callable[..., Any]:
        return self.slave.getContinuousStateDerivatives

    def _event_update(self) -> tuple[bool, bool, float | None]:
        more, term, _nom, _val, defined, nxt = self.slave.updateDiscreteStates()
        return bool(more), bool(term), (float(nxt) if defined else None)

    def initialise(self, push: Callable[[], int]) -> None:
        s = self.slave
        s.enterInitializationMode(startTime=0.0)
        push()
        s.exitInitializationMode()
        self.initialise_me(self._settle_events())


ME_BACKENDS: dict[str, type[Backend]] = {"2.0": Fmi2Me, "3.0": Fmi3Me}
"""The Model Exchange back end of each FMI version."""
