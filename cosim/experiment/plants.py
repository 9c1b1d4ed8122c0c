"""Plants as objects that know their ports: the Python robot, the linear axes, a plant FMU.

A plant kind is one entry of :data:`PLANTS` (name -> class, as python-can's
``can.interfaces.BACKENDS``); the runner looks the scenario's ``plant.kind`` up once and
then talks to the object. Every plant takes the joint setpoints under the names of
zts_fmu.blocks.contract.PORT_NAMES (``q_ref`` [rad], ``v_ff`` [rad/s], ``a_ff`` [rad/s^2]) and
gives ``q_link`` [rad] and ``qd_link`` [rad/s]; :meth:`Plant.wire` adds it to a master
between a joint command and the sensors, so the wiring is written once.

A plant FMU names its variables its own way: ``[plant.ports]`` maps our signals to them
(a pattern over the joint number, ``"j{i}_q_ref"``, or a list of one name per joint) with
the unit the FMU uses (``rad`` or ``deg``, and their rates). :func:`check_fmu_ports` reads
the model description before the run and names what the FMU offers when a mapping does not
fit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from cosim.engine.blocks import Gather, Scatter
from cosim.experiment.plant_ports import (
    DEFAULT_FMU_PORTS,
    N_JOINTS,
    PLANT_SIGNALS,
    PlantError,
    names_of,
    parse_port_map,
)
from zts_fmu.blocks.contract import Block

if TYPE_CHECKING:
    import pinocchio as pin
    from fmpy.model_description import ModelDescription

    from cosim.engine.master import Master
    from cosim.experiment.settings import PlantSettings

__all__ = [
    "PlantError",
    "Plant",
    "PythonRobotPlant",
    "LinearAxesPlant",
    "FmuPlant",
    "PLANTS",
    "PLANT_SIGNALS",
    "DEFAULT_FMU_PORTS",
    "make_plant",
    "check_fmu_ports",
    "ports_against",
    "parse_port_map",
]

@dataclass
class Wired:
    """Where a wired plant's link positions and velocities can be read ('block.port')."""

    q_link: str
    qd_link: str


class Plant:
    """One plant kind: builds its block and wires it between the command and the sensors.

    Subclasses set ``kind`` and implement :meth:`make_block`; ``ports`` maps our signals
    (PLANT_SIGNALS) to the block's port names, None where the plant has no such port;
    ``about_zero`` says the plant moves about zero (a linearised model), so the run
    subtracts the start pose on the way in and adds it back on the way out.
    """

    kind = ""
    about_zero = False

    def __init__(
        self, spec: PlantSettings, h: float, q_start: ArrayLike, model: pin.Model
    ) -> None:
        self.h = h
        self.q_start = np.asarray(q_start, dtype=float)
        self.model = model
        self.ports: dict[str, str | None] = {}

    def make_block(self) -> Block:  # pragma: no cover - every kind overrides it
        raise NotImplementedError

    def wire(self, m: Master, q_ref: str, v_ff: str | None, a_ff: str | None) -> Wired:
        """Add the plant (and its adapters) to master ``m``; connect the command signals.

        ``q_ref``, ``v_ff`` and ``a_ff`` are the 'block.port' outputs of the joint
        command (None: not offered); a plant without a port for one ignores it.
        """
        blk = m.add(self.make_block())
        name = blk.name
        p = self.ports
        if self.about_zero:
            from cosim.engine.blocks import JointOffset

            m.add(JointOffset(self.q_start, subtract=True, name="to_plant"))
            m.add(JointOffset(self.q_start, subtract=False, name="from_plant"))
            m.connect(q_ref, "to_plant.u")
            m.connect("to_plant.y", f"{name}.{p['q_ref']}")
            m.connect(f"{name}.{p['q_link']}", "from_plant.u")
            q_link = "from_plant.y"
        else:
            m.connect(q_ref, f"{name}.{p['q_ref']}")
            q_link = f"{name}.{p['q_link']}"
        if p.get("v_ff") and v_ff:
            m.connect(v_ff, f"{name}.{p['v_ff']}")
        if p.get("a_ff") and a_ff:
            m.connect(a_ff, f"{name}.{p['a_ff']}")
        return Wired(q_link=q_link, qd_link=f"{name}.{p['qd_link']}")


