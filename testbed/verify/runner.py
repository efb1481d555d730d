"""Running a suite: each case's runs, their verdicts.

Every run is one ``testbed hil`` run (:func:`testbed.hil.loop.run_hil`) of a case's scenario,
seed, duration, faults and device schedule. On the in-process bus, with the built-in
device or none, the runs are independent: they go to Dask as a campaign's do
(:func:`testbed.campaign.runner.client_for`: a LocalCluster by default). On a real bus,
or with an external device (which lives on one bus), they run one at a time, here.

Each run's files go to ``DIR/runs/<case>/seed-<k>/`` with ``--report DIR`` (``live.json``,
``live.npz``, ``meta.json``, ``run/faults.json``; the traffic log on a real bus).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gradnav.exceptions import InputError
from gradnav.record import read_npz
from testbed.campaign.grid import overrides_for
from testbed.campaign.runner import client_for
from testbed.hil.loop import WallLimitExceeded, run_hil
from testbed.verify.requirements import (
    FAIL,
    INCONCLUSIVE,
    PASS,
    RunData,
    Verdict,
    combine,
    evaluate,
)
from testbed.verify.suite import Case, Suite

__all__ = ["CaseResult", "SuiteResult", "execute", "outages", "run_suite"]

#: Fault kinds that stop a newtonmeter's data (a reaction is due).
ONSET_KINDS = ("stuck", "silent")
#: Fault kinds with a start and an end (the data returns after them).
OUTAGE_KINDS = ("burst", "silent", "stuck", "saturate")
#: Set in a worker process whose world was cut off by its wall-clock limit: the device
#: that held it is still computing in a thread there, and MuJoCo's state with it, so the
#: process runs nothing more. Its result is gathered first (a worker that dies with a
#: result in its memory makes Dask run that task again), then the client restarts it;
#: a run handed to it meanwhile waits for that, and Dask runs it elsewhere.
_spoilt = ""
#: How long a run handed to a spoilt worker waits for the client to restart it, s.
SPOILT_WAIT_S = 60.0


@dataclass
class CaseResult:
    """A case's runs and verdicts.

    Attributes
    ----------
    case : Case
    runs : list of dict
        Per seed: :func:`execute`'s result.
    verdicts : list of Verdict
        Per requirement, over the seeds (:func:`testbed.verify.requirements.combine`).
    per_seed : dict of int to list of Verdict
    """

    case: Case
    runs: list[dict[str, Any]]
    verdicts: list[Verdict]
    per_seed: dict[int, list[Verdict]] = field(default_factory=dict)

    @property
    def verdict(self) -> str:
        """The case's: fail if any requirement fails, else inconclusive if any is."""
        got = {v.verdict for v in self.verdicts}
        return FAIL if FAIL in got else INCONCLUSIVE if INCONCLUSIVE in got else PASS


@dataclass
class SuiteResult:
    """A suite's results, in the suite's order of cases."""

    suite: Suite
    cases: list[CaseResult]
    dut: str
    interface: str
    wall_s: float

    @property
    def passed(self) -> bool:
        """Whether every requirement of every case passed."""
        return all(c.verdict == PASS for c in self.cases)

    def counts(self) -> dict[str, int]:
        """Requirements per verdict, over every case."""
        out = {PASS: 0, FAIL: 0, INCONCLUSIVE: 0}
        for c in self.cases:
            for v in c.verdicts:
                out[v.verdict] += 1
        return out


def outages(events: Sequence[dict[str, Any]], h: float) -> tuple[list[float], list[float]]:
    """Onsets of frozen or silent newtonmeters and ends of outages, s, from ``faults.json``.

    Each fault kind's samples are split into runs of consecutive samples; an onset is
    the first sample of a run of :data:`ONSET_KINDS`, a return the sample after a run
    of :data:`OUTAGE_KINDS`.
    """
    onsets, returns = set(), set()
    for kind in OUTAGE_KINDS:
        ks = np.unique([e["sample"] for e in events if e["kind"] == kind])
        if not len(ks):
            continue
        cut = np.flatnonzero(np.diff(ks) > 1)
        starts = np.r_[ks[0], ks[cut + 1]]
        ends = np.r_[ks[cut], ks[-1]]
        if kind in ONSET_KINDS:
            onsets.update(float(k * h) for k in starts)
        returns.update(float((k + 1) * h) for k in ends)
    return sorted(onsets), sorted(returns)


