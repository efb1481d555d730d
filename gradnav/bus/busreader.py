"""A bus drained in a background thread into a receiver (:class:`BusReader`).

A SocketCAN receive socket holds only a few hundred frames: a thread empties it as
fast as frames come, and the receiver (:class:`gradnav.bus.receiver.Receiver`, or
anything with its ``feed`` and ``stats``) runs in the caller's thread.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Iterator
from typing import Any, Protocol

import can

from gradnav.samples import Gap, Sample


class Receiver(Protocol):
    """What :class:`BusReader` needs of a receiver (:class:`gradnav.bus.receiver.Receiver`)."""

    stats: Any  # with .received, the frames of the stream fed so far

    def feed(self, msg: can.Message) -> list[Sample | Gap]:
        """Take one frame; return what it completes."""
        ...


class BusReader:
    """Drain a bus into a :class:`Receiver` with a background thread.

    A drain thread empties the bus as fast as frames come (a SocketCAN receive socket
    holds only a few hundred frames) into an unbounded queue, in batches: after each
    blocking receive it takes whatever else is already waiting, so the two threads
    hand over once per batch, not once per frame. The receiver runs in the caller's
    thread from :meth:`events`. :meth:`stop` (or leaving the ``with`` block) stops the
    thread; shut the bus down only after that.

    Parameters
    ----------
    bus : can.BusABC
    receiver : Receiver
    poll : float
        Receive timeout of the drain thread and queue wait, s.
    batch : int
        Most frames handed over at once.
    """

    def __init__(self, bus: can.BusABC, receiver: Receiver, *, poll: float = 0.05,
                 batch: int = 256) -> None:
        self.bus, self.receiver, self.poll, self.batch = bus, receiver, poll, batch
        self._q: queue.SimpleQueue[list[can.Message] | None] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._stopping = threading.Event()
        self._lock = threading.Lock()
        self._error: Exception | None = None
        #: Receive errors of the bus.
        self.errors = 0
        #: Largest batch handed over, frames: it reaches ``batch`` when the receiver
        #: falls behind the bus.
        self.max_backlog = 0

    @property
    def error(self) -> Exception | None:
        """First receive error of the bus, if any."""
        return self._error

    @property
    def running(self) -> bool:
        """Whether the drain thread runs."""
        return self._thread is not None

    def start(self) -> BusReader:
        """Start the drain thread (idempotent)."""
        with self._lock:
            if self._thread is None:
                self._stopping.clear()
                self._thread = threading.Thread(target=self._drain, name="gradnav-bus-reader",
                                                daemon=True)
                self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the drain thread; call before ``bus.shutdown()``."""
        with self._lock:
            if self._thread is not None:
                self._stopping.set()
                self._thread.join(timeout=max(1.0, 5 * self.poll))
                self._thread = None

    def _drain(self) -> None:
        bus, q, poll, most = self.bus, self._q, self.poll, self.batch
        while not self._stopping.is_set():
            got: list[can.Message] = []
            try:
                msg = bus.recv(poll)
                while msg is not None:
                    got.append(msg)
                    if len(got) >= most:
                        break
                    msg = bus.recv(0)  # what is already waiting, without blocking
            except Exception as exc:  # noqa: BLE001 - handed to the consumer, which stops
                if got:
                    q.put(got)  # the frames before the failure are handed out first
                self.errors += 1
                if self._error is None:
                    self._error = exc
                    q.put(None)
                time.sleep(poll)  # a dead bus raises on every recv(): do not spin
                continue
            if got:
                q.put(got)

    def __enter__(self) -> BusReader:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def events(self, duration: float | None = None, *, until: float | None = None,
               idle: float | None = None) -> Iterator[Sample | Gap | None]:
        """Yield samples and gaps as frames arrive.

        Parameters
        ----------
        duration : float, optional
            Stop after this many seconds (wall clock).
        until : float, optional
            Stop at this ``time.monotonic()`` instant.
        idle : float, optional
            Stop after this many seconds without a frame of the stream, counted from
            the first (a listener may start long before its sender); other nodes'
            frames on the bus (a navigator's answers) do not count.

        Yields
        ------
        Sample, Gap or None
            None every ``poll`` seconds without frames, so a caller can refresh a
            display or check a condition.

        Raises
        ------
        can.CanError
            If the bus failed (after the frames received before are handed out); any
            other exception of the drain thread (a bug) as it was raised there.
        """
        self.start()
        feed = self.receiver.feed
        st = self.receiver.stats
        t0 = time.monotonic()
        end = until if until is not None else (t0 + duration if duration is not None else None)
        last: float | None = None
        while end is None or time.monotonic() < end:
            try:
                got = self._q.get(timeout=self.poll)
            except queue.Empty:
                if idle is not None and last is not None and time.monotonic() - last > idle:
                    return
                yield None
                continue
            if got is None:
                err = self._error
                if isinstance(err, (can.CanError, OSError)):
                    raise can.CanOperationError(f"bus receive failed: {err}") from err
                raise err  # not the bus's failure: a bug, with its own traceback
            before = st.received
            self.max_backlog = max(self.max_backlog, len(got))
            for msg in got:
                out = feed(msg)
                if out:  # most frames complete nothing
                    yield from out
            now = time.monotonic()
            if st.received > before:  # another node's frames (answers) keep no stream alive
                last = now
            elif idle is not None and last is not None and now - last > idle:
                return
