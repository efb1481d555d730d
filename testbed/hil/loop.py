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
  full speed; with an external device (another thread) the world paces at the sample
  rate, as it does not wait for it.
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
import sys
import tempfile
import threading
import time
import traceback
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import can
import numpy as np
import tomli_w
from rich.live import Live
from rich.table import Table

from gradnav import __version__, interrupts
from gradnav.bus.busreader import BusReader
from gradnav.bus.profiles import DEFAULT, FrameProfile, get_profile
from gradnav.bus.receiver import Receiver
from gradnav.estimation.navconfig import load as load_config
from gradnav.estimation.navigator import AllRefused, Navigator, feed_events
from gradnav.exceptions import (
    BusError,
    EstimationRefused,
    InputError,
    Interrupted,
    OutputError,
)
from gradnav.live.navigate import DEFAULT_RATE_HZ, BusNavigator, single_threaded_blas
from gradnav.record import (
    NAV,
    TRUTH,
    make_output_dir,
    read_npz,
    read_truth,
    save_npz,
    write_json,
    write_text,
)
from testbed.bus.faults import injector_for
from testbed.bus.streaming import stream
from testbed.hil.exchange import Exchange
from testbed.hil.traffic import (
    NavProcess,
    TrafficCapture,
    TrafficLog,
    finish_process,
    start_process,
)
from testbed.world.controllers import CONTROLLERS
from testbed.world.live import LiveWorld

if TYPE_CHECKING:
    pass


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
    dut_start_s: float = 0.0,
    dut_restarts_s: Sequence[float] = (),
    wall_limit_s: float | None = None,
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
    dut_start_s : float
        The built-in device starts this late, s of sample time (it joins a running bus:
        its first sample is the one due then).
    dut_restarts_s : sequence of float
        The built-in device is restarted (a new one, nothing kept) at these times, s.
    wall_limit_s : float, optional
        In-process: give up (:class:`WallLimitExceeded`) when the world has not finished
        after this long, s of wall clock. The in-process device is polled between
        samples, so a device that computes for minutes holds the world meanwhile (on a
        real bus the world would go on without it).

    Returns
    -------
    HilRun
    """
    if dut not in DUTS:
        raise InputError(f"--dut: {dut!r}: expected one of {', '.join(DUTS)}")
    if not nav_rate_hz > 0:
        raise InputError(f"--nav-rate: must be positive, got {nav_rate_hz}")
    if (dut_start_s or dut_restarts_s) and dut != "builtin":
        raise InputError(f"a device start or restart needs --dut builtin (the testbed does "
                         f"not control a {dut!r} device)")
    t_start = time.monotonic()
    profile = get_profile(profile)
    scenario = Path(scenario)
    out = make_output_dir(directory if directory is not None else
                          tempfile.mkdtemp(prefix="hil-"))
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
    live = Exchange(world, ctrl, profile, nav_rate_hz)
    live.schedule(dut_start_s, dut_restarts_s)
    meta = _meta(scenario, seed, overrides, interface, channel, profile, dut, nav_rate_hz,
                 world, dut_start_s, dut_restarts_s)
    try:
        with single_threaded_blas():
            if interface == "virtual":
                stats = _virtual(world, out, channel or f"gradnav-hil-{uuid.uuid4().hex[:8]}",
                                 profile, console, bitrate, data_bitrate, traffic_log, inj,
                                 live, dut, batch,
                                 None if wall_limit_s is None else t_start + wall_limit_s)
            else:
                stats = _separate_processes(world, out, interface, channel, profile, console,
                                            bitrate, data_bitrate, inj, live, dut, batch)
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM: keep what ran, cut at a sample
        raise _keep_partial(exc, out, world, inj, live, dut, meta, t_start) from None
    if inj is not None:
        inj.save(out / "run")
        live.outages = [(a, b) for _, a, b in inj.windows()]
    live.save(out, dut)
    write_json(out / "meta.json", {
        **meta, "complete": True, "stream": stats,
        "faults": inj.counts() if inj is not None else {},
        "wall_time_s": time.monotonic() - t_start})
    if live.refused is not None:  # the batch estimate refused: one line, exit 2
        raise live.refused
    return load_run(out)


def _meta(scenario: Path, seed: int, overrides: dict[str, Any] | None, interface: str,
          channel: str | None, profile: FrameProfile, dut: str, nav_rate_hz: float,
          world: LiveWorld, dut_start_s: float,
          dut_restarts_s: Sequence[float]) -> dict[str, Any]:
    """``meta.json``'s fields known before the run."""
    # start-up: mujoco is heavy, imported only where it is used
    import mujoco

    return {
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
        "dut_start_s": float(dut_start_s),
        "dut_restarts_s": [float(r) for r in dut_restarts_s],
        "controller": world.params["controller"],
        "versions": {"gradnav": __version__, "mujoco": mujoco.__version__,
                     "python": sys.version.split()[0]},
    }


