"""AUTOSAR E2E protection of the gradnav frames: the CRCs and the counter check.

Kept apart from the codec (:mod:`gradnav.bus.frames`), as cantools keeps
``cantools.autosar.end_to_end`` apart from its DBC codec: nothing here knows a DBC.

Profile 01 (classic frames)
    CRC-8 with the SAE J1850 polynomial 0x1D, P01's start and final-XOR value 0x00,
    Data ID mode BOTH: the low byte, then the high byte of the 16-bit Data ID enter the
    CRC before the data bytes (the CRC byte itself skipped). 4-bit counter, 15 invalid.
Profile 05 (CAN FD frames)
    CRC-16/CCITT-FALSE (polynomial 0x1021, start 0xFFFF, no final XOR) over the data
    without its two CRC bytes, then the Data ID low and high byte; the CRC is stored
    little-endian. 8-bit counter.

Freshness (reading frames)
    The counter is the sample index k modulo M (15, 256): a reading re-sent a multiple
    of M samples later would pass both checks. So the CRC of a *reading* frame also
    covers the sample's freshness value ``F = k div M`` as an implicit header, known
    to both sides and sent by neither (:func:`freshness`): P01 adds the byte
    ``F mod 2^8`` after the two Data ID bytes, P05 the bytes ``F mod 2^16`` (low,
    high) after the Data ID. Two
    freshness values that differ (mod 2^8, 2^16) differ in one (P01) or two adjacent
    (P05) bytes of the CRC's input, a burst the CRC-8 (CRC-16) always detects: a frame
    of sample k placed in sample k + jM fails its CRC for every 0 < j < 256 (P01:
    re-sent up to 3839 samples later) and 0 < j < 65536 (P05). SYNC frames carry k
    in full and keep the plain profile CRC.
"""

from __future__ import annotations

import binascii
import enum
from collections.abc import Callable
from typing import Literal

__all__ = [
    "CRC_BYTES",
    "E2EChecker",
    "E2EProfile",
    "E2EStatus",
    "body_crc_function",
    "crc8",
    "crc16",
    "crc_function",
    "crc_signal_error",
    "e2e_p01_crc",
    "e2e_p05_crc",
    "freshness",
    "profile_error",
    "profile_for",
    "read_crc",
    "write_crc",
]

E2EProfile = Literal["P01", "P05"]


def _table8(poly: int) -> bytes:
    out = bytearray(256)
    for byte in range(256):
        reg = byte
        for _ in range(8):
            reg = ((reg << 1) ^ poly) & 0xFF if reg & 0x80 else (reg << 1) & 0xFF
        out[byte] = reg
    return bytes(out)


#: CRC-8 table of the SAE J1850 polynomial 0x1D, MSB first.
_T8 = _table8(0x1D)


def crc8(data: bytes | bytearray, init: int = 0xFF, xorout: int = 0xFF) -> int:
    """CRC-8 with the SAE J1850 polynomial 0x1D, MSB first (not reflected).

    Parameters
    ----------
    data : bytes
        Message bytes.
    init, xorout : int
        Start value and final XOR. The defaults (0xFF, 0xFF) are CRC-8/SAE-J1850
        (check value 0x4B for ``b"123456789"``); E2E Profile 01 uses 0x00, 0x00.

    Returns
    -------
    int
        The CRC, 0..255.
    """
    reg, table = init, _T8
    for byte in data:
        reg = table[reg ^ byte]
    return reg ^ xorout


def crc16(data: bytes | bytearray, init: int = 0xFFFF, xorout: int = 0x0000) -> int:
    """CRC-16 with polynomial 0x1021, MSB first: CRC-16/CCITT-FALSE by default.

    Parameters
    ----------
    data : bytes
        Message bytes.
    init, xorout : int
        Start value and final XOR (0xFFFF, 0x0000: check value 0x29B1 for
        ``b"123456789"``, AUTOSAR's ``Crc_CalculateCRC16`` and E2E Profile 05).

    Returns
    -------
    int
        The CRC, 0..65535.
    """
    # binascii.crc_hqx is this CRC (poly 0x1021, MSB first, no final XOR) in C.
    return binascii.crc_hqx(data, init) ^ xorout


def e2e_p01_crc(data: bytes | bytearray, data_id: int, crc_byte: int = 0,
                fresh: int | None = None) -> int:
    """E2E Profile 01 CRC of a frame, Data ID mode BOTH.

    Parameters
    ----------
    data : bytes
        The whole payload; the byte at ``crc_byte`` is skipped.
    data_id : int
        16-bit Data ID; its low byte, then its high byte, precede the data.
    crc_byte : int
        Offset of the CRC byte.
    fresh : int, optional
        Freshness value F of a reading frame (:func:`freshness`); None: a SYNC's CRC.

    Returns
    -------
    int
        CRC-8 (poly 0x1D, start 0x00, final XOR 0x00), 0..255.
    """
    if fresh is None:
        return crc_function("P01", data_id, crc_byte)(data)
    return crc_function("P01", data_id, crc_byte, fresh=True)(data, fresh)


