"""SSP systems as other tools write them: nested systems, system connectors, parameter
mappings, bindings at every level, SSP 2.0, Model Exchange FMUs, archives that try to
reach outside themselves, and the OMSimulator test suite where it is on the machine.

Nested system written from the SSP standard (every feature OMSimulator's suite uses)::

    top (u_top = 0.25 bound, p_top = 4 bound, y_top [mm] out)
      u_top --[x 3]--> sub.u_in --> e.u_f64         e.x --[x 2]--> sub.y_out [m]
      p_top --> sub.k --> e.p_arr[1]                sub.y_out --> top.y_top [mm]
      sub.y_out --> e2.u_arr[1]                     e2.p_arr[1] <- .ssm: gain 5 -> 2 g + 1
      bindings: sub: e.p_i32 = 5; top: sub.e.p_i32 = 7 (the higher level wins)

Values from everything.h: x integrates u_f64, y_arr = p_arr * u_arr, y_i32 =
p_i32 + u_i32 (u_i32 starts at 3).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from everything_fmus import build_everything_fmu

from cosim.engine.master import Master
from cosim.engine.ssp import SspError, read_ssp, write_flat_ssp

H = 1e-3
HEAD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="{version}" name="nested"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping">
"""
NESTED = HEAD + """  <ssd:System name="top">
    <ssd:Connectors>
      <ssd:Connector name="u_top" kind="input"><ssc:Real/></ssd:Connector>
      <ssd:Connector name="p_top" kind="parameter"><ssc:Real/></ssd:Connector>
      <ssd:Connector name="y_top" kind="output"><ssc:Real unit="mm"/></ssd:Connector>
    </ssd:Connectors>
    <ssd:ParameterBindings>
      <ssd:ParameterBinding>
        <ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="top">
            <ssv:Parameters>
              <ssv:Parameter name="u_top"><ssv:Real value="0.25"/></ssv:Parameter>
              <ssv:Parameter name="p_top"><ssv:Real value="4"/></ssv:Parameter>
              <ssv:Parameter name="sub.e.p_i32"><ssv:Integer value="7"/></ssv:Parameter>
              <ssv:Parameter name="nobody.k"><ssv:Real value="1"/></ssv:Parameter>
            </ssv:Parameters>
          </ssv:ParameterSet>
        </ssd:ParameterValues>
      </ssd:ParameterBinding>
      <ssd:ParameterBinding source="resources/gain.ssv">
        <ssd:ParameterMapping source="resources/gain.ssm"/>
      </ssd:ParameterBinding>
    </ssd:ParameterBindings>
    <ssd:Elements>
      <ssd:System name="sub">
        <ssd:Connectors>
          <ssd:Connector name="u_in" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="k" kind="parameter"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="y_out" kind="output"><ssc:Real unit="m"/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="sub">
                <ssv:Parameters>
                  <ssv:Parameter name="e.p_i32"><ssv:Integer value="5"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
        <ssd:Elements>
          <ssd:Component name="e" source="resources/everything2.fmu">
            <ssd:Connectors>
              <ssd:Connector name="u_f64" kind="input"><ssc:Real/></ssd:Connector>
              <ssd:Connector name="p_arr[1]" kind="parameter"><ssc:Real/></ssd:Connector>
              <ssd:Connector name="x" kind="output"><ssc:Real unit="m"/></ssd:Connector>
              <ssd:Connector name="y_i32" kind="output"><ssc:Integer/></ssd:Connector>
            </ssd:Connectors>
          </ssd:Component>
        </ssd:Elements>
        <ssd:Connections>
          <ssd:Connection startConnector="u_in" endElement="e" endConnector="u_f64"/>
          <ssd:Connection startConnector="k" endElement="e" endConnector="p_arr[1]"/>
          <ssd:Connection startElement="e" startConnector="x" endConnector="y_out">
            <ssc:LinearTransformation factor="2"/>
          </ssd:Connection>
        </ssd:Connections>
      </ssd:System>
      <ssd:Component name="e2" source="resources/everything2.fmu">
        <ssd:Connectors>
          <ssd:Connector name="u_arr[1]" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="y_arr[1]" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startConnector="u_top" endElement="sub" endConnector="u_in">
        <ssc:LinearTransformation factor="3"/>
      </ssd:Connection>
      <ssd:Connection startConnector="p_top" endElement="sub" endConnector="k"/>
      <ssd:Connection startElement="sub" startConnector="y_out" endConnector="y_top"/>
      <ssd:Connection startElement="sub" startConnector="y_out" endElement="e2"
                      endConnector="u_arr[1]"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:Units>
    <ssc:Unit name="m"><ssc:BaseUnit m="1"/></ssc:Unit>
    <ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit>
  </ssd:Units>
  <ssd:DefaultExperiment startTime="0" stopTime="0.2"/>
</ssd:SystemStructureDescription>
"""
SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet version="1.0" name="gains"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
  <ssv:Parameters>
    <ssv:Parameter name="gain"><ssv:Real value="5"/></ssv:Parameter>
    <ssv:Parameter name="e2.p_i32"><ssv:Integer value="99"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""
