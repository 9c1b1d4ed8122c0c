"""The DBC of the PDO mapping (hil_mock.dbc) decodes every frame of a bring-up and a run."""

from hil_mock.system import CanServoSystem


def test_the_dbc_decodes_every_frame_of_a_bring_up_and_a_run(tmp_path):
    import cantools

    from hil_mock.dbc import export_dbc

    db = cantools.database.load_file(str(export_dbc(tmp_path / "zts.dbc", axes=2)))
    s = CanServoSystem(2)
    try:
        s.bring_up()
        for n in range(1, 11):
            s.cycle(n, [1e-3 * n, -1e-3 * n])
        frames = s.frame_log()
    finally:
        s.close()
    ids = {f.id for f in frames}
    assert {0x000, 0x80, 0x601, 0x581, 0x701, 0x77F} <= ids  # NMT, SYNC, SDO, heartbeats
    for f in frames:
        db.decode_message(f.id, f.data, allow_truncated=True)  # every frame has a message
    nmt = next(f for f in frames if f.id == 0x000)
    assert db.decode_message(0, nmt.data)["Command"] == "StartRemoteNode"
    first_sdo = next(f for f in frames if f.id == 0x601)
    assert db.decode_message(0x601, first_sdo.data)["Index"] == 0x1000  # device type read
    # a SYNC without a counter (canopen's producer) decodes too
    assert db.decode_message(0x80, b"", allow_truncated=True) == {}
