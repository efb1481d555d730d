"""The online navigator: the smoothed fit as a square-root information filter.

:class:`OnlineNavigator` answers at every sample with memory constant in the record's
length, and at the end of a record gives the ``smoothed`` method's estimate
(:mod:`gradnav.estimation.smoother`) to a small fraction of its sigma. Its parts:

* the samples, gaps, checks, bridges and splits are the batch navigator's, from one
  :class:`~gradnav.estimation.timeline.Timeline`;
* a start-up fit on the first ``init_s`` seconds of each part
  (:func:`~gradnav.live.track.start_point`: the batch ``whole_record`` and ``smoothed``
  methods, which give the branch, the reading noise and a linearization point); if it
  refuses, the buffer grows (x2) up to ``max_init_s``, then the status is FAULT with the
  reason and it tries again on the samples that follow. With ``background`` it runs in
  a thread of its own, so that the thread taking the samples is never held back by it
  (the samples wait in the queue meanwhile); without, inline (deterministic: the
  in-process HIL);
* the filter of a part (:class:`~gradnav.live.track.Track`): blocks of ``block``
  samples linearized at the estimate so far, through a
  :class:`~gradnav.live.srif.WalkSRIF`.

Recovery. Where the timeline splits (a gap no bridge covers honestly), where a sample
fails the track's residual test, or where the navigator starts on a running stream (a
first sample of any index, a restarted process), it initialises again on the samples
that follow: the rate at the start from the data (:func:`~gradnav.estimation.timeline.
initial_rate`), the start-up fit, and a new track whose prior on what stays constant (c,
u) is what the track before told, with its information (:class:`~gradnav.live.track.
Carry`). Meanwhile its answers carry no attitude: INITIALISING, or FAULT while there is
evidence of one (a newtonmeter frozen or flagged for ``fault_s`` and more, up to the
newest sample; or the last track failed its residual test, or a start-up refused, until
a track runs again); :attr:`OnlineNavigator.health` says why (``status_reason``). Then
ALIGNING until the azimuth sigma is below ``align_arcmin``, NAVIGATING after, and
DEGRADED for ``degraded_s`` after a missing sample.

Not done online: the noise level after the start-up (it scales every row alike, so
only the reported sigma would change), and the paper's k2, k3 (held at the start-up
values, as the batch fit does).

Cost: a block has a fixed cost (the kinematics, the rows, the shift: ~1 ms) besides
its per-sample one (the SRIF's QR, ~15 us), so samples pushed one at a time are taken
in ``block`` at a time (the default, 32 samples; benchmarks/bench_online.py measures
it). The answer lags the newest sample by FROZEN_RUN (the timeline's checks), the
quadrature's block (2s samples), the kinematics' step and ``block``;
:attr:`NavSolution.sample` says which sample it is.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gradnav.estimation.matching import Problem
from gradnav.estimation.navconfig import NavConfig
from gradnav.estimation.navigator import sample_indices
from gradnav.estimation.timeline import (
    FROZEN_RUN,
    MAX_BRIDGE_WIDTH,
    Chunk,
    Split,
    Timeline,
    initial_rate,
)
from gradnav.exceptions import EstimationRefused, InputError
from gradnav.live.srif import WalkSRIF
from gradnav.live.track import RESIDUAL_LIMIT, Carry, Track, start_point
from gradnav.model.quadrature import Bridge, half_width
from gradnav.solution import NavSolution, NavStatus

__all__ = ["FROZEN_RUN", "RESIDUAL_LIMIT", "OnlineNavigator", "WalkSRIF"]


def _start_track(cfg: NavConfig, problem: Problem, f: NDArray, y: NDArray, p: NDArray,
                 bridges: list[Bridge], start: int, carry: Carry | None, step: int
                 ) -> tuple[Track, NDArray, int]:
    """A part's start: its rate, the start-up fit, the buffer through a new track.

    ``y`` integrated over the part so far: unless the buffer starts at sample 0, where
    the told rate applies, the rate at its first sample comes from the data and offsets
    every later omega* of the part. Returns the track, that offset (3,) and the rows
    filtered (whole kinematics steps). A pure function of its arguments: it may run in
    a thread of its own.

    Raises
    ------
    EstimationRefused
        From the start-up fit, or with too few samples.
    """
    if isinstance(carry, Future):  # the part before's, fitted first on the same thread
        carry = carry.result()
    offset = np.zeros(3)
    y = y.copy()
    if start != 0:
        rel = y.copy()
        rel[:, :3] -= y[0, :3]
        m = problem.model.n_params
        c = None if carry is None else carry.theta[3:3 + m]
        offset = initial_rate(cfg, problem.model, f, rel, p, c) - y[0, :3]
        y[:, :3] += offset
    nb = (len(f) - 1) // step * step
    if nb < step:
        raise EstimationRefused(f"only {len(f)} samples: too few to estimate anything")
    rel_b = [dataclasses.replace(b, first=b.first - start) for b in bridges]
    point = start_point(cfg, problem, f, y, p, rel_b, start,
                        None if carry is None else carry.prior(problem))
    if carry is not None:
        noise, n = carry.pooled_noise(point.reading_noise, point.noise_samples)
        point = dataclasses.replace(point, reading_noise=noise, noise_samples=n)
    track = Track(cfg, problem, point, start, carry)
    for b in bridges:
        track.add_bridge(b)
    why = track.filter_block(f[:nb + 1], y[:nb + 1], p[:nb + 1], start, new_from=0,
                             shift=False)
    if why is not None:
        raise EstimationRefused(why)
    track.shift()
    return track, offset, nb


def _carry_of(cfg: NavConfig, problem: Problem, f: NDArray, y: NDArray, p: NDArray,
              bridges: list[Bridge], start: int, carry: Carry | Future | None, step: int
              ) -> Carry | None:
    """What a part that ended before its track ran tells of the constants.

    Its samples through the start-up fit and a track (:func:`_start_track`); the carry
    before where that refuses. A pure function of its arguments, as that one.
    """
    try:
        track, _, _ = _start_track(cfg, problem, f, y, p, bridges, start, carry, step)
    except EstimationRefused:
        return carry.result() if isinstance(carry, Future) else carry
    return track.carry() or (carry.result() if isinstance(carry, Future) else carry)


def _carry_after(job: Future, carry: Carry | Future | None) -> Carry | None:
    """The carry of a start-up's track once it ran; ``carry`` where it refused."""
    try:
        track = job.result()[0]
    except EstimationRefused:
        track = None
    got = None if track is None else track.carry()
    return got or (carry.result() if isinstance(carry, Future) else carry)


