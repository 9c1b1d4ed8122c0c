"""The FMU form of a scenario as an SSP 1.0 archive (``zts ssp export``).

``export_ssp(scenario, out)``: the zero-time-delay shaper FMU, a joint-map FMU (the
scenario's path map and closed-form inverse kinematics in C, cosim/experiment/c/
joint_map_model.c over zts_fmu/c/ik_spherical.c) and the scenario's plant FMU, wired
shaper.s, s_dot -> map -> plant.j<i>_q_ref, j<i>_v_ff, with the scenario's values bound as
parameters. The archive is written by the engine's SSD writer and checked against the
SSP 1.0 schema (cosim.engine.ssp); any SSP master runs it.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from cosim.engine.ssp import SspError, validate_ssd, write_ssd

if TYPE_CHECKING:
    from cosim.experiment.resolved import Setup
    from cosim.experiment.scenario import Scenario
    from cosim.experiment.settings import Settings
    from cosim.experiment.variants import ZtdVariant
    from zts_fmu.fmu.table import ModelSpec
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.paths import Path as MotionPath

__all__ = ["export_ssp", "check_exportable", "joint_map_spec"]

Connector = tuple[str, str, str, str | None]
"""(variable name, causality, SSP type, unit or None) of a component's connector."""

def _check_path_ik(setup: Setup, n_samples: int) -> None:
    """The path's IK on a grid of n_samples poses (Kinematics.ik_path, the branch the joint
    map keeps): KinematicsError names a pose the robot cannot reach along the path."""
    s = np.linspace(0.0, 1.0, n_samples)
    setup.kinematics.ik_path(setup.path.positions(s), setup.path.rotations(s), setup.q_start)


def _path_definitions(path: MotionPath) -> tuple[int, str]:
    """(pieces, the C definitions of JM_PATH, JM_LENGTH, JM_R0, JM_W) of a path."""
    from zts_fmu.fmu.table import format_number
    from zts_fmu.motion.paths import _Line

    def vec(x, what: str) -> str:
        return "{" + ", ".join(format_number(v, what) for v in np.asarray(x).reshape(-1)) + "}"

    pieces = []
    zero = "{0.0, 0.0, 0.0}"
    for piece, start in zip(path._pieces, path._starts, strict=True):
        if isinstance(piece, _Line):
            pieces.append(f"{{JM_LINE, {vec(piece.a, 'a')}, {vec(piece.u, 'u')}, {zero}, 0.0, "
                          f"{zero}, {zero}, {format_number(piece.length, 'length')}, "
                          f"{format_number(start, 'start')}}}")  # fmt: skip
        else:
            pieces.append(f"{{JM_ARC, {zero}, {zero}, {vec(piece.c, 'c')}, "
                          f"{format_number(piece.r, 'r')}, {vec(piece.e1, 'e1')}, "
                          f"{vec(piece.e2, 'e2')}, {format_number(piece.length, 'length')}, "
                          f"{format_number(start, 'start')}}}")  # fmt: skip
    R0 = np.asarray(path.rotations([0.0])[0], dtype=float)
    text = (
        f"const jm_piece JM_PATH[{len(pieces)}] = {{" + ", ".join(pieces) + "};\n"
        f"const double JM_LENGTH = {format_number(path.length, 'path length')};\n"
        f"const double JM_R0[9] = {vec(R0, 'R0')};\n"
        f"const double JM_W[3] = {vec(path.angular_rate, 'angular rate')};"
    )
    return len(pieces), text


def joint_map_spec(
    path: MotionPath, kinematics: Kinematics, q_start: np.ndarray, *, step: float,
    identifier: str = "zts_joint_map",
) -> ModelSpec:  # fmt: skip
    """The joint-map FMU's table (model: cosim/experiment/c/joint_map_model.c): the path as
    its pieces and orientation, the robot as the closed-form IK's constants
    (zts_fmu.motion.spherical_wrist_c), the start pose.

    Raises
    ------
    SspError
        The robot has no closed-form IK (no spherical wrist: the C joint map needs one).
    """
    from zts_fmu.fmu.table import ModelSpec, Variable, format_number
    from zts_fmu.motion.spherical_wrist_c import c_initializer, robot_struct

    if kinematics.closed_form is None:
        raise SspError(
            "the robot has no spherical wrist: the joint-map FMU computes the closed-form IK"
        )
    nq = kinematics.nq
    V = Variable
    variables = [
        V("step_size", "Float64", "parameter", "fixed", "communication step h", "step_size",
          start=(float(step),), unit="s"),
        V("s", "Float64", "input", "discrete", "normalised arc length S of the shaped move",
          "s_in", start=(0.0,), unit="1"),
        V("s_dot", "Float64", "input", "discrete", "arc-length rate dS/dt", "s_dot_in",
          start=(0.0,), unit="1/s"),
    ]  # fmt: skip
    for j in range(nq):
        variables.append(V(f"j{j + 1}_q_ref", "Float64", "output", "discrete",
                           f"joint {j + 1} setpoint q(S) - q(0)", "q_ref", j,
                           depends_on=("s",), unit="rad"))  # fmt: skip
    for j in range(nq):
        variables.append(V(f"j{j + 1}_v_ff", "Float64", "output", "discrete",
                           f"joint {j + 1} velocity feedforward J^-1 (dp/dS, w) dS/dt",
                           "v_ff", j, depends_on=("s", "s_dot"), unit="rad/s"))  # fmt: skip
    n_pieces, path_text = _path_definitions(path)
    q0 = ", ".join(format_number(x, "q_start") for x in np.asarray(q_start, dtype=float))
    robot = c_initializer(robot_struct(kinematics.closed_form))
    return ModelSpec(
        model_identifier=identifier,
        model_name="JointMap",
        description="path map and closed-form inverse kinematics of a scenario "
        f"({n_pieces} path pieces)",
        variables=tuple(variables),
        model_source="joint_map_model.c",
        model_header="joint_map_model.h",
        step=float(step),
        stop_time=1.0,
        extra_sources=("ik_spherical.c", "ik_spherical.h"),
        extra_config=f"#define JM_N_PIECES {n_pieces}",
        extra_definitions=path_text + f"\nconst double JM_Q_START[IK_NJ] = {{{q0}}};\n"
        f"const ik_robot JM_ROBOT = {robot};",
        source_dirs=(str(Path(__file__).resolve().parent / "c"),),
    )


