"""Streaming: back-to-back on a bus, pacing, ENOBUFS, logs, third-party decoders, commands.

The back-to-back tests are a class whose bus is two class attributes (python-can's
pattern): :class:`TestBackToBackVirtual` runs them on the in-process virtual bus and
:class:`TestBackToBackSocketcan` reruns them on a real ``vcan0`` when one is there.
"""

from __future__ import annotations

import argparse
import errno
import io
import json
import sys
import threading
import uuid
from importlib import resources
from pathlib import Path

import can
import can.player
import numpy as np
import pytest
from _support import cantools_decode

from gradnav.bus import frames as F
from gradnav.bus.busreader import BusReader
from gradnav.bus.bustiming import bus_load
from gradnav.bus.profiles import CLASSIC, get_profile
from gradnav.bus.receiver import Receiver, read_log
from gradnav.cliutil import build_parser, dispatch
from gradnav.commands import listen
from gradnav.samples import Sample
from testbed.bus import streaming
from testbed.bus.streaming import StreamStats, parse_pace, stream
from testbed.commands import run as run_cmd

H = 0.01
DBC = resources.files("gradnav.data").joinpath("gradnav.dbc")
CANTOOLS = Path(sys.executable).with_name("cantools")


def truth(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, 4, 3)) * 9.81


def exact(samples: list[Sample], x: np.ndarray) -> bool:
    q = F.quantize(x)[0]
    return [s.index for s in samples] == list(range(len(x))) and all(
        np.array_equal(s.specific_force.view(np.int64), q[s.index].view(np.int64))
        for s in samples)


class TestBackToBackVirtual:
    """Streamer and receiver on one bus; subclasses override the two bus attributes."""

    INTERFACE = "virtual"
    CHANNEL: str | None = None  # None: a fresh virtual channel per test

    def channel(self) -> str:
        return self.CHANNEL if self.CHANNEL is not None else f"b2b-{uuid.uuid4().hex[:8]}"

    def open(self, channel: str, fd: bool) -> can.BusABC:
        return can.Bus(interface=self.INTERFACE, channel=channel, fd=fd)

    def roundtrip(self, x: np.ndarray, profile: str, **kw) -> tuple[list[Sample], StreamStats,
                                                                      Receiver]:
        chan = self.channel()
        fd = get_profile(profile).fd
        rxbus, txbus = self.open(chan, fd), self.open(chan, fd)
        rx = Receiver(profile, sample_step=H)
        try:
            with BusReader(rxbus, rx) as reader:
                stats = stream(list(enumerate(x)), txbus, profile=profile, sample_step=H, **kw)
                got = [e for e in reader.events(duration=10.0, idle=0.3) if e is not None]
        finally:
            txbus.shutdown()
            rxbus.shutdown()
        return [e for e in got if isinstance(e, Sample)], stats, rx

    @pytest.mark.parametrize("profile", ["classic", "fd"])
    def test_stream_is_bit_exact(self, profile):
        x = truth(400)
        x[17, 1, 2] = 1e3  # one saturated reading
        samples, stats, rx = self.roundtrip(x, profile)
        assert stats.samples == 400 and stats.frames == 400 * {"classic": 13, "fd": 5}[profile]
        assert stats.profile == profile
        assert exact(samples, x)
        assert rx.stats.received == stats.frames == rx.stats.used
        assert rx.stats.saturated_readings == 1 and rx.stats.missing_samples == 0

    def test_realtime_pace_keeps_the_schedule(self):
        x = truth(60)
        samples, stats, _ = self.roundtrip(x, "classic", pace="realtime")
        assert exact(samples, x)
        # Sample 59 is due 0.59 s after sample 0 and is never sent early; the upper
        # bound only tells pacing from "max" (~5 ms) on a loaded machine.
        assert 0.59 <= stats.elapsed_s < 0.59 + 0.5

    def test_speed_multiplier(self):
        x = truth(201)
        _, stats, _ = self.roundtrip(x, "fd", pace=4.0)
        # 2 s of samples at x4: never ahead of 0.5 s, and well short of real time (2 s)
        # even on a loaded machine or in the UML guest.
        assert 0.5 <= stats.elapsed_s < 1.5


@pytest.mark.socketcan
@pytest.mark.usefixtures("vcan")
class TestBackToBackSocketcan(TestBackToBackVirtual):
    INTERFACE = "socketcan"
    CHANNEL = "vcan0"


# ------------------------------------------------------------------ ENOBUFS


