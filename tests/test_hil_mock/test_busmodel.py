"""Bus model: worst-case frame lengths, CSP cycle load, the rate that fits; cross-checked
against an independent bit-level construction of real CAN frames (CRC-15 and stuffing)."""

import math
import random

import numpy as np
import pytest

from hil_mock.busmodel import (
    WARN_LOAD,
    bus_load,
    classic_frame_bits,
    csp_cycle_frames,
    fd_frame_bits,
    fd_payload_size,
    frame_time,
)
from hil_mock.errors import BusLoadError, CanConfigError
from hil_mock.system import CanServoSystem


def crc15(bits):
    """CAN CRC-15 (polynomial 0x4599), ISO 11898-1."""
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return [(crc >> (14 - i)) & 1 for i in range(15)]


def real_frame_bits(can_id, data):
    """Bits a classic base-format data frame really takes, stuffing counted bit by bit."""
    bits = [0]  # SOF
    bits += [(can_id >> (10 - i)) & 1 for i in range(11)]
    bits += [0, 0, 0]  # RTR, IDE, r0
    bits += [(len(data) >> (3 - i)) & 1 for i in range(4)]
    for byte in data:
        bits += [(byte >> (7 - i)) & 1 for i in range(8)]
    bits += crc15(bits)
    stuffed, run, last = 0, 0, None
    for b in bits:
        run = run + 1 if b == last else 1
        last = b
        if run == 5:
            stuffed += 1
            last, run = 1 - b, 1  # the stuff bit is the opposite value and starts a run
    return len(bits) + stuffed + 13  # CRC delimiter, ACK, EOF, intermission


def test_classic_frame_bits_by_the_formula():
    # Davis et al. 2007: 8 s + g + 13 + floor((g + 8 s - 1) / 4), g = 34 / 54
    assert [classic_frame_bits(s) for s in (0, 1, 2, 4, 6, 8)] == [55, 65, 75, 95, 115, 135]
    assert classic_frame_bits(8, extended=True) == 54 + 64 + 13 + (54 + 64 - 1) // 4 == 160


def test_worst_case_bounds_every_real_frame_and_is_reached():
    rng = random.Random(402)
    for _ in range(2000):
        n = rng.randint(0, 8)
        data = bytes(rng.choice((0x00, 0xFF, rng.randrange(256))) for _ in range(n))
        can_id = rng.randrange(0x800)
        assert real_frame_bits(can_id, data) <= classic_frame_bits(n)
    # the formula is an upper bound: the worst frame found by search over ids with a
    # stuffing-friendly data pattern comes within 8 bits (6 %) of it
    ring = [0x78, 0x3C, 0x1E, 0x0F, 0x87, 0xC3, 0xE1, 0xF0]  # 4-bit runs, shifted
    patterns = [bytes(ring[k:] + ring[:k]) for k in (0, 4, 7)]
    worst = max(real_frame_bits(i, p) for i in range(0x800) for p in patterns)
    assert classic_frame_bits(8) - 8 <= worst <= classic_frame_bits(8)


def test_fd_frame_bits_by_hand():
    # 8 bytes, 11-bit id: nominal 17 + 4 stuff + 12 = 33; data 5 + 64 + 17 + 4 + 17 + 6 + 1
    assert fd_frame_bits(8) == (33, 114)
    assert fd_payload_size(9) == 12 and fd_payload_size(33) == 48
    n64, d64 = fd_frame_bits(64)
    assert n64 == 33 and d64 == 5 + 512 + (17 + 5 + 512 - 1) // 4 - 4 + 4 + 21 + 7 + 1
    assert frame_time(8, 1e6, fd=True, data_bitrate=5e6) == pytest.approx(33e-6 + 114 / 5e6)


