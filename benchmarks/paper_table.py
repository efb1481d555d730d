"""The paper's results table as distributions: every case of SPEC §4 as a Dask campaign.

    .venv/bin/python benchmarks/paper_table.py --seeds 100 [--workers 2] [--out DIR]
        [--cases U=0,biases] [--json FILE] [--save DIR]

Each case is a campaign (``testbed.campaign.runner``, on a LocalCluster) of ``--seeds`` runs of
models/paper1993.xml (150 s) with the case's scenario overrides and navigator settings,
stored in ``DIR/<case>/`` (resumable: run it again and only the missing runs are done).
Prints per case and method the median, 95th percentile and worst of each error beside
the paper's figure; ``--json`` writes the same numbers. ``--save DIR`` keeps every run's
record as ``DIR/<case>/seed-<k>/`` for ``gradnav paper-table --runs DIR``.
"""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from gradnav.estimation.papertable import CASE_BY_NAME, CASES
from testbed.campaign import grid, runner, store, summary

SCENARIO = Path(__file__).resolve().parent.parent / "models" / "paper1993.xml"
ERRORS = (("delta_omega0", "Δω0 s⁻¹", "{:.1e}"), ("coefficients", "ρ m | bias m/s²", "{:.1e}"),
          ("vertical_arcsec", "vertical ″", "{:.2g}"), ("azimuth_arcmin", "azimuth ′", "{:.2g}"))


def store_name(case: str) -> str:
    """A folder name for a case (``U!=0+2 unknowns`` -> ``U-ne-0-2-unknowns``)."""
    return re.sub(r"[^A-Za-z0-9.]+", "-", case.replace("!=", "-ne-")).strip("-")


def distributions(df) -> dict[str, dict[str, dict[str, float]]]:
    """Per method and error: runs, refused, median, p95, worst over the case's seeds."""
    rows = summary.summarize(df)
    out: dict[str, dict[str, dict[str, float]]] = {}
    for r in rows:
        out.setdefault(r["method"], {})[r["error"]] = {
            k: r[k] for k in ("runs", "refused", "median", "p95", "worst")}
    ok = df[df["status"] == "ok"]
    for m in out:
        col = f"{m}.single_azimuth_arcmin"
        if col in ok and np.isfinite(ok[col].to_numpy(float)).any():
            out[m]["single_azimuth_arcmin"] = {"median": float(np.nanmedian(ok[col]))}
    return out


def table(results: dict[str, dict], seeds: int) -> Table:
    tab = Table(title=f"paper §7 vs gradnav: {seeds} seeds per case, 150 s, "
                "median / 95th percentile / worst")
    for col in ("case", "method", "runs"):
        tab.add_column(col)
    for _, head, _ in ERRORS:
        tab.add_column(head, justify="right", no_wrap=True)
    tab.add_column("single epochs az (med)", justify="right")
    tab.add_column("the paper")
    for case, methods in results.items():
        for i, (m, errs) in enumerate(methods.items()):
            first = errs.get("vertical_arcsec", {})
            runs = f"{first.get('runs', 0)}" + (f" ({first['refused']} refused)"
                                                 if first.get("refused") else "")
            cells = []
            for key, _, fmt in ERRORS:
                e = errs.get(key)
                cells.append("-" if not e or not e["runs"] else " / ".join(
                    fmt.format(e[k]) for k in ("median", "p95", "worst")))
            single = errs.get("single_azimuth_arcmin", {}).get("median")
            tab.add_row(case if i == 0 else "", m, runs, *cells,
                        "" if single is None else f"{single / 60:.1f}°",
                        CASE_BY_NAME[case].paper if i == 0 else "")
    return tab


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--cases", default=",".join(c.name for c in CASES))
    ap.add_argument("--out", type=Path, default=Path("reports/paper-table"))
    ap.add_argument("--json", type=Path)
    ap.add_argument("--save", type=Path)
    a = ap.parse_args(argv)
    names = [n for n in a.cases.split(",") if n]
    unknown = [n for n in names if n not in CASE_BY_NAME]
    if unknown:
        ap.error(f"--cases: unknown {', '.join(unknown)} (known: "
                 f"{', '.join(CASE_BY_NAME)})")
    console = Console(width=200)
    results: dict[str, dict] = {}
    t0 = time.monotonic()
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[failed]} failed"), TimeRemainingColumn(),
                  console=console) as bar:
        for name in names:
            save = str((a.save / name).resolve()) if a.save else ""
            camp = grid.Campaign(SCENARIO, a.seeds, a.duration, (), name, save)
            task = bar.add_task(name, total=a.seeds, failed=0)

            def progress(done, failed, todo, skipped, task=task):
                bar.update(task, completed=skipped + done, failed=failed)

            out = a.out / store_name(name)
            counts = runner.run_campaign(camp, out, workers=a.workers, progress=progress)
            bar.update(task, completed=counts["total"])
            results[name] = distributions(store.read_rows(out))
    console.print(table(results, a.seeds))
    console.print(f"{sum(1 for _ in a.out.glob('*/runs/*.parquet'))} runs stored under "
                  f"{a.out}/ in {time.monotonic() - t0:.0f} s")
    if a.json:
        a.json.write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
