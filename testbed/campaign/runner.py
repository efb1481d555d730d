"""Campaigns: many end-to-end runs of one scenario on Dask, stored as they finish.

A campaign is the grid of the varied scenario parameters (``--vary NAME=SPEC``, the
cartesian product of every ``--vary``) times the seeds ``0 .. runs - 1``: run ``k`` of a
grid point has seed ``k``, exactly as ``testbed hil SCENARIO --seed k`` with the same
duration and the point's values. Each run goes end to end: the world, its frames through
python-can's in-process virtual bus, the navigator (:func:`testbed.hil.loop.run_hil`).

The runs are dask.distributed tasks: a :class:`~distributed.LocalCluster` on this machine
by default, or any running cluster given by its scheduler address (``dask scheduler`` and
``dask worker``). Dask retries a run whose worker died (its ``allowed-failures``); a run
that fails in Python is a row with ``status = "failed"`` and its one-line ``error``, and
the campaign goes on.

The store, ``DIR/``:

``campaign.json``
    what the campaign is (scenario and its hash, runs, duration, the ``--vary`` specs);
    running the same command again resumes it, a different one is refused;
``runs/p<point>-s<seed>.parquet``
    one file per finished run, one row (:data:`BASE_COLUMNS` plus, per method ``M``,
    ``M.<error>`` and ``M.sigma.<quantity>``, and ``vary.<name>`` per varied
    parameter), written atomically; the folder is a Parquet dataset that pandas, polars
    or DuckDB read (``pandas.read_parquet(DIR / "runs")``).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import platform
import tempfile
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gradnav.exceptions import InputError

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
SPEC_FILE = "campaign.json"
RUNS_DIR = "runs"


class CampaignError(InputError):
    """A campaign that cannot run as asked (bad ``--vary``, a store of another campaign)."""


# -- what varies -----------------------------------------------------------------------


@dataclass(frozen=True)
class Vary:
    """One varied scenario parameter and its values.

    Attributes
    ----------
    name : str
        A scenario parameter (``gradnav/<name>`` of :mod:`testbed.world.scenario`).
    values : tuple
        Its values: numbers (a multi-valued parameter gets each number on every
        component) or words.
    spec : str
        The text it was parsed from.
    log : bool
        Whether the values were spaced logarithmically (plots use a log axis).
    """

    name: str
    values: tuple
    spec: str
    log: bool = False


def parse_vary(text: str) -> Vary:
    """Parse ``NAME=SPEC``.

    SPEC is a comma list (``noise_std=1e-10,3e-10``; words allowed:
    ``anomaly_known=yes,no``), ``range:LO:HI:N`` (N evenly spaced values, both ends
    included) or ``log:LO:HI:N`` (N values evenly spaced in log10).

    Raises
    ------
    CampaignError
        Naming the option and what is wrong.
    """
    name, eq, spec = text.partition("=")
    name, spec = name.strip(), spec.strip()
    if not eq or not name or not spec:
        raise CampaignError(f"--vary {text!r}: expected NAME=SPEC (a list a,b,c, "
                            "range:LO:HI:N or log:LO:HI:N)")
    kind, _, rest = spec.partition(":")
    if kind in ("range", "log") and rest:
        parts = rest.split(":")
        try:
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
            if len(parts) != 3:
                raise ValueError
        except (ValueError, IndexError):
            raise CampaignError(f"--vary {text!r}: {kind}: expects {kind}:LO:HI:N with "
                                "numbers LO, HI and a whole N") from None
        if n < 1 or not (math.isfinite(lo) and math.isfinite(hi)):
            raise CampaignError(f"--vary {text!r}: N must be >= 1 and LO, HI finite")
        if kind == "log":
            if lo <= 0 or hi <= 0:
                raise CampaignError(f"--vary {text!r}: log: LO and HI must be > 0")
            vals = np.logspace(math.log10(lo), math.log10(hi), n)
        else:
            vals = np.linspace(lo, hi, n)
        return Vary(name, tuple(float(v) for v in vals), spec, kind == "log")
    items = [s.strip() for s in spec.split(",")]
    if any(not s for s in items):
        raise CampaignError(f"--vary {text!r}: empty value in the list")
    values: list = []
    for s in items:
        try:
            values.append(float(s))
        except ValueError:
            values.append(s)
    return Vary(name, tuple(values), spec)


def check_varies(varies: Sequence[Vary], scenario_path: Path) -> None:
    """Refuse a ``--vary`` the scenario does not accept, before any run starts.

    Each grid point is loaded as the run will load it, so a value out of range or of
    the wrong kind is one line naming the option, not a campaign of failed rows.
    """
    from testbed.world import scenario

    names = [v.name for v in varies]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise CampaignError(f"--vary: {', '.join(sorted(dup))} given twice")
    for v in varies:
        for value in v.values:
            try:
                scenario.load(scenario_path, overrides_for(scenario_path, {v.name: value}))
            except InputError as exc:
                raise CampaignError(f"--vary {v.name}={v.spec}: {exc}") from None


def overrides_for(scenario_path: Path, point: dict[str, Any]) -> dict[str, Any]:
    """Scenario overrides for a grid point (a number on a k-valued parameter: k copies)."""
    from testbed.world import scenario

    out: dict[str, Any] = {}
    for name, value in point.items():
        count = scenario.value_count(name)
        if isinstance(value, float) and count is not None and count > 1:
            out[name] = [value] * count
        else:
            out[name] = value
    return out


# -- the campaign ------------------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    """One run of the campaign: a grid point and a seed."""

    point: int
    seed: int
    values: tuple[tuple[str, Any], ...]

    @property
    def run_id(self) -> str:
        """``p<point>-s<seed>``: the run's file name in ``runs/``."""
        return f"p{self.point:04d}-s{self.seed:05d}"


