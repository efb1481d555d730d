"""CAN frames of the newtonmeter data path: the DBC model and the codec, apart from any bus.

Every frame, signal, scale, counter range, E2E profile and Data ID lives in a DBC file
(the packaged one is ``gradnav/data/gradnav.dbc``); this module reads them from there and
looks messages up by name, never by a frame ID written in code. Which messages make up
one sample period is a frame profile's choice (:mod:`gradnav.bus.profiles`); the E2E CRCs
and counter check are in :mod:`gradnav.bus.e2e`, bus timing in :mod:`gradnav.bus.bustiming`.

Messages the codec understands
------------------------------
SYNC messages
    Any message with a ``SampleIndex`` signal (48-bit sample index k), a ``Counter`` and
    a ``CRC``. The packaged ``SYNC`` (classic, 8 bytes) and ``SYNC_FD`` (12 bytes).
Reading messages
    Messages named ``NM<k>_...`` (newtonmeter k) with a ``Counter``, a ``CRC`` and, per
    axis A they carry, ``Reading<A>``, ``Saturated<A>``, ``Invalid<A>``; a message named
    ``NM<k>_<A>`` may carry its one axis as plain ``Reading``, ``Saturated``, ``Invalid``.
    The packaged classic ``NM0_X`` .. ``NM3_Z`` (8 bytes, one 48-bit signed reading, LSB
    1e-12 m/s^2) and FD ``NM0_FD`` .. ``NM3_FD`` (24 bytes, three readings).

Protection: AUTOSAR E2E Profile 01 on classic frames (CRC-8 0x1D, 4-bit counter 0..14)
and Profile 05 on FD frames (CRC-16/CCITT-FALSE, 8-bit counter), with each message's
16-bit ``E2E_DataID`` attribute (:mod:`gradnav.bus.e2e`). Every frame of sample k carries
the counter ``k mod M``: a reading frame finds its SYNC by counter, and time comes from
the SYNC index (``t = k h``), never from arrival time.

Quantization: the reading on the bus is ``round(x / LSB) * LSB`` (round half to even,
as cantools does), clamped to +-(2^47 - 1) LSB with ``Saturated`` set. The 48-bit raw
value is below 2^53, so ``raw * LSB`` and back is exact in float64.

Speed: cantools reads the DBC; the per-frame work is plain integer arithmetic derived
from each signal's start bit, length, byte order and sign (a payload is one Python
int), so the codec never calls cantools' encode or decode per frame. ``test_codec.py``
checks the packing against cantools for random values.
"""

from __future__ import annotations

import enum
import inspect
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from os import PathLike, fspath
from typing import Literal, NamedTuple

import can
import cantools
import numpy as np
from numpy.typing import ArrayLike

from gradnav.bus.bustiming import FD_LENGTHS
from gradnav.bus.e2e import CRC_BYTES, body_crc_function, crc_function
from gradnav.exceptions import FrameError, InputError

__all__ = [
    "AXES",
    "FrameCodec",
    "FrameSet",
    "Layout",
    "Reading",
    "Reason",
    "Sync",
    "codec_for",
    "default_codec",
    "packaged_dbc",
    "quantize",
]

AXES = "XYZ"
N_NEWTONMETERS = 4


class Reason(enum.Enum):
    """Why a frame was rejected (frame-level here, sample-level in the receiver)."""

    ERROR_FRAME = "error_frame"
    REMOTE_FRAME = "remote_frame"
    UNKNOWN_ID = "unknown_id"
    WRONG_FORMAT = "wrong_format"  # FD flag or extended-ID flag differs from the DBC
    WRONG_PROFILE = "wrong_profile"  # valid frame of a profile the receiver does not use
    WRONG_LENGTH = "wrong_length"
    BAD_CRC = "bad_crc"
    BAD_COUNTER = "bad_counter"  # outside the counter range (P01's 15)
    COUNTER_MISMATCH = "counter_mismatch"  # SYNC counter != SampleIndex mod M
    OUT_OF_RANGE = "out_of_range"  # reading raw value outside the DBC range
    # receiver-level
    DUPLICATE = "duplicate"  # same slot of an open sample again
    LATE = "late"  # SYNC of a sample already handed out or declared lost
    STALE = "stale"  # reading of a sample already handed out or declared lost
    NO_SYNC = "no_sync"  # reading whose counter matches no open sample
    IMPLAUSIBLE_INDEX = "implausible_index"  # unconfirmed SYNC index jump
    AMBIGUOUS = "ambiguous"  # reading whose counter is an open sample's and a held jump's
    INCOMPLETE = "incomplete"  # valid frame of a sample declared lost


# --------------------------------------------------------------------------- packing


class _Field(NamedTuple):
    """Where one signal sits in a payload read as one integer."""

    big: bool  # Motorola: the payload read big-endian
    shift: int  # bit index of the signal's LSB in that integer
    mask: int  # 2^length - 1
    sign: int  # 2^(length - 1) for a signed signal, else 0


