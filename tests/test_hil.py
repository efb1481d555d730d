"""``testbed hil``: scenario to report over a CAN bus, checked against the truth.

The report's numbers are checked with an independent reading of the truth files
(the attitude error from the matrices themselves), not with the estimator's own error code.
"""

import hashlib
import json
from types import SimpleNamespace

import can
import numpy as np
import pytest
from _support import ROOT, run_cli

from gradnav.bus.navframes import NavEncoder
from gradnav.bus.profiles import get_profile
from gradnav.solution import NavSolution, NavStatus
from testbed.hil.exchange import Exchange

PAPER = ROOT / "models" / "paper1993.xml"
PLOTS = ("attitude_error.png", "convergence.png", "eigen_gaps.png", "bus_health.png")


def check_report(d, duration: float, interface: str, seed: int) -> dict:
    report = json.loads((d / "report.json").read_text())
    truth = np.load(d / "run" / "truth.npz")
    n = int(round(duration / 0.01)) + 1
    assert report["n_samples"] == n
    # Run metadata.
    meta = report["run"]
    assert meta["seed"] == seed and meta["interface"] == interface
    assert meta["scenario_sha256"] == hashlib.sha256(PAPER.read_bytes()).hexdigest()
    assert meta["versions"]["mujoco"] and meta["versions"]["gradnav"]
    assert meta["wall_time_s"] > 0
    # Every frame arrived and was used: 13 classic frames per sample.
    h = report["health"]
    assert h["received"] == h["used"] == 13 * n and h["missing_samples"] == 0
    # The attitude at the end of the record, against the truth: the error rotation's
    # tilt (angle of the up axis) and the heading difference of body x (east, north).
    c_est = np.array(report["mat_je"])
    c_true = truth["mat_je"][n - 1]
    d_c = c_est @ c_true.T
    up = d_c @ [0, 0, 1.0]
    vertical = np.degrees(np.arccos(np.clip(up[2], -1, 1))) * 3600
    heading = [np.arctan2(c[0, 0], c[1, 0]) for c in (c_est, c_true)]
    azimuth = abs(np.degrees(np.angle(np.exp(1j * (heading[0] - heading[1]))))) * 60
    # The primary method (whole record or smoothed) on a 30 s record: the whole record's
    # noise limit is ~sqrt(150/30) x 1.2' = 2.7'.
    assert vertical < 2.0 and azimuth < 10.0, (vertical, azimuth)
    primary = report["errors"][report["method"]]
    assert primary["vertical_arcsec"] == pytest.approx(vertical, abs=0.01)
    assert abs(primary["azimuth_arcmin"]) == pytest.approx(azimuth, abs=0.01)
    assert np.abs(np.array(report["delta_omega0"]) - truth["delta_omega0"]).max() < 1e-9
    assert np.abs(np.array(report["rho"]) - truth["rho"]).max() < 1e-7
    # The paper's method at its orders of magnitude.
    paper = report["errors"]["paper"]
    assert np.abs(paper["delta_omega0"]).max() < 1e-9 and np.abs(paper["rho_m"]).max() < 1e-7
    assert paper["vertical_arcsec"] < 10
    # The report's files.
    for name in PLOTS:
        assert (d / name).stat().st_size > 20_000, name
    assert (d / "traffic.log").stat().st_size > 0
    return report


@pytest.mark.slow
def test_hil_on_the_virtual_bus(tmp_path):
    out = tmp_path / "report"
    proc = run_cli("testbed", "hil", str(PAPER), "--duration", "30", "--seed", "3",
                   "--report", str(out), "--quiet")
    report = check_report(out, 30.0, "virtual", 3)
    # The closing table names each quantity with the paper's figure beside it.
    for needle in ("Δω0 x [s⁻¹]", "ρ1 [m]", "~1e-10 s^-1", "units of arcmin", "report written"):
        assert needle in proc.stdout, needle
    # The traffic log is a candump log that a second, independent receiver reads back
    # whole: the same frames and samples the navigator's own receiver counted live.
    run_cli("gradnav", "listen", "--log", str(out / "traffic.log"), "--quiet",
            "--json", str(tmp_path / "rx.json"))
    replay = json.loads((tmp_path / "rx.json").read_text())["stats"]
    live = report["health"]
    assert replay["samples"] == 3001 and replay["missing_samples"] == 0
    assert replay["received"] == replay["used"] == live["received"] == 13 * 3001
    assert replay["first_index"] == 0 and replay["last_index"] == 3000
    # ... and every frame the device under test sent: 8 per answer
    assert replay["navigator_frames"] == 8 * report["live"]["answers"] > 0
    assert report["live"]["expected_answers"] == 301