SSM = """<?xml version="1.0" encoding="UTF-8"?>
<ssm:ParameterMapping version="1.0"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping">
  <ssm:MappingEntry source="gain" target="e2.p_arr[1]">
    <ssc:LinearTransformation factor="2" offset="1"/>
  </ssm:MappingEntry>
</ssm:ParameterMapping>
"""


@pytest.fixture(scope="module")
def everything(tmp_path_factory):
    return build_everything_fmu(2, tmp_path_factory.mktemp("nested"))


def _archive(path: Path, ssd: str, fmu: Path, extra: dict[str, bytes] | None = None) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd)
        zf.writestr("resources/gain.ssv", SSV)
        zf.writestr("resources/gain.ssm", SSM)
        zf.write(fmu, "resources/everything2.fmu")
        for name, data in (extra or {}).items():
            zf.writestr(name, data)
    return path


def _run(path, n=200, **kw):
    from cosim.commands.ssp import record_outputs

    with Master.from_ssp(path, **kw) as m:
        record_outputs(m, ["*"])
        res = m.run(n)
        return res, m.ssp, m.h


@pytest.mark.parametrize("version", ["1.0", "2.0"])
def test_a_nested_system_runs_with_its_connectors_bindings_and_mapping(everything, tmp_path,
                                                                        version):  # fmt: skip
    path = _archive(tmp_path / "nested.ssp", NESTED.format(version=version), everything)
    res, sysd, _ = _run(path, h=H)
    assert res.ok and sorted(sysd.components) == ["e2", "sub/e"]
    assert sysd.version == version
    x = 3 * 0.25 * np.arange(201) * H  # e.u_f64 = 3 u_top, e.x its integral
    np.testing.assert_allclose(res["sub/e.x"][:, 0], x, rtol=1e-15, atol=1e-17)
    # sub.y_out = 2 e.x [m] reaches top.y_top in mm, and e2.u_arr[1] (no unit) as it is
    np.testing.assert_allclose(res["top.y_top"][:, 0], 1000 * 2 * x, rtol=1e-14, atol=1e-15)
    # e2.p_arr[1] from the mapping: 2 * gain + 1 = 11; the unmapped e2.p_i32 is not applied
    np.testing.assert_allclose(res["e2.y_arr[1]"][:, 0], 11 * 2 * x, rtol=1e-14, atol=1e-15)
    assert sysd.components["e2"].parameters.get("p_i32") is None
    # the top-level binding beats the sub-system's (7, not 5); u_i32 starts at 3
    assert set(res["sub/e.y_i32"][:, 0]) == {7 + 3}
    # the system parameter p_top = 4 reached e.p_arr[1] through sub.k
    assert sysd.components["sub/e"].parameters["p_arr[1]"][1] == 4.0
    assert sysd.unused == ["the top-level system: nobody.k"]


