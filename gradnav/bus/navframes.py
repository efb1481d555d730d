"""The navigator's answer on the bus: :class:`~gradnav.solution.NavSolution` <-> CAN frames.

A navigator publishes one :class:`~gradnav.solution.NavSolution` per *epoch* (10 Hz by
default); :class:`NavEncoder` turns it into the frames of one epoch and
:class:`NavDecoder` turns frames back into solutions, on a bus it may share with the
readings. Which DBC messages carry an epoch is the frame profile's choice
(:attr:`gradnav.bus.profiles.FrameProfile.nav_messages`, read by :func:`nav_frames_of`);
every ID, length, scale, range, E2E profile, Data ID and counter range is read from the
DBC, as :mod:`gradnav.bus.frames` does for the readings.

Messages
--------
The navigator messages of a profile carry these signals, each exactly once, besides a
``Counter`` and a ``CRC`` in every message:

``NavSampleIndex``
    The sample index k the answer refers to. Its message is the epoch's *head*: it is
    sent first, so it must have the lowest frame ID of the profile's navigator messages.
``Status``
    :class:`~gradnav.solution.NavStatus`, through the DBC's value table (its names,
    case aside, are the enum's: the raw numbers come from the DBC).
``Azimuth``, ``Pitch``, ``Roll``
    Degrees (:class:`~gradnav.solution.NavSolution`'s angles).
``SigmaVertical``, ``SigmaAzimuth``
    arcsec and arcmin.
``RateX``, ``RateY``, ``RateZ``
    Angular velocity in body axes, s^-1.

The packaged profiles: ``classic`` sends ``NAV_STATUS`` (head: k and the status), then
``NAV_AZIMUTH``, ``NAV_PITCH``, ``NAV_ROLL``, ``NAV_SIGMA``, ``NAV_RATE_X`` ..
``NAV_RATE_Z`` (8 bytes each, E2E P01); ``fd`` one 48-byte ``NAV_FD`` (E2E P05).

Tying an epoch together
-----------------------
Every frame of epoch n carries the counter ``n mod M`` (M: the DBC's counter range, 15
for P01, 256 for P05). The head carries k in full and keeps the plain E2E CRC (as a
SYNC does); the CRC of every other frame also covers k as an implicit header after the
Data ID, exactly as a reading's CRC covers its freshness value (:mod:`gradnav.bus.e2e`:
P01 ``k mod 2^8``, P05 ``k mod 2^16``). A frame is taken into the open epoch only if
its counter is the head's and its CRC holds for the head's k: a frame of another epoch
with the same counter fails its CRC whenever the two sample indices differ mod 2^8
(P01), always (the CRC inputs differ in one byte, a burst CRC-8 detects).

Quantization and saturation
---------------------------
Every value is rounded to its LSB (round half to even), then:

* azimuth wraps into [0, 360) and roll into (-180, 180] (an angle); a pitch beyond the
  DBC range (more than half an LSB outside [-90, 90]) is a ``ValueError``;
* a sigma is clamped at the signal's top value, which means "that much or more, or
  unknown": an infinite or NaN sigma is sent as the top value, and the top value is
  decoded as ``inf``; so a sigma from ``(top - 0.5) LSB`` up is decoded as ``inf``.
  A negative sigma is a ``ValueError``;
* a rate is clamped to the DBC range (±(2^47 - 1) LSB), ±inf included;
* without an attitude (``INITIALISING``, ``FAULT``) NaN angles and rates are sent as
  0; with one they are a ``ValueError``.

:meth:`NavEncoder.quantize` gives the solution exactly as a decoder will read it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache
from typing import TYPE_CHECKING, Literal

import can
import cantools
import numpy as np

from gradnav.bus.dbc import E2EHeader, e2e_header
from gradnav.bus.e2e import E2EChecker, E2EStatus
from gradnav.bus.profiles import DEFAULT, FrameProfile, get_profile
from gradnav.exceptions import InputError
from gradnav.solution import NavSolution, NavStatus

if TYPE_CHECKING:
    from collections.abc import Callable

__all__ = [
    "QUANTITIES",
    "STATS_KEYS",
    "NavDecoder",
    "NavEncoder",
    "NavFrameSet",
    "NavMessage",
    "nav_frame_set",
    "nav_frames_of",
]

INDEX = "NavSampleIndex"
STATUS = "Status"
ANGLES = ("Azimuth", "Pitch", "Roll")
SIGMAS = ("SigmaVertical", "SigmaAzimuth")
RATES = ("RateX", "RateY", "RateZ")
#: Every signal an epoch carries, besides each message's Counter and CRC.
QUANTITIES = (INDEX, STATUS, *ANGLES, *SIGMAS, *RATES)

#: The keys of :attr:`NavDecoder.stats`.
STATS_KEYS = (
    "frames",  # navigator frames fed (other frames are "ignored")
    "ignored",  # frames that are not navigator frames of the profile (readings, ...)
    "epochs",  # solutions returned
    "used",  # frames of the returned epochs
    "pending",  # frames of the open epoch
    "dropped",  # frames of epochs dropped as incomplete
    "incomplete",  # epochs dropped: a new head (or flush) before all their frames came
    "bad_crc",  # CRC fails (a data frame: for the open epoch's k)
    "bad_counter",  # counter outside 0..M-1
    "wrong_counter",  # data frame whose counter is not the open epoch's
    "no_status",  # data frame with no open epoch (its head lost)
    "behind_bad_head",  # data frame after a rejected head, not of the open epoch
    "duplicate",  # data frame of a message the open epoch already has
    "stale",  # head whose sample index is not above the newest head's
    "bad_value",  # status not in the value table, or a value outside the DBC range
    "wrong_format",  # FD, extended-ID or remote flag differs from the DBC
    "wrong_length",
    "counter_jumps",  # heads whose counter did not advance by 1 (repeated or jumped)
    "epochs_skipped",  # epochs the heads' counters say were lost (steps 2..MaxDelta)
)
_REJECTS = ("bad_crc", "bad_counter", "wrong_counter", "no_status", "behind_bad_head",
            "duplicate", "stale", "bad_value", "wrong_format", "wrong_length")


@dataclass(frozen=True)
class _Signal:
    """One quantity's signal: ``value = raw * scale + offset``, raw in [lo, hi]."""

    name: str
    scale: float
    offset: float
    lo: int
    hi: int


