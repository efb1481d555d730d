"""Run the paper's §7 scenario for N seeds in every case of its table, through the world.

    .venv/bin/python benchmarks/paper_table.py --seeds 10 --jobs 2 [--save DIR] [--json F]

Simulates models/paper1993.xml (150 s) with the case's overrides, estimates with gradnav,
and prints median / worst error per case and method beside the paper's figure. With
``--save DIR`` the runs are kept so ``gradnav paper-table --runs DIR`` can re-read them.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
from pathlib import Path

from rich.console import Console
from rich.progress import Progress

from gradnav.commands.paper_table import CASE_BY_NAME, CASES, evaluate, table

SCENARIO = Path(__file__).resolve().parent.parent / "models" / "paper1993.xml"


def one(job):
    case_name, seed, duration, save = job
    from testbed.simulation import simulate

    case = CASE_BY_NAME[case_name]
    run = simulate(SCENARIO, duration=duration, seed=seed, overrides=case.overrides or None)
    if save:
        run.save(Path(save) / case_name / f"seed-{seed}")
    return case_name, seed, evaluate(case, run.t, run.specific_force, run.truth, run.nav)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--duration", type=float, default=150.0)
    ap.add_argument("--cases", default=",".join(c.name for c in CASES))
    ap.add_argument("--save", type=Path)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    names = [n for n in a.cases.split(",") if n]
    jobs = [(n, s, a.duration, str(a.save) if a.save else None) for n in names
            for s in range(a.seeds)]
    results = {n: [] for n in names}
    with Progress() as bar, mp.get_context("spawn").Pool(a.jobs) as pool:
        task = bar.add_task("simulate + estimate", total=len(jobs))
        for name, _, res in pool.imap_unordered(one, jobs):
            results[name].append(res)
            bar.advance(task)
    title = f"paper §7 vs gradnav ({a.seeds} seeds, {a.duration:g} s)"
    Console(width=220).print(table(results, title))
    if a.json:
        a.json.write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