@dataclass(frozen=True)
class Campaign:
    """What a campaign runs.

    Attributes
    ----------
    scenario : Path
        MJCF scenario.
    runs : int
        Seeds per grid point (seed k for run k).
    duration : float or None
        Simulated seconds of each run (the scenario's when None).
    varies : tuple of Vary
        The varied parameters.
    case : str
        A case of the paper's table (:data:`gradnav.commands.paper_table.CASES`): its
        scenario overrides and navigator settings apply to every run, and the readings
        go to the navigator directly (the bus decodes them bit-exactly, tests/test_hil.py,
        and would triple the time of a 100-seed table). Empty: a plain HIL run.
    save : str
        With ``case``: keep each run's record in ``save/seed-<k>/`` (for
        ``gradnav paper-table --runs``); not part of the campaign's identity.
    """

    scenario: Path
    runs: int
    duration: float | None = None
    varies: tuple[Vary, ...] = ()
    case: str = ""
    save: str = ""

    def points(self) -> list[dict[str, Any]]:
        """The grid: one dict of varied values per point (one empty point if none)."""
        names = [v.name for v in self.varies]
        return [dict(zip(names, combo, strict=True))
                for combo in itertools.product(*(v.values for v in self.varies))]

    def jobs(self) -> list[Job]:
        """Every run, point-major."""
        return [Job(p, s, tuple(point.items()))
                for p, point in enumerate(self.points()) for s in range(self.runs)]

    def spec(self) -> dict[str, Any]:
        """The JSON identity of the campaign (``campaign.json``)."""
        return {
            "scenario": str(self.scenario),
            "scenario_sha256": hashlib.sha256(self.scenario.read_bytes()).hexdigest(),
            "runs": self.runs,
            "duration_s": self.duration,
            "vary": [{"name": v.name, "spec": v.spec, "values": list(v.values), "log": v.log}
                     for v in self.varies],
            "case": self.case,
        }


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
        (out / RUNS_DIR).mkdir(parents=True, exist_ok=True)
        f.write_text(json.dumps(spec, indent=2) + "\n")
    (out / RUNS_DIR).mkdir(exist_ok=True)
    return out


