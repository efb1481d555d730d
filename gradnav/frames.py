"""CAN frames of the newtonmeter data path: the codec model, separate from any bus.

Every frame, signal, scale, counter range, E2E profile and Data ID lives in the DBC
shipped as package data (``gradnav/data/gradnav.dbc``); this module reads them from
there and looks messages up by name, never by frame ID.

Profiles
--------
classic (``fd=False``)
    Per sample k: ``SYNC`` (8 bytes: 48-bit ``SampleIndex`` = k) first, then the twelve
    8-byte frames ``NM0_X`` .. ``NM3_Z``, one per newtonmeter axis, each a 48-bit signed
    ``Reading`` (LSB 1e-12 m/s^2), ``Saturated`` and ``Invalid`` bits.
    Protection: AUTOSAR E2E Profile 01: CRC-8 with the SAE J1850 polynomial 0x1D and
    P01's start and final-XOR value 0x00, CRC in byte 0, 4-bit counter 0..14 (15 is
    P01's invalid value) in the low nibble of byte 1, Data ID mode BOTH (low byte, then
    high byte of the frame's 16-bit ``E2E_DataID`` enter the CRC before the data bytes).
fd (``fd=True``)
    Per sample k: ``SYNC_FD`` (12 bytes) first, then ``NM0_FD`` .. ``NM3_FD`` (24 bytes,
    three readings each). Protection: AUTOSAR E2E Profile 05: CRC-16 CCITT-FALSE
    (polynomial 0x1021, start 0xFFFF, no final XOR) over the data without its two CRC
    bytes, then the Data ID low and high byte; CRC little-endian in bytes 0-1; 8-bit
    counter in byte 2.

In both profiles every frame of sample k carries the counter ``k mod M`` (M = 15 or
256): a reading frame finds its SYNC by counter, and time comes from the SYNC index
(``t = k h``), never from arrival time.

Quantization: the reading on the bus is ``round(x / LSB) * LSB`` (round half to even,
as cantools does), clamped to +-(2^47 - 1) LSB with ``Saturated`` set. The 48-bit raw
value is below 2^53, so ``raw * LSB`` and back is exact in float64.
"""

from __future__ import annotations

import enum
import math
import re
from dataclasses import dataclass
from functools import cache, lru_cache
from importlib import resources
from typing import Literal

import can
import cantools
import numpy as np
from numpy.typing import ArrayLike

from .exceptions import FrameError

__all__ = [
    "AXES",
    "E2EChecker",
    "E2EStatus",
    "FrameCodec",
    "FrameError",
    "Layout",
    "Reading",
    "Reason",
    "Sync",
    "bus_load",
    "crc8",
    "crc16",
    "default_codec",
    "e2e_p01_crc",
    "e2e_p05_crc",
    "encode_sample",
    "decode_frame",
    "frame_bits",
    "frame_time",
    "frames_per_second",
    "message_time",
    "quantize",
]

AXES = "XYZ"
N_NEWTONMETERS = 4

#: Valid CAN FD payload lengths (ISO 11898-1:2015), bytes.
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)


# --------------------------------------------------------------------------- CRCs


#: Default bit rates, bit/s: classic CAN (and the FD arbitration phase), FD data phase.
BITRATE = 1_000_000
DATA_BITRATE = 5_000_000


def _table(width: int, poly: int) -> tuple[int, ...]:
    top, mask = 1 << (width - 1), (1 << width) - 1
    out = []
    for byte in range(256):
        reg = byte << (width - 8)
        for _ in range(8):
            reg = ((reg << 1) ^ poly) if reg & top else (reg << 1)
        out.append(reg & mask)
    return tuple(out)


_T8 = _table(8, 0x1D)
_T16 = _table(16, 0x1021)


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
    reg = init
    for byte in data:
        reg = _T8[reg ^ byte]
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
    reg = init
    for byte in data:
        reg = ((reg << 8) & 0xFF00) ^ _T16[(reg >> 8) ^ byte]
    return reg ^ xorout


