"""``testbed campaign``: many end-to-end runs of a scenario on Dask, stored as they finish."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeRemainingColumn,
)

from gradnav.cliutil import count, positive_float
from gradnav.exceptions import InputError, ScenarioError
from gradnav.record import check_writable


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``campaign`` subcommand to ``subparsers``."""
    # start-up: imported only when this command's parser is built
    from testbed.campaign.grid import parse_vary

    def vary(text: str):
        try:
            return parse_vary(text)
        except InputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    p = subparsers.add_parser(
        "campaign", help="run a scenario many times on Dask (seeds x varied parameters)",
        description="Run SCENARIO end to end (world, frames on the in-process bus, "
        "navigator) for seeds 0..N-1 at every point of the --vary grid, on a Dask "
        "LocalCluster or the cluster at --scheduler; one Parquet row per run in "
        "OUT/runs/. The same command again resumes.")
    p.add_argument("scenario", type=Path, metavar="SCENARIO.xml")
    p.add_argument("--runs", type=count, required=True, metavar="N",
                   help="seeds per grid point (run k has seed k)")
    p.add_argument("--duration", type=positive_float, metavar="S",
                   help="simulated seconds of each run (default: the scenario's)")
    p.add_argument("--vary", type=vary, action="append", default=[], metavar="NAME=SPEC",
                   help="a scenario parameter and its values: a,b,c | range:LO:HI:N | "
                   "log:LO:HI:N (repeatable: the grid is their product)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="a running Dask scheduler (tcp://host:8786); default: a LocalCluster")
    p.add_argument("--workers", type=count, metavar="K",
                   help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="the store")
    p.add_argument("--limit", type=count, metavar="M",
                   help="run at most M of the unfinished runs, then stop (resume later)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run or resume the campaign; print the summary."""
    # start-up: imported when the command runs, not when the parser is built
    from testbed.campaign.grid import Campaign, check_varies
    from testbed.campaign.runner import run_campaign
    from testbed.commands.campaign_report import report

    if not args.scenario.is_file():
        raise ScenarioError(f"{args.scenario}: no such scenario file")
    check_writable(args.out, option="--out", directory=True)  # before the cluster starts
    check_varies(args.vary, args.scenario)
    camp = Campaign(args.scenario, args.runs, args.duration, tuple(args.vary))
    console = Console(width=160)
    total = len(camp.jobs())
    t0 = time.monotonic()
    with Progress(TextColumn("[bold]campaign"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[failed]} failed, {task.fields[rate]}"),
                  TimeRemainingColumn(), console=console, disable=args.quiet) as bar:
        task = bar.add_task("runs", total=total, failed=0, rate="")

        def progress(done: int, failed: int, todo: int, skipped: int) -> None:
            rate = done / max(time.monotonic() - t0, 1e-9) * 60
            bar.update(task, completed=skipped + done, failed=failed,
                       rate=f"{rate:.1f} runs/min")

        counts = run_campaign(camp, args.out, scheduler=args.scheduler, workers=args.workers,
                              progress=progress, limit=args.limit)
        bar.update(task, completed=counts["skipped"] + counts["done"])
    console.print(f"{counts['done']} runs now ({counts['failed']} failed), "
                  f"{counts['skipped']} already stored, {counts['total']} in the campaign: "
                  f"{args.out / 'runs'}/")
    if not args.quiet and counts["skipped"] + counts["done"]:
        report(args.out, console)
    return 0