def execute(case: Case, seed: int, directory: str | None, *, dut: str, interface: str,
            channel: str | None, profile: str, nav_rate: float, batch: bool,
            wall_limit: float | None = None) -> dict[str, Any]:
    """One run of a case (on a worker or here); never raises for a run that fails.

    Returns
    -------
    dict
        ``case``, ``seed``, ``error`` (empty, or the one-line reason), ``live`` (the
        summary), ``series`` (its arrays), ``onsets``, ``returns``, ``sample_step``,
        ``wall_s``, ``directory`` (None when the run's files were temporary).
    """
    global _spoilt
    worker = _worker_address()
    if _spoilt and worker:
        time.sleep(SPOILT_WAIT_S)  # the client restarts this worker meanwhile
        os._exit(75)  # it did not: the nanny starts a fresh one, this run goes elsewhere
    t0 = time.monotonic()
    out: dict[str, Any] = {"case": case.name, "seed": seed, "error": "", "live": {},
                           "series": {}, "onsets": [], "returns": [], "sample_step": 0.0,
                           "directory": directory, "worker": worker, "spoilt": False}
    tmp = None
    if directory is None:
        tmp = tempfile.mkdtemp(prefix="verify-")
    where = directory or tmp
    try:
        run = run_hil(case.scenario, interface=interface, channel=channel, profile=profile,
                      duration=case.duration, seed=seed, directory=where,
                      overrides=overrides_for(case.scenario, case.overrides) or None,
                      traffic_log=interface != "virtual", faults=case.faults, dut=dut,
                      nav_rate_hz=nav_rate, batch=batch, dut_start_s=case.dut_start,
                      dut_restarts_s=case.dut_restart,
                      wall_limit_s=wall_limit if interface == "virtual" else None)
        h = float(run.truth["t"][1] - run.truth["t"][0])
        out["sample_step"] = h
        out["live"] = run.live
        lv = read_npz(Path(where) / "live.npz")
        out["series"] = {k[len("answer."):]: np.asarray(v) for k, v in lv.items()
                         if k.startswith("answer.")}
        faults = Path(where) / "run" / "faults.json"
        if faults.exists():
            ev = json.loads(faults.read_text())["events"]
            out["onsets"], out["returns"] = outages(ev, h)
        out["returns"] = sorted({*out["returns"], *case.dut_restart,
                                 *([case.dut_start] if case.dut_start > 0 else [])})
        if run.estimate:
            out["batch"] = {m: {"vertical_arcsec": e["vertical_arcsec"],
                                "azimuth_arcmin": e["azimuth_arcmin"]}
                            for m, e in run.estimate.get("errors", {}).items()}
    except WallLimitExceeded as exc:
        out["error"] = _one_line(exc)
        _spoilt = out["error"]
        out["spoilt"] = True
    except InputError as exc:  # the run's own refusal: inconclusive, the suite goes on
        out["error"] = _one_line(exc)
    except Exception as exc:  # a bug: kept with its place
        where_tb = traceback.extract_tb(exc.__traceback__)[-1]
        out["error"] = (f"{type(exc).__name__}: {_one_line(exc)} "
                        f"({Path(where_tb.filename).name}:{where_tb.lineno})")
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    out["wall_s"] = time.monotonic() - t0
    return out


def _worker_address() -> str:
    """The Dask worker this runs on ("" in the command's own process)."""
    try:
        # start-up: distributed is heavy, imported only where it is used
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return ""


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def run_data(run: dict[str, Any]) -> RunData:
    """The requirements' view of one run (:func:`execute`'s result)."""
    return RunData(live=run["live"], series=run["series"], sample_step=run["sample_step"],
                   onsets=list(run["onsets"]), returns=list(run["returns"]),
                   error=run["error"])


