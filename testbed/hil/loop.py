"""``testbed hil``: the whole hardware-in-the-loop run, from MJCF scenario to report.

The world steps live (:class:`testbed.world.live.LiveWorld`): each sample is streamed on a CAN
bus before the next is stepped. Between samples the testbed reads the bus: the answers
of the device under test (the navigator frames of the DBC) are scored against the truth
as they arrive (:class:`testbed.hil.dut.LiveScore`), and a scenario's controller
(:mod:`testbed.world.controllers`) acts on them. At the end of the record the batch estimator
(every method of :mod:`gradnav.estimation.methods`) gives the end-of-record report beside it.

The device under test (``dut``): ``builtin`` is gradnav's own online navigator
(:class:`gradnav.live.navigate.BusNavigator`); ``external`` is whatever else speaks the DBC on
the bus (the testbed only listens); ``none`` runs no live navigator.

* On python-can's in-process ``virtual`` bus (the default) the world and the built-in
  device run in a thread, the batch estimator in the main thread of one process, at
  full speed.
* On SocketCAN (``-i socketcan -c vcan0``) the built-in device is its own process
  (``gradnav navigate``), and so is the batch estimator (``gradnav estimate``), as
  navigation computers would be; the world paces at the sample rate, and another
  socket records the traffic as a candump log.

Either way the report is built from the same files: the estimator's JSON and history,
the live score, the truth, and the traffic log replayed through a fresh receiver for
the health plots.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import can
import numpy as np
import tomli_w
from rich.live import Live
from rich.table import Table

from gradnav import __version__
from gradnav.bus.navframes import NavDecoder
from gradnav.bus.profiles import DEFAULT, FrameProfile, get_profile
from gradnav.bus.receiver import BusReader, Receiver
from gradnav.estimation.navconfig import load as load_config
from gradnav.estimation.navigator import AllRefused, Navigator, feed_events
from gradnav.exceptions import BusError, EstimationRefused, GradnavError, InputError
from gradnav.live.navigate import DEFAULT_RATE_HZ, BusNavigator, single_threaded_blas
from gradnav.record import NAV, TRUTH, read_npz, read_truth
from testbed.bus.faults import injector_for
from testbed.bus.streaming import stream
from testbed.hil.dut import LiveScore
from testbed.world.controllers import CONTROLLERS
from testbed.world.live import LiveWorld

if TYPE_CHECKING:
    from testbed.world.controllers import Controller


@dataclass
class HilRun:
    """What a HIL run produced, as read back from its files.

    Attributes
    ----------
    estimate : dict
        The estimator's JSON (``gradnav estimate --json`` with ``--truth``).
    history : dict of ndarray
        The estimator's time histories (:meth:`gradnav.estimation.navigator.NavResult.history`).
    truth : dict of ndarray
        ``truth.npz``.
    meta : dict
        Versions, seed, scenario and its hash, bus, wall time, stream statistics.
    directory : Path
        Where the files are.
    live : dict
        The live score of the device under test (``live.json``; empty without one).
    """

    estimate: dict[str, Any]
    history: dict[str, np.ndarray]
    truth: dict[str, np.ndarray]
    meta: dict[str, Any]
    directory: Path
    live: dict[str, Any] = field(default_factory=dict)

    @property
    def traffic(self) -> Path:
        """The candump log of the traffic."""
        return self.directory / "traffic.log"


class _Display:
    """A live status line set: simulated time, frames, bus load, current estimates."""

    def __init__(self, console, title: str, total_s: float) -> None:
        self.console, self.title, self.total_s = console, title, total_s
        self.fields: dict[str, str] = {}
        self._live = Live(self._render(), console=console, auto_refresh=False,
                          transient=False) if console is not None else None
        self._next = 0.0

    def _render(self):
        tab = Table(title=self.title, show_header=False, box=None)
        tab.add_column(style="bold")
        tab.add_column()
        for k, v in self.fields.items():
            tab.add_row(k, v)
        return tab

    def update(self, force: bool = False, **fields: str) -> None:
        """Set ``fields`` (label: text); redraw at most 4 times a second unless ``force``."""
        self.fields.update(fields)
        if self._live is not None and (force or time.monotonic() >= self._next):
            self._live.update(self._render(), refresh=True)
            self._next = time.monotonic() + 0.25

    def __enter__(self) -> _Display:
        if self._live is not None:
            self._live.start()
        return self

    def __exit__(self, *exc) -> None:
        if self._live is not None:
            self._live.update(self._render(), refresh=True)
            self._live.stop()


def _theta_text(theta: np.ndarray | None, labels: list[str]) -> str:
    if theta is None:
        return "waiting for the first estimation segment"
    dw = np.abs(theta[:3]).max()
    return f"|Δω0| {dw:.3e} s⁻¹, {len(theta) - 3} coefficients ({', '.join(labels[3:6])}…)"


DUTS = ("builtin", "external", "none")
"""The devices under test ``testbed hil --dut`` knows (module docstring)."""

#: After the last sample, how long the testbed still listens for answers, s.
GRACE_S = 2.0


def run_hil(
    scenario: str | Path,
    *,
    interface: str = "virtual",
    channel: str | None = None,
    profile: FrameProfile | str = DEFAULT,
    duration: float | None = None,
    seed: int = 0,
    directory: str | Path | None = None,
    console=None,
    bitrate: float | None = None,
    data_bitrate: float | None = None,
    overrides: dict[str, Any] | None = None,
    traffic_log: bool = True,
    faults: Sequence[str] = (),
    dut: str = "builtin",
    nav_rate_hz: float = DEFAULT_RATE_HZ,
    batch: bool = True,
) -> HilRun:
    """Step the world live, stream, score the device under test, estimate; read it back.

    Parameters
    ----------
    scenario : str or Path
        MJCF scenario.
    interface, channel : str
        python-can bus; ``virtual`` runs in this process, ``socketcan`` runs the
        navigators as separate processes on the same channel.
    profile : FrameProfile or str
        Frame profile (a registered name or a value; default ``classic``).
    duration : float, optional
        s; the scenario's if omitted.
    seed : int
        World seed.
    directory : str or Path, optional
        Where the run's files go (``run/``, ``traffic.log``, ``estimate.json``,
        ``history.npz``, ``live.json``, ``live.npz``); a temporary folder otherwise.
    console : rich.console.Console, optional
        Shows progress when given.
    bitrate, data_bitrate : float, optional
        Bit rates for the bus-load figures, bit/s; the profile's defaults if omitted.
    overrides : dict, optional
        Scenario parameters replacing the file's (as ``testbed campaign --vary``).
    traffic_log : bool
        Record the traffic as ``traffic.log`` (the health plots need it; a campaign
        does not). On SocketCAN it is always recorded.
    faults : sequence of str
        Fault specs to inject (:mod:`testbed.bus.faults`), after the scenario's own; the
        record goes to ``run/faults.json``.
    dut : {"builtin", "external", "none"}
        The device under test (module docstring).
    nav_rate_hz : float
        The rate the device answers at (the built-in one is run at it), Hz.
    batch : bool
        Also run the batch estimator for the end-of-record report (``estimate.json``).

    Returns
    -------
    HilRun
    """
    if dut not in DUTS:
        raise InputError(f"--dut: {dut!r}: expected one of {', '.join(DUTS)}")
    if not nav_rate_hz > 0:
        raise InputError(f"--nav-rate: must be positive, got {nav_rate_hz}")
    t_start = time.monotonic()
    profile = get_profile(profile)
    scenario = Path(scenario)
    out = Path(directory) if directory is not None else Path(tempfile.mkdtemp(prefix="hil-"))
    out.mkdir(parents=True, exist_ok=True)
    interface = interface or "virtual"
    if interface != "virtual" and channel is None:
        raise BusError(f"-c CHANNEL is required with -i {interface}")

    world = LiveWorld(scenario, duration, seed, overrides)
    ctrl = CONTROLLERS.get(world.params["controller"])(world.params)
    if ctrl.acts:
        world.run.world.control = ctrl.torque
    _write_nav(out / "run", world)
    inj = injector_for(world.params["faults"], faults, seed=seed,
                       sample_step=world.sample_step, profile=profile)
    live = _Live(world, ctrl, profile, nav_rate_hz)

    with single_threaded_blas():
        if interface == "virtual":
            stats = _virtual(world, out, channel or f"gradnav-hil-{uuid.uuid4().hex[:8]}",
                             profile, console, bitrate, data_bitrate, traffic_log, inj, live,
                             dut, batch)
        else:
            stats = _separate_processes(world, out, interface, channel, profile, console,
                                        bitrate, data_bitrate, inj, live, dut, batch)
    if inj is not None:
        inj.save(out / "run")
    live.save(out, dut)
    # start-up: mujoco is heavy, imported only where it is used
    import mujoco

    meta = {
        "scenario": str(scenario),
        "scenario_sha256": hashlib.sha256(scenario.read_bytes()).hexdigest(),
        "seed": seed,
        "overrides": {k: np.asarray(v).tolist() for k, v in (overrides or {}).items()},
        "duration_s": float(world.t[-1]),
        "interface": interface,
        "channel": channel,
        "profile": profile.name,
        "dut": dut,
        "nav_rate_hz": nav_rate_hz,
        "controller": world.params["controller"],
        "versions": {"gradnav": __version__, "mujoco": mujoco.__version__,
                     "python": sys.version.split()[0]},
        "stream": stats,
        "faults": inj.counts() if inj is not None else {},
        "wall_time_s": time.monotonic() - t_start,
    }
    (out / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    if live.refused is not None:  # the batch estimate refused: one line, exit 2
        raise live.refused
    return load_run(out)


def _write_nav(run_dir: Path, world: LiveWorld) -> None:
    """``nav.toml`` before the first frame: the navigators read it as they start."""
    run_dir.mkdir(parents=True, exist_ok=True)

    (run_dir / NAV).write_text("# What the navigator is told (never the truth): written by "
                               "testbed hil\n" + tomli_w.dumps(world.nav()))


class _Live:
    """What happens between two samples.

    The in-process device (if any) is polled, the answers on the bus are read and
    scored, and the controller acts on them.
    """

    #: Frames read at most per call of :meth:`drain`: a babbling device cannot stall the
    #: world (the rest wait for the next sample).
    MAX_DRAIN = 20_000

    def __init__(self, world: LiveWorld, ctrl: Controller, profile: FrameProfile,
                 rate_hz: float) -> None:

        self.world, self.ctrl, self.h = world, ctrl, world.sample_step
        self.decoder = NavDecoder(profile)
        # when each sample went out, wall clock: an answer's latency is from there
        self.sent = np.full(len(world.t), np.nan)
        self.score = LiveScore(world.mat_je, self.h, rate_hz, sent_at=self.sent)
        self.device = None  # an in-process BusNavigator, polled here
        self.bus: can.BusABC | None = None  # the testbed's listening socket
        self.discard: can.BusABC | None = None  # a socket whose frames nobody reads
        self.latest = None
        self.k = -1
        self.refused: InputError | None = None  # the batch estimate's refusal

    def listen(self, bus: can.BusABC, discard: can.BusABC | None = None) -> None:
        """Score the answers on ``bus``; empty ``discard`` as it goes.

        A virtual bus's queue has no bound: the streamer's own socket, never read,
        would keep every answer.
        """
        self.bus, self.discard = bus, discard

    def after(self, k: int) -> None:
        """Sample k went out."""
        self.k = k
        self.sent[k] = time.monotonic()
        if self.device is not None:
            self.device.poll()
        self.drain()
        if self.discard is not None:
            while self.discard.recv(0.0) is not None:
                pass
        self.ctrl.step(k * self.h)

    def drain(self) -> None:
        """Read and score the answers waiting (at most :attr:`MAX_DRAIN` frames)."""
        recv, feed = self.bus.recv, self.decoder.feed
        for _ in range(self.MAX_DRAIN):
            msg = recv(0.0)
            if msg is None:
                return
            sol = feed(msg)
            if sol is not None:
                self.score.add(sol, self.k, time.monotonic())
                self.ctrl.observe(sol, self.k * self.h)
                self.latest = sol

    def finish(self, wait_s: float) -> None:
        """The last sample went out: let the device answer it, listen ``wait_s`` more."""
        if self.device is not None:
            self.device.finish()
        end = time.monotonic() + wait_s
        while True:
            self.drain()
            if time.monotonic() >= end:
                break
            time.sleep(0.05)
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

    def save(self, out: Path, dut: str) -> None:
        """``live.json`` (the score) and ``live.npz`` (its series, the tilt, the commands)."""
        streamed = self.world.done * self.h
        summary = {"dut": dut, **self.score.summary(streamed),
                   "controller": self.world.params["controller"]}
        truth = self.world.stepped_mat_je()
        tilt = np.degrees(np.arccos(np.clip(truth[:, 2, 2], -1.0, 1.0)))
        series = {f"answer.{k}": v for k, v in self.score.series().items()}
        series["truth.t"] = self.world.t[:self.world.done]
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
        (out / "live.json").write_text(json.dumps(summary, indent=2) + "\n")
        np.savez(out / "live.npz", **series)


def load_run(directory: str | Path) -> HilRun:
    """Read a HIL run's files back."""
    d = Path(directory)
    truth = read_truth(d / "run" / TRUTH)
    est = d / "estimate.json"
    history = read_npz(d / "history.npz") if est.exists() else {}
    live = json.loads((d / "live.json").read_text()) if (d / "live.json").exists() else {}
    return HilRun(json.loads(est.read_text()) if est.exists() else {}, history, truth,
                  json.loads((d / "meta.json").read_text()), d, live)


