"""How honest the sigma is: coverage and the NEES test on every scenario and paper case.

    .venv/bin/python benchmarks/coverage.py --seeds 100 [--workers 2] [--out DIR]
        [--scenarios paper1993,hull_waves] [--cases U=0,biases] [--duration S] [--json FILE]

Each scenario of ``models/`` is a campaign (:mod:`testbed.campaign.runner`: the world,
its frames through the in-process bus, the batch navigator, and the online navigator on
the same readings) of ``--seeds`` runs with ``nav.toml`` exactly as the scenario writes
it, stored in ``DIR/<scenario>/``; each case of the paper's table
(:data:`gradnav.estimation.papertable.CASES`) is one too, in ``DIR/case-<case>/``
(resumable: run it again and only the missing runs are done; ``make paper-table``'s
stores are other folders). Prints per scenario or case and method the share of runs
within 1, 2 and 3 sigma and the NEES chi-square test
(:func:`testbed.campaign.summary.coverage`); ``--json`` writes the same numbers.
"""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from gradnav.estimation.papertable import CASE_BY_NAME, CASES
from testbed.campaign import grid, runner, store, summary

MODELS = Path(__file__).resolve().parent.parent / "models"
PAPER = MODELS / "paper1993.xml"
#: Scenarios that are not flown as they are (an instrument's calibration run).
NOT_FLOWN = ("calibration_tumble",)


def store_name(case: str) -> str:
    """A folder name for a case (as benchmarks/paper_table.py's)."""
    return "case-" + re.sub(r"[^A-Za-z0-9.]+", "-", case.replace("!=", "-ne-")).strip("-")


def table(results: dict[str, list[dict]], seeds: int) -> Table:
    tab = Table(title=f"how honest σ is: {seeds} seeds each, nav.toml as written; shares of "
                "runs within 1 / 2 / 3σ, NEES mean (3 dof a run) and its 95 % χ² region")
    for col in ("scenario / case", "method", "runs", "vertical %", "azimuth %", "NEES",
                "region", "verdict"):
        tab.add_column(col)
    for name, rows in results.items():
        for i, r in enumerate(rows):
            nees = r.get("nees")
            verdict = "-" if nees is None else ("ok" if nees["ok"] else (
                "optimistic" if nees["mean"] > nees["region"][1] else "pessimistic"))
            runs = f"{r['runs']}" + (f" ({r['refused']} refused)" if r["refused"] else "")
            tab.add_row(name if i == 0 else "", r["method"], runs,
                        " / ".join(f"{100 * v:.3g}" for v in r["vertical_within"]),
                        " / ".join(f"{100 * v:.3g}" for v in r["azimuth_within"]),
                        "-" if nees is None else f"{nees['mean']:.3g}",
                        "-" if nees is None else
                        f"{nees['region'][0]:.3g}–{nees['region'][1]:.3g}", verdict)
    return tab


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--duration", type=float, default=None,
                    help="s of every run (default each scenario's own)")
    flown = sorted(p.stem for p in MODELS.glob("*.xml") if p.stem not in NOT_FLOWN)
    ap.add_argument("--scenarios", default=",".join(flown))
    ap.add_argument("--cases", default=",".join(c.name for c in CASES))
    ap.add_argument("--out", type=Path, default=Path("reports/coverage"))
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    scenarios = [n for n in a.scenarios.split(",") if n]
    cases = [n for n in a.cases.split(",") if n]
    bad = [n for n in scenarios if not (MODELS / f"{n}.xml").is_file()]
    bad += [n for n in cases if n not in CASE_BY_NAME]
    if bad:
        ap.error(f"unknown scenario or case: {', '.join(bad)}")
    console = Console(width=200)
    results: dict[str, list[dict]] = {}
    t0 = time.monotonic()
    jobs = [(n, grid.Campaign(MODELS / f"{n}.xml", a.seeds, a.duration), a.out / n)
            for n in scenarios]
    jobs += [(f"paper case {c}", grid.Campaign(PAPER, a.seeds, a.duration, (), c),
              a.out / store_name(c)) for c in cases]
    for name, camp, out in jobs:
        def progress(done, failed, todo, skipped, name=name):
            if done % 10 == 0 or done == todo:
                console.print(f"{name}: {skipped + done} of {skipped + todo} "
                              f"({failed} failed), {time.monotonic() - t0:.0f} s")

        runner.run_campaign(camp, out, workers=a.workers, progress=progress)
        df = store.read_rows(out)
        results[name] = summary.coverage(df)
        for reason, count in df.loc[df["status"] != "ok", "error"].value_counts().items():
            console.print(f"{name}: failed ×{count}: {reason}", markup=False)
    console.print(table(results, a.seeds))
    console.print(f"in {time.monotonic() - t0:.0f} s; honest: azimuth 68.3 / 95.4 / 99.73 %, "
                  "vertical between 63.2–68.3 / 95.4–98.2 / 99.73–99.99 %")
    if a.json:
        a.json.write_text(json.dumps(results, indent=1, default=_plain) + "\n")
    return 0


def _plain(v):
    return v.item() if isinstance(v, np.generic) else str(v)


if __name__ == "__main__":
    raise SystemExit(main())
