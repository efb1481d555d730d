"""The live HIL loop: any navigator as the device under test, scored as it answers.

Oracles: a device that answers the true initial attitude turned by a known rotation
(its errors are that rotation, every answer), the batch ``smoothed`` fit on the same
frames (the online answer at the end of the record matches it), the truth's own tilt
(the closed loop).
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading

import numpy as np
import pytest
from _support import ROOT, run_cli
from fixed_device import FixedDevice
from scipy.spatial.transform import Rotation

from gradnav.attitude import ARCSEC, azimuth_error_arcmin, vertical_error_arcsec
from gradnav.solution import NavSolution, NavStatus
from testbed.hil.loop import run_hil

PAPER = ROOT / "models" / "paper1993.xml"
PLATFORM = ROOT / "models" / "level_platform.xml"


@pytest.mark.slow
def test_an_external_device_is_scored_with_the_errors_its_fixed_attitude_implies(tmp_path):
    # the body held fixed on the Earth: the truth is C(0) at every sample, so a device
    # answering C(0) turned by 20" of tilt and 30' of heading errs by that, every time
    channel = "live-external"
    mat0 = Rotation.from_euler("ZYX", [60.0, -1.0, -2.0], degrees=True).as_matrix()
    stop = threading.Event()
    dev = FixedDevice("virtual", channel, fixed_answer(mat0), stop)
    dev.start()
    try:
        run = run_hil(PAPER, channel=channel, duration=3.0, directory=tmp_path, dut="external",
                      batch=False, overrides=EARTH_FIXED)
    finally:
        stop.set()
        dev.join(5)
    check_fixed_device_score(tmp_path, run.live, mat0, dev.answered)


EARTH_FIXED = {"motion": "earth_fixed", "initial_euler_seq": "ZYX",
               "initial_euler_deg": [60.0, -1.0, -2.0]}


def fixed_answer(mat0: np.ndarray) -> np.ndarray:
    """C(0) turned by 20" of tilt and 30' of heading (heading grows toward east)."""
    return (Rotation.from_rotvec([20 * ARCSEC, 0, 0])
            * Rotation.from_rotvec([0, 0, -30 * 60 * ARCSEC])).as_matrix() @ mat0


def check_fixed_device_score(d, live: dict, mat0: np.ndarray, answered: int | None) -> None:
    truth = np.load(d / "run" / "truth.npz")["mat_je"]
    np.testing.assert_allclose(truth, np.broadcast_to(mat0, truth.shape), atol=1e-12)
    assert json.loads((d / "live.json").read_text()) == live
    assert live["verdict"] == "answered"
    assert live["answers"] > 20 and (answered is None or live["answers"] == answered)
    series = np.load(d / "live.npz")
    np.testing.assert_allclose(series["answer.vertical_arcsec"], 20.0, atol=0.02)
    np.testing.assert_allclose(series["answer.azimuth_arcmin"], 30.0, atol=0.01)
    assert live["last"]["sigma_azimuth_arcmin"] == pytest.approx(20.0, abs=0.01)
    assert live["within_3_sigma"] == {"vertical": 1.0, "azimuth": 1.0}
    assert live["time_to_10_arcmin_s"] is None  # 30' never gets within 10'
    assert live["missing_answers"] == 0