def _field(sig: cantools.database.Signal, length: int) -> _Field:
    """Bit position of a cantools signal in the payload integer of ``length`` bytes."""
    if sig.byte_order == "little_endian":
        big, shift = False, sig.start  # start is the LSB; the payload read little-endian
    else:
        # start is the MSB in DBC sawtooth numbering (byte * 8 + bit, bit 7 the MSB of
        # a byte); read big-endian, byte b's bit j is bit (length - 1 - b) * 8 + j.
        big = True
        shift = (length - 1 - sig.start // 8) * 8 + sig.start % 8 - sig.length + 1
    return _Field(big, shift, (1 << sig.length) - 1, (1 << (sig.length - 1)) if sig.is_signed
                  else 0)


def _compile(fields: tuple[_Field, ...], crc: _Field, length: int, slots: tuple[int, ...],
             scales: tuple[tuple[float, float], ...],
             body_crc: Callable[[bytes], int]) -> dict[str, Callable]:
    """Straight-line ``pack``, ``unpack``, ``encode`` and ``read`` for one message.

    ``encode`` is the whole payload, E2E CRC included (``body_crc`` of the payload
    without its CRC bytes, cut from the payload integer): ``encode(counter, index)`` of
    a SYNC, ``encode(counter, raw, sat, inv)`` of a reading message, its values taken
    from a sample's flat (``k * 3 + a``) lists at its ``slots``; ``read(data)`` is
    ``(stored CRC, Counter, SampleIndex)`` of a SYNC and ``(stored CRC, Counter,
    readings, values, saturated, invalid)`` of a reading message, tuples per carried
    axis: raw readings, ``raw * scale + offset`` (the operation of cantools'
    ``raw_to_scaled``; ``repr`` of a float reads back exactly), status bits as bools,
    from the same expressions as ``unpack``.

    A payload is one integer (read little-endian, and big-endian for Motorola fields);
    a field is ``(payload >> shift) & mask``, sign-extended as ``(v ^ sign) - sign``.
    The arithmetic is written out once per message, with its constants, as
    ``collections.namedtuple`` writes out its class: the per-frame path then has no
    loop over fields, no tuple unpacking and no attribute lookups.
    """

    def get(f: _Field) -> str:
        v = "be" if f.big else "le"
        v = f"(({v} >> {f.shift}) & {f.mask:#x})" if f.shift else f"({v} & {f.mask:#x})"
        return f"(({v} ^ {f.sign:#x}) - {f.sign:#x})" if f.sign else v

    def put(v: str, f: _Field) -> str:
        v = f"({v} & {f.mask:#x})"
        return f"{v} << {f.shift}" if f.shift else v

    # the CRC's bits: the payload without them is (p & low) | (p >> high) << lo_bits
    lo_bits, hi_bits = crc.shift, crc.shift + crc.mask.bit_length()
    body = f"(p >> {hi_bits})" if lo_bits == 0 else \
        f"((p & {(1 << lo_bits) - 1:#x}) | (p >> {hi_bits}) << {lo_bits})"
    fresh = ", f" if slots else ""  # a reading's CRC covers its freshness value f
    with_crc = f"    p |= _crc({body}.to_bytes({length - hi_bits // 8 + lo_bits // 8}, " \
        f"'little'){fresh}) << {lo_bits}"

    def packer(head: str, values: list[str], add_crc: bool) -> list[str]:
        le = " | ".join(put(v, f) for v, f in zip(values, fields, strict=True) if not f.big)
        be = " | ".join(put(v, f) for v, f in zip(values, fields, strict=True) if f.big)
        out = [head, f"    p = {le or '0'}"]
        if be:
            out.append(f"    p |= _from(({be}).to_bytes({length}, 'big'), 'little')")
        if add_crc:
            out.append(with_crc)
        return [*out, f"    return _bytearray(p.to_bytes({length}, 'little'))"]

    src = packer("def pack(v):", [f"v[{i}]" for i in range(len(fields))], False)
    if slots:  # Counter, then Reading, Saturated, Invalid per slot
        values = ["c", *(f"{a}[{j}]" for j in slots for a in ("raw", "sat", "inv"))]
        src += packer("def encode(c, raw, sat, inv, f):", values, True)
    else:
        src += packer("def encode(c, index):", ["c", "index"], True)
    values = [get(f) for f in fields]
    if slots:
        n = len(slots)

        def tup(items: list[str]) -> str:
            return f"({', '.join(items)}{',' if len(items) == 1 else ''})"

        raws = [f"(r{i} := {v})" for i, v in enumerate(values[1::3])]
        scaled = [f"r{i} * {scale!r} + {offset!r}" for i, (scale, offset) in enumerate(scales)]
        assert len(values) == 1 + 3 * n == 1 + 3 * len(scales)
        result = ", ".join([get(crc), values[0], tup(raws), tup(scaled),
                            tup([f"{v} != 0" for v in values[2::3]]),
                            tup([f"{v} != 0" for v in values[3::3]])])
    else:
        result = ", ".join([get(crc), *values])
    for name, ret in (("unpack", f"[{', '.join(values)}]"), ("read", f"({result})")):
        src += [f"def {name}(data):", "    le = _from(data, 'little')"]
        if any(f.big for f in fields):
            src.append("    be = _from(data, 'big')")
        src.append(f"    return {ret}")
    space: dict[str, object] = {"_from": int.from_bytes, "_bytearray": bytearray,
                                "_crc": body_crc}
    exec("\n".join(src), space)  # noqa: S102 - source built above from ints only
    return {k: v for k, v in space.items() if k in ("pack", "unpack", "encode", "read")}


def _compile_checked_read(fields: tuple[_Field, ...], crc: _Field, crc_bytes: int,
                          crc_byte: int, slots: tuple[int, ...],
                          scales: tuple[tuple[float, float], ...], modulus: int, top: int,
                          body_crc: Callable[..., int]) -> Callable:
    """Straight-line ``checked`` for one message: decode's accept case only.

    A SYNC's ``checked(data)`` gives ``(Counter, SampleIndex)``; a reading message's
    ``checked(data, index_of)`` gives ``(Counter, k, values)`` with ``k =
    index_of[Counter]`` the sample the frame is taken to be of. Either only when
    :meth:`FrameCodec.decode` (given ``index=k`` for a reading) would accept the
    payload (of the right length) with no status bit set: stored CRC equal to
    ``body_crc`` of the other bytes (and, for a reading, of k's freshness value
    ``k // modulus``), counter below ``modulus``, a SYNC's counter its index mod
    ``modulus``, raw readings within +-``top``; None otherwise, or when ``index_of``
    has no entry for the counter (the caller then asks ``decode``, which says why).
    Values are the same expressions as ``read``'s.
    """

    def get(f: _Field) -> str:
        v = "be" if f.big else "le"
        v = f"(({v} >> {f.shift}) & {f.mask:#x})" if f.shift else f"({v} & {f.mask:#x})"
        return f"(({v} ^ {f.sign:#x}) - {f.sign:#x})" if f.sign else v

    after = crc_byte + crc_bytes
    body = f"data[{after}:]" if crc_byte == 0 else f"data[:{crc_byte}] + data[{after}:]"
    src = ["def checked(data):" if not slots else "def checked(data, index_of):",
           "    le = _from(data, 'little')"]
    if any(f.big for f in fields):
        src.append("    be = _from(data, 'big')")
    if not slots:
        src += [f"    if {get(crc)} != _crc({body}):", "        return None",
                f"    c = {get(fields[0])}", f"    if c >= {modulus}:", "        return None",
                f"    i = {get(fields[1])}", f"    if i % {modulus} != c:", "        return None",
                "    return c, i"]
    else:
        # the counter first: it names the sample whose freshness value the CRC covers
        src += [f"    c = {get(fields[0])}", f"    if c >= {modulus}:", "        return None",
                "    k = index_of.get(c)", "    if k is None:", "        return None",
                f"    if {get(crc)} != _crc({body}, k // {modulus}):", "        return None"]
        for endian in ("le", "be"):  # every Saturated / Invalid bit of one byte order
            mask = sum(f.mask << f.shift for i, f in enumerate(fields)
                       if i % 3 != 1 and i > 0 and f.big == (endian == "be"))
            if mask:
                src += [f"    if {endian} & {mask:#x}:", "        return None"]
        for j in range(len(slots)):
            src += [f"    r{j} = {get(fields[1 + 3 * j])}", f"    if not -{top} <= r{j} <= {top}:",
                    "        return None"]
        vals = ", ".join(f"r{j} * {sc!r} + {off!r}" for j, (sc, off) in enumerate(scales))
        src.append(f"    return c, k, ({vals}{',' if len(slots) == 1 else ''})")
    space: dict[str, object] = {"_from": int.from_bytes, "_crc": body_crc}
    exec("\n".join(src), space)  # noqa: S102 - source built above from ints only
    return space["checked"]  # type: ignore[return-value]


# --------------------------------------------------------------------------- layout


@dataclass(frozen=True, eq=False)
class Layout:
    """One DBC message as the codec uses it (every field read from the DBC).

    Attributes
    ----------
    message : cantools.database.Message
    kind : {"sync", "reading"}
    newtonmeter : int or None
        0..3 for reading frames.
    axes : tuple of int
        Axis indices 0..2 the frame carries (one for classic, three for FD).
    e2e_profile : {"P01", "P05"}
        AUTOSAR E2E profile (DBC attribute ``E2E_Profile``).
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
    index_max : int
        Largest ``SampleIndex`` (SYNC messages; 0 for readings).
    fields : tuple
        Bit positions of ``Counter``, then ``SampleIndex`` (SYNC) or ``Reading``,
        ``Saturated``, ``Invalid`` per carried axis: the order :attr:`pack` takes and
        :attr:`unpack` returns.
    scales : tuple of (float, float)
        ``(scale, offset)`` per reading signal: ``value = raw * scale + offset``, the
        operation cantools' ``raw_to_scaled`` does.
    """

    message: cantools.database.Message
    kind: Literal["sync", "reading"]
    newtonmeter: int | None
    axes: tuple[int, ...]
    e2e_profile: Literal["P01", "P05"]
    data_id: int
    max_delta: int
    modulus: int
    crc_byte: int
    reading_signals: tuple[str, ...]
    saturated_signals: tuple[str, ...]
    invalid_signals: tuple[str, ...]
    brs: bool
    index_max: int
    fields: tuple[_Field, ...] = field(repr=False)
    scales: tuple[tuple[float, float], ...] = field(repr=False)
    #: crc(data) of a SYNC, crc(data, F) of a reading (F: the sample's freshness value,
    #: :func:`gradnav.bus.e2e.freshness`): the E2E CRC of a whole payload.
    crc: Callable[..., int] = field(repr=False)
    # copies of message attributes read on every frame (a plain attribute is faster)
    name: str = field(init=False)
    frame_id: int = field(init=False)
    extended: bool = field(init=False)
    fd: bool = field(init=False)
    length: int = field(init=False)
    slots: tuple[int, ...] = field(init=False, repr=False)
    big: bool = field(init=False, repr=False)
    #: pack(values) -> bytearray: payload carrying raw ``values`` in :attr:`fields`
    #: order, CRC bytes zero. Values must be in range (the caller checks); negative
    #: values of signed signals are written in two's complement, as cantools does.
    pack: Callable[[Sequence[int]], bytearray] = field(init=False, repr=False)
    #: unpack(data) -> list of int: raw values of :attr:`fields` in a payload of the
    #: message's length.
    unpack: Callable[[bytes | bytearray], list[int]] = field(init=False, repr=False)
    #: encode(counter, index) (SYNC) or encode(counter, raw, sat, inv, F) (readings, from
    #: one sample's flat k * 3 + a lists) -> bytearray: the payload, E2E CRC included.
    encode: Callable[..., bytearray] = field(init=False, repr=False)
    #: read(data) -> tuple: what decoding needs of a payload (see ``_compile``).
    read: Callable[[bytes | bytearray], tuple] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        msg, put = self.message, object.__setattr__
        put(self, "name", msg.name)
        put(self, "frame_id", int(msg.frame_id))
        put(self, "extended", bool(msg.is_extended_frame))
        put(self, "fd", bool(msg.is_fd))
        put(self, "length", int(msg.length))
        # flat (newtonmeter, axis) positions k * 3 + a of the readings carried
        put(self, "slots", tuple((self.newtonmeter or 0) * 3 + a for a in self.axes))
        put(self, "big", any(f.big for f in self.fields))
        slots = self.slots if self.kind == "reading" else ()
        crc = _field(self.message.get_signal_by_name("CRC"), self.length)
        code = _compile(self.fields, crc, self.length, slots, self.scales,
                        body_crc_function(self.e2e_profile, self.data_id,
                                          fresh=self.kind == "reading"))
        for name in ("pack", "unpack", "encode", "read"):
            put(self, name, code[name])

    def stored_crc(self, data: bytes | bytearray) -> int:
        """CRC value carried in ``data``."""
        if self.e2e_profile == "P01":
            return data[self.crc_byte]
        return data[self.crc_byte] | (data[self.crc_byte + 1] << 8)

    def crc_ok(self, data: bytes | bytearray, index: int) -> bool:
        """Whether ``data`` carries the E2E CRC of this message in sample ``index``."""
        if self.kind == "reading":
            return self.stored_crc(data) == self.crc(data, index // self.modulus)
        return self.stored_crc(data) == self.crc(data)

    def put_crc(self, data: bytearray, index: int = 0) -> None:
        """Write the E2E CRC (of sample ``index``, for a reading) into ``data`` in place."""
        crc = self.crc(data, index // self.modulus) if self.kind == "reading" else self.crc(data)
        data[self.crc_byte] = crc & 0xFF
        if self.e2e_profile == "P05":
            data[self.crc_byte + 1] = crc >> 8


class Sync(NamedTuple):
    """A decoded SYNC frame: sample index k and its counter."""

    layout: Layout
    counter: int
    index: int


class Reading(NamedTuple):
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


@dataclass(frozen=True, eq=False)
class FrameSet:
    """The DBC messages of one sample period, checked (see :meth:`FrameCodec.select`).

    A SYNC, then reading messages that carry newtonmeters 0..3 x axes x, y, z exactly
    once.

    Attributes
    ----------
    sync : Layout
    readings : tuple of Layout
        In sending order.
    fd : bool
        CAN FD messages (all of them; a set never mixes formats).
    modulus : int
        Counter range, the same for every message.
    members : frozenset of Layout
    """

    sync: Layout
    readings: tuple[Layout, ...]
    fd: bool
    modulus: int
    members: frozenset[Layout] = field(repr=False)

    @property
    def layouts(self) -> tuple[Layout, ...]:
        """SYNC first, then the readings: the frames of one sample in sending order."""
        return (self.sync, *self.readings)

    @property
    def frames_per_sample(self) -> int:
        """Frames per sample period, SYNC included."""
        return 1 + len(self.readings)


# --------------------------------------------------------------------------- codec

_NO_FLAGS = (0,) * (N_NEWTONMETERS * 3)
_new_tuple = tuple.__new__

#: can.Message's leading parameters, in the order encode_sample passes them.
_MESSAGE_ARGS = ("timestamp", "arbitration_id", "is_extended_id", "is_remote_frame",
                 "is_error_frame", "channel", "dlc", "data", "is_fd", "is_rx", "bitrate_switch")
if tuple(inspect.signature(can.Message).parameters)[:len(_MESSAGE_ARGS)] != _MESSAGE_ARGS:
    raise ImportError(f"can.Message's parameters are not {_MESSAGE_ARGS} (python-can "
                      f"{can.__version__}): gradnav.bus.frames passes them by position")


class FrameCodec:
    """Encoder/decoder for the gradnav frames of one DBC file.

    Parameters
    ----------
    dbc_path : str, path-like or None
        DBC file; None loads the package's ``gradnav/data/gradnav.dbc``.

    Raises
    ------
    InputError
        If the DBC cannot be read, or a message the codec recognizes lacks a signal or
        attribute it needs or is inconsistent (file and message named, with the reason).
    """

    def __init__(self, dbc_path: str | PathLike[str] | None = None) -> None:
        self.source = packaged_dbc() if dbc_path is None else fspath(dbc_path)
        try:
            with open(self.source, encoding="ascii") as fh:
                text = fh.read()
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"{self.source}: cannot read DBC: {exc}") from None
        try:
            self.db = cantools.database.load_string(text, "dbc", strict=True)
        except Exception as exc:  # cantools raises several types for bad files
            raise InputError(f"{self.source}: cannot load DBC: {exc}") from exc
        #: The data-path messages of the DBC, by name (other traffic is left out).
        self.layouts: dict[str, Layout] = {}
        for msg in self.db.messages:
            lay = self._layout(msg)
            if lay is not None:
                self.layouts[msg.name] = lay
        self._std = {lay.frame_id: lay for lay in self.layouts.values() if not lay.extended}
        self._ext = {lay.frame_id: lay for lay in self.layouts.values() if lay.extended}
        self._sets: dict[tuple[str, tuple[str, ...]], FrameSet] = {}
        self._checked: dict[Layout, Callable] = {}  # checked_read per message
        reading = [(lay, s) for lay in self.layouts.values() for s in lay.reading_signals]
        if not reading:
            raise InputError(f"{self.source}: no reading messages (NM<k>_... with Reading "
                             "signals)")
        scales = {lay.message.get_signal_by_name(s).scale for lay, s in reading}
        if len(scales) != 1:
            raise InputError(f"{self.source}: reading signals differ in scale: "
                             f"{sorted(scales)}")
        first, name = reading[0]
        sig = first.message.get_signal_by_name(name)
        #: LSB of a reading, m/s^2 (the DBC's scale factor).
        self.lsb: float = float(sig.scale)
        #: Largest raw reading magnitude, LSB (from the DBC's signal range).
        self.raw_max: int = round(sig.maximum / sig.scale)
        if sig.minimum != -sig.maximum or self.raw_max >= 2 ** (sig.length - 1):
            raise InputError(
                f"{self.source}: {first.name}.{sig.name}: range must be symmetric and fit "
                f"{sig.length} signed bits"
            )

    # -- construction ---------------------------------------------------------------

    def _attr(self, msg: cantools.database.Message, name: str) -> object:
        attrs = msg.dbc.attributes if msg.dbc is not None else {}
        if name in attrs:
            return attrs[name].value
        definition = self.db.dbc.attribute_definitions.get(name) if self.db.dbc else None
        if definition is None:
            raise InputError(f"{self.source}: attribute {name!r} is not defined")
        return definition.default_value

    def _layout(self, msg: cantools.database.Message) -> Layout | None:
        where = f"{self.source}: message {msg.name}"
        names = {s.name: s for s in msg.signals}
        if "SampleIndex" in names:
            kind, nm, axes, suffixes = "sync", None, (), ()
        elif m := re.fullmatch(r"NM(\d+)_(\w+)", msg.name):
            nm = int(m[1])
            if "Reading" in names and m[2] in tuple(AXES):  # NM<k>_<A>: one axis
                axes, suffixes = (AXES.index(m[2]),), ("",)
            else:
                axes = tuple(a for a, c in enumerate(AXES) if f"Reading{c}" in names)
                suffixes = tuple(AXES[a] for a in axes)
            if not axes:
                return None  # an NM message without readings (e.g. a status frame)
            kind = "reading"
            if not 0 <= nm < N_NEWTONMETERS:
                raise InputError(f"{where}: newtonmeter {nm} outside 0..{N_NEWTONMETERS - 1}")
        else:
            return None  # other traffic may share the database; it is not ours
        definition = self.db.dbc.attribute_definitions.get("E2E_Profile") if self.db.dbc else None
        if definition is None:
            raise InputError(f"{self.source}: attribute 'E2E_Profile' is not defined")
        profile = definition.choices[int(self._attr(msg, "E2E_Profile"))]
        if profile not in ("P01", "P05"):
            raise InputError(f"{where}: E2E_Profile must be P01 or P05, not {profile!r}")
        for need in ("CRC", "Counter"):
            if need not in names:
                raise InputError(f"{where}: signal {need!r} missing")
        crc, ctr = names["CRC"], names["Counter"]
        width = 8 if profile == "P01" else 16
        if crc.length != width or crc.start % 8 or crc.byte_order != "little_endian":
            raise InputError(
                f"{where}: CRC must be a byte-aligned little-endian {width}-bit signal"
            )
        rs = tuple(f"Reading{s}" for s in suffixes)
        ss = tuple(f"Saturated{s}" for s in suffixes)
        iv = tuple(f"Invalid{s}" for s in suffixes)
        for s in rs + ss + iv:
            if s not in names:
                raise InputError(f"{where}: signal {s!r} missing")
        if bool(msg.is_fd) != (profile == "P05"):
            raise InputError(f"{where}: classic frames use P01 and FD frames P05")
        if msg.is_fd and msg.length not in FD_LENGTHS:
            raise InputError(f"{where}: {msg.length} bytes is not a CAN FD length")
        for s in (ctr, *(names[n] for n in rs + ss + iv)):
            if s.is_float:
                raise InputError(f"{where}: signal {s.name!r} must be an integer signal")
        if kind == "sync":
            order = ("Counter", "SampleIndex")
        else:
            order = ("Counter", *(n for trio in zip(rs, ss, iv, strict=True) for n in trio))
        return Layout(
            message=msg,
            kind=kind,
            newtonmeter=nm,
            axes=axes,
            e2e_profile=profile,
            data_id=int(self._attr(msg, "E2E_DataID")),
            max_delta=int(self._attr(msg, "E2E_MaxDeltaCounter")),
            modulus=int(ctr.maximum) + 1,
            crc_byte=crc.start // 8,
            reading_signals=rs,
            saturated_signals=ss,
            invalid_signals=iv,
            brs=bool(int(self._attr(msg, "CANFD_BRS"))) if msg.is_fd else False,
            index_max=int(names["SampleIndex"].maximum) if kind == "sync" else 0,
            fields=tuple(_field(names[n], int(msg.length)) for n in order),
            scales=tuple((float(names[n].scale), float(names[n].offset)) for n in rs),
            crc=crc_function(profile, int(self._attr(msg, "E2E_DataID")), crc.start // 8,
                             fresh=kind == "reading"),
        )

    def select(self, sync: str, readings: Sequence[str]) -> FrameSet:
        """The messages of one sample period, checked against the data path's rules.

        Parameters
        ----------
        sync : str
            Name of the SYNC message.
        readings : sequence of str
            Names of the reading messages, in sending order.

        Returns
        -------
        FrameSet
            The same object for the same names.

        Raises
        ------
        InputError
            A name the DBC lacks or of the wrong kind; readings that do not carry
            newtonmeters 0..3 x axes X, Y, Z exactly once; counter ranges or frame
            formats (classic/FD) that differ; a SYNC that would not win arbitration
            against every reading (the receiver relies on it arriving first).
        """
        key = (sync, tuple(readings))
        if key in self._sets:
            return self._sets[key]
        where = f"{self.source}: profile SYNC {sync}"

        def get(name: str, kind: str) -> Layout:
            lay = self.layouts.get(name)
            if lay is not None and lay.kind == kind:
                return lay
            if lay is None and not any(m.name == name for m in self.db.messages):
                raise InputError(f"{self.source}: message {name} missing")
            # the message is there but is not recognized as this kind: say what it lacks
            why = ("signal 'SampleIndex' missing" if kind == "sync" else
                   "no Reading signals (and its name is not NM<k>_...)")
            raise InputError(f"{self.source}: message {name}: {why}")

        s = get(sync, "sync")
        rs = tuple(get(n, "reading") for n in readings)
        covered = sorted((lay.newtonmeter, a) for lay in rs for a in lay.axes)
        if covered != [(k, a) for k in range(N_NEWTONMETERS) for a in range(3)]:
            raise InputError(f"{where}: reading messages must cover newtonmeters 0..3 x "
                             "axes X, Y, Z exactly once")
        if any(lay.fd != s.fd for lay in rs):
            raise InputError(f"{where}: messages mix classic and CAN FD frames")
        if any(lay.modulus != s.modulus for lay in rs):
            raise InputError(f"{where}: counter ranges differ within a profile")
        if any((lay.extended, lay.frame_id) <= (s.extended, s.frame_id) for lay in rs):
            raise InputError(f"{where}: the SYNC must have the lowest frame ID of its "
                             "profile (it must win arbitration against every reading)")
        out = FrameSet(sync=s, readings=rs, fd=s.fd, modulus=s.modulus,
                       members=frozenset((s, *rs)))
        self._sets[key] = out
        return out

    # -- queries -------------------------------------------------------------------

    def checked_read(self, layout: Layout) -> Callable[..., tuple | None]:
        """The receiver's per-frame read of one message: :meth:`decode`'s accept case.

        Returns
        -------
        callable
            For a payload of the message's length. A SYNC's ``checked(data)`` gives
            ``(counter, index)``. A reading message's ``checked(data, index_of)``,
            with ``index_of`` a mapping counter -> the sample index a reading with
            that counter is taken to be of (the receiver's open samples), gives
            ``(counter, k, values)``: ``k = index_of[counter]``, values in m/s^2 per
            carried axis, as :meth:`decode` gives them; its CRC is checked with k's
            freshness value (:mod:`gradnav.bus.e2e`), as ``decode(msg, index=k)`` does.
            Either when :meth:`decode` would accept the frame and no status bit is
            set; None otherwise, or when ``index_of`` lacks the counter (then
            :meth:`decode` tells why, or gives the status bits). The message's ID,
            format and length are the caller's to check.
        """
        fn = self._checked.get(layout)
        if fn is None:
            crc = _field(layout.message.get_signal_by_name("CRC"), layout.length)
            reading = layout.kind == "reading"
            fn = self._checked[layout] = _compile_checked_read(
                layout.fields, crc, CRC_BYTES[layout.e2e_profile], layout.crc_byte,
                layout.slots if reading else (), layout.scales, layout.modulus,
                self.raw_max, body_crc_function(layout.e2e_profile, layout.data_id,
                                                fresh=reading))
        return fn

    def layout_for(self, msg: can.Message) -> Layout | None:
        """Return the DBC message a frame's ID names, or None."""
        return (self._ext if msg.is_extended_id else self._std).get(msg.arbitration_id)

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

    def _quantize_sample(self, specific_force: ArrayLike, saturated: ArrayLike | None,
                         invalid: ArrayLike | None) -> tuple[Sequence[int], Sequence[int],
                                                             Sequence[int]]:
        """Raw readings and status bits of one sample, flat (k * 3 + a) Python ints."""
        x = np.asarray(specific_force, dtype=np.float64)
        if x.shape != (N_NEWTONMETERS, 3):
            raise ValueError(f"specific_force: shape must be (4, 3), got {x.shape}")
        sat_in = _flags(saturated, "saturated")
        inv = _flags(invalid, "invalid")
        lsb, top = self.lsb, self.raw_max
        try:
            # Python's round() of a float is numpy's rint (half to even) as an exact int.
            raw = [round(v / lsb) for v in x.ravel().tolist()]
        except (ValueError, OverflowError):  # NaN or an infinite quotient
            raw = None
        if raw is not None and -top <= min(raw) and max(raw) <= top:
            return raw, sat_in, inv
        nan = np.isnan(x).ravel()
        bad = nan & ~np.asarray(inv, dtype=bool)
        if bad.any():
            j = int(np.argmax(bad))
            raise ValueError(f"specific_force[{j // 3}, {j % 3}] is NaN: mark it "
                             "invalid=True to send it as invalid")
        _, q, clamp = self.quantize(x)
        sat = (np.asarray(sat_in, dtype=bool) | clamp.ravel()).astype(int).tolist()
        return q.ravel().tolist(), sat, inv

    # -- encoding ------------------------------------------------------------------

    def encode_sample(
        self,
        index: int,
        specific_force: ArrayLike,
        frames: FrameSet,
        *,
        saturated: ArrayLike | None = None,
        invalid: ArrayLike | None = None,
        timestamp: float = 0.0,
        channel: str | int | None = None,
    ) -> list[can.Message]:
        """Frames of one sample period, SYNC first.

        Parameters
        ----------
        index : int
            Sample index k >= 0 (time k h); at most the DBC's ``SampleIndex`` maximum.
        specific_force : array_like, shape (4, 3)
            Newtonmeter k = 0..3, axis x, y, z, m/s^2. Quantized to the LSB;
            values beyond ±(2^47 - 1) LSB (including ±inf) are clamped and flagged
            saturated.
        frames : FrameSet
            The messages to send (a profile's :attr:`~gradnav.bus.profiles.FrameProfile.frames`).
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
            ``frames.frames_per_sample`` messages: the SYNC, then the readings.

        Raises
        ------
        ValueError
            On a wrong shape, a negative or too large index, or an unmarked NaN.
        """
        sync = frames.sync
        if not isinstance(index, (int, np.integer)) or not 0 <= index <= sync.index_max:
            raise ValueError(f"index: must be an integer in 0..{sync.index_max}, got {index!r}")
        raw, sat, inv = self._quantize_sample(specific_force, saturated, invalid)
        index = int(index)
        counter = index % frames.modulus
        # can.Message by position (_MESSAGE_ARGS): keywords cost twice the construction.
        # Frames made here are sent: is_rx False (logs mark them "Tx").
        msg = can.Message
        out = [msg(timestamp, sync.frame_id, sync.extended, False, False, channel, None,
                   sync.encode(counter, index), sync.fd, False, sync.brs)]
        fresh = index // frames.modulus  # the freshness value a reading's CRC covers
        for lay in frames.readings:
            out.append(msg(timestamp, lay.frame_id, lay.extended, False, False, channel, None,
                           lay.encode(counter, raw, sat, inv, fresh), lay.fd, False, lay.brs))
        return out

    # -- decoding ------------------------------------------------------------------

    def decode(self, msg: can.Message, frames: FrameSet | None = None,
               index: int | None = None) -> Sync | Reading:
        """Decode one frame with every check the data path needs.

        Parameters
        ----------
        msg : can.Message
            Any frame.
        frames : FrameSet, optional
            If given, data-path frames of this DBC outside it raise ``WRONG_PROFILE``.
        index : int, optional
            The sample a reading frame is taken to belong to: its CRC covers the
            sample's freshness value (:mod:`gradnav.bus.e2e`), so it is checked only when
            the sample is named. None: a reading's CRC is *not* checked here (the
            receiver checks it with :meth:`Layout.crc_ok` once the counter names the
            sample). A SYNC carries its index and is always checked.

        Returns
        -------
        Sync or Reading

        Raises
        ------
        FrameError
            With the reason: error/remote frame, unknown ID, FD or ID-format flag
            mismatch, wrong length (no excess or truncation allowed), another profile's
            frame, bad CRC, counter outside its range, SYNC counter inconsistent with
            its index, reading outside the DBC range.
        """
        if msg.is_error_frame:
            raise FrameError(Reason.ERROR_FRAME, "error frame")
        if msg.is_remote_frame:
            raise FrameError(Reason.REMOTE_FRAME, f"remote frame 0x{msg.arbitration_id:X}")
        lay = (self._ext if msg.is_extended_id else self._std).get(msg.arbitration_id)
        if lay is None:
            raise FrameError(Reason.UNKNOWN_ID, f"ID 0x{msg.arbitration_id:X} is not in the DBC")
        if bool(msg.is_fd) != lay.fd:
            raise FrameError(Reason.WRONG_FORMAT,
                             f"{lay.name}: is_fd={bool(msg.is_fd)}, DBC says {lay.fd}", lay)
        data = msg.data if msg.data is not None else b""
        if len(data) != lay.length:
            raise FrameError(Reason.WRONG_LENGTH,
                             f"{lay.name}: {len(data)} bytes, DBC says {lay.length}", lay)
        if frames is not None and lay not in frames.members:
            raise FrameError(Reason.WRONG_PROFILE,
                             f"{lay.name} is not one of the profile's messages", lay)
        if lay.kind == "sync":
            crc, counter, index = lay.read(data)
        else:
            crc, counter, readings, values, saturated, invalid = lay.read(data)
        if lay.kind == "sync":
            if crc != lay.crc(data):
                raise FrameError(Reason.BAD_CRC, f"{lay.name}: CRC mismatch", lay)
        elif index is not None and crc != lay.crc(data, index // lay.modulus):
            raise FrameError(Reason.BAD_CRC, f"{lay.name}: CRC mismatch in sample {index}", lay)
        if counter >= lay.modulus:
            raise FrameError(Reason.BAD_COUNTER,
                             f"{lay.name}: counter {counter} outside 0..{lay.modulus - 1}", lay)
        if lay.kind == "sync":
            if index % lay.modulus != counter:
                raise FrameError(Reason.COUNTER_MISMATCH,
                                 f"{lay.name}: counter {counter} != index {index} mod "
                                 f"{lay.modulus}", lay)
            return _new_tuple(Sync, (lay, counter, index))
        top = self.raw_max
        if max(readings) > top or min(readings) < -top:
            i = next(i for i, r in enumerate(readings) if abs(r) > top)
            raise FrameError(Reason.OUT_OF_RANGE,
                             f"{lay.name}.{lay.reading_signals[i]}: raw {readings[i]}", lay)
        # tuple.__new__: a NamedTuple without its Python-level __new__ (per-frame path)
        return _new_tuple(Reading, (lay, counter, values, saturated, invalid))


def _flags(arr: ArrayLike | None, name: str) -> Sequence[int]:
    """Status bits of one sample as flat Python ints (k * 3 + a)."""
    if arr is None:
        return _NO_FLAGS
    out = np.asarray(arr, dtype=bool)
    if out.shape != (N_NEWTONMETERS, 3):
        raise ValueError(f"{name}: shape must be (4, 3), got {out.shape}")
    return out.ravel().astype(int).tolist()


def packaged_dbc() -> str:
    """Path of the packaged DBC, ``gradnav/data/gradnav.dbc``."""
    return str(resources.files("gradnav.data").joinpath("gradnav.dbc"))


@cache
def _codec(source: str | None) -> FrameCodec:
    return FrameCodec(source)


def codec_for(dbc_path: str | PathLike[str] | None = None) -> FrameCodec:
    """The codec of a DBC file (None: the packaged one), loaded once per path."""
    return _codec(None if dbc_path is None else fspath(dbc_path))


def default_codec() -> FrameCodec:
    """Return the codec of the packaged DBC (loaded once)."""
    return _codec(None)


def quantize(specific_force: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`FrameCodec.quantize` of the packaged DBC."""
    return default_codec().quantize(specific_force)