def _keep_partial(exc: KeyboardInterrupt, out: Path, world: LiveWorld, inj, live: Exchange,
                  dut: str, meta: dict[str, Any], t_start: float) -> Interrupted:
    """An interrupted run's files, cut at the last sample sent whole; its exception.

    The readings and the truth (``run/``), the live score (``live.json``, ``live.npz``)
    and the traffic log (``traffic.log``, cut by :func:`testbed.bus.streaming.stream`)
    end with the same sample; ``meta.json`` says ``complete: false``; no estimate.
    """
    stop = exc if isinstance(exc, Interrupted) else Interrupted()
    n, total = live.k + 1, len(world.t)
    with interrupts.deferred():  # a second signal must not cut the record
        if not live.recorded:
            world.partial_record(n).save(out / "run")
        if inj is not None:
            inj.save(out / "run")
            live.outages = [(a, b) for _, a, b in inj.windows()]
        live.save(out, dut, n)
        write_json(out / "meta.json", {
            **meta, "complete": False, "samples_of_planned": [n, total],
            "duration_s": n * world.sample_step, "stopped_by": stop.what,
            "estimate": "not run: the run was stopped",
            "faults": inj.counts() if inj is not None else {},
            "wall_time_s": time.monotonic() - t_start})
    logged = ", traffic.log" if (out / "traffic.log").exists() else ""
    return stop.with_detail(f"after {n} of {total} samples: {out}/ holds them, cut at "
                            f"that sample (run/, live.json{logged}; meta.json: complete "
                            "false)")


def _write_nav(run_dir: Path, world: LiveWorld) -> None:
    """``nav.toml`` before the first frame: the navigators read it as they start."""
    make_output_dir(run_dir)
    write_text(run_dir / NAV, "# What the navigator is told (never the truth): written by "
               "testbed hil\n" + tomli_w.dumps(world.nav()))


def load_run(directory: str | Path) -> HilRun:
    """Read a HIL run's files back."""
    d = Path(directory)
    truth = read_truth(d / "run" / TRUTH)
    est = d / "estimate.json"
    history = read_npz(d / "history.npz") if est.exists() else {}
    live = json.loads((d / "live.json").read_text()) if (d / "live.json").exists() else {}
    return HilRun(json.loads(est.read_text()) if est.exists() else {}, history, truth,
                  json.loads((d / "meta.json").read_text()), d, live)


class WallLimitExceeded(InputError):
    """An in-process run that did not finish within its wall-clock limit."""


def _virtual(world, out: Path, channel: str, profile: FrameProfile, console, bitrate,
             data_bitrate, traffic_log: bool, faults, live: Exchange, dut: str,
             batch: bool, deadline: float | None = None) -> dict:
    """World, streamer and in-process device in a thread, batch navigator here."""
    cfg = load_config(out / "run" / "nav.toml")
    nav = Navigator(cfg) if batch else None
    # the testbed knows the record's first sample (0): a loss at either end is counted
    rx = Receiver(profile, sample_step=world.sample_step, bitrate=bitrate,
                  data_bitrate=data_bitrate, first_index=0)
    buses = [can.Bus(interface="virtual", channel=channel, fd=profile.fd) for _ in range(3)]
    rx_bus, tx_bus, score_bus = buses
    live.listen(score_bus, discard=tx_bus)
    if dut == "builtin":
        devices: list[BusNavigator] = []

        def make_device() -> BusNavigator:
            # a device of its own on the bus: a restart keeps nothing of the last one
            dev = BusNavigator(can.Bus(interface="virtual", channel=channel, fd=profile.fd),
                               cfg, profile, rate_hz=live.score.rate_hz)
            devices.append(dev)
            return dev

        live.attach(make_device)
    # the traffic log: the readings as the streamer sends them, every other frame on
    # the bus (the device's answers) as the scorer reads it, in that order
    log = TrafficLog(out / "traffic.log") if traffic_log else None
    live.log = log
    result: dict[str, Any] = {}
    sender = threading.Thread(target=_world_thread, name="hil-world", daemon=True,
                              args=(world, tx_bus, out, profile, bitrate, data_bitrate, log,
                                    faults, live, dut, result))
    display = _Display(console, f"testbed hil: {world.run.path.name} on virtual {channel}",
                       float(world.t[-1]))
    try:
        with display, BusReader(rx_bus, rx) as reader:
            sender.start()
            events = _events(reader, rx, sender, display, world, live, dut, deadline)
            if nav is not None:
                feed_events(nav, events)
            else:
                for _ in events:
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
                        write_json(out / "estimate.json", nav.refusal(exc))
                    nav = None
    finally:
        # the world stops after the sample it is sending (its log ends there), before
        # its bus goes: a send on a closed bus would fail it mid-sample
        live.stop.set()
        sender.join(10)
        for b in buses:
            b.shutdown()
        if dut == "builtin":
            for dev in devices:
                dev.bus.shutdown()
    if "error" in result:
        raise result["error"]
    if nav is not None:
        res.add_receiver(rx.stats.to_dict())
        _write_estimate(out, res)
    return _stream_dict(result["stats"])


