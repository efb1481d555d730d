"""What happens between two samples of a ``testbed hil`` run.

The in-process device (if any) is polled, the answers on the bus are read and scored
(:class:`testbed.hil.dut.LiveScore`), the controller acts on them, and the device is
started or restarted when it is due.
"""

from __future__ import annotations

import signal
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import can
import numpy as np

from gradnav import interrupts
from gradnav.bus.navframes import NavDecoder
from gradnav.bus.profiles import FrameProfile
from gradnav.exceptions import (
    FrameError,
    InputError,
    Interrupted,
)
from gradnav.record import (
    save_npz,
    write_json,
)
from testbed.hil.dut import LiveScore
from testbed.world.live import LiveWorld

if TYPE_CHECKING:
    from testbed.hil.traffic import TrafficLog
    from testbed.world.controllers import Controller


class Exchange:
    """What happens between two samples.

    The in-process device (if any) is polled, the answers on the bus are read and
    scored, and the controller acts on them. The scorer's socket also sees each
    sample's SYNC and last reading frame: their bus timestamps say when a sample's data
    had all gone out (an answer completed before that is ahead of its data).
    """

    #: Frames read at most per call of :meth:`drain`: a babbling device cannot stall the
    #: world (the rest wait for the next sample).
    MAX_DRAIN = 20_000

    def __init__(self, world: LiveWorld, ctrl: Controller, profile: FrameProfile,
                 rate_hz: float) -> None:

        self.world, self.ctrl, self.h = world, ctrl, world.sample_step
        self.profile = profile
        self.decoder = NavDecoder(profile)
        n = len(world.t)
        # when each sample went out, wall clock: an answer's latency is from there
        self.sent = np.full(n, np.nan)
        # bus timestamp of each sample's last reading frame (or of the next SYNC)
        self.data_out = np.full(n, np.nan)
        self.score = LiveScore(world.mat_je, self.h, rate_hz, sent_at=self.sent,
                               data_out=self.data_out)
        sync, last = profile.frames.sync, profile.frames.readings[-1]
        self._sync_key = (sync.extended, sync.frame_id)
        self._last_key = (last.extended, last.frame_id)
        self._reading_keys = {(lay.extended, lay.frame_id) for lay in profile.layouts}
        self._cur: int | None = None  # the newest SYNC's sample index
        self._high = -1  # the highest SYNC index seen
        self.device = None  # an in-process BusNavigator, polled here
        self.make_device: Callable[[], Any] | None = None  # a new one (start, restart)
        self.start_k, self.restart_ks = 0, set()
        self.bus: can.BusABC | None = None  # the testbed's listening socket
        self.discard: can.BusABC | None = None  # a socket whose frames nobody reads
        self.log: TrafficLog | None = None  # the traffic log the answers join (virtual)
        self.latest = None
        self.k = -1  # the last sample sent whole
        self.refused: InputError | None = None  # the batch estimate's refusal
        self.outages: list[tuple[int, int]] = []  # faults' windows, samples [first, stop)
        self.recorded = False  # the whole run's record is written
        #: Set by the main thread when it stops (Ctrl-C, SIGTERM, a failure): the world
        #: thread stops after the sample it is sending.
        self.stop = threading.Event()

    def schedule(self, start_s: float, restarts_s: Sequence[float]) -> None:
        """When the built-in device starts and is restarted, s (:func:`run_hil`)."""
        n = len(self.world.t)
        for t, what in ((start_s, "start"), *((r, "restart") for r in restarts_s)):
            k = round(float(t) / self.h)
            if not 0 <= k < n:
                raise InputError(f"device {what} at {t} s: outside the run (0 to "
                                 f"{self.world.t[-1]:g} s)")
        self.start_k = round(float(start_s) / self.h)
        self.restart_ks = {round(float(r) / self.h) for r in restarts_s}

    def device_due(self, k: int) -> str | None:
        """``start`` or ``restart`` when the device is due to (re)start before sample k."""
        if k == self.start_k:
            return "start"
        return "restart" if k in self.restart_ks and k > self.start_k else None

    def listen(self, bus: can.BusABC, discard: can.BusABC | None = None) -> None:
        """Score the answers on ``bus``; empty ``discard`` as it goes.

        A virtual bus's queue has no bound: the streamer's own socket, never read,
        would keep every answer.
        """
        self.bus, self.discard = bus, discard

    def attach(self, make_device: Callable[[], Any]) -> None:
        """The in-process device: ``make_device()`` makes a new one.

        At its start and on each restart; the first is made now if it is due from
        sample 0.
        """
        self.make_device = make_device
        if self.device_due(0):
            self.device = make_device()

    def _new_device(self) -> None:
        if self.device is not None:
            self.device.bus.shutdown()
        self.device = self.make_device()

    def after(self, k: int) -> None:
        """Sample k went out."""
        self.k = k
        self.sent[k] = time.monotonic()
        if self.device is not None:
            try:
                self.device.poll()
            except Exception as exc:  # the device under test died: it is silent from now
                self._device_died(exc)
        self.drain()
        if self.discard is not None:
            while self.discard.recv(0.0) is not None:
                pass
        self.ctrl.step(k * self.h)
        if self.make_device is not None and self.device_due(k + 1):
            self._new_device()  # it joins the bus before sample k + 1
        if self.stop.is_set():
            raise Interrupted(interrupts.received() or signal.SIGINT)

    def _device_died(self, exc: Exception) -> None:
        """An in-process device raised: keep why (its traceback: a bug to find), drop it."""
        where = traceback.extract_tb(exc.__traceback__)[-1]
        text = str(exc).strip()
        self.score.device_error = (f"{type(exc).__name__}: "
                                   f"{text.splitlines()[0] if text else ''} "
                                   f"({Path(where.filename).name}:{where.lineno}, "
                                   f"after sample {self.k})")
        self.device.bus.shutdown()
        self.device = None

    def drain(self) -> None:
        """Read and score the answers waiting (at most :attr:`MAX_DRAIN` frames)."""
        recv, feed = self.bus.recv, self.decoder.feed
        for _ in range(self.MAX_DRAIN):
            msg = recv(0.0)
            if msg is None:
                return
            key = (bool(msg.is_extended_id), msg.arbitration_id)
            if key == self._sync_key or key == self._last_key:
                self._data(msg, key == self._sync_key)
                continue
            sol = feed(msg)
            if self.log is not None and key not in self._reading_keys:
                self.log.answer(msg)  # the streamer logs the readings itself
            if sol is not None:
                self.score.add(sol, self.k, time.monotonic(), msg.timestamp)
                self.ctrl.observe(sol, self.k * self.h)
                self.latest = sol

    def _data(self, msg: can.Message, is_sync: bool) -> None:
        """A SYNC or a last reading frame: when the data of a sample had all gone out."""
        cur, out = self._cur, self.data_out
        if cur is not None and 0 <= cur < len(out) and np.isnan(out[cur]):
            out[cur] = msg.timestamp  # its last frame, or the next sample's SYNC
        if is_sync:
            try:
                self._cur = int(self.profile.decode(msg).index)
            except (FrameError, AttributeError):  # a corrupted SYNC: no index to go by
                self._cur = None
                return
            # samples between the newest SYNC seen and this one lost theirs: whatever of
            # their data reached the bus went out before this SYNC (a device that
            # bridges them answers after it; reordered samples only make this later)
            j = self._cur
            if j > self._high + 1:
                gap = out[max(self._high + 1, 0):min(j, len(out))]
                gap[np.isnan(gap)] = msg.timestamp
            self._high = max(self._high, j)

    def finish(self, wait_s: float) -> None:
        """The last sample went out: let the device answer it, listen ``wait_s`` more."""
        t_end = time.time()  # every sample's data is out on the bus by now
        if self.device is not None:
            try:
                self.device.finish()
            except Exception as exc:  # the device under test died at the end
                self._device_died(exc)
        end = time.monotonic() + wait_s
        while True:
            self.drain()
            if time.monotonic() >= end:
                break
            time.sleep(0.05)
        # the newest sample seen, and those after it whose SYNC was lost: out by t_end
        cur = self._cur
        if cur is not None and 0 <= cur < len(self.data_out) and np.isnan(self.data_out[cur]):
            self.data_out[cur] = t_end
        tail = self.data_out[self._high + 1:self.k + 1]
        tail[np.isnan(tail)] = t_end
        self.decoder.flush()  # an epoch still open is incomplete
        self.score.decoder_stats = dict(self.decoder.stats)

    def text(self) -> str:
        """The live answer for the display."""
        sol, a = self.latest, self.score.answers
        if sol is None:
            return "no answer yet"
        line = f"{sol.status.name.lower()} (t {sol.sample * self.h:.1f} s)"
        if a and np.isfinite(a[-1].azimuth):
            line += (f": vertical {a[-1].vertical:.3g}″ (σ {a[-1].sigma_vertical:.2g}), "
                     f"azimuth {a[-1].azimuth:+.3g}′ (σ {a[-1].sigma_azimuth:.2g})")
        return line

    def save(self, out: Path, dut: str, n: int | None = None) -> None:
        """``live.json`` (the score) and ``live.npz`` (its series, the tilt, the commands).

        ``n``: the samples sent (a run stopped early); every one stepped otherwise.
        """
        n = self.world.done if n is None else min(n, self.world.done)
        streamed = (n - 1) * self.h  # the last sample's time
        outages = [(a * self.h, b * self.h) for a, b in self.outages]
        summary = {"dut": dut, **self.score.summary(streamed, outages),
                   "controller": self.world.params["controller"]}
        if n < len(self.world.t):
            summary.update(complete=False, samples_of_planned=[n, len(self.world.t)])
        truth = self.world.stepped_mat_je()[:n]
        tilt = np.degrees(np.arccos(np.clip(truth[:, 2, 2], -1.0, 1.0)))
        series = {f"answer.{k}": v for k, v in self.score.series().items()}
        series["truth.t"] = self.world.t[:n]
        series["truth.tilt_deg"] = tilt
        if self.ctrl.acts:
            hist = self.ctrl.history()
            series.update({f"control.{k}": v for k, v in hist.items()})
            settle = float(self.world.params.get("level_settle_s", 0.0) or 0.0)
            after = series["truth.t"] >= settle
            summary["tilt"] = {"settle_s": settle,
                               "max_deg_after_settle": float(tilt[after].max()) if after.any()
                               else None,
                               "rms_deg_after_settle": float(np.sqrt(np.mean(tilt[after] ** 2)))
                               if after.any() else None,
                               "engaged_fraction": float(np.mean(hist["engaged"]))
                               if len(hist["engaged"]) else 0.0}
        write_json(out / "live.json", summary)
        save_npz(out / "live.npz", **series)
