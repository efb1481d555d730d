"""A campaign's summary: per grid point and method, median, 95th percentile and worst.

:func:`summarize` reduces the stored rows (:func:`testbed.campaign.store.read_rows`);
:func:`format_summary` prints them; :func:`write_plots` draws the histograms and the
errors against each varied parameter. :func:`coverage` says how honest each method's
sigma is (:func:`format_coverage` prints it):

- the share of runs whose vertical and azimuth errors lie within 1, 2 and 3 sigma.
  Where sigma is honest the azimuth's (one Gaussian) are 68.3, 95.4 and 99.73 %; the
  vertical's sigma is the RMS of a 2-D tilt (``sqrt(var_E + var_N)``), so its shares
  lie between the 1-D ones and the isotropic 2-D ones (``1 - exp(-k^2)``: 63.2, 98.2,
  99.99 %), whatever the covariance's shape;
- a chi-square test of the NEES (normalized estimation error squared, Bar-Shalom):
  each run's error rotation ``e`` (ENU) weighed by the method's covariance ``P``,
  ``e' P^-1 e``, is chi-square with 3 degrees of freedom where ``P`` is honest, so the
  sum over N independent runs is chi-square with 3N; the mean is accepted when it lies
  in the two-sided 95 % region ``[chi2_0.025(3N), chi2_0.975(3N)] / N``. The tilt alone
  (2 degrees per run) and the azimuth alone (1) are tested the same way. A mean above
  the region is an optimistic sigma (hazardously misleading answers), below it a
  pessimistic one.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from rich.table import Table
from scipy.stats import chi2

from gradnav.estimation.methods import METHODS
from testbed.campaign.store import (
    ERROR_COLUMNS,
    NEES_COLUMNS,
)
from testbed.hil import report


def _points(df, ok):
    """The grid points of a campaign's rows: (the varied values, the ok rows there)."""
    names = [f"vary.{n}" for n in varied_names(df)]
    groups = ok.groupby(names, sort=True, dropna=False) if names else [((), ok)]
    for key, g in groups:
        yield dict(zip([n[len("vary."):] for n in names],
                       key if isinstance(key, tuple) else (key,), strict=True)), g


def methods_of(df) -> list[str]:
    """The methods with errors in ``df``, best-ranked first (the online navigator last)."""
    names = {c.split(".")[0] for c in df.columns if c.endswith(".vertical_arcsec")}

    def rank(name: str) -> int:
        return METHODS.get(name).rank if name in METHODS else -1000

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
    out = []
    for point, g in _points(df, ok):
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


#: Shares of runs within 1, 2, 3 sigma where sigma is honest: one Gaussian (the
#: azimuth), and the bounds for the RMS sigma of a 2-D tilt (module docstring).
GAUSSIAN_SHARES = (0.682689, 0.954500, 0.997300)
TILT_SHARES = ((0.632121, 0.682689), (0.954500, 0.981684), (0.997300, 0.999877))
#: The NEES test's two-sided acceptance probability.
NEES_CONFIDENCE = 0.95


def nees_region(dof: int, runs: int, confidence: float = NEES_CONFIDENCE
                ) -> tuple[float, float]:
    """The acceptance region of the mean NEES of ``runs`` runs of ``dof`` degrees each."""
    a = (1.0 - confidence) / 2.0
    lo, hi = chi2.ppf([a, 1.0 - a], dof * runs)
    return float(lo / runs), float(hi / runs)