def test_six_axes_csp_at_1khz_on_1mbit_is_over_200_percent():
    frames = csp_cycle_frames(6)
    assert len(frames) == 19  # 6 RPDO + 12 TPDO + SYNC
    # RPDO 7 B (controlword, target, target SYNC counter), TPDO1 6 B, TPDO2 8 B, SYNC 1 B
    cycle_bits = 6 * 125 + 6 * 115 + 6 * 135 + 65
    hb = 7 * 65 / 0.1  # 6 drives and the master, 1-byte heartbeats at 10 Hz [bit/s]
    load = bus_load(6, 1000.0, 1e6)
    assert load.cycle_bus_time_s == pytest.approx(cycle_bits / 1e6, rel=1e-12)
    assert load.load == pytest.approx((cycle_bits * 1000 + hb) / 1e6, rel=1e-12)
    assert load.load > 2.0
    assert load.max_rate_hz == pytest.approx((1e6 - hb) / cycle_bits, rel=1e-12)
    assert 400 < load.max_rate_hz < 450
    assert load.max_rate_warn_hz == pytest.approx((WARN_LOAD * 1e6 - hb) / cycle_bits)
    assert "above 70 %" in load.warning and f"{load.max_rate_hz:.0f} Hz" in load.warning
    assert bus_load(6, load.max_rate_hz, 1e6).load == pytest.approx(1.0, rel=1e-12)
    with pytest.raises(BusLoadError, match="232.0 %"):
        bus_load(6, 1000.0, 1e6, error_above_100=True)


def test_velocity_feedforward_adds_an_rpdo_per_axis():
    frames = csp_cycle_frames(6, feedforward=True)
    assert len(frames) == 25 and frames.count(4) == 6
    plain, ff = bus_load(6, 1000.0, 1e6), bus_load(6, 1000.0, 1e6, feedforward=True)
    assert ff.cycle_bus_time_s - plain.cycle_bus_time_s == pytest.approx(6 * 95e-6, rel=1e-12)
    both = csp_cycle_frames(6, feedforward=True, acceleration=True)
    assert len(both) == 25 and both.count(8) == 12  # RPDO2 with velocity + acceleration
    acc = bus_load(6, 1000.0, 1e6, feedforward=True, acceleration_feedforward=True)
    assert acc.cycle_bus_time_s - plain.cycle_bus_time_s == pytest.approx(6 * 135e-6, rel=1e-12)


def test_warning_only_above_70_percent_and_fd_helps():
    assert bus_load(6, 250.0, 1e6).warning is None
    assert bus_load(6, 350.0, 1e6).warning is not None
    fd = bus_load(6, 1000.0, 1e6, fd=True, data_bitrate=5e6)
    assert fd.load < bus_load(6, 1000.0, 1e6).load / 2
    assert fd.data_bitrate == 5e6


def test_frame_log_load_matches_the_model():
    s = CanServoSystem(6)
    try:
        s.bring_up()
        busy0 = s.log.bus_busy_s
        start = len(s.log)
        for n in range(1, 201):  # 0.2 s: two heartbeat rounds
            s.cycle(n, [0.0] * 6)
        frames = s.frame_log()[start:]
        busy = s.log.bus_busy_s - busy0
    finally:
        s.close()
    sync = sum(1 for r in frames if r.id == 0x80)
    hb = sum(1 for r in frames if 0x700 < r.id <= 0x77F)
    assert sync == 200 and hb == 2 * 7 + 1  # heartbeats at 0, 0.1, 0.2 s for master
    model = bus_load(6, 1000.0, 1e6)
    assert busy == pytest.approx(200 * model.cycle_bus_time_s + hb * 65e-6, rel=1e-9)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"axes": 0, "rate_hz": 1000}, "axes"),
        ({"axes": 6, "rate_hz": 0}, "rate"),
        ({"axes": 6, "rate_hz": math.inf}, "rate"),
        ({"axes": 6, "rate_hz": 100, "bitrate": -1}, "bit rate"),
        ({"axes": 6, "rate_hz": 100, "fd": True, "data_bitrate": 1e5}, "data bit rate"),
    ],
)
def test_bad_inputs_name_the_value(kwargs, match):
    with pytest.raises(CanConfigError, match=match):
        bus_load(**kwargs)
    with pytest.raises(CanConfigError, match="0..8"):
        classic_frame_bits(9)