def e2e_p01_crc(data: bytes | bytearray, data_id: int, crc_byte: int = 0) -> int:
    """E2E Profile 01 CRC of a frame, Data ID mode BOTH.

    Parameters
    ----------
    data : bytes
        The whole payload; the byte at ``crc_byte`` is skipped.
    data_id : int
        16-bit Data ID; its low byte, then its high byte, precede the data.
    crc_byte : int
        Offset of the CRC byte.

    Returns
    -------
    int
        CRC-8 (poly 0x1D, start 0x00, final XOR 0x00), 0..255.
    """
    buf = bytes((data_id & 0xFF, (data_id >> 8) & 0xFF))
    buf += bytes(data[:crc_byte]) + bytes(data[crc_byte + 1 :])
    return crc8(buf, 0x00, 0x00)


def e2e_p05_crc(data: bytes | bytearray, data_id: int, crc_byte: int = 0) -> int:
    """E2E Profile 05 CRC of a frame.

    Parameters
    ----------
    data : bytes
        The whole payload; the two CRC bytes at ``crc_byte`` are skipped.
    data_id : int
        16-bit Data ID; its low byte, then its high byte, follow the data.
    crc_byte : int
        Offset of the (little-endian) CRC.

    Returns
    -------
    int
        CRC-16/CCITT-FALSE, 0..65535.
    """
    buf = bytes(data[:crc_byte]) + bytes(data[crc_byte + 2 :])
    return crc16(buf + bytes((data_id & 0xFF, (data_id >> 8) & 0xFF)))


# --------------------------------------------------------------------------- E2E state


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


# --------------------------------------------------------------------------- rejects


class Reason(enum.Enum):
    """Why a frame was rejected (frame-level here, sample-level in the receiver)."""

    ERROR_FRAME = "error_frame"
    REMOTE_FRAME = "remote_frame"
    UNKNOWN_ID = "unknown_id"
    WRONG_FORMAT = "wrong_format"  # FD flag or extended-ID flag differs from the DBC
    WRONG_PROFILE = "wrong_profile"  # valid frame of the profile the receiver does not use
    WRONG_LENGTH = "wrong_length"
    BAD_CRC = "bad_crc"
    BAD_COUNTER = "bad_counter"  # outside the counter range (P01's 15)
    COUNTER_MISMATCH = "counter_mismatch"  # SYNC counter != SampleIndex mod M
    OUT_OF_RANGE = "out_of_range"  # reading raw value outside the DBC range
    MALFORMED = "malformed"  # cantools could not unpack it
    # receiver-level
    DUPLICATE = "duplicate"  # same slot of an open sample again
    LATE = "late"  # SYNC of a sample already handed out or declared lost
    NO_SYNC = "no_sync"  # reading whose counter matches no open sample
    IMPLAUSIBLE_INDEX = "implausible_index"  # unconfirmed SYNC index jump
    AMBIGUOUS = "ambiguous"  # reading whose counter is an open sample's and a held jump's
    INCOMPLETE = "incomplete"  # valid frame of a sample declared lost


# --------------------------------------------------------------------------- layout


@dataclass(frozen=True, eq=False)
class Layout:
    """One DBC message as the codec uses it (all fields read from the DBC).

    Attributes
    ----------
    message : cantools.database.Message
    kind : {"sync", "reading"}
    newtonmeter : int or None
        0..3 for reading frames.
    axes : tuple of int
        Axis indices 0..2 the frame carries (one for classic, three for FD).
    profile : {"P01", "P05"}
    data_id : int
    max_delta : int
        ``E2E_MaxDeltaCounter``.
    modulus : int
        Counter range (DBC maximum of ``Counter`` + 1).
    crc_byte : int
        Byte offset of the CRC.
    reading_signals, saturated_signals, invalid_signals : tuple of str
        Signal names per carried axis.
    brs : bool
        Bit-rate switch for FD frames (``CANFD_BRS``).
    """

    message: cantools.database.Message
    kind: Literal["sync", "reading"]
    newtonmeter: int | None
    axes: tuple[int, ...]
    profile: Literal["P01", "P05"]
    data_id: int
    max_delta: int
    modulus: int
    crc_byte: int
    reading_signals: tuple[str, ...]
    saturated_signals: tuple[str, ...]
    invalid_signals: tuple[str, ...]
    brs: bool

    @property
    def name(self) -> str:
        """DBC message name."""
        return self.message.name

    @property
    def fd(self) -> bool:
        """True for a CAN FD frame."""
        return bool(self.message.is_fd)

    @property
    def length(self) -> int:
        """Payload length, bytes."""
        return int(self.message.length)

    def crc(self, data: bytes | bytearray) -> int:
        """E2E CRC of ``data`` (its own CRC bytes excluded)."""
        if self.profile == "P01":
            return e2e_p01_crc(data, self.data_id, self.crc_byte)
        return e2e_p05_crc(data, self.data_id, self.crc_byte)

    def stored_crc(self, data: bytes | bytearray) -> int:
        """CRC value carried in ``data``."""
        if self.profile == "P01":
            return data[self.crc_byte]
        return data[self.crc_byte] | (data[self.crc_byte + 1] << 8)

    def put_crc(self, data: bytearray) -> None:
        """Write the CRC into ``data`` in place."""
        crc = self.crc(data)
        data[self.crc_byte] = crc & 0xFF
        if self.profile == "P05":
            data[self.crc_byte + 1] = crc >> 8


