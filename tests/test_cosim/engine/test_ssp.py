"""SSP 1.0 in and out: an SSD written by hand from the standard, and a scenario exported
as an SSP run by our master, fmpy's SSP runner and libcosim's SSP loader.

Hand-written system (units m and mm; every FMI 2 type on a connection)::

    e1 (everything, FMI 2) .x --> meter.u     meter (y = 2 u, m) .y --> milli.u (mm)
    e1 .y_i32 .y_bool .y_str --> e2 .u_i32 .u_bool .u_str
    e1 .x --[2 x + 1]--> e2 .u_arr[1]         (LinearTransformation)

Exported scenario::

    shaper.s, s_dot --> map (path map + IK table) --> plant.j<i>_q_ref, j<i>_v_ff

Coupling schemes: ours Gauss-Seidel (shaper, map, plant; no coupling delay); fmpy's
simulate_ssp steps every FMU, then copies every connection (Jacobi) and labels the row of
the values after the step to t_{k+1} with t_k; libcosim is Jacobi with rows after each
step at t_{k+1}. The map's outputs are feedthrough, so under Jacobi the plant sees them
one step late: libcosim's plant at t_{k+1} equals ours at t_k, and fmpy's label offset
cancels the delay, its row k equals ours at t_k.
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from everything_fmus import build_everything_fmu

from cosim.engine.master import Master
from cosim.engine.ssp import SspError, read_ssp

H = 1e-3
SSD_HEAD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="handwritten"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
"""
SSD = SSD_HEAD + """  <ssd:System name="root">
    <ssd:ParameterBindings>
      <ssd:ParameterBinding source="resources/e2.ssv" prefix="e2."/>
    </ssd:ParameterBindings>
    <ssd:Elements>
      <ssd:Component name="e1" source="resources/everything2.fmu"
                     type="application/x-fmu-sharedlibrary">
        <ssd:Connectors>
          <ssd:Connector name="x" kind="output"><ssc:Real unit="m"/></ssd:Connector>
          <ssd:Connector name="y_i32" kind="output"><ssc:Integer/></ssd:Connector>
          <ssd:Connector name="y_bool" kind="output"><ssc:Boolean/></ssd:Connector>
          <ssd:Connector name="y_str" kind="output"><ssc:String/></ssd:Connector>
          <ssd:Connector name="p_i32" kind="parameter"><ssc:Integer/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="e1">
                <ssv:Parameters>
                  <ssv:Parameter name="p_i32"><ssv:Integer value="5"/></ssv:Parameter>
                  <ssv:Parameter name="p_str"><ssv:String value="hi"/></ssv:Parameter>
                  <ssv:Parameter name="p_bool"><ssv:Boolean value="false"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="e2" source="resources/everything2.fmu">
        <ssd:Connectors>
          <ssd:Connector name="u_i32" kind="input"><ssc:Integer/></ssd:Connector>
          <ssd:Connector name="u_bool" kind="input"><ssc:Boolean/></ssd:Connector>
          <ssd:Connector name="u_str" kind="input"><ssc:String/></ssd:Connector>
          <ssd:Connector name="u_arr[1]" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="y_arr[1]" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
      <ssd:Component name="meter" source="resources/meter.fmu">
        <ssd:Connectors>
          <ssd:Connector name="u" kind="input"><ssc:Real unit="m"/></ssd:Connector>
          <ssd:Connector name="y" kind="output"><ssc:Real unit="m"/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="meter">
                <ssv:Parameters>
                  <ssv:Parameter name="step_size"><ssv:Real value="1" unit="ms"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="milli" source="resources/milli.fmu">
        <ssd:Connectors>
          <ssd:Connector name="u" kind="input"><ssc:Real unit="mm"/></ssd:Connector>
          <ssd:Connector name="y" kind="output"><ssc:Real unit="mm"/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="e1" startConnector="x" endElement="meter" endConnector="u"/>
      <ssd:Connection startElement="meter" startConnector="y" endElement="milli"
                      endConnector="u"/>
      <ssd:Connection startElement="e1" startConnector="y_i32" endElement="e2"
                      endConnector="u_i32"/>
      <ssd:Connection startElement="e1" startConnector="y_bool" endElement="e2"
                      endConnector="u_bool"/>
      <ssd:Connection startElement="e1" startConnector="y_str" endElement="e2"
                      endConnector="u_str"/>
      <ssd:Connection startElement="e1" startConnector="x" endElement="e2"
                      endConnector="u_arr[1]">
        <ssc:LinearTransformation factor="2" offset="1"/>
      </ssd:Connection>
    </ssd:Connections>
  </ssd:System>
  <ssd:Units>
    <ssc:Unit name="m"><ssc:BaseUnit m="1"/></ssc:Unit>
    <ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit>
    <ssc:Unit name="ms"><ssc:BaseUnit s="1" factor="0.001"/></ssc:Unit>
    <ssc:Unit name="s"><ssc:BaseUnit s="1"/></ssc:Unit>
  </ssd:Units>
  <ssd:DefaultExperiment startTime="0" stopTime="0.1"/>
</ssd:SystemStructureDescription>
"""
SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet version="1.0" name="e2"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
  <ssv:Parameters>
    <ssv:Parameter name="p_arr[1]"><ssv:Real value="3.0"/></ssv:Parameter>
    <ssv:Parameter name="stop_at"><ssv:Real value="0.05" unit="s"/></ssv:Parameter>
    <ssv:Parameter name="other.p_f64"><ssv:Real value="9"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


