"""``gradnav navigate`` and its bus side: answers never keep a stream alive.

A navigator that publishes on a timer (as a board does) shares the bus with the
readings: a listener's ``--idle`` must count only the readings' frames, or it would
never end while the board runs.
"""

from __future__ import annotations

import json
import threading
import time

import can
import numpy as np
from _support import ROOT, one_line_error, run_cli

from gradnav.bus.busreader import BusReader
from gradnav.bus.navframes import NavEncoder
from gradnav.bus.receiver import Receiver
from gradnav.estimation.navconfig import from_dict
from gradnav.live.navigate import BusNavigator
from gradnav.solution import NavSolution, NavStatus
from testbed.world.simulation import simulate


class Babbler(threading.Thread):
    """Answers at 50 Hz, whatever it hears, until stopped."""

    def __init__(self, channel: str, stop: threading.Event) -> None:
        super().__init__(daemon=True)
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.enc, self.stop = NavEncoder("classic"), stop
        self.sent = 0

    def run(self) -> None:
        try:
            k = 0
            while not self.stop.is_set():
                for msg in self.enc.encode(NavSolution.from_mat_je(k, NavStatus.NAVIGATING,
                                                                   np.eye(3))):
                    self.bus.send(msg)
                self.sent += 1
                k += 1
                time.sleep(0.02)
        finally:
            self.bus.shutdown()


def stream_readings(channel: str, n: int = 50) -> None:
    from testbed.bus.streaming import stream

    run = simulate(ROOT / "models" / "paper1993.xml", duration=(n - 1) * 0.01, seed=0)
    with can.Bus(interface="virtual", channel=channel) as bus:
        stream(enumerate(run.specific_force), bus, sample_step=0.01, pace="max")


def test_a_listeners_idle_ends_while_a_navigator_keeps_answering():
    channel = "idle-babbler"
    stop = threading.Event()
    rx_bus = can.Bus(interface="virtual", channel=channel)
    babbler = Babbler(channel, stop)
    babbler.start()
    try:
        rx = Receiver("classic")
        with BusReader(rx_bus, rx) as reader:
            stream_readings(channel)
            t0 = time.monotonic()
            events = [ev for ev in reader.events(duration=10.0, idle=0.5) if ev is not None]
            waited = time.monotonic() - t0
    finally:
        stop.set()
        babbler.join(5)
        rx_bus.shutdown()
    assert len(events) == 50 and waited < 3.0, waited  # not the 10 s duration
    assert rx.stats.navigator_frames > 0 and rx.stats.received == 13 * 50
    assert babbler.sent > 10


def test_gradnav_navigates_idle_ends_while_another_navigator_keeps_answering():
    channel = "serve-babbler"
    run = simulate(ROOT / "models" / "paper1993.xml", duration=0.5, seed=0)
    stop = threading.Event()
    bus = can.Bus(interface="virtual", channel=channel)
    babbler = Babbler(channel, stop)
    babbler.start()
    done = threading.Event()

    def serve() -> None:
        BusNavigator(bus, from_dict(run.nav), "classic").serve(idle_s=0.5)
        done.set()

    server = threading.Thread(target=serve, daemon=True)
    try:
        server.start()
        time.sleep(0.2)
        stream_readings(channel)
        assert done.wait(5.0), "gradnav navigate kept serving on another node's answers"
    finally:
        stop.set()
        babbler.join(5)
        server.join(5)
        bus.shutdown()


def test_navigate_refuses_a_bad_nav_file_in_one_line(tmp_path):
    bad = tmp_path / "nav.toml"
    bad.write_text("[estimat]\nx = 1\n")
    proc = run_cli("gradnav", "navigate", "-i", "virtual", "-c", "x", "--nav", str(bad),
                   check=False)
    one_line_error(proc, str(bad), "estimat")