def _result(case: Case, runs: list[dict[str, Any]]) -> CaseResult:
    per_seed = {r["seed"]: evaluate(case.requirements, run_data(r), r["seed"]) for r in runs}
    names = [v.requirement for v in next(iter(per_seed.values()))]
    verdicts = [combine([vs[i] for vs in per_seed.values()]) for i in range(len(names))]
    return CaseResult(case, runs, verdicts, per_seed)


def run_suite(suite: Suite, cases: Sequence[Case] | None = None, *, dut: str = "builtin",
              interface: str = "virtual", channel: str | None = None,
              report: Path | None = None, batch: bool | None = None,
              scheduler: str | None = None, workers: int | None = None,
              progress: Callable[[dict[str, Any], int, int], None] | None = None
              ) -> SuiteResult:
    """Run the cases of a suite and judge them.

    Parameters
    ----------
    suite : Suite
        The suite (its profile, rate, batch and wall limit).
    cases : sequence of Case, optional
        A selection (:meth:`Suite.select`); every case if None.
    dut : {"builtin", "external", "none"}
        The device under test (:func:`testbed.hil.loop.run_hil`).
    interface, channel : str
        The bus: ``virtual`` (in-process) or a real one.
    report : Path, optional
        Where the runs' files go (``runs/<case>/seed-<k>/``).
    batch : bool, optional
        Also the batch estimate of every run; the suite's ``batch`` if None.
    scheduler, workers : optional
        The Dask cluster (:func:`testbed.campaign.runner.client_for`) for in-process runs.
    progress : callable, optional
        ``progress(run, done, total)`` after each run.

    Returns
    -------
    SuiteResult
    """
    t0 = time.monotonic()
    cases = tuple(cases if cases is not None else suite.cases)
    batch = suite.batch if batch is None else batch
    kw = {"dut": dut, "interface": interface, "channel": channel, "profile": suite.profile,
          "nav_rate": suite.nav_rate, "batch": batch, "wall_limit": suite.wall_limit}
    jobs = [(c, s) for c in cases for s in c.seeds]
    skipped: dict[tuple[str, int], str] = {}
    if dut != "builtin":  # only the built-in device is started and restarted by the bench
        for c, s in jobs:
            if c.controls_device:
                skipped[(c.name, s)] = (f"the case starts or restarts the device: the bench "
                                        f"cannot do that to a {dut!r} device")

    def directory(c: Case, s: int) -> str | None:
        if report is None:
            return None
        d = report / "runs" / c.name / f"seed-{s}"
        d.mkdir(parents=True, exist_ok=True)
        return str(d)

    results: dict[tuple[str, int], dict[str, Any]] = {}
    for (name, s), why in skipped.items():
        results[(name, s)] = {"case": name, "seed": s, "error": why, "live": {}, "series": {},
                              "onsets": [], "returns": [], "sample_step": 0.0, "wall_s": 0.0,
                              "directory": None}
    todo = [(c, s) for c, s in jobs if (c.name, s) not in skipped]
    done = len(results)
    parallel = interface == "virtual" and dut != "external" and len(todo) > 1
    if parallel:
        # start-up: distributed is heavy, imported only where it is used
        from distributed import as_completed

        client = client_for(scheduler, workers)
        try:
            futures = [client.submit(execute, c, s, directory(c, s), **kw,
                                     key=f"verify-{c.name}-{s}-{time.monotonic_ns()}",
                                     pure=False, retries=1)
                       for c, s in todo]
            for fut in as_completed(futures):
                r = fut.result()
                if r.get("spoilt") and r.get("worker"):  # gathered: now a fresh process
                    client.restart_workers([r["worker"]], raise_for_error=False)
                results[(r["case"], r["seed"])] = r
                done += 1
                if progress is not None:
                    progress(r, done, len(jobs))
        finally:
            cluster = getattr(client, "cluster", None)
            client.close()
            if cluster is not None and scheduler is None:
                cluster.close()
    else:
        for c, s in todo:
            r = execute(c, s, directory(c, s), **kw)
            results[(c.name, s)] = r
            done += 1
            if progress is not None:
                progress(r, done, len(jobs))
    out = [_result(c, [results[(c.name, s)] for s in c.seeds]) for c in cases]
    return SuiteResult(suite, out, dut, interface, time.monotonic() - t0)