@dataclass(frozen=True, eq=False)
class NavMessage:
    """One navigator DBC message as the encoder and decoder use it (all from the DBC).

    Attributes
    ----------
    message : cantools.database.Message
    name : str
    frame_id : int
    extended, fd : bool
        ID format, CAN FD.
    e2e : gradnav.bus.dbc.E2EHeader
        The message's E2E description (profile, Data ID, max delta, counter range M,
        CRC byte, bit-rate switch), copied here as ``e2e_profile``, ``data_id``,
        ``max_delta``, ``modulus``, ``crc_byte`` and ``brs``.
    length : int
        Payload bytes.
    head : bool
        Carries ``NavSampleIndex`` (and keeps the plain CRC).
    quantities : tuple of str
        The signals of :data:`QUANTITIES` it carries.
    """

    message: cantools.database.Message
    name: str
    frame_id: int
    extended: bool
    fd: bool
    e2e: E2EHeader
    length: int
    head: bool
    quantities: tuple[str, ...]
    #: crc(data) of the head, crc(data, k) of the others: the E2E CRC of a payload.
    crc: Callable[..., int] = field(repr=False)
    e2e_profile: Literal["P01", "P05"] = field(init=False)
    data_id: int = field(init=False)
    max_delta: int = field(init=False)
    modulus: int = field(init=False)
    crc_byte: int = field(init=False)
    brs: bool = field(init=False)

    def __post_init__(self) -> None:
        e2e, put = self.e2e, object.__setattr__
        for name, value in (("e2e_profile", e2e.profile), ("data_id", e2e.data_id),
                            ("max_delta", e2e.max_delta), ("modulus", e2e.modulus),
                            ("crc_byte", e2e.crc_byte), ("brs", e2e.brs)):
            put(self, name, value)

    def stored_crc(self, data: bytes | bytearray) -> int:
        """The CRC a payload carries."""
        return self.e2e.stored_crc(data)

    def crc_ok(self, data: bytes | bytearray, index: int) -> bool:
        """Whether ``data`` carries this message's CRC for an epoch about sample ``index``."""
        want = self.crc(data) if self.head else self.crc(data, index)
        return self.stored_crc(data) == want


