"""``testbed campaign-report``: the summary of a campaign's stored runs."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rich.console import Console


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``campaign-report`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "campaign-report", help="median, 95th percentile and worst of a campaign's errors",
        description="Summarize the runs stored by `testbed campaign --out DIR`: median, "
        "95th percentile and worst of every error of every method, error/sigma, "
        "histograms and errors against each varied parameter (PNG files in DIR), and how "
        "honest each method's sigma is: the share of runs within 1, 2 and 3 sigma and a "
        "chi-square test of the NEES (3 degrees of freedom a run).")
    p.add_argument("directory", type=Path, metavar="DIR")
    p.add_argument("--json", type=Path, metavar="FILE", help="write the summary here")
    p.set_defaults(func=run)
    return p


def report(directory: Path, console, json_path: Path | None = None) -> list[dict]:
    """Print the summary of ``directory``, write its plots (and JSON); return the rows."""
    # start-up: imported when the command runs, not when the parser is built
    from gradnav.record import write_json
    from testbed.campaign import store, summary

    df = store.read_rows(directory)
    spec = json.loads((directory / store.SPEC_FILE).read_text())
    rows = summary.summarize(df)
    n_ok = int((df["status"] == "ok").sum())
    summary.format_summary(rows, console, f"{Path(spec['scenario']).name}: {n_ok} runs ok, "
                            f"{len(df) - n_ok} failed")
    cover = summary.coverage(df)
    if cover:
        summary.format_coverage(cover, console, f"{Path(spec['scenario']).name}: how honest "
                                "σ is (coverage, NEES)")
    for reason, count in df.loc[df["status"] != "ok", "error"].value_counts().items():
        console.print(f"failed ×{count}: {reason}", markup=False)
    plots = summary.write_plots(df, directory, spec)
    if plots:
        console.print(f"plots: {', '.join(str(p) for p in plots)}")
    if json_path is not None:
        write_json(json_path, {"spec": spec, "summary": rows, "coverage": cover})
    return rows


def run(args: argparse.Namespace) -> int:
    """Print the summary."""
    # start-up: imported when the command runs, not when the parser is built
    from gradnav.record import check_writable

    if args.json is not None:
        check_writable(args.json, option="--json")
    report(args.directory, Console(width=160), args.json)
    return 0
