"""The FMU builder (zts_fmu.fmu): the table, units, descriptions, XML and concurrent builds.

The modelDescription is read back with ElementTree and fmpy; a unit's base-unit exponents
are the SI ones the unit string names (FMI 2.0 section 2.2.2, FMI 3.0 section 2.4.3).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import fmpy
import pytest
from fmpy.validation import validate_fmu

from modelica_like_models.plant_fmu import build_plant_fmu
from zts_fmu.fmu import (
    FmuBuildError,
    ModelSpec,
    Variable,
    build_lti_fmu,
    members,
    render_model_description,
    shaper_spec,
)
from zts_fmu.fmu.table import unit_exponents

ROOT = Path(__file__).resolve().parents[3]


def _md_xml(path) -> ET.Element:
    with zipfile.ZipFile(path) as zf:
        return ET.fromstring(zf.read("modelDescription.xml"))


@pytest.mark.parametrize(
    ("unit", "want"),
    [("s", {"s": 1}), ("rad/s2", {"rad": 1, "s": -2}), ("1/s", {"s": -1}), ("1", {}),
     ("N.m", {"kg": 1, "m": 2, "s": -2}), ("kg.m2", {"kg": 1, "m": 2})],
)  # fmt: skip
def test_unit_strings_give_si_exponents(unit, want):
    assert unit_exponents(unit) == want


@pytest.mark.parametrize("bad", ["furlong", "m//s", "", "rad/s/s"])
def test_bad_unit_is_named(bad):
    with pytest.raises(FmuBuildError, match="unit"):
        unit_exponents(bad)


def test_members_come_from_the_variables():
    spec = shaper_spec()
    got = {m.name: (m.ctype, m.length, m.is_array) for m in members(spec)}
    assert got["A"] == ("double", 32, True) and got["t"] == ("double", 32, True)
    assert got["profile"] == ("int", 1, False) and got["done"] == ("int", 1, False)
    assert got["step_size"] == ("double", 1, False)
    # every variable but time has a member, and no member is without a variable
    assert set(got) == {v.field for v in spec.variables}


def test_table_refuses_a_clash_on_one_member():
    V = Variable
    spec = ModelSpec(
        "m", "m", "d", (V("a", "Float64", "input", "discrete", "a", "x", 0),
                        V("b", "Int32", "input", "discrete", "b", "x", 1)),
        "passthrough_model.c", "passthrough_model.h", 1e-3, 1.0,
    )  # fmt: skip
    with pytest.raises(FmuBuildError, match="field x"):
        members(spec)


@pytest.mark.parametrize("version", [2, 3])
def test_every_real_variable_has_a_declared_unit_and_a_description(version, shaper_fmus):
    root = _md_xml(shaper_fmus[version].path)
    declared = {u.get("name"): u for u in root.iter("Unit")}
    tags = ("Real",) if version == 2 else ("Float64",)
    reals = [el for tag in tags for el in root.iter(tag)]
    assert reals
    for el in reals:
        assert el.get("unit") in declared, el.attrib
    for sv in root.iter("ScalarVariable" if version == 2 else "Float64"):
        assert sv.get("description"), sv.get("name")
    # the base units match the unit's name
    for name, unit in declared.items():
        base = unit.find("BaseUnit")
        got = {} if base is None else {k: int(v) for k, v in base.attrib.items()}
        assert got == unit_exponents(name), name
    starts = {v.name: v for v in fmpy.read_model_description(str(shaper_fmus[version].path))
              .modelVariables}  # fmt: skip
    assert starts["s_ddot"].unit == "1/s2" and starts["tau_request"].unit == "s"


@pytest.mark.parametrize("version", [2, 3])
def test_plant_ports_have_units_and_real_descriptions(version, tmp_path):
    path, sys_c, _ = build_plant_fmu(version, tmp_path, 1e-3)
    assert validate_fmu(str(path)) == []
    md = fmpy.read_model_description(str(path))
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["j2_qd_link"].unit == "rad/s"
    assert by_name["j2_qd_link"].description == "link velocity of joint j2"
    assert by_name["j6_v_ff"].unit == "rad/s" and by_name["j1_q_ref"].unit == "rad"
    for name in list(sys_c.input_labels) + list(sys_c.output_labels):
        v = by_name[name]
        assert v.unit in ("rad", "rad/s") and "u[" not in v.description and "y[" not in (
            v.description
        )


def test_descriptions_are_escaped_by_the_xml_library(tmp_path):
    text = 'a <b> & "c" \'d\''
    path = build_lti_fmu(
        [[0.5]], [[1.0]], [[1.0]], [[0.0]], step=1e-3, input_names=["u"],
        output_names=["y"], out_dir=tmp_path, description=text,
        input_descriptions=[text], output_units=["m/s"],
    )  # fmt: skip
    md = fmpy.read_model_description(str(path))
    assert md.description == text
    assert {v.name: v.description for v in md.modelVariables}["u"] == text
    assert {v.name: v.unit for v in md.modelVariables}["y"] == "m/s"
    assert validate_fmu(str(path)) == []


def test_fmi3_arrays_and_dimension_from_the_table():
    xml = render_model_description(shaper_spec(), 3, "{x}", ["a.c"])
    root = ET.fromstring(xml)
    a = next(el for el in root.iter("Float64") if el.get("name") == "A")
    assert a.find("Dimension").get("start") == "32" and len(a.get("start").split()) == 32


@pytest.mark.slow
def test_six_concurrent_builds_into_one_folder(tmp_path):
    # issue 15: each build stages alone and renames atomically; the folder ends with one
    # complete FMU that is exactly one build's (its hash and its t_acc), no temporary left
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    t_accs = [0.20, 0.21, 0.22, 0.23, 0.24, 0.25]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "cosim.cli", "fmu", "build", "--out", str(tmp_path),
             "--t-acc", str(t), "--json"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        )  # fmt: skip
        for t in t_accs
    ]
    results = [p.communicate(timeout=300) for p in procs]
    for p, (_, err) in zip(procs, results, strict=True):
        assert p.returncode == 0, err
    outs = [json.loads(out) for out, _ in results]
    shas = [o["sha256"] for o in outs]
    assert len(set(shas)) == 6  # six builds, six different archives
    fmu = tmp_path / "ztd_shaper-fmi2.fmu"
    assert sorted(p.name for p in tmp_path.iterdir()) == [fmu.name]
    import hashlib

    final = hashlib.sha256(fmu.read_bytes()).hexdigest()
    assert final in shas
    winner = shas.index(final)
    md = fmpy.read_model_description(str(fmu))
    assert md.guid == outs[winner]["instantiation_token"]
    t_acc = next(v.start for v in md.modelVariables if v.name == "t_acc")
    assert float(t_acc) == t_accs[winner]
    assert validate_fmu(str(fmu)) == []
