"""``testbed vcan -- COMMAND``: any command with a real vcan0, here or in the UML guest.

Where this kernel has no CAN (as on our CI machines) the first two tests boot the
user-mode Linux guest, once each; the others check the command's own logic in process,
with the route chosen for them.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

import testbed.socketcan_uml as uml
from testbed.cli import main
from testbed.socketcan_uml import UMLError

BIN = Path(sys.executable).parent

#: Sends a navigator answer as classic frames and as one CAN FD frame on vcan0 and
#: decodes what a second socket receives; says where it ran.
PROBE = '''
import os, sys
import can
import numpy as np
from gradnav.bus.navframes import NavDecoder, NavEncoder
from gradnav.solution import NavSolution, NavStatus

sol = NavSolution(123456, NavStatus.NAVIGATING, 123.4567891, -1.25, 33.3, 0.05, 1.5,
                  rate=np.array([1e-3, -7.2921e-5, 0.25]))
print("cwd", os.getcwd())
print("to stderr", file=sys.stderr)
with can.Bus(interface="socketcan", channel="vcan0", fd=True) as rx, \\
        can.Bus(interface="socketcan", channel="vcan0", fd=True) as tx:
    for name in ("classic", "fd"):
        enc, dec = NavEncoder(name), NavDecoder(name)
        for msg in enc.encode(sol):
            tx.send(msg)
        got = None
        while got is None:
            msg = rx.recv(10)
            assert msg is not None, "nothing received on vcan0"
            got = dec.feed(msg)
        want = enc.quantize(sol)
        same = (got.sample, got.status, got.azimuth_deg, got.pitch_deg, got.roll_deg,
                got.sigma_vertical_arcsec, got.sigma_azimuth_arcmin, *got.rate) == (
                want.sample, want.status, want.azimuth_deg, want.pitch_deg, want.roll_deg,
                want.sigma_vertical_arcsec, want.sigma_azimuth_arcmin, *want.rate)
        print(name, "frames", dec.stats["frames"], "fd", msg.is_fd, "same", same)
'''


def _vcan(*argv: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / "testbed"), "vcan", *argv], capture_output=True,
                          text=True, cwd=cwd, timeout=900)


@pytest.mark.slow
def test_command_gets_a_real_vcan0(tmp_path):
    (tmp_path / "probe.py").write_text(PROBE)
    proc = _vcan("--", "sh", "-c", f"ip -details link show vcan0 && {BIN / 'python'} probe.py",
                 cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout
    assert re.search(r"vcan0: <[^>]*\bUP\b[^>]*> mtu 72 ", out), out  # up, CAN FD
    assert re.search(r"link/can .*\n\s+vcan ", out), out  # a vcan link
    assert f"cwd {tmp_path}\n" in out  # the working directory is kept
    assert "classic frames 8 fd False same True" in out
    assert "fd frames 1 fd True same True" in out
    assert "to stderr" in proc.stderr and "to stderr" not in out


@pytest.mark.slow
def test_exit_status_and_both_streams_pass_through(tmp_path):
    proc = _vcan("--", "sh", "-c", "echo out; echo err >&2; exit 3", cwd=tmp_path)
    assert (proc.returncode, proc.stdout, proc.stderr.strip().splitlines()[-1:]) == (
        3, "out\n", ["err"])


# ------------------------------------------------- in process: the route is given


@pytest.fixture
def here(monkeypatch):
    """This kernel 'has' vcan0: the command runs directly."""
    monkeypatch.setattr(uml, "available_vcan", lambda *a, **k: "vcan0")
    monkeypatch.setattr(uml, "run_in_uml", lambda *a, **k: pytest.fail("guest booted"))


def test_direct_route_passes_status_signals_and_timeouts(here, capfd, tmp_path):
    assert main(["vcan", "--", "sh", "-c", "exit 7"]) == 7
    assert main(["vcan", "sh", "-c", "echo hi"]) == 0  # "--" may be left out
    assert capfd.readouterr().out == "hi\n"
    assert main(["vcan", "--", "sh", "-c", "kill -TERM $$"]) == 128 + 15
    assert main(["vcan", "--timeout", "0.3", "--", "sleep", "30"]) == 124
    assert capfd.readouterr().err == "testbed vcan: sleep: timed out after 0.3 s\n"
    assert main(["vcan", "--", str(tmp_path / "nope")]) == 127
    assert capfd.readouterr().err == f"testbed vcan: {tmp_path / 'nope'}: command not found\n"


def test_guest_route_and_its_failure_are_one_line(monkeypatch, capfd):
    calls = []

    def fake(argv, timeout, env=None, **kw):
        calls.append((argv, timeout, kw))
        return subprocess.CompletedProcess(argv, 5, b"", b"")

    monkeypatch.setattr(uml, "available_vcan", lambda *a, **k: None)
    monkeypatch.setattr(uml, "in_uml_guest", lambda: False)
    monkeypatch.setattr(uml, "run_in_uml", fake)
    assert main(["vcan", "--timeout", "60", "--", "candump", "vcan0"]) == 5
    (argv, timeout, kw), = calls
    assert argv == ["candump", "vcan0"] and timeout == 60
    assert kw["stream"] is True and Path(kw["cwd"]) == Path.cwd()

    def broken(*a, **k):
        raise UMLError("fetch.sh: cannot download user-mode-linux")

    monkeypatch.setattr(uml, "run_in_uml", broken)
    assert main(["vcan", "--", "true"]) == 2
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and err.startswith("testbed vcan: error: no vcan0: ")
    assert err.endswith("the user-mode Linux guest failed: fetch.sh: cannot download "
                        "user-mode-linux\n")


@pytest.mark.parametrize("argv, why", [(["vcan"], "no COMMAND: give it after --"),
                                       (["vcan", "--"], "no COMMAND"),
                                       (["vcan", "--timeout", "0", "--", "true"],
                                        "--timeout: must be positive")])
def test_bad_command_lines_are_one_line(here, capfd, argv, why):
    assert main(argv) == 2
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"testbed vcan: error: {why}")
