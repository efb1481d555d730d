"""A campaign's summary: per grid point and method, median, 95th percentile and worst.

:func:`summarize` reduces the stored rows (:func:`testbed.campaign.store.read_rows`);
:func:`format_summary` prints them; :func:`write_plots` draws the histograms and the
errors against each varied parameter.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from rich.table import Table

from gradnav.estimation.methods import METHODS
from testbed.campaign.store import (
    ERROR_COLUMNS,
)
from testbed.hil import report


def methods_of(df) -> list[str]:
    """The methods with errors in ``df``, best-ranked first."""
    names = {c.split(".")[0] for c in df.columns if c.endswith(".vertical_arcsec")}

    def rank(name: str) -> int:
        return METHODS.get(name).rank if name in METHODS else -1

    return sorted(names, key=lambda n: (-rank(n), n))


def summarize(df) -> list[dict[str, Any]]:
    """Median, 95th percentile and worst of every error of every method, per grid point.

    Returns
    -------
    list of dict
        One per (grid point, method, error) with ``point`` (the varied values),
        ``method``, ``error``, ``runs``, ``refused``, ``median``, ``p95``, ``worst``
        and, where the method reports a σ for it, ``z_median`` and ``z_p95`` (|error| / σ:
        about 0.67 and 1.96 when σ is honest).
    """
    ok = df[df["status"] == "ok"]
    names = [f"vary.{n}" for n in varied_names(df)]
    groups = ok.groupby(names, sort=True, dropna=False) if names else [((), ok)]
    out = []
    for key, g in groups:
        point = dict(zip([n[len("vary."):] for n in names],
                         key if isinstance(key, tuple) else (key,), strict=True))
        for m in methods_of(ok):
            for e in ERROR_COLUMNS:
                col = f"{m}.{e}"
                if col not in g:
                    continue
                v = g[col].to_numpy(dtype=float)
                fin = v[np.isfinite(v)]
                d = {"point": point, "method": m, "error": e, "runs": len(fin),
                     "refused": int(len(v) - len(fin)),
                     "median": float(np.median(fin)) if len(fin) else float("nan"),
                     "p95": float(np.percentile(fin, 95)) if len(fin) else float("nan"),
                     "worst": float(fin.max()) if len(fin) else float("nan")}
                sig = f"{m}.sigma.{e}"
                if sig in g:
                    z = (g[col] / g[sig]).to_numpy(dtype=float)
                    z = z[np.isfinite(z)]
                    if len(z):
                        d["z_median"] = float(np.median(z))
                        d["z_p95"] = float(np.percentile(z, 95))
                out.append(d)
    return out


def varied_names(df) -> list[str]:
    """The ``vary.*`` columns, without the prefix."""
    return [c[len("vary."):] for c in df.columns if c.startswith("vary.")]


def write_plots(df, out: Path, spec: dict[str, Any]) -> list[Path]:
    """Histograms of each method's errors, and errors against each varied parameter."""
    ok = df[df["status"] == "ok"]
    paths = []
    methods = sorted({c.split(".")[0] for c in ok.columns if c.endswith(".vertical_arcsec")})
    if not len(ok) or not methods:
        return paths
    paths.append(report.campaign_histograms(
        out / "histograms.png",
        errors={m: {e: ok[f"{m}.{e}"].to_numpy(float) for e in ("vertical_arcsec",
                                                                  "azimuth_arcmin")}
                for m in methods},
        title=f"{Path(spec['scenario']).name}: error distributions over {len(ok)} runs"))
    logs = {v["name"]: v["log"] for v in spec.get("vary", [])}
    for name in varied_names(ok):
        x = ok[f"vary.{name}"]
        if x.dtype == object:  # words: one position per word
            continue
        paths.append(report.error_vs_parameter(
            out / f"vs_{name}.png", x=x.to_numpy(float), parameter=name,
            errors={m: {e: ok[f"{m}.{e}"].to_numpy(float) for e in ("vertical_arcsec",
                                                                      "azimuth_arcmin")}
                    for m in methods},
            log=logs.get(name, False),
            title=f"{Path(spec['scenario']).name}: median error against {name}"))
    return paths


def format_summary(rows: Iterable[dict[str, Any]], console, title: str) -> None:
    """Print the summary: a line per grid point and method, ``median / p95 / worst``."""
    rows = list(rows)
    heads = {"vertical_arcsec": "vertical ″", "azimuth_arcmin": "azimuth ′",
             "delta_omega0": "Δω0 s⁻¹", "coefficients": "coefficients"}
    point_names = list(rows[0]["point"]) if rows else []
    tab = Table(title=title)
    for name in point_names:
        tab.add_column(name, justify="right")
    tab.add_column("method")
    tab.add_column("runs", justify="right")
    for e in ERROR_COLUMNS:
        tab.add_column(f"{heads[e]} med / p95 / worst", justify="right")
    tab.add_column("|error|/σ med, p95", justify="right")
    cells: dict[tuple, dict[str, dict]] = {}
    for r in rows:
        cells.setdefault((tuple(r["point"].values()), r["method"]), {})[r["error"]] = r
    for (point, method), by_err in cells.items():
        first = next(iter(by_err.values()))
        runs = f"{first['runs']}" + (f" ({first['refused']} refused)" if first["refused"] else "")
        line = [f"{v:.3g}" if isinstance(v, float) else str(v) for v in point]
        line += [method, runs]
        for e in ERROR_COLUMNS:
            r = by_err.get(e)
            line.append("-" if r is None or not r["runs"] else
                        f"{r['median']:.2g} / {r['p95']:.2g} / {r['worst']:.2g}")
        zs = [f"{r['z_median']:.2f}, {r['z_p95']:.2f}" for r in by_err.values()
              if "z_median" in r and r["error"] in ("vertical_arcsec", "azimuth_arcmin")]
        line.append("; ".join(zs) or "no σ")
        tab.add_row(*line)
    console.print(tab)