def test_the_flattened_ssd_runs_the_same_traces(everything, tmp_path):
    path = _archive(tmp_path / "nested.ssp", NESTED.format(version="1.0"), everything)
    nested, sysd, _ = _run(path, h=H)
    with Master.from_ssp(path, h=H) as m:
        flat = tmp_path / "flat.ssp"
        write_flat_ssp(m.ssp, flat, step=H, stop_time=0.2)
    assert sorted(read_ssp(flat).components) == ["e2", "sub/e"]
    ran, _, _ = _run(flat)
    assert set(ran.signals) == set(nested.signals)
    for k in nested.signals:
        np.testing.assert_array_equal(ran[k], nested[k])


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda s: s.replace('<ssd:Connection startConnector="p_top" endElement="sub" '
                             'endConnector="k"/>',
                             '<ssd:Connection startElement="e2" startConnector="y_arr[1]" '
                             'endElement="sub" endConnector="k"/>'),
         r"a component's output feeding a parameter is not read \(SSP section 5.3.2.1\)"),
        (lambda s: s.replace('endElement="sub" endConnector="u_in">',
                             'endElement="sub" endConnector="u_in" endIndices="1">'),
         r"SSP 1.0 schema: .*attribute 'endIndices'"),
        (lambda s: s.replace('<ssc:LinearTransformation factor="3"/>',
                             '<ssc:LinearTransformation factor="3"/>'.replace("3", "x")),
         r"does not follow the SSP 1.0 schema"),
        (lambda s: s.replace('<ssd:Connection startElement="sub" startConnector="y_out" '
                             'endConnector="y_top"/>',
                             '<ssd:Connection startElement="sub" startConnector="y_out" '
                             'endConnector="y_top"/><ssd:Connection startElement="e2" '
                             'startConnector="y_arr[1]" endConnector="y_top"/>'),
         r"top-level system.*y_top already has a connection feeding it|the system\.y_top"),
        (lambda s: s.replace('source="resources/everything2.fmu">\n        <ssd:Connectors>\n'
                             '          <ssd:Connector name="u_arr[1]"',
                             'source="resources/everything2.fmu" implementation="Scripted">\n'
                             '        <ssd:Connectors>\n          <ssd:Connector name="u_arr[1]"'),
         r"does not follow the SSP 1.0 schema|implementation 'Scripted'"),
    ],
)  # fmt: skip
def test_what_is_not_read_is_refused_naming_the_element_and_section(everything, tmp_path, edit,
                                                                    match):  # fmt: skip
    path = _archive(tmp_path / "bad.ssp", edit(NESTED.format(version="1.0")), everything)
    with pytest.raises(SspError, match=match):
        Master.from_ssp(path, h=H).close()


# ---- sources that reach outside the archive -----------------------------------------------
@pytest.mark.parametrize(
    "source, words",
    [
        ("/etc/passwd.fmu", "is absolute"),
        ("../outside.fmu", "holds '..'"),
        ("resources/../../outside.fmu", "holds '..'"),
        ("resources\\everything2.fmu", "holds a backslash"),
        ("file:///tmp/outside.fmu", "has a URI scheme"),
        ("C:/outside.fmu", "is absolute"),
        ("resources/missing.fmu", "is not in the archive"),
    ],
)
def test_sources_outside_the_archive_are_refused(everything, tmp_path, source, words):
    ssd = NESTED.format(version="1.0").replace('source="resources/everything2.fmu"',
                                               f'source="{source}"', 1)  # fmt: skip
    path = _archive(tmp_path / "evil.ssp", ssd, everything)
    with pytest.raises(SspError, match=f"source .* {words}"):
        read_ssp(path)


_AUDIT: list[tuple[str, str]] | None = None  # what the audit hook records while set


def _audit(event, args):  # sys.addaudithook cannot be removed: it records only while asked
    if _AUDIT is not None and event in ("open", "os.open", "ctypes.dlopen") and args:
        name = args[0]
        if isinstance(name, str | bytes | os.PathLike):
            _AUDIT.append((event, os.fsdecode(name)))


def test_a_crafted_archive_opens_no_file_outside_it(everything, tmp_path):
    """A Zip-Slip archive (members named ../ and absolute) with an SSD whose sources point
    at them: nothing outside the extraction folder is written, opened or loaded as native
    code. Seen by an audit hook (PEP 578): every open() and os.open, at any level, and
    every ctypes.dlopen (the FMU binaries fmpy loads)."""
    global _AUDIT

    outside = tmp_path / "outside.fmu"
    outside.write_bytes(everything.read_bytes())  # a loadable FMU where the archive points
    ssd = NESTED.format(version="1.0").replace('source="resources/everything2.fmu"',
                                               f'source="{outside}"', 1)  # fmt: skip
    path = _archive(tmp_path / "slip.ssp", ssd, everything,
                    {"../../slip.txt": b"x", f"{tmp_path}/abs.txt": b"y"})  # fmt: skip
    fixed = _archive(tmp_path / "slip_ok.ssp", NESTED.format(version="1.0"), everything,
                     {"../../slip.txt": b"x"})  # fmt: skip
    sys.addaudithook(_audit)
    _AUDIT = []
    try:
        with pytest.raises(SspError, match="is absolute"):
            Master.from_ssp(path, h=H).close()
        refused = list(_AUDIT)
        # the same archive with the sources fixed runs, and still opens nothing outside
        _AUDIT.clear()
        with Master.from_ssp(fixed, h=H) as m:
            folder = Path(m.ssp.folder)
            unpacked = [Path(b.unzip_dir) for b in m.blocks.values() if hasattr(b, "unzip_dir")]
            m.run(5)
        ran = list(_AUDIT)
    finally:
        _AUDIT = None

    def inside(p, roots):
        return any(Path(p).resolve().is_relative_to(r) for r in roots)

    # the refused archive: nothing under the test's folder but the archive itself, no library
    assert [p for _, p in refused if inside(p, [tmp_path]) and p != str(path)] == []
    assert not any(e == "ctypes.dlopen" and inside(p, [tmp_path]) for e, p in refused)
    # the run: the FMUs the reader extracted, what fmpy unpacked from them, and no other file
    # under the test's folder; every FMU binary loaded from what was unpacked
    assert len(unpacked) == 2 and any(inside(p, [folder]) for _, p in ran)
    assert [p for _, p in ran if inside(p, [tmp_path]) and p != str(fixed)
            and not inside(p, [folder])] == []  # fmt: skip
    libs = [p for e, p in ran if e == "ctypes.dlopen" and os.sep in p]
    assert libs and all(inside(p, unpacked) for p in libs), libs
    assert str(outside) not in {p for _, p in refused + ran}
    assert not (tmp_path.parent / "slip.txt").exists() and not (tmp_path / "abs.txt").exists()