class _FullBus(can.BusABC):
    """Refuses sends with ENOBUFS on a pattern, as python-can's SocketCAN send does."""

    def __init__(self, refuse):
        super().__init__(channel="full")
        self.refuse, self.calls, self.sent, self.refused = refuse, 0, [], 0

    def send(self, msg, timeout=None):
        self.calls += 1
        if self.refuse(self.calls):
            self.refused += 1
            raise can.CanOperationError("Failed to transmit: No buffer space available",
                                        errno.ENOBUFS)
        self.sent.append(msg)

    def _recv_internal(self, timeout):
        return None, False


def test_enobufs_is_retried_and_counted_never_dropped():
    x = truth(30)
    bus = _FullBus(lambda n: n % 7 in (3, 4, 5))  # bursts of three refusals
    stats = stream(list(enumerate(x)), bus, sample_step=H)
    bus.shutdown()
    assert stats.enobufs_retries == bus.refused > 0
    assert len(bus.sent) == stats.frames == 30 * 13
    rx = Receiver(sample_step=H)
    assert exact([e for e in rx.iter(bus.sent) if isinstance(e, Sample)], x)


def test_bus_that_never_drains_fails_loudly():
    bus = _FullBus(lambda n: n > 5)
    with pytest.raises(can.CanOperationError, match="transmit queue full .* does not drain"):
        stream([(0, np.zeros((4, 3)))], bus, sample_step=H, max_retry_s=0.05)
    bus.shutdown()


class _Clock:
    """Stands in for :mod:`time` in testbed.bus.streaming: time moves only when the code
    sleeps or a fake bus blocks, so time-budget tests are exact and cannot flake."""

    def __init__(self) -> None:
        self.now = 0.0

    def monotonic(self) -> float:
        return self.now

    def time(self) -> float:
        return 1e9 + self.now

    def sleep(self, s: float) -> None:
        self.now += max(0.0, s)


class _BlockingFullBus(can.BusABC):
    """python-can's SocketCAN send on a full queue: select() waits ``timeout``, then
    "Transmit buffer full". Refuses the first ``refuse`` attempts (all if None)."""

    def __init__(self, clock: _Clock, refuse: int | None = None, per_frame: float = 0.0):
        super().__init__(channel="blocking")
        self.clock, self.refuse, self.per_frame = clock, refuse, per_frame
        self.calls, self.starts, self.sent = 0, [], []

    def send(self, msg, timeout=None):
        self.calls += 1
        self.starts.append(self.clock.now)
        if self.refuse is None or self.calls <= self.refuse:
            self.clock.sleep(timeout)
            raise can.CanOperationError("Transmit buffer full")
        self.clock.sleep(self.per_frame)  # wire time of an accepted frame
        self.sent.append((self.clock.now, msg))

    def _recv_internal(self, timeout):
        return None, False


def test_retry_budget_counts_the_time_send_blocks(monkeypatch):
    clock = _Clock()
    monkeypatch.setattr(streaming, "time", clock)
    bus = _BlockingFullBus(clock)
    with pytest.raises(can.CanOperationError, match=r"full for 0\.05 s .* does not drain"):
        stream([(0, np.zeros((4, 3)))], bus, sample_step=H, max_retry_s=0.05,
               send_timeout=0.02)
    bus.shutdown()
    # gave up once 0.05 s had passed since the first attempt, blocked sends included
    # (before: only the backoff sleeps counted; 17 sends x 0.02 s made it 0.39 s)
    assert 0.05 <= clock.now < 0.05 + 1e-3


def test_longest_retry_includes_blocked_sends(monkeypatch):
    clock = _Clock()
    monkeypatch.setattr(streaming, "time", clock)
    bus = _BlockingFullBus(clock, refuse=3)
    stats = stream([(0, np.zeros((4, 3)))], bus, sample_step=H, send_timeout=0.01)
    bus.shutdown()
    assert stats.frames_retried == 1 and stats.enobufs_retries == 3
    # oracle: the bus's own clock from the frame's first attempt to its acceptance
    assert stats.longest_retry_s == pytest.approx(bus.sent[0][0] - bus.starts[0], abs=1e-12)
    assert stats.longest_retry_s > 3 * 0.01  # three blocked sends, then the backoff


def test_late_samples_at_a_speed_multiple_use_the_paced_period(monkeypatch):
    clock = _Clock()
    monkeypatch.setattr(streaming, "time", clock)
    per_frame, speed, n = 0.3e-3, 4.0, 8
    bus = _BlockingFullBus(clock, refuse=0, per_frame=per_frame)
    stats = stream(list(enumerate(truth(n))), bus, sample_step=H, pace=speed)
    bus.shutdown()
    # The bus takes 13 x 0.3 ms = 3.9 ms a sample, the x4 pace allows 2.5 ms: sample i
    # starts i x 1.4 ms late; late means behind by more than one paced period.
    lateness = [i * (13 * per_frame - H / speed) for i in range(n)]
    assert stats.late_samples == sum(t > H / speed for t in lateness) == 6
    assert stats.max_lateness_s == pytest.approx(lateness[-1], abs=1e-12)


