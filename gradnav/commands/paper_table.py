"""``gradnav paper-table``: the paper's §7 results table beside ours, from saved runs.

The cases are SPEC §4's rows. ``benchmarks/paper_table.py`` simulates them (it needs
the testbed) and can save the runs as ``DIR/<case>/seed-<n>/`` (``readings.npz``,
``truth.npz``, ``nav.toml``); this command re-reads such a directory and prints, per
case and method, the median and worst error over the seeds beside the paper's figure.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gradnav.exceptions import InputError


@dataclass(frozen=True)
class Case:
    """One row of the table: how the world is set up and what the navigator does."""

    name: str
    paper: str
    overrides: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)
    uncompensated: bool = False


U_MAX = 3e-10
CASES = (
    Case("U=0", "dw0 ~1e-10, rho ~1e-8 m, vertical ~1\", azimuth units of ' "
         "(single epochs: units of deg)"),
    Case("U!=0", "dw0, rho, vertical ~10x worse; azimuth 2-3x",
         {"anomaly_max": U_MAX, "anomaly_known": "yes"}, {"invariants_use_anomaly": False}),
    Case("U!=0+2 unknowns", "back to the U=0 accuracy",
         {"anomaly_max": U_MAX, "anomaly_known": "yes"},
         {"invariants_use_anomaly": False, "extra_unknowns": True}),
    Case("U hidden+2 unknowns", "(not in the paper: no map; SPEC: degrees of azimuth)",
         {"anomaly_max": U_MAX, "anomaly_known": "no"}, {"extra_unknowns": True}),
    Case("biases", "similar to U=0",
         {"error_model": "biases", "arm_error_m": [0.0, 0.0, 0.0], "bias_max": 1e-6}),
    Case("rho 1e-6 uncompensated", "vertical: arcminutes; azimuth: degrees to tens of deg",
         {"arm_error_m": [1e-6] * 3, "omega0_error_range": [0.0, 0.0]}, uncompensated=True),
    Case("rate 1e-8 uncompensated", "vertical: arcminutes; azimuth: degrees to tens of deg",
         {"arm_error_m": [0.0] * 3, "omega0_error_range": [1e-8, 1e-8]}, uncompensated=True),
)
CASE_BY_NAME = {c.name: c for c in CASES}


def evaluate(case: Case, t, specific_force, truth: dict, nav: dict) -> dict:
    """Run the navigator on one record; errors per method (plain floats).

    Returns
    -------
    dict
        ``{method: {"dw0", "coef", "vertical_arcsec", "azimuth_arcmin", ...}}`` with
        ``dw0`` and ``coef`` the largest absolute errors (s^-1; m or m/s^2).
    """
    from scipy.spatial.transform import Rotation

    from gradnav.estimation.navconfig import from_dict
    from gradnav.estimation.navigator import Navigator

    cfg = from_dict(nav, f"nav of case {case.name}")
    if case.config:
        cfg = cfg.replace(**case.config)
    fixed = None
    if case.uncompensated:
        # arcminutes of tilt error leave the fixed-point branch rule undecided (it needs
        # << 4'), so these rows get a user hint: the true start attitude turned by 5 deg
        fixed = np.zeros(Navigator(cfg).problem.n_unknowns)
        hint = Rotation.from_rotvec(np.radians([3.0, -4.0, 0.0])).as_matrix() @ truth["mat_je"][0]
        cfg = cfg.replace(hint_mat_je=hint)
    nav_obj = Navigator(cfg, fixed_theta=fixed)
    nav_obj.push_many(t, specific_force)
    try:
        res = nav_obj.result()
    except ValueError as exc:  # every method refused: failed rows
        nan = {"dw0": np.nan, "coef": np.nan, "vertical_arcsec": np.nan,
               "azimuth_arcmin": np.nan, "single_azimuth_arcmin": np.nan,
               "condition_number": np.nan, "refused": str(exc)}
        return {name: dict(nan) for name in nav_obj.methods}
    out = {name: {"dw0": np.nan, "coef": np.nan, "vertical_arcsec": np.nan,
                  "azimuth_arcmin": np.nan, "single_azimuth_arcmin": np.nan,
                  "condition_number": np.nan, "refused": why}
           for name, why in res.refused.items()}
    for name, e in res.errors(truth).items():
        out[name] = {
            "dw0": float(np.abs(e["delta_omega0"]).max()),
            "coef": e["coefficient_max_error"],
            "vertical_arcsec": float(e["vertical_arcsec"]),
            "azimuth_arcmin": float(abs(e["azimuth_arcmin"])),
            "single_azimuth_arcmin": float(e.get("single_epoch_azimuth_rms_arcmin", np.nan)),
            "condition_number": float(res.methods[name].match.condition_number),
        }
    return out


METRICS = (("dw0", "dw0 s^-1", "{:.1e}"), ("coef", "rho m | bias", "{:.1e}"),
           ("vertical_arcsec", "vertical \"", "{:.2f}"), ("azimuth_arcmin", "azimuth '", "{:.1f}"))


def table(results: dict[str, list[dict]], title: str = "paper §7 vs gradnav"):
    """A rich Table: per case and method, median / worst of each metric over seeds."""
    from rich.table import Table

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
    from gradnav.record import RunRecord

    rec = RunRecord.from_dir(d)
    return rec.t, rec.specific_force, rec.truth, rec.nav


def run(args: argparse.Namespace) -> int:
    """Run ``gradnav paper-table``."""
    from rich.console import Console

    if not args.runs.is_dir():
        raise InputError(f"--runs {args.runs}: no such directory")
    results: dict[str, list[dict]] = {}
    for case in CASES:
        cdir = args.runs / case.name
        seeds = sorted(cdir.glob("seed-*")) if cdir.is_dir() else []
        results[case.name] = [evaluate(case, *load_run(d)) for d in seeds]
    if not any(results.values()):
        raise InputError(f"--runs {args.runs}: no runs found (expected <case>/seed-<n>/)")
    Console(width=220).print(table(results))
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1) + "\n")
    return 0