# ---------------------------------------------------------------- the wire in virtual time
def _msg(cob, nbytes, extended=False, data=None):
    import can

    return can.Message(
        arbitration_id=cob,
        data=data if data is not None else bytes(nbytes),
        is_extended_id=extended,
    )


def _run_wire(wire, frames, limit=1.0):
    """Queue (node, ready [s], message) and run; [(id, start, end)] in delivery order."""
    got = []
    for node, ready, msg in frames:
        wire.queue(node, ready, msg, lambda s, e, m, tag: got.append((m.arbitration_id, s, e)))
    wire.run_until(limit)
    return got


@pytest.mark.parametrize(
    "bitrate, fd, data_bitrate",
    [(1e6, False, None), (5e5, False, None), (1e6, True, 5e6), (5e5, True, 2e6), (1e6, True, 8e6)],
)
def test_wire_occupancy_is_the_bus_model_bit_time(bitrate, fd, data_bitrate):
    from hil_mock.wire import BusWire

    sizes = FD_DLC_SIZES_ALL if fd else range(9)
    for nbytes in sizes:
        for extended in (False, True):
            wire = BusWire(bitrate, fd=fd, data_bitrate=data_bitrate)
            ((_, start, end),) = _run_wire(wire, [(1, 0.0, _msg(0x123, nbytes, extended))])
            if fd:
                nominal, data = fd_frame_bits(nbytes, extended)
                want = nominal / bitrate + data / data_bitrate
            else:
                want = classic_frame_bits(nbytes, extended) / bitrate
            assert start == 0.0 and end == want  # bits / bit rate, exactly the model's
            assert wire.stats().busy_s == want


FD_DLC_SIZES_ALL = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)


def test_wire_time_bounds_the_bit_level_frame():
    # the bit-level construction (CRC-15, stuffing bit by bit) of each frame the wire sends
    # takes at most its occupancy, and the stuffing-friendly worst frame comes within 8 bits
    from hil_mock.wire import BusWire

    rng = random.Random(13)
    ring = [0x78, 0x3C, 0x1E, 0x0F, 0x87, 0xC3, 0xE1, 0xF0]
    for _ in range(300):
        n = rng.randint(0, 8)
        data = bytes(rng.choice((0x00, 0xFF, rng.randrange(256))) for _ in range(n))
        cob = rng.randrange(0x800)
        ((_, start, end),) = _run_wire(BusWire(1e6), [(1, 0.0, _msg(cob, n, data=data))])
        assert real_frame_bits(cob, data) <= round((end - start) * 1e6)
    patterns = [bytes(ring[k:] + ring[:k]) for k in (0, 4, 7)]
    worst = max(real_frame_bits(i, p) for i in range(0x800) for p in patterns)
    ((_, start, end),) = _run_wire(BusWire(1e6), [(1, 0.0, _msg(0x7FF, 8))])
    assert 0 <= round((end - start) * 1e6) - worst <= 8


def test_frames_released_at_once_end_at_cumulative_bit_times_in_id_order():
    # N frames of N nodes ready at t = 0: arbitration sends them by identifier, back to
    # back, so frame k ends at the sum of the bit times of the frames with lower ids
    from hil_mock.wire import BusWire

    rng = random.Random(7)
    for bitrate in (1e6, 125e3):
        ids = rng.sample(range(0x800), 40)
        sizes = [rng.randint(0, 8) for _ in ids]
        got = _run_wire(
            BusWire(bitrate),
            [(k, 0.0, _msg(c, s)) for k, (c, s) in enumerate(zip(ids, sizes, strict=True))],
        )
        order = sorted(range(len(ids)), key=lambda k: ids[k])
        assert [g[0] for g in got] == [ids[k] for k in order]
        bits = np.cumsum([classic_frame_bits(sizes[k]) for k in order])
        np.testing.assert_allclose([g[2] * bitrate for g in got], bits, rtol=0, atol=1e-6)
        np.testing.assert_allclose(
            [g[1] * bitrate for g in got], np.concatenate([[0], bits[:-1]]), rtol=0, atol=1e-6
        )