def _virtual(world, out: Path, channel: str, profile: FrameProfile, console, bitrate,
             data_bitrate, traffic_log: bool, faults, live: _Live, dut: str,
             batch: bool) -> dict:
    """World, streamer and in-process device in a thread, batch navigator here."""
    cfg = load_config(out / "run" / "nav.toml")
    nav = Navigator(cfg) if batch else None
    rx = Receiver(profile, sample_step=world.sample_step, bitrate=bitrate,
                  data_bitrate=data_bitrate)
    buses = [can.Bus(interface="virtual", channel=channel, fd=profile.fd) for _ in range(3)]
    rx_bus, tx_bus, score_bus = buses
    live.listen(score_bus, discard=tx_bus)
    if dut == "builtin":
        dev_bus = can.Bus(interface="virtual", channel=channel, fd=profile.fd)
        buses.append(dev_bus)
        live.device = BusNavigator(dev_bus, cfg, profile, rate_hz=live.score.rate_hz)
    result: dict[str, Any] = {}

    def send() -> None:
        try:
            result["stats"] = stream(iter(world), tx_bus, profile=profile,
                                     sample_step=world.sample_step, pace="max",
                                     log=out / "traffic.log" if traffic_log else None,
                                     bitrate=bitrate, data_bitrate=data_bitrate, faults=faults,
                                     progress=lambda done, _n: live.after(done - 1))
            live.finish(0.0 if dut != "external" else GRACE_S)
            world.record().save(out / "run")
        except Exception as exc:  # handed to the main thread, which raises it
            result["error"] = exc

    total = float(world.t[-1])
    display = _Display(console, f"testbed hil: {world.run.path.name} on virtual {channel}",
                       total)
    sender = threading.Thread(target=send, name="hil-world", daemon=True)
    try:
        with display, BusReader(rx_bus, rx) as reader:
            sender.start()

            def events():
                quiet = 0  # polls without frames since the world thread ended
                for ev in reader.events():
                    if ev is None:
                        # the world may pause for seconds (a device's start-up fit):
                        # the stream ends only when its thread has, and the bus is quiet
                        quiet = quiet + 1 if not sender.is_alive() else 0
                        if quiet >= 4:
                            return
                    st = rx.stats
                    if st.last_index is not None:
                        t = st.last_index * world.sample_step
                        span = max(t, world.sample_step)
                        display.update(**{
                            "simulated time": f"{t:7.2f} / {total:.2f} s",
                            "frames": f"{st.received} received, {st.rejected_total} rejected",
                            "samples": f"{st.samples}, {st.missing_samples} missing",
                            "bus load": f"{100 * st.bus_time_s / span:.1f} %",
                            f"navigator ({dut}, live)": live.text(),
                        })
                    yield ev

            if nav is not None:
                feed_events(nav, events())
            else:
                for _ in events():
                    pass
            sender.join()
            if "error" in result:  # the world's failure first: what follows depends on it
                raise result["error"]
            if nav is not None:
                display.update(force=True, **{"estimate": "solving (whole record and paper)…"})
                try:
                    res = nav.result()
                except EstimationRefused as exc:  # the live score is kept: raised later
                    live.refused = exc
                    if isinstance(exc, AllRefused):  # estimate.json still says why
                        (out / "estimate.json").write_text(
                            json.dumps(nav.refusal(exc), indent=2) + "\n")
                    nav = None
    finally:
        for b in buses:
            b.shutdown()
        sender.join(10)  # a failed main thread: the world's next send fails, it ends
    if "error" in result:
        raise result["error"]
    if nav is not None:
        res.add_receiver(rx.stats.to_dict())
        _write_estimate(out, res)
    return _stream_dict(result["stats"])


