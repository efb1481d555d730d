"""The runs of a campaign on Dask: one end-to-end run per task, a row as each finishes.

:func:`execute` is one run (on a worker): the world, its frames through python-can's
in-process virtual bus, the navigator (:func:`testbed.hil.loop.run_hil`), or a case of
the paper's table. :func:`run_campaign` submits every unfinished run to a
dask.distributed cluster (:func:`client_for`: a :class:`~distributed.LocalCluster` by
default, or a running scheduler) and stores each row as it comes back
(:mod:`testbed.campaign.store`).
"""

from __future__ import annotations

import hashlib
import logging
import os
import platform
import signal
import tempfile
import threading
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from gradnav import __version__
from gradnav.attitude import azimuth_error_arcmin, vertical_error_arcsec
from gradnav.estimation.methods import primary
from gradnav.estimation.navconfig import NavConfig
from gradnav.estimation.papertable import CASE_BY_NAME, evaluate
from gradnav.estimation.sigma import attitude_error_enu, attitude_nees
from gradnav.exceptions import GradnavError, InputError
from gradnav.live.online import OnlineNavigator
from gradnav.record import RunRecord
from gradnav.solution import NavStatus
from testbed.campaign.grid import Campaign, CampaignError, Job, overrides_for, uuid_of
from testbed.campaign.store import (
    NEES_COLUMNS,
    finished,
    live_row,
    open_store,
    row_of,
    write_row,
)
from testbed.hil.loop import load_run, run_hil
from testbed.world.simulation import simulate

# -- one run (executed on a worker) ------------------------------------------------------


def execute(scenario: str, seed: int, duration: float | None, values: dict[str, Any],
            point: int, case: str = "", save: str = "", dut: str = "none",
            faults: tuple[str, ...] = ()) -> dict[str, Any]:
    """Run one campaign run end to end and return its row (never raises for a bad run).

    A refusal or bad input is a stored row (``status`` "failed", ``error`` its line);
    a bug is a row with ``status`` "error" and its traceback, which
    :func:`run_campaign` does not store (a resume runs it again) and reports.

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
    dut : str
        ``none``, or ``builtin``: the online navigator on the bus, scored live.
    faults : tuple of str
        Fault specs injected on the bus.

    Returns
    -------
    dict
        One row: :data:`BASE_COLUMNS`, ``vary.*``, per-method errors and σ, health.
    """
    # start-up: mujoco is heavy, imported only where it is used
    import mujoco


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
                try:
                    run = run_hil(path, seed=seed, duration=duration, directory=tmp,
                                  overrides=overrides_for(path, values) or None,
                                  traffic_log=False, dut=dut, faults=tuple(faults))
                except InputError as exc:
                    if dut == "none" or not (Path(tmp) / "live.json").exists():
                        raise
                    # the batch refused; the live score stands on its own
                    run = load_run(tmp)
                    row["batch_refused"] = _one_line(exc)
                if (Path(tmp) / "run").is_dir():  # the record the online navigator replays
                    row.update(online_row(RunRecord.from_dir(Path(tmp) / "run")))
            if run.estimate:
                row.update(row_of(run.estimate))
            if dut != "none":
                row.update(live_row(run.live))
            row["duration_s"] = float(run.meta["duration_s"])
    except InputError as exc:  # the run's own refusal: recorded, the campaign goes on
        row.update(status="failed", error=_one_line(exc))
    except Exception as exc:  # noqa: BLE001 - a bug: handed back whole, never stored
        where = traceback.extract_tb(exc.__traceback__)[-1]
        row.update(status="error", error=f"{type(exc).__name__}: {_one_line(exc)} "
                   f"({Path(where.filename).name}:{where.lineno})",
                   traceback="".join(traceback.format_exception(exc)))
    row["wall_time_s"] = time.monotonic() - t0
    return row


ONLINE = "online"
"""The method name of the online navigator's columns (:func:`online_row`)."""


def online_row(rec: RunRecord, cfg: NavConfig | None = None) -> dict[str, Any]:
    """The online navigator's answer at the end of a record: its columns of a row.

    The readings are replayed through :class:`gradnav.live.online.OnlineNavigator` (the
    code of the live device under test, ``gradnav navigate``; a saturated sample is a
    missing one, as the receiver hands it over), and its last answer scored against the
    truth like a batch method's (``online.vertical_arcsec``, ``online.sigma.*``,
    ``online.nees*``; ``online.refused`` when it ends without an attitude). The bus's
    injected faults are not replayed. ``cfg``: what it is told (default the record's
    nav.toml).
    """
    nav = OnlineNavigator(rec.nav_config() if cfg is None else cfg)
    bad = np.any(rec.saturated, axis=(1, 2))
    edges = np.flatnonzero(np.diff(np.concatenate([[False], bad, [False]]).astype(int)))
    pos = 0
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if a > pos:
            nav.push_many(rec.t[pos:a], rec.specific_force[pos:a])
        nav.push_gap(int(b - a), "saturated")
        pos = int(b)
    if pos < len(rec.t):
        nav.push_many(rec.t[pos:], rec.specific_force[pos:])
    sol = nav.finish()
    if sol.status in (NavStatus.FAULT, NavStatus.INITIALISING):
        return {f"{ONLINE}.refused": nav.fault or f"no attitude ({sol.status.name})"}
    mat_true = np.asarray(rec.truth["mat_je"])[sol.sample]
    sig = nav.sigma()
    err = attitude_error_enu(nav.mat_je, mat_true)
    row = {f"{ONLINE}.vertical_arcsec": float(vertical_error_arcsec(nav.mat_je, mat_true)),
           f"{ONLINE}.azimuth_arcmin": float(abs(azimuth_error_arcmin(nav.mat_je, mat_true))),
           f"{ONLINE}.sigma.vertical_arcsec": sig["vertical_arcsec"],
           f"{ONLINE}.sigma.azimuth_arcmin": sig["azimuth_arcmin"]}
    row.update({f"{ONLINE}.{k}": v for k, v in attitude_nees(err, sig["attitude_cov_enu"])
                .items()})
    return row