class PythonRobotPlant(Plant):
    """The six-axis flexible-joint robot on Pinocchio (modelica_like_models.flexible_robot).

    Joint stiffness scaled by ``plant.frequency_scale``^2 and damping by
    ``plant.damping_scale`` (Table I modes of the paper, scaled); starts at rest at the
    start pose. ``plant.compiled``: its step in C (modelica_like_models.compiled_robot, the
    same model to 1e-12), "auto" where a C compiler is found; ``compiled`` says which ran.
    """

    kind = "python"

    def __init__(
        self, spec: PlantSettings, h: float, q_start: ArrayLike, model: pin.Model
    ) -> None:
        super().__init__(spec, h, q_start, model)
        from modelica_like_models.axis import TABLE_I_FREQ_HZ, TABLE_I_ZETA
        from modelica_like_models.flexible_robot import default_parameters

        self.params = default_parameters(
            model,
            freq_hz=np.asarray(TABLE_I_FREQ_HZ) * spec.frequency_scale,
            zeta=np.asarray(TABLE_I_ZETA) * spec.damping_scale,
        )
        self.ports = {k: k for k in PLANT_SIGNALS}
        self.compiled = _compiled_step(spec.compiled)

    def make_block(self) -> Block:
        from modelica_like_models.flexible_robot import FlexibleJointRobot

        return FlexibleJointRobot(
            self.h, self.params, q_init=self.q_start, model=self.model, name="plant",
            compiled=self.compiled,
        )  # fmt: skip


def _compiled_step(choice: bool | str) -> bool:
    """plant.compiled resolved: True (the C step builds, or PlantError says why not),
    False, or "auto" (True where it builds: no compiler, the Python step)."""
    if choice is False:
        return False
    from modelica_like_models.compiled_robot import plant_library
    from zts_fmu.toolchain import CCompilerError

    try:
        plant_library()
    except CCompilerError as exc:
        if choice == "auto":
            return False
        raise PlantError(f"plant.compiled = true: {exc}") from None
    return True


class LinearAxesPlant(Plant):
    """Six independent linear flexible axes with the paper's Table I modes, about zero."""

    kind = "linear"
    about_zero = True

    def __init__(
        self, spec: PlantSettings, h: float, q_start: ArrayLike, model: pin.Model
    ) -> None:
        super().__init__(spec, h, q_start, model)
        from modelica_like_models.axis import (
            TABLE_I_FREQ_HZ,
            TABLE_I_ZETA,
            LinearPlantBlock,
            table_one_plant,
        )

        plant = table_one_plant(
            freq_hz=tuple(np.asarray(TABLE_I_FREQ_HZ) * spec.frequency_scale),
            zeta=tuple(np.asarray(TABLE_I_ZETA) * spec.damping_scale),
        )
        # one block for every run of the scenario: the master resets it before each run
        self._block = LinearPlantBlock(plant, h, name="plant")
        self.ports = {"q_ref": "q_ref", "v_ff": "v_ff", "a_ff": None}
        self.ports.update(q_link="q_link", qd_link="qd_link")

    def make_block(self) -> Block:
        return self._block


# ------------------------------------------------------------------ plant FMUs
def check_fmu_ports(path: str, ports: dict[str, dict[str, str]]) -> dict[str, list[str]]:
    """Check a port map against the FMU's model description, before any co-simulation.

    Every mapped variable must exist with the right causality and a Real type, and where the
    FMU declares a unit it must be the one the map states. Returns our signal -> the FMU's
    variable names (joint order); signals mapped to "" are left out.

    Raises
    ------
    PlantError
        Naming the missing or mismatched variables and listing the FMU's inputs and outputs.
    """
    from fmpy import read_model_description

    try:
        md = read_model_description(path)
    except Exception as exc:
        raise PlantError(f"plant FMU {path!r}: cannot read its model description: {exc}") from exc
    return ports_against(md, ports, path)


def ports_against(
    md: ModelDescription, ports: dict[str, dict[str, str]], path: str
) -> dict[str, list[str]]:
    """:func:`check_fmu_ports` on a model description already read (fmpy's)."""
    by_name = {v.name: v for v in md.modelVariables}
    problems = []
    names: dict[str, list[str]] = {}
    for sig, spec in ports.items():
        if not spec["name"]:
            continue
        direction = PLANT_SIGNALS[sig][0]
        got = names_of(spec["name"], N_JOINTS)
        mine = []
        for var in got:
            v = by_name.get(var)
            if v is None:
                mine.append(f"{sig}: no variable {var!r}")
            elif v.causality != direction:
                mine.append(f"{sig}: {var!r} is an {v.causality}, not an {direction}")
            elif v.type not in ("Real", "Float64"):
                mine.append(f"{sig}: {var!r} is {v.type}, not Real")
            elif v.unit and v.unit != spec["unit"]:
                mine.append(f"{sig}: {var!r} is in {v.unit!r}, the map says {spec['unit']!r}")
        if mine:  # one line a signal: the first joint's problem and how many joints have one
            more = f" ({len(mine) - 1} more joints alike)" if len(mine) > 1 else ""
            problems.append(mine[0] + more)
        names[sig] = got
    if problems:

        def offered(causality: str) -> str:
            vs = [
                f"{v.name}" + (f" [{v.unit}]" if v.unit else "")
                for v in md.modelVariables
                if v.causality == causality
            ]
            return ", ".join(vs) or "none"

        raise PlantError(
            f"plant FMU {path!r} does not fit [plant.ports]: "
            + "; ".join(problems)
            + f". The FMU offers inputs: {offered('input')}; outputs: {offered('output')}"
        )
    return names