@dataclass(frozen=True, eq=False)
class NavFrameSet:
    """The navigator messages of one profile, checked (see :func:`nav_frame_set`).

    Attributes
    ----------
    messages : tuple of NavMessage
        The head first, then the others in sending order.
    fd : bool
    modulus : int
        Counter range, the same for every message.
    signals : dict of str to _Signal
        Scale, offset and raw range of every quantity.
    status_raw : dict of NavStatus to int
        The raw ``Status`` of each status, from the DBC's value table.
    """

    messages: tuple[NavMessage, ...]
    fd: bool
    modulus: int
    signals: dict[str, _Signal] = field(repr=False)
    status_raw: dict[NavStatus, int] = field(repr=False)

    @property
    def head(self) -> NavMessage:
        """The message that carries the sample index (sent first)."""
        return self.messages[0]

    @property
    def frames_per_epoch(self) -> int:
        """Frames of one epoch."""
        return len(self.messages)


def nav_frame_set(db: cantools.database.Database, names: Sequence[str],
                  source: str) -> NavFrameSet:
    """Check and describe the navigator messages ``names`` of a DBC.

    Parameters
    ----------
    db : cantools.database.Database
        The DBC (a profile's ``codec.db``).
    names : sequence of str
        Message names; the one carrying ``NavSampleIndex`` must have the lowest frame ID.
    source : str
        The DBC's path, for messages.

    Returns
    -------
    NavFrameSet

    Raises
    ------
    InputError
        A name the DBC lacks; a quantity missing or carried twice; a message without
        ``Counter``/``CRC`` or with a CRC that is not byte-aligned little-endian 8 (P01)
        or 16 (P05) bits; classic and FD mixed, or an FD frame without P05 / a classic one
        without P01; counter ranges that differ; a head that would not win arbitration;
        a float signal; a ``Status`` value table without every NavStatus.
    """
    by_name = {m.name: m for m in db.messages}
    found: dict[str, NavMessage] = {}
    signals: dict[str, _Signal] = {}
    status_raw: dict[NavStatus, int] = {}
    for name in names:
        msg = by_name.get(name)
        where = f"{source}: message {name}"
        if msg is None:
            raise InputError(f"{source}: message {name} missing")
        sigs = {s.name: s for s in msg.signals}
        e2e = e2e_header(db, msg, source)  # the E2E rules: gradnav.bus.e2e
        carried = tuple(q for q in QUANTITIES if q in sigs)
        for q in carried:
            s = sigs[q]
            if s.is_float or s.minimum is None or s.maximum is None:
                raise InputError(f"{where}: signal {q!r} must be an integer signal with "
                                 "a range")
            if q in signals:
                raise InputError(f"{where}: signal {q!r} is carried twice")
            lo, hi = (round((v - s.offset) / s.scale) for v in (s.minimum, s.maximum))
            bits = (-(1 << s.length - 1), (1 << s.length - 1) - 1) if s.is_signed else (
                0, (1 << s.length) - 1)
            if not bits[0] <= lo <= hi <= bits[1]:
                raise InputError(f"{where}: signal {q!r}: range [{s.minimum}|{s.maximum}] "
                                 f"does not fit its {s.length} bits")
            signals[q] = _Signal(q, float(s.scale), float(s.offset), lo, hi)
            if q == STATUS:
                status_raw = _status_table(s, where)
        head = INDEX in carried
        found[name] = NavMessage(
            message=msg, name=name, frame_id=int(msg.frame_id),
            extended=bool(msg.is_extended_frame), fd=bool(msg.is_fd), e2e=e2e,
            length=int(msg.length), head=head, quantities=carried,
            crc=e2e.crc_function(fresh=not head))
    where = f"{source}: navigator messages {', '.join(names)}"
    missing = [q for q in QUANTITIES if q not in signals]
    if not names or missing:
        raise InputError(f"{where}: signal(s) {', '.join(missing)} missing")
    msgs = [found[n] for n in names]
    (head,) = (m for m in msgs if m.head)
    if any((m.extended, m.frame_id) <= (head.extended, head.frame_id)
           for m in msgs if m is not head):
        raise InputError(f"{where}: the message carrying {INDEX} ({head.name}) must have "
                         "the lowest frame ID (it must be sent first)")
    if len({m.fd for m in msgs}) != 1:
        raise InputError(f"{where}: messages mix classic and CAN FD frames")
    if len({m.modulus for m in msgs}) != 1:
        raise InputError(f"{where}: counter ranges differ")
    ordered = (head, *(m for m in msgs if m is not head))
    return NavFrameSet(messages=ordered, fd=head.fd, modulus=head.modulus, signals=signals,
                       status_raw=status_raw)