def test_navigate_json_is_plain_json_with_the_navigators_health(tmp_path, capsys):
    from gradnav.cli import main

    channel = "navigate-json"
    run = simulate(ROOT / "models" / "paper1993.xml", duration=0.49, seed=0)
    nav = tmp_path / "nav.toml"
    nav.write_text(from_dict(run.nav).to_toml())
    out = tmp_path / "navigate.json"
    rc: list[int] = []
    server = threading.Thread(target=lambda: rc.append(main(
        ["navigate", "-i", "virtual", "-c", channel, "--nav", str(nav), "--idle", "0.5",
         "--quiet", "--json", str(out)])), daemon=True)
    server.start()
    time.sleep(1.0)  # its bus open (a virtual bus keeps no frames for a later node)
    stream_readings(channel)
    server.join(20)
    assert rc == [0]

    def strict(name: str):
        raise AssertionError(f"{name} in navigate.json: not JSON")

    d = json.loads(out.read_text(), parse_constant=strict)
    assert d["samples"] == 50 and d["answers"] >= 1
    # half a second is too little for its start-up fit: at the end it says fault, with
    # no attitude (none written) and the reason in its health and on stderr; its answer
    # about the last sample went out as that sample came (initialising), before the
    # stream's end was known (a second answer about the same sample would be stale)
    assert d["last"] in ({"sample": 49, "status": "fault"},
                         {"sample": 49, "status": "initialising"})
    assert d["health"]["fault"].startswith("start-up fit refused on 50 samples from "
                                           "sample 0: ")
    assert d["health"]["residual_per_row_max"] is None and d["health"]["lost_samples"] == 0
    assert f"gradnav navigate: fault: {d['health']['fault']}\n" in capsys.readouterr().err


def test_a_silent_newtonmeter_is_said_within_the_stop_time():
    # Newtonmeter 2 sends nothing from 20 s: the receiver hands the run of lost samples
    # out only when it ends, while the SYNCs go on. The device must say at once (stop_s,
    # 0.1 s, plus the receiver's window and the answer period) that it cannot vouch for
    # the newest sample, rather than stay silent or wait for its 0.9 s hold.
    from testbed.bus.faults import injector_for
    from testbed.bus.streaming import stream

    channel = "silent-newtonmeter"
    run = simulate(ROOT / "models" / "paper1993.xml", duration=21.0, seed=0)
    faults = injector_for("", ["silent:nm=2,at=20s,for=2s"], seed=0, sample_step=0.01)
    with can.Bus(interface="virtual", channel=channel) as tap, \
            can.Bus(interface="virtual", channel=channel) as tx:
        stream(enumerate(run.specific_force), tx, profile="classic", sample_step=0.01,
               faults=faults)
        frames = list(iter(lambda: tap.recv(0.0), None))
    onset = 2000
    with can.Bus(interface="virtual", channel=channel + "-answers") as out:
        dut = BusNavigator(out, from_dict(run.nav), "classic")
        said, seen = None, 0
        for msg in frames:
            dut.handle(msg)
            if dut.published > seen:
                seen = dut.published
                if dut.last.sample >= onset and not dut.last.has_attitude:
                    said = (dut.last, dut.receiver.newest_index)
                    break
        assert said is not None
        nav = dut.navigator
        bound = nav.stop_samples + dut.receiver.window + dut.every
        assert said[0].status == NavStatus.INITIALISING
        assert said[1] - onset <= bound < nav.hold_samples, (said, bound)


def test_an_answer_never_names_a_sample_before_its_last_frame_is_in():
    # The frames as a bus delivers them, one at a time (an external device may be
    # scheduled between any two): the oracle is the stream itself, 13 frames a sample,
    # SYNC first, so sample j is whole once frame 13 (j + 1) - 1 is in.
    channel = "ahead-of-data"
    run = simulate(ROOT / "models" / "paper1993.xml", duration=1.49, seed=0)
    with can.Bus(interface="virtual", channel=channel) as tap, \
            can.Bus(interface="virtual", channel=channel) as tx:
        from testbed.bus.streaming import stream

        stream(enumerate(run.specific_force), tx, profile="classic", sample_step=0.01)
        frames = list(iter(lambda: tap.recv(0.0), None))
    per = 13
    assert len(frames) == per * len(run.specific_force)
    with can.Bus(interface="virtual", channel=channel + "-answers") as out:
        dut = BusNavigator(out, from_dict(run.nav), "classic")
        seen = 0
        for i, msg in enumerate(frames):
            dut.handle(msg)
            if dut.published > seen:
                seen = dut.published
                whole = (i + 1) // per - 1  # the newest sample whose frames are all in
                assert 0 <= dut.last.sample <= whole, (i, dut.last.sample, whole)
    assert seen >= 10  # it answered at its rate all along (initialising: too few to fit)
