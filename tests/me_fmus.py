"""The project's own small Model Exchange FMUs for CI (sources in tests/fmus/me/), built with
the project's FMU builder: Dahlquist (x' = -k x), VanDerPol, BouncingBall (state events)
and Stair (time events, a terminate request), the behaviour of the Reference FMUs of the
same names. tests/test_cosim/engine/test_fmu_me.py runs them against fmpy."""

from __future__ import annotations

from pathlib import Path

from zts_fmu.fmu import build_fmu
from zts_fmu.fmu.table import ModelSpec, Variable

HERE = Path(__file__).resolve().parent / "fmus" / "me"

V = Variable
MODELS = {
    "Dahlquist": (10.0, 0.1, [
        V("x0", "Float64", "parameter", "fixed", "initial x", "x0", start=(1.0,)),
        V("k", "Float64", "parameter", "fixed", "rate k", "k", start=(1.0,)),
        V("x", "Float64", "output", "continuous", "the state x", "x"),
        V("der_x", "Float64", "local", "continuous", "dx/dt = -k x", "der_x", derivative="x"),
    ]),
    "VanDerPol": (20.0, 0.01, [
        V("x0_start", "Float64", "parameter", "fixed", "initial x0", "x0_start", start=(2.0,)),
        V("x1_start", "Float64", "parameter", "fixed", "initial x1", "x1_start", start=(0.0,)),
        V("mu", "Float64", "parameter", "fixed", "damping mu", "mu", start=(1.0,)),
        V("x0", "Float64", "output", "continuous", "the state x0", "x0"),
        V("x1", "Float64", "output", "continuous", "the state x1", "x1"),
        V("der_x0", "Float64", "local", "continuous", "dx0/dt", "der_x0", derivative="x0"),
        V("der_x1", "Float64", "local", "continuous", "dx1/dt", "der_x1", derivative="x1"),
    ]),
    "BouncingBall": (3.0, 0.01, [
        V("h0", "Float64", "parameter", "fixed", "initial height", "h0", start=(1.0,), unit="m"),
        V("g", "Float64", "parameter", "fixed", "gravity", "g", start=(-9.81,), unit="m/s2"),
        V("e", "Float64", "parameter", "tunable", "coefficient of restitution", "e",
          start=(0.7,)),
        V("v_min", "Float64", "parameter", "fixed", "slowest bounce", "v_min", start=(0.1,),
          unit="m/s"),
        V("h", "Float64", "output", "continuous", "height", "h", unit="m"),
        V("v", "Float64", "output", "continuous", "velocity", "v", unit="m/s"),
        V("der_h", "Float64", "local", "continuous", "dh/dt", "der_h", derivative="h",
          unit="m/s"),
        V("der_v", "Float64", "local", "continuous", "dv/dt", "der_v", derivative="v",
          unit="m/s2"),
        V("z", "Float64", "local", "continuous", "event indicator: the height", "z",
          event_indicator=True, unit="m"),
        V("resting", "Boolean", "local", "discrete", "at rest on the ground", "resting"),
    ]),
    "Stair": (10.0, 0.2, [
        V("stop_at", "Int32", "parameter", "fixed", "count at which the run ends", "stop_at",
          start=(9,)),
        V("counter", "Int32", "output", "discrete", "full seconds counted", "counter"),
        V("clock", "Float64", "local", "continuous", "a clock, x' = 1", "clock", unit="s"),
        V("der_clock", "Float64", "local", "continuous", "d clock / dt", "der_clock",
          derivative="clock"),
    ]),
}  # fmt: skip


def build_me_fmu(name: str, fmi_version: int, out: Path) -> Path:
    """Build one of MODELS as a Model Exchange FMU into ``out``."""
    stop, step, variables = MODELS[name]
    spec = ModelSpec(
        model_identifier=name, model_name=name,
        description=f"{name}: the project's own Model Exchange test model",
        variables=tuple(variables), model_source=f"{name.lower()}.c",
        model_header="me_common.h", step=step, stop_time=stop,
        extra_sources=("me_common.c",), extra_config=f"#define ME_OUTPUT_INTERVAL {step!r}",
        source_dirs=(str(HERE),), interface="model-exchange",
    )  # fmt: skip
    return build_fmu(spec, fmi_version=fmi_version, out_dir=out).path
