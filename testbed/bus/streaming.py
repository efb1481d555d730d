"""Put simulated readings on a CAN bus the way the real newtonmeter unit would.

The only module of :mod:`testbed` that opens a ``can.Bus``. Frames come from a frame
profile (:mod:`gradnav.bus.profiles`, its messages from the DBC); this module adds what a
sender needs on a real bus:

* pacing at the sample rate by absolute deadlines (``t0 + n h / speed``), so a late
  sample is caught up and the schedule never drifts;
* ENOBUFS (python-can's SocketCAN ``send`` raises at once when the interface queue is
  full) and "transmit buffer full" (raised after ``send`` blocked ``send_timeout``) are
  retried with exponential backoff and counted; a frame is never dropped silently: if
  the bus does not drain within ``max_retry_s`` of wall time, blocked sends included,
  the stream fails with an error;
* optional fault injection (:mod:`testbed.bus.faults`): sensor kinds on the readings
  before the codec, frame kinds on the frames between the codec and the bus; without
  faults the send loop is the plain one;
* an optional log through python-can's writers chosen by extension (``.log`` candump,
  ``.asc``, ``.blf``), stamped with the nominal sample schedule so that
  ``python -m can.player``, ``canplayer`` and ``cantools decode`` replay and decode it.
"""

from __future__ import annotations

import argparse
import errno
import os
import time
import uuid
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import can
import can.cli
import can.util
import numpy as np

from gradnav import interrupts
from gradnav.bus.bustiming import bus_load, sample_frame_times
from gradnav.bus.profiles import DEFAULT, FrameProfile, get_profile
from gradnav.exceptions import InputError, OutputError

if TYPE_CHECKING:
    from testbed.bus.faults import FaultInjector

__all__ = [
    "LOG_SUFFIXES",
    "Pace",
    "StreamStats",
    "default_pace",
    "parse_pace",
    "stream",
]

Pace = Literal["realtime", "max"] | float

#: Log formats written through python-can and read back by ``can.LogReader``.
LOG_SUFFIXES = (".log", ".asc", ".blf")


@dataclass
class StreamStats:
    """What :func:`stream` did.

    Attributes
    ----------
    samples, frames : int
        Sent.
    enobufs_retries : int
        Send attempts repeated after ENOBUFS or "transmit buffer full".
    frames_retried : int
        Frames that needed at least one retry.
    longest_retry_s : float
        Longest wall time from a retried frame's first send attempt to its accepted
        one, s (blocked sends and backoff sleeps).
    late_samples : int
        Samples whose sending started more than one paced period (``h / speed``:
        h in real time, h/N at xN) after their deadline, i.e. behind by a sample.
    max_lateness_s : float
        Largest delay of a sample's start behind its deadline, s (paced modes).
    elapsed_s : float
        Wall time of the whole stream, s.
    sample_step : float
        h, s.
    profile : str
        Name of the frame profile.
    bus_load : float
        Worst-case-stuffing load of the data path at the given bit rates, 0..1.
    faults : int
        Faults injected (:attr:`testbed.bus.faults.FaultInjector.events`).
    lateness_s : list of float
        Paced modes: each sample's delay behind its deadline, s (for percentiles; not in
        :meth:`to_dict`).
    """

    samples: int = 0
    frames: int = 0
    enobufs_retries: int = 0
    frames_retried: int = 0
    longest_retry_s: float = 0.0
    late_samples: int = 0
    max_lateness_s: float = 0.0
    elapsed_s: float = 0.0
    sample_step: float = 0.0
    profile: str = DEFAULT
    bus_load: float = 0.0
    faults: int = 0
    lateness_s: list[float] = field(default_factory=list, repr=False)

    @property
    def frames_per_s(self) -> float:
        """Achieved frame rate, frames/s."""
        return self.frames / self.elapsed_s if self.elapsed_s > 0 else 0.0

    def to_dict(self) -> dict[str, object]:
        """JSON-ready copy."""
        out = asdict(self)
        del out["lateness_s"]
        return {**out, "frames_per_s": self.frames_per_s}


def parse_pace(text: str) -> Pace:
    """Parse ``--pace``: ``realtime``, ``max`` or ``xN`` (N times real time).

    Raises
    ------
    argparse.ArgumentTypeError
        With the accepted forms.
    """
    t = text.strip().lower()
    if t in ("realtime", "max"):
        return t  # type: ignore[return-value]
    if t.startswith("x"):
        try:
            speed = float(t[1:])
        except ValueError:
            speed = float("nan")
        if np.isfinite(speed) and speed > 0:
            return speed
    raise argparse.ArgumentTypeError(
        f"--pace: expected realtime, max or xN with N > 0 (e.g. x2), got {text!r}"
    )


