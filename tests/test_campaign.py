"""``testbed campaign``: runs on Dask, stored as Parquet rows, resumable.

The oracle for a stored row is a separate single run: ``testbed hil`` with the same seed,
duration and scenario values, in its own process.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _support import ROOT, run_cli

from gradnav.exceptions import InputError
from testbed.campaign.grid import Campaign, parse_vary

PAPER = ROOT / "models" / "paper1993.xml"
BIN = Path(sys.executable).parent


def test_vary_specs():
    assert parse_vary("noise_std=1e-10,3e-10").values == (1e-10, 3e-10)
    assert parse_vary("anomaly_known=yes,no").values == ("yes", "no")
    assert parse_vary("bias_max=range:0:1e-6:3").values == pytest.approx((0, 5e-7, 1e-6))
    v = parse_vary("noise_std=log:1e-11:1e-9:3")
    assert v.log and v.values == pytest.approx((1e-11, 1e-10, 1e-9))
    for bad, why in (("noise_std", "NAME=SPEC"), ("noise_std=log:0:1:3", "must be > 0"),
                     ("noise_std=range:1:2", "range:LO:HI:N"), ("x=1,,2", "empty value")):
        with pytest.raises(InputError, match=why):
            parse_vary(bad)
    camp = Campaign(PAPER, 3, 10.0, (parse_vary("noise_std=1e-10,2e-10"),
                                     parse_vary("anomaly_known=yes,no")))
    jobs = camp.jobs()
    # the grid (2 x 2 points) times the seeds, seed k for run k of each point
    assert len(jobs) == 12 and {j.seed for j in jobs} == {0, 1, 2}
    assert len({j.run_id for j in jobs}) == 12


def test_bad_vary_is_one_line_before_any_run(tmp_path):
    proc = run_cli("testbed", "campaign", str(PAPER), "--runs", "2", "--vary", "nosie_std=1,2",
                   "--out", str(tmp_path / "c"), check=False)
    assert proc.returncode == 2
    assert "--vary nosie_std=1,2" in proc.stderr and "unknown parameter" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "c").exists()


def _rows(out: Path) -> pd.DataFrame:
    return pd.read_parquet(out / "runs").sort_values("run_id").reset_index(drop=True)


@pytest.mark.slow
def test_campaign_rows_equal_single_runs_and_resume(tmp_path):
    out = tmp_path / "camp"
    cmd = ("testbed", "campaign", str(PAPER), "--runs", "2", "--duration", "12",
           "--workers", "2", "--out", str(out), "--quiet")
    run_cli(*cmd)
    rows = _rows(out)
    assert list(rows["seed"]) == [0, 1] and set(rows["status"]) == {"ok"}
    assert {"seed", "scenario_sha256", "smoothed.azimuth_arcmin", "paper.vertical_arcsec",
            "health.received", "wall_time_s", "gradnav_version"} <= set(rows.columns)
    for seed in (0, 1):
        rep = tmp_path / f"hil-{seed}"
        run_cli("testbed", "hil", str(PAPER), "--seed", str(seed), "--duration", "12",
                "--report", str(rep), "--quiet")
        single = json.loads((rep / "report.json").read_text())
        row = rows[rows["seed"] == seed].iloc[0]
        assert row["primary"] == single["method"]
        assert row["n_samples"] == single["n_samples"] == 1201
        for method, err in single["errors"].items():
            assert row[f"{method}.vertical_arcsec"] == pytest.approx(
                abs(err["vertical_arcsec"]), rel=1e-9)
            assert row[f"{method}.azimuth_arcmin"] == pytest.approx(
                abs(err["azimuth_arcmin"]), rel=1e-9)
            assert row[f"{method}.delta_omega0"] == pytest.approx(
                np.abs(err["delta_omega0"]).max(), rel=1e-9)
        assert row["health.received"] == single["health"]["received"]
    # The same command again runs nothing and loses nothing.
    mtimes = {p: p.stat().st_mtime_ns for p in (out / "runs").iterdir()}
    again = run_cli(*cmd)
    assert "0 runs now" in again.stdout and "2 already stored" in again.stdout
    assert {p: p.stat().st_mtime_ns for p in (out / "runs").iterdir()} == mtimes
    # Another campaign in the same folder is refused, naming what differs.
    other = run_cli("testbed", "campaign", str(PAPER), "--runs", "3", "--duration", "12",
                    "--out", str(out), "--quiet", check=False)
    assert other.returncode == 2 and "runs is 2 there but 3 now" in other.stderr


@pytest.mark.slow
def test_interrupted_campaign_resumes_where_it_stopped(tmp_path):
    out = tmp_path / "camp"
    cmd = [str(BIN / "testbed"), "campaign", str(PAPER), "--runs", "6", "--duration", "8",
           "--workers", "1", "--out", str(out), "--quiet"]
    # its own process group, as a shell job: Ctrl-C at a terminal reaches every process
    # of it, the Dask workers too
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    deadline = time.monotonic() + 300
    while not list(out.glob("runs/*.parquet")):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C
    _, err = proc.communicate(timeout=120)
    # one line: no worker's traceback (there were about 40 lines of them)
    assert proc.returncode == 130 and err.strip().splitlines() == ["testbed campaign: interrupted"]
    kept = sorted(p.name for p in (out / "runs").glob("*.parquet"))
    assert 1 <= len(kept) < 6
    assert not list((out / "runs").glob(".*"))  # no partial file left behind
    resumed = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{6 - len(kept)} runs now" in resumed.stdout
    rows = _rows(out)
    assert list(rows["seed"]) == list(range(6)) and set(rows["status"]) == {"ok"}


@pytest.mark.slow
def test_a_failing_run_is_recorded_and_the_campaign_goes_on(tmp_path):
    out = tmp_path / "camp"
    # A range of 1e-3 m/s^2 saturates every reading (g is ~9.8 m/s^2): those runs refuse.
    run_cli("testbed", "campaign", str(PAPER), "--runs", "1", "--duration", "8",
            "--vary", "saturation=0,1e-3", "--workers", "2", "--out", str(out), "--quiet")
    rows = _rows(out)
    assert list(rows["vary.saturation"]) == [0.0, 1e-3]
    assert list(rows["status"]) == ["ok", "failed"]
    reason = rows["error"].iloc[1]
    assert reason and "\n" not in reason
    rep = run_cli("testbed", "campaign-report", str(out), "--json", str(tmp_path / "s.json"))
    assert "1 runs ok, 1 failed" in rep.stdout
    summary = json.loads((tmp_path / "s.json").read_text())["summary"]
    assert {r["method"] for r in summary} >= {"paper", "smoothed"}
    for r in summary:
        assert r["runs"] == 1 and r["median"] == r["p95"] == r["worst"]


@pytest.mark.slow
def test_campaign_on_a_cluster_started_by_dasks_own_cli(tmp_path):
    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "PATH": f"{BIN}:{os.environ['PATH']}"}
    sched = subprocess.Popen([str(BIN / "dask"), "scheduler", "--scheduler-file",
                              str(sched_file), "--port", "0", "--dashboard-address", ":0"],
                             env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = None
    try:
        deadline = time.monotonic() + 60
        while not sched_file.is_file():
            assert sched.poll() is None and time.monotonic() < deadline
            time.sleep(0.2)
        time.sleep(0.5)  # the file is written before the scheduler listens
        address = json.loads(sched_file.read_text())["address"]
        worker = subprocess.Popen([str(BIN / "dask"), "worker", address, "--nworkers", "1",
                                   "--nthreads", "1", "--no-dashboard"], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        out = tmp_path / "camp"
        run_cli("testbed", "campaign", str(PAPER), "--runs", "2", "--duration", "8",
                "--scheduler", address, "--out", str(out), "--quiet")
        rows = _rows(out)
        assert list(rows["seed"]) == [0, 1] and set(rows["status"]) == {"ok"}
        # The worker, not this process, ran them: its host and pid differ from ours.
        assert rows["worker_pid"].nunique() == 1 and rows["worker_pid"].iloc[0] != os.getpid()
    finally:
        for p in (worker, sched):
            if p is not None:
                p.terminate()
                p.wait(timeout=30)


def test_a_run_failing_from_a_bug_fails_the_campaign_and_is_run_again(tmp_path, monkeypatch):
    """A bug is not data: the run is not stored (a resume runs it again), the other runs
    are, and the campaign fails with the bug's traceback (it was a "failed" row, exit 0,
    never run again). A refusal stays a stored row (the test above). The cluster runs
    in this process, so the run's HIL loop can be replaced by one with a bug."""
    from types import SimpleNamespace

    from distributed import LocalCluster

    from testbed.campaign import runner

    def hil(path, *, seed, **kwargs):
        if seed == buggy_seed:
            raise ZeroDivisionError("a bug in the run")
        return SimpleNamespace(estimate={"method": "paper", "n_samples": 201},
                               meta={"duration_s": 2.0})

    monkeypatch.setattr(runner, "run_hil", hil)
    camp = Campaign(PAPER, 3, 2.0, ())
    out = tmp_path / "camp"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=":0") as cluster:
        buggy_seed = 1
        with pytest.raises(runner.CampaignBug, match=r"1 run\(s\) failed from a bug") as bug:
            runner.run_campaign(camp, out, scheduler=cluster.scheduler_address)
        assert "ZeroDivisionError: a bug in the run" in str(bug.value)  # its traceback
        assert bug.value.counts["done"] == 2
        assert sorted(p.stem for p in (out / "runs").glob("*.parquet")) == [
            "p0000-s00000", "p0000-s00002"]
        buggy_seed = None  # fixed: the resume runs the one the bug stopped, and only it
        counts = runner.run_campaign(camp, out, scheduler=cluster.scheduler_address)
    assert counts == {"total": 3, "skipped": 2, "done": 1, "failed": 0}
    assert set(_rows(out)["status"]) == {"ok"}