def check_exportable(settings: Settings) -> None:
    """SspError unless every piece of the scenario has an FMU form."""
    if settings.can is not None:
        raise SspError("can.enabled = true: the CAN drives are not FMUs, export without them")
    if settings.plant.kind == "python":
        raise SspError(
            "plant.kind = 'python': the Pinocchio robot has no FMU form; export a scenario "
            "whose plant is 'fmu' or 'linear'"
        )
    if settings.profile.kind not in ("quintic", "trapezoid"):
        raise SspError(
            f"profile.kind = {settings.profile.kind!r}: the shaper FMU plans quintic and "
            "trapezoid moves only"
        )


def _zero_delay_t_acc(setup: Setup) -> float:
    """The t_acc the scenario's ztd variant runs with (a number, or "auto" resolved within the
    hard limits as ``zts run`` does). Any t_acc in [0, T) is exported: the shaper FMU shapes
    with the delay max(0, t_n - t_acc) where the headroom is not enough for zero delay
    (paper eq. 11 generalised, docs/ztd-discrete.md)."""
    from cosim.experiment.variants import variant

    ztd = cast("ZtdVariant", variant("ztd"))
    ta = ztd.t_acc(setup, setup.shaper)
    return float(ta.t_acc)


def _shaper_profile(setup: Setup) -> tuple[str, float]:
    """The shaper FMU's built-in profile of the scenario's move: (name, ramp fraction)."""
    from zts_fmu.motion.profiles import QuinticProfile, TrapezoidProfile

    prof = setup.profile
    if isinstance(prof, QuinticProfile):
        return "quintic", 0.25
    if isinstance(prof, TrapezoidProfile):
        return "trapezoid", prof.ramp_fraction
    raise SspError(
        f"profile.kind = {setup.settings.profile.kind!r}: the shaper FMU plans quintic and "
        "trapezoid moves only"
    )


def _build_fmus(
    setup: Setup, folder: Path, fmi_version: int, n_samples: int, t_acc: float
) -> dict[str, Path]:
    """The shaper, joint-map and plant FMUs of a set-up, built in ``folder``: name -> file."""
    from modelica_like_models.plant_fmu import build_plant_fmu
    from zts_fmu.fmu import build_fmu, build_shaper_fmu

    h = setup.h
    profile, ramp = _shaper_profile(setup)
    shaper = build_shaper_fmu(
        setup.shaper, fmi_version=fmi_version, out_dir=folder, step=h, t_acc=t_acc,
        move_duration=setup.profile.duration, profile=profile, ramp_fraction=ramp,
    )  # fmt: skip
    _check_path_ik(setup, n_samples)  # the joint map's IK holds along the whole path
    spec = joint_map_spec(setup.path, setup.kinematics, setup.q_start, step=h)
    jmap = build_fmu(spec, fmi_version=fmi_version, out_dir=folder)
    plant = setup.settings.plant
    if plant.kind == "fmu":
        plant_src = Path(plant.fmu)
    else:
        from modelica_like_models.axis import TABLE_I_FREQ_HZ, TABLE_I_ZETA, table_one_plant

        axes = table_one_plant(
            freq_hz=tuple(np.asarray(TABLE_I_FREQ_HZ) * plant.frequency_scale),
            zeta=tuple(np.asarray(TABLE_I_ZETA) * plant.damping_scale),
        )
        plant_src = Path(build_plant_fmu(fmi_version, folder, h, plant=axes)[0])
    return {"shaper": Path(shaper.path), "map": Path(jmap.path), "plant": plant_src}