def _write_estimate(out: Path, res) -> None:
    truth = read_truth(out / "run" / TRUTH)
    (out / "estimate.json").write_text(json.dumps(res.to_dict(truth), indent=2) + "\n")
    np.savez(out / "history.npz", **res.history())


def _stream_dict(st) -> dict:
    return {k: (float(v) if isinstance(v, float) else v) for k, v in vars(st).items()
            if isinstance(v, int | float | bool | str)}


@dataclass
class _Process:
    """A navigator process and its stderr, read by one thread (never by two)."""

    proc: subprocess.Popen
    lines: list[str]
    pump: threading.Thread

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait()


def _start(cmd: list[str], what: str, interface: str, channel: str) -> _Process:
    """Start a navigator process and wait for its "listening on" line."""
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    ready = threading.Event()
    lines: list[str] = []

    def pump() -> None:
        for line in proc.stderr:
            lines.append(line)
            if "listening on" in line:
                ready.set()

    p = _Process(proc, lines, threading.Thread(target=pump, daemon=True))
    p.pump.start()
    deadline = time.monotonic() + 60
    while not ready.wait(0.1):
        if proc.poll() is not None or time.monotonic() > deadline:
            p.kill()
            why = "".join(lines).strip().splitlines()
            raise BusError(f"{what} did not start on {interface} {channel}: "
                           + (why[-1] if why else "no output"))
    return p


