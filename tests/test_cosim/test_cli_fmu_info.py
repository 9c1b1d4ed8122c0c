"""`zts fmu info`: what an FMU is, and the [plant.ports] binding zts run would make."""

from __future__ import annotations

import json
import math

import pytest

from cosim.cli import main
from zts_fmu.fmu import build_lti_fmu


@pytest.fixture(scope="module")
def degree_fmu(tmp_path_factory):
    """A six-joint FMU named like a Modelica export, in degrees (a 1-step delay per joint)."""
    import numpy as np

    out = tmp_path_factory.mktemp("fmu")
    n = 6
    A, B = np.eye(n), np.hstack([np.eye(n), np.zeros((n, n))])
    C = np.vstack([np.eye(n), np.zeros((n, n))])
    D = np.zeros((2 * n, 2 * n))
    return build_lti_fmu(
        A, B, C, D, step=1e-3,
        input_names=[f"axis{i}.{x}" for x in ("phi_ref", "w_ff") for i in range(1, 7)],
        output_names=[f"axis{i}.{x}" for x in ("phi", "w") for i in range(1, 7)],
        input_units=["deg"] * n + ["deg/s"] * n, output_units=["deg"] * n + ["deg/s"] * n,
        out_dir=out, model_identifier="deg_plant",
    )  # fmt: skip


def test_info_lists_units_with_their_factor_and_says_the_default_map_does_not_fit(
    degree_fmu, capsys
):
    assert main(["fmu", "info", str(degree_fmu), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["fmiVersion"] == "2.0" and info["platforms"]
    units = {u["name"]: u["base_unit"] for u in info["unitDefinitions"]}
    assert units["deg"]["rad"] == 1 and math.isclose(units["deg"]["factor"], math.pi / 180)
    names = {v["name"]: v for v in info["variables"]}
    assert (names["axis1.phi_ref"]["causality"], names["axis1.phi_ref"]["unit"]) == ("input", "deg")
    m = info["zts_plant_mapping"]
    assert m["fits"] is False and "no variable 'j1_q_ref'" in m["problem"]
    assert "axis1.phi_ref [deg]" in m["problem"]  # what the FMU offers


def test_with_the_scenario_that_maps_it_it_fits(degree_fmu, tmp_path, capsys):
    scen = tmp_path / "mine.toml"
    scen.write_text(
        f'[plant]\nkind = "fmu"\nfmu = "{degree_fmu}"\n[plant.ports]\n'
        'q_ref = { name = "axis{i}.phi_ref", unit = "deg" }\n'
        'v_ff = { name = "axis{i}.w_ff", unit = "deg/s" }\n'
        'q_link = { name = "axis{i}.phi", unit = "deg" }\n'
        'qd_link = { name = "axis{i}.w", unit = "deg/s" }\n'
    )
    assert main(["fmu", "info", str(degree_fmu), "--scenario", str(scen)]) == 0
    out = capsys.readouterr().out
    assert "fits: zts run can bind it" in out
    assert "q_ref    input   [deg] axis1.phi_ref, axis2.phi_ref" in out
    # a unit the FMU does not declare is named
    scen.write_text(scen.read_text().replace('unit = "deg" }\nv_ff', 'unit = "rad" }\nv_ff'))
    assert main(["fmu", "info", str(degree_fmu), "--scenario", str(scen), "--json"]) == 0
    m = json.loads(capsys.readouterr().out)["zts_plant_mapping"]
    assert not m["fits"] and "'axis1.phi_ref' is in 'deg', the map says 'rad'" in m["problem"]