def e2e_p05_crc(data: bytes | bytearray, data_id: int, crc_byte: int = 0,
                fresh: int | None = None) -> int:
    """E2E Profile 05 CRC of a frame.

    Parameters
    ----------
    data : bytes
        The whole payload; the two CRC bytes at ``crc_byte`` are skipped.
    data_id : int
        16-bit Data ID; its low byte, then its high byte, follow the data.
    crc_byte : int
        Offset of the (little-endian) CRC.
    fresh : int, optional
        Freshness value F of a reading frame (:func:`freshness`); None: a SYNC's CRC.

    Returns
    -------
    int
        CRC-16/CCITT-FALSE, 0..65535.
    """
    if fresh is None:
        return crc_function("P05", data_id, crc_byte)(data)
    return crc_function("P05", data_id, crc_byte, fresh=True)(data, fresh)


#: Bytes of the CRC in a payload, per E2E profile.
CRC_BYTES = {"P01": 1, "P05": 2}


# -- the profiles' rules for a frame (a DBC's messages are checked against them) ------

def profile_for(fd: bool) -> E2EProfile:
    """The E2E profile a frame of this format uses: P05 for CAN FD, P01 for classic."""
    return "P05" if fd else "P01"


def profile_error(profile: object, fd: bool) -> str | None:
    """What is wrong with protecting a classic (``fd`` False) or FD frame by ``profile``."""
    if profile not in CRC_BYTES:
        return f"E2E_Profile must be P01 or P05, not {profile!r}"
    if profile != profile_for(fd):
        return (f"classic frames use E2E P01 and FD frames P05, not {profile!r} on a "
                f"{'CAN FD' if fd else 'classic'} frame")
    return None


def crc_signal_error(profile: E2EProfile, length: int, start: int,
                     little_endian: bool) -> str | None:
    """What is wrong with a ``CRC`` signal for ``profile`` (bits, start bit), or None.

    The CRC is a whole number of bytes, 8 bits for P01 and 16 for P05, stored
    little-endian (:func:`read_crc`).
    """
    width = 8 * CRC_BYTES[profile]
    if length != width or start % 8 or not little_endian:
        return f"CRC must be a byte-aligned little-endian {width}-bit signal"
    return None


def read_crc(data: bytes | bytearray, crc_byte: int, profile: E2EProfile) -> int:
    """The CRC stored in a payload at byte ``crc_byte`` (little-endian)."""
    if profile == "P01":
        return data[crc_byte]
    return data[crc_byte] | data[crc_byte + 1] << 8


def write_crc(data: bytearray, crc: int, crc_byte: int, profile: E2EProfile) -> None:
    """Store ``crc`` in a payload at byte ``crc_byte`` (little-endian), in place."""
    data[crc_byte] = crc & 0xFF
    if profile == "P05":
        data[crc_byte + 1] = crc >> 8


def freshness(index: int, modulus: int) -> int:
    """Freshness value ``F = k div M`` of sample ``index``: what its counter does not say.

    Parameters
    ----------
    index : int
        Sample index k >= 0.
    modulus : int
        Counter range M.

    Returns
    -------
    int
        F; the CRC of a reading frame covers ``F mod 2^(8 CRC_BYTES)``.
    """
    return index // modulus


def body_crc_function(profile: E2EProfile, data_id: int,
                      fresh: bool = False) -> Callable[..., int]:
    """The E2E CRC of one message as a function of its payload without the CRC bytes.

    The Data ID is fixed per message, so it is folded in once: P01's Data ID prefix
    becomes the CRC start value, P05's suffix two constant bytes.

    Parameters
    ----------
    profile : {"P01", "P05"}
        AUTOSAR E2E profile.
    data_id : int
        16-bit Data ID.
    fresh : bool
        A reading message's CRC: it also covers the freshness value (module docstring),
        the function's second argument.

    Returns
    -------
    callable(bytes) -> int, or callable(bytes, int) -> int if ``fresh``
        The CRC of the payload's other bytes, in order (and of freshness value F).
    """
    if not 0 <= data_id <= 0xFFFF:
        raise ValueError(f"data_id: must be in 0..65535, got {data_id}")
    lo, hi = data_id & 0xFF, data_id >> 8
    if profile == "P01":
        table = _T8
        start = table[table[lo] ^ hi]  # init 0: the two Data ID bytes, folded once
        if fresh:
            starts = [table[start ^ f] for f in range(256)]  # then the freshness byte

            def p01f(body: bytes | bytearray, f: int) -> int:
                reg = starts[f & 0xFF]
                for byte in body:
                    reg = table[reg ^ byte]
                return reg

            return p01f

        def p01(body: bytes | bytearray) -> int:
            reg = start
            for byte in body:
                reg = table[reg ^ byte]
            return reg

        return p01
    if profile == "P05":
        tail, hqx = bytes((lo, hi)), binascii.crc_hqx
        if fresh:
            def p05f(body: bytes | bytearray, f: int) -> int:
                return hqx((f & 0xFFFF).to_bytes(2, "little"), hqx(tail, hqx(body, 0xFFFF)))

            return p05f

        def p05(body: bytes | bytearray) -> int:
            return hqx(tail, hqx(body, 0xFFFF))

        return p05
    raise ValueError(f"E2E profile: must be P01 or P05, not {profile!r}")


