"""``testbed run``: simulate a scenario and stream its readings on a CAN bus.

Bus options are python-can's own (``-i/-c/-b``, ``--fd``, ``--data-bitrate``,
``--bus-kwargs``; then ``CAN_INTERFACE``/``CAN_CHANNEL`` and python-can's config
file), so a python-can user needs nothing new. ``--profile NAME`` picks the frame
profile (default ``classic``; ``--fd`` alone is short for ``--profile fd``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import can
import can.cli
import numpy as np
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from gradnav import interrupts
from gradnav.bus.bustiming import bus_load, frames_per_second
from gradnav.bus.profiles import add_profile_argument, profile_from_args
from gradnav.cliutil import add_bus_arguments, bus_config, open_bus, positive_float, seed
from gradnav.exceptions import BusError, InputError, Interrupted, ScenarioError
from gradnav.record import check_writable
from testbed.bus.faults import add_fault_argument, injector_for, parse_faults
from testbed.bus.streaming import LOG_SUFFIXES, default_pace, parse_pace, stream


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``run`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "run",
        help="simulate a scenario and stream its readings on a CAN bus",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    p.add_argument("scenario", type=Path, metavar="SCENARIO.xml", help="MJCF scenario")
    add_bus_arguments(p)
    add_profile_argument(p)
    p.add_argument("--duration", type=positive_float, metavar="S",
                   help="simulated seconds (default: the scenario's)")
    p.add_argument("--seed", type=seed, default=0, metavar="N", help="error-model seed (default 0)")
    p.add_argument("--pace", type=parse_pace, default=None, metavar="realtime|max|xN",
                   help="sending pace (default: realtime on socketcan, max otherwise)")
    p.add_argument("--log", type=Path, metavar="FILE",
                   help=f"also log the frames ({', '.join(LOG_SUFFIXES)}, by extension)")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="write readings.npz, truth.npz and nav.toml there")
    add_fault_argument(p)
    p.set_defaults(func=run)
    return p


def _simulate(args: argparse.Namespace) -> object:
    # start-up: imported when the command runs, not when the parser is built
    from testbed.world.simulation import simulate

    return simulate(args.scenario, duration=args.duration, seed=args.seed, progress=True)


def run(args: argparse.Namespace) -> int:
    """Run ``testbed run``; 0 (bad input and bus failures raise: exit 2)."""
    profile, interface, pace = _check(args)
    fd = profile.fd
    bitrate = getattr(args, "bitrate", None) or profile.bitrate
    data_bitrate = getattr(args, "data_bitrate", None) or profile.data_bitrate
    # The bus first: a bus that does not open must fail before the simulation, not after.
    bus = open_bus(args, profile)
    try:
        sim = _simulate(args)
        sf = np.asarray(sim.specific_force, dtype=np.float64)
        h = float(sim.sample_step)
        faults = injector_for(getattr(sim, "meta", {}).get("faults", ""), args.fault,
                              seed=args.seed, sample_step=h, profile=profile)
        k0 = round(float(np.asarray(sim.t)[0]) / h) if len(sf) else 0
        samples = [(k0 + i, sf[i]) for i in range(len(sf))]
        console = Console()
        console.print(
            f"streaming {len(samples)} samples (h = {h:g} s) on {interface} "
            f"{getattr(args, 'channel', '')}, profile {profile.name} "
            f"({'CAN FD' if fd else 'classic CAN'}), pace {pace}: "
            f"{frames_per_second(1 / h, profile):.0f} frames/s, bus load "
            f"{100 * bus_load(1 / h, profile, bitrate, data_bitrate):.1f} % at {bitrate / 1e6:g}"
            + (f"/{data_bitrate / 1e6:g}" if fd else "") + " Mbit/s"
        )
        stats = _stream(args, sim, samples, bus, profile, h, pace, bitrate, data_bitrate,
                        faults, console, interface)
    finally:
        bus.shutdown()
    if args.out is not None:
        sim.save(args.out)
        if faults is not None:
            faults.save(args.out)
    _print_stats(console, stats, faults)
    if args.log is not None:
        console.print(f"log written to {args.log}")
    return 0


def _check(args: argparse.Namespace) -> tuple:
    """Inputs and outputs before any work: (profile, interface, pace)."""
    if not args.scenario.is_file():
        raise ScenarioError(f"{args.scenario}: no such scenario file")
    if args.log is not None:
        if args.log.suffix.lower() not in LOG_SUFFIXES:
            raise InputError(f"--log {args.log}: extension must be one of "
                             f"{', '.join(LOG_SUFFIXES)}")
        check_writable(args.log, option="--log")
    if args.out is not None:
        check_writable(args.out, option="--out", directory=True)
    profile = profile_from_args(args)  # unknown name: UnknownNameError, one line, exit 2
    parse_faults(args.fault)  # a bad --fault: one line, before the bus and the simulation
    try:
        profile.fd  # noqa: B018 - reads and checks the profile's DBC selection
    except ValueError as exc:
        raise InputError(f"--profile {profile.name}: {exc}") from None
    cfg = bus_config(args)
    if cfg is None:
        raise BusError("no CAN interface: give -i/-c, set CAN_INTERFACE/CAN_CHANNEL "
                       "or write python-can's config file")
    interface = str(cfg["interface"])
    pace = args.pace if args.pace is not None else default_pace(interface)
    return profile, interface, pace


def _stream(args, sim, samples, bus, profile, h, pace, bitrate, data_bitrate, faults,
            console, interface):
    """Stream under a progress bar; on Ctrl-C or SIGTERM keep what was sent."""
    sent = 0
    try:
        with Progress(TextColumn("[bold]streaming"), BarColumn(),
                      TextColumn("{task.completed}/{task.total} samples"),
                      TimeRemainingColumn(), console=console, transient=True) as prog:
            task = prog.add_task("stream", total=len(samples))

            def tick(done: int, total: int | None) -> None:
                nonlocal sent
                sent = done
                if done % 25 == 0 or done == total:
                    prog.update(task, completed=done)

            return stream(samples, bus, profile=profile, sample_step=h, pace=pace,
                          log=args.log, progress=tick, bitrate=bitrate,
                          data_bitrate=data_bitrate, faults=faults)
    except KeyboardInterrupt as exc:
        # What went on the bus, and no more: the log ends with the last sample sent
        # (stream()), the run directory holds the same samples and says it is partial.
        stop = exc if isinstance(exc, Interrupted) else Interrupted()
        with interrupts.deferred():  # a second signal must not cut the record
            if args.out is not None:
                sim.truncated(sent).save(args.out)
                if faults is not None:
                    faults.save(args.out)
        raise stop.with_detail(
            f"after {sent} of {len(samples)} samples"
            + (f"; {args.out}/ holds them (run.json: complete false)"
               if args.out is not None else "")
            + (f"; {args.log} ends with sample {samples[sent - 1][0] if sent else '-'}"
               if args.log is not None else "")) from None
    except can.CanError as exc:
        raise BusError(f"{interface} {getattr(args, 'channel', '')}: {exc}") from exc


def _print_stats(console: Console, stats, faults) -> None:
    table = Table(title="testbed run")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for name, value in (
        ("samples sent", f"{stats.samples}"),
        ("frames sent", f"{stats.frames}"),
        ("elapsed", f"{stats.elapsed_s:.2f} s"),
        ("frame rate", f"{stats.frames_per_s:.0f} frames/s"),
        ("bus load (at sample rate)", f"{100 * stats.bus_load:.1f} %"),
        ("ENOBUFS retries", f"{stats.enobufs_retries} ({stats.frames_retried} frames)"),
        ("late samples", f"{stats.late_samples} (max {1e3 * stats.max_lateness_s:.2f} ms)"),
        *((("faults injected", ", ".join(f"{k} {v}" for k, v in faults.counts().items())
            or "none"),) if faults is not None else ()),
    ):
        table.add_row(name, value)
    console.print(table)
