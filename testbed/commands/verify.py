"""``testbed verify``: run a suite of test cases against a navigator; verdicts for CI."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from rich.console import Console
from rich.text import Text

from gradnav.cliutil import add_bus_arguments, bus_config
from gradnav.exceptions import BusError, InputError
from gradnav.record import check_output_dir


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "verify",
        help="run a suite of test cases against the device under test: a verdict per "
        "requirement, junit.xml and index.html",
        description="Run every case of SUITE.toml (a scenario, seeds, faults and named "
        "requirements; see the README) as testbed hil runs it, judge each requirement "
        "(pass, fail or inconclusive, with the measured value and the margin), print the "
        "verdict table and, with --report, write DIR/junit.xml and DIR/index.html. Exit "
        "status 0 only if every requirement passed, 3 otherwise, 2 on bad input.",
    )
    p.add_argument("suite", type=Path, metavar="SUITE.toml")
    add_bus_arguments(p)
    # start-up: imported only when this command's parser is built
    from testbed.hil.loop import DUTS

    p.add_argument("--dut", choices=DUTS, default="builtin",
                   help="the device under test: gradnav's online navigator (builtin), "
                   "any other process on the bus (external: give -i/-c of a bus it is on), "
                   "or none")
    p.add_argument("--cases", metavar="NAME,...", help="run only these cases")
    p.add_argument("--report", type=Path, metavar="DIR",
                   help="write junit.xml, index.html, verdicts.json and each run's files")
    p.add_argument("--no-batch", action="store_true",
                   help="no batch estimate, whatever the suite says (the live score only)")
    p.add_argument("--workers", type=int, metavar="K",
                   help="Dask LocalCluster workers for in-process runs (default: one a core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler instead")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Load the suite, run it, print the verdicts, write the reports."""
    # start-up: imported when the command runs, not when the parser is built
    from testbed.verify.report import to_json, verdict_table, write_html, write_junit
    from testbed.verify.runner import run_suite
    from testbed.verify.suite import load_suite

    suite = load_suite(args.suite)
    cases = suite.select(args.cases)
    cfg = bus_config(args)
    interface = cfg["interface"] if cfg else "virtual"
    channel = cfg.get("channel") if cfg else None
    if interface != "virtual" and channel is None:
        raise BusError(f"-c CHANNEL is required with -i {interface}")
    if args.dut == "external" and interface == "virtual":
        raise InputError("--dut external: give -i/-c of the bus the device is on (the "
                         "in-process bus has no other process on it)")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: must be >= 1, got {args.workers}")
    if args.report is not None:
        check_output_dir(args.report)
        args.report.mkdir(parents=True, exist_ok=True)
    console = Console(width=None if sys.stdout.isatty() else 160)
    total = sum(len(c.seeds) for c in cases)
    t0 = time.monotonic()

    def progress(r: dict, done: int, n: int) -> None:
        if args.quiet:
            return
        what = r["error"] or f"{r['live'].get('verdict')}"
        console.print(Text(f"[{done}/{n}] {r['case']} seed {r['seed']}: {what} "
                           f"({r.get('wall_s', 0):.0f} s; {time.monotonic() - t0:.0f} s in)"))

    if not args.quiet:
        console.print(Text(f"{suite.name}: {len(cases)} cases, {total} runs, device "
                           f"{args.dut}, {interface} bus"))
    result = run_suite(suite, cases, dut=args.dut, interface=interface, channel=channel,
                       report=args.report, batch=False if args.no_batch else None,
                       scheduler=args.scheduler, workers=args.workers, progress=progress)
    console.print(verdict_table(result))
    counts = result.counts()
    console.print(Text(f"{counts['pass']} passed, {counts['fail']} failed, "
                       f"{counts['inconclusive']} inconclusive requirements in "
                       f"{len(result.cases)} cases; {result.wall_s:.0f} s"))
    if args.report is not None:
        write_junit(result, args.report / "junit.xml")
        write_html(result, args.report / "index.html")
        (args.report / "verdicts.json").write_text(json.dumps(to_json(result), indent=1) + "\n")
        console.print(Text(f"report written to {args.report}/ (junit.xml, index.html, "
                           "verdicts.json, runs/)"))
    return 0 if result.passed else 3
