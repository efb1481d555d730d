"""``testbed verify``: external devices written from the DBC alone get the verdicts they earn.

The devices (tests/dbc_device.py) know nothing of gradnav: python-can, cantools and the
DBC's comments. Their errors are known by construction (an honest one draws them from
the sigma it states, a wrong one is 5 deg off), so each verdict has an oracle. The JUnit
XML is read back by an independent parser (junitparser), the HTML page by a real
headless browser (Debian's chromium).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import threading
import uuid
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from _support import ROOT, one_line_error, run_cli
from dbc_device import DbcDevice

from testbed.hil.loop import run_hil
from testbed.verify.report import write_junit
from testbed.verify.runner import run_suite
from testbed.verify.suite import load_suite

DBC = str(resources.files("gradnav.data").joinpath("gradnav.dbc"))
PAPER = ROOT / "models" / "paper1993.xml"
SEED, SECONDS = 1, 20

#: What a device that answers the truth within a stated sigma must meet.
EXTERNAL_SUITE = f"""
[suite]
name = "external"

[defaults]
seeds = [{SEED}]
duration = {SECONDS}

[defaults.requirements]
final_vertical = {{ max = 10 }}
final_azimuth = {{ max = 5 }}
within_3_sigma = {{ min = 0.95 }}
nees = {{ alpha = 0.001 }}
hmi = {{ max = 0 }}
availability = {{ min = 0.95, after = 1 }}
staleness = {{ max = 1 }}
rate = {{ min = 9.5 }}
latency = {{ max = 0.3 }}
ahead_of_data = {{ max = 0 }}

[[case]]
name = "paper"
scenario = "{PAPER}"
"""


@pytest.fixture(scope="module")
def truth(tmp_path_factory) -> str:
    """The truth of the suite's run (``testbed simulate`` with its seed and duration)."""
    d = tmp_path_factory.mktemp("truth")
    run_cli("testbed", "simulate", str(PAPER), "--duration", str(SECONDS), "--seed", str(SEED),
            "--out", str(d), "--quiet")
    return str(d / "truth.npz")


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    path = tmp_path_factory.mktemp("suite") / "external.toml"
    path.write_text(EXTERNAL_SUITE)
    return load_suite(path)


def _verify(suite, truth, mode, report=None):
    channel = f"dbc-device-{uuid.uuid4().hex[:8]}"
    stop = threading.Event()
    dev = DbcDevice("virtual", channel, DBC, truth, mode, stop)
    dev.start()
    try:
        result = run_suite(suite, dut="external", interface="virtual", channel=channel,
                           report=report)
    finally:
        stop.set()
        dev.join(5)
    (case,) = result.cases
    return result, {v.requirement: v for v in case.verdicts}


def _failed(verdicts) -> set[str]:
    return {k for k, v in verdicts.items() if v.verdict == "fail"}


@pytest.mark.slow
def test_an_honest_device_passes(suite, truth, tmp_path):
    result, v = _verify(suite, truth, "honest", tmp_path)
    assert result.passed, {k: (x.verdict, x.detail) for k, x in v.items()}
    assert v["hmi"].measured == 0 and v["ahead_of_data"].measured == 0
    # its errors are drawn from its sigma: the normalised errors' mean square near 1
    assert 0.6 < v["nees"].measured < 1.5
    assert v["rate"].measured == pytest.approx(10.0, abs=0.2)
    # junit.xml, read back by an independent parser: a testcase per requirement, no failure
    # start-up: an optional test dependency
    junitparser = pytest.importorskip("junitparser")
    xml = junitparser.JUnitXml.fromfile(str(write_junit(result, tmp_path / "junit.xml")))
    cases = [c for s in xml for c in s]
    assert {c.name for c in cases} == set(v)
    assert all(c.is_passed for c in cases)


@pytest.mark.slow
def test_a_confidently_wrong_device_fails_on_consistency_and_integrity(suite, truth, tmp_path):
    result, v = _verify(suite, truth, "wrong", tmp_path)
    assert not result.passed
    assert {"within_3_sigma", "nees", "hmi", "final_azimuth"} <= _failed(v)
    # 5 deg with a stated 1": every answer is hazardously misleading, 18000 sigma off
    assert v["hmi"].measured >= 190
    assert "σ too small" in v["nees"].detail
    assert v["answered"].verdict == "pass" and v["staleness"].verdict == "pass"
    junitparser = pytest.importorskip("junitparser")
    xml = junitparser.JUnitXml.fromfile(str(write_junit(result, tmp_path / "junit.xml")))
    failed = {c.name for s in xml for c in s
              if c.result and isinstance(c.result[0], junitparser.Failure)}
    assert failed == _failed(v)


