"""``gradnav paper-table``: the paper's §7 results table beside ours, from saved runs.

The cases are SPEC §4's rows. ``benchmarks/paper_table.py`` simulates them (it needs
the testbed) and can save the runs as ``DIR/<case>/seed-<n>/`` (``readings.npz``,
``truth.npz``, ``nav.toml``); this command re-reads such a directory and prints, per
case and method, the median and worst error over the seeds beside the paper's figure.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from gradnav.estimation.papertable import CASE_BY_NAME, CASES, evaluate
from gradnav.exceptions import InputError
from gradnav.record import check_writable, write_json

METRICS = (("dw0", "dw0 s^-1", "{:.1e}"), ("coef", "rho m | bias", "{:.1e}"),
           ("vertical_arcsec", "vertical \"", "{:.2f}"), ("azimuth_arcmin", "azimuth '", "{:.1f}"))


def table(results: dict[str, list[dict]], title: str = "paper §7 vs gradnav"):
    """A rich Table: per case and method, median / worst of each metric over seeds."""
    tab = Table(title=title)
    tab.add_column("case")
    tab.add_column("method")
    tab.add_column("seeds", justify="right")
    for _, head, _ in METRICS:
        tab.add_column(head + " med/worst", justify="right")
    tab.add_column("single epochs az ' (med)", justify="right")
    tab.add_column("paper")
    for case_name, runs in results.items():
        if not runs:
            continue
        for i, method in enumerate(runs[0]):
            cells = []
            for key, _, fmt in METRICS:
                v = np.array([r[method][key] for r in runs])
                ok = v[np.isfinite(v)]
                refused = len(v) - len(ok)
                cell = (f"{fmt.format(np.median(ok))} / {fmt.format(ok.max())}" if len(ok)
                        else "-")
                cells.append(cell + (f" ({refused} refused)" if refused else ""))
            single = np.array([r[method]["single_azimuth_arcmin"] for r in runs])
            cells.append("" if np.all(np.isnan(single)) else f"{np.nanmedian(single) / 60:.1f} deg")
            paper = CASE_BY_NAME[case_name].paper if i == 0 and case_name in CASE_BY_NAME else ""
            tab.add_row(case_name if i == 0 else "", method, str(len(runs)), *cells, paper)
    return tab


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``paper-table`` subcommand to ``subparsers``."""
    p = subparsers.add_parser("paper-table", help="the paper's results table beside ours",
                              description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("--runs", type=Path, required=True, metavar="DIR",
                   help="saved runs DIR/<case>/seed-<n>/ (benchmarks/paper_table.py --save)")
    p.add_argument("--json", type=Path, metavar="FILE", help="write the per-run errors here")
    p.set_defaults(func=run)
    return p


def load_run(d: Path) -> tuple:
    """(t, specific_force, truth, nav) of a saved run directory."""
    # start-up: imported when the command runs, not when the parser is built
    from gradnav.record import RunRecord

    rec = RunRecord.from_dir(d)
    return rec.t, rec.specific_force, rec.truth, rec.nav


def run(args: argparse.Namespace) -> int:
    """Run ``gradnav paper-table``."""
    if not args.runs.is_dir():
        raise InputError(f"--runs {args.runs}: no such directory")
    if args.json is not None:
        check_writable(args.json, option="--json")
    results: dict[str, list[dict]] = {}
    for case in CASES:
        cdir = args.runs / case.name
        seeds = sorted(cdir.glob("seed-*")) if cdir.is_dir() else []
        results[case.name] = [evaluate(case, *load_run(d)) for d in seeds]
    if not any(results.values()):
        raise InputError(f"--runs {args.runs}: no runs found (expected <case>/seed-<n>/)")
    Console(width=220).print(table(results))
    if args.json is not None:
        write_json(args.json, results, indent=1)
    return 0