@pytest.fixture(scope="module")
def handwritten(tmp_path_factory):
    from zts_fmu.fmu import build_lti_fmu

    out = tmp_path_factory.mktemp("ssp")
    e2 = build_everything_fmu(2, out)
    none = np.zeros((0, 0))
    meter = build_lti_fmu(none, np.zeros((0, 1)), np.zeros((1, 0)), [[2.0]], step=H,
                          input_names=["u"], output_names=["y"], out_dir=out / "m",
                          model_identifier="meter", input_units=["m"],
                          output_units=["m"])  # fmt: skip
    milli = build_lti_fmu(none, np.zeros((0, 1)), np.zeros((1, 0)), [[1.0]], step=H,
                          input_names=["u"], output_names=["y"], out_dir=out / "mm",
                          model_identifier="milli")  # fmt: skip
    # milli's unit, mm, is the SSD connector's (the builder writes SI units only)

    def make(name, ssd=SSD, ssv=SSV):
        path = out / name
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr("SystemStructure.ssd", ssd)
            zf.writestr("resources/e2.ssv", ssv)
            zf.write(e2, "resources/everything2.fmu")
            zf.write(meter, "resources/meter.fmu")
            zf.write(milli, "resources/milli.fmu")
        return path

    return make


def test_a_hand_written_ssd_runs_with_its_connections_parameters_and_units(handwritten):
    path = handwritten("hand.ssp")
    from fmpy.ssp.ssd import read_ssd

    assert len(read_ssd(str(path)).system.elements) == 4  # fmpy's reader accepts it too
    with Master.from_ssp(path) as m:
        assert m.h == H and m.stop_time == 0.1
        m.record("milli.y", "e2.y_i32", "e2.y_bool", "e2.y_str", "e2.y_arr[1]")
        res = m.run(round(m.stop_time / m.h))
        folder = m.ssp.folder
    assert res.ok and res.terminated_by == "e2"  # e2's bound stop_at = 0.05 s ends the run
    # the system's binding, prefix "e2." prepended (SSP 5.2.3): e2.other.p_f64 matches nothing
    assert m.ssp.unused == ["e2: other.p_f64 (no such variable)"]
    assert len(res.t) == 51 and "at t = 0.05 s" in res.stop_reason
    x = 0.5 * np.arange(51) * H  # e1.x: integral of u_f64 = 0.5 (start), from everything.h
    # meter.y = 2 x [m] reaches milli in mm: 1000 (2 x); the step_size bound as 1 ms
    np.testing.assert_allclose(res["milli.y"][:, 0], 2000.0 * x, rtol=1e-15, atol=1e-15)
    assert set(res["e2.y_i32"][:, 0]) == {-70000 + (5 + 3)}  # e1's bound p_i32 = 5
    assert set(res["e2.y_bool"][:, 0]) == {True ^ (False ^ False)}  # e1.p_bool = false
    assert set(res["e2.y_str"][:, 0]) == {"abc" + "hi" + "de"}  # e1.p_str = "hi"
    # u_arr[1] = 2 x + 1 (LinearTransformation), times e2's p_arr[1] = 3 from the .ssv;
    # the last row is what e2 reported when it asked to stop (its input of t_49)
    np.testing.assert_allclose(res["e2.y_arr[1]"][:-1, 0], 3.0 * (2 * x[:-1] + 1), rtol=1e-15)
    import os

    assert not os.path.exists(folder)  # close() removed the extracted archive


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda s: s.replace('endConnector="u_i32"', 'endConnector="nope"'),
         "component 'e2' has no connector 'nope'"),
        (lambda s: s.replace('kind="output"', 'kind="sideways"', 1),
         "does not follow the SSP 1.0 schema: line 14: .*'sideways' is not an element"),
        (lambda s: s.replace('unit="mm"/></ssd:Connector>\n          <ssd:Connector name="y"',
                             'unit="ms"/></ssd:Connector>\n          <ssd:Connector name="y"'),
         "unit 'm' cannot be converted to 'ms'"),
        (lambda s: s.replace('source="resources/meter.fmu"', 'source="resources/gone.fmu"'),
         "'resources/gone.fmu' is not in the archive"),
    ],
)  # fmt: skip
def test_bad_ssds_are_refused_naming_what_is_wrong(handwritten, edit, match, tmp_path):
    path = handwritten(f"bad{abs(hash(match))}.ssp", ssd=edit(SSD))
    with pytest.raises(SspError, match=match):
        Master.from_ssp(path).close()