@pytest.mark.socketcan
@pytest.mark.slow
def test_an_external_device_process_is_scored_on_socketcan(vcan, tmp_path):
    """The device is its own process on the real bus, the world paced in real time."""
    mat0 = Rotation.from_euler("ZYX", EARTH_FIXED["initial_euler_deg"], degrees=True).as_matrix()
    np.save(tmp_path / "answer.npy", fixed_answer(mat0))
    dev = subprocess.Popen([sys.executable, str(ROOT / "tests" / "fixed_device.py"),
                            "socketcan", vcan, str(tmp_path / "answer.npy"), "20"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "listening" in dev.stdout.readline()
        run = run_hil(PAPER, interface="socketcan", channel=vcan, duration=8.0,
                      directory=tmp_path / "r", dut="external", batch=False,
                      overrides=EARTH_FIXED)
    finally:
        dev.terminate()
        dev.wait(10)
    assert run.meta["stream"]["elapsed_s"] >= 8.0  # real time
    check_fixed_device_score(tmp_path / "r", run.live, mat0, None)


@pytest.mark.slow
def test_a_device_that_never_answers_ends_the_run_with_its_verdict(tmp_path):
    proc = run_cli("testbed", "hil", str(PAPER), "--duration", "2", "--dut", "external",
                   "--quiet", "--report", str(tmp_path / "r"), check=False)
    assert proc.returncode == 3, proc.stderr
    assert "device under test (external): no answer: not one navigator frame" in proc.stdout
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    assert report["live"]["verdict"] == "no answer"
    assert report["errors"]["smoothed"]["vertical_arcsec"] < 20  # the batch report is there


@pytest.mark.slow
def test_the_builtin_online_answer_ends_where_the_batch_smoothed_fit_does(tmp_path):
    run = run_hil(PAPER, duration=60.0, seed=1, directory=tmp_path)
    live = run.live
    assert live["verdict"] == "answered"
    # sample 0 is named once the 10 samples held back behind it are in
    assert live["first_answer_s"] <= 0.15 and live["first_attitude_s"] < 12.0
    assert live["decoder"]["bad_crc"] == live["decoder"]["stale"] == 0
    # ten answers a second, none missing, 0.1-0.2 s behind the stream (in process, the
    # world waits for the device: this is deterministic)
    assert live["answer_rate_hz"] == pytest.approx(10.0, abs=0.05)
    assert live["missing_answers"] == 0 and live["lost_on_the_bus"] == 0
    assert 0.1 <= live["latency_s"]["median"] <= 0.2 and live["latency_s"]["max"] <= 0.2
    last = live["last"]
    assert last["t"] == pytest.approx(60.0)
    # the last answer's attitude against the batch smoothed fit's, both at the last
    # sample: the same to half the batch's sigma
    series = np.load(tmp_path / "live.npz")
    az, pitch, roll = series["answer.angles_deg"][-1]
    mat_live = NavSolution(0, NavStatus.NAVIGATING, az, pitch, roll).mat_je
    batch = run.estimate["methods"]["smoothed"]
    mat_batch = np.array(batch["mat_je"])
    sig = batch["sigma"]
    assert vertical_error_arcsec(mat_live, mat_batch) < 0.5 * sig["vertical_arcsec"]
    assert abs(azimuth_error_arcmin(mat_live, mat_batch)) < 0.5 * sig["azimuth_arcmin"]
    # and within 3 sigma of the truth
    assert last["vertical_arcsec"] < 3 * last["sigma_vertical_arcsec"]
    assert abs(last["azimuth_arcmin"]) < 3 * last["sigma_azimuth_arcmin"]


@pytest.fixture(scope="module")
def platform_runs(tmp_path_factory):
    """Two closed-loop runs: the built-in navigator, whose frames are all lost from 45 s
    to 55 s (it holds the platform until then), and no navigator at all."""
    out = {}
    for name, dut, duration, faults in (("builtin", "builtin", 60.0, ("burst:at=45s,for=10s",)),
                                        ("none", "none", 40.0, ())):
        d = tmp_path_factory.mktemp(f"platform-{name}")
        out[name] = run_hil(PLATFORM, duration=duration, seed=0, directory=d, dut=dut,
                            batch=False, faults=faults)
    return out


def true_tilt_arcsec(run) -> tuple[np.ndarray, np.ndarray]:
    """The truth's tilt (angle of body z from up), from truth.npz: t (n,), tilt (n,)."""
    truth = np.load(run.directory / "run" / "truth.npz")
    up_in_body = truth["mat_je"][:, 2, :]  # the row of C that maps body axes to up
    tilt = np.degrees(np.arctan2(np.hypot(up_in_body[:, 0], up_in_body[:, 1]),
                                 up_in_body[:, 2])) * 3600
    return truth["t"], tilt


@pytest.mark.slow
def test_the_closed_loop_holds_the_platform_level_with_the_navigator(platform_runs):
    run = platform_runs["builtin"]
    t, tilt = true_tilt_arcsec(run)
    held = (t >= run.live["tilt"]["settle_s"]) & (t < 45.0)
    # held within 5' once settled (203-220" measured: deterministic in process), and
    # the navigator answered within its sigma all along while the loop acted on it
    assert tilt[held].max() < 300
    d = np.load(run.directory / "live.npz")
    ct, engaged = d["control.t"], d["control.engaged"]
    assert engaged[(ct >= 10.5) & (ct < 45)].all()
    assert run.live["within_3_sigma"] == {"vertical": 1.0, "azimuth": 1.0}


@pytest.mark.slow
def test_without_a_navigator_the_controller_falls_back_and_the_platform_drifts(platform_runs):
    run = platform_runs["none"]
    assert run.live["verdict"] == "no answer"
    assert run.live["tilt"]["engaged_fraction"] == 0.0
    t, tilt = true_tilt_arcsec(run)
    after = t >= run.live["tilt"]["settle_s"]
    assert run.live["tilt"]["max_deg_after_settle"] * 3600 == pytest.approx(tilt[after].max())
    assert tilt[after].max() > 0.5 * 3600  # far past 300"


@pytest.mark.slow
def test_when_the_navigator_stops_answering_the_controller_falls_back(platform_runs):
    """Every frame lost from 45 s to 55 s: the navigator has nothing to answer about."""
    run = platform_runs["builtin"]
    d = np.load(run.directory / "live.npz")
    ct, engaged = d["control.t"], d["control.engaged"]
    # passive once its newest attitude is older than 1 s (level_timeout_s)
    assert not engaged[(ct >= 46.1) & (ct < 55)].any()
    t, tilt = true_tilt_arcsec(run)
    assert tilt[(t >= 46) & (t < 56)].max() > 300  # the waves take over
    # no answer names a sample inside the outage
    answered = d["answer.t"][np.isfinite(d["answer.azimuth_arcmin"])]
    assert not np.any((answered > 45.0) & (answered < 55.0))
    # a gap of 10 s is more than it bridges: after it, it says fault at its rate (10 Hz)
    after = d["answer.t"] >= 56.0
    assert (d["answer.status"][after] == NavStatus.FAULT).all()
    assert np.count_nonzero(after) >= 35
