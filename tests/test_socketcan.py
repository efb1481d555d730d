"""The data path on a real SocketCAN bus: two processes, real time, third-party tools.

On a kernel with CAN the ``socketcan`` tests run directly on ``vcan0``. On one without
(``AF_CAN`` fails with errno 97, as on our CI machines), the first test here boots the
user-mode Linux kernel of SPEC §6 and runs every ``socketcan`` test inside it, against
the guest's real ``vcan0``; a guest that cannot boot fails the test with the reason.
"""

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from _support import ROOT, cantools_decode

from testbed.socketcan_uml import available_vcan
from testbed.socketcan_uml.runner import run_in_uml

BIN = Path(sys.executable).parent
DBC = resources.files("gradnav.data").joinpath("gradnav.dbc")
PAPER = ROOT / "models" / "paper1993.xml"
SECONDS = 15
SEED = 11


@pytest.mark.guest
def test_socketcan_tests_pass_on_a_real_vcan0():
    if os.environ.get("GRADNAV_UML_GUEST") == "1":
        pytest.skip("inside the guest: the socketcan tests themselves run here")
    if available_vcan() is not None:
        pytest.skip("this kernel has vcan0: the socketcan tests ran directly")
    proc = run_in_uml(
        [str(BIN / "pytest"), "-m", "socketcan", "-p", "no:cacheprovider", "-q", "-rfEs",
         "--durations=8",
         str(ROOT / "tests")],
        timeout=1500,
        env={"GRADNAV_REQUIRE_VCAN": "1"},
        cwd=ROOT,
    )
    out = proc.stdout + proc.stderr
    print(out[-6000:])
    assert proc.returncode == 0, f"socketcan tests failed in the UML guest:\n{out[-6000:]}"
    summary = out.strip().splitlines()[-1]
    assert re.search(r"\d+ passed", summary) and "skipped" not in summary, summary


def _wait_for_line(proc: subprocess.Popen, needle: str, timeout: float) -> str:
    """Read the process's stderr until a line holds ``needle`` (keeps draining after)."""
    lines: list[str] = []
    found = threading.Event()

    def pump():
        for line in proc.stderr:
            lines.append(line)
            if needle in line:
                found.set()

    threading.Thread(target=pump, daemon=True).start()
    if not found.wait(timeout):
        proc.kill()
        raise AssertionError(f"no {needle!r} from {proc.args}: {''.join(lines)[-2000:]}")
    return "".join(lines)


@pytest.mark.socketcan
@pytest.mark.slow
def test_two_processes_stream_in_real_time_bit_exact(vcan, tmp_path):
    ref = tmp_path / "ref"
    subprocess.run([str(BIN / "testbed"), "simulate", str(PAPER), "--duration", str(SECONDS),
                    "--seed", str(SEED), "--out", str(ref), "--quiet"], check=True)
    capture = tmp_path / "capture.log"
    with open(capture, "w") as fh:
        candump = subprocess.Popen(["candump", "-L", vcan], stdout=fh)
    listener = subprocess.Popen(
        [str(BIN / "gradnav"), "listen", "-i", "socketcan", "-c", vcan, "--quiet",
         "--samples", str(tmp_path / "rx.npz"), "--json", str(tmp_path / "rx.json"),
         "--idle", "3", "--duration", str(SECONDS + 120)],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
    )
    try:
        _wait_for_line(listener, "listening on", timeout=60)
        t0 = time.monotonic()
        sender = subprocess.run(
            [str(BIN / "testbed"), "run", str(PAPER), "-i", "socketcan", "-c", vcan,
             "--duration", str(SECONDS), "--seed", str(SEED), "--out", str(tmp_path / "run")],
            capture_output=True, text=True, timeout=SECONDS + 300,
        )
        wall = time.monotonic() - t0
        assert sender.returncode == 0, sender.stderr
        assert listener.wait(timeout=60) == 0
    finally:
        listener.kill()
        candump.send_signal(signal.SIGINT)
        candump.wait(timeout=10)

    n = SECONDS * 100 + 1
    want = np.load(ref / "readings.npz")["specific_force"]
    # `testbed run --out` writes what `testbed simulate` does for the same seed.
    np.testing.assert_array_equal(np.load(tmp_path / "run" / "readings.npz")["specific_force"],
                                  want)
    rx = np.load(tmp_path / "rx.npz")
    np.testing.assert_array_equal(rx["index"], np.arange(n))
    assert rx["gaps"].shape == (0, 2)
    assert np.array_equal(rx["specific_force"].view(np.int64), want.view(np.int64))
    health = json.loads((tmp_path / "rx.json").read_text())["stats"]
    assert health["samples"] == n and health["missing_samples"] == 0
    assert health["received"] == health["used"] == 13 * n
    # Real-time pace (the default on socketcan): the sender took the simulated time.
    assert wall >= SECONDS

    # An independent consumer: candump's capture, decoded by cantools with our DBC.
    got = cantools_decode(capture, DBC, False, n)
    assert np.array_equal(got.view(np.int64), want.view(np.int64))
