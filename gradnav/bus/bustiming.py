"""Bus time of CAN and CAN FD frames: bits on the wire, frame times, bus load.

Kept apart from the codec: this module knows frame formats (ISO 11898-1), not the DBC.
The load of a frame profile comes from the lengths and flags its DBC messages have.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from typing import TYPE_CHECKING, Literal, Protocol

if TYPE_CHECKING:
    import can

__all__ = [
    "BITRATE",
    "DATA_BITRATE",
    "FD_LENGTHS",
    "bus_load",
    "frame_bits",
    "frame_time",
    "frames_per_second",
    "message_time",
    "sample_frame_times",
]

#: Default bit rates, bit/s: classic CAN (and the FD arbitration phase), FD data phase.
BITRATE = 1_000_000
DATA_BITRATE = 5_000_000

#: Valid CAN FD payload lengths (ISO 11898-1:2015), bytes.
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)

Stuffing = Literal["worst", "none"]


class FrameFormat(Protocol):
    """What bus time needs of a frame: a DBC message's length and flags."""

    length: int
    fd: bool
    brs: bool
    extended: bool


class SamplePeriod(Protocol):
    """What bus time needs of a frame profile (:class:`gradnav.bus.profiles.FrameProfile`)."""

    bitrate: int
    data_bitrate: int

    @property
    def layouts(self) -> Sequence[FrameFormat]: ...

    @property
    def frames_per_sample(self) -> int: ...


def frame_bits(length: int, *, fd: bool, extended: bool = False, brs: bool = True,
               stuffing: Stuffing = "worst") -> tuple[int, int]:
    """Bits of one data frame on the wire, interframe space included.

    Parameters
    ----------
    length : int
        Payload bytes (a valid CAN FD length if ``fd``).
    fd : bool
        CAN FD frame format.
    extended : bool
        29-bit identifier.
    brs : bool
        FD bit-rate switch: the data phase runs at the data bit rate.
    stuffing : {"worst", "none"}
        ``"worst"``: the worst-case number of dynamic stuff bits, one per 4 bits after
        the first of the stuffed region (Davis et al. 2007, classic:
        ``floor((g + 8n - 1) / 4)``); FD adds its fixed stuff bits and stuff-count
        field in either case. ``"none"``: no dynamic stuff bits (a lower bound).

    Returns
    -------
    nominal_bits, data_bits : int
        Bits at the nominal (arbitration) bit rate and at the data bit rate.
        Classic frames and FD frames without BRS have ``data_bits == 0``.
    """
    if length < 0 or length > (64 if fd else 8) or (fd and length not in FD_LENGTHS):
        kind = "FD" if fd else "classic"
        raise ValueError(f"length: {length} bytes is not a valid {kind} length")
    worst = stuffing == "worst"
    tail = 1 + 1 + 7 + 3  # ACK slot, ACK delimiter, EOF, interframe space
    if not fd:
        # SOF, ID, RTR/SRR(+IDE, ID ext, RTR), IDE/r1, r0, DLC, data, CRC15: stuffed region
        g = 34 if not extended else 54
        stuffed = g + 8 * length
        stuff = (stuffed - 1) // 4 if worst else 0
        return stuffed + stuff + 1 + tail, 0  # + CRC delimiter
    # Arbitration phase: SOF, ID 11 (or 11+SRR+IDE+18), RRS, IDE, FDF, res, BRS.
    arb = 1 + 11 + 1 + 1 + 1 + 1 + 1 + (20 if extended else 0)
    dat = 1 + 4 + 8 * length  # ESI, DLC, data
    dyn = (arb + dat - 1) // 4 if worst else 0
    arb_stuff = (arb - 1) // 4 if worst else 0
    crc = 17 if length <= 16 else 21
    crc_field = 4 + crc  # stuff count (3 bits Gray + parity), CRC
    fixed = math.ceil(crc_field / 4)  # a fixed stuff bit before every 4 bits
    data_phase = dat + (dyn - arb_stuff) + crc_field + fixed + 1  # + CRC delimiter
    nominal = arb + arb_stuff + tail
    if brs:
        return nominal, data_phase
    return nominal + data_phase, 0