# ---- the OMSimulator test suite, where it is on the machine --------------------------------
OMS_SYSTEMS = {  # the 11 systems whose FMUs have linux64 binaries: extra zts ssp run options
    "LinearTransformation": [], "LinearTransformation3": [],
    "dcmotor": ["--step", "1e-3", "--stop", "1"],  # its SSD has no DefaultExperiment
    "import_export_parameters1": [], "import_export_parameters2": [],
    "import_export_parameters3": [], "toplevelparameter1": [], "toplevelparameter2": [],
    # a Simulink FMU among them declares a continuous Enumeration, which fmpy refuses
    "acvs_compositeModel": ["--no-fmu-validation", "--stop", "10"],
    "embrace": ["--no-fmu-validation", "--stop", "10"],
    "embrace_TwoConf": ["--no-fmu-validation", "--stop", "10"],
}  # fmt: skip
# what OMSimulator's own tests print for bound values (AircraftVehicleDemonstrator/embrace1.py,
# LinearTransformation3.py): the parameter mapping's targets and transformations
OMS_VALUES = {
    "embrace": {("ECS_HW", "pipeB.L"): 0.976535328081166, ("ECS_HW", "pipeA.L"): 0.976535328081166},
    "LinearTransformation3": {("Gain1", "k"): 13.0, ("Gain1", "u"): 14.0},
}
OMS = os.environ.get("ZTS_OMS_TESTSUITE")  # OMSimulator's testsuite/tests/resources folder


@pytest.mark.slow
@pytest.mark.skipif(not OMS, reason="ZTS_OMS_TESTSUITE (OMSimulator's testsuite/tests/"
                    "resources, fetched by hand; not vendored) is not set")  # fmt: skip
@pytest.mark.parametrize("name", sorted(OMS_SYSTEMS))
def test_omsimulator_systems_run_and_equal_their_flattened_ssd(name, tmp_path):
    folder = Path(OMS or "") / name
    if not folder.is_dir():
        pytest.skip(f"{folder} is not there")
    ssp = tmp_path / f"{name}.ssp"
    with zipfile.ZipFile(ssp, "w") as zf:
        for f in folder.rglob("*"):
            if f.is_file():
                zf.write(f, f.relative_to(folder).as_posix())
    extra = OMS_SYSTEMS[name]
    lenient = [a for a in extra if a == "--no-fmu-validation"]
    sysd = read_ssp(ssp)
    for (comp, var), want in OMS_VALUES.get(name, {}).items():
        assert sysd.components[comp].parameters[var][1] == want, (comp, var)
    out = subprocess.run([sys.executable, "-m", "cosim", "ssp", "run", str(ssp), "--json",
                          "--csv", str(tmp_path / "run.csv"), *extra],
                         capture_output=True, text=True, timeout=900)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    doc = json.loads(out.stdout)
    assert doc["recorded"] >= 1 and doc["steps"] >= 1
    ours = np.genfromtxt(tmp_path / "run.csv", delimiter=",", names=True)
    with Master.from_ssp(ssp, h=doc["step"], validate_fmus=not lenient) as m:
        flat = tmp_path / "flat.ssp"
        write_flat_ssp(m.ssp, flat, step=doc["step"], stop_time=doc["steps"] * doc["step"])
    out2 = subprocess.run([sys.executable, "-m", "cosim", "ssp", "run", str(flat), "--json",
                           "--csv", str(tmp_path / "flat.csv"), *lenient],
                          capture_output=True, text=True, timeout=900)  # fmt: skip
    assert out2.returncode == 0, out2.stderr
    theirs = np.genfromtxt(tmp_path / "flat.csv", delimiter=",", names=True)
    assert set(ours.dtype.names) == set(theirs.dtype.names)
    for col in ours.dtype.names:
        np.testing.assert_allclose(theirs[col], ours[col], rtol=0, atol=1e-12, err_msg=col)


