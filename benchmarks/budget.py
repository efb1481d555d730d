"""The newtonmeter error budget: each error source swept over decades on the §7 scenario.

    .venv/bin/python benchmarks/budget.py [--seeds 10] [--workers 2] [--out reports/budget]
        [--sources noise,biases,...] [--json FILE]

For each source, a Dask campaign (:mod:`testbed.campaign`) of ``--seeds`` runs per dose of
models/paper1993.xml (150 s) with that one scenario parameter changed, every other error at
its §7 value (noise 1e-10 m/s², arms told 1 mm long, Δω0 of 5e-8..5e-7 s⁻¹). The readings go
to the default navigator as in ``make paper-table`` (the bus is bit-exact). For each source
and method it finds the tolerance, the dose at which the median azimuth error reaches 1′
and the median vertical error 1″ (log-log interpolation between the doses that bracket it),
prints the table and writes ``OUT/budget.png`` (median error against dose, log-log).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from testbed.campaign import grid, runner, store, summary
from testbed.hil import report

SCENARIO = Path(__file__).resolve().parent.parent / "models" / "paper1993.xml"
TOLERANCE = {"vertical_arcsec": 1.0, "azimuth_arcmin": 1.0}


@dataclass(frozen=True)
class Source:
    """One error source: the scenario parameter swept, its doses and what it means."""

    name: str
    parameter: str
    doses: tuple[float, ...]
    unit: str
    meaning: str
    fixed: tuple[str, ...] = ()  # other --vary entries with one value (e.g. U told or not)


def decades(lo: float, hi: float) -> tuple[float, ...]:
    """One dose per decade from lo to hi."""
    n = round(math.log10(hi / lo)) + 1
    return tuple(float(v) for v in np.logspace(math.log10(lo), math.log10(hi), n))


SOURCES = (
    Source("noise", "noise_std", decades(1e-11, 1e-8), "m/s²", "white noise, each component"),
    # a bias difference over 1 m is a tensor error of bias/1 m: 1e-8 m/s^2 is 10 E already,
    # four times the horizontal eigenvalue gap, so the sweep starts far lower
    Source("biases", "bias_max", decades(1e-12, 1e-8), "m/s²",
           "constant biases, uniform in ±dose (not estimated by the arm model)"),
    Source("arm errors", "arm_error_m", decades(1e-5, 1e-1), "m",
           "ρ* − ρ, each arm (estimated)"),
    # both turn the common g (9.8 m/s^2) into a difference error: 1e-10 is ~1 E already
    # (every method refused there in a first run), so the sweep starts far lower
    Source("scale factors", "scale_factor_std", decades(1e-14, 1e-10), "",
           "per-axis scale errors, σ"),
    Source("misalignment", "misalignment_std_rad", decades(1e-14, 1e-10), "rad",
           "per-newtonmeter small rotations, σ"),
    Source("quantization", "quantization", decades(1e-11, 1e-8), "m/s²", "reading LSB"),
    # drift from the first sample (issue 19): each newtonmeter's axes their own, so the
    # bias differences wander; the navigator models none of it
    Source("bias instability", "bias_instability", decades(1e-13, 1e-10), "m/s²",
           "flicker B, each axis (Allan deviation floor 0.664 B)"),
    Source("bias random walk", "bias_random_walk", decades(1e-14, 1e-11), "m/s²/√s",
           "K, each axis (Allan deviation K √(τ/3))"),
    Source("U told", "anomaly_max", decades(1e-12, 1e-9), "s⁻²",
           "anomaly U, entries uniform in ±dose, in nav.toml", ("anomaly_known=yes",)),
    Source("U not told", "anomaly_max", decades(1e-12, 1e-9), "s⁻²",
           "anomaly U, entries uniform in ±dose, unknown", ("anomaly_known=no",)),
    Source("deflection", "deflection_arcsec", decades(0.1, 100.0), "″",
           "deflection of the vertical, both components"),
    Source("initial-rate error", "omega0_error_range", decades(1e-9, 1e-5), "s⁻¹",
           "|Δω0| of each component (estimated)"),
    Source("sample step", "sample_step", (0.005, 0.01, 0.02, 0.04), "s", "h"),
)
BY_NAME = {s.name: s for s in SOURCES}


def tolerance(doses: np.ndarray, medians: np.ndarray, limit: float) -> tuple[float, str]:
    """The dose at which the median error crosses ``limit``, and how it was found.

    Log-log interpolation between the last dose below the limit and the first above it
    (the dose itself when that median is infinite: most runs refused); ``(nan, "> max")``
    when no dose reaches it, ``(nan, "< min")`` when all do.
    """
    above = np.flatnonzero(medians >= limit)
    if not len(above):
        return float("nan"), f"> {doses[-1]:.3g}"
    k = int(above[0])
    if k == 0:
        return float("nan"), f"< {doses[0]:.3g}"
    if not np.isfinite(medians[k]):
        return float(doses[k]), f"≤ {doses[k]:.2g} (refused)"
    x0, x1 = np.log10(doses[k - 1]), np.log10(doses[k])
    y0, y1 = np.log10(medians[k - 1]), np.log10(medians[k])
    x = x0 + (np.log10(limit) - y0) * (x1 - x0) / (y1 - y0)
    return float(10 ** x), f"{10 ** x:.2g}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--sources", default=",".join(s.name for s in SOURCES))
    ap.add_argument("--out", type=Path, default=Path("reports/budget"))
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    names = [n.strip() for n in a.sources.split(",") if n.strip()]
    unknown = [n for n in names if n not in BY_NAME]
    if unknown:
        ap.error(f"--sources: unknown {', '.join(unknown)} (known: {', '.join(BY_NAME)})")
    console = Console(width=200)
    t0 = time.monotonic()
    results: dict[str, dict] = {}
    curves: dict[str, dict] = {}
    for name in names:
        src = BY_NAME[name]
        varies = (grid.parse_vary(f"{src.parameter}=" + ",".join(map(repr, src.doses))),
                  *(grid.parse_vary(f) for f in src.fixed))
        out = a.out / name.replace(" ", "-")
        camp = grid.Campaign(SCENARIO, a.seeds, None, varies, "U=0")
        grid.check_varies(varies, SCENARIO)
        counts = runner.run_campaign(camp, out, workers=a.workers)
        console.print(f"{name}: {counts['done']} runs now, {counts['skipped']} stored "
                      f"({time.monotonic() - t0:.0f} s so far)")
        df = store.read_rows(out)
        # every run counts: one that failed as a whole has no method's estimate (inf)
        dose = df[f"vary.{src.parameter}"].to_numpy(float)
        levels = np.array(sorted(set(dose)))
        res: dict = {"parameter": src.parameter, "unit": src.unit, "meaning": src.meaning,
                     "doses": levels.tolist(), "methods": {}}
        for m in summary.methods_of(df):
            per = {}
            for key, limit in TOLERANCE.items():
                # a refusal is no estimate at all: it counts as an infinite error
                v = np.nan_to_num(df[f"{m}.{key}"].to_numpy(float), nan=np.inf)
                med = np.array([np.median(v[dose == lv]) for lv in levels])
                tol, text = tolerance(levels, med, limit)
                per[key] = {"medians": med.tolist(), "tolerance": tol, "text": text}
            res["methods"][m] = per
            curves.setdefault(m, {})[name] = (levels, per)
        res["failed"] = int((df["status"] != "ok").sum())
        results[name] = res
    tab = Table(title=f"Error budget on the §7 scenario: the dose at which the median error "
                f"reaches 1″ of vertical / 1′ of azimuth ({a.seeds} seeds per dose)")
    tab.add_column("source")
    tab.add_column("meaning")
    methods = sorted({m for r in results.values() for m in r["methods"]})
    for m in methods:
        tab.add_column(f"{m} vertical 1″", justify="right")
        tab.add_column(f"{m} azimuth 1′", justify="right")
    for name, r in results.items():
        cells = []
        for m in methods:
            per = r["methods"].get(m)
            cells += (["-", "-"] if per is None else
                      [per[k]["text"] + f" {r['unit']}" for k in TOLERANCE])
        tab.add_row(name, r["meaning"], *cells)
    console.print(tab)
    a.out.mkdir(parents=True, exist_ok=True)
    png = report.budget(a.out / "budget.png", curves=curves, units={
        n: r["unit"] for n, r in results.items()}, tolerance=TOLERANCE,
        title=f"Median error against dose, §7 scenario, {a.seeds} seeds per dose")
    console.print(f"plot: {png}; {time.monotonic() - t0:.0f} s in all")
    if a.json:
        a.json.write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
