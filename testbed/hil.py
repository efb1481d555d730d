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

from gradnav.attitude import azimuth_error_arcmin, euler_from_mat_je, vertical_error_arcsec
from gradnav.exceptions import BusError, GradnavError, InputError
from gradnav.orientation import average_rotations
from gradnav.profiles import DEFAULT, FrameProfile, get_profile

#: What the paper reports for its §7 scenario (SPEC §4): text per quantity.
PAPER_FIGURES: dict[str, str] = {
    "delta_omega0": "~1e-10 s^-1",
    "rho": "~1e-8 m",
    "bias": "similar to U = 0",
    "vertical": "~1 arcsec",
    "azimuth": "units of arcmin",
    "single_azimuth": "units of degrees",
}
_PAPER_ACCURACY: dict[str, float] = {"rho": 1e-8}
"""The coefficients' figures of PAPER_FIGURES as numbers, for the convergence plot."""
PAPER_SCENARIO = "paper1993"
ARCSEC = np.pi / 648000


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
    d = Path(directory)
    with np.load(d / "run" / "truth.npz") as z:
        truth = {k: z[k] for k in z.files}
    with np.load(d / "history.npz") as z:
        history = {k: z[k] for k in z.files}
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
    with np.load(out / "run" / "truth.npz") as z:
        truth = {k: z[k] for k in z.files}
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


# -- the results table ---------------------------------------------------------------


def results_rows(run: HilRun, method: str) -> list[tuple[str, str, str, str, str]]:
    """Rows (quantity, estimate, truth, error, paper's figure) for one method."""
    e = run.estimate
    m = e["methods"][method]
    err = e["errors"][method]
    tr = run.truth
    paper = Path(run.meta["scenario"]).stem == PAPER_SCENARIO
    fig = (lambda k: PAPER_FIGURES[k]) if paper else (lambda k: "")
    n = e["n_samples"]
    rows = []
    dw, dw_true = np.asarray(m["delta_omega0"]), np.asarray(tr["delta_omega0"])
    for i, axis in enumerate("xyz"):
        rows.append((f"Δω0 {axis} [s⁻¹]", f"{dw[i]:.4e}", f"{dw_true[i]:.4e}",
                     f"{err['delta_omega0'][i]:.1e}", fig("delta_omega0") if i == 0 else ""))
    from gradnav.errormodels import error_model

    model = error_model(e["error_model"], _rho_star(run.directory))
    rows += [(q, est, true, error, fig(key) if key else "")
             for q, est, true, error, key in model.rows(m, tr, err)]
    true_euler = euler_from_mat_je(tr["mat_je"][n - 1])
    rows.append(("roll [deg]", f"{m['roll_deg']:.6f}", f"{true_euler[2]:.6f}", "", ""))
    rows.append(("pitch [deg]", f"{m['pitch_deg']:.6f}", f"{true_euler[1]:.6f}", "", ""))
    rows.append(("vertical", "", "", f"{err['vertical_arcsec']:.2f}″", fig("vertical")))
    rows.append(("azimuth [deg]", f"{m['azimuth_deg']:.4f}", f"{true_euler[0]:.4f}",
                 f"{err['azimuth_arcmin']:.2f}′", fig("azimuth")))
    if "single_epoch_azimuth_rms_arcmin" in err:
        rows.append(("single C(t_i): azimuth", "", "",
                     f"{err['single_epoch_azimuth_rms_arcmin'] / 60:.2f}° RMS",
                     fig("single_azimuth")))
        rows.append(("single C(t_i): vertical", "", "",
                     f"{err['single_epoch_vertical_rms_arcsec']:.1f}″ RMS", ""))
    return rows


def print_table(run: HilRun, console) -> None:
    """The closing table: each estimate, its truth, its error, the paper's figure."""
    from rich.table import Table
    from rich.text import Text

    from gradnav.methods import METHODS

    for method in run.estimate["methods"]:
        title = METHODS.get(method).title or method
        tab = Table(title=f"{title}: {Path(run.meta['scenario']).name}, seed "
                    f"{run.meta['seed']}, {run.meta['duration_s']:.0f} s")
        for col in ("quantity", "estimate", "truth", "error", "paper"):
            tab.add_column(col, justify="left" if col == "quantity" else "right",
                           no_wrap=True)
        for row in results_rows(run, method):
            tab.add_row(*(Text(cell) for cell in row))  # "[m]" is not markup
        console.print(tab)
    for method, why in run.estimate.get("refused", {}).items():
        console.print(Text(f"{method} method refused: {why}"))
    h = run.estimate["health"]
    console.print(Text(f"bus: {h.get('received', 0)} frames received, {h.get('used', 0)} used, "
                  f"{h.get('missing_samples', 0)} samples missing; condition number "
                  f"{run.estimate['condition_number']:.3g}; branch: "
                  f"{run.estimate['branch_rule']}"))


# -- plots ------------------------------------------------------------------------------


