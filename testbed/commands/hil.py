"""``testbed hil``: scenario → simulation → CAN bus → navigator → report."""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from rich.console import Console
from rich.text import Text

from gradnav.cliutil import add_bus_arguments, bus_config, positive_float, seed
from gradnav.exceptions import BusError
from gradnav.record import check_writable, write_json


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "hil",
        help="run a scenario end to end over a CAN bus and report the navigator's errors",
        description="Simulate SCENARIO, stream it on a CAN bus (python-can's in-process "
        "virtual bus by default; -i socketcan -c vcan0 for a real one, with the estimator "
        "in its own process), estimate, and print each estimate beside its truth and the "
        "paper's figure.",
    )
    p.add_argument("scenario", type=Path, metavar="SCENARIO.xml")
    add_bus_arguments(p)
    # start-up: imported only when this command's parser is built
    from gradnav.bus.profiles import add_profile_argument

    add_profile_argument(p)
    p.add_argument("--duration", type=positive_float, metavar="S",
                   help="simulated time, s (default: the scenario's)")
    p.add_argument("--seed", type=seed, default=0, metavar="N", help="world seed (0)")
    p.add_argument("--report", type=Path, metavar="DIR",
                   help="write report.json, the traffic log and the plots here")
    p.add_argument("--quiet", action="store_true", help="no live progress")
    # start-up: imported only when this command's parser is built
    from testbed.hil.loop import DUTS

    p.add_argument("--dut", choices=DUTS, default="builtin",
                   help="the navigator under test, scored live: gradnav's online navigator "
                   "(builtin, the default; its own process on SocketCAN), any other process "
                   "that speaks the DBC's navigator frames (external), or none; exit status "
                   "3 unless its verdict is 'answered' (no answer, garbage, ahead of data, "
                   "no attitude, inconsistent, stopped)")
    # start-up: imported only when this command's parser is built
    from gradnav.live.navigate import DEFAULT_RATE_HZ

    p.add_argument("--nav-rate", type=positive_float, default=DEFAULT_RATE_HZ, metavar="HZ",
                   help="the rate the device under test answers at, Hz (default 10)")
    # start-up: imported only when this command's parser is built
    from testbed.bus.faults import add_fault_argument

    add_fault_argument(p)
    p.add_argument("--no-batch", action="store_true",
                   help="skip the batch estimate of the end-of-record report (the live score "
                   "only)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the HIL loop; print the table; write the report."""
    # start-up: imported when the command runs, not when the parser is built
    from gradnav.bus.profiles import profile_from_args
    from testbed.bus.faults import parse_faults
    from testbed.hil.dut import exit_status
    from testbed.hil.loop import run_hil
    from testbed.hil.report import pacing_warning, print_table, write_plots

    parse_faults(args.fault)  # a bad --fault: one line, before the simulation

    cfg = bus_config(args)
    interface = cfg["interface"] if cfg else "virtual"
    channel = cfg.get("channel") if cfg else getattr(args, "channel", None)
    if interface != "virtual" and channel is None:
        raise BusError(f"-c CHANNEL is required with -i {interface}")
    if args.report is not None:
        check_writable(args.report, option="--report", directory=True)

    # Rich assumes 80 columns when not on a terminal: the table needs ~125.
    console = Console(width=None if sys.stdout.isatty() else 130)
    out = args.report if args.report is not None else Path(tempfile.mkdtemp(prefix="hil-"))
    profile = profile_from_args(args)
    bitrate = getattr(args, "bitrate", None) or profile.bitrate
    data_bitrate = getattr(args, "data_bitrate", None) or profile.data_bitrate
    run_ = run_hil(args.scenario, interface=interface, channel=channel, profile=profile,
                   duration=args.duration, seed=args.seed, directory=out,
                   console=None if args.quiet else console, bitrate=bitrate,
                   data_bitrate=data_bitrate, faults=args.fault, dut=args.dut,
                   nav_rate_hz=args.nav_rate, batch=not args.no_batch)
    console.print()
    print_table(run_, console)
    warn = pacing_warning(run_.live, float(run_.truth["t"][1] - run_.truth["t"][0]))
    if warn:
        console.print(Text(warn, style="bold yellow"))
    if args.report is not None:
        plots = write_plots(run_)
        report = {**run_.estimate, "run": run_.meta, "live": run_.live,
                  "files": {"traffic": "traffic.log", "plots": [p.name for p in plots],
                            "run": "run/"}}
        write_json(out / "report.json", report)
        console.print(f"report written to {out}/ (report.json, traffic.log, "
                      f"{', '.join(p.name for p in plots)})")
    # the device under test failed its run: a status a CI job can act on
    return exit_status(run_.live, args.dut)
