"""``testbed hil``: the whole hardware-in-the-loop run, from MJCF scenario to report.

The world simulates the scenario and streams it on a CAN bus; the navigator receives
the frames as real hardware would and estimates; the report compares with the truth.

* On python-can's in-process ``virtual`` bus (the default) the streamer runs in a
  thread and the navigator in the main thread of one process, at full speed.
* On SocketCAN (``-i socketcan -c vcan0``) the navigator is a separate process
  (``gradnav estimate`` on the bus), as a navigation computer would be; the streamer
  paces at the sample rate, and a third socket records the traffic as a candump log.

Either way the report is built from the same files: the estimator's JSON and history,
the truth, and the traffic log replayed through a fresh receiver for the health plots.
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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gradnav.exceptions import BusError, GradnavError, InputError
from gradnav.profiles import DEFAULT, FrameProfile, get_profile


@dataclass
class HilRun:
    """What a HIL run produced, as read back from its files.

    Attributes
    ----------
    estimate : dict
        The estimator's JSON (``gradnav estimate --json`` with ``--truth``).
    history : dict of ndarray
        The estimator's time histories (:meth:`gradnav.navigator.NavResult.history`).
    truth : dict of ndarray
        ``truth.npz``.
    meta : dict
        Versions, seed, scenario and its hash, bus, wall time, stream statistics.
    directory : Path
        Where the files are.
    """

    estimate: dict[str, Any]
    history: dict[str, np.ndarray]
    truth: dict[str, np.ndarray]
    meta: dict[str, Any]
    directory: Path

    @property
    def traffic(self) -> Path:
        """The candump log of the traffic."""
        return self.directory / "traffic.log"


class _Display:
    """A live status line set: simulated time, frames, bus load, current estimates."""

    def __init__(self, console, title: str, total_s: float) -> None:
        from rich.live import Live

        self.console, self.title, self.total_s = console, title, total_s
        self.fields: dict[str, str] = {}
        self._live = Live(self._render(), console=console, auto_refresh=False,
                          transient=False) if console is not None else None
        self._next = 0.0

    def _render(self):
        from rich.table import Table

        tab = Table(title=self.title, show_header=False, box=None)
        tab.add_column(style="bold")
        tab.add_column()
        for k, v in self.fields.items():
            tab.add_row(k, v)
        return tab

    def update(self, force: bool = False, **fields: str) -> None:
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
) -> HilRun:
    """Simulate, stream, receive, estimate; return the run read back from its files.

    Parameters
    ----------
    scenario : str or Path
        MJCF scenario.
    interface, channel : str
        python-can bus; ``virtual`` runs in this process, ``socketcan`` runs the
        estimator as a separate process on the same channel.
    profile : FrameProfile or str
        Frame profile (a registered name or a value; default ``classic``).
    duration : float, optional
        s; the scenario's if omitted.
    seed : int
        World seed.
    directory : str or Path, optional
        Where the run's files go (``run/``, ``traffic.log``, ``estimate.json``,
        ``history.npz``); a temporary folder otherwise.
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
        Fault specs to inject (:mod:`testbed.faults`), after the scenario's own; the
        record goes to ``run/faults.json``.

    Returns
    -------
    HilRun
    """
    from gradnav import __version__
    from testbed.simulation import simulate

    t_start = time.monotonic()
    profile = get_profile(profile)
    scenario = Path(scenario)
    out = Path(directory) if directory is not None else Path(tempfile.mkdtemp(prefix="hil-"))
    out.mkdir(parents=True, exist_ok=True)
    from testbed.faults import injector_for

    sim = simulate(scenario, duration, seed, progress=console is not None, overrides=overrides)
    sim.save(out / "run")
    inj = injector_for(sim.meta.get("faults", ""), faults, seed=seed,
                       sample_step=sim.sample_step, profile=profile)
    interface = interface or "virtual"
    if interface == "virtual":
        stats = _virtual(sim, out, channel or f"gradnav-hil-{uuid.uuid4().hex[:8]}", profile,
                         console, bitrate, data_bitrate, traffic_log, inj)
    else:
        if channel is None:
            raise BusError(f"-c CHANNEL is required with -i {interface}")
        stats = _separate_processes(sim, out, interface, channel, profile, console, bitrate,
                                    data_bitrate, inj)
    if inj is not None:
        inj.save(out / "run")
    import mujoco

    meta = {
        "scenario": str(scenario),
        "scenario_sha256": hashlib.sha256(scenario.read_bytes()).hexdigest(),
        "seed": seed,
        "overrides": sim.meta.get("overrides", {}),
        "duration_s": float(sim.t[-1]),
        "interface": interface,
        "channel": channel,
        "profile": profile.name,
        "versions": {"gradnav": __version__, "mujoco": mujoco.__version__,
                     "python": sys.version.split()[0]},
        "stream": stats,
        "faults": inj.counts() if inj is not None else {},
        "wall_time_s": time.monotonic() - t_start,
    }
    (out / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    return load_run(out)


def load_run(directory: str | Path) -> HilRun:
    """Read a HIL run's files back."""
    from gradnav.record import TRUTH, read_npz, read_truth

    d = Path(directory)
    truth = read_truth(d / "run" / TRUTH)
    history = read_npz(d / "history.npz")
    return HilRun(json.loads((d / "estimate.json").read_text()), history, truth,
                  json.loads((d / "meta.json").read_text()), d)