@pytest.mark.socketcan
@pytest.mark.slow
def test_hil_on_socketcan_in_separate_processes(vcan, tmp_path):
    out = tmp_path / "report"
    run_cli("testbed", "hil", str(PAPER), "-i", "socketcan", "-c", vcan, "--duration", "30",
            "--seed", "3", "--report", str(out), "--quiet")
    report = check_report(out, 30.0, "socketcan", 3)
    # Real-time pace: the run took at least the simulated time.
    assert report["run"]["stream"]["elapsed_s"] >= 30.0
    # The built-in navigator answered live from its own process (gradnav navigate),
    # every 0.1 s, within its sigma of the truth at the end.
    live = report["live"]
    nav = json.loads((out / "navigate.json").read_text())
    assert live["verdict"] == "answered" and live["dut"] == "builtin"
    assert nav["answers"] == live["answers"] >= 0.85 * live["expected_answers"]
    assert live["decoder"]["bad_crc"] == 0
    # the start-up fit runs on the first 10 s, in the background: the navigator answers
    # (initialising) about the newest sample meanwhile, and its first attitude names the
    # newest sample once the fit is done, which on the guest's one CPU, shared with the
    # streamer and the batch navigator, took up to 2.4 s (12.43 s measured): a bound on
    # the navigator, not on the host's load
    series = np.load(out / "live.npz")
    first = np.flatnonzero(np.isfinite(series["answer.azimuth_arcmin"]))[0]
    assert 10.0 <= series["answer.t"][first] < 12.5
    assert live["first_attitude_s"] < 16.0
    last = live["last"]
    assert last["t"] > 29.5 and last["vertical_arcsec"] < 3 * last["sigma_vertical_arcsec"]
    assert abs(last["azimuth_arcmin"]) < 3 * last["sigma_azimuth_arcmin"]
    # its answers name a recent sample: the latency in sample time, which the navigator
    # controls (its blocks and hold: 0.14 s median, 0.19 s max in the guest), within the
    # acceptance suite's 0.3 s; the wall clock's (0.46 s and 0.57 s median in two guest
    # runs, on one CPU shared with the world and the batch navigator) measures the host,
    # and the acceptance bench judges it only where the world kept real time
    assert live["latency_s"]["median"] < 0.3, (live["latency_s"], live["latency_wall_s"])
    assert live["latency_wall_s"]["median"] is not None
    assert (out / "live_error.png").stat().st_size > 20_000


def test_an_answer_about_a_sample_whose_sync_was_lost_is_not_ahead_of_data():
    """The scorer's ahead-of-data oracle on a virtual bus, frames in a known order.

    Sample 7's SYNC is lost: its readings went out before sample 8's SYNC, so an answer
    about 7 sent after that SYNC is not ahead of its data (it counted as ahead: data_out
    was never set); an answer about 12 sent before 12's last reading frame is ahead.
    """
    profile = get_profile("classic")
    n = 20
    world = SimpleNamespace(t=np.arange(n) * 0.01, sample_step=0.01,
                            mat_je=lambda k: np.eye(3), params={"controller": "none"})
    ctrl = SimpleNamespace(acts=False, observe=lambda *a: None, step=lambda *a: None)
    ex = Exchange(world, ctrl, profile, 10.0)
    tx = can.Bus(interface="virtual", channel="ahead-oracle")
    rx = can.Bus(interface="virtual", channel="ahead-oracle")
    ex.listen(rx)
    enc = NavEncoder(profile)

    def answer(k: int) -> None:
        sol = NavSolution.from_mat_je(k, NavStatus.NAVIGATING, np.eye(3),
                                      sigma_vertical_arcsec=1.0, sigma_azimuth_arcmin=1.0)
        for msg in enc.encode(sol):
            tx.send(msg)

    try:
        for k in range(n):
            frames = profile.codec.encode_sample(k, np.full((4, 3), 9.8), profile.frames)
            if k == 7:
                frames = frames[1:]  # the SYNC lost
            if k == 12:
                tx.send(frames[0])
                answer(12)  # before its readings
                frames = frames[1:]
            for msg in frames:
                tx.send(msg)
            if k == 8:
                answer(7)  # after sample 8's SYNC
            ex.k = k
            ex.drain()
        s = ex.score.series()
    finally:
        tx.shutdown()
        rx.shutdown()
    ahead = dict(zip((s["t"] / 0.01).round().astype(int).tolist(), s["ahead"].tolist(),
                     strict=True))
    assert ahead == {7: False, 12: True}