def health_series(log: Path, profile: FrameProfile | str, sample_step: float,
                  every: int = 100) -> dict:
    """Replay a traffic log through a fresh receiver, snapshotting its counters.

    Returns
    -------
    dict of ndarray
        ``t`` sample time s, ``bus_load`` (0..1 over each stretch of ``every`` samples),
        ``sample_rate`` Hz of sample time, ``missing`` and ``rejected`` cumulative.
    """
    from gradnav.receiver import Receiver, Sample, log_frames

    rx = Receiver(profile, sample_step=sample_step)
    rows = []
    for ev in rx.iter(log_frames(log)):
        if isinstance(ev, Sample) and (not rows or ev.index % every == 0):
            st = rx.stats
            rows.append((ev.t, st.bus_time_s, st.samples, st.missing_samples,
                         st.rejected_total))
    a = np.array(rows, dtype=float)
    dt = np.diff(a[:, 0])
    dt[dt <= 0] = np.nan
    return {
        "t": a[1:, 0],
        "bus_load": np.diff(a[:, 1]) / dt,
        "sample_rate": np.diff(a[:, 2]) / dt,
        "missing": a[1:, 3],
        "rejected": a[1:, 4],
    }


def write_plots(run: HilRun) -> list[Path]:
    """Write the report's PNGs into the run directory; return their paths."""
    from testbed import report

    d, h, tr, e = run.directory, run.history, run.truth, run.estimate
    name = f"{Path(run.meta['scenario']).name}, seed {run.meta['seed']}"
    paths = []
    mat_true = tr["mat_je"]
    h_step = float(tr["t"][1] - tr["t"][0])
    if "paper.epoch_t" in h:
        et = h["paper.epoch_t"]
        idx = np.rint((et - tr["t"][0]) / h_step).astype(int)
        single_v = vertical_error_arcsec(h["paper.epoch_mat_je"], mat_true[idx])
        single_a = azimuth_error_arcmin(h["paper.epoch_mat_je"], mat_true[idx])
        i_ref = int(round((float(h["paper.t_ref"]) - tr["t"][0]) / h_step))
        cstar = h["paper.epoch_cstar"]
        avg = np.array([average_rotations(cstar[: k + 1]) for k in range(len(cstar))])
        avg_v = vertical_error_arcsec(avg, mat_true[i_ref])
        avg_a = azimuth_error_arcmin(avg, mat_true[i_ref])
        whole = {name: (e["errors"][name]["vertical_arcsec"],
                        e["errors"][name]["azimuth_arcmin"])
                 for name in e["errors"] if f"{name}.epoch_t" not in h}
        paths.append(report.attitude_errors(
            d / "attitude_error.png", epoch_t=et, single_vertical=single_v,
            single_azimuth=single_a, averaged_t=et, averaged_vertical=avg_v,
            averaged_azimuth=avg_a, whole_record=whole,
            title=f"Attitude error: single epochs and the running average of C* ({name})"))
        lam = h["paper.epoch_eigenvalues"]
        from gradnav.navconfig import load as load_config

        ref = np.linalg.eigvalsh(load_config(d / "run" / "nav.toml").t_j)
        paths.append(report.eigen_gaps(
            d / "eigen_gaps.png", t=et, eigenvalues=lam, reference=ref,
            title=f"Eigenvalue gaps of T_E* over the averaging phase ({name})"))
    if "paper.steps_t" in h:
        theta = h["paper.steps_theta"]
        dw_err = theta[:, :3] - tr["delta_omega0"]
        from gradnav.errormodels import error_model

        model = error_model(e["error_model"], _rho_star(d))
        c_err = np.array([model.coefficient_errors(th[3:3 + model.n_params], tr)
                          for th in theta])
        c_label, c_unit = model.symbol, model.unit
        paper_c = _PAPER_ACCURACY.get(model.paper_figure)
        # one point per refinement; x is the refinement's position in the sequence,
        # labelled by its segment's end time
        paths.append(report.convergence(
            d / "convergence.png", t=np.arange(1, len(theta) + 1), delta_omega0_error=dw_err,
            coefficient_error=c_err, coefficient_label=c_label, coefficient_unit=c_unit,
            segment_ends=h["paper.steps_t"],
            paper=(1e-10, paper_c) if paper_c else None,
            title=f"Convergence of the paper's linearize-and-refine matching ({name})"))
    hs = health_series(run.traffic, run.meta["profile"], h_step)
    paths.append(report.bus_health(
        d / "bus_health.png", t=hs["t"], bus_load=hs["bus_load"],
        sample_rate=hs["sample_rate"], missing=hs["missing"], rejected=hs["rejected"],
        title=f"CAN bus load and sample health, {run.meta['interface']} ({name})"))
    return paths


def _rho_star(d: Path) -> np.ndarray:
    import tomllib

    return np.asarray(tomllib.loads((d / "run" / "nav.toml").read_text())["sensors"]["arms_m"])