def _world_thread(world, tx_bus, out: Path, profile: FrameProfile, bitrate, data_bitrate,
                  log: TrafficLog | None, faults, live: Exchange, dut: str,
                  result: dict[str, Any]) -> None:
    """The world's thread: step, stream and score each sample; the record at the end."""
    keep = False  # the traffic log: kept whole, or cut at a sample when interrupted
    # an external device is not polled between samples: the world does not wait for it,
    # as on a real bus (at full speed it would outrun a device in another thread, and the
    # latency in sample time would measure the host)
    pace = "realtime" if dut == "external" else "max"
    try:
        result["stats"] = stream(iter(world), tx_bus, profile=profile,
                                 sample_step=world.sample_step, pace=pace, log=log,
                                 bitrate=bitrate, data_bitrate=data_bitrate, faults=faults,
                                 progress=lambda done, _n: live.after(done - 1))
        if pace == "realtime":
            live.score.lateness_s = np.asarray(result["stats"].lateness_s, dtype=float)
        live.finish(0.0 if dut != "external" else GRACE_S)
        world.record().save(out / "run")
        live.recorded = True
        keep = True
    except BaseException as exc:  # noqa: BLE001 - handed to the main thread, which raises it
        result["error"] = exc
        keep = isinstance(exc, KeyboardInterrupt)
    finally:
        if log is not None:
            try:
                log.close(keep)
            except OutputError as exc:
                result.setdefault("error", exc)


def _events(reader: BusReader, rx: Receiver, sender: threading.Thread, display: _Display,
            world, live: Exchange, dut: str, deadline: float | None = None):
    """The receiver's samples and gaps while the world runs, then the rest (flushed).

    ``deadline`` (monotonic s): :class:`WallLimitExceeded` when the world is still
    running then.
    """
    total = float(world.t[-1])
    quiet = 0  # polls without frames since the world thread ended
    for ev in reader.events():
        if deadline is not None and time.monotonic() > deadline and sender.is_alive():
            raise WallLimitExceeded(
                f"the world stopped at sample {live.k + 1} of {len(world.t)}: not done "
                f"within its wall-clock limit (the in-process device under test held it: "
                f"{_where(sender)})")
        if ev is None:
            # the world may pause for seconds (a device's start-up fit): the stream
            # ends only when its thread has, and the bus is quiet
            quiet = quiet + 1 if not sender.is_alive() else 0
            if quiet >= 4:
                break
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
    # the end of the record: what is still open is lost, and so is a loss running past
    # the last SYNC received, up to the last sample sent
    yield from rx.flush(end=live.k + 1)


def _where(thread: threading.Thread) -> str:
    """Where in gradnav a thread is: its innermost frame there, and the navigator's step."""
    frame = sys._current_frames().get(thread.ident)
    stack = traceback.extract_stack(frame) if frame is not None else []
    ours = [fs for fs in stack if "gradnav" in fs.filename and "testbed" not in fs.filename]
    if not ours:
        return "unknown"

    def at(fs: traceback.FrameSummary) -> str:
        return f"{fs.name} ({Path(fs.filename).name}:{fs.lineno})"

    live = [fs for fs in ours[:-1] if f"{Path(fs.filename).parent.name}" == "live"]
    return at(ours[-1]) + (f" in {at(live[-1])}" if live else "")


def _write_estimate(out: Path, res) -> None:
    truth = read_truth(out / "run" / TRUTH)
    write_json(out / "estimate.json", res.to_dict(truth))
    save_npz(out / "history.npz", **res.history())


def _stream_dict(st) -> dict:
    return {k: (float(v) if isinstance(v, float) else v) for k, v in vars(st).items()
            if isinstance(v, int | float | bool | str)}