def coverage(df) -> list[dict[str, Any]]:
    """How honest each method's sigma is, per grid point (module docstring).

    Returns
    -------
    list of dict
        One per (grid point, method): ``point``, ``method``, ``runs`` (with an error and
        a sigma), ``refused``, ``vertical_within`` and ``azimuth_within`` (shares of
        those runs within 1, 2, 3 sigma), and per NEES column (``nees``,
        ``nees_vertical``, ``nees_azimuth``) a dict with ``runs``, ``dof`` (of one
        run), ``mean``, ``region`` (the acceptance region of the mean) and ``ok``.
    """
    ok = df[df["status"] == "ok"]
    out = []
    for point, g in _points(df, ok):
        for m in methods_of(ok):
            err = {e: g.get(f"{m}.{e}") for e in ("vertical_arcsec", "azimuth_arcmin")}
            sig = {e: g.get(f"{m}.sigma.{e}") for e in err}
            if any(v is None for v in (*err.values(), *sig.values())):
                continue
            d: dict[str, Any] = {"point": point, "method": m}
            refused = g.get(f"{m}.refused")
            d["refused"] = int(refused.notna().sum()) if refused is not None else 0
            e_v, s_v = (np.abs(err["vertical_arcsec"].to_numpy(float)),
                        sig["vertical_arcsec"].to_numpy(float))
            e_a, s_a = (np.abs(err["azimuth_arcmin"].to_numpy(float)),
                        sig["azimuth_arcmin"].to_numpy(float))
            fin = np.isfinite(e_v) & np.isfinite(e_a) & np.isfinite(s_v) & np.isfinite(s_a)
            d["runs"] = int(fin.sum())
            d["vertical_within"] = [float(np.mean(e_v[fin] <= k * s_v[fin])) if fin.any()
                                    else float("nan") for k in (1, 2, 3)]
            d["azimuth_within"] = [float(np.mean(e_a[fin] <= k * s_a[fin])) if fin.any()
                                   else float("nan") for k in (1, 2, 3)]
            for col, dof in zip(NEES_COLUMNS, (3, 2, 1), strict=True):
                v = g.get(f"{m}.{col}")
                if v is None:
                    continue
                v = v.to_numpy(float)
                v = v[~np.isnan(v)]
                if not len(v):
                    continue
                lo, hi = nees_region(dof, len(v))
                mean = float(np.mean(v))
                d[col] = {"runs": len(v), "dof": dof, "mean": mean, "region": [lo, hi],
                          "ok": bool(lo <= mean <= hi)}
            out.append(d)
    return out


def format_coverage(rows: Iterable[dict[str, Any]], console, title: str) -> None:
    """Print :func:`coverage`: shares within 1/2/3 sigma and the NEES test per method."""
    rows = list(rows)
    point_names = list(rows[0]["point"]) if rows else []
    tab = Table(title=title)
    for name in point_names:
        tab.add_column(name, justify="right")
    for head in ("method", "runs", "vertical ≤ 1/2/3σ %", "azimuth ≤ 1/2/3σ %",
                 "NEES mean (3 dof/run)", "95 % region", "tilt NEES (2)", "azimuth NEES (1)"):
        tab.add_column(head, justify="right")

    def pct(x: list[float]) -> str:
        return " / ".join("-" if not np.isfinite(v) else f"{100 * v:.3g}" for v in x)

    def nees(d: dict | None, region: bool = False) -> str:
        if d is None:
            return "-"
        mark = "" if d["ok"] else (" high" if d["mean"] > d["region"][1] else " low")
        if region:
            return f"{d['region'][0]:.3g}–{d['region'][1]:.3g}"
        return f"{d['mean']:.3g}{mark}"

    for r in rows:
        line = [f"{v:.3g}" if isinstance(v, float) else str(v) for v in r["point"].values()]
        runs = f"{r['runs']}" + (f" ({r['refused']} refused)" if r["refused"] else "")
        line += [r["method"], runs, pct(r["vertical_within"]), pct(r["azimuth_within"]),
                 nees(r.get("nees")), nees(r.get("nees"), True), nees(r.get("nees_vertical")),
                 nees(r.get("nees_azimuth"))]
        tab.add_row(*line)
    console.print(tab)
    console.print("honest σ: azimuth 68.3 / 95.4 / 99.73 % within 1/2/3σ; vertical between "
                  "63.2–68.3 / 95.4–98.2 / 99.73–99.99 % (a 2-D tilt's RMS σ); NEES mean in "
                  f"its two-sided {100 * NEES_CONFIDENCE:.0f} % χ² region (3N degrees of "
                  "freedom for N runs; tilt 2N, azimuth N)", markup=False)