def default_pace(interface: str | None) -> Pace:
    """``realtime`` on SocketCAN (real hardware paces at the sample rate), else ``max``."""
    return "realtime" if interface == "socketcan" else "max"


def _is_tx_full(exc: BaseException) -> bool:
    codes = {getattr(exc, "error_code", None), getattr(exc, "errno", None)}
    cause = exc.__cause__
    if isinstance(cause, OSError):
        codes.add(cause.errno)
    if errno.ENOBUFS in codes:
        return True
    # python-can's SocketCAN send() with a timeout whose select() found no room
    return isinstance(exc, can.CanOperationError) and "buffer full" in str(exc).lower()


def _first_timeout(send_timeout: float, max_retry_s: float) -> float:
    """``bus.send`` timeout of a frame's first attempt, s."""
    return min(send_timeout, max(max_retry_s, 1e-4))


def _send(bus: can.BusABC, msg: can.Message, stats: StreamStats, send_timeout: float,
          max_retry_s: float, start: float | None = None,
          failed: BaseException | None = None) -> None:
    """Send ``msg``, retrying while the transmit queue is full.

    ``start`` and ``failed``: the first attempt was made at ``start`` (monotonic s) by
    the caller and raised ``failed`` (the per-frame fast path of :func:`stream`).
    """
    # Wall time from the first attempt: a SocketCAN send() blocks up to its timeout
    # before it raises "Transmit buffer full", so counting only the backoff sleeps
    # would overrun max_retry_s by (retries x send_timeout).
    delay, retried = 50e-6, False
    start = time.monotonic() if start is None else start
    timeout = _first_timeout(send_timeout, max_retry_s)
    exc = failed
    while True:
        if exc is None:
            try:
                bus.send(msg, timeout=timeout)
                break
            except (can.CanOperationError, OSError) as err:
                exc = err
        if not _is_tx_full(exc):
            raise exc
        waited = time.monotonic() - start
        if waited >= max_retry_s:
            raise can.CanOperationError(
                f"frame 0x{msg.arbitration_id:X}: transmit queue full for {waited:.2f} s "
                f"({stats.enobufs_retries} retries): the bus does not drain"
            ) from exc
        stats.enobufs_retries += 1
        retried, exc = True, None
        time.sleep(min(delay, max_retry_s - waited))
        delay = min(2 * delay, 5e-3)
        # a blocking retry must not run past the deadline either
        timeout = min(send_timeout, max(max_retry_s - (time.monotonic() - start), 1e-4))
    if retried:
        stats.frames_retried += 1
        stats.longest_retry_s = max(stats.longest_retry_s, time.monotonic() - start)


class StagedLog:
    """A CAN log (python-can's writer by suffix) under a temporary name, renamed when whole.

    :func:`stream` logs a sample's frames together once all of them are sent, so its log
    ends at a sample boundary whenever the stream stops (``testbed hil``'s traffic log
    and capture are one too). :meth:`close` renames it into place
    when the stream ended or was interrupted (what ran, cut at a sample) and removes
    it otherwise; a write that fails (``ulimit -f``, a full disk) is one
    :class:`~gradnav.exceptions.OutputError` naming the log.
    """

    def __init__(self, path: str | PathLike[str]) -> None:
        self.path = Path(path)
        self.tmp = self.path.with_name(f".{self.path.stem}.{uuid.uuid4().hex[:8]}.tmp"
                                       f"{self.path.suffix}")  # the writer goes by suffix
        try:
            self.writer = can.Logger(str(self.tmp))
        except OSError as exc:
            raise OutputError(f"{self.path}: cannot write: {exc.strerror or exc}") from None

    def write(self, frames: Iterable[can.Message]) -> None:
        """Log these frames."""
        try:
            for msg in frames:
                self.writer.on_message_received(msg)
        except OSError as exc:
            raise OutputError(f"{self.path}: cannot write: {exc.strerror or exc}") from None

    def close(self, keep: bool) -> None:
        """Stop; rename into place if ``keep``, else remove."""
        try:
            self.writer.stop()
            if keep:
                os.replace(self.tmp, self.path)
        except OSError as exc:
            raise OutputError(f"{self.path}: cannot write: {exc.strerror or exc}") from None
        finally:
            self.tmp.unlink(missing_ok=True)