def finished(out: Path) -> set[str]:
    """Run ids with a stored row (complete files only: writes are atomic)."""
    return {p.stem for p in (out / RUNS_DIR).glob("p*-s*.parquet")}


# -- one run (executed on a worker) ------------------------------------------------------


def execute(scenario: str, seed: int, duration: float | None, values: dict[str, Any],
            point: int, case: str = "", save: str = "") -> dict[str, Any]:
    """Run one campaign run end to end and return its row (never raises for a bad run).

    Parameters
    ----------
    scenario : str
        MJCF scenario path (as the worker sees it).
    seed : int
        The run's seed.
    duration : float or None
        s.
    values : dict
        The grid point's varied values.
    point : int
        The grid point's index.
    case : str
        A paper-table case name, or empty for a plain HIL run (see :class:`Campaign`).
    save : str
        With ``case``: the folder to keep the run's record in (``seed-<k>/``).

    Returns
    -------
    dict
        One row: :data:`BASE_COLUMNS`, ``vary.*``, per-method errors and σ, health.
    """
    import mujoco

    from gradnav import __version__
    from testbed.hil.loop import run_hil

    path = Path(scenario)
    row: dict[str, Any] = {
        "run_id": Job(point, seed, ()).run_id, "point": point, "seed": seed,
        "scenario": str(path), "scenario_sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "duration_s": duration, "status": "ok", "error": "", "primary": "", "n_samples": 0,
        "gradnav_version": __version__, "mujoco_version": mujoco.__version__,
        "python_version": platform.python_version(), "host": platform.node(),
        "worker_pid": os.getpid(),
        **{f"vary.{k}": v for k, v in values.items()},
    }
    t0 = time.monotonic()
    try:
        if case:
            row.update(_case_row(path, seed, duration, values, case, save))
        else:
            with tempfile.TemporaryDirectory(prefix="campaign-") as tmp:
                run = run_hil(path, seed=seed, duration=duration, directory=tmp,
                              overrides=overrides_for(path, values) or None, traffic_log=False,
                              dut="none")
            row.update(row_of(run.estimate))
            row["duration_s"] = float(run.meta["duration_s"])
    except InputError as exc:  # the run's own refusal: recorded, the campaign goes on
        row.update(status="failed", error=_one_line(exc))
    except Exception as exc:  # a bug, recorded with its place so that it can be found
        where = traceback.extract_tb(exc.__traceback__)[-1]
        row.update(status="failed", error=f"{type(exc).__name__}: {_one_line(exc)} "
                   f"({Path(where.filename).name}:{where.lineno})")
    row["wall_time_s"] = time.monotonic() - t0
    return row


def _case_row(path: Path, seed: int, duration: float | None, values: dict[str, Any],
              case_name: str, save: str = "") -> dict[str, Any]:
    """A paper-table case's run: the world, then the case's navigator on the readings."""
    from gradnav.commands.paper_table import CASE_BY_NAME, evaluate
    from testbed.world.simulation import simulate

    case = CASE_BY_NAME[case_name]
    sim = simulate(path, duration, seed,
                   overrides={**case.overrides, **overrides_for(path, values)} or None)
    if save:
        sim.save(Path(save) / f"seed-{seed}")
    res = evaluate(case, sim.t, sim.specific_force, sim.truth, sim.nav)
    row: dict[str, Any] = {"duration_s": float(sim.t[-1]), "n_samples": len(sim.t)}
    ok = [m for m, e in res.items() if "refused" not in e]
    for m, e in res.items():
        if "refused" in e:
            row[f"{m}.refused"] = e["refused"]
            continue
        row[f"{m}.vertical_arcsec"] = e["vertical_arcsec"]
        row[f"{m}.azimuth_arcmin"] = e["azimuth_arcmin"]
        row[f"{m}.delta_omega0"] = e["dw0"]
        row[f"{m}.coefficients"] = e["coef"]
        row[f"{m}.single_azimuth_arcmin"] = e["single_azimuth_arcmin"]
    if not ok:
        raise InputError(next(iter(res.values()))["refused"])
    from gradnav.estimation.methods import primary

    row["primary"] = primary(ok)
    return row


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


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
        sigma = estimate["methods"].get(name, {}).get("sigma") or {}
        for key, value in sigma.items():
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
    import pandas as pd

    path = out / RUNS_DIR / f"{row['run_id']}.parquet"
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pd.DataFrame([row]).to_parquet(tmp, index=False)
    os.replace(tmp, path)
    return path


