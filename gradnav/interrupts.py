"""Ctrl-C and SIGTERM as one exception, delivered where a run can stop cleanly.

The command lines (:func:`gradnav.cliutil.dispatch`) install :func:`handling`: SIGINT
and SIGTERM raise :class:`~gradnav.exceptions.Interrupted` (a ``KeyboardInterrupt``
that knows its signal: exit status 130 or 143), and are remembered (:func:`received`).

* Inside :func:`deferred` (e.g. while a sample's frames are sent and logged) a signal
  is only remembered; the code raises it at its next safe point with :func:`check`,
  so a record is never cut inside a sample.
* A thread that is not the main one (a signal handler runs only there) polls
  :func:`received` to stop.
* A raise the interpreter swallowed (a signal during a weakref callback or a
  ``__del__``: "Exception ignored in ...") is still remembered: the next :func:`check`
  raises it, and :func:`gradnav.cliutil.dispatch` never reports such a run as a
  success (a command whose normal end is Ctrl-C, ``gradnav listen``, calls
  :func:`acknowledge`).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from gradnav.exceptions import Interrupted

__all__ = ["acknowledge", "check", "deferred", "handling", "received"]

_state = threading.local()
_received: list[int] = []  # signals received since handling() started, in order


def received() -> int | None:
    """The first signal received (``signal.SIGINT`` or ``SIGTERM``), or None."""
    return _received[0] if _received else None


def acknowledge() -> None:
    """The command handled the signal as its normal end (a listener's Ctrl-C): forget it."""
    _received.clear()


def check() -> None:
    """Raise :class:`~gradnav.exceptions.Interrupted` if a signal came and is not raised.

    Call at a point where stopping loses nothing (between two samples), never in the
    cleanup that keeps what ran (wrap that in :func:`deferred`). In a thread other than
    the main one it raises too: the thread stops, the main thread has its own.
    """
    if _received:
        raise Interrupted(_received[0])


@contextmanager
def deferred() -> Iterator[None]:
    """A block a signal does not cut: it is remembered, :func:`check` raises it."""
    depth = getattr(_state, "depth", 0)
    _state.depth = depth + 1
    try:
        yield
    finally:
        _state.depth = depth


def _handler(signum: int, _frame: object) -> None:
    _received.append(signum)
    if getattr(_state, "depth", 0):  # the main thread is inside deferred(): check() raises
        return
    raise Interrupted(_received[0])


@contextmanager
def handling() -> Iterator[None]:
    """Turn SIGINT and SIGTERM into :class:`~gradnav.exceptions.Interrupted` (main thread)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    _received.clear()
    for s in before:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, h in before.items():
            signal.signal(s, h)
        _received.clear()  # what came under it is its own: a later run starts clean