def _virtual(sim, out: Path, channel: str, profile: FrameProfile, console, bitrate,
             data_bitrate, traffic_log: bool = True, faults=None) -> dict:
    """Streamer thread and navigator in this process, on python-can's virtual bus."""
    import can

    from gradnav.navconfig import load as load_config
    from gradnav.navigator import Navigator, feed_events
    from gradnav.receiver import BusReader, Receiver
    from testbed.streaming import stream

    cfg = load_config(out / "run" / "nav.toml")
    nav = Navigator(cfg)
    labels = nav.problem.labels
    rx = Receiver(profile, sample_step=sim.sample_step, bitrate=bitrate,
                  data_bitrate=data_bitrate)
    rx_bus = can.Bus(interface="virtual", channel=channel, fd=profile.fd)
    tx_bus = can.Bus(interface="virtual", channel=channel, fd=profile.fd)
    result: dict[str, Any] = {}

    def send() -> None:
        try:
            result["stats"] = stream(enumerate(sim.specific_force), tx_bus, profile=profile,
                                     sample_step=sim.sample_step, pace="max",
                                     log=out / "traffic.log" if traffic_log else None,
                                     bitrate=bitrate,
                                     data_bitrate=data_bitrate, faults=faults)
        except Exception as exc:  # handed to the main thread, which raises it
            result["error"] = exc

    total = float(sim.t[-1])
    display = _Display(console, f"testbed hil: {Path(sim.meta['scenario']).name} on "
                       f"virtual {channel}", total)
    sender = threading.Thread(target=send, name="hil-streamer", daemon=True)
    try:
        with display, BusReader(rx_bus, rx) as reader:
            sender.start()

            def events():
                for ev in reader.events(idle=1.0):
                    st = rx.stats
                    if st.last_index is not None:
                        t = st.last_index * sim.sample_step
                        span = max(t, sim.sample_step)
                        display.update(**{
                            "simulated time": f"{t:7.2f} / {total:.2f} s",
                            "frames": f"{st.received} received, {st.rejected_total} rejected",
                            "samples": f"{st.samples}, {st.missing_samples} missing",
                            "bus load": f"{100 * st.bus_time_s / span:.1f} %",
                            "estimate (paper, online)": _theta_text(nav.latest_theta, labels),
                        })
                    yield ev

            feed_events(nav, events())
            sender.join()
            display.update(force=True, **{"estimate": "solving (whole record and paper)…"})
            res = nav.result()
    finally:
        tx_bus.shutdown()
        rx_bus.shutdown()
    if "error" in result:
        raise result["error"]
    res.add_receiver(rx.stats.to_dict())
    _write_estimate(out, res)
    return _stream_dict(result["stats"])