def crc_function(profile: E2EProfile, data_id: int, crc_byte: int = 0,
                 fresh: bool = False) -> Callable[..., int]:
    """The E2E CRC of one message as a function of its whole payload.

    Parameters
    ----------
    profile : {"P01", "P05"}
        AUTOSAR E2E profile.
    data_id : int
        16-bit Data ID.
    crc_byte : int
        Offset of the CRC in the payload; its bytes are skipped.
    fresh : bool
        Also cover a freshness value, the second argument (reading messages).

    Returns
    -------
    callable(bytes) -> int, or callable(bytes, int) -> int if ``fresh``
        The CRC of a payload (:func:`body_crc_function` of its other bytes).
    """
    body = body_crc_function(profile, data_id, fresh)
    after = crc_byte + CRC_BYTES[profile]
    if fresh:
        if crc_byte == 0:
            return lambda data, f: body(data[after:], f)
        return lambda data, f: body(data[:crc_byte] + data[after:], f)
    if crc_byte == 0:
        return lambda data: body(data[after:])
    return lambda data: body(data[:crc_byte] + data[after:])


class E2EStatus(enum.Enum):
    """Per-frame check result, named after AUTOSAR's ``E2E_PxxCheckStatusType``."""

    INITIAL = "initial"  # first valid frame of this Data ID
    OK = "ok"  # counter advanced by 1
    OK_SOME_LOST = "ok_some_lost"  # advanced by 2..MaxDeltaCounter: frames lost
    REPEATED = "repeated"  # same counter again
    WRONG_SEQUENCE = "wrong_sequence"  # jumped by more than MaxDeltaCounter, or backwards
    WRONG_CRC = "wrong_crc"


class E2EChecker:
    """Counter check of one Data ID, as AUTOSAR's E2E_P01Check / E2E_P05Check.

    Parameters
    ----------
    modulus : int
        Counter range M (15 for P01, 256 for P05).
    max_delta : int
        ``MaxDeltaCounter``: largest counter step still reported as (some-lost) OK.

    Notes
    -----
    Unlike AUTOSAR's state machine there is no SYNC phase (SyncCounterInit = 0): after
    a forward jump the checker follows the new counter at once. A step that is
    backwards by less than M/2 (a reordered old frame) is WRONG_SEQUENCE and does not
    move the reference counter.

    The counter alone cannot tell a jump of more than M/2 forward from a step
    backwards, nor a jump of a multiple of M from a repeat. A receiver that knows the
    sample index of a frame (from its SYNC) should set the reference with
    :meth:`resync` after each frame, so that a long outage costs one WRONG_SEQUENCE
    (or, where the counter aliases, one OK or REPEATED) instead of a stale reference.
    """

    __slots__ = ("last", "lost", "max_delta", "modulus")

    def __init__(self, modulus: int, max_delta: int) -> None:
        self.modulus, self.max_delta = modulus, max_delta
        self.last: int | None = None
        self.lost = 0  # frames lost at the last check (AUTOSAR's LostData)

    def check(self, counter: int) -> E2EStatus:
        """Classify ``counter`` against the last accepted one and update the state."""
        self.lost = 0
        if self.last is None:
            self.last = counter
            return E2EStatus.INITIAL
        delta = (counter - self.last) % self.modulus
        if delta == 0:
            return E2EStatus.REPEATED
        if delta <= self.max_delta:
            self.lost = delta - 1
            self.last = counter
            return E2EStatus.OK if delta == 1 else E2EStatus.OK_SOME_LOST
        if delta <= self.modulus // 2:  # forward jump: resynchronize
            self.last = counter
        return E2EStatus.WRONG_SEQUENCE

    def resync(self, counter: int | None) -> None:
        """Set the reference counter (None: back to INITIAL), e.g. from a sample index.

        Parameters
        ----------
        counter : int or None
            Counter of the newest frame of this Data ID, ``0 .. modulus - 1``.
        """
        if counter is not None and not 0 <= counter < self.modulus:
            raise ValueError(f"counter: must be in 0..{self.modulus - 1}, got {counter}")
        self.last = counter
