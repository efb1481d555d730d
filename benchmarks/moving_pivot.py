"""Fixed against moving pivot, and the at-rest levelling: median and worst over seeds.

    .venv/bin/python benchmarks/moving_pivot.py --seeds 10 --jobs 2 [--json F]

Simulates each scenario (its own duration and errors) for seeds 0..N-1 and estimates
with the default methods plus ``smoothed_rest``; prints per scenario and method the
median and worst vertical (arcsec) and azimuth (arcmin) errors, the refusals, and the
ratio of the heaving carriage's medians to the fixed pivot's (issue 10's acceptance:
within 1.5x).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ("paper1993", "paper1993_heave", "pendulum", "vehicle")
REST = "smoothed_rest"


def one(job: tuple[str, int]) -> tuple[str, int, dict]:
    """Errors per method of one scenario and seed (NaN and the reason where refused)."""
    name, seed = job
    # start-up: imported when the command runs, not when the parser is built
    from gradnav.estimation.methods import default_methods
    from gradnav.estimation.navconfig import from_dict
    from gradnav.estimation.navigator import Navigator
    from testbed.world.simulation import simulate

    run = simulate(ROOT / "models" / f"{name}.xml", seed=seed)
    nav = Navigator(from_dict(run.nav, name), [*default_methods(), REST])
    nav.push_many(run.t, run.specific_force)
    try:
        res = nav.result()
    except ValueError as exc:  # every method refused
        return name, seed, {"refused_all": str(exc)}
    out: dict = {m: {"refused": why} for m, why in res.refused.items()}
    for m, e in res.errors(run.truth).items():
        out[m] = {"vertical_arcsec": float(e["vertical_arcsec"]),
                  "azimuth_arcmin": float(abs(e["azimuth_arcmin"]))}
    return name, seed, out


def summary(results: dict[str, list[dict]]) -> dict:
    """{scenario: {method: {metric: (median, worst), "refused": k, "why": str}}}."""
    out: dict = {}
    for name, runs in results.items():
        methods = sorted({m for r in runs for m in r if m != "refused_all"})
        out[name] = {}
        for m in methods:
            ok = [r[m] for r in runs if m in r and "refused" not in r[m]]
            why = [r[m]["refused"] for r in runs if m in r and "refused" in r[m]]
            row: dict = {"n": len(ok), "refused": len(why), "why": why[0] if why else ""}
            for key in ("vertical_arcsec", "azimuth_arcmin"):
                v = np.array([e[key] for e in ok])
                row[key] = (float(np.median(v)), float(v.max())) if len(v) else (np.nan,) * 2
            out[name][m] = row
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    names = args.scenarios.split(",")
    jobs = [(n, s) for n in names for s in range(args.seeds)]
    results: dict[str, list[dict]] = {n: [] for n in names}
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        for name, _, res in pool.imap_unordered(one, jobs):
            results[name].append(res)
    table = summary(results)
    print(f"| scenario | method | vertical ″ median / worst | azimuth ′ median / worst | "
          f"refused (of {args.seeds}) |")
    print("|---|---|---|---|---|")
    for name, rows in table.items():
        for m, row in rows.items():
            v, a = row["vertical_arcsec"], row["azimuth_arcmin"]
            print(f"| {name} | {m} | {v[0]:.3g} / {v[1]:.3g} | {a[0]:.3g} / {a[1]:.3g} | "
                  f"{row['refused']} |")
    if {"paper1993", "paper1993_heave"} <= set(table):
        print("\nheave / fixed medians:")
        for m, row in table["paper1993_heave"].items():
            fixed = table["paper1993"].get(m)
            if fixed and row["n"] and fixed["n"]:
                vert = row["vertical_arcsec"][0] / fixed["vertical_arcsec"][0]
                azim = row["azimuth_arcmin"][0] / fixed["azimuth_arcmin"][0]
                print(f"  {m}: vertical {vert:.3f}x, azimuth {azim:.3f}x")
    for name, runs in results.items():
        every = [r["refused_all"] for r in runs if "refused_all" in r]
        if every:
            print(f"{name}: every method refused {len(every)}x, e.g.: {every[0]}")
    for name, rows in table.items():
        for m, row in rows.items():
            if row["why"]:
                print(f"{name} {m} refused {row['refused']}x, e.g.: {row['why']}")
    if args.json:
        args.json.write_text(json.dumps({"summary": table, "runs": results}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