ME_PLANT_RTOL = 1e-10
"""CVODE's relative tolerance for a plant FMU that is Model Exchange only (measured on the
Table I plant: 9.9e-10 rad from the co-simulation form's exact discretisation)."""


class FmuPlant(Plant):
    """A plant FMU (``plant.fmu``), its variables mapped by ``[plant.ports]``.

    With the project's naming (DEFAULT_FMU_PORTS) the FMU's j<i>_x scalars are gathered
    into vector ports; any other map goes through small scatter and gather blocks that
    also convert degrees. The plant moves about zero (like the project's plant FMU), so
    the start pose is subtracted on the way in and added back on the way out.
    """

    kind = "fmu"
    about_zero = True

    def __init__(
        self, spec: PlantSettings, h: float, q_start: ArrayLike, model: pin.Model
    ) -> None:
        super().__init__(spec, h, q_start, model)
        if spec.frequency_scale != 1.0 or spec.damping_scale != 1.0:
            raise PlantError(
                "plant.frequency_scale and plant.damping_scale apply to the Python plants; "
                "the plant FMU carries its own modes (rebuild it to change them)"
            )
        self.path = spec.fmu_path  # a relative one beside the scenario file
        self.port_map = {k: dict(v) for k, v in spec.ports.items()}
        self.absolute = spec.absolute
        self.names = check_fmu_ports(self.path, self.port_map)
        self.default_naming = all(
            self.port_map[k]["name"] == v["name"] and self.port_map[k]["unit"] == v["unit"]
            for k, v in DEFAULT_FMU_PORTS.items()
        )
        self.about_zero = not self.absolute

    def make_block(self) -> Any:  # an FmuBlock: the block contract by duck typing
        from cosim.engine.fmu_block import FmuBlock

        # a Model Exchange plant (no co-simulation interface) runs under CVODE, tight enough
        # that it follows the exact discretisation of a co-simulation plant to ~1e-9 rad
        me: dict[str, Any] = {"solver": "cvode", "relative_tolerance": ME_PLANT_RTOL}
        if self.default_naming:
            return FmuBlock(self.path, name="plant", pattern=r"^j(?P<i>\d+)_(?P<base>.+)$", **me)
        return FmuBlock(self.path, name="plant", group_vectors=False, **me)

    def wire(self, m: Master, q_ref: str, v_ff: str | None, a_ff: str | None) -> Wired:
        if self.default_naming:
            self.ports = {
                "q_ref": "q_ref",
                "v_ff": "v_ff",
                "a_ff": None,
                "q_link": "q_link",
                "qd_link": "qd_link",
            }
            return super().wire(m, q_ref, v_ff, a_ff)
        m.add(self.make_block())
        offset = None if self.absolute else self.q_start
        src = {"q_ref": q_ref, "v_ff": v_ff, "a_ff": a_ff}
        for sig, names in self.names.items():
            scale = PLANT_SIGNALS[sig][2][self.port_map[sig]["unit"]]
            off = offset if sig in ("q_ref", "q_link") else None
            if PLANT_SIGNALS[sig][0] == "input":
                source = src[sig]
                if source is None:
                    continue
                m.add(Scatter(f"to_plant_{sig}", names, scale, off))
                m.connect(source, f"to_plant_{sig}.u")
                for v in names:
                    m.connect(f"to_plant_{sig}.{v}", f"plant.{v}")
            else:
                m.add(Gather(f"from_plant_{sig}", names, scale, off))
                for v in names:
                    m.connect(f"plant.{v}", f"from_plant_{sig}.{v}")
        return Wired(q_link="from_plant_q_link.y", qd_link="from_plant_qd_link.y")


PLANTS: dict[str, type[Plant]] = {
    "python": PythonRobotPlant,
    "linear": LinearAxesPlant,
    "fmu": FmuPlant,
}
"""Plant kind (scenario ``plant.kind``) -> the class that builds it."""


def make_plant(spec: PlantSettings, h: float, q_start: ArrayLike, model: pin.Model) -> Plant:
    """The scenario's plant object (``plant.kind`` looked up in PLANTS)."""
    kind = spec.kind
    if kind not in PLANTS:  # the scenario checks first; this guards the Python API
        raise PlantError(f"plant.kind = {kind!r}: known kinds are {', '.join(PLANTS)}")
    return PLANTS[kind](spec, h, q_start, model)