def _components(files: dict[str, Path], fmi_version: int) -> tuple[list[dict[str, Any]], set[str]]:
    """Each FMU as an SSD component with its connectors, and every unit they use."""
    from fmpy import read_model_description

    comps = []
    units = {"s", "1", "1/s", "rad", "rad/s"}
    for name, src in files.items():
        md = read_model_description(str(src))
        if md.fmiVersion != f"{fmi_version}.0":
            raise SspError(f"{name} FMU {src} is FMI {md.fmiVersion}, the export FMI "
                           f"{fmi_version}.0")  # fmt: skip
        cons: list[Connector] = []
        for v in md.modelVariables:
            if v.causality not in ("input", "output", "parameter"):
                continue
            typ = {"Float64": "Real", "Int32": "Integer"}.get(v.type, v.type)
            if typ not in ("Real", "Integer", "Boolean", "String"):
                continue
            unit = v.unit or None
            if unit:
                units.add(unit)
            cons.append((v.name, v.causality, typ, unit))
        comps.append({"name": name, "source": f"resources/{name}.fmu", "connectors": cons})
    return comps, units


def _connect(
    comps: list[dict[str, Any]], nq: int, plant_src: Path
) -> list[tuple[str, str, str, str]]:
    """shaper.s, s_dot -> map -> plant.j<i>_q_ref, j<i>_v_ff; each component keeps only the
    connectors that are outputs, connected or bound (an input connector without a
    connection leaves importers such as fmpy guessing)."""
    conns = [("shaper", "s", "map", "s"), ("shaper", "s_dot", "map", "s_dot")]
    plant_inputs = {c[0] for c in comps[2]["connectors"] if c[1] == "input"}
    for j in range(1, nq + 1):
        for port in ("q_ref", "v_ff"):
            if f"j{j}_{port}" in plant_inputs:
                conns.append(("map", f"j{j}_{port}", "plant", f"j{j}_{port}"))
    if not any(c[3].endswith("q_ref") for c in conns):
        raise SspError(f"plant FMU {plant_src} has no j<i>_q_ref inputs")
    ends = {(c[2], c[3]) for c in conns}
    for comp in comps:
        bound = {p[0] for p in comp.get("parameters", [])}
        comp["connectors"] = [
            c for c in comp["connectors"]
            if c[1] == "output" or (comp["name"], c[0]) in ends or c[0] in bound
        ]  # fmt: skip
    return conns


def _write_archive(out: Path, xml: bytes, files: dict[str, Path]) -> None:
    """The .ssp zip: SystemStructure.ssd and the FMUs as resources (written aside, then
    moved into place)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    part = out.with_name(out.name + ".part")
    with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", xml)
        for name, src in files.items():
            zf.write(src, f"resources/{name}.fmu")
    part.replace(out)


def export_ssp(scenario: Scenario, out: str | os.PathLike[str], *, fmi_version: int = 2,
               n_samples: int = 2001) -> dict[str, Any]:  # fmt: skip
    """Write the FMU form of a scenario as an SSP 1.0 archive.

    Parameters
    ----------
    scenario : cosim.experiment.scenario.Scenario (its plant is an FMU or the linear axes)
    out : the .ssp file to write
    fmi_version : 2 (fmpy's SSP runner and libcosim read FMI 2 only) or 3
    n_samples : int >= 3, poses over s in [0, 1] the path's IK is checked on before the
        export (the joint map computes the IK itself)

    Returns
    -------
    dict: "ssp", "components" (name -> FMU file in the archive), "connections" (count),
    "step", "stop_time", "t_acc", "q_start"
    """
    from cosim.experiment.setup import settings_of, setup_from

    if n_samples < 3:
        raise SspError(f"n_samples = {n_samples}: the joint map needs at least 3")
    settings = settings_of(scenario)
    check_exportable(settings)
    setup = setup_from(settings)
    _shaper_profile(setup)  # a profile without an FMU form fails before any build
    h = setup.h
    t_acc = _zero_delay_t_acc(setup)
    with tempfile.TemporaryDirectory(prefix="zts-ssp-export-") as tmp_name:
        tmp = Path(tmp_name)
        res = tmp / "resources"
        res.mkdir()
        built = _build_fmus(setup, tmp / "b", fmi_version, n_samples, t_acc)
        comps, units = _components(built, fmi_version)
        files = {}
        for name, src in built.items():
            files[name] = res / f"{name}.fmu"
            shutil.copy(src, files[name])
        comps[0]["parameters"] = [
            ("t_acc", "Real", t_acc, "s"), ("move_duration", "Real", setup.profile.duration, "s"),
            ("step_size", "Real", h, "s"),
        ]  # fmt: skip
        comps[1]["parameters"] = [("step_size", "Real", h, "s")]
        conns = _connect(comps, setup.kinematics.nq, built["plant"])
        stop = setup.settings.run.duration
        xml = write_ssd({
            "name": "zts_scenario", "stop_time": stop, "step": h,
            "units": sorted(units), "components": comps, "connections": conns,
        })  # fmt: skip
        validate_ssd(xml)
        out = Path(out)
        _write_archive(out, xml, files)
    return {
        "ssp": str(out),
        "components": {c["name"]: c["source"] for c in comps},
        "connections": len(conns),
        "step": h,
        "stop_time": stop,
        "t_acc": t_acc,
        "q_start": [float(x) for x in setup.q_start],
    }