def _write_estimate(out: Path, res) -> None:
    from gradnav.record import TRUTH, read_truth

    truth = read_truth(out / "run" / TRUTH)
    (out / "estimate.json").write_text(json.dumps(res.to_dict(truth), indent=2) + "\n")
    np.savez(out / "history.npz", **res.history())


def _stream_dict(st) -> dict:
    return {k: (float(v) if isinstance(v, float) else v) for k, v in vars(st).items()
            if isinstance(v, int | float | bool | str)}


def _separate_processes(sim, out: Path, interface: str, channel: str, profile: FrameProfile,
                        console,
                        bitrate, data_bitrate, faults=None) -> dict:
    """The navigator as its own process on the bus; the streamer here, in real time."""
    import can

    from testbed.streaming import stream

    gradnav = Path(sys.executable).with_name("gradnav")
    cmd = [str(gradnav), "estimate", "-i", interface, "-c", channel,
           "--nav", str(out / "run" / "nav.toml"), "--truth", str(out / "run"),
           "--json", str(out / "estimate.json"), "--history", str(out / "history.npz"),
           "--idle", "3", "--profile", profile.name]
    est = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    ready = threading.Event()
    err_lines: list[str] = []

    def pump() -> None:
        for line in est.stderr:
            err_lines.append(line)
            if "listening on" in line:
                ready.set()

    threading.Thread(target=pump, daemon=True).start()
    deadline = time.monotonic() + 60
    while not ready.wait(0.1):
        if est.poll() is not None or time.monotonic() > deadline:
            est.kill()
            why = "".join(err_lines).strip().splitlines()
            raise BusError(f"gradnav estimate did not start on {interface} {channel}: "
                           + (why[-1] if why else "no output"))

    # The capture: a third socket on the bus, as candump would be.
    cap_bus = can.Bus(interface=interface, channel=channel, fd=profile.fd)
    logger = can.Logger(str(out / "traffic.log"))
    notifier = can.Notifier(cap_bus, [logger], timeout=0.05)
    tx_bus = can.Bus(interface=interface, channel=channel, fd=profile.fd)
    total = float(sim.t[-1])
    display = _Display(console, f"testbed hil: {Path(sim.meta['scenario']).name} on "
                       f"{interface} {channel} (estimator pid {est.pid})", total)
    t0 = time.monotonic()

    def progress(done: int, n: int | None) -> None:
        display.update(**{
            "simulated time": f"{done * sim.sample_step:7.2f} / {total:.2f} s",
            "wall time": f"{time.monotonic() - t0:7.2f} s (real-time pace)",
            "samples sent": f"{done}",
            "estimator": "running" if est.poll() is None else f"exited {est.returncode}",
        })

    try:
        with display:
            st = stream(enumerate(sim.specific_force), tx_bus, profile=profile,
                        sample_step=sim.sample_step, pace="realtime", progress=progress,
                        bitrate=bitrate, data_bitrate=data_bitrate, faults=faults)
            display.update(force=True, estimator="solving (whole record and paper)…")
            try:
                stdout, _ = est.communicate(timeout=600)
            except subprocess.TimeoutExpired:
                est.kill()
                raise GradnavError("gradnav estimate did not finish within 600 s") from None
    finally:
        notifier.stop()
        logger.stop()
        cap_bus.shutdown()
        tx_bus.shutdown()
    if est.returncode == 2:  # its input was refused: one line, the user's to act on
        why = "".join(err_lines).strip().splitlines()
        raise InputError(why[-1] if why else "gradnav estimate refused its input")
    if est.returncode != 0:  # a crash: keep its traceback for whoever debugs it
        raise GradnavError(f"gradnav estimate failed ({est.returncode}):\n"
                           + "".join(err_lines)[-3000:].strip())
    return _stream_dict(st)
