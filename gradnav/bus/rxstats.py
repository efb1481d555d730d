"""The receiver's health counters, every frame accounted for.

Per channel (:class:`ChannelStats`: a newtonmeter's reading frames, or the SYNC) and in
total (:class:`ReceiverStats`).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

from gradnav.bus.frames import Reason


@dataclass
class ChannelStats:
    """Health counters of one newtonmeter (or of the SYNC frames).

    ``duplicates``, ``out_of_order`` and ``counter_jumps`` classify each decoded frame
    by its sample index against the newest earlier frame of the same Data ID: the same
    index again (or a slot already filled) is a duplicate, an older index is out of
    order, a step of more than one sample is a jump. The index is the SYNC's: the
    matching open sample, the recently closed one a late frame names, or the held
    SYNC of an unconfirmed jump; only for a reading whose SYNC never arrived is it
    the nearest index with the frame's counter (a 4-bit counter cannot tell more).
    A frame that overtook an older one thus counts as a jump, the older one as out
    of order; an implausible SYNC index is not classified.

    ``missing_samples`` counts lost samples in which this channel's frames were
    missing; ``e2e`` counts the AUTOSAR E2E check status of every frame with a valid
    length, from its counter alone (after a jump of a multiple of M it says OK or
    REPEATED: the counter cannot see it).
    """

    frames: int = 0
    used: int = 0
    crc_failures: int = 0
    wrong_length: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    counter_jumps: int = 0
    missing_samples: int = 0
    saturated_readings: int = 0
    invalid_readings: int = 0
    e2e: Counter[str] = field(default_factory=Counter)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready copy."""
        d = {k: v for k, v in self.__dict__.items() if k != "e2e"}
        d["e2e"] = dict(sorted(self.e2e.items()))
        return d


@dataclass
class ReceiverStats:
    """Totals of a :class:`Receiver`; ``received == used + rejected + pending``.

    ``navigator_frames`` counts the profile's navigator answers seen on the same bus
    (:mod:`gradnav.bus.navframes`): another node's known traffic, not received here.

    Times (``first_timestamp``, ``last_timestamp``) are the frames' own timestamps
    (kernel or log time), used only for rates, bus load and silence.
    ``bus_time_s`` sums the worst-case wire time of every received frame.
    ``first_index`` and ``last_index`` are the indices of the first and the last
    sample handed out (None before one is); lost samples never set them.
    """

    received: int = 0
    used: int = 0
    pending: int = 0
    navigator_frames: int = 0
    rejected: Counter[str] = field(default_factory=Counter)
    samples: int = 0
    missing_samples: int = 0
    gaps: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    counter_jumps: int = 0
    saturated_readings: int = 0
    invalid_readings: int = 0
    silences: int = 0
    longest_silence_s: float = 0.0
    first_timestamp: float | None = None
    last_timestamp: float | None = None
    bus_time_s: float = 0.0
    first_index: int | None = None
    last_index: int | None = None
    sync: ChannelStats = field(default_factory=ChannelStats)
    newtonmeters: list[ChannelStats] = field(
        default_factory=lambda: [ChannelStats() for _ in range(4)]
    )

    @property
    def rejected_total(self) -> int:
        """All rejected frames."""
        return sum(self.rejected.values())

    @property
    def crc_failures(self) -> int:
        """Frames with a bad CRC."""
        return self.rejected[Reason.BAD_CRC.value]

    @property
    def unknown_ids(self) -> int:
        """Frames whose ID is not in the DBC."""
        return self.rejected[Reason.UNKNOWN_ID.value]

    @property
    def wrong_length(self) -> int:
        """Frames of a known ID with the wrong length."""
        return self.rejected[Reason.WRONG_LENGTH.value]

    @property
    def span_s(self) -> float:
        """Time between the first and the last frame, s."""
        if self.first_timestamp is None or self.last_timestamp is None:
            return 0.0
        return max(0.0, self.last_timestamp - self.first_timestamp)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready copy, derived totals included."""
        d: dict[str, object] = {
            k: v for k, v in self.__dict__.items() if k not in ("rejected", "sync", "newtonmeters")
        }
        d.update(
            rejected_total=self.rejected_total,
            rejected=dict(sorted(self.rejected.items())),
            crc_failures=self.crc_failures,
            unknown_ids=self.unknown_ids,
            wrong_length=self.wrong_length,
            span_s=self.span_s,
            sync=self.sync.to_dict(),
            newtonmeters=[nm.to_dict() for nm in self.newtonmeters],
        )
        return d