@pytest.mark.slow
@pytest.mark.skipif(not OMS, reason="ZTS_OMS_TESTSUITE is not set (see above)")
@pytest.mark.parametrize("name", ["LinearTransformation", "toplevelparameter1",
                                  "toplevelparameter2"])  # fmt: skip
def test_omsimulator_systems_libcosim_reads_equal_our_jacobi_run(name, tmp_path):
    """libcosim reads these flat ones (not the nested systems, nor dcmotor; it reads
    LinearTransformation3 but ignores its .ssm mapping, so Gain1.y there is 0, not the 182
    OMSimulator prints and we compute): its Jacobi rows equal ours."""
    pytest.importorskip("libcosimpy")
    from cosim.commands.ssp import record_outputs
    from cosim.engine.libcosim_ref import run_libcosim_ssp

    folder = Path(OMS or "") / name
    ssp = tmp_path / f"{name}.ssp"
    with zipfile.ZipFile(ssp, "w") as zf:
        for f in folder.rglob("*"):
            if f.is_file():
                zf.write(f, f.relative_to(folder).as_posix())
    with Master.from_ssp(ssp, h=1e-3, scheme="jacobi") as m:
        rec = [r for r in record_outputs(m, ["*"]) if not r.startswith(m.ssp.system_name + ".")]
        res = m.run(200)
    lc = run_libcosim_ssp(str(ssp), 1e-3, 200, rec)
    for k in rec:  # libcosim's rows are t_1 .. t_200
        np.testing.assert_array_equal(np.array(lc["signals"][k]), res[k][1:, 0].astype(float))


def test_uri_sources_and_enumeration_items_as_the_standard_writes_them():
    from types import SimpleNamespace

    from cosim.engine.ssp import _enumeration_value
    from cosim.engine.ssp_read import _typed, check_source

    # a source is a relative URI reference: percent-encoding names the member it encodes
    assert check_source("resources/my%20plant.fmu", "x", {"resources/my plant.fmu"}) == (
        "resources/my plant.fmu")  # fmt: skip
    assert check_source("./resources/a.fmu", "x", {"resources/a.fmu"}) == "resources/a.fmu"
    # an SSV enumeration value is the item's name (SSP 6), mapped by the FMU's own type
    var = SimpleNamespace(declaredType=SimpleNamespace(items=[
        SimpleNamespace(name="NoInit", value="1"), SimpleNamespace(name="SteadyState",
                                                                    value="2")]))  # fmt: skip
    assert _typed("Enumeration", "SteadyState", "x") == "SteadyState"
    assert _enumeration_value(var, "SteadyState", "x") == 2
    with pytest.raises(SspError, match="'Linear' is not one of the variable's"):
        _enumeration_value(var, "Linear", "p.k")


def test_a_system_without_fmus_is_refused_in_one_line(tmp_path):
    """A parameter-only system (OMSimulator's importStartValues is one): exit 2, one line
    that names the system, not a --record the user did not give."""
    ssd = HEAD.format(version="1.0") + """  <ssd:System name="root">
    <ssd:Connectors><ssd:Connector name="C1" kind="input"><ssc:Real/></ssd:Connector>
    </ssd:Connectors>
    <ssd:Elements><ssd:System name="System1"><ssd:Connectors>
      <ssd:Connector name="C3" kind="output"><ssc:Real/></ssd:Connector>
    </ssd:Connectors></ssd:System></ssd:Elements>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="1"/>
</ssd:SystemStructureDescription>
"""
    path = tmp_path / "empty.ssp"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd)
    out = subprocess.run([sys.executable, "-m", "cosim", "ssp", "run", str(path), "--step",
                          "1e-3"], capture_output=True, text=True, timeout=120)  # fmt: skip
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert "'root' holds no FMU component" in out.stderr and "--record" not in out.stderr
