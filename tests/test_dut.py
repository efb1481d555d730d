"""The live score of a device under test, on answers whose errors are known by construction.

Oracle: each answer is the truth turned by a known rotation (a tilt about a horizontal
axis, a turn about the vertical), so its vertical and azimuth errors are those angles.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gradnav.attitude import ARCMIN, ARCSEC
from gradnav.solution import NavSolution, NavStatus
from testbed.hil.dut import LiveScore

H = 0.01


def truth(k: int) -> np.ndarray:
    return Rotation.from_euler("ZYX", [10 + 0.01 * k, 2.0, -1.0], degrees=True).as_matrix()


def answer(k: int, tilt_arcsec: float, az_arcmin: float, status=NavStatus.NAVIGATING,
           sig=(1.0, 1.0)) -> NavSolution:
    # dC = C_est C_true': a turn about up by -az (heading grows toward east) and a tilt
    d = (Rotation.from_rotvec([tilt_arcsec * ARCSEC, 0, 0])
         * Rotation.from_rotvec([0, 0, -az_arcmin * ARCMIN])).as_matrix()
    return NavSolution.from_mat_je(k, status, d @ truth(k), sigma_vertical_arcsec=sig[0],
                                   sigma_azimuth_arcmin=sig[1])


def test_errors_times_latency_and_missing_answers():
    sc = LiveScore(truth, H, rate_hz=10.0)
    # initialising for 2 s (no attitude), then azimuth errors 40' -> 5' -> 0.5', answers
    # every 10 samples arriving 3 samples late; the answers for 4.0-4.9 s never come
    for k in range(0, 600, 10):
        t = k * H
        if 4.0 <= t < 5.0:
            continue
        if t < 2.0:
            sol = NavSolution(k, NavStatus.INITIALISING, 0.0, 0.0, 0.0)
        else:
            az = 40.0 if t < 3.0 else (5.0 if t < 4.5 else 0.5)
            sol = answer(k, 2.0, az, sig=(1.0, 10.0))
        sc.add(sol, k + 3, 0.0)
    sc.decoder_stats = {"frames": 999}
    s = sc.summary(6.0)
    assert s["verdict"] == "answered"
    assert s["answers"] == 50
    assert s["first_answer_s"] == pytest.approx(0.03)
    assert s["first_attitude_s"] == pytest.approx(2.03)
    assert s["time_to_10_arcmin_s"] == pytest.approx(3.03)
    assert s["time_to_1_arcmin_s"] == pytest.approx(5.03)  # 4.5 s never came: 5.0 s
    assert s["latency_s"]["median"] == pytest.approx(0.03)
    assert s["expected_answers"] == 60 and s["missing_answers"] == 10
    last = s["last"]
    assert last["t"] == pytest.approx(5.9)
    assert last["vertical_arcsec"] == pytest.approx(2.0, rel=1e-6)
    assert last["azimuth_arcmin"] == pytest.approx(0.5, rel=1e-6)
    # vertical 2" with sigma 1": within 3 sigma; azimuth 40' with sigma 10' is not (1 s of 3)
    assert s["within_3_sigma"]["vertical"] == 1.0
    assert s["within_3_sigma"]["azimuth"] == pytest.approx(20 / 30)
    assert s["status_counts"] == {"initialising": 20, "navigating": 30}


def test_a_device_that_never_answers_or_answers_garbage_gets_its_verdict():
    sc = LiveScore(truth, H)
    s = sc.summary(10.0)
    assert s["verdict"] == "no answer" and "not one navigator frame in 10.0 s" in s["why"]
    sc.decoder_stats = {"frames": 40, "bad_crc": 40}
    s = sc.summary(10.0)
    assert s["verdict"] == "garbage" and "40 navigator frames" in s["why"]
    sc.add(NavSolution(5, NavStatus.FAULT, 0.0, 0.0, 0.0), 10, 0.0)
    assert sc.summary(10.0)["verdict"] == "no attitude"


def test_an_answer_for_a_sample_not_yet_streamed_is_not_scored():
    sc = LiveScore(truth, H)
    sc.add(answer(50, 1.0, 1.0), 40, 0.0)
    assert sc.future == 1 and not sc.answers


def test_an_azimuth_that_leaves_the_mark_again_resets_its_time():
    sc = LiveScore(truth, H)
    for k, az in ((10, 20.0), (20, 5.0), (30, 12.0), (40, 4.0), (50, 3.0)):
        sc.add(answer(k, 1.0, az), k, 0.0)
    s = sc.summary(1.0)
    assert s["time_to_10_arcmin_s"] == pytest.approx(0.4)
    assert s["time_to_1_arcmin_s"] is None
