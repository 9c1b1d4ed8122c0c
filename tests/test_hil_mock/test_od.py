"""The drive's object dictionary (hil_mock.od) and its EDS export: the objects there,
reproducible, round trips through canopen, passes the eds-utils validator, stands in for
the built OD on the master's side."""

import canopen
import pytest

from hil_mock.drive import Cia402Drive
from hil_mock.errors import CanConfigError
from hil_mock.od import DEVICE_TYPE, build_od, export_eds
from hil_mock.system import CanServoSystem

REQUIRED = [
    0x1000, 0x1001, 0x1016, 0x1017, 0x1018, 0x603F, 0x6040, 0x6041, 0x6060, 0x6061,
    0x6064, 0x606C, 0x6065, 0x6066, 0x607A, 0x60C2, 0x6502,
    0x1400, 0x1600, 0x1800, 0x1801, 0x1A00, 0x1A01,
]  # fmt: skip


def test_od_holds_the_issue_objects_and_eds_round_trips(tmp_path):
    od = build_od(5)
    assert all(index in od for index in REQUIRED)
    assert od[0x1800][1].default == 0x185 and od[0x1000].default == DEVICE_TYPE
    path = export_eds(tmp_path)
    again = export_eds(tmp_path / "copy")
    assert path.read_bytes() == again.read_bytes()  # reproducible
    imported = canopen.import_od(str(path), node_id=5)
    for index in REQUIRED:
        assert index in imported
    assert imported[0x1800][1].default == 0x185  # $NODEID+0x180
    assert imported[0x1400][1].default == 0x205
    assert imported[0x1A01][1].default == (0x606C << 16) | 32
    assert imported[0x6502].default == 1 << 7
    assert imported[0x1401][1].default == 0x80000305  # RPDO2 (velocity offset): not valid
    assert imported[0x1601][1].default == (0x60B1 << 16) | 32


def test_a_drive_from_the_exported_eds_serves_the_master(tmp_path):
    """The EDS is complete enough to stand in for the built OD on the master's side."""
    path = export_eds(tmp_path)
    s = CanServoSystem(2)
    try:
        for nid in (1, 2):
            s.master.nodes[nid].object_dictionary = canopen.import_od(str(path), node_id=nid)
        s.bring_up()
        assert set(s.master.state.values()) == {"OPERATION ENABLED"}
    finally:
        s.close()


def test_node_ids_outside_1_to_127_are_refused():
    with pytest.raises(CanConfigError, match="128"):
        build_od(128)
    with pytest.raises(CanConfigError, match="0"):
        Cia402Drive(0)


def test_the_eds_passes_the_eds_utils_validator_and_round_trips(tmp_path):
    import canopen
    from canopen.objectdictionary import ODVariable
    from canopen.objectdictionary.eds import export_eds as canopen_export
    from eds_utils.core.file_io.read_eds import read_eds

    from hil_mock.od import export_eds

    path = export_eds(tmp_path)
    _, errors = read_eds(str(path))
    assert errors == []  # CiA 306 as eds-utils checks it: mandatory keys, formats, objects
    text = path.read_text()
    # every CiA 301 bit rate is offered; the EMCY COB-ID is there; no "0x-3"
    for rate in (10, 20, 50, 125, 250, 500, 800, 1000):
        assert f"BaudRate_{rate}=1" in text
    assert "0x-" not in text
    od = canopen.import_od(str(path), node_id=3)
    assert od[0x1014].default == 0x83 and od[0x60C2][2].default == -3

    def defaults(o):
        out = {}
        for index in o:
            obj = o[index]
            for var in [obj] if isinstance(obj, ODVariable) else obj.values():
                out[(var.index, var.subindex)] = var.default
        return out

    # canopen import -> export -> import keeps every object and default
    again = tmp_path / "again.eds"
    with open(again, "w") as fh:
        canopen_export(od, fh)
    assert defaults(canopen.import_od(str(again), node_id=3)) == defaults(od)
    # a LocalNode from the EDS serves 0x60C2:2 (canopen dropped "0x-3" before)
    node = canopen.LocalNode(3, od)
    assert node.sdo[0x60C2][2].raw == -3
