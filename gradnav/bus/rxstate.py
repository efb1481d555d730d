"""The receiver's per-sample and per-message working state (its fast path's data).

:class:`OpenSample` collects the readings of a sample whose SYNC arrived;
:class:`HotMessage` holds what :meth:`gradnav.bus.receiver.Receiver.feed` needs of one
message of the profile, found by frame ID, so that a clean frame costs one dict lookup
and slot reads.
"""

from __future__ import annotations

from collections.abc import Callable

from gradnav.bus.e2e import E2EChecker
from gradnav.bus.frames import Layout
from gradnav.bus.rxstats import ChannelStats


class OpenSample:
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


class HotMessage:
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
        self.bit = 0 if slot is None else 1 << slot  # its bit of OpenSample.filled
        # its readings' flat positions as one slice (None: not contiguous, general path)
        lo = lay.slots[0] if lay.slots else 0
        contiguous = lay.slots == tuple(range(lo, lo + len(lay.slots)))
        self.lo, self.hi = (lo, lo + len(lay.slots)) if contiguous else (None, None)
        self.ch, self.checker = ch, checker
        # a counter step of 1 is E2E OK (E2EChecker.check) unless MaxDeltaCounter is 0
        self.e2e_inline = checker.max_delta >= 1
        self.time, self.brs_time = times  # message_time without / with bit-rate switch
