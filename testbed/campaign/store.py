"""A campaign's store: ``campaign.json`` and one Parquet row per finished run.

Every row is written atomically (a temporary name, then a rename), so the folder holds
only whole rows and a resumed campaign knows exactly which runs finished
(:func:`finished`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from gradnav.record import atomic_file, make_output_dir, write_json
from testbed.campaign.grid import Campaign, CampaignError

#: Columns of every row, whatever the methods.
BASE_COLUMNS = (
    "run_id", "point", "seed", "scenario", "scenario_sha256", "duration_s", "status",
    "error", "primary", "n_samples", "wall_time_s", "gradnav_version", "mujoco_version",
    "python_version", "host", "worker_pid",
)


#: Per-method error columns (``<method>.<name>``); each is an absolute error.
ERROR_COLUMNS = ("vertical_arcsec", "azimuth_arcmin", "delta_omega0", "coefficients")


#: Health columns (``health.<name>``) copied from the navigator's receiver.
HEALTH_COLUMNS = ("received", "used", "rejected_total", "crc_failures", "missing_samples",
                  "samples", "used_samples", "lost_samples", "gap_count")


#: The estimate JSON's sigma names -> the error columns they are the sigma of.
SIGMA_KEYS = {"rho_m": "coefficients", "bias": "coefficients", "coefficients": "coefficients"}

#: Per-method NEES columns (``<method>.<name>``: :func:`gradnav.estimation.sigma.attitude_nees`).
NEES_COLUMNS = ("nees", "nees_vertical", "nees_azimuth")

#: Sigma entries that are not the sigma of one quantity (no ``<method>.sigma.*`` column).
NOT_SIGMA = ("attitude_cov_enu", "anomaly", "anomaly_sigma", "budget_scale_needed")


SPEC_FILE = "campaign.json"


RUNS_DIR = "runs"


def open_store(campaign: Campaign, out: Path) -> Path:
    """Create ``out`` for ``campaign``, or check that it holds the same campaign.

    Raises
    ------
    CampaignError
        If ``out`` holds another campaign (the differing field is named) or is a file.
    """
    spec = campaign.spec()
    f = out / SPEC_FILE
    if out.exists() and not out.is_dir():
        raise CampaignError(f"--out {out}: exists and is not a directory")
    if f.is_file():
        try:
            old = json.loads(f.read_text())
        except ValueError as exc:
            raise CampaignError(f"{f}: not valid JSON ({exc})") from None
        for key in spec:
            if old.get(key) != spec[key]:
                raise CampaignError(
                    f"{f}: {key} is {old.get(key)!r} there but {spec[key]!r} now: this "
                    "folder holds another campaign (use another --out)")
    else:
        make_output_dir(out / RUNS_DIR)
        write_json(f, spec)
    (out / RUNS_DIR).mkdir(exist_ok=True)
    return out


def finished(out: Path) -> set[str]:
    """Run ids with a stored row (complete files only: writes are atomic)."""
    return {p.stem for p in (out / RUNS_DIR).glob("p*-s*.parquet")}


def live_row(live: dict[str, Any]) -> dict[str, Any]:
    """The live score's columns (``live.*``) of a run with a device under test.

    The verdict, the HMI count and the worst error in sigmas, the share of the streamed
    time per status (``live.share.<status>``), the first attitude and the times to 10'
    and 1', the recovery after the outages (the slowest of them, from the data's return)
    and the last answer's errors and sigmas.
    """
    row: dict[str, Any] = {"live.verdict": live.get("verdict", ""),
                           "live.hmi": int(live.get("hmi", 0)),
                           "live.worst_sigma_ratio": float(live.get("worst_sigma_ratio",
                                                                    float("nan")))}
    for status, share in (live.get("status_share") or {}).items():
        row[f"live.share.{status}"] = float(share)
    for key in ("first_attitude_s", "time_to_10_arcmin_s", "time_to_1_arcmin_s"):
        v = live.get(key)
        row[f"live.{key}"] = float("nan") if v is None else float(v)
    outages = [o for o in (live.get("recovery") or {}).get("outages") or []
               if not o.get("open")]  # one lasting to the end has no recovery
    row["live.outages"] = len(outages)
    for key in ("first_attitude_s", "to_10_arcmin_s", "to_1_arcmin_s"):
        vals = [o.get(key) for o in outages]
        # never recovered (None) is infinitely slow
        row[f"live.recovery.{key}"] = (max(float("inf") if v is None else float(v)
                                           for v in vals) if vals else float("nan"))
    for key, v in (live.get("last") or {}).items():
        row[f"live.last.{key}"] = float(v)
    return row


def row_of(estimate: dict[str, Any]) -> dict[str, Any]:
    """The result columns of a run from its estimate JSON (``gradnav estimate --json``).

    Errors are absolute values: the largest component for vectors and coefficients.
    """
    row: dict[str, Any] = {"primary": estimate["method"], "n_samples": estimate["n_samples"]}
    for name, err in estimate.get("errors", {}).items():
        coef = err.get("rho_m", err.get("bias", err.get("coefficients")))
        row[f"{name}.vertical_arcsec"] = float(abs(err["vertical_arcsec"]))
        row[f"{name}.azimuth_arcmin"] = float(abs(err["azimuth_arcmin"]))
        row[f"{name}.delta_omega0"] = float(np.abs(err["delta_omega0"]).max())
        row[f"{name}.coefficients"] = (float(np.abs(coef).max()) if coef is not None
                                       else float("nan"))
        for key in NEES_COLUMNS:
            if key in err:
                row[f"{name}.{key}"] = float(err[key])
        sigma = estimate["methods"].get(name, {}).get("sigma") or {}
        for key, value in sigma.items():
            if key in NOT_SIGMA:
                continue
            # numbers only: a list of poorly observed combinations is not a sigma
            try:
                v = np.abs(np.asarray(value, dtype=float))
            except (TypeError, ValueError):
                continue
            if v.size:
                row[f"{name}.sigma.{SIGMA_KEYS.get(key, key)}"] = float(v.max())
    for name in estimate.get("refused", {}):
        row[f"{name}.refused"] = estimate["refused"][name]
    health = estimate.get("health", {})
    for key in HEALTH_COLUMNS:
        if key in health and isinstance(health[key], int | float):
            row[f"health.{key}"] = health[key]
    return row


def write_row(out: Path, row: dict[str, Any]) -> Path:
    """Write one row as ``runs/<run_id>.parquet``, atomically (a rename)."""
    # start-up: pandas is heavy, imported only where it is used
    import pandas as pd

    path = out / RUNS_DIR / f"{row['run_id']}.parquet"
    with atomic_file(path) as fh:
        pd.DataFrame([row]).to_parquet(fh, index=False)
    return path


def read_rows(out: Path):
    """Every stored row of a campaign as one pandas DataFrame (sorted by run id).

    Raises
    ------
    CampaignError
        If ``out`` holds no campaign or no finished run.
    """
    # start-up: pandas is heavy, imported only where it is used
    import pandas as pd

    files = sorted((out / RUNS_DIR).glob("p*-s*.parquet"))
    if not (out / SPEC_FILE).is_file():
        raise CampaignError(f"{out}: not a campaign folder (no {SPEC_FILE})")
    if not files:
        raise CampaignError(f"{out}: no finished runs in {out / RUNS_DIR}")
    # One frame per file, then concatenated: the columns differ between runs that
    # refused a method and those that did not.
    return pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