@cache
def nav_frames_of(profile: FrameProfile) -> NavFrameSet:
    """The navigator messages of a frame profile, checked (:func:`nav_frame_set`).

    Parameters
    ----------
    profile : FrameProfile
        Its :attr:`~gradnav.bus.profiles.FrameProfile.nav_messages` are read from its
        DBC once (the result is cached per profile).

    Raises
    ------
    InputError
        If the profile names none (it cannot carry navigator answers), or they are
        inconsistent.
    """
    if not profile.nav_messages:
        raise InputError(f"frame profile {profile.name!r} has no navigator messages "
                         "(nav_messages): it cannot carry a navigator's answers")
    try:
        return nav_frame_set(profile.codec.db, profile.nav_messages, profile.codec.source)
    except InputError as exc:
        raise InputError(f"frame profile {profile.name!r}: {exc}") from None


def _status_table(sig: cantools.database.Signal, where: str) -> dict[NavStatus, int]:
    """NavStatus -> raw, from the signal's value table (names compared case aside)."""
    names = {str(name).upper(): int(raw) for raw, name in (sig.choices or {}).items()}
    lacking = [s.name for s in NavStatus if s.name not in names]
    if lacking:
        raise InputError(f"{where}: the value table of {sig.name!r} lacks "
                         f"{', '.join(lacking)}")
    return {s: names[s.name] for s in NavStatus}


# --------------------------------------------------------------------------- encoder


def _finite_or_zero(value: float, name: str, has_attitude: bool) -> float:
    value = float(value)
    if math.isfinite(value):
        return value
    if math.isnan(value) and not has_attitude:
        return 0.0  # no attitude: the angles and rates mean nothing
    if math.isnan(value):
        raise ValueError(f"{name}: NaN with status that has an attitude")
    return value  # +-inf: clamped by the caller where that is allowed