def _finish(p: _Process, what: str, timeout: float) -> None:
    """Wait for a navigator process; its refusal is one line, its crash a traceback."""
    proc = p.proc
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        raise GradnavError(f"{what} did not finish within {timeout:g} s") from None
    p.pump.join(5)  # its stderr to the end
    lines = p.lines
    if proc.returncode == 2:  # its input was refused: one line, the user's to act on
        why = "".join(lines).strip().splitlines()
        raise InputError(why[-1] if why else f"{what} refused its input")
    if proc.returncode != 0:  # a crash: keep its traceback for whoever debugs it
        raise GradnavError(f"{what} failed ({proc.returncode}):\n"
                           + "".join(lines)[-3000:].strip())


def _separate_processes(world, out: Path, interface: str, channel: str, profile: FrameProfile,
                        console, bitrate, data_bitrate, faults, live: _Live, dut: str,
                        batch: bool) -> dict:
    """The navigators as their own processes on the bus; the world here, in real time."""
    gradnav = str(Path(sys.executable).with_name("gradnav"))
    bus_args = ["-i", interface, "-c", channel, "--profile", profile.name]
    nav_toml = str(out / "run" / "nav.toml")
    procs: dict[str, _Process] = {}
    try:
        if batch:
            procs["gradnav estimate"] = _start(
                [gradnav, "estimate", *bus_args, "--nav", nav_toml, "--truth", str(out / "run"),
                 "--json", str(out / "estimate.json"), "--history", str(out / "history.npz"),
                 "--idle", "3"], "gradnav estimate", interface, channel)
        if dut == "builtin":
            procs["gradnav navigate"] = _start(
                [gradnav, "navigate", *bus_args, "--nav", nav_toml, "--idle", "3", "--quiet",
                 "--wait", "60",
                 "--rate", repr(live.score.rate_hz), "--json", str(out / "navigate.json")],
                "gradnav navigate", interface, channel)
    except BaseException:
        for p in procs.values():
            p.kill()
        raise

    # The capture: another socket on the bus, as candump would be; and the scorer's.
    cap_bus = can.Bus(interface=interface, channel=channel, fd=profile.fd)
    logger = can.Logger(str(out / "traffic.log"))
    notifier = can.Notifier(cap_bus, [logger], timeout=0.05)
    tx_bus = can.Bus(interface=interface, channel=channel, fd=profile.fd)
    # filtered in the kernel: the scorer shares a process with the paced world, and a
    # loaded host must not overflow its queue with the readings it would ignore
    score_bus = can.Bus(interface=interface, channel=channel, fd=profile.fd,
                        receive_own_messages=False, can_filters=live.decoder.can_filters)
    live.listen(score_bus)  # the kernel bounds a socket's queue: tx_bus needs no draining
    total = float(world.t[-1])
    pids = ", ".join(f"{k.split()[1]} pid {p.proc.pid}" for k, p in procs.items())
    display = _Display(console, f"testbed hil: {world.run.path.name} on {interface} "
                       f"{channel} ({pids or 'no navigator process'})", total)
    t0 = time.monotonic()

    def progress(done: int, n: int | None) -> None:
        live.after(done - 1)
        display.update(**{
            "simulated time": f"{done * world.sample_step:7.2f} / {total:.2f} s",
            "wall time": f"{time.monotonic() - t0:7.2f} s (real-time pace)",
            "samples sent": f"{done}",
            f"navigator ({dut}, live)": live.text(),
            **{k: "running" if p.proc.poll() is None else f"exited {p.proc.returncode}"
               for k, p in procs.items()},
        })

    try:
        with display:
            st = stream(iter(world), tx_bus, profile=profile, sample_step=world.sample_step,
                        pace="realtime", progress=progress, bitrate=bitrate,
                        data_bitrate=data_bitrate, faults=faults)
            world.record().save(out / "run")
            # the built-in device answers until its stream has been idle for its --idle:
            # listen while it runs (a device behind real time still has answers to give)
            dev = procs.get("gradnav navigate")
            deadline = time.monotonic() + 120
            while dev is not None and dev.proc.poll() is None and time.monotonic() < deadline:
                live.drain()
                time.sleep(0.05)
            live.finish(GRACE_S)
            display.update(force=True, estimator="solving (whole record and paper)…")
            for what, p in procs.items():
                try:
                    _finish(p, what, 600)
                except InputError as exc:  # a refusal: the live score is kept, raised later
                    live.refused = exc
    finally:
        for p in procs.values():
            if p.proc.poll() is None:
                p.kill()
        notifier.stop()
        logger.stop()
        for b in (cap_bus, tx_bus, score_bus):
            b.shutdown()
    return _stream_dict(st)