@pytest.mark.slow
def test_a_device_that_stops_fails_on_staleness(suite, truth):
    _, v = _verify(suite, truth, "stop")
    assert "staleness" in _failed(v)
    assert v["staleness"].measured == pytest.approx(SECONDS - 10.0, abs=0.3)
    assert v["ahead_of_data"].verdict == "pass" and v["hmi"].verdict == "pass"


@pytest.mark.slow
def test_a_device_ahead_of_its_data_fails_on_that(suite, truth):
    _, v = _verify(suite, truth, "ahead")
    assert "ahead_of_data" in _failed(v)
    # every answer: each names a sample 0.5 s ahead of the readings it has (the last
    # ones it would name are past the end and never sent)
    assert v["ahead_of_data"].measured >= 190


@pytest.mark.slow
def test_a_device_sending_bad_crcs_is_garbage_named_as_crc_failures(truth, tmp_path):
    channel = f"dbc-device-{uuid.uuid4().hex[:8]}"
    stop = threading.Event()
    dev = DbcDevice("virtual", channel, DBC, truth, "badcrc", stop)
    dev.start()
    try:
        run = run_hil(PAPER, channel=channel, duration=SECONDS, seed=SEED, dut="external",
                      batch=False, directory=tmp_path)
    finally:
        stop.set()
        dev.join(5)
    live = run.live
    assert live["verdict"] == "garbage"
    n = dev.answered
    # its heads fail their CRC, and the 7 frames behind each are named as such
    assert live["decoder"]["bad_crc"] == n and live["decoder"]["behind_bad_head"] == 7 * n
    assert live["decoder"]["no_status"] == 0
    assert f"{n} CRC failures" in live["why"] and "behind a rejected head" in live["why"]
    # and the traffic log holds the device's frames: every one of them
    replay = tmp_path / "rx.json"
    run_cli("gradnav", "listen", "--log", str(tmp_path / "traffic.log"), "--quiet",
            "--json", str(replay))
    assert json.loads(replay.read_text())["stats"]["navigator_frames"] == 8 * n


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.slow
def test_the_report_renders_in_a_headless_browser(tmp_path):
    """A two-case suite with the built-in device: one passes, one fails a requirement no
    navigator meets (the exit status says so), and the page a browser renders shows both."""
    browser = _chromium()
    if browser is None:
        pytest.skip("chromium is not installed (apt-get install -y chromium; .ci/run does)")
    suite = tmp_path / "two.toml"
    suite.write_text(f"""
[suite]
name = "two"
[defaults]
duration = 12
[defaults.requirements]
first_attitude = {{ max = 15 }}
hmi = {{ max = 0 }}
[[case]]
name = "fine"
scenario = "{PAPER}"
[[case]]
name = "impossible"
scenario = "{PAPER}"
requirements = {{ final_azimuth = {{ max = 1e-6 }} }}
""")
    report = tmp_path / "report"
    proc = run_cli("testbed", "verify", str(suite), "--report", str(report), "--workers", "2",
                   "--quiet", check=False)
    assert proc.returncode == 3, proc.stderr
    assert "impossible" in proc.stdout and "final_azimuth" in proc.stdout
    verdicts = json.loads((report / "verdicts.json").read_text())
    assert {c["name"]: c["verdict"] for c in verdicts["cases"]} == {"fine": "pass",
                                                                    "impossible": "fail"}
    html = (report / "index.html").read_text()
    assert "src='http" not in html and "data:image/png;base64," in html  # self-contained
    profile = tmp_path / "chromium-profile"
    profile.mkdir()
    dom = subprocess.run(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
         "--no-first-run", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", f"--user-data-dir={profile}", "--dump-dom",
         (report / "index.html").as_uri()],
        capture_output=True, text=True, timeout=120)
    assert dom.returncode == 0, dom.stderr[-2000:]
    # the rendered summary table: each case's verdict in its cell
    cells = dict(re.findall(r"<td class=\"(?:pass|fail|inconclusive)\" data-case=\"([^\"]+)\">"
                            r"(pass|fail|inconclusive)</td>", dom.stdout))
    assert cells == {"fine": "pass", "impossible": "fail"}, dom.stdout[:3000]
    assert dom.stdout.count("<img") == 2