def test_other_send_errors_are_not_retried():
    class Broken(_FullBus):
        def send(self, msg, timeout=None):
            raise can.CanOperationError("Failed to transmit: Network is down", errno.ENETDOWN)

    bus = Broken(lambda n: False)
    with pytest.raises(can.CanOperationError, match="Network is down"):
        stream([(0, np.zeros((4, 3)))], bus, sample_step=H)
    bus.shutdown()


def test_bad_stream_input_is_named():
    bus = _FullBus(lambda n: False)
    with pytest.raises(ValueError, match=r"samples\[1\]: index 0 does not increase"):
        stream([(0, np.zeros((4, 3))), (0, np.zeros((4, 3)))], bus, sample_step=H)
    with pytest.raises(ValueError, match=r"samples\[0\] \(index 0\): specific_force: shape"):
        stream([(0, np.zeros(3))], bus, sample_step=H)
    with pytest.raises(ValueError, match="log: x.txt: extension must be one of"):
        stream([], bus, sample_step=H, log="x.txt")
    bus.shutdown()
    assert parse_pace("x2.5") == 2.5 and parse_pace("REALTIME") == "realtime"
    with pytest.raises(argparse.ArgumentTypeError, match="--pace: expected"):
        parse_pace("x0")


# ------------------------------------------------------------------ logs


def _stream_to_log(x: np.ndarray, path: Path, profile: str) -> None:
    bus = can.Bus(interface="virtual", channel=f"log-{uuid.uuid4().hex[:8]}")
    try:
        stream(list(enumerate(x)), bus, profile=profile, sample_step=H, log=path)
    finally:
        bus.shutdown()


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
@pytest.mark.parametrize("profile", ["classic", "fd"])
def test_log_round_trip(tmp_path, suffix, profile):
    x = truth(120, seed=5)
    path = tmp_path / f"traffic{suffix}"
    _stream_to_log(x, path, profile)
    rx = Receiver(profile, sample_step=H)
    samples = [e for e in read_log(path, rx) if isinstance(e, Sample)]
    assert exact(samples, x)
    assert rx.stats.rejected_total == 0
    # the log keeps the nominal schedule: 100 samples/s of frame time
    assert rx.stats.span_s == pytest.approx(119 * H, abs=2e-3)


@pytest.mark.parametrize("profile", ["classic", "fd"])
def test_cantools_decode_cli_agrees(tmp_path, profile):
    x = truth(25, seed=6)
    path = tmp_path / "traffic.log"
    _stream_to_log(x, path, profile)
    got = cantools_decode(path, DBC, profile == "fd", 25)
    assert np.array_equal(got.view(np.int64), F.quantize(x)[0].view(np.int64))


def test_python_can_player_replays_our_log(tmp_path, monkeypatch):
    x = truth(40, seed=7)
    path = tmp_path / "traffic.log"
    _stream_to_log(x, path, "fd")
    chan = f"play-{uuid.uuid4().hex[:8]}"
    rxbus = can.Bus(interface="virtual", channel=chan)
    rx = Receiver("fd", sample_step=H)
    monkeypatch.setattr(sys, "argv", ["can.player", "-i", "virtual", "-c", chan, "--fd",
                                      "--ignore-timestamps", str(path)])
    try:
        with BusReader(rxbus, rx) as reader:
            can.player.main()
            got = [e for e in reader.events(duration=5.0, idle=0.3) if e is not None]
    finally:
        rxbus.shutdown()
    assert exact([e for e in got if isinstance(e, Sample)], x)


# ------------------------------------------------------------------ commands


class _FakeRun:
    def __init__(self, x):
        self.specific_force, self.sample_step = x, H
        self.t = np.arange(len(x)) * H
        self.saved = None

    def save(self, out):
        self.saved = out


def _parser(module) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    module.add_parser(p.add_subparsers(required=True))
    return p