class NavEncoder:
    """The frames of a navigator's answers, one epoch per call.

    Parameters
    ----------
    profile : str or FrameProfile
        A frame profile with navigator messages (:attr:`FrameProfile.nav_messages`);
        by default the default profile (``classic``).
    first_epoch : int
        Number of the first epoch (its counter is ``first_epoch mod M``).

    Raises
    ------
    InputError
        If the profile has no navigator messages or its DBC's are inconsistent.
    """

    def __init__(self, profile: str | FrameProfile = DEFAULT, *, first_epoch: int = 0
                 ) -> None:
        self.profile = get_profile(profile)
        self.frames: NavFrameSet = nav_frames_of(self.profile)
        #: Number of the next epoch encode makes.
        self.epoch = int(first_epoch)

    def raw(self, sol: NavSolution) -> dict[str, int]:
        """The raw value of every quantity of :data:`QUANTITIES` for ``sol``.

        Raises
        ------
        ValueError
            On a sample index outside the DBC range, a NaN where there is an attitude, a
            pitch outside its range, a negative sigma or a rate of the wrong shape.
        """
        sig = self.frames.signals
        out: dict[str, int] = {}
        k = sol.sample
        s = sig[INDEX]
        if not isinstance(k, (int, np.integer)) or not s.lo <= k <= s.hi:
            raise ValueError(f"sample: must be an integer in {s.lo}..{s.hi}, got {k!r}")
        out[INDEX] = int(k)
        status = NavStatus(sol.status)
        out[STATUS] = self.frames.status_raw[status]
        att = sol.has_attitude
        for name, value in zip(ANGLES, (sol.azimuth_deg, sol.pitch_deg, sol.roll_deg),
                               strict=True):
            s = sig[name]
            v = _finite_or_zero(value, f"{name.lower()}_deg", att)
            if not math.isfinite(v):
                raise ValueError(f"{name.lower()}_deg: must be finite, got {v}")
            r = round((v - s.offset) / s.scale)
            if name == "Pitch":
                if not s.lo <= r <= s.hi:
                    raise ValueError(f"pitch_deg: {v} outside the DBC range "
                                     f"[{s.lo * s.scale + s.offset}, {s.hi * s.scale + s.offset}]")
            else:
                turn = round(360.0 / s.scale)
                # azimuth into [lo, lo + turn), roll into (hi - turn, hi]
                r = s.lo + (r - s.lo) % turn if name == "Azimuth" else s.hi - (s.hi - r) % turn
                if not s.lo <= r <= s.hi:
                    raise ValueError(f"{name}: the DBC range does not hold a full turn")
            out[name] = r
        for name, value in zip(SIGMAS, (sol.sigma_vertical_arcsec, sol.sigma_azimuth_arcmin),
                               strict=True):
            s, v = sig[name], float(value)
            if v < 0:
                raise ValueError(f"{name}: must be >= 0, got {v}")
            # inf, NaN (unknown) and anything at or above the top value: the top value
            out[name] = s.hi if not math.isfinite(v) else min(s.hi, round((v - s.offset) /
                                                                       s.scale))
        rate = np.asarray(sol.rate, dtype=np.float64)
        if rate.shape != (3,):
            raise ValueError(f"rate: shape must be (3,), got {rate.shape}")
        for name, value in zip(RATES, rate.tolist(), strict=True):
            s = sig[name]
            v = _finite_or_zero(value, "rate", att)
            q = (v - s.offset) / s.scale
            out[name] = s.hi if q >= s.hi else s.lo if q <= s.lo else round(q)
        return out

    def quantize(self, sol: NavSolution) -> NavSolution:
        """``sol`` as the bus carries it: what :class:`NavDecoder` returns for it."""
        return _solution(self.frames, self.raw(sol))

    def encode(self, sol: NavSolution, *, timestamp: float = 0.0,
               channel: str | int | None = None) -> list[can.Message]:
        """The frames of one epoch, head first; the epoch counter then advances.

        Parameters
        ----------
        sol : NavSolution
            The answer (quantized as :meth:`raw` says).
        timestamp : float
            Put on every returned message, s.
        channel : str or int, optional
            Put on every returned message.

        Returns
        -------
        list of can.Message
            ``frames.frames_per_epoch`` messages, with counter ``epoch mod M``.

        Raises
        ------
        ValueError
            See :meth:`raw`.
        """
        raw = self.raw(sol)
        counter = self.epoch % self.frames.modulus
        k = raw[INDEX]
        out = []
        for lay in self.frames.messages:
            values = {q: raw[q] for q in lay.quantities}
            values["Counter"], values["CRC"] = counter, 0
            data = bytearray(lay.message.encode(values, scaling=False, strict=False))
            lay.e2e.put_crc(data, lay.crc(data) if lay.head else lay.crc(data, k))
            out.append(can.Message(timestamp=timestamp, arbitration_id=lay.frame_id,
                                   is_extended_id=lay.extended, is_fd=lay.fd,
                                   bitrate_switch=lay.brs, data=data, channel=channel,
                                   is_rx=False))
        self.epoch += 1
        return out