class _Shared:
    """A log the caller owns (a listener shared with other frames): fed, never closed."""

    def __init__(self, listener: can.Listener) -> None:
        self.listener = listener

    def write(self, frames: Iterable[can.Message]) -> None:
        for msg in frames:
            self.listener.on_message_received(msg)

    def close(self, keep: bool) -> None:
        """The caller stops it."""


def _speed(pace: Pace) -> float | None:
    """Samples per nominal period: 1.0 for realtime, N for xN, None for max."""
    if pace == "realtime":
        return 1.0
    if pace == "max":
        return None
    if isinstance(pace, (int, float)) and not isinstance(pace, bool) and pace > 0:
        return float(pace)
    raise InputError(f"pace: expected 'realtime', 'max' or a positive number, got {pace!r}")


def _wait(deadline: float, period: float, stats: StreamStats) -> None:
    """Sleep until ``deadline`` (monotonic s); count the sample late if behind a period."""
    wait = deadline - time.monotonic()
    if wait > 0:
        time.sleep(wait)
    lateness = time.monotonic() - deadline
    stats.lateness_s.append(lateness)
    stats.max_lateness_s = max(stats.max_lateness_s, lateness)
    if lateness > period:  # behind by a whole (paced) period
        stats.late_samples += 1


def stream(
    samples: Iterable[tuple[int, np.ndarray]],
    bus: can.BusABC,
    *,
    profile: FrameProfile | str = DEFAULT,
    sample_step: float,
    pace: Pace = "max",
    log: str | PathLike[str] | can.Listener | None = None,
    progress: Callable[[int, int | None], None] | None = None,
    bitrate: float | None = None,
    data_bitrate: float | None = None,
    send_timeout: float = 0.1,
    max_retry_s: float = 5.0,
    faults: FaultInjector | None = None,
) -> StreamStats:
    """Send samples as frames, SYNC first, one sample period each.

    Parameters
    ----------
    samples : iterable of (int, ndarray (4, 3))
        Sample index k and the specific force of newtonmeters 0..3, axes x, y, z,
        m/s^2. Indices must increase; the time of sample k is ``k * sample_step``.
    bus : can.BusABC
        Open bus (FD-capable if the profile's frames are CAN FD). It is not shut down
        here.
    profile : FrameProfile or str
        The frame profile (a registered name or a value; default ``classic``).
    sample_step : float
        h, s.
    pace : "realtime", "max" or float
        ``realtime``: one sample per h; a float N: N times faster (a sample is late
        once it starts more than ``h / N`` behind its deadline); ``max``: as fast
        as the bus takes frames.
    log : path-like, optional
        Also write every sent frame to this file (``.log``, ``.asc`` or ``.blf``); it
        appears when the stream ends (or is interrupted: then it ends with the last
        sample sent whole), and not at all if the stream fails. A ``can.Listener``
        instead: a log the caller shares with other frames of the bus (it gets every
        sample's frames and is not stopped here).
    progress : callable(done, total), optional
        Called after every sample; ``total`` is None for an unsized iterable.
    bitrate, data_bitrate : float, optional
        Bit rates, bit/s, for the log's frame spacing and the reported bus load; the
        profile's defaults if omitted.
    send_timeout : float
        Passed to ``bus.send``, s.
    max_retry_s : float
        Give up on a frame (raise) once the bus has refused it for this long, s of
        wall time from its first send attempt, time blocked in ``bus.send`` included.
    faults : testbed.bus.faults.FaultInjector, optional
        Faults to inject (its record fills as the stream goes; frames it still holds
        are sent after the last sample).

    Returns
    -------
    StreamStats

    Raises
    ------
    gradnav.exceptions.InputError
        Bad arguments, a sample of the wrong shape, or indices that do not increase.
    can.CanError
        The bus failed, or stayed full for ``max_retry_s``.
    gradnav.exceptions.Interrupted
        Ctrl-C or SIGTERM (:mod:`gradnav.interrupts`): it lands between two samples,
        never inside one, and the log is kept.
    gradnav.exceptions.OutputError
        The log cannot be written.
    """
    profile = get_profile(profile)
    if not sample_step > 0:
        raise InputError(f"sample_step: must be positive, got {sample_step}")
    speed = _speed(pace)
    shared = isinstance(log, can.Listener)
    if log is not None and not shared and Path(log).suffix.lower() not in LOG_SUFFIXES:
        raise InputError(f"log: {log}: extension must be one of {', '.join(LOG_SUFFIXES)}")
    total = len(samples) if hasattr(samples, "__len__") else None  # type: ignore[arg-type]
    stats = StreamStats(sample_step=sample_step, profile=profile.name,
                        bus_load=bus_load(1.0 / sample_step, profile, bitrate, data_bitrate))
    sender = _Sender(bus, profile, stats, bitrate, data_bitrate, send_timeout, max_retry_s,
                     faults)
    writer = _Shared(log) if shared else StagedLog(log) if log is not None else None
    mono0 = time.monotonic()
    k0: int | None = None
    last: int | None = None
    keep = False
    try:
        # a signal lands between two samples (interrupts.check below), never inside one
        with interrupts.deferred():
            for n, item in enumerate(samples):
                try:
                    k, sf = item
                except (TypeError, ValueError):
                    raise InputError(f"samples[{n}]: expected (index, array (4, 3))") from None
                k = int(k)
                if last is not None and k <= last:
                    raise InputError(f"samples[{n}]: index {k} does not increase "
                                     f"(previous {last})")
                k0 = k if k0 is None else k0
                last = k
                t_nominal = (k - k0) * sample_step
                if speed is not None:
                    _wait(mono0 + t_nominal / speed, sample_step / speed, stats)
                try:
                    batch = sender.sample(k, sf, t_nominal)
                except ValueError as exc:
                    raise InputError(f"samples[{n}] (index {k}): {exc}") from None
                if writer is not None:
                    writer.write(batch)
                stats.samples += 1
                if progress is not None:
                    progress(stats.samples, total)
                interrupts.check()
            held = sender.drain()
            if writer is not None:
                writer.write(held)
        keep = True
    except KeyboardInterrupt:
        keep = True  # what ran, cut at a sample: the caller marks the record incomplete
        raise
    finally:
        if faults is not None:
            stats.faults = len(faults.events)
        stats.elapsed_s = time.monotonic() - mono0
        if writer is not None:
            writer.close(keep)
    return stats