def frame_time(length: int, *, fd: bool, bitrate: float = BITRATE,
               data_bitrate: float | None = DATA_BITRATE, extended: bool = False,
               brs: bool = True, stuffing: Stuffing = "worst") -> float:
    """Time one frame occupies the bus, s (see :func:`frame_bits`).

    ``data_bitrate=None`` models a bus without bit-rate switch.
    """
    if bitrate <= 0 or (data_bitrate is not None and data_bitrate <= 0):
        raise ValueError("bitrate, data_bitrate: must be positive")
    use_brs = fd and brs and data_bitrate is not None
    nom, dat = frame_bits(length, fd=fd, extended=extended, brs=use_brs, stuffing=stuffing)
    return nom / bitrate + (dat / data_bitrate if dat else 0.0)


def sample_frame_times(profile: SamplePeriod, bitrate: float | None = None,
                       data_bitrate: float | None = None,
                       stuffing: Stuffing = "worst") -> list[float]:
    """Bus time of each frame of one sample period of a profile, SYNC first, s.

    Parameters
    ----------
    profile : SamplePeriod
        A frame profile: lengths, FD and bit-rate-switch flags and ID formats come
        from its DBC messages.
    bitrate, data_bitrate : float, optional
        Bit rates, bit/s; the profile's defaults if omitted.
    stuffing : {"worst", "none"}
        See :func:`frame_bits`.

    Returns
    -------
    list of float
        ``profile.frames_per_sample`` frame times, s.
    """
    bitrate = profile.bitrate if bitrate is None else bitrate
    data_bitrate = profile.data_bitrate if data_bitrate is None else data_bitrate
    return [frame_time(lay.length, fd=lay.fd, bitrate=bitrate,
                       data_bitrate=data_bitrate if lay.brs else None,
                       extended=lay.extended, stuffing=stuffing)
            for lay in profile.layouts]


def frames_per_second(sample_rate_hz: float, profile: SamplePeriod) -> float:
    """Frames per second of a profile at a sample rate, SYNC included."""
    return sample_rate_hz * profile.frames_per_sample


def bus_load(sample_rate_hz: float, profile: SamplePeriod, bitrate: float | None = None,
             data_bitrate: float | None = None, stuffing: Stuffing = "worst") -> float:
    """Fraction of the bus time a profile uses.

    Parameters
    ----------
    sample_rate_hz : float
        Samples per second (1/h).
    profile : SamplePeriod
        A frame profile: the frames of one sample (data phase at ``data_bitrate``
        where the DBC sets BRS).
    bitrate, data_bitrate : float, optional
        Nominal (arbitration) and FD data-phase bit rates, bit/s; the profile's
        defaults (1 and 5 Mbit/s for the built-ins) if omitted.
    stuffing : {"worst", "none"}
        See :func:`frame_bits`.

    Returns
    -------
    float
        Bus load, 0..1 (above 1: the bus cannot carry it).
    """
    return sample_rate_hz * sum(sample_frame_times(profile, bitrate, data_bitrate, stuffing))


def message_time(msg: can.Message, bitrate: float = BITRATE,
                 data_bitrate: float | None = DATA_BITRATE) -> float:
    """Worst-case bus time of any received frame, s (0 for malformed lengths)."""
    n = len(msg.data) if msg.data is not None else 0
    return _message_time(n, bool(msg.is_fd), bool(msg.bitrate_switch),
                         bool(msg.is_extended_id), bitrate, data_bitrate)


@lru_cache(maxsize=1024)
def _message_time(n: int, fd: bool, brs: bool, extended: bool, bitrate: float,
                  data_bitrate: float | None) -> float:
    if n > (64 if fd else 8) or (fd and n not in FD_LENGTHS):
        return 0.0
    return frame_time(n, fd=fd, bitrate=bitrate, data_bitrate=data_bitrate if brs else None,
                      extended=extended)