class OnlineNavigator:
    """The navigator's live answer at every sample (module docstring).

    Parameters
    ----------
    config : NavConfig
        What the navigator is told (``nav.toml``).
    init_s : float
        Seconds of samples buffered for the start-up fit of a part.
    reinit_s : float
        The same where what stays constant is carried from a part before (a
        re-initialisation): the constants are known, the fit finds the rate and the
        attitude.
    max_init_s : float
        The start-up buffer grows (x2) up to this while the start-up fit refuses.
    align_arcmin : float
        ALIGNING until the azimuth sigma is below this, arcmin; NAVIGATING after.
    degraded_s : float
        DEGRADED for this long after a missing sample, s.
    block, max_block : int
        Samples linearized together, at least and at most (whole kinematics steps): a
        block is filtered as soon as ``block`` new samples are known (the answer's extra
        lag when samples come one by one), and up to ``max_block`` at once when more
        are (push_many of a record, the catch-up after a start-up: the fixed cost of a
        block is then shared). :meth:`push` holds samples back until ``block`` of them
        are pending or the answer is asked for.
    fault_s : float
        A newtonmeter frozen or flagged for this long, up to the newest sample, is a
        FAULT while it lasts, s.
    hold_s : float
        Where the filter stands this long behind the newest sample (a gap whose bridge
        waits for the samples after it; at least the usual lag of the answer), the
        answer is INITIALISING at the newest sample, s: the attitude it has is of a
        sample too old to vouch for now, and a device that says nothing for long is
        taken for stopped.
    stop_s : float
        Where the newest samples have all been missing this long, or a newtonmeter
        frozen (the data stopped), the answer is INITIALISING at the newest sample at
        once rather than after ``hold_s``: nothing after the filter's last sample can be
        vouched for, and the silence would otherwise hide it, s (at least a frozen run,
        :data:`~gradnav.estimation.timeline.FROZEN_RUN` samples; a lost sample or two
        is no stop).
    background : bool
        Run the start-up fits in a thread of their own (module docstring).

    Attributes
    ----------
    status : NavStatus
        INITIALISING, ALIGNING, NAVIGATING or FAULT (DEGRADED is :meth:`solution`'s, for
        a while after a missing sample).
    fault : str or None
        Why the status is FAULT.
    health : dict
        What is missing and what was done about it (:attr:`health`).

    Raises
    ------
    InputError
        For start-up lengths that cannot be.
    """

    def __init__(self, config: NavConfig, init_s: float = 10.0, max_init_s: float = 40.0,
                 align_arcmin: float = 1.0, degraded_s: float = 5.0, block: int = 32,
                 max_block: int = 512, fault_s: float = 1.0, reinit_s: float = 3.0,
                 hold_s: float = 0.5, stop_s: float = 0.1,
                 background: bool = False) -> None:
        self.cfg = config
        self.h = h = config.sample_step_s
        self.model = config.build_error_model()
        self.problem = Problem(self.model, config.t_j_invariants, config.extra_unknowns)
        self.align_arcmin = float(align_arcmin)
        self.max_init_s = float(max_init_s)
        for name, v in (("init_s", init_s), ("reinit_s", reinit_s)):
            if not 0 < v <= max_init_s:
                raise InputError(f"{name}: {v} must be in (0, max_init_s = {max_init_s}]")
        self._init_first = int(round(init_s / h)) + 1
        self._reinit_first = int(round(reinit_s / h)) + 1
        self._init_n = self._init_first
        self._degraded_n = int(round(degraded_s / h))
        self._fault_n = max(1, int(round(fault_s / h)))
        self.background = bool(background)
        self._step = step = 2 * half_width(config.kinematics_order)
        self._block = step * max(1, -(-int(block) // step))
        self._max_block = max(self._block, step * (int(max_block) // step))
        # the answer's usual lag behind the newest sample stays below this
        self._hold_n = max(int(round(hold_s / h)), FROZEN_RUN + 2 * self._block + 4 * step)
        self._stop_n = max(int(round(stop_s / h)), FROZEN_RUN)
        self.timeline = Timeline(config, self.model)
        self._closed = False
        # push()'s samples not yet taken in (at most a block)
        self._pend_f = np.empty((self._block, 4, 3))
        self._pend = 0
        # the current part: its samples released, not yet filtered (the first row is the
        # last kinematics step end once the track runs), from sample _q0
        self._part = -1
        self._qf: list[NDArray] = []
        self._qy: list[NDArray] = []
        self._qp: list[NDArray] = []
        self._q0 = 0
        self._bridges: list[Bridge] = []  # of the buffer, before the track
        self._track: Track | None = None
        self._last_track: Track | None = None
        self._offset = np.zeros(3)  # the part's omega* offset (the rate at its start)
        self._carry: Carry | Future | None = None  # a Future: being fitted
        self._job: Future | None = None
        self._pool: ThreadPoolExecutor | None = None
        self._why = "start-up: collecting the first samples"
        self._fault: str | None = None  # a track or start-up that failed, until one runs
        self.starts = 0  # tracks started
        self._status_of_track = NavStatus.ALIGNING  # the track's, once it runs
        self._answer: tuple[tuple, NavSolution] | None = None  # solution()'s, by state

    # -- input -------------------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        """Sample indices so far, present or missing (the next sample's index)."""
        return self.timeline.n + self._pend

    def push(self, t: float, specific_force: ArrayLike) -> None:
        """Add one sample: time (s) and readings (4, 3) m/s^2 (as :meth:`push_many`).

        Checked at once; taken in when a block is pending or the answer is asked for.
        """
        nxt = self.timeline.next_index()
        t = float(t)
        if nxt is not None:  # the next sample's time, checked in scalars (a sample a call)
            k = nxt + self._pend
            if abs(t - (self.cfg.t0_s + k * self.h)) <= 1e-3 * self.h:
                self.push_sample(k, specific_force)
                return
        k = sample_indices(self.cfg, np.atleast_1d(t), None if nxt is None else nxt + self._pend)
        self.push_sample(k, specific_force)

    def push_sample(self, index: int, specific_force: ArrayLike) -> None:
        """Add the sample of index k, readings (4, 3) m/s^2; samples skipped are lost."""
        if self._closed:
            raise InputError("the record was finished: no more samples")
        f = np.asarray(specific_force, dtype=float)
        if f.shape != (4, 3):
            raise ValueError(f"readings must have shape (4, 3), got {f.shape}")
        if not np.isfinite(f).all():
            raise ValueError("readings contain NaN or infinite values")
        nxt = self.timeline.next_index()
        if nxt is None or index != nxt + self._pend:
            self._flush()
            self.timeline.push(f[None], index)
            self._take(self.timeline.advance())
            return
        self._pend_f[self._pend] = f
        self._pend += 1
        if self._pend == len(self._pend_f):
            self._flush()

    def _flush(self) -> None:
        """Take in push()'s pending samples."""
        if self._pend:
            n, self._pend = self._pend, 0
            self.timeline.push(self._pend_f[:n])
            self._take(self.timeline.advance())

    def push_many(self, t: ArrayLike, specific_force: ArrayLike) -> None:
        """Add samples: times (n,) s and readings (n, 4, 3) m/s^2, consecutive, in order.

        Raises
        ------
        InputError
            For a time that is not the next sample time (as
            :meth:`gradnav.estimation.navigator.Navigator.push_many`).
        ValueError
            For malformed readings.
        """
        if self._closed:
            raise InputError("the record was finished: no more samples")
        self._flush()
        t = np.asarray(t, dtype=float).ravel()
        f = np.asarray(specific_force, dtype=float)
        if len(t) != len(f):
            raise ValueError(f"{len(t)} times for {len(f)} readings")
        if not len(t):
            return
        k = sample_indices(self.cfg, t, self.timeline.next_index())
        for a in range(0, len(t), MAX_BRIDGE_WIDTH):  # bounded pieces: the buffer holds
            self.timeline.push(f[a:a + MAX_BRIDGE_WIDTH], k + a)
            self._take(self.timeline.advance())

    def push_gap(self, count: int = 1, reason: str = "lost",
                 newtonmeters: Sequence[int] = (), first: int | None = None) -> None:
        """Report ``count`` missing samples from index ``first`` (default: the next).

        Parameters
        ----------
        count : int
            Samples missing.
        reason : str
            ``lost`` (not received), ``invalid`` or ``saturated`` (flagged): counted by
            reason in :attr:`health`.
        newtonmeters : sequence of int
            The newtonmeters whose readings were flagged (listed in :attr:`health`).
        first : int, optional
            The index of the first missing sample.
        """
        self._flush()
        self.timeline.push_gap(count, reason, newtonmeters, first)
        self._take(self.timeline.advance())

    def _take(self, events: list) -> None:
        """The timeline's events: a split ends the part, chunks join the queue."""
        for ev in events:
            if isinstance(ev, Split):
                self._end_part(f"re-initialising after {ev.reason}")
            elif isinstance(ev, Bridge):
                if self._track is not None:
                    self._track.add_bridge(ev)
                else:
                    self._bridges.append(ev)
            elif isinstance(ev, Chunk):
                if ev.part != self._part:
                    if self._part >= 0:
                        self._end_part(self._why)
                    self._part = ev.part
                    self._q0 = ev.start
                    self._offset = np.zeros(3)
                self._qf.append(ev.f)
                self._qy.append(ev.y)
                self._qp.append(ev.present)
        self._consume()

    def _end_part(self, why: str) -> None:
        """The current part ends: what its track told stays, the rest starts afresh.

        A part that ended before its start-up ran (a split within its first ``init_s``)
        still tells of the constants: its samples are fitted as they are, at least
        ``reinit_s`` of them, in the background where start-ups run there (the next
        part's start-up, queued behind it, takes its carry).
        """
        if self._track is not None:
            self._carry = self._track.carry() or self._carry
            self._last_track = self._track
        elif self._job is not None:  # its start-up under way: its track's carry
            self._carry = self._executor().submit(_carry_after, self._job, self._carry)
        elif self._queued() >= self._reinit_first:
            f, y, p = self._queue()
            args = (self.cfg, self.problem, f, y, p, list(self._bridges), self._q0,
                    self._carry, self._step)
            if self.background:
                self._carry = self._executor().submit(_carry_of, *args)
            else:
                self._carry = _carry_of(*args)
        self._track = None
        self._job = None  # a start-up under way is of this part: its result is dropped
        self._qf, self._qy, self._qp = [], [], []
        self._bridges = []
        self._init_n = self._first_n()
        self._why = why

    def _first_n(self) -> int:
        """Samples a start-up fit first takes: fewer where the constants are carried."""
        return self._reinit_first if self._carry is not None else self._init_first

    # -- the estimator -----------------------------------------------------------------
    def _queue(self) -> tuple[NDArray, NDArray, NDArray]:
        f, y, p = (np.concatenate(q) for q in (self._qf, self._qy, self._qp))
        self._qf, self._qy, self._qp = [f], [y], [p]
        return f, y, p

    def _queued(self) -> int:
        return sum(len(a) for a in self._qp)

    def _consume(self, final: bool = False) -> None:
        if self._track is None and not self._start_up(final):
            return
        n_q = self._queued()
        # whole kinematics steps, at least `block` samples after the queue's first row
        while n_q - 1 >= self._block:
            f, y, p = self._queue()
            b = min(n_q - 1, self._max_block) // self._step * self._step
            if not self._filter(f[:b + 1], y[:b + 1], p[:b + 1]):
                return
            self._qf, self._qy, self._qp = [f[b:]], [y[b:]], [p[b:]]
            self._q0 += b
            n_q -= b
        if final and n_q > 1 and self._track.tail is not None:  # the record's last samples
            f, y, p = self._queue()
            cf, cy, cp, cq, ck = self._track.tail
            self._track.set_psi(cq)
            self._filter(np.concatenate([cf, f[1:]]), np.concatenate([cy, y[1:] + self._off()]),
                         np.concatenate([cp, p[1:]]), first=ck, new_from=len(cf), raw=False)
            self._qf, self._qy, self._qp = [f[-1:]], [y[-1:]], [p[-1:]]
            self._q0 += n_q - 1

    def _off(self) -> NDArray:
        out = np.zeros(self.timeline.ny)
        out[:3] = self._offset
        return out

    def _filter(self, f: NDArray, y: NDArray, p: NDArray, first: int | None = None,
                new_from: int = 1, raw: bool = True) -> bool:
        """One block through the track; False if it stopped (then re-initialising)."""
        why = self._track.filter_block(f, y + self._off() if raw else y, p,
                                       self._q0 if first is None else first, new_from)
        if why is None:
            return True
        # a sensor that changed spoils what the track and those before it told of c
        self._carry = None if self._track.constants_spoilt else (
            self._track.carry() or self._carry)
        self._last_track, self._track = self._track, None
        self._fault = why
        self._why = f"re-initialising after {why}"
        # a new start on the samples after the block (its rate from the data)
        self._qf, self._qy, self._qp = [f[-1:]], [y[-1:]], [p[-1:]]
        self._q0 = (self._q0 if first is None else first) + len(f) - 1
        self._bridges = []
        self._init_n = self._first_n()
        return False

    def _start_up(self, final: bool) -> bool:
        """Whether a track runs (after starting one); False: still initialising."""
        if self._job is not None:
            if not (self._job.done() or final):
                return False
            job, self._job = self._job, None
            return self._started(job)
        n_q = self._queued()
        if not (n_q >= self._init_n or (final and n_q)):
            return False
        f, y, p = self._queue()
        f, y, p = f[:self._init_n], y[:self._init_n], p[:self._init_n]
        args = (self.cfg, self.problem, f, y, p, list(self._bridges), self._q0, self._carry,
                self._step)
        job: Future = Future()
        if self.background and not final:
            self._job = job = self._executor().submit(_start_track, *args)
        else:
            try:
                job.set_result(_start_track(*args))
            except EstimationRefused as exc:
                job.set_exception(exc)
        job.n_buffer, job.n_bridges = len(f), len(self._bridges)
        return False if self._job is not None else self._started(job, final)

    def _executor(self) -> ThreadPoolExecutor:
        """The start-up fits' thread (one: a fit queued behind another sees its result)."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="gradnav-startup")
        return self._pool

    def _started(self, job: Future, final: bool = False) -> bool:
        try:
            track, offset, nb = job.result()
        except EstimationRefused as exc:
            n_next = 2 * (self._init_n - 1) + 1
            if final or (n_next - 1) * self.h > self.max_init_s + 1e-9:
                self._fault = (f"start-up fit refused on {job.n_buffer} samples from sample "
                               f"{self._q0}: {str(exc).splitlines()[0]}")
                self._why = "re-initialising on the samples that follow"
                # try again on the samples after these
                f, y, p = self._queue()
                keep = slice(job.n_buffer - 1, None)
                self._qf, self._qy, self._qp = [f[keep]], [y[keep]], [p[keep]]
                self._q0 += job.n_buffer - 1
                self._bridges = [b for b in self._bridges if b.first > self._q0]
                self._init_n = self._first_n()
            else:
                self._init_n = n_next
                self._why = (f"start-up: the fit on {job.n_buffer} samples from sample "
                             f"{self._q0} refused ({str(exc).splitlines()[0]}); trying "
                             f"again on {n_next}")
            return False
        self._track = track
        self._offset = offset
        self._fault = None
        self.starts += 1
        self._why = ""
        self._status_of_track = NavStatus.ALIGNING
        for b in self._bridges[job.n_bridges:]:  # made while it ran
            track.add_bridge(b)
        self._bridges = []
        f, y, p = self._queue()
        self._qf, self._qy, self._qp = [f[nb:]], [y[nb:]], [p[nb:]]
        self._q0 += nb
        return True

    def finish(self) -> NavSolution:
        """End of the record: bridge what is pending, filter the last samples.

        Gaps at the end are cut off (as the batch navigator does); after this the
        navigator takes no more samples. Returns :meth:`solution`.
        """
        if not self._closed:
            self._flush()
            self._closed = True
            self._take(self.timeline.advance(closing=True))
            self._consume(final=True)
            if self._pool is not None:
                self._pool.shutdown(wait=True)
                self._pool = None
        return self.solution()

    def _poll(self) -> None:
        """Take in what is pending: push()'s samples, a start-up that finished."""
        self._flush()
        if self._job is not None and self._job.done():
            self._consume()

    # -- output ------------------------------------------------------------------------
    def _now(self) -> tuple[NavStatus, str]:
        """The status without DEGRADED, and why."""
        evidence = self.timeline.failing_now(self._fault_n)
        if evidence is not None:
            return NavStatus.FAULT, evidence
        if self._fault is not None:
            return NavStatus.FAULT, f"{self._fault}; {self._why}"
        if self._track is None:
            return NavStatus.INITIALISING, self._why
        if self._held():
            behind = self.timeline.n - 1 - self._track.k
            stop = self.timeline.stopped(self._stop_n)
            return NavStatus.INITIALISING, (
                f"the estimate stands at sample {self._track.k}, {behind * self.h:.2f} s "
                "behind the newest: "
                + (f"{stop}, no attitude after it can be vouched for" if stop else
                   "samples missing after it, their bridge still undecided"))
        if self._track.offset_unsettled is not None:
            return NavStatus.INITIALISING, self._track.offset_unsettled
        return self._status_of_track, ""

    def _held(self) -> bool:
        if self._track is None:
            return False
        behind = self.timeline.n - 1 - self._track.k
        return behind > self._hold_n or (
            behind > 0 and self.timeline.stopped(self._stop_n) is not None)

    @property
    def hold_samples(self) -> int:
        """``hold_s`` in samples (at least the answer's usual lag behind the newest)."""
        return self._hold_n

    @property
    def stop_samples(self) -> int:
        """``stop_s`` in samples: a run of missing samples this long is a stop."""
        return self._stop_n

    @property
    def held(self) -> bool:
        """Whether the estimate stands behind the newest sample: ``hold_s``, or a stop."""
        self._poll()
        return self._held()

    @property
    def status(self) -> NavStatus:
        """INITIALISING, ALIGNING, NAVIGATING or FAULT (:meth:`solution` adds DEGRADED)."""
        self._poll()
        if self._track is not None:
            self.solution()  # the switch to NAVIGATING is the answer's
        return self._now()[0]

    @property
    def fault(self) -> str | None:
        """Why the status is FAULT (None otherwise)."""
        self._poll()
        st, why = self._now()
        return why if st == NavStatus.FAULT else None

    @property
    def bridges_made(self) -> int:
        """Gaps bridged so far."""
        self._poll()
        return self.timeline.bridges

    @property
    def health(self) -> dict:
        """What is missing and what was done about it, so far.

        The timeline's (:meth:`gradnav.estimation.timeline.Timeline.health`:
        ``lost_samples`` among those whose presence is final (all but the newest
        :data:`~gradnav.estimation.timeline.FROZEN_RUN` before :meth:`finish`),
        ``gap_count``, ``missing_by_kind`` by the reason :meth:`push_gap` was given and
        ``frozen``, ``corrupted`` (found by the timeline), ``splits``); ``bridges``: gaps
        bridged; ``flagged_newtonmeters``, ``frozen_newtonmeters``: indices (0..3) ever
        flagged by the receiver or found frozen; ``frozen_now``: those frozen at the
        newest sample; ``starts``: tracks started (1 + re-initialisations);
        ``status_reason``: why it initialises or is in fault, empty otherwise;
        ``residual_per_row``: the cost the last block's samples added per whitened
        tensor row (~1 where the model holds), ``residual_per_row_max`` and
        ``residual_max_sample``: the largest of one sample so far and that sample (of the
        current track; None before its first block); ``offsets_found``: (sample, RMS in
        s^-2) of each constant error of the tensor the current track found
        (:data:`gradnav.live.track.OFFSET_LIMIT`); ``fault``: the FAULT's reason or None.
        """
        self._poll()
        tl = self.timeline
        st, why = self._now()
        tr = self._track or self._last_track
        return {
            **tl.health(),
            "bridges": tl.bridges,
            "flagged_newtonmeters": sorted(tl.flagged),
            "frozen_newtonmeters": [nm for nm in range(4) if tl.frozen[nm]],
            "frozen_now": tl.frozen_now(),
            "starts": self.starts,
            "status_reason": why,
            "residual_per_row": None if tr is None else tr.residual,
            "residual_per_row_max": None if tr is None else tr.residual_max,
            "residual_max_sample": None if tr is None else tr.residual_at,
            "offsets_found": [] if tr is None else list(tr.offsets_found),
            "fault": why if st == NavStatus.FAULT else None,
        }

    def _estimate(self) -> Track:
        self._poll()
        tr = self._track or self._last_track
        if tr is None:
            raise EstimationRefused("no estimate yet: the navigator is initialising")
        return tr

    @property
    def sample(self) -> int:
        """The last sample the estimate refers to (-1 before the start-up)."""
        self._poll()
        return -1 if self._track is None else self._track.k

    @property
    def theta(self) -> NDArray[np.float64]:
        """Delta omega0 (s^-1, at the track's start), c[, k2, k3] at the last sample."""
        return self._estimate().theta

    @property
    def mat_ref(self) -> NDArray[np.float64]:
        """C* = C(t_ref) of the current track (its first sample), mat_je."""
        return self._estimate().mat_ref

    @property
    def walk(self) -> NDArray[np.float64]:
        """W at the last filtered sample, s^-1."""
        return self._estimate().walk

    @property
    def covariance(self) -> NDArray[np.float64]:
        """Covariance of (Delta omega0, c, attitude, u), as ``SmoothResult.cov``."""
        return self._estimate().covariance

    @property
    def mat_je(self) -> NDArray[np.float64]:
        """The attitude at the last filtered sample, ``C = F C* Psi`` (3, 3)."""
        return self._estimate().mat_je

    @property
    def rate(self) -> NDArray[np.float64]:
        """Omega (s^-1) at the last filtered sample."""
        return self._estimate().rate

    @property
    def branch(self):
        """How the current track's branch was decided."""
        return self._estimate().branch

    @property
    def reading_noise(self) -> float:
        """The start-up fit's reading noise, m/s^2."""
        return self._estimate().reading_noise

    def sigma(self) -> dict:
        """1 sigma of the current answer, as the methods' ``sigma`` (``method_sigma``)."""
        return self._estimate().sigma()

    def solution(self) -> NavSolution:
        """The current answer (:class:`~gradnav.solution.NavSolution`).

        The same object again while nothing new was filtered (asked at the publishing
        rate, it is computed once a block). Without an attitude (initialising, in
        fault) it names the newest sample taken, so that a publisher goes on saying so
        at its rate.
        """
        self._poll()
        status, _ = self._now()
        tr = self._track
        if tr is None or status in (NavStatus.FAULT, NavStatus.INITIALISING):
            # the newest sample taken; before any was pushed, -1 (it names none)
            newest = min(max(self.timeline.n - 1, 0), self.n_samples - 1)
            return NavSolution(newest, status, 0.0, 0.0, 0.0)
        degraded = tr.k <= self.timeline.last_missing + self._degraded_n
        key = (id(tr), tr.k, self._status_of_track, degraded)
        if self._answer is not None and self._answer[0] == key:
            return self._answer[1]
        sig = tr.sigma()
        az = sig["azimuth_arcmin"]
        if self._status_of_track == NavStatus.ALIGNING and az < self.align_arcmin:
            self._status_of_track = NavStatus.NAVIGATING
        status = NavStatus.DEGRADED if degraded else self._status_of_track
        sol = NavSolution.from_mat_je(tr.k, status, tr.mat_je,
                                      sigma_vertical_arcsec=sig["vertical_arcsec"],
                                      sigma_azimuth_arcmin=az, rate=tr.rate)
        self._answer = ((id(tr), tr.k, self._status_of_track, degraded), sol)
        return sol