def test_testbed_run_streams_logs_and_saves(tmp_path, monkeypatch):
    x = truth(150, seed=8)
    fake = _FakeRun(x)
    calls = {}

    def simulate(path, duration=None, seed=0, ideal=False, progress=True):
        calls.update(path=path, duration=duration, seed=seed)
        return fake

    monkeypatch.setitem(sys.modules, "testbed.world.simulation",
                        type(sys)("testbed.world.simulation"))
    sys.modules["testbed.world.simulation"].simulate = simulate
    scenario = tmp_path / "scene.xml"
    scenario.write_text("<mujoco/>")
    chan = f"run-{uuid.uuid4().hex[:8]}"
    args = _parser(run_cmd).parse_args(
        ["run", str(scenario), "-i", "virtual", "-c", chan, "--seed", "3", "--duration", "1.5",
         "--log", str(tmp_path / "t.blf"), "--out", str(tmp_path / "out")])
    paces = []
    real_stream = run_cmd.stream

    def recording_stream(*a, **kw):
        paces.append(kw["pace"])
        return real_stream(*a, **kw)

    monkeypatch.setattr(run_cmd, "stream", recording_stream)
    rxbus = can.Bus(interface="virtual", channel=chan)
    try:
        assert args.func(args) == 0
        assert paces == ["max"]  # virtual bus: default pace is max, not real time
        rx = Receiver(sample_step=H)
        frames = []
        while (m := rxbus.recv(0.2)) is not None:
            frames.append(m)
    finally:
        rxbus.shutdown()
    assert exact([e for e in rx.iter(frames) if isinstance(e, Sample)], x)
    assert calls == {"path": scenario, "duration": 1.5, "seed": 3}
    assert fake.saved == tmp_path / "out"
    assert exact([e for e in read_log(tmp_path / "t.blf") if isinstance(e, Sample)], x)


def test_testbed_run_bad_input_is_named(tmp_path, capsys):
    parser = build_parser("testbed", "testbed.commands", ("run",), "test")
    assert dispatch(parser, ["run", str(tmp_path / "nope.xml"), "-i", "virtual"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith("nope.xml: no such scenario file"), err


def test_gradnav_listen_on_a_log_writes_json(tmp_path):
    x = truth(200, seed=9)
    x[50, 0, 0] = -1e3
    log = tmp_path / "t.log"
    _stream_to_log(x, log, "classic")
    # damage the log: drop one frame, corrupt another
    lines = log.read_text().splitlines()
    del lines[13 * 70 + 4]
    bad = lines[13 * 90 + 2]
    lines[13 * 90 + 2] = bad[:-4] + ("0" if bad[-3] != "0" else "1") + bad[-3:]
    log.write_text("\n".join(lines) + "\n")
    out = tmp_path / "health.json"
    args = _parser(listen).parse_args(["listen", "--log", str(log), "--json", str(out),
                                       "--quiet"])
    assert args.func(args) == 0
    rep = json.loads(out.read_text())
    st = rep["stats"]
    assert st["samples"] == 198 and st["missing_samples"] == 2 and st["gaps"] == 2
    assert st["crc_failures"] == 1 and st["saturated_readings"] == 1
    assert st["received"] == st["used"] + st["rejected_total"] == 200 * 13 - 1
    assert rep["sample_rate_hz"] == pytest.approx(198 / (199 * H + 12 * 135e-6), rel=1e-3)
    # frames stamped at their wire spacing: measured load == the planned worst case
    assert rep["bus_load"] == pytest.approx(bus_load(100.0, CLASSIC), rel=0.01)
    assert rep["profile"] == "classic" and rep["fd"] is False


class _Watch(io.StringIO):
    """A stderr that sets ``seen`` once ``text`` was written (from any thread)."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.text, self.seen, self._lock = text, threading.Event(), threading.Lock()

    def write(self, s: str) -> int:
        with self._lock:
            n = super().write(s)
            if self.text in self.getvalue():
                self.seen.set()
        return n


def test_gradnav_listen_live_on_a_bus(tmp_path, monkeypatch):
    x = truth(50, seed=10)
    chan = f"listen-{uuid.uuid4().hex[:8]}"
    out = tmp_path / "live.json"
    args = _parser(listen).parse_args(["listen", "-i", "virtual", "-c", chan, "--fd",
                                       "--duration", "1.0", "--json", str(out), "--quiet"])
    err = _Watch("listening on")
    monkeypatch.setattr(sys, "stderr", err)
    th = threading.Thread(target=args.func, args=(args,))
    th.start()
    # listen prints this once its bus is open and drained: frames sent now arrive
    assert err.seen.wait(10.0), f"no 'listening on' line: {err.getvalue()!r}"
    tx = can.Bus(interface="virtual", channel=chan)
    try:
        stream(list(enumerate(x)), tx, profile="fd", sample_step=H)
    finally:
        tx.shutdown()
    th.join(5.0)
    assert not th.is_alive()
    st = json.loads(out.read_text())["stats"]
    assert st["samples"] == 50 and st["rejected_total"] == 0


def test_gradnav_listen_rejects_bus_and_log_together(tmp_path, capsys):
    log = tmp_path / "t.log"
    log.write_text("")
    parser = build_parser("gradnav", "gradnav.commands", ("listen",), "test")
    assert dispatch(parser, ["listen", "--log", str(log), "-i", "virtual"]) == 2
    err = capsys.readouterr().err
    assert err == "gradnav listen: error: give either -i/-c (a bus) or --log FILE, not both\n"