def test_a_bad_suite_is_one_line_naming_file_case_and_field(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(f"""
[[case]]
name = "x"
scenario = "{PAPER}"
requirements = {{ final_vertical = {{ most = 1 }} }}
""")
    one_line_error(run_cli("testbed", "verify", str(bad), check=False), str(bad), "case 'x'",
                   "final_vertical", "unknown key 'most'")
    bad.write_text(f"""
[[case]]
name = "x"
scenario = "{PAPER}"
faults = ["loss:rate=2"]
""")
    one_line_error(run_cli("testbed", "verify", str(bad), check=False), "case 'x'", "faults",
                   "a rate must be in [0, 1]")
    bad.write_text("""
[[case]]
name = "x"
scenario = "nowhere.xml"
""")
    one_line_error(run_cli("testbed", "verify", str(bad), check=False), "scenario",
                   "no such file")
    one_line_error(run_cli("testbed", "verify", str(ROOT / "models" / "acceptance.toml"),
                           "--cases", "nominal_paper1993,nope", check=False),
                   "--cases", "nope")
    one_line_error(run_cli("testbed", "verify", str(ROOT / "models" / "acceptance.toml"),
                           "--dut", "external", check=False), "--dut external", "-i/-c")


def test_the_acceptance_suite_loads_and_covers_what_it_claims():
    from testbed.bus.faults import KINDS

    s = load_suite(ROOT / "models" / "acceptance.toml")
    faults = {f.split(":")[0] for c in s.cases for f in c.faults}
    assert faults == set(KINDS)  # every fault kind of testbed/bus/faults.py
    models = {c.scenario.name for c in s.cases}
    # nominal on each scenario a navigator flies (a calibration table's run is not one:
    # it is gradnav calibrate's input, benchmarks/coverage.py's NOT_FLOWN)
    assert models == {p.name for p in (ROOT / "models").glob("*.xml")
                      if not p.name.startswith("calibration_")}
    assert any(c.dut_start > 0 for c in s.cases) and any(c.dut_restart for c in s.cases)
    names = {c.name for c in s.cases}
    assert {"moving_pivot", "closed_loop", "late_start", "restart"} <= names
    for c in s.cases:  # outages and frozen newtonmeters are judged on what follows them
        kinds = {f.split(":")[0] for f in c.faults}
        reqs = {r.name for r in c.requirements}
        if kinds & {"stuck", "silent"}:
            assert "reaction" in reqs, c.name
        if kinds & {"burst", "stuck", "silent", "saturate"} or c.controls_device:
            assert "recovery" in reqs, c.name


def test_the_chi_square_test_counts_correlated_answers_once():
    """On errors of known correlation (an AR(1) series, rho(k) = phi^k), the estimated
    tau matches 1 + 2 sum phi^(2k) = (1 + phi^2) / (1 - phi^2), and an honest sigma passes
    at about the test's level while a sigma half the truth fails."""
    from testbed.verify.requirements import _tau, nees_test

    rng = np.random.default_rng(3)
    phi, n = 0.9, 20000
    want = (1 + phi**2) / (1 - phi**2)
    e = rng.normal(size=(n, 3))
    z = np.empty_like(e)
    z[0] = e[0]
    for i in range(1, n):
        z[i] = phi * z[i - 1] + np.sqrt(1 - phi**2) * e[i]
    assert _tau(z) == pytest.approx(want, rel=0.15)
    passed = 0
    for seed in range(40):
        r = np.random.default_rng(100 + seed)
        e = r.normal(size=(600, 3))
        z = np.empty_like(e)
        z[0] = e[0]
        for i in range(1, len(e)):
            z[i] = phi * z[i - 1] + np.sqrt(1 - phi**2) * e[i]
        passed += nees_test(z, 0.05)["verdict"] == "pass"
        assert nees_test(2.0 * z, 0.05)["verdict"] == "fail"  # sigma half the error's
    # honest: accepted about 95 % of the time at alpha 0.05 (binomial: 40 runs)
    assert passed >= 33


def _wait_line(proc: subprocess.Popen, needle: str, timeout: float) -> None:
    found = threading.Event()

    def pump():
        for line in proc.stdout:
            if needle in line:
                found.set()

    threading.Thread(target=pump, daemon=True).start()
    if not found.wait(timeout):
        proc.kill()
        raise AssertionError(f"no {needle!r} from {proc.args}")


@pytest.mark.socketcan
@pytest.mark.slow
@pytest.mark.parametrize("mode", ["honest", "wrong"])
def test_external_devices_on_socketcan(vcan, suite, truth, tmp_path, mode):
    """The same devices as their own processes on a real vcan0, the world in real time."""
    device = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name("dbc_device.py")), "socketcan", vcan,
         DBC, truth, mode, str(SECONDS + 300)], stdout=subprocess.PIPE, text=True)
    try:
        _wait_line(device, "listening", 60)
        report = tmp_path / "report"
        proc = run_cli("testbed", "verify", str(suite.path), "--dut", "external", "-i",
                       "socketcan", "-c", vcan, "--report", str(report), "--quiet",
                       check=False)
    finally:
        device.terminate()
        device.wait(10)
    out = json.loads((report / "verdicts.json").read_text())
    (case,) = out["cases"]
    v = {x["requirement"]: x for x in case["verdicts"]}
    if mode == "honest":
        assert proc.returncode == 0, {k: (x["verdict"], x["detail"]) for k, x in v.items()}
        assert case["verdict"] == "pass"
    else:
        assert proc.returncode == 3
        failed = {k for k, x in v.items() if x["verdict"] == "fail"}
        assert {"within_3_sigma", "nees", "hmi"} <= failed, failed
        assert v["staleness"]["verdict"] == "pass" and v["answered"]["verdict"] == "pass"


