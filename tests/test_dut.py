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
    # about the horizontal axis square to body x's heading (which leaves the heading be)
    x = truth(k)[:, 0]
    axis = np.array([-x[1], x[0], 0.0]) / np.hypot(x[0], x[1])
    d = (Rotation.from_rotvec(tilt_arcsec * ARCSEC * axis)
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
    s = sc.summary(5.99)  # samples 0..599 streamed
    # the answers from 4.0 s came 1.1 s after the last one before: more than a second
    assert s["verdict"] == "stopped" and "silent for 1.10 s after t 3.93 s" in s["why"]
    assert s["longest_silence_s"] == pytest.approx(1.1)
    assert s["silence_at_end_s"] == pytest.approx(5.99 - 5.93)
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


def test_answers_due_over_20_s_are_201_and_a_device_that_stops_is_stopped():
    # due at 0.0, 0.1, ..., 20.0 s: 201; a device that answers all of them misses none
    sc = LiveScore(truth, H, rate_hz=10.0)
    for k in range(0, 2001, 10):
        sc.add(answer(k, 1.0, 1.0), k, 0.0)
    sc.decoder_stats = {"frames": 8 * 201}
    s = sc.summary(20.0)
    assert s["expected_answers"] == 201 and s["missing_answers"] == 0
    assert s["verdict"] == "answered"
    # silent from 10 s of the 20 s: stopped, however good the answers before were
    sc = LiveScore(truth, H, rate_hz=10.0)
    for k in range(0, 1001, 10):
        sc.add(answer(k, 1.0, 1.0), k, 0.0)
    sc.decoder_stats = {"frames": 8 * 101}
    s = sc.summary(20.0)
    assert s["verdict"] == "stopped" and s["silence_at_end_s"] == pytest.approx(10.0)
    assert "no answer for the last 10.00 s" in s["why"]
    assert s["expected_answers"] == 201 and s["missing_answers"] == 100


def test_hazardously_misleading_answers_make_it_inconsistent():
    sc = LiveScore(truth, H, rate_hz=10.0)
    for k in range(0, 1001, 10):
        # 5 deg of azimuth with a sigma of 1': 300 sigma
        sc.add(answer(k, 0.5, 300.0 if k >= 500 else 0.5, sig=(1.0, 1.0)), k, 0.0)
    sc.decoder_stats = {"frames": 808}
    s = sc.summary(10.0)
    assert s["hmi"] == 51 and s["verdict"] == "inconsistent"
    assert s["worst_sigma_ratio"] == pytest.approx(300, rel=1e-6)
    assert s["first_hmi_t"] == pytest.approx(5.0)


def test_an_answer_completed_before_its_data_went_out_is_ahead_of_data():
    data_out = np.full(200, np.nan)
    data_out[:101] = np.arange(101) * 1.0  # sample k's last frame on the bus at k s
    sc = LiveScore(truth, H, rate_hz=10.0, data_out=data_out)
    sc.add(answer(10, 1.0, 1.0), 10, 0.0, stamp=10.5)  # after: fine
    sc.add(answer(20, 1.0, 1.0), 20, 0.0, stamp=19.9)  # before its last reading frame
    sc.add(answer(150, 1.0, 1.0), 150, 0.0, stamp=150.0)  # its data never seen go out
    sc.add(answer(300, 1.0, 1.0), 160, 0.0)  # a sample not streamed yet
    sc.decoder_stats = {"frames": 32}
    s = sc.summary(1.99)
    assert s["ahead_of_data"] == 3 and s["future_samples"] == 1
    assert s["verdict"] == "ahead of data"
    assert list(sc.series()["ahead"]) == [False, True, True]


def test_garbage_names_the_checks_that_failed():
    sc = LiveScore(truth, H)
    sc.decoder_stats = {"frames": 160, "bad_crc": 20, "behind_bad_head": 140}
    s = sc.summary(10.0)
    assert s["verdict"] == "garbage"
    assert s["why"].endswith("140 frames behind a rejected head, 20 CRC failures")