def test_zts_ssp_run_prints_the_run_and_refuses_bad_input(handwritten, tmp_path):
    path = handwritten("cli.ssp")
    cmd = [sys.executable, "-m", "cosim", "ssp", "run", str(path), "--json",
           "--csv", str(tmp_path / "run.csv")]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc["components"] == ["e1", "e2", "meter", "milli"] and doc["connections"] == 6
    assert doc["steps"] == 50 and "requested to terminate" in doc["stop_reason"]
    assert doc["final"]["meter.y"] == pytest.approx(2 * 0.5 * 0.05, rel=1e-12)
    header = (tmp_path / "run.csv").read_text().splitlines()[0]
    assert header.startswith("time,") and "meter.y" in header
    bad = subprocess.run([sys.executable, "-m", "cosim", "ssp", "run", str(path), "--step", "-1"],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--step -1" in bad.stderr
    gone = subprocess.run([sys.executable, "-m", "cosim", "ssp", "run", "gone.ssp"],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert gone.returncode == 2 and "no such file" in gone.stderr


def test_export_of_a_python_plant_scenario_is_refused_in_one_line(tmp_path):
    sc = tmp_path / "robot.toml"
    sc.write_text('[plant]\nkind = "python"\n')
    out = subprocess.run(
        [sys.executable, "-m", "cosim", "ssp", "export", str(sc), "--out", str(tmp_path / "x.ssp")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 2 and out.stderr.count("\n") == 1
    assert "the Pinocchio robot has no FMU form" in out.stderr


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """A scenario whose plant is the Table I plant FMU, run by zts and exported as SSP."""
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.setup import build_setup
    from cosim.runner import run_variant
    from modelica_like_models.plant_fmu import build_plant_fmu

    out = tmp_path_factory.mktemp("export")
    plant = build_plant_fmu(2, out / "plant", H)[0]
    path = out / "scenario.toml"
    # the paper's fixed t_acc = 0.2 s: the zero-delay form both implementations share
    path.write_text(
        f'[scenario]\nduration = 2.0\n[ztd]\nt_acc = 0.2\n[plant]\nkind = "fmu"\nfmu = "{plant}"\n'
    )
    sc = load_scenario(path)
    run = run_variant(build_setup(sc), "ztd")
    cli = subprocess.run(
        [sys.executable, "-m", "cosim", "ssp", "export", str(path), "--out",
         str(out / "scenario.ssp"), "--json"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert cli.returncode == 0, cli.stderr
    info = json.loads(cli.stdout)
    return out / "scenario.ssp", info, run


def _q(res_or_dict, key_fmt, nq=6):
    return np.column_stack([np.asarray(res_or_dict[key_fmt.format(j + 1)]).reshape(-1)
                            for j in range(nq)])  # fmt: skip


@pytest.mark.slow
def test_exported_ssp_in_our_master_equals_zts_run(exported):
    ssp, info, run = exported
    sysd = read_ssp(ssp)  # validates against the SSP 1.0 schema
    assert sorted(sysd.components) == ["map", "plant", "shaper"]
    assert sysd.components["shaper"].parameters["t_acc"] == ("Real", info["t_acc"], "s")
    assert len(sysd.connections) == 14 and sysd.step == H and sysd.stop_time == 2.0
    with Master.from_ssp(ssp) as m:
        for j in range(6):
            m.record(f"plant.j{j + 1}_q_link")
        res = m.run(2000)
    assert res.ok and res.order == ["shaper", "map", "plant"]
    q = _q(res.signals, "plant.j{}_q_link") + np.array(info["q_start"])
    # zts run: the Python shaper (clock form) and PathIk; here the shaper FMU and the IK in
    # C (the closed form, 1e-12 rad of PathIk's on the same s). Measured: s 8.5e-9 (the
    # shaper FMU's streaming rule), q_ref 4.9e-9 rad and q_link 2.0e-8 rad (that s)
    np.testing.assert_allclose(res["shaper.s"][:, 0], run.s, rtol=0, atol=2e-8)
    np.testing.assert_allclose(q, run.q_link, rtol=0, atol=1e-7)
    assert np.abs(run.q_link[-1] - run.q_link[0]).max() > 0.1  # a real move, not rest


@pytest.mark.slow
def test_exported_ssp_under_fmpy_and_libcosim_equals_our_master(exported):
    from fmpy.ssp.simulation import simulate_ssp

    from cosim.engine.libcosim_ref import run_libcosim_ssp

    ssp, _, _ = exported
    with Master.from_ssp(ssp) as m:
        for j in range(6):
            m.record(f"plant.j{j + 1}_q_link")
        gs = m.run(2000)
    ours = _q(gs.signals, "plant.j{}_q_link")
    fm = simulate_ssp(str(ssp), stop_time=2.0, step_size=H)
    assert len(fm) == 2001
    # fmpy: row k (after the step to t_{k+1}) = ours at t_k, bit for bit
    np.testing.assert_array_equal(_q(fm, "plant.j{}_q_link"), ours)
    np.testing.assert_array_equal(fm["shaper.s"][:-1], gs["shaper.s"][1:, 0])
    pytest.importorskip("libcosimpy")
    rec = [f"plant.j{j + 1}_q_link" for j in range(6)] + ["shaper.s"]
    lc = run_libcosim_ssp(str(ssp), H, 2000, rec)
    # libcosim: rows at t_1 .. t_2000; the plant one step behind ours, the state-only s not
    np.testing.assert_array_equal(_q(lc["signals"], "plant.j{}_q_link")[1:], ours[1:-1])
    np.testing.assert_array_equal(np.array(lc["signals"]["shaper.s"]), gs["shaper.s"][1:, 0])
    # and our Jacobi scheme is libcosim's, at the same times
    with Master.from_ssp(ssp, scheme="jacobi") as mj:
        for j in range(6):
            mj.record(f"plant.j{j + 1}_q_link")
        jac = mj.run(2000)
    np.testing.assert_array_equal(_q(lc["signals"], "plant.j{}_q_link"),
                                  _q(jac.signals, "plant.j{}_q_link")[1:])  # fmt: skip


@pytest.mark.slow
def test_an_fmi3_export_runs_the_same_trajectories(exported, tmp_path):
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.ssp_export import export_ssp

    ssp2, info, _ = exported
    # the "linear" plant kind: the exporter builds the same Table I plant FMU, in FMI 3
    (tmp_path / "linear.toml").write_text(
        '[scenario]\nduration = 2.0\n[ztd]\nt_acc = 0.2\n[plant]\nkind = "linear"\n'
    )
    sc = load_scenario(tmp_path / "linear.toml")
    ssp3 = tmp_path / "fmi3.ssp"
    export_ssp(sc, ssp3, fmi_version=3)
    runs = []
    for path in (ssp2, ssp3):
        with Master.from_ssp(path) as m:
            assert {b.fmi_version for b in m.blocks.values()} == {"2.0" if path == ssp2 else "3.0"}
            for j in range(6):
                m.record(f"plant.j{j + 1}_q_link")
            runs.append(_q(m.run(2000).signals, "plant.j{}_q_link"))
    np.testing.assert_allclose(runs[1], runs[0], rtol=0, atol=1e-12)


@pytest.mark.slow
def test_export_keeps_a_t_acc_without_zero_delay_and_its_delay(tmp_path):
    # the linear plant at the built-in limits: t_acc "auto" finds no headroom for zero delay;
    # the shaper FMU takes 0 <= t_acc < T and shapes with the delay t_n - t_acc
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.setup import build_setup
    from cosim.experiment.variants import variant

    sc = tmp_path / "auto.toml"
    sc.write_text('[scenario]\nduration = 2.0\n[plant]\nkind = "linear"\n')
    cli = subprocess.run(
        [sys.executable, "-m", "cosim", "ssp", "export", str(sc), "--out",
         str(tmp_path / "auto.ssp"), "--json"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert cli.returncode == 0, cli.stderr
    info = json.loads(cli.stdout)
    setup = build_setup(load_scenario(sc))
    want = variant("ztd").t_acc(setup, setup.shaper)
    assert info["t_acc"] == want.t_acc < setup.shaper.duration  # delay left
    sysd = read_ssp(tmp_path / "auto.ssp")
    assert sysd.components["shaper"].parameters["t_acc"] == ("Real", info["t_acc"], "s")


# ---- a cross-check that can fail: bindings off every start value, transformed connections
def _rebound(src, out, *, units: bool):
    """The exported archive with the shaper's bindings moved off the FMU's start values
    (t_acc 0.2 -> 0.3 s, move_duration 1.5 -> 1.2 s) and a gain of 2 on every map -> plant
    connection: a LinearTransformation (factor 2), or with ``units`` the plant-side
    connector in degrees and the factor 2 pi / 180 (the transformation after the unit
    conversion, SSP 5.3.2: 2 pi / 180 * (180 / pi * q) = 2 q)."""
    import math
    import xml.etree.ElementTree as ET

    from cosim.engine.ssp_read import NS

    for p, uri in NS.items():
        ET.register_namespace(p, uri)
    with zipfile.ZipFile(src) as zf:
        root = ET.fromstring(zf.read("SystemStructure.ssd"))
        members = {n: zf.read(n) for n in zf.namelist() if n != "SystemStructure.ssd"}
    sysel = root.find("ssd:System", NS)
    new = {"t_acc": "0.3", "move_duration": "1.2"}
    for comp in sysel.findall("ssd:Elements/ssd:Component", NS):
        for p in comp.iter(f"{{{NS['ssv']}}}Parameter"):
            if comp.get("name") == "shaper" and p.get("name") in new:
                p.find("ssv:Real", NS).set("value", new[p.get("name")])
        if comp.get("name") == "plant" and units:
            for con in comp.findall("ssd:Connectors/ssd:Connector", NS):
                if con.get("name").endswith(("_q_ref", "_v_ff")):
                    real = con.find("ssc:Real", NS)
                    real.set("unit", "deg" if con.get("name").endswith("_q_ref") else "deg/s")
    for c in sysel.findall("ssd:Connections/ssd:Connection", NS):
        if c.get("endElement") == "plant":
            factor = 2 * math.pi / 180 if units else 2.0
            ET.SubElement(c, f"{{{NS['ssc']}}}LinearTransformation", factor=repr(factor))
    if units:
        unit_el = root.find("ssd:Units", NS)
        for name, exps in (("deg", {"rad": "1"}), ("deg/s", {"rad": "1", "s": "-1"})):
            u = ET.SubElement(unit_el, f"{{{NS['ssc']}}}Unit", name=name)
            ET.SubElement(u, f"{{{NS['ssc']}}}BaseUnit", factor=repr(math.pi / 180), **exps)
    with zipfile.ZipFile(out, "w") as zf:
        zf.writestr("SystemStructure.ssd", ET.tostring(root, xml_declaration=True,
                                                       encoding="UTF-8"))  # fmt: skip
        for n, data in members.items():
            zf.writestr(n, data)
    return out


@pytest.fixture(scope="module")
def rebound_run(exported, tmp_path_factory):
    """The scenario the rebound bindings describe, run by zts: t_acc 0.3 s and the move
    at 1.25 m/s, 3.125 m/s^2 (T = 0.8 + 0.4 = 1.2 s, the same ramp fraction 1/3)."""
    from cosim.experiment.scenario import load_scenario
    from cosim.experiment.setup import build_setup
    from cosim.runner import run_variant

    out = tmp_path_factory.mktemp("rebound")
    plant = read_ssp(exported[0])  # the same plant FMU: the exported archive's
    del plant
    with zipfile.ZipFile(exported[0]) as zf:
        (out / "plant.fmu").write_bytes(zf.read("resources/plant.fmu"))
    path = out / "scenario.toml"
    path.write_text(
        '[scenario]\nduration = 2.0\n[ztd]\nt_acc = 0.3\n[profile]\nv_max = 1.25\n'
        f'a_max = 3.125\n[plant]\nkind = "fmu"\nfmu = "{out / "plant.fmu"}"\n'
    )
    setup = build_setup(load_scenario(path))
    assert abs(setup.profile.duration - 1.2) < 1e-12
    return run_variant(setup, "ztd")


def _check_rebound(ssp, run, q_start):
    """Our master on the rebound archive against the zts run of the scenario it says."""
    with Master.from_ssp(ssp) as m:
        for j in range(6):
            m.record(f"plant.j{j + 1}_q_link")
        res = m.run(2000)
    assert res.ok
    # measured: s 4.4e-16, q 6.7e-11 rad (the IK as a 2001-sample Hermite table)
    np.testing.assert_allclose(res["shaper.s"][:, 0], run.s, rtol=0, atol=1e-12)
    # a linear plant about q_start: twice the setpoint, twice the motion
    q = _q(res.signals, "plant.j{}_q_link")
    np.testing.assert_allclose(q, 2 * (run.q_link - np.asarray(q_start)), rtol=0, atol=1e-9)
    return res


@pytest.mark.slow
def test_rebound_bindings_and_transformations_equal_the_scenario_and_libcosim(
    exported, rebound_run, tmp_path
):
    from cosim.engine.libcosim_ref import run_libcosim_ssp

    ssp, info, _ = exported
    gain = _rebound(ssp, tmp_path / "gain.ssp", units=False)
    ours = _check_rebound(gain, rebound_run, info["q_start"])
    # the move is not the exported one: the bindings moved s by 0.3187, the figure
    assert np.abs(ours["shaper.s"][:, 0] - exported[2].s).max() > 0.3
    # unit conversion then transformation gives the same gain, to round-off
    deg = _rebound(ssp, tmp_path / "deg.ssp", units=True)
    ours_deg = _check_rebound(deg, rebound_run, info["q_start"])
    np.testing.assert_allclose(_q(ours_deg.signals, "plant.j{}_q_link"),
                               _q(ours.signals, "plant.j{}_q_link"), rtol=1e-12, atol=1e-15)
    pytest.importorskip("libcosimpy")
    rec = [f"plant.j{j + 1}_q_link" for j in range(6)] + ["shaper.s"]
    lc = run_libcosim_ssp(str(gain), H, 2000, rec)  # libcosim reads bindings and factors
    # libcosim (Jacobi): its plant one step behind our Gauss-Seidel plant, its state-only s
    # not (the module docstring); our own Jacobi differs here, its conversion block adds a
    # coupling step that libcosim's in-connection transformation does not
    np.testing.assert_array_equal(_q(lc["signals"], "plant.j{}_q_link")[1:],
                                  _q(ours.signals, "plant.j{}_q_link")[1:-1])  # measured 0.0
    np.testing.assert_array_equal(np.array(lc["signals"]["shaper.s"]), ours["shaper.s"][1:, 0])


@pytest.mark.slow
def test_a_master_that_ignores_bindings_fails_the_cross_check(exported, rebound_run, tmp_path,
                                                              monkeypatch):  # fmt: skip
    import cosim.engine.ssp as ssp_mod

    real = ssp_mod.ssp_blocks

    def ignoring(path, sysd, folder, **kw):  # the mutation: every bound value dropped
        for comp in sysd.components.values():
            comp.parameters.clear()
        return real(path, sysd, folder, **kw)

    ssp, info, _ = exported
    gain = _rebound(ssp, tmp_path / "gain.ssp", units=False)
    monkeypatch.setattr(ssp_mod, "ssp_blocks", ignoring)
    with pytest.raises(AssertionError, match="Not equal to tolerance"):
        _check_rebound(gain, rebound_run, info["q_start"])


@pytest.mark.slow
def test_zts_ssp_run_records_the_18_plant_outputs_equal_to_the_master(exported, tmp_path):
    ssp, _, _ = exported
    csv = tmp_path / "run.csv"
    out = subprocess.run([sys.executable, "-m", "cosim", "ssp", "run", str(ssp), "--json",
                          "--record", "plant.*", "--csv", str(csv)],
                         capture_output=True, text=True, timeout=600)  # fmt: skip
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc["recorded"] == 18
    table = np.genfromtxt(csv, delimiter=",", names=True, deletechars="")
    cols = [c for c in table.dtype.names if c.startswith("plant.")]
    assert len(cols) == 18
    with Master.from_ssp(ssp) as m:
        for c in cols:
            m.record(c)
        res = m.run(doc["steps"])
    for c in cols:
        np.testing.assert_array_equal(table[c], res[c][:, 0])
    # the default records every output: the plant's 18, the map's 12, the shaper's
    out = subprocess.run([sys.executable, "-m", "cosim", "ssp", "run", str(ssp), "--json"],
                         capture_output=True, text=True, timeout=600)  # fmt: skip
    doc = json.loads(out.stdout)
    assert sum(k.startswith("plant.") for k in doc["final"]) == 18 and doc["recorded"] > 30
