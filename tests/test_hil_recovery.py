"""Integrity and recovery end to end: faults injected on the bus, the built-in navigator
scored live (issue 17).

Oracles: the world's truth (the live score's errors), the faults' own record (when the
data were missing), the timestamps of the frames on the bus (no answer before its data).
"""

from __future__ import annotations

import numpy as np
import pytest
from _support import ROOT

from gradnav.solution import NavStatus
from testbed.hil.loop import run_hil

PAPER = ROOT / "models" / "paper1993.xml"

CASES = {
    # the cases: 1.8 s without data, one reading off by 1e-7 m/s^2, 10 % of the
    # frames lost, a newtonmeter silent and one frozen for 2 s
    "burst": ("burst:at=25s,for=180",),
    "spike": ("bias:nm=1,at=15s,for=1,value=1e-7",),
    "loss": ("loss:rate=0.1",),
    "silent": ("silent:nm=2,at=15s,for=2s",),
    "stuck": ("stuck:nm=2,at=15s,for=2s",),
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for name, faults in CASES.items():
        d = tmp_path_factory.mktemp(name)
        out[name] = run_hil(PAPER, duration=40.0, seed=1, directory=d, dut="builtin",
                            batch=False, faults=faults)
    return out


def series(run):
    return np.load(run.directory / "live.npz")


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
def test_no_answer_misleads_and_none_is_ahead_of_its_data(runs, name):
    live = runs[name].live
    assert live["hmi"] == 0 and live["ahead_of_data"] == 0, (name, live["why"])
    d = series(runs[name])
    # silent at most a second past the data's outage: it says what it cannot vouch for
    arrival = d["answer.arrival_t"]
    outages = live["recovery"]["outages"]
    for gap_at, gap in zip(arrival[:-1], np.diff(arrival), strict=True):
        inside = any(o["start_s"] - 0.1 <= gap_at <= o["end_s"] for o in outages)
        assert gap < (1.0 if not inside else 1.0 + max(o["end_s"] - o["start_s"]
                                                       for o in outages)), (name, gap_at, gap)
    # within 3 sigma at the end, with an attitude
    last = np.flatnonzero(np.isfinite(d["answer.azimuth_arcmin"]))[-1]
    assert last >= len(arrival) - 3
    assert d["answer.vertical_arcsec"][last] < 3 * d["answer.sigma_vertical_arcsec"][last]
    assert abs(d["answer.azimuth_arcmin"][last]) < 3 * d["answer.sigma_azimuth_arcmin"][last]


@pytest.mark.slow
def test_a_corrupted_reading_is_removed_and_never_a_fault(runs):
    d = series(runs["spike"])
    assert not np.any(d["answer.status"] == NavStatus.FAULT)
    assert runs["spike"].live["verdict"] == "answered"


@pytest.mark.slow
@pytest.mark.parametrize("name", ["burst", "silent", "stuck"])
def test_after_the_outage_an_attitude_again_sooner_than_a_cold_start(runs, name):
    rec = runs[name].live["recovery"]
    (o,) = rec["outages"]
    assert o["first_attitude_s"] < rec["cold_start"]["first_attitude_s"]
    # FAULT only while the evidence lasts: none after the data's return
    d = series(runs[name])
    after = d["answer.arrival_t"] > o["end_s"] + 1.0
    assert not np.any(d["answer.status"][after] == NavStatus.FAULT)