@dataclass(frozen=True, slots=True)
class Sync:
    """A decoded SYNC frame: sample index k and its counter."""

    layout: Layout
    counter: int
    index: int


@dataclass(frozen=True, slots=True)
class Reading:
    """A decoded reading frame.

    Attributes
    ----------
    layout : Layout
    counter : int
    values : tuple of float
        Specific force per carried axis (``layout.axes``), m/s^2.
    saturated, invalid : tuple of bool
        Status bits per carried axis.
    """

    layout: Layout
    counter: int
    values: tuple[float, ...]
    saturated: tuple[bool, ...]
    invalid: tuple[bool, ...]


# --------------------------------------------------------------------------- codec


class FrameCodec:
    """Encoder/decoder for the gradnav frames of one DBC file.

    Parameters
    ----------
    dbc_path : str or None
        DBC file; None loads the package's ``gradnav/data/gradnav.dbc``.

    Raises
    ------
    ValueError
        If the DBC lacks a message or signal the data path needs, or a field is
        inconsistent (message named, with the reason).
    """

    def __init__(self, dbc_path: str | None = None) -> None:
        if dbc_path is None:
            ref = resources.files("gradnav.data").joinpath("gradnav.dbc")
            self.source = str(ref)
            text = ref.read_text(encoding="ascii")
        else:
            self.source = str(dbc_path)
            with open(dbc_path, encoding="ascii") as fh:
                text = fh.read()
        try:
            self.db = cantools.database.load_string(text, "dbc", strict=True)
        except Exception as exc:  # cantools raises several types for bad files
            raise ValueError(f"{self.source}: cannot load DBC: {exc}") from exc
        self.layouts: dict[str, Layout] = {}
        for msg in self.db.messages:
            lay = self._layout(msg)
            if lay is not None:
                self.layouts[msg.name] = lay
        self._by_id = {
            (lay.message.frame_id, bool(lay.message.is_extended_frame)): lay
            for lay in self.layouts.values()
        }
        self.profiles = {fd: self._profile(fd) for fd in (False, True)}
        scales = {
            self.layouts[n].message.get_signal_by_name(s).scale
            for n in self.layouts
            for s in self.layouts[n].reading_signals
        }
        if len(scales) != 1:
            raise ValueError(f"{self.source}: reading signals differ in scale: {sorted(scales)}")
        first = next(lay for lay in self.layouts.values() if lay.kind == "reading")
        sig = first.message.get_signal_by_name(first.reading_signals[0])
        #: LSB of a reading, m/s^2 (the DBC's scale factor).
        self.lsb: float = float(sig.scale)
        #: Largest raw reading magnitude, LSB (from the DBC's signal range).
        self.raw_max: int = round(sig.maximum / sig.scale)
        if sig.minimum != -sig.maximum or self.raw_max >= 2 ** (sig.length - 1):
            raise ValueError(
                f"{self.source}: {first.name}.{sig.name}: range must be symmetric and fit "
                f"{sig.length} signed bits"
            )

    # -- construction ---------------------------------------------------------------

    def _attr(self, msg: cantools.database.Message, name: str) -> object:
        attrs = msg.dbc.attributes if msg.dbc is not None else {}
        if name in attrs:
            return attrs[name].value
        definition = self.db.dbc.attribute_definitions.get(name)
        if definition is None:
            raise ValueError(f"{self.source}: attribute {name!r} is not defined")
        return definition.default_value

    def _layout(self, msg: cantools.database.Message) -> Layout | None:
        where = f"{self.source}: message {msg.name}"
        if msg.name in ("SYNC", "SYNC_FD"):
            kind, nm, axes, suffixes = "sync", None, (), ()
        elif m := re.fullmatch(r"NM(\d)_([XYZ])", msg.name):
            kind, nm, axes, suffixes = "reading", int(m[1]), (AXES.index(m[2]),), ("",)
        elif m := re.fullmatch(r"NM(\d)_FD", msg.name):
            kind, nm, axes, suffixes = "reading", int(m[1]), (0, 1, 2), tuple(AXES)
        else:
            return None  # other traffic may share the database; it is not ours
        profiles = self.db.dbc.attribute_definitions["E2E_Profile"].choices
        profile = profiles[int(self._attr(msg, "E2E_Profile"))]
        if profile not in ("P01", "P05"):
            raise ValueError(f"{where}: E2E_Profile must be P01 or P05, not {profile!r}")
        names = {s.name: s for s in msg.signals}
        for need in ("CRC", "Counter"):
            if need not in names:
                raise ValueError(f"{where}: signal {need!r} missing")
        crc, ctr = names["CRC"], names["Counter"]
        width = 8 if profile == "P01" else 16
        if crc.length != width or crc.start % 8 or crc.byte_order != "little_endian":
            raise ValueError(
                f"{where}: CRC must be a byte-aligned little-endian {width}-bit signal"
            )
        if kind == "sync" and "SampleIndex" not in names:
            raise ValueError(f"{where}: signal 'SampleIndex' missing")
        rs = tuple(f"Reading{s}" for s in suffixes)
        ss = tuple(f"Saturated{s}" for s in suffixes)
        iv = tuple(f"Invalid{s}" for s in suffixes)
        for s in rs + ss + iv:
            if s not in names:
                raise ValueError(f"{where}: signal {s!r} missing")
        if bool(msg.is_fd) != (profile == "P05"):
            raise ValueError(f"{where}: classic frames use P01 and FD frames P05")
        if msg.is_fd and msg.length not in FD_LENGTHS:
            raise ValueError(f"{where}: {msg.length} bytes is not a CAN FD length")
        return Layout(
            message=msg,
            kind=kind,
            newtonmeter=nm,
            axes=axes,
            profile=profile,
            data_id=int(self._attr(msg, "E2E_DataID")),
            max_delta=int(self._attr(msg, "E2E_MaxDeltaCounter")),
            modulus=int(ctr.maximum) + 1,
            crc_byte=crc.start // 8,
            reading_signals=rs,
            saturated_signals=ss,
            invalid_signals=iv,
            brs=bool(int(self._attr(msg, "CANFD_BRS"))) if msg.is_fd else False,
        )

    def _profile(self, fd: bool) -> tuple[Layout, tuple[Layout, ...]]:
        want = "SYNC_FD" if fd else "SYNC"
        if want not in self.layouts:
            raise ValueError(f"{self.source}: message {want} missing")
        sync = self.layouts[want]
        readings = sorted(
            (lay for lay in self.layouts.values() if lay.kind == "reading" and lay.fd == fd),
            key=lambda lay: (lay.newtonmeter, lay.axes),
        )
        covered = sorted((lay.newtonmeter, a) for lay in readings for a in lay.axes)
        if covered != [(k, a) for k in range(N_NEWTONMETERS) for a in range(3)]:
            raise ValueError(
                f"{self.source}: {'FD' if fd else 'classic'} reading frames must cover "
                "newtonmeters 0..3 x axes X, Y, Z exactly once"
            )
        if any(lay.modulus != sync.modulus for lay in readings):
            raise ValueError(f"{self.source}: counter ranges differ within a profile")
        return sync, tuple(readings)

    # -- queries -------------------------------------------------------------------

    def sync_layout(self, fd: bool) -> Layout:
        """Return the SYNC message of a profile."""
        return self.profiles[fd][0]

    def reading_layouts(self, fd: bool) -> tuple[Layout, ...]:
        """Return the reading messages of a profile, by newtonmeter then axis."""
        return self.profiles[fd][1]

    def frames_per_sample(self, fd: bool) -> int:
        """Frames per sample period, SYNC included."""
        return 1 + len(self.profiles[fd][1])

    def layout_for(self, msg: can.Message) -> Layout | None:
        """Return the DBC message a frame's ID names, or None."""
        return self._by_id.get((msg.arbitration_id, bool(msg.is_extended_id)))

    # -- quantization --------------------------------------------------------------

    def quantize(self, specific_force: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Quantize readings to what will be on the bus.

        Parameters
        ----------
        specific_force : array_like, shape (..., 4, 3) or any shape
            m/s^2; ±inf saturates, NaN gives raw 0 (the caller must mark it invalid).

        Returns
        -------
        values : ndarray, float64, same shape
            ``raw * lsb``, m/s^2: exactly what a receiver decodes.
        raw : ndarray, int64, same shape
            LSB counts, clamped to ±raw_max.
        saturated : ndarray, bool, same shape
            True where the input was clamped.
        """
        x = np.asarray(specific_force, dtype=np.float64)
        with np.errstate(invalid="ignore", over="ignore"):
            q = np.rint(x / self.lsb)
        nan = np.isnan(q)
        saturated = ~nan & (np.abs(q) > self.raw_max)
        q = np.where(nan, 0.0, np.clip(q, -self.raw_max, self.raw_max))
        raw = q.astype(np.int64)
        return raw.astype(np.float64) * self.lsb, raw, saturated

    # -- encoding ------------------------------------------------------------------

    def encode_sample(
        self,
        index: int,
        specific_force: ArrayLike,
        *,
        fd: bool = False,
        saturated: ArrayLike | None = None,
        invalid: ArrayLike | None = None,
        timestamp: float = 0.0,
        channel: str | int | None = None,
    ) -> list[can.Message]:
        """Frames of one sample period, SYNC first.

        Parameters
        ----------
        index : int
            Sample index k >= 0 (time k h); below 2^48.
        specific_force : array_like, shape (4, 3)
            Newtonmeter k = 0..3, axis x, y, z, m/s^2. Quantized to the LSB;
            values beyond ±(2^47 - 1) LSB (including ±inf) are clamped and flagged
            saturated.
        fd : bool
            CAN FD profile instead of classic CAN.
        saturated, invalid : array_like of bool, shape (4, 3), optional
            Sensor status bits to send (ORed with the clamp flag for ``saturated``).
            A NaN reading must be marked invalid; it is sent as raw 0.
        timestamp : float
            Put on every returned message, s.
        channel : str or int, optional
            Put on every returned message.

        Returns
        -------
        list of can.Message
            ``frames_per_sample(fd)`` messages: the SYNC, then newtonmeter 0..3
            (classic: axes x, y, z each).

        Raises
        ------
        ValueError
            On a wrong shape, a negative or too large index, or an unmarked NaN.
        """
        x = np.asarray(specific_force, dtype=np.float64)
        if x.shape != (N_NEWTONMETERS, 3):
            raise ValueError(f"specific_force: shape must be (4, 3), got {x.shape}")
        sat_in = _flags(saturated, "saturated")
        inv = _flags(invalid, "invalid")
        bad = np.isnan(x) & ~inv
        if bad.any():
            k, a = np.argwhere(bad)[0]
            raise ValueError(
                f"specific_force[{k}, {a}] is NaN: mark it invalid=True to send it as invalid"
            )
        _, raw, clamp = self.quantize(x)
        sat = sat_in | clamp
        sync, readings = self.profiles[fd]
        idx_sig = sync.message.get_signal_by_name("SampleIndex")
        if not isinstance(index, (int, np.integer)) or not 0 <= index <= idx_sig.maximum:
            raise ValueError(
                f"index: must be an integer in 0..{int(idx_sig.maximum)}, got {index!r}"
            )
        index = int(index)
        counter = index % sync.modulus
        out = [self._message(sync, {"CRC": 0, "Counter": counter, "SampleIndex": index},
                             timestamp, channel)]
        for lay in readings:
            k = lay.newtonmeter
            sig: dict[str, int] = {"CRC": 0, "Counter": counter}
            for a, r, s, v in zip(lay.axes, lay.reading_signals, lay.saturated_signals,
                                  lay.invalid_signals, strict=True):
                sig[r] = int(raw[k, a])
                sig[s] = int(sat[k, a])
                sig[v] = int(inv[k, a])
            out.append(self._message(lay, sig, timestamp, channel))
        return out

    def _message(self, lay: Layout, signals: dict[str, int], timestamp: float,
                 channel: str | int | None) -> can.Message:
        # Raw (unscaled) encoding: the values were range-checked by quantize().
        data = bytearray(lay.message.encode(signals, scaling=False, strict=False))
        lay.put_crc(data)
        return can.Message(
            timestamp=timestamp,
            arbitration_id=lay.message.frame_id,
            is_extended_id=bool(lay.message.is_extended_frame),
            is_fd=lay.fd,
            bitrate_switch=lay.brs,
            data=data,
            channel=channel,
            is_rx=False,  # frames made here are transmitted (logs mark them "T"/"Tx")
        )

    # -- decoding ------------------------------------------------------------------

    def decode(self, msg: can.Message, fd: bool | None = None) -> Sync | Reading:
        """Decode one frame with every check the data path needs.

        Parameters
        ----------
        msg : can.Message
            Any frame.
        fd : bool or None
            If given, frames of the other profile raise ``WRONG_PROFILE``.

        Returns
        -------
        Sync or Reading

        Raises
        ------
        FrameError
            With the reason: error/remote frame, unknown ID, FD or ID-format flag
            mismatch, wrong length (no excess or truncation allowed), bad CRC,
            counter outside its range, SYNC counter inconsistent with its index,
            reading outside the DBC range.
        """
        if msg.is_error_frame:
            raise FrameError(Reason.ERROR_FRAME, "error frame")
        if msg.is_remote_frame:
            raise FrameError(Reason.REMOTE_FRAME, f"remote frame 0x{msg.arbitration_id:X}")
        lay = self.layout_for(msg)
        if lay is None:
            raise FrameError(Reason.UNKNOWN_ID, f"ID 0x{msg.arbitration_id:X} is not in the DBC")
        if bool(msg.is_fd) != lay.fd:
            raise FrameError(Reason.WRONG_FORMAT,
                             f"{lay.name}: is_fd={bool(msg.is_fd)}, DBC says {lay.fd}", lay)
        data = msg.data if msg.data is not None else b""
        if len(data) != lay.length:
            raise FrameError(Reason.WRONG_LENGTH,
                             f"{lay.name}: {len(data)} bytes, DBC says {lay.length}", lay)
        if fd is not None and lay.fd != fd:
            raise FrameError(Reason.WRONG_PROFILE,
                             f"{lay.name} belongs to the {'FD' if lay.fd else 'classic'} profile",
                             lay)
        if lay.stored_crc(data) != lay.crc(data):
            raise FrameError(Reason.BAD_CRC, f"{lay.name}: CRC mismatch", lay)
        try:
            raw = lay.message.decode_simple(bytes(data), decode_choices=False, scaling=False,
                                            allow_truncated=False, allow_excess=False)
        except Exception as exc:  # cantools/bitstruct raise several types
            raise FrameError(Reason.MALFORMED, f"{lay.name}: {exc}", lay) from exc
        counter = int(raw["Counter"])
        if counter >= lay.modulus:
            raise FrameError(Reason.BAD_COUNTER,
                             f"{lay.name}: counter {counter} outside 0..{lay.modulus - 1}", lay)
        if lay.kind == "sync":
            index = int(raw["SampleIndex"])
            if index % lay.modulus != counter:
                raise FrameError(Reason.COUNTER_MISMATCH,
                                 f"{lay.name}: counter {counter} != index {index} mod "
                                 f"{lay.modulus}", lay)
            return Sync(lay, counter, index)
        values = []
        for name in lay.reading_signals:
            r = int(raw[name])
            if abs(r) > self.raw_max:
                raise FrameError(Reason.OUT_OF_RANGE, f"{lay.name}.{name}: raw {r}", lay)
            # the same operation cantools' raw_to_scaled does: decode is bit-identical
            values.append(lay.message.get_signal_by_name(name).conversion.raw_to_scaled(r, False))
        return Reading(
            lay,
            counter,
            tuple(float(v) for v in values),
            tuple(bool(raw[s]) for s in lay.saturated_signals),
            tuple(bool(raw[s]) for s in lay.invalid_signals),
        )


def _flags(arr: ArrayLike | None, name: str) -> np.ndarray:
    if arr is None:
        return np.zeros((N_NEWTONMETERS, 3), dtype=bool)
    out = np.asarray(arr, dtype=bool)
    if out.shape != (N_NEWTONMETERS, 3):
        raise ValueError(f"{name}: shape must be (4, 3), got {out.shape}")
    return out


@cache
def default_codec() -> FrameCodec:
    """Return the codec of the packaged DBC (loaded once)."""
    return FrameCodec()


def quantize(specific_force: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`FrameCodec.quantize` of the packaged DBC."""
    return default_codec().quantize(specific_force)


def encode_sample(index: int, specific_force: ArrayLike, *, fd: bool = False,
                  saturated: ArrayLike | None = None, invalid: ArrayLike | None = None,
                  timestamp: float = 0.0, channel: str | int | None = None) -> list[can.Message]:
    """:meth:`FrameCodec.encode_sample` of the packaged DBC."""
    return default_codec().encode_sample(index, specific_force, fd=fd, saturated=saturated,
                                         invalid=invalid, timestamp=timestamp, channel=channel)


def decode_frame(msg: can.Message, fd: bool | None = None) -> Sync | Reading:
    """:meth:`FrameCodec.decode` of the packaged DBC."""
    return default_codec().decode(msg, fd)


# --------------------------------------------------------------------------- bus load

Stuffing = Literal["worst", "none"]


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
    """Time one frame occupies the bus, s (see :func:`frame_bits`)."""
    if bitrate <= 0 or (data_bitrate is not None and data_bitrate <= 0):
        raise ValueError("bitrate, data_bitrate: must be positive")
    use_brs = fd and brs and data_bitrate is not None
    nom, dat = frame_bits(length, fd=fd, extended=extended, brs=use_brs, stuffing=stuffing)
    return nom / bitrate + (dat / data_bitrate if dat else 0.0)


def frames_per_second(sample_rate_hz: float, fd: bool = False) -> float:
    """Frames per second of the data path at a sample rate, SYNC included."""
    return sample_rate_hz * default_codec().frames_per_sample(fd)


def bus_load(sample_rate_hz: float, fd: bool = False, bitrate: float = BITRATE,
             data_bitrate: float | None = DATA_BITRATE, stuffing: Stuffing = "worst") -> float:
    """Fraction of the bus time the data path uses.

    Parameters
    ----------
    sample_rate_hz : float
        Samples per second (1/h).
    fd : bool
        CAN FD profile (data phase at ``data_bitrate`` when the DBC sets BRS).
    bitrate : float
        Nominal (arbitration) bit rate, bit/s; default 1 Mbit/s.
    data_bitrate : float or None
        FD data-phase bit rate, bit/s; default 5 Mbit/s; None: no bit-rate switch.
    stuffing : {"worst", "none"}
        See :func:`frame_bits`.

    Returns
    -------
    float
        Bus load, 0..1 (above 1: the bus cannot carry it).
    """
    codec = default_codec()
    sync, readings = codec.profiles[fd]
    per_sample = sum(
        frame_time(lay.length, fd=lay.fd, bitrate=bitrate,
                   data_bitrate=data_bitrate if lay.brs else None,
                   extended=bool(lay.message.is_extended_frame), stuffing=stuffing)
        for lay in (sync, *readings)
    )
    return sample_rate_hz * per_sample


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