def _run_data(**live):
    """A run of 101 answers (0..10 s at 10 Hz) with an attitude, errors half their sigma."""
    from testbed.verify.requirements import RunData

    t = np.arange(101) * 0.1
    s = {"t": t, "arrival_t": t + 0.05, "status": np.full(101, 2),
         "vertical_arcsec": np.full(101, 0.5), "azimuth_arcmin": np.full(101, 0.5),
         "tilt_arcsec": np.full((101, 2), 0.5 / np.sqrt(2)),
         "sigma_vertical_arcsec": np.ones(101), "sigma_azimuth_arcmin": np.ones(101)}
    base = {"verdict": "answered", "answers": 101, "streamed_s": 10.0,
            "latency_s": {"median": 0.05, "max": 0.05},
            "latency_wall_s": {"median": 0.01, "max": 0.02}}
    return RunData(live={**base, **live}, series=s, sample_step=0.01)


def test_a_wall_clock_latency_on_a_run_behind_real_time_is_never_a_pass():
    from testbed.verify.requirements import Requirement

    req = Requirement.parse("latency", {"max": 0.3, "wall_max": 0.5}, "t")
    assert req.evaluate(_run_data()).verdict == "pass"
    late = {"pacing": {"behind": True, "lateness_max_s": 1.1}}
    v = req.evaluate(_run_data(**late))
    assert v.verdict == "inconclusive" and "1.10 s behind real time" in v.detail
    slow = {**late, "latency_wall_s": {"median": 0.4, "max": 0.9}}
    assert req.evaluate(_run_data(**slow)).verdict == "fail"  # a fail stays a fail


def test_reaction_and_recovery_are_timed_from_the_fault_and_the_data_s_return():
    from testbed.verify.requirements import Requirement

    run = _run_data()
    react = Requirement.parse("reaction", {"max": 0.5}, "t")
    recover = Requirement.parse("recovery", {"max": 3.0}, "t")
    assert react.evaluate(run).verdict == "inconclusive"  # nothing froze in this run
    assert recover.evaluate(run).verdict == "inconclusive"
    run.series["status"][40:] = 3  # degraded for the answers from 4.0 s
    run.onsets = [3.8]
    v = react.evaluate(run)  # the answer for 4.0 s arrived at 4.05 s: 0.25 s
    assert v.verdict == "pass" and v.measured == pytest.approx(0.25)
    run.series["azimuth_arcmin"][50:70] = np.nan  # no attitude from 5.0 s to 6.9 s
    run.returns = [5.5]
    v = recover.evaluate(run)  # first attitude again: the answer for 7.0 s, at 7.05 s
    assert v.verdict == "pass" and v.measured == pytest.approx(1.55)
    assert v.margin == pytest.approx(3.0 - 1.55)


def test_outages_come_from_the_faults_record():
    from testbed.verify.runner import outages

    ev = [{"kind": "stuck", "sample": k} for k in range(2000, 2200)] + \
         [{"kind": "burst", "sample": k} for k in (500, 500, 501, 502)] + \
         [{"kind": "loss", "sample": 7}]
    onsets, returns = outages(ev, 0.01)
    assert onsets == [20.0]
    assert returns == pytest.approx([5.03, 22.0])