def test_arbitration_is_non_preemptive_and_per_node_fifo():
    from hil_mock.wire import BusWire

    w = BusWire(1e6)
    got = _run_wire(
        w,
        [
            (1, 0.0, _msg(0x300, 8)),  # on the wire 0 .. 135 us
            (2, 10e-6, _msg(0x280, 8)),  # ready during it, waits
            (3, 100e-6, _msg(0x100, 8)),  # ready later, lower id: wins at 135 us
            (4, 0.0, _msg(0x700, 0)),  # lost arbitration at 0, goes last
        ],
    )
    assert [g[0] for g in got] == [0x300, 0x100, 0x280, 0x700]
    ends = [round(g[2] * 1e6, 6) for g in got]
    assert ends == [135, 270, 405, 460]
    st = w.stats()
    # queueing delays: 0, 35, 260, 405 us
    assert st.max_queue_delay_s == pytest.approx(405e-6, abs=1e-12)
    assert st.total_queue_delay_s == pytest.approx((35 + 260 + 405) * 1e-6, abs=1e-12)
    # one node's frames keep their order whatever their ids (a FIFO send queue)
    got = _run_wire(
        BusWire(1e6), [(1, 0.0, _msg(0x300, 8)), (1, 0.0, _msg(0x100, 8)), (2, 0.0, _msg(0x200, 8))]
    )
    assert [g[0] for g in got] == [0x200, 0x300, 0x100]


def test_arbitration_key_standard_before_extended_on_the_same_base():
    from hil_mock.wire import BusWire, arbitration_key

    assert arbitration_key(0x100) < arbitration_key(0x100 << 18, extended=True)
    assert arbitration_key((0x0FF << 18) | 0x3FFFF, extended=True) < arbitration_key(0x100)
    assert arbitration_key(0x100) < arbitration_key(0x100, remote=True)
    got = _run_wire(
        BusWire(1e6), [(1, 0.0, _msg(0x100 << 18, 0, extended=True)), (2, 0.0, _msg(0x100, 0))]
    )
    assert [g[0] for g in got] == [0x100, 0x100 << 18]


def test_run_until_leaves_a_frame_on_the_wire_until_it_ends():
    from hil_mock.wire import BusWire

    w, got = BusWire(1e6), []

    def note(s, e, m, tag):
        got.append((m.arbitration_id, round(s * 1e6, 6), round(e * 1e6, 6)))

    w.queue(1, 0.0, _msg(0x300, 8), note)
    w.run_until(100e-6)  # on the wire until 135 us
    assert got == [] and w.pending() == 1
    w.queue(2, 100e-6, _msg(0x080, 1), note)  # a SYNC queued meanwhile does not preempt
    w.run_until(1.0)
    assert got == [(0x300, 0, 135), (0x080, 135, 200)] and w.pending() == 0


def test_a_full_send_queue_refuses_the_frame():
    from hil_mock.wire import BusWire

    w, got = BusWire(1e6, tx_queue_frames=3), []
    accepted = [
        w.queue(1, 0.0, _msg(0x200 + k, 8), lambda s, e, m, tag: got.append(m.arbitration_id))
        for k in range(5)
    ]
    assert accepted == [True, True, True, False, False]
    w.run_until(1.0)
    assert got == [0x200, 0x201, 0x202] and w.stats().tx_overflow == 2
    with pytest.raises(CanConfigError, match="tx_queue_frames"):
        BusWire(1e6, tx_queue_frames=0)