def _separate_processes(world, out: Path, interface: str, channel: str, profile: FrameProfile,
                        console, bitrate, data_bitrate, faults, live: Exchange, dut: str,
                        batch: bool) -> dict:
    """The navigators as their own processes on the bus; the world here, in real time."""
    procs, navigate = _start_navigators(out, interface, channel, profile, live, dut, batch)
    # The capture: another socket on the bus, as candump would be; and the scorer's.
    cap_bus = can.Bus(interface=interface, channel=channel, fd=profile.fd)
    capture = TrafficCapture(cap_bus, out / "traffic.log")
    tx_bus = can.Bus(interface=interface, channel=channel, fd=profile.fd)
    # filtered in the kernel: the scorer shares a process with the paced world, and a
    # loaded host must not overflow its queue with the readings it would ignore; each
    # sample's SYNC and last reading frame say when its data had gone out
    data_filters = [{"can_id": lay.frame_id, "can_mask": 0x1FFFFFFF if lay.extended else 0x7FF,
                     "extended": lay.extended}
                    for lay in (profile.frames.sync, profile.frames.readings[-1])]
    score_bus = can.Bus(interface=interface, channel=channel, fd=profile.fd,
                        receive_own_messages=False,
                        can_filters=live.decoder.can_filters + data_filters)
    live.listen(score_bus)  # the kernel bounds a socket's queue: tx_bus needs no draining
    total = float(world.t[-1])
    pids = ", ".join(f"{k.split()[1]} pid {p.proc.pid}" for k, p in procs.items())
    display = _Display(console, f"testbed hil: {world.run.path.name} on {interface} "
                       f"{channel} ({pids or 'no navigator process'})", total)
    t0 = time.monotonic()

    def progress(done: int, n: int | None) -> None:
        live.after(done - 1)
        due = live.device_due(done) if dut == "builtin" else None
        if due:  # the device joins (again) before sample `done`, without stopping the world
            old = procs.pop("gradnav navigate", None)
            if old is not None:
                old.kill()  # a reboot: nothing of it is kept
            procs["gradnav navigate"] = start_process(navigate(done), "gradnav navigate", interface,
                                               channel, wait=False)
        display.update(**{
            "simulated time": f"{(done - 1) * world.sample_step:7.2f} / {total:.2f} s",
            "wall time": f"{time.monotonic() - t0:7.2f} s (real-time pace)",
            "samples sent": f"{done}",
            f"navigator ({dut}, live)": live.text(),
            **{k: "running" if p.proc.poll() is None else f"exited {p.proc.returncode}"
               for k, p in procs.items()},
        })

    kept = False
    try:
        with display:
            st = stream(iter(world), tx_bus, profile=profile, sample_step=world.sample_step,
                        pace="realtime", progress=progress, bitrate=bitrate,
                        data_bitrate=data_bitrate, faults=faults)
            live.score.lateness_s = np.asarray(st.lateness_s, dtype=float)
            world.record().save(out / "run")
            live.recorded = True
            _await_navigators(procs, live, display)
        kept = True
    except KeyboardInterrupt:
        kept = True  # what ran: the capture holds the samples sent whole
        raise
    finally:
        for p in procs.values():
            if p.proc.poll() is None:
                p.kill()
        capture.close(kept)
        for b in (tx_bus, score_bus):
            b.shutdown()
    return _stream_dict(st)


def _start_navigators(out: Path, interface: str, channel: str, profile: FrameProfile,
                      live: Exchange, dut: str, batch: bool,
                      ) -> tuple[dict[str, NavProcess], Callable[[int], list[str]]]:
    """``gradnav estimate`` (``batch``) and ``gradnav navigate`` (the built-in device).

    Also returns the command line of a device that starts before sample k (a late start
    or a restart writes ``navigate-<k>.json``).
    """
    gradnav = str(Path(sys.executable).with_name("gradnav"))
    bus_args = ["-i", interface, "-c", channel, "--profile", profile.name]
    nav_toml = str(out / "run" / "nav.toml")
    procs: dict[str, NavProcess] = {}

    def navigate(k: int) -> list[str]:
        name = "navigate.json" if k == 0 else f"navigate-{k}.json"
        return [gradnav, "navigate", *bus_args, "--nav", nav_toml, "--idle", "3", "--quiet",
                "--wait", "60", "--rate", repr(live.score.rate_hz), "--json", str(out / name)]

    try:
        if batch:
            procs["gradnav estimate"] = start_process(
                [gradnav, "estimate", *bus_args, "--nav", nav_toml, "--truth", str(out / "run"),
                 "--json", str(out / "estimate.json"), "--history", str(out / "history.npz"),
                 "--idle", "3"], "gradnav estimate", interface, channel)
        if dut == "builtin" and live.device_due(0):
            procs["gradnav navigate"] = start_process(navigate(0), "gradnav navigate", interface,
                                               channel)
    except BaseException:
        for p in procs.values():
            p.kill()
        raise
    return procs, navigate


def _await_navigators(procs: dict[str, NavProcess], live: Exchange, display: _Display) -> None:
    """The stream ended: score the device's last answers, wait for both processes."""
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
            finish_process(p, what, 600)
        except InputError as exc:  # a refusal: the live score is kept, raised later
            live.refused = exc