def _solution(frames: NavFrameSet, raw: dict[str, int]) -> NavSolution:
    """The NavSolution of raw values (a sigma's top value is inf)."""
    sig = frames.signals

    def value(name: str) -> float:
        s = sig[name]
        return raw[name] * s.scale + s.offset

    status = next(st for st, r in frames.status_raw.items() if r == raw[STATUS])
    sv, sa = (math.inf if raw[n] >= sig[n].hi else value(n) for n in SIGMAS)
    return NavSolution(raw[INDEX], status, value("Azimuth"), value("Pitch"), value("Roll"),
                       sigma_vertical_arcsec=sv, sigma_azimuth_arcmin=sa,
                       rate=np.array([value(n) for n in RATES]))


# --------------------------------------------------------------------------- decoder


@dataclass
class _Epoch:
    """The open epoch: its head's sample index and counter, and what has come."""

    index: int
    counter: int
    raw: dict[str, int]
    have: set[str]
    frames: int = 1


class NavDecoder:
    """Navigator frames -> solutions, one epoch at a time.

    Parameters
    ----------
    profile : str or FrameProfile
        A frame profile with navigator messages.

    Notes
    -----
    Rules (module docstring for the frames):

    * A head (the frame with the sample index) with a valid CRC, counter and status
      opens an epoch, if its sample index is above the newest head's (else ``stale``);
      an epoch still open then is dropped (``incomplete``).
    * Any other navigator frame joins the open epoch if its counter is the epoch's
      (else ``wrong_counter``), its CRC holds for the epoch's sample index (else
      ``bad_crc``), the epoch lacks its message (else ``duplicate``) and its values
      are within the DBC ranges (else ``bad_value``). Without an open epoch it is
      ``no_status``; after a head that was rejected (until the next accepted one), a
      frame that is not of the open epoch is ``behind_bad_head``: its own head failed a
      check, it was not lost.
    * Once every message of the epoch has come, the solution is returned and the
      epoch closed. A solution is never made of frames of two epochs, nor of a frame
      that failed a check.
    * Frames that are not the profile's navigator frames are counted ``ignored`` and
      otherwise left alone, so the decoder can sit on a bus shared with the readings.
    * Accounting: ``frames == used + pending + dropped + sum of the rejections``.
    """

    def __init__(self, profile: str | FrameProfile = DEFAULT) -> None:
        self.profile = get_profile(profile)
        self.frames: NavFrameSet = nav_frames_of(self.profile)
        self._by_id = {(m.extended, m.frame_id): m for m in self.frames.messages}
        self._status_of = {r: st for st, r in self.frames.status_raw.items()}
        self._checker = E2EChecker(self.frames.modulus, self.frames.head.max_delta)
        self._open: _Epoch | None = None
        self._newest: int | None = None  # sample index of the newest accepted head
        self._bad_head = False  # the newest head frame was rejected
        #: Counts, keys :data:`STATS_KEYS`.
        self.stats: dict[str, int] = dict.fromkeys(STATS_KEYS, 0)

    @property
    def can_filters(self) -> list[dict[str, int | bool]]:
        """python-can receive filters that pass the profile's navigator frames only.

        Given to ``can.Bus(can_filters=...)``, SocketCAN filters in the kernel: a scorer
        on a bus loaded with readings then never wakes for them, so a busy host cannot
        overflow its socket's queue with frames it would ignore.
        """
        return [{"can_id": m.frame_id, "can_mask": 0x1FFFFFFF if m.extended else 0x7FF,
                 "extended": bool(m.extended)} for m in self.frames.messages]

    def _reject(self, reason: str) -> None:
        self.stats[reason] += 1

    def _drop_open(self) -> None:
        op = self._open
        if op is not None:
            self.stats["incomplete"] += 1
            self.stats["dropped"] += op.frames
            self.stats["pending"] -= op.frames
            self._open = None

    def feed(self, msg: can.Message) -> NavSolution | None:
        """Take one frame; return the solution it completes, or None."""
        lay = None if msg.is_error_frame else self._by_id.get(
            (bool(msg.is_extended_id), msg.arbitration_id))
        st = self.stats
        if lay is None:
            st["ignored"] += 1
            return None
        st["frames"] += 1
        data = bytes(msg.data) if msg.data is not None else b""
        if lay.head:
            self._bad_head = True  # until it passes every check
        if msg.is_remote_frame or bool(msg.is_fd) != lay.fd:
            return self._reject("wrong_format")
        if len(data) != lay.length:
            return self._reject("wrong_length")
        raw = lay.message.decode(data, decode_choices=False, scaling=False,
                                 allow_excess=False)
        counter = int(raw["Counter"])
        if lay.head:
            if not lay.crc_ok(data, 0):
                return self._reject("bad_crc")
            if counter >= lay.modulus:
                return self._reject("bad_counter")
            if not self._in_range(lay, raw):
                return self._reject("bad_value")
            k = int(raw[INDEX])
            if self._newest is not None and k <= self._newest:
                return self._reject("stale")
            self._bad_head = False
            self._drop_open()
            self._newest = k
            status = self._checker.check(counter)
            if status is E2EStatus.OK_SOME_LOST:
                st["epochs_skipped"] += self._checker.lost
            elif status in (E2EStatus.REPEATED, E2EStatus.WRONG_SEQUENCE):
                st["counter_jumps"] += 1
            self._checker.resync(counter)  # k says the head is new: follow its counter
            self._open = _Epoch(k, counter, {q: int(raw[q]) for q in lay.quantities},
                                {lay.name})
            st["pending"] += 1
        else:
            op = self._open
            if op is None:
                return self._reject("behind_bad_head" if self._bad_head else "no_status")
            if counter >= lay.modulus:
                return self._reject("bad_counter")
            if counter != op.counter:
                return self._reject("behind_bad_head" if self._bad_head else "wrong_counter")
            if not lay.crc_ok(data, op.index):
                return self._reject("bad_crc")
            if lay.name in op.have:
                return self._reject("duplicate")
            if not self._in_range(lay, raw):
                return self._reject("bad_value")
            op.raw.update((q, int(raw[q])) for q in lay.quantities)
            op.have.add(lay.name)
            op.frames += 1
            st["pending"] += 1
        op = self._open
        if len(op.have) < self.frames.frames_per_epoch:
            return None
        self._open = None
        st["pending"] -= op.frames
        st["used"] += op.frames
        st["epochs"] += 1
        return _solution(self.frames, op.raw)

    def _in_range(self, lay: NavMessage, raw: dict[str, int]) -> bool:
        sig = self.frames.signals
        for q in lay.quantities:
            r = raw[q]
            if not sig[q].lo <= r <= sig[q].hi or (q == STATUS and r not in self._status_of):
                return False
        return True

    def flush(self) -> None:
        """End of input: an epoch still open is dropped (``incomplete``)."""
        self._drop_open()

    @property
    def rejected(self) -> int:
        """Navigator frames rejected by a check, all reasons."""
        return sum(self.stats[k] for k in _REJECTS)