def _case_row(path: Path, seed: int, duration: float | None, values: dict[str, Any],
              case_name: str, save: str = "") -> dict[str, Any]:
    """A paper-table case's run: the world, then the case's navigator on the readings."""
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
        for k in ("vertical_arcsec", "azimuth_arcmin"):
            if np.isfinite(e.get(f"sigma_{k}", np.nan)):
                row[f"{m}.sigma.{k}"] = e[f"sigma_{k}"]
        for k in NEES_COLUMNS:
            if k in e:
                row[f"{m}.{k}"] = e[k]
    if not ok:
        raise InputError(next(iter(res.values()))["refused"])
    if not case.uncompensated:  # the online navigator, told the same (what it runs on)
        cfg = sim.nav_config()
        if case.config:
            cfg = cfg.replace(**case.config)
        row.update(online_row(sim, cfg))

    row["primary"] = primary(ok)
    return row


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__



# -- running it --------------------------------------------------------------------------


def client_for(scheduler: str | None, workers: int | None):
    """A dask.distributed Client: ``scheduler``'s cluster, or a new LocalCluster.

    The local cluster has one single-threaded worker process per core (or ``workers``):
    the runs hold the GIL, so threads would not overlap.
    """
    # start-up: distributed is heavy, imported only where it is used
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    n = workers or os.cpu_count() or 1
    # The workers ignore SIGINT (inherited: an ignored signal stays ignored in a child):
    # Ctrl-C at a terminal reaches the whole process group, and the campaign, not each
    # worker, answers it (one line; the workers go with the cluster).
    main = threading.current_thread() is threading.main_thread()
    before = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=40)
    finally:
        if main:
            signal.signal(signal.SIGINT, before)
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
        finished, finished now (stored), refused now (stored as "failed" rows).

    Raises
    ------
    CampaignBug
        After every other run is done and stored, if runs failed from a bug: they are
        not stored (a resume runs them again); the first one's traceback is kept.
    gradnav.exceptions.Interrupted
        Ctrl-C or SIGTERM: the rows stored so far stay (a resume goes on from them).
    """
    # start-up: distributed is heavy, imported only where it is used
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
    bugs: list[dict[str, Any]] = []
    try:
        futures = [client.submit(execute, str(campaign.scenario.resolve()), j.seed,
                                 campaign.duration, dict(j.values), j.point, campaign.case,
                                 campaign.save, campaign.dut, campaign.faults,
                                 key=f"gradnav-run-{j.run_id}-{uuid_of(campaign)}", pure=False,
                                 retries=1)
                   for j in todo]
        for fut in as_completed(futures):
            row = fut.result()
            if row["status"] == "error":  # a bug: not a result, never stored
                bugs.append(row)
                continue
            write_row(out, row)
            counts["done"] += 1
            counts["failed"] += row["status"] != "ok"
            if progress is not None:
                progress(counts["done"], counts["failed"], len(todo), counts["skipped"])
    except KeyboardInterrupt:
        for fut in futures:
            fut.cancel()
        raise
    finally:
        _close(client, scheduler)
    if bugs:
        raise CampaignBug(bugs, counts)
    return counts


class CampaignBug(GradnavError):
    """Runs of a campaign failed from a bug (not a refusal): not stored, run again on resume.

    Attributes
    ----------
    rows : list of dict
        The failed runs' rows (``run_id``, ``error``, ``traceback``).
    counts : dict
        What :func:`run_campaign` would have returned.
    """

    def __init__(self, rows: list[dict[str, Any]], counts: dict[str, int]) -> None:
        first = rows[0]
        super().__init__(f"{len(rows)} run(s) failed from a bug, not stored (a resume runs "
                         f"them again): {', '.join(r['run_id'] for r in rows[:10])}; the "
                         f"first, {first['run_id']}:\n{first['traceback']}")
        self.rows, self.counts = rows, counts


def _close(client, scheduler: str | None) -> None:
    """Close the client and a LocalCluster of our own, quietly (its workers die with it)."""
    cluster = getattr(client, "cluster", None)
    quiet = [logging.getLogger(n) for n in ("distributed", "tornado", "asyncio")]
    levels = [lg.level for lg in quiet]
    for lg in quiet:  # tasks cut by Ctrl-C: their cancellation is no news
        lg.setLevel(logging.CRITICAL)
    try:
        client.close()
        if cluster is not None and scheduler is None:
            cluster.close()
    finally:
        for lg, level in zip(quiet, levels, strict=True):
            lg.setLevel(level)



# -- the summary -------------------------------------------------------------------------