def read_rows(out: Path):
    """Every stored row of a campaign as one pandas DataFrame (sorted by run id).

    Raises
    ------
    CampaignError
        If ``out`` holds no campaign or no finished run.
    """
    import pandas as pd

    files = sorted((out / RUNS_DIR).glob("p*-s*.parquet"))
    if not (out / SPEC_FILE).is_file():
        raise CampaignError(f"{out}: not a campaign folder (no {SPEC_FILE})")
    if not files:
        raise CampaignError(f"{out}: no finished runs in {out / RUNS_DIR}")
    # One frame per file, then concatenated: the columns differ between runs that
    # refused a method and those that did not.
    return pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)


# -- running it --------------------------------------------------------------------------


def client_for(scheduler: str | None, workers: int | None):
    """A dask.distributed Client: ``scheduler``'s cluster, or a new LocalCluster.

    The local cluster has one single-threaded worker process per core (or ``workers``):
    the runs hold the GIL, so threads would not overlap.
    """
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=40)
    return Client(cluster)


def run_campaign(campaign: Campaign, out: Path, *, scheduler: str | None = None,
                 workers: int | None = None,
                 progress: Callable[[int, int, int, int], None] | None = None,
                 limit: int | None = None) -> dict[str, int]:
    """Run every unfinished run of ``campaign``, storing each row as it finishes.

    Parameters
    ----------
    campaign : Campaign
        What to run.
    out : Path
        The store.
    scheduler : str, optional
        A running Dask scheduler's address; a LocalCluster otherwise.
    workers : int, optional
        LocalCluster worker processes (default: one per core).
    progress : callable, optional
        ``progress(done, failed, todo, skipped)`` after each finished run.
    limit : int, optional
        Submit at most this many of the unfinished runs (to stop part way).

    Returns
    -------
    dict
        ``{"total", "skipped", "done", "failed"}``: runs in the campaign, found already
        finished, finished now, failed now.
    """
    from distributed import as_completed

    open_store(campaign, out)
    done_before = finished(out)
    todo = [j for j in campaign.jobs() if j.run_id not in done_before]
    if limit is not None:
        todo = todo[:limit]
    counts = {"total": len(campaign.jobs()), "skipped": len(done_before), "done": 0,
              "failed": 0}
    if not todo:
        return counts
    client = client_for(scheduler, workers)
    try:
        futures = [client.submit(execute, str(campaign.scenario.resolve()), j.seed,
                                 campaign.duration, dict(j.values), j.point, campaign.case,
                                 campaign.save,
                                 key=f"gradnav-run-{j.run_id}-{uuid_of(campaign)}", pure=False,
                                 retries=1)
                   for j in todo]
        for fut in as_completed(futures):
            row = fut.result()
            write_row(out, row)
            counts["done"] += 1
            counts["failed"] += row["status"] != "ok"
            if progress is not None:
                progress(counts["done"], counts["failed"], len(todo), counts["skipped"])
    finally:
        cluster = getattr(client, "cluster", None)
        client.close()
        if cluster is not None and scheduler is None:
            cluster.close()
    return counts


def uuid_of(campaign: Campaign) -> str:
    """A short stable id of the campaign (Dask task keys must not collide across stores)."""
    return hashlib.sha256(json.dumps(campaign.spec(), sort_keys=True).encode()).hexdigest()[:10]


# -- the summary -------------------------------------------------------------------------


def methods_of(df) -> list[str]:
    """The methods with errors in ``df``, best-ranked first."""
    from gradnav.estimation.methods import METHODS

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
    from testbed.hil import report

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
    from rich.table import Table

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