class _Sender:
    """A sample's frames onto the bus: encoded, stamped, faults injected, sent."""

    def __init__(self, bus: can.BusABC, profile: FrameProfile, stats: StreamStats,
                 bitrate: float | None, data_bitrate: float | None, send_timeout: float,
                 max_retry_s: float, faults: FaultInjector | None) -> None:
        self.bus, self.stats = bus, stats
        self.send_timeout, self.max_retry_s = send_timeout, max_retry_s
        channel = getattr(bus, "channel", None) or getattr(bus, "channel_id", None)
        self.channel = channel if isinstance(channel, (str, int)) else None
        # Frame spacing inside a sample period, for log timestamps like a real bus.
        self.offsets = np.cumsum([0.0, *sample_frame_times(profile, bitrate,
                                                            data_bitrate)])[:-1].tolist()
        self.encode, self.frames = profile.codec.encode_sample, profile.frames
        self.timeout = _first_timeout(send_timeout, max_retry_s)
        self.inject = faults if faults is not None and not faults.empty else None
        self.wall0 = time.time()

    def sample(self, k: int, sf: np.ndarray, t_nominal: float) -> list[can.Message]:
        """Send sample ``k`` (at ``t_nominal`` s into the stream); return its frames sent."""
        inject, sat = self.inject, None
        if inject is not None:
            sf, sat = inject.readings(k, sf)
        batch = self.encode(k, sf, self.frames, channel=self.channel, saturated=sat)
        base = self.wall0 + t_nominal
        for msg, dt in zip(batch, self.offsets, strict=True):
            msg.timestamp = base + dt
        if inject is not None:
            batch = list(inject.frames(k, batch))
        send, monotonic, timeout, stats = self.bus.send, time.monotonic, self.timeout, self.stats
        for msg in batch:
            start = monotonic()
            try:  # the first attempt inline (timeout by position, BusABC.send's 2nd):
                send(msg, timeout)  # the retry loop only when it fails
            except (can.CanOperationError, OSError) as exc:
                _send(self.bus, msg, stats, self.send_timeout, self.max_retry_s, start, exc)
            stats.frames += 1
        return batch

    def drain(self) -> list[can.Message]:
        """Send the frames the fault injector still holds (after the last sample)."""
        if self.inject is None:
            return []
        held = list(self.inject.drain())
        for msg in held:
            start = time.monotonic()
            try:
                self.bus.send(msg, self.timeout)
            except (can.CanOperationError, OSError) as exc:
                _send(self.bus, msg, self.stats, self.send_timeout, self.max_retry_s, start,
                      exc)
            self.stats.frames += 1
        return held
