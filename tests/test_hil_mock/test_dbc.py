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


def test_the_default_dbc_is_what_the_runner_sends(tmp_path, capsys):
    """``zts can dbc`` describes the frames of the runner's default bus (the default
    scenario's [can]: CAN FD, velocity and acceleration feedforward): every PDO has the
    length the drives receive, AccelerationOffset decodes, every message is CAN FD."""
    import cantools

    from cosim.cli import main
    from cosim.experiment.scenario import load_scenario
    from hil_mock.od import COUNTS_PER_RAD
    from hil_mock.wire import FLAG_FD

    can = load_scenario().section("can")
    assert can["fd"] and can["acceleration_feedforward"] and can["velocity_feedforward"]
    assert main(["can", "dbc", "--out", str(tmp_path / "zts.dbc"), "--axes", "2"]) == 0
    db = cantools.database.load_file(capsys.readouterr().out.strip())
    assert all(m.is_fd for m in db.messages)
    assert db.get_message_by_name("RPDO2_node1").length == 8  # velocity + acceleration offset
    s = CanServoSystem(2, fd=True, velocity_feedforward=True, acceleration_feedforward=True)
    try:
        s.bring_up()
        for n in range(1, 11):
            s.cycle(n, [1e-3 * n, -1e-3 * n], [0.1 * n, -0.1 * n], [2.0 * n, -2.0 * n])
        frames = s.frame_log()
    finally:
        s.close()
    rpdo2 = [f for f in frames if f.id == 0x302]
    assert len(rpdo2) == 10
    for f in frames:
        msg = db.get_message_by_frame_id(f.id)
        assert bool(f.flags & FLAG_FD) == msg.is_fd
        if 0x180 <= f.id < 0x500:  # PDOs: exactly the DBC's length, nothing truncated
            assert len(f.data) == msg.length, hex(f.id)
    last = db.decode_message(0x302, rpdo2[-1].data)
    # one count per 1 / COUNTS_PER_RAD rad: the offsets as sent, rounded to counts
    assert abs(last["AccelerationOffset"] - (-20.0)) <= 1 / COUNTS_PER_RAD
    assert abs(last["VelocityOffset"] - (-1.0)) <= 1 / COUNTS_PER_RAD
    # classic CAN and the 4-byte RPDO2 on request
    argv = ["can", "dbc", "--out", str(tmp_path / "c.dbc"), "--no-fd"]
    assert main([*argv, "--no-acceleration-feedforward"]) == 0
    db = cantools.database.load_file(capsys.readouterr().out.strip())
    assert not any(m.is_fd for m in db.messages)
    assert db.get_message_by_name("RPDO2_node1").length == 4
