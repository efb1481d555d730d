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

from testbed.hil import run_hil

PAPER = ROOT / "models" / "paper1993.xml"
PLATFORM = ROOT / "models" / "level_platform.xml"
ARCSEC = np.pi / 180 / 3600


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


def test_a_device_that_never_answers_ends_the_run_with_its_verdict(tmp_path):
    proc = run_cli("testbed", "hil", str(PAPER), "--duration", "2", "--dut", "external",
                   "--quiet", "--report", str(tmp_path / "r"), check=False)
    assert proc.returncode == 3, proc.stderr
    assert "device under test (external): no answer: not one navigator frame" in proc.stdout
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    assert report["live"]["verdict"] == "no answer"
    assert report["errors"]["smoothed"]["vertical_arcsec"] < 20  # the batch report is there


def test_the_builtin_online_answer_ends_where_the_batch_smoothed_fit_does(tmp_path):
    run = run_hil(PAPER, duration=60.0, seed=1, directory=tmp_path)
    live = run.live
    assert live["verdict"] == "answered"
    assert live["first_answer_s"] < 0.1 and live["first_attitude_s"] < 12.0
    assert live["decoder"]["bad_crc"] == live["decoder"]["stale"] == 0
    last = live["last"]
    assert last["t"] == pytest.approx(60.0)
    batch = run.estimate["errors"]["smoothed"]
    sig = run.estimate["methods"]["smoothed"]["sigma"]
    # the same answer, to half a sigma (the batch's), and within 3 sigma of the truth
    assert abs(last["vertical_arcsec"] - batch["vertical_arcsec"]) < 0.5 * sig["vertical_arcsec"]
    assert abs(last["azimuth_arcmin"] - batch["azimuth_arcmin"]) < 0.5 * sig["azimuth_arcmin"]
    assert last["vertical_arcsec"] < 3 * last["sigma_vertical_arcsec"]
    assert abs(last["azimuth_arcmin"]) < 3 * last["sigma_azimuth_arcmin"]
    assert live["missing_answers"] <= 0.15 * live["expected_answers"]
    assert (tmp_path / "live.npz").exists()


@pytest.fixture(scope="module")
def platform_runs(tmp_path_factory):
    out = {}
    for dut in ("builtin", "none"):
        d = tmp_path_factory.mktemp(f"platform-{dut}")
        out[dut] = run_hil(PLATFORM, duration=60.0, seed=0, directory=d, dut=dut, batch=False)
    return out


def test_the_closed_loop_holds_the_platform_level_with_the_navigator(platform_runs):
    run = platform_runs["builtin"]
    tilt = run.live["tilt"]
    truth = np.load(run.directory / "run" / "truth.npz")
    t, mat = truth["t"], truth["mat_je"]
    true_tilt = np.degrees(np.arccos(np.clip(mat[:, 2, 2], -1, 1)))
    after = t >= tilt["settle_s"]
    assert tilt["max_deg_after_settle"] == pytest.approx(true_tilt[after].max())
    # held within 10' once settled; the navigator answered (the controller engaged)
    assert true_tilt[after].max() < 10 / 60
    assert tilt["engaged_fraction"] > 0.5


def test_without_a_navigator_the_controller_falls_back_and_the_platform_drifts(platform_runs):
    run = platform_runs["none"]
    assert run.live["verdict"] == "no answer"
    assert run.live["tilt"]["engaged_fraction"] == 0.0
    # the waves tilt it far past the closed loop's bound
    assert run.live["tilt"]["max_deg_after_settle"] > 0.5
