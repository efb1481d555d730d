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
int), written out per message by :mod:`gradnav.bus.packing`, so the codec never calls
cantools' encode or decode per frame. ``test_codec.py``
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
from gradnav.bus.dbc import E2EHeader, e2e_header
from gradnav.bus.packing import Field, compile_checked_read, compile_codec, signal_field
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
    e2e : gradnav.bus.dbc.E2EHeader
        The message's E2E description; its fields are copied here as ``e2e_profile``,
        ``data_id``, ``max_delta``, ``modulus``, ``crc_byte`` and ``brs`` (read on every
        frame: a plain attribute is faster).
    reading_signals, saturated_signals, invalid_signals : tuple of str
        Signal names per carried axis.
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
    e2e: E2EHeader
    reading_signals: tuple[str, ...]
    saturated_signals: tuple[str, ...]
    invalid_signals: tuple[str, ...]
    index_max: int
    fields: tuple[Field, ...] = field(repr=False)
    scales: tuple[tuple[float, float], ...] = field(repr=False)
    #: crc(data) of a SYNC, crc(data, F) of a reading (F: the sample's freshness value,
    #: :func:`gradnav.bus.e2e.freshness`): the E2E CRC of a whole payload.
    crc: Callable[..., int] = field(repr=False)
    # copies of message and E2E attributes read on every frame (a plain attribute is
    # faster)
    e2e_profile: Literal["P01", "P05"] = field(init=False)
    data_id: int = field(init=False)
    max_delta: int = field(init=False)
    modulus: int = field(init=False)
    crc_byte: int = field(init=False)
    brs: bool = field(init=False)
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
    #: read(data) -> tuple: what decoding needs of a payload (see ``compile_codec``).
    read: Callable[[bytes | bytearray], tuple] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        msg, put = self.message, object.__setattr__
        e2e = self.e2e
        for name, value in (("e2e_profile", e2e.profile), ("data_id", e2e.data_id),
                            ("max_delta", e2e.max_delta), ("modulus", e2e.modulus),
                            ("crc_byte", e2e.crc_byte), ("brs", e2e.brs)):
            put(self, name, value)
        put(self, "name", msg.name)
        put(self, "frame_id", int(msg.frame_id))
        put(self, "extended", bool(msg.is_extended_frame))
        put(self, "fd", bool(msg.is_fd))
        put(self, "length", int(msg.length))
        # flat (newtonmeter, axis) positions k * 3 + a of the readings carried
        put(self, "slots", tuple((self.newtonmeter or 0) * 3 + a for a in self.axes))
        put(self, "big", any(f.big for f in self.fields))
        slots = self.slots if self.kind == "reading" else ()
        crc = signal_field(self.message.get_signal_by_name("CRC"), self.length)
        code = compile_codec(self.fields, crc, self.length, slots, self.scales,
                        e2e.body_crc_function(fresh=self.kind == "reading"))
        for name in ("pack", "unpack", "encode", "read"):
            put(self, name, code[name])

    def stored_crc(self, data: bytes | bytearray) -> int:
        """CRC value carried in ``data``."""
        return self.e2e.stored_crc(data)

    def crc_ok(self, data: bytes | bytearray, index: int) -> bool:
        """Whether ``data`` carries the E2E CRC of this message in sample ``index``."""
        if self.kind == "reading":
            return self.stored_crc(data) == self.crc(data, index // self.modulus)
        return self.stored_crc(data) == self.crc(data)

    def put_crc(self, data: bytearray, index: int = 0) -> None:
        """Write the E2E CRC (of sample ``index``, for a reading) into ``data`` in place."""
        crc = self.crc(data, index // self.modulus) if self.kind == "reading" else self.crc(data)
        self.e2e.put_crc(data, crc)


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
        except cantools.database.Error as exc:  # a parse error, or a strict check failed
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
        e2e = e2e_header(self.db, msg, self.source)  # the E2E rules: gradnav.bus.e2e
        ctr = names["Counter"]
        rs = tuple(f"Reading{s}" for s in suffixes)
        ss = tuple(f"Saturated{s}" for s in suffixes)
        iv = tuple(f"Invalid{s}" for s in suffixes)
        for s in rs + ss + iv:
            if s not in names:
                raise InputError(f"{where}: signal {s!r} missing")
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
            e2e=e2e,
            reading_signals=rs,
            saturated_signals=ss,
            invalid_signals=iv,
            index_max=int(names["SampleIndex"].maximum) if kind == "sync" else 0,
            fields=tuple(signal_field(names[n], int(msg.length)) for n in order),
            scales=tuple((float(names[n].scale), float(names[n].offset)) for n in rs),
            crc=e2e.crc_function(fresh=kind == "reading"),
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
            crc = signal_field(layout.message.get_signal_by_name("CRC"), layout.length)
            reading = layout.kind == "reading"
            fn = self._checked[layout] = compile_checked_read(
                layout.fields, crc, layout.e2e.crc_bytes, layout.crc_byte,
                layout.slots if reading else (), layout.scales, layout.modulus,
                self.raw_max, layout.e2e.body_crc_function(fresh=reading))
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
            raise InputError(f"specific_force: shape must be (4, 3), got {x.shape}")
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
            raise InputError(f"specific_force[{j // 3}, {j % 3}] is NaN: mark it "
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
        InputError
            On a wrong shape, a negative or too large index, or an unmarked NaN.
        """
        sync = frames.sync
        if not isinstance(index, (int, np.integer)) or not 0 <= index <= sync.index_max:
            raise InputError(f"index: must be an integer in 0..{sync.index_max}, got {index!r}")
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
        raise InputError(f"{name}: shape must be (4, 3), got {out.shape}")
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
