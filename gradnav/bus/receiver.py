"""Frames to samples: the estimator's input side, as a hardware driver would do it.

A :class:`Receiver` takes CAN frames one at a time (from any python-can bus, a log
file read by ``can.LogReader``, or a list) and hands out, strictly in sample order,

* :class:`Sample` -- a complete sample k: the SYNC of k and every reading frame of k
  arrived with a valid CRC; ``t = k h`` comes from the SYNC's index, never from
  arrival time;
* :class:`Gap` -- samples that will never be complete (a frame or the SYNC was lost).
  A gap is never handed out as a sample.

Rules (see :mod:`gradnav.bus.frames` for the frames, :mod:`gradnav.bus.profiles` for which
messages make up a sample):

* A SYNC with index k opens sample k. A reading frame joins the open sample whose
  index matches its counter (``k mod M``) if its CRC holds *for that sample* (the CRC
  of a reading covers the sample's freshness value, see Freshness below); the open
  samples span fewer than M indices, so the match is unique.
* A reading of a sample already handed out or declared lost is rejected as
  ``stale``, whatever its counter says: it never replaces a reading.
* Sample k is declared lost once a SYNC with an index above ``k + window`` arrived:
  up to ``window`` samples of reordering are tolerated, at the cost of that much
  latency behind a loss (none when nothing is lost).
* A SYNC jumping more than ``max_jump`` samples ahead is held as implausible (a CRC-8
  collision on a corrupted frame would otherwise end the stream) until the next SYNC
  confirms it. While it is held, so are the readings whose CRC holds for its sample
  (pending); confirmed, they make up that sample as if the SYNC had been plausible (a
  long outage costs its own samples, not one more); unconfirmed, the SYNC is rejected
  (``implausible_index``) and its readings (``no_sync``). A reading whose CRC holds for
  both the held sample and an open one (a jump of a multiple of 256 M) is
  ``ambiguous``.
* The ends of a record: a receiver that knows the first sample sent
  (``first_index``) counts the samples before the first SYNC it sees as lost, and
  ``flush(end=...)`` those after the last one (a loss running past the end): a
  listener that joins a bus knows neither, and counts from its first SYNC to its last.
* Every frame is accounted for: ``received == used + rejected + pending``, each
  rejection counted by :class:`~gradnav.bus.frames.Reason`; after :meth:`Receiver.flush`
  nothing is pending.
* A reading frame that arrives before its own SYNC is rejected (``no_sync``); the
  SYNC has the lowest frame ID, so CAN arbitration never lets a reading overtake it.

Freshness: the choice against the AUTOSAR E2E profiles
-------------------------------------------------------
A P01 counter has 4 bits (0..14): a reading re-sent 15 samples later passes the
counter and a plain P01 CRC, and would replace the genuine reading of that sample
(which would then be the "duplicate"). AUTOSAR's profiles offer no cure within 8
bytes: P01's Data ID modes (BOTH, ALT, LOW, NIBBLE) only vary which part of the
*Data ID* enters the CRC; P02 picks one of 16 Data IDs by the counter (still period
15); P04/P07 have a 16/32-bit explicit counter but a 12/20-byte header; P05's 8-bit
counter wraps every 256 samples. gradnav keeps each profile's frames and counter and
adds an *implicit header* to the CRC of a reading frame, as the Data ID itself is:
the sample's freshness value ``F = k div M``, known to both sides and sent by neither
(SecOC's truncated freshness value, without a MAC): P01 covers ``F mod 2^8`` after
the Data ID, P05 ``F mod 2^16`` after its Data ID (:mod:`gradnav.bus.e2e`). The frame
layout (the DBC) is unchanged; SYNC frames carry k in full and keep the plain CRC.

* A reading of sample k placed in sample k + jM fails the CRC for 0 < j < 256 (P01,
  a re-send up to 3839 samples late) or 0 < j < 65536 (P05), always: the two CRC
  inputs differ in one byte (two adjacent bytes), a burst the CRC detects.
* A reading whose CRC fails for the sample its counter names is tried as a frame of
  the sample ``M, 2M, ... stale_epochs M`` before (and of the held jump's sample, and
  of the sample the counter places it at when no open sample has its counter); if it
  holds for one, the frame is classified by that index (``stale`` if closed). A
  corrupted frame passes one of these tries by chance with probability about
  (tries) / 2^8 (P01), / 2^16 (P05): it is then counted ``stale`` instead of
  ``bad_crc``, and rejected either way.

:class:`BusReader` drains a bus in a background thread (a SocketCAN receive socket
holds only a few hundred frames) and feeds the receiver in the caller's thread.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator
from os import PathLike

import can
import numpy as np

from gradnav.bus.busreader import BusReader
from gradnav.bus.bustiming import message_time
from gradnav.bus.e2e import E2EChecker, E2EStatus
from gradnav.bus.frames import Layout, Reading, Reason, Sync
from gradnav.bus.logs import log_frames
from gradnav.bus.navframes import nav_frames_of
from gradnav.bus.profiles import DEFAULT, PROFILES, FrameProfile, get_profile
from gradnav.bus.rxstats import ChannelStats, ReceiverStats
from gradnav.exceptions import FrameError, InputError
from gradnav.samples import Gap, Sample, Status

__all__ = [
    "BusReader",
    "ChannelStats",
    "Receiver",
    "ReceiverStats",
    "read_log",
]


#: E2E status -> its counter key (an enum's ``.value`` is a slow property lookup).
_E2E_KEY = {status: status.value for status in E2EStatus}
_E2E_OK = _E2E_KEY[E2EStatus.OK]
_new_tuple = tuple.__new__  # a NamedTuple without its Python-level __new__

#: The status of every sample without status bits: one read-only array, shared.
_CLEAN = np.zeros((4, 3), dtype=np.uint8)
_CLEAN.flags.writeable = False




class _Open:
    """A sample whose SYNC arrived and whose readings are being collected.

    Plain lists, flat by ``k * 3 + a``: the arrays of a :class:`Sample` are made once,
    when it is complete (per-element numpy writes cost more than the whole sample).
    """

    __slots__ = ("filled", "flagged", "frames", "index", "status", "values")

    def __init__(self, index: int) -> None:
        self.index = index
        self.values = [0.0] * 12
        self.status = [0] * 12
        self.filled = 0  # bit i set: reading slot i received
        self.flagged = False  # some reading has a status bit
        self.frames = 1  # the SYNC

    def has(self, slot: int) -> bool:
        """Whether reading slot ``slot`` arrived."""
        return bool(self.filled >> slot & 1)


class _Hot:
    """What the per-frame fast path of :meth:`Receiver.feed` needs of one message.

    One per message of the profile, found by frame ID: copies of the layout's fields,
    its checker and counters, and its wire times, so that a clean frame costs one dict
    lookup and slot reads (no codec call, no decoded tuple, no dict per attribute).
    """

    __slots__ = ("bit", "brs_time", "ch", "checker", "checked", "e2e_inline", "fd", "hi",
                 "layout", "length", "lo", "modulus", "sync", "time")

    def __init__(self, lay: Layout, checked: Callable[..., tuple | None],
                 slot: int | None, ch: ChannelStats, checker: E2EChecker,
                 times: tuple[float, float]) -> None:
        self.layout, self.checked = lay, checked
        self.fd, self.length, self.modulus = lay.fd, lay.length, lay.modulus
        self.sync = lay.kind == "sync"
        self.bit = 0 if slot is None else 1 << slot  # its bit of _Open.filled
        # its readings' flat positions as one slice (None: not contiguous, general path)
        lo = lay.slots[0] if lay.slots else 0
        contiguous = lay.slots == tuple(range(lo, lo + len(lay.slots)))
        self.lo, self.hi = (lo, lo + len(lay.slots)) if contiguous else (None, None)
        self.ch, self.checker = ch, checker
        # a counter step of 1 is E2E OK (E2EChecker.check) unless MaxDeltaCounter is 0
        self.e2e_inline = checker.max_delta >= 1
        self.time, self.brs_time = times  # message_time without / with bit-rate switch


class Receiver:
    """Rebuild samples from frames; count everything that goes wrong.

    Parameters
    ----------
    profile : FrameProfile or str
        The frame profile to expect (a registered name or a value; default
        ``classic``). Frames of the profile's DBC that are not the profile's own are
        rejected as ``wrong_profile``.
    sample_step : float
        h, s: ``Sample.t = index * h``; also the period for silence detection.
    window : int
        Samples of reordering tolerated before a sample is declared lost (>= 0, and
        below half the counter range so a counter names one open sample).
    max_jump : int
        A SYNC more than this many samples ahead of the newest one needs a
        confirming SYNC.
    silence_periods : float
        A pause between frames longer than this many periods counts as a silence.
    bitrate, data_bitrate : float, optional
        Bit rates for the bus-time accounting, bit/s; the profile's defaults if omitted.
    stale_epochs : int
        Counter periods a reading whose CRC fails for its open sample is tried back
        as a stale frame (module docstring, Freshness); beyond, it counts ``bad_crc``.
    first_index : int, optional
        The index of the first sample sent, when the receiver knows it (a testbed
        does, a listener joining a bus does not): samples before the first SYNC
        received are then lost too.

    Notes
    -----
    :meth:`feed` never raises on a frame: every frame ends up used, rejected with a
    reason, or pending in an open sample.
    """

    def __init__(self, profile: FrameProfile | str = DEFAULT, *, sample_step: float = 0.01,
                 window: int = 2, max_jump: int = 100, silence_periods: float = 10.0,
                 bitrate: float | None = None, data_bitrate: float | None = None,
                 stale_epochs: int = 2, first_index: int | None = None) -> None:
        self.profile = get_profile(profile)
        self.codec = self.profile.codec
        self._frames = self.profile.frames
        readings = self._frames.readings
        self._modulus = self._frames.modulus
        if not sample_step > 0:
            raise InputError(f"sample_step: must be positive, got {sample_step}")
        if not 0 <= window < self._modulus // 2:
            raise InputError(f"window: must be in 0..{self._modulus // 2 - 1}, got {window}")
        if max_jump < window + 1:
            raise InputError(f"max_jump: must be > window, got {max_jump}")
        if stale_epochs < 0:
            raise InputError(f"stale_epochs: must be >= 0, got {stale_epochs}")
        self.stale_epochs = int(stale_epochs)
        self.h = float(sample_step)
        self.window, self.max_jump = int(window), int(max_jump)
        self.silence_s = silence_periods * self.h
        self.bitrate = self.profile.bitrate if bitrate is None else bitrate
        self.data_bitrate = self.profile.data_bitrate if data_bitrate is None else data_bitrate
        self._slot = {lay: i for i, lay in enumerate(readings)}
        self._full = (1 << len(readings)) - 1  # _Open.filled once every reading arrived
        # slots of each newtonmeter's reading frames, for the per-channel loss count
        self._nm_slots = [[self._slot[lay] for lay in readings if lay.newtonmeter == nm]
                          for nm in range(4)]
        # per DBC message (Data ID): its E2E checker and its health counters
        self._checkers = {lay: E2EChecker(lay.modulus, lay.max_delta)
                          for lay in self.codec.layouts.values()}
        self._open: dict[int, _Open] = {}
        self._seq: dict[str, int] = {}  # Data ID (message name) -> newest sample index
        self._by_counter: dict[int, int] = {}  # counter -> open index
        if first_index is not None and not first_index >= 0:
            raise InputError(f"first_index: must be >= 0, got {first_index}")
        self._next: int | None = first_index  # next index to hand out
        self._newest: int | None = None  # largest accepted SYNC index
        self._candidate: int | None = None  # unconfirmed jump target
        self._held: list[Reading] = []  # the readings of the candidate's sample
        self._gap_first: int | None = None
        self._gap_count = 0
        self.stats = ReceiverStats()
        self._chan = {lay: self.stats.sync if lay.newtonmeter is None
                      else self.stats.newtonmeters[lay.newtonmeter]
                      for lay in self.codec.layouts.values()}
        self._times: dict[tuple[int, bool, bool, bool], float] = {}  # wire time by format
        self._decode = self.codec.decode
        self._foreign: set[Layout] = set()  # messages of other profiles seen
        # a frame of each of a few IDs not in the DBC, for why_no_samples
        self._unknown: dict[tuple[bool, int], can.Message] = {}
        self._hot_std, self._hot_ext = self._hot_tables()
        nav = nav_frames_of(self.profile).messages if self.profile.nav_messages else ()
        self._nav_keys = {(m.frame_id, m.extended) for m in nav}
        self._nav_ids = {m.frame_id for m in nav}

    # -- public --------------------------------------------------------------------

    def feed(self, msg: can.Message) -> list[Sample | Gap]:
        """Take one frame; return the samples and gaps it completes, in index order."""
        st = self.stats
        if msg.arbitration_id in self._nav_ids and (msg.arbitration_id,
                                                    msg.is_extended_id) in self._nav_keys:
            st.navigator_frames += 1  # a navigator's answer on the shared bus: not ours
            return []
        st.received += 1
        # the frame's own clock: rates, bus load and silences (_clock, inline: per frame)
        ts = msg.timestamp
        if isinstance(ts, (int, float)) and math.isfinite(ts):
            ts = float(ts)
            last = st.last_timestamp
            if st.first_timestamp is None:
                st.first_timestamp = ts
            elif last is not None and ts - last > self.silence_s:
                st.silences += 1
                st.longest_silence_s = max(st.longest_silence_s, ts - last)
            if last is None or ts > last:
                st.last_timestamp = ts
        # ---- fast path (per frame): a frame of the profile in the DBC's format -------
        # FrameCodec.checked_read: decode's accept case without its call, tuple and
        # error path. A clean reading that continues its open sample in order is taken
        # in place. Everything else (a failed check, a status bit, a repeat, a reading
        # without its SYNC or whose CRC fails for its open sample, e.g. a stale one, a
        # held jump) goes the general way below, which then decides the frame exactly
        # as if this block did not exist.
        frame: Sync | Reading | None = None
        data = msg.data
        hot = (self._hot_ext if msg.is_extended_id else self._hot_std).get(msg.arbitration_id)
        if (hot is not None and msg.is_fd is hot.fd and data is not None
                and len(data) == hot.length and not msg.is_error_frame
                and not msg.is_remote_frame):
            st.bus_time_s += hot.brs_time if msg.bitrate_switch else hot.time
            if hot.sync:
                got = hot.checked(data)  # decode's accept case, no status bit set
                if got is not None:
                    out = self._sync_in_order(hot, got)
                    if out is not None:
                        return out
                    frame = _new_tuple(Sync, (hot.layout, *got))
            elif self._candidate is None and hot.lo is not None:
                # decode's accept case, no status bit set, and the CRC holds for the
                # open sample its counter names (the CRC covers its freshness value)
                got = hot.checked(data, self._by_counter)
                if got is not None:
                    out = self._reading_in_order(hot, got)
                    if out is not None:
                        return out
        else:
            # message_time of this format, looked up once (the flags are bools, or equal
            # to one)
            key = (len(data) if data is not None else 0, msg.is_fd, msg.bitrate_switch,
                   msg.is_extended_id)
            t = self._times.get(key)
            if t is None:
                t = self._times[key] = message_time(msg, self.bitrate, self.data_bitrate)
            st.bus_time_s += t
        return self._general(msg, frame)

    def _sync_in_order(self, hot: _Hot, got: tuple[int, int]) -> list[Sample | Gap] | None:
        """Fast path: the next SYNC in order, nothing pending before it; None otherwise.

        What :meth:`_on_sync` does for it (its ``_advance`` has nothing to hand out or
        declare lost), without the calls.
        """
        counter, k = got
        lay, seq = hot.layout, self._seq
        if not (k == self._next and k not in self._open and self._candidate is None
                and self._newest == k - 1 and seq.get(lay) == k - 1):
            return None
        ch, checker = hot.ch, hot.checker
        ch.frames += 1
        last = checker.last
        if hot.e2e_inline and last is not None and (counter - last) % hot.modulus == 1:
            checker.lost = 0
            ch.e2e[_E2E_OK] += 1
        else:
            ch.e2e[_E2E_KEY[checker.check(counter)]] += 1
        checker.last = counter  # the resync: k mod M is the counter
        seq[lay] = k
        self._newest = k
        self._open[k] = _Open(k)
        self._by_counter[counter] = k
        self.stats.pending += 1
        ch.used += 1
        return []

    def _reading_in_order(self, hot: _Hot,
                          got: tuple[int, int, tuple]) -> list[Sample | Gap] | None:
        """Fast path: a clean reading continuing its open sample in order; None otherwise.

        What the general path and :meth:`_on_reading` do for it (and :meth:`_advance`
        when it completes the next sample), without the calls.
        """
        counter, k, values = got
        op = self._open[k]
        lay, seq = hot.layout, self._seq
        if op.filled & hot.bit or seq.get(lay) != k - 1:
            return None
        ch, checker = hot.ch, hot.checker
        ch.frames += 1
        last = checker.last
        if hot.e2e_inline and last is not None and (counter - last) % hot.modulus == 1:
            checker.lost = 0
            ch.e2e[_E2E_OK] += 1
        else:
            ch.e2e[_E2E_KEY[checker.check(counter)]] += 1
        checker.last = counter  # the resync: k mod M is the counter
        seq[lay] = k
        op.values[hot.lo:hot.hi] = values
        op.filled |= hot.bit
        op.frames += 1
        st = self.stats
        st.pending += 1
        ch.used += 1
        if k != self._next or op.filled != self._full:
            return []
        if self._gap_first is not None or k + 1 in self._open:
            return self._advance(horizon=self._newest - self.window)
        # sample k complete and next, no gap before it, k + 1 not open (so at or above
        # the horizon): what _advance would do
        del self._open[k], self._by_counter[counter]
        st.pending -= op.frames
        self._next = k + 1
        return [self._sample(op)]

    def _general(self, msg: can.Message, frame: Sync | Reading | None) -> list[Sample | Gap]:
        """Every frame the fast path did not take (``frame``: its decoded SYNC, if any)."""
        if frame is None:
            try:
                frame = self._decode(msg, self._frames)
            except FrameError as err:
                self._reject_decoded(err)
                if err.reason is Reason.UNKNOWN_ID and len(self._unknown) < 64:
                    self._unknown.setdefault((msg.is_extended_id, msg.arbitration_id), msg)
                return []
        lay = frame.layout
        ch = self._chan[lay]
        ch.frames += 1
        # AUTOSAR's per-frame status from the counter alone (of a reading, once its CRC
        # holds for a sample); the health counters come from the sample index (see
        # ChannelStats), which also resyncs the checker.
        checker = self._checkers[lay]
        if lay.kind == "sync":
            ch.e2e[_E2E_KEY[checker.check(frame.counter)]] += 1
            out = self._on_sync(frame, ch)  # type: ignore[arg-type]
        else:
            out = self._on_reading(frame, ch, msg.data, checker)  # type: ignore[arg-type]
        newest = self._seq.get(lay)
        if newest is not None:  # the index knows what the counter cannot (jumps > M/2)
            checker.resync(newest % lay.modulus)
        return out

    def flush(self, end: int | None = None) -> list[Sample | Gap]:
        """End of input: declare every open sample lost and return what remains.

        Parameters
        ----------
        end : int, optional
            The index after the last sample sent, when known: samples up to it that
            never arrived (a loss running past the record's end) are lost too.
        """
        self._drop_held()  # a jump never confirmed
        if self._next is None:  # no SYNC, and no first index known
            return []
        horizon = self._newest + 1 if self._newest is not None else self._next
        if end is not None:
            horizon = max(horizon, int(end))
        return self._advance(horizon=horizon, flush=True)

    def iter(self, frames: Iterable[can.Message], *, flush: bool = True) -> Iterator[Sample | Gap]:
        """Feed ``frames`` and yield samples and gaps as they complete (offline use)."""
        for msg in frames:
            yield from self.feed(msg)
        if flush:
            yield from self.flush()

    @property
    def open_samples(self) -> int:
        """Samples whose SYNC arrived and that are neither handed out nor lost yet."""
        return len(self._open)

    def why_no_samples(self) -> str | None:
        """Why frames came but no sample did, with what to try; None otherwise.

        E.g. ``0 of 1200 frames matched profile classic: 1200 are frames of profile fd:
        try --profile fd``.
        """
        st = self.stats
        if st.samples:
            return None
        if not st.received:
            return "no frames"

        head = f"0 of {st.received} frames matched profile {self.profile.name}"
        rej = st.rejected
        foreign = rej[Reason.WRONG_PROFILE.value]
        if foreign:
            others = [n for n in PROFILES.names() if n != self.profile.name
                      and self._foreign <= get_profile(n).frames.members]
            try_ = f": try --profile {others[0]}" if others else ""
            which = f"of profile {others[0]}" if others else "of another profile of the DBC"
            return f"{head}: {foreign} are frames {which}{try_}"
        worst = max(rej, key=rej.__getitem__) if rej else None
        if worst == Reason.UNKNOWN_ID.value:
            # a registered profile whose DBC knows them (loading a profile reads its DBC)
            knows = [n for n in PROFILES.names() if n != self.profile.name and all(
                get_profile(n).codec.layout_for(m) in get_profile(n).frames.members
                for m in self._unknown.values())]
            try_ = f": try --profile {knows[0]}" if knows else ""
            return (f"{head}: {rej[worst]} have IDs that are not in its DBC "
                    f"({self.codec.source}){try_}")
        if worst in (Reason.WRONG_LENGTH.value, Reason.WRONG_FORMAT.value):
            fd = self.profile.fd
            return (f"{head}: {rej[worst]} have the {'classic' if fd else 'CAN FD'} "
                    f"format or length of another profile: try --profile "
                    f"{'classic' if fd else 'fd'}")
        if st.pending:
            return f"{head}: {st.pending} frames still pending (the log ends within a sample)"
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(rej.items()))
        return f"{head}: rejected {reasons}"

    def silent_for(self, now: float) -> float:
        """Seconds since the last frame, by the frames' clock (0 before any frame)."""
        last = self.stats.last_timestamp
        return 0.0 if last is None else max(0.0, now - last)

    # -- internals -----------------------------------------------------------------

    def _hot_tables(self) -> tuple[dict[int, _Hot], dict[int, _Hot]]:
        """The fast path's records of the profile's messages, by standard / extended ID."""
        std: dict[int, _Hot] = {}
        ext: dict[int, _Hot] = {}
        for lay in self._frames.layouts:
            times = tuple(message_time(can.Message(arbitration_id=lay.frame_id,
                                                   is_extended_id=lay.extended, is_fd=lay.fd,
                                                   bitrate_switch=brs, data=bytes(lay.length)),
                                       self.bitrate, self.data_bitrate)
                          for brs in (False, True))
            (ext if lay.extended else std)[lay.frame_id] = _Hot(
                lay, self.codec.checked_read(lay), self._slot.get(lay), self._chan[lay],
                self._checkers[lay],
                times)  # type: ignore[arg-type]
        return std, ext

    def _sequence(self, lay: Layout, index: int | None, ch: ChannelStats,
                  repeat: bool = False) -> bool:
        """Classify a frame of sample ``index`` against its Data ID; True if a duplicate."""
        st = self.stats
        last = self._seq.get(lay)
        if repeat or (index is not None and index == last):
            ch.duplicates += 1
            st.duplicates += 1
            return True
        if index is None or last is None:  # first frame of this Data ID (or unplaceable)
            if index is not None:
                self._seq[lay] = index
            return False
        if index < last:
            ch.out_of_order += 1
            st.out_of_order += 1
        else:
            if index > last + 1:
                ch.counter_jumps += 1
                st.counter_jumps += 1
            self._seq[lay] = index
        return False

    def _index_without_sync(self, lay: Layout, counter: int) -> int | None:
        """Sample index a reading no open sample matches would have, from its counter.

        The held SYNC of an unconfirmed jump, if the counter matches it; else the
        index nearest the newer of the Data ID's newest and the newest SYNC with this
        counter, within M/2. Its CRC then says whether the frame is of that sample.
        """
        m = self._modulus
        if self._candidate is not None and self._candidate % m == counter:
            return self._candidate
        # the newer of the Data ID's newest and the newest SYNC: after an outage of this
        # Data ID longer than M/2 (its frames lost, or delayed past a burst) its own
        # newest would place the frame a counter period too early
        known = [i for i in (self._seq.get(lay), self._newest) if i is not None]
        if not known:
            return None
        ref = max(known)
        step = (counter - ref) % m
        return ref + (step if step <= m // 2 else step - m)

    def _locate(self, lay: Layout, data: bytes | bytearray, counter: int,
                k: int | None) -> int | None:
        """The sample whose CRC a reading carries, other than the open sample ``k``.

        Tried: the held SYNC of a jump with this counter, the index the counter
        places it at without an open sample, then ``stale_epochs`` counter periods
        before (``k`` or that index). None: no sample's CRC holds (a corrupted frame).
        """
        m, ok = self._modulus, lay.crc_ok
        cand = self._candidate
        if cand is not None and cand % m == counter and cand != k and ok(data, cand):
            return cand
        ref = k
        if ref is None:
            ref = self._index_without_sync(lay, counter)
            if ref is None:
                return None
            if ref != cand and ref >= 0 and ok(data, ref):
                return ref
        for back in range(1, self.stale_epochs + 1):
            j = ref - back * m
            if j < 0:
                break
            if ok(data, j):
                return j
        return None

    def _reject(self, reason: Reason, n: int = 1) -> None:
        self.stats.rejected[reason.value] += n

    def _reject_decoded(self, err: FrameError) -> None:
        self._reject(err.reason)
        lay = err.layout
        if lay is None:
            return
        if err.reason is Reason.WRONG_PROFILE:
            self._foreign.add(lay)  # for why_no_samples
        ch = self._chan[lay]
        ch.frames += 1
        if err.reason is Reason.BAD_CRC:
            ch.crc_failures += 1
            ch.e2e[E2EStatus.WRONG_CRC.value] += 1
        elif err.reason is Reason.WRONG_LENGTH:
            ch.wrong_length += 1

    def _on_sync(self, frame: Sync, ch: ChannelStats) -> list[Sample | Gap]:
        k, lay = frame.index, frame.layout
        if self._next is None:
            self._next = k
        elif k < self._next or k in self._open:
            dup = self._sequence(lay, k, ch, repeat=k in self._open)
            self._reject(Reason.DUPLICATE if dup else Reason.LATE)
            return []
        elif self._newest is not None and k > self._newest + self.max_jump:
            cand = self._candidate
            if not (cand is not None and 0 < k - cand <= self.window + 1):
                self._drop_held()
                # not classified, held with its readings: it may be a CRC collision
                self._candidate = k
                self.stats.pending += 1
                return []
            out = self._open_held()  # k confirms the jump
            out += self._open_sync(k, lay, ch)
            return out
        self._drop_held()  # k is plausible: the held jump was not
        return self._open_sync(k, lay, ch)

    def _open_sync(self, k: int, lay: Layout, ch: ChannelStats,
                   held: bool = False) -> list[Sample | Gap]:
        """Open sample ``k`` (its SYNC accepted); ``held``: its SYNC is already pending."""
        self._sequence(lay, k, ch)
        if self._newest is None or k > self._newest:
            self._newest = k
        # Close what the new SYNC puts out of the window before opening k: an open
        # sample with k's counter (after an outage of a multiple of M) must not take
        # k's readings or, when it closes, k's counter entry.
        out = self._advance(horizon=self._newest - self.window)
        self._open[k] = _Open(k)
        self._by_counter[k % self._modulus] = k
        if not held:
            self.stats.pending += 1
        ch.used += 1
        return out

    def _open_held(self) -> list[Sample | Gap]:
        """The held jump is confirmed: open its sample with the readings held for it."""
        k, held = self._candidate, self._held
        assert k is not None
        self._candidate, self._held = None, []
        sync = self._frames.sync
        out = self._open_sync(k, sync, self._chan[sync], held=True)
        op = self._open[k]
        for frame in held:  # each classified (and its duplicates rejected) as it came
            self._fill(op, frame, self._chan[frame.layout], pending=False)
        return out

    def _drop_held(self) -> None:
        """The held jump is not confirmed: reject its SYNC and its readings."""
        if self._candidate is None:
            return
        self._reject(Reason.IMPLAUSIBLE_INDEX)
        if self._held:
            self._reject(Reason.NO_SYNC, len(self._held))
        self.stats.pending -= 1 + len(self._held)
        self._candidate, self._held = None, []

    def _on_reading(self, frame: Reading, ch: ChannelStats, data: bytes | bytearray,
                    checker: E2EChecker) -> list[Sample | Gap]:
        lay = frame.layout
        counter = frame.counter
        k = self._by_counter.get(counter)
        if k is None or not lay.crc_ok(data, k):
            # Not the open sample's frame: the CRC (which covers the sample's freshness
            # value) names the sample it is of, or none (corrupted).
            if k is None and self._newest is None and self._candidate is None:
                # before any SYNC: no sample to check the CRC for
                self._reject(Reason.NO_SYNC)
                return []
            index = self._locate(lay, data, counter, k)
            if index is None:
                ch.crc_failures += 1
                ch.e2e[E2EStatus.WRONG_CRC.value] += 1
                self._reject(Reason.BAD_CRC)
                return []
            ch.e2e[_E2E_KEY[checker.check(counter)]] += 1
            if self._next is not None and index < self._next:
                # a sample already handed out or declared lost: stale, never replacing
                # anything, and counted once (not also out of order)
                if index == self._seq.get(lay):  # the Data ID's newest sample again
                    ch.duplicates += 1
                    self.stats.duplicates += 1
                    self._reject(Reason.DUPLICATE)
                else:
                    self._reject(Reason.STALE)
                return []
            if self._sequence(lay, index, ch):
                self._reject(Reason.DUPLICATE)
            elif index == self._candidate:  # of the held jump's sample: held with it
                self._held.append(frame)
                self.stats.pending += 1
            else:  # its SYNC has not arrived (lost)
                self._reject(Reason.NO_SYNC)
            return []
        ch.e2e[_E2E_KEY[checker.check(counter)]] += 1
        cand = self._candidate
        if cand is not None and cand % self._modulus == counter and lay.crc_ok(data, cand):
            # The held SYNC of a jump has this counter and freshness value too (a jump
            # of a multiple of 256 M): joining k could hand out k with another sample's
            # reading. Not classified: which sample it belongs to is unknown.
            self._reject(Reason.AMBIGUOUS)
            return []
        slot = self._slot[lay]
        op = self._open[k]
        repeat = bool(op.filled >> slot & 1)
        if not repeat and self._seq.get(lay) == k - 1:
            self._seq[lay] = k  # the next sample of this Data ID: what _sequence would do
        elif self._sequence(lay, k, ch, repeat=repeat):
            self._reject(Reason.DUPLICATE)
            return []
        self._fill(op, frame, ch)
        # Every _advance leaves _next at or above its horizon, and only a SYNC moves the
        # horizon: after a reading, there is work only if it completed sample _next.
        if k != self._next or op.filled != self._full:
            return []
        assert self._newest is not None  # an open sample implies a SYNC
        return self._advance(horizon=self._newest - self.window)

    def _fill(self, op: _Open, frame: Reading, ch: ChannelStats, pending: bool = True) -> None:
        """Put a reading into its open sample (``pending``: count it pending now)."""
        lay = frame.layout
        values = op.values
        for j, v in zip(lay.slots, frame.values, strict=True):
            values[j] = v
        if True in frame.saturated or True in frame.invalid:  # rare: status bits
            for j, s, iv in zip(lay.slots, frame.saturated, frame.invalid, strict=True):
                op.status[j] = (Status.SATURATED if s else 0) | (Status.INVALID if iv else 0)
            op.flagged = True
        op.filled |= 1 << self._slot[lay]
        op.frames += 1
        if pending:
            self.stats.pending += 1
        ch.used += 1

    def _close(self, k: int) -> _Open | None:
        op = self._open.pop(k, None)
        if op is not None and self._by_counter.get(k % self._modulus) == k:
            self._by_counter.pop(k % self._modulus)
        if op is not None:
            self.stats.pending -= op.frames
        return op

    def _advance(self, horizon: int, flush: bool = False) -> list[Sample | Gap]:
        """Hand out samples in order; declare those below ``horizon`` lost."""
        out: list[Sample | Gap] = []
        st = self.stats
        while self._next is not None:
            k = self._next
            op = self._open.get(k)
            if op is not None and op.filled == self._full:
                self._close(k)
                self._end_gap(out)
                out.append(self._sample(op))
                self._next = k + 1
                continue
            if k >= horizon:
                break
            if op is not None:  # incomplete: its frames are rejected with it
                self._close(k)
                self._reject(Reason.INCOMPLETE, op.frames)
                st.sync.used -= 1
                for nm, mine in enumerate(self._nm_slots):
                    ch = st.newtonmeters[nm]
                    ch.used -= sum(op.has(s) for s in mine)
                    if not all(op.has(s) for s in mine):
                        ch.missing_samples += 1
                self._lose(k, 1)
                self._next = k + 1
                continue
            # no SYNC for k: skip to the next open index (or the horizon) at once
            later = [j for j in self._open if j > k]
            stop = min(min(later, default=horizon), horizon)
            st.sync.missing_samples += stop - k
            self._lose(k, stop - k)
            self._next = stop
        if flush:
            self._end_gap(out)
        return out

    def _lose(self, k: int, n: int) -> None:
        self.stats.missing_samples += n
        if self._gap_first is None:
            self._gap_first, self._gap_count = k, 0
        self._gap_count += n

    def _end_gap(self, out: list[Sample | Gap]) -> None:
        if self._gap_first is not None:
            out.append(Gap(self._gap_first, self._gap_count, self._gap_first * self.h))
            self.stats.gaps += 1
            self._gap_first, self._gap_count = None, 0

    def _sample(self, op: _Open) -> Sample:
        st = self.stats
        st.samples += 1
        st.used += op.frames
        if st.first_index is None:
            st.first_index = op.index
        st.last_index = op.index
        values = np.array(op.values).reshape(4, 3)
        values.flags.writeable = False
        status = _CLEAN
        if op.flagged:  # rare: count the status bits per newtonmeter
            status = np.array(op.status, dtype=np.uint8).reshape(4, 3)
            status.flags.writeable = False
            for nm in range(4):
                row = op.status[3 * nm: 3 * nm + 3]
                sat = sum(1 for b in row if b & Status.SATURATED)
                inv = sum(1 for b in row if b & Status.INVALID)
                st.saturated_readings += sat
                st.invalid_readings += inv
                st.newtonmeters[nm].saturated_readings += sat
                st.newtonmeters[nm].invalid_readings += inv
        return Sample(op.index, op.index * self.h, values, status)



def read_log(path: str | PathLike[str], receiver: Receiver | None = None,
             **kwargs: object) -> Iterator[Sample | Gap]:
    """Yield the samples and gaps of a log file (any format ``can.LogReader`` reads).

    Parameters
    ----------
    path : path-like
        ``.log`` (candump), ``.asc``, ``.blf``, ...
    receiver : Receiver, optional
        Pass one to read its ``stats`` afterwards; else built from ``kwargs``.
    **kwargs
        :class:`Receiver` options.
    """
    rx = receiver if receiver is not None else Receiver(**kwargs)  # type: ignore[arg-type]
    yield from rx.iter(log_frames(path))


