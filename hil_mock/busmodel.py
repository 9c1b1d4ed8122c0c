"""A bit-level model of the CAN bus the virtual bus lacks: frame lengths, bus load, fit rate.

Classic CAN frame length with worst-case bit stuffing (Davis, Burns, Bril, Lukkien,
"Controller Area Network (CAN) schedulability analysis: refuted, revisited and revised",
Real-Time Systems 35, 2007, eq. 3), for s data bytes:

    bits = g + 8 s + 13 + floor((g + 8 s - 1) / 4),   g = 34 (11-bit id) or 54 (29-bit id)

g + 8 s bits (SOF to CRC) are subject to stuffing; 13 bits are CRC delimiter, ACK, EOF and
the 3-bit intermission.

CAN FD (ISO 11898-1:2015 frame layout), worst case: the arbitration phase at the nominal
bit rate holds SOF, id, RRS, IDE, FDF, res, BRS (17 bits, 36 with a 29-bit id), its
dynamic stuff bits, and after the data phase the ACK slot and delimiter, EOF and the
intermission (12 bits). The data phase at the data bit rate holds ESI, DLC, the data
bytes and their dynamic stuff bits, the stuff count (4 bits), the CRC (17 bits up to 16
data bytes, 21 above) with fixed stuff bits (one before the stuff count and one after
every 4 bits of stuff count and CRC), and the CRC delimiter.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from hil_mock.errors import BusLoadError, CanConfigError
from hil_mock.od import ACCELERATION_OFFSET, FEEDFORWARD_RPDO, MASTER_RPDO_MAPPING, TPDO_MAPPING
from zts_fmu.checks import finite_positive

__all__ = [
    "WARN_LOAD",
    "FD_DLC_SIZES",
    "fd_payload_size",
    "classic_frame_bits",
    "fd_frame_bits",
    "frame_time",
    "csp_cycle_frames",
    "BusLoad",
    "bus_load",
]

WARN_LOAD = 0.70  # above this a CAN bus is considered too loaded for bounded latency
FD_DLC_SIZES = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)


def _check_payload(nbytes: int, limit: int) -> None:
    if not isinstance(nbytes, int) or not 0 <= nbytes <= limit:
        raise CanConfigError(f"CAN payload must be 0..{limit} bytes, got {nbytes!r}")


def fd_payload_size(nbytes: int) -> int:
    """The CAN FD payload a frame carrying ``nbytes`` really sends (DLC rounds up)."""
    _check_payload(nbytes, 64)
    return next(s for s in FD_DLC_SIZES if s >= nbytes)


def classic_frame_bits(nbytes: int, extended: bool = False) -> int:
    """Worst-case bits of a classic CAN data frame with ``nbytes`` (0..8) data bytes.

    >>> classic_frame_bits(8), classic_frame_bits(0)
    (135, 55)
    """
    _check_payload(nbytes, 8)
    g = 54 if extended else 34
    return g + 8 * nbytes + 13 + (g + 8 * nbytes - 1) // 4


def fd_frame_bits(nbytes: int, extended: bool = False) -> tuple[int, int]:
    """Worst-case (nominal-rate bits, data-rate bits) of a CAN FD frame with BRS.

    Parameters
    ----------
    nbytes : int in 0..64, data bytes (rounded up to a valid FD length)
    extended : bool, 29-bit identifier

    Returns
    -------
    (int, int): bits in the arbitration phase and in the data phase
    """
    s = fd_payload_size(nbytes)
    arb = 36 if extended else 17
    dynamic = arb + 5 + 8 * s  # SOF .. last data bit: dynamically stuffed
    stuff_total = (dynamic - 1) // 4
    stuff_arb = (arb - 1) // 4
    crc = 17 if s <= 16 else 21
    fixed_stuff = 1 + (4 + crc) // 4  # one before the stuff count, one per 4 bits after: 6 / 7
    nominal = arb + stuff_arb + 12
    data = 5 + 8 * s + (stuff_total - stuff_arb) + 4 + crc + fixed_stuff + 1
    return nominal, data


def frame_time(
    nbytes: int,
    bitrate: float,
    *,
    fd: bool = False,
    data_bitrate: float | None = None,
    extended: bool = False,
) -> float:
    """Worst-case time one frame occupies the bus [s].

    Parameters
    ----------
    nbytes : int, data bytes (0..8 classic, 0..64 FD)
    bitrate : float > 0, nominal (arbitration) bit rate [bit/s]
    fd : bool, CAN FD with bit-rate switch
    data_bitrate : float >= bitrate, FD data-phase bit rate [bit/s] (default: bitrate)
    extended : bool, 29-bit identifier
    """
    finite_positive(bitrate, "bit rate", CanConfigError, "bit/s")
    if not fd:
        return classic_frame_bits(nbytes, extended) / bitrate
    dbr = bitrate if data_bitrate is None else data_bitrate
    if not dbr >= bitrate:
        raise CanConfigError(
            f"CAN FD data bit rate must be >= the nominal {bitrate:g} bit/s, got {dbr!r}"
        )
    nominal, data = fd_frame_bits(nbytes, extended)
    return nominal / bitrate + data / dbr


def csp_cycle_frames(axes: int, feedforward: bool = False, acceleration: bool = False) -> list[int]:
    """Payload sizes [bytes] of the frames one CSP cycle puts on the bus for ``axes`` drives.

    Per axis the RPDOs (controlword + target + target SYNC counter) and the TPDOs
    (statusword + position, velocity + following error) of the mapping our master writes
    (``hil_mock.od``), plus one SYNC (1-byte counter);
    with ``feedforward`` one more RPDO per axis (velocity offset, 4 bytes; 8 bytes with
    the acceleration offset too).
    """
    if not isinstance(axes, int) or not 1 <= axes <= 126:
        raise CanConfigError(f"axes must be an integer in 1..126, got {axes!r}")
    pdos = MASTER_RPDO_MAPPING + TPDO_MAPPING
    if feedforward or acceleration:
        number, base, entries = FEEDFORWARD_RPDO
        pdos = pdos + [(number, base, entries + ([ACCELERATION_OFFSET] if acceleration else []))]
    per_axis = [sum(b for _, _, b in e) // 8 for _, _, e in pdos]
    return per_axis * axes + [1]  # SYNC with its 1-byte counter


@dataclass(frozen=True)
class BusLoad:
    """Modelled load of a CSP cycle.

    Attributes
    ----------
    axes, rate_hz [Hz], bitrate [bit/s], fd, data_bitrate [bit/s]
    frames_per_cycle : int
    cycle_bus_time_s : float, worst-case bus time of one cycle's frames [s]
    background_load : float, heartbeat load independent of the cycle (fraction)
    load : float, fraction of the bus used (1.0 = 100 %)
    max_rate_hz : float, the highest cycle rate that stays at 100 %
    max_rate_warn_hz : float, the highest cycle rate that stays at the 70 % warning level
    warning : str or None, set above 70 %
    """

    axes: int
    rate_hz: float
    bitrate: float
    fd: bool
    data_bitrate: float
    frames_per_cycle: int
    cycle_bus_time_s: float
    background_load: float
    load: float
    max_rate_hz: float
    max_rate_warn_hz: float
    warning: str | None

    def to_dict(self) -> dict:
        """The fields as a JSON-ready dict (load as a fraction and in per cent)."""
        d = asdict(self)
        d["load_percent"] = round(100.0 * self.load, 2)
        return d


def bus_load(
    axes: int,
    rate_hz: float,
    bitrate: float = 1_000_000,
    *,
    fd: bool = False,
    data_bitrate: float | None = None,
    heartbeat_ms: float = 100.0,
    error_above_100: bool = False,
    feedforward: bool = False,
    acceleration_feedforward: bool = False,
) -> BusLoad:
    """Bus load of ``axes`` CiA 402 drives in CSP at ``rate_hz`` on a bus of ``bitrate``.

    Parameters
    ----------
    axes : int in 1..126
    rate_hz : float > 0, SYNC rate [Hz]
    bitrate : float > 0, nominal bit rate [bit/s]
    fd : bool, CAN FD with bit-rate switch (same PDO mapping, faster data phase)
    data_bitrate : float, FD data-phase bit rate [bit/s] (default 5 Mbit/s with fd)
    heartbeat_ms : float > 0, heartbeat period of every drive and the master [ms]
    error_above_100 : bool, raise BusLoadError instead of warning above 100 %
    feedforward : bool, one more RPDO per axis carrying the velocity offset 0x60B1
    acceleration_feedforward : bool, that RPDO also carries the acceleration offset 0x2001

    Returns
    -------
    BusLoad

    Raises
    ------
    CanConfigError
        For a bad axis count, rate or bit rate.
    BusLoadError
        If ``error_above_100`` and the load exceeds 100 %.
    """
    finite_positive(rate_hz, "cycle rate", CanConfigError, "Hz")
    finite_positive(heartbeat_ms, "heartbeat period", CanConfigError, "ms")
    if fd and data_bitrate is None:
        data_bitrate = max(5_000_000.0, float(bitrate))
    frames = csp_cycle_frames(axes, feedforward, acceleration_feedforward)
    cycle_time = sum(frame_time(b, bitrate, fd=fd, data_bitrate=data_bitrate) for b in frames)
    beat = frame_time(1, bitrate, fd=fd, data_bitrate=data_bitrate)
    background = (axes + 1) * beat / (heartbeat_ms * 1e-3)
    load = cycle_time * rate_hz + background
    max_rate = max(0.0, (1.0 - background) / cycle_time)
    max_rate_warn = max(0.0, (WARN_LOAD - background) / cycle_time)
    warning = None
    kind = "CAN FD" if fd else "classic CAN"
    if load > WARN_LOAD:
        warning = (
            f"bus load {100 * load:.1f} % for {axes} axes at {rate_hz:g} Hz on {kind} at "
            f"{bitrate / 1e6:g} Mbit/s is above {100 * WARN_LOAD:.0f} %: at most "
            f"{max_rate:.0f} Hz fits at 100 %, {max_rate_warn:.0f} Hz at {100 * WARN_LOAD:.0f} %"
        )
        if load > 1.0 and error_above_100:
            raise BusLoadError(warning)
    return BusLoad(
        axes=axes,
        rate_hz=float(rate_hz),
        bitrate=float(bitrate),
        fd=fd,
        data_bitrate=float(bitrate if data_bitrate is None or not fd else data_bitrate),
        frames_per_cycle=len(frames),
        cycle_bus_time_s=cycle_time,
        background_load=background,
        load=load,
        max_rate_hz=max_rate,
        max_rate_warn_hz=max_rate_warn,
        warning=warning,
    )
