"""The built-in navigator as a device on the bus: readings in, navigator frames out.

:class:`BusNavigator` is what ``gradnav navigate`` runs: a :class:`~gradnav.bus.receiver.Receiver`
turns the readings' frames into samples, the recursive navigator
(:class:`~gradnav.live.online.OnlineNavigator`) takes each one, and every ``1 / rate_hz`` of
*sample time* the current answer goes back on the same bus as the navigator frames of
the DBC (:class:`~gradnav.bus.navframes.NavEncoder`), from the first sample on (initialising
until it has an attitude). Its memory is constant in the record's length.

The testbed scores it as it scores any other device (:mod:`testbed.hil.dut`); on the
in-process bus it is polled between the world's samples (:meth:`BusNavigator.poll`: the
start-up fits inline, so that a run is the same every time), on SocketCAN it is its own
process (:meth:`BusNavigator.serve`: the start-up fits in a thread of their own, so that
the thread reading the bus goes on answering meanwhile, initialising at its rate).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from threadpoolctl import threadpool_limits

from gradnav.bus.navframes import NavEncoder
from gradnav.bus.profiles import DEFAULT, FrameProfile, get_profile
from gradnav.bus.receiver import Receiver
from gradnav.estimation.navconfig import NavConfig
from gradnav.estimation.navigator import feed_events
from gradnav.live.online import OnlineNavigator
from gradnav.solution import NavSolution, NavStatus

if TYPE_CHECKING:
    import can

__all__ = ["DEFAULT_RATE_HZ", "BusNavigator", "single_threaded_blas"]

DEFAULT_RATE_HZ = 10.0
"""Answers a second of sample time, unless told otherwise (``--rate``, ``--nav-rate``)."""


def single_threaded_blas():
    """A context in which BLAS runs on one thread.

    The navigator's linear algebra is on matrices of ~16 x 16, sample by sample: BLAS
    threads only add their hand-offs, ~6x the work on a loaded two-core machine
    (measured on a QR and a triangular solve of that size).
    """
    return threadpool_limits(limits=1, user_api="blas")


class BusNavigator:
    """The online navigator on a bus.

    Parameters
    ----------
    bus : can.BusABC
        Where the readings arrive and the answers go (not shut down here).
    config : NavConfig
        What the navigator is told.
    profile : FrameProfile or str
        The frame profile of readings and answers.
    rate_hz : float
        Answers per second of sample time (10 by default).
    """

    def __init__(self, bus: can.BusABC, config: NavConfig,
                 profile: FrameProfile | str = DEFAULT,
                 rate_hz: float = DEFAULT_RATE_HZ) -> None:

        if not rate_hz > 0:
            raise ValueError(f"rate_hz: must be positive, got {rate_hz}")
        self.bus = bus
        self.profile = get_profile(profile)
        self.receiver = Receiver(self.profile, sample_step=config.sample_step_s)
        self.every = max(1, round(1.0 / (rate_hz * config.sample_step_s)))
        # its estimate moves a block of whole kinematics steps at a time (6 samples at
        # order 6): half an answer's period, so that every due answer has a newer sample
        self.navigator = OnlineNavigator(config, block=max(1, self.every // 2))
        self.encoder = NavEncoder(self.profile)
        self.published = 0
        self.last: NavSolution | None = None
        self._next = 0  # the timeline index at which the next answer is due

    def handle(self, msg: can.Message) -> bool:
        """Take one frame: feed what it completes, answer when an answer is due.

        Returns whether the frame was the readings' (not another node's, such as a
        navigator answer: those are not ours and keep no stream alive).
        """
        rx = self.receiver
        before, newest = rx.stats.received, rx.newest_index
        events = rx.feed(msg)
        if events:
            feed_events(self.navigator, events)
        if events or rx.newest_index != newest:  # samples, or a SYNC: time went on
            self._answer_if_due()
        return rx.stats.received > before

    def _answer_if_due(self) -> None:
        nav = self.navigator
        n = nav.n_samples
        last = self.receiver.newest_index
        if last is not None and last - self.receiver.window - (n - 1) > nav.stop_samples:
            # the receiver holds a run of lost samples (it hands a run out whole, when
            # it ends: a newtonmeter silent, every reading frame lost) while the SYNCs
            # go on: the data stopped, the navigator has nothing newer to vouch for, and
            # says so at once about the newest sample decided
            self._answer_without_attitude(last - self.receiver.window)
            return
        if n < max(self._next, 1):  # before the first sample is in, nothing to name
            return
        # An answer names a newer sample than the last (a receiver takes a repeated one
        # for a replay): when the estimate has not moved on yet, answer at the next
        # sample; before its first sample is through (held back to spot a frozen
        # newtonmeter) it has nothing to name. The filter's own sample is checked first:
        # its sigma is not free. In fault the filter stands still, and initialising again
        # (after a split) there is none: the answer says so at the newest sample.
        if (self.last is not None and self.last.has_attitude
                and 0 <= nav.sample <= self.last.sample and nav.fault is None
                and not nav.held):
            return
        sol = nav.solution()
        if not self._newer(sol):
            return
        self.publish(sol)
        self._next = (n // self.every + 1) * self.every

    def _answer_without_attitude(self, k: int) -> None:
        if k + 1 < self._next:
            return
        sol = NavSolution(k, NavStatus.INITIALISING, 0.0, 0.0, 0.0)
        if self._newer(sol):
            self.publish(sol)
            self._next = ((k + 1) // self.every + 1) * self.every

    def publish(self, sol: NavSolution | None = None) -> NavSolution:
        """Send an answer (the current one if omitted) now; return it."""
        if sol is None:
            sol = self.navigator.solution()
        for msg in self.encoder.encode(sol):
            self.bus.send(msg)
        self.published += 1
        self.last = sol
        return sol

    def poll(self) -> int:
        """Take every frame waiting on the bus without blocking; return how many."""
        n = 0
        recv = self.bus.recv
        while (msg := recv(0.0)) is not None:
            self.handle(msg)
            n += 1
        return n

    def finish(self) -> NavSolution | None:
        """The stream ended: hand out what the receiver holds, answer for the last sample."""
        feed_events(self.navigator, self.receiver.flush())
        sol = self.navigator.finish()
        return self.publish(sol) if self._newer(sol) else None

    def _newer(self, sol: NavSolution) -> bool:
        return sol.sample >= 0 and (self.last is None or sol.sample > self.last.sample)

    def serve(self, idle_s: float = 3.0, first_s: float | None = None,
              on_answer: Callable[[NavSolution], None] | None = None) -> None:
        """Run on the bus until no reading frame came for ``idle_s`` after the first one.

        Parameters
        ----------
        idle_s : float
            Stop after this long without a reading frame, s (once they have come; other
            nodes' frames, another navigator's answers, do not count).

        The navigator's start-up fits run in a thread of their own from here on.
        first_s : float, optional
            Give up waiting for the first reading frame after this long, s (None: wait).
        on_answer : callable, optional
            Called with each published :class:`~gradnav.solution.NavSolution`.
        """
        self.navigator.background = True
        start = last = time.monotonic()
        seen = False
        while True:
            msg = self.bus.recv(0.05)
            now = time.monotonic()
            if msg is None:
                if seen and now - last > idle_s:
                    break
                if not seen and first_s is not None and now - start > first_s:
                    break
                continue
            before = self.published
            if self.handle(msg):
                seen, last = True, now
            elif seen and now - last > idle_s:  # only other nodes' frames for idle_s
                break
            if on_answer is not None and self.published > before:
                on_answer(self.last)
        if seen:
            sol = self.finish()
            if on_answer is not None and sol is not None:
                on_answer(sol)
