"""Every command in the README runs, so the README cannot go stale.

The README's ``console`` blocks hold ``$ `` command lines. By the block's tag:

``console``
    run here, in a scratch folder holding the repository's ``models/``;
``console vcan``
    need a real SocketCAN ``vcan0``: run by a ``socketcan`` test (on this kernel or in
    the user-mode Linux guest of tests/test_socketcan.py);
``console setup``
    the commands that bring up ``vcan0`` on a normal Linux box: run in the guest too,
    on a fresh interface name (the guest's ``vcan0`` exists already);
``console make``
    ``make demo`` and ``make test``: CI itself runs ``make test``; here each target is
    dry-run (``make -n``) and ``demo`` must be the HIL run of the paper's scenario.
"""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from _support import ROOT

README = (ROOT / "README.md").read_text()
BLOCK = re.compile(r"^```console ?(\w*)\n(.*?)^```", re.S | re.M)
BIN = Path(sys.executable).parent


def blocks(tag: str) -> list[list[str]]:
    out = [[line[2:] for line in body.splitlines() if line.startswith("$ ")]
           for kind, body in BLOCK.findall(README) if kind == tag]
    assert out, f"the README has no ```console {tag} block"
    return out


def run_block(cmds: list[str], cwd: Path, timeout: float = 600) -> None:
    (cwd / "models").exists() or (cwd / "models").symlink_to(ROOT / "models")
    script = "set -euo pipefail\n" + "\n".join(cmds) + "\n"
    env = {**os.environ, "PATH": f"{BIN}:{os.environ['PATH']}"}
    proc = subprocess.run(["bash", "-c", script], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)
    assert proc.returncode == 0, f"README block failed:\n{script}\n{proc.stdout[-3000:]}\n" \
                                 f"{proc.stderr[-3000:]}"


def test_every_tag_is_known():
    assert {kind for kind, _ in BLOCK.findall(README)} <= {"", "vcan", "setup", "make"}


@pytest.mark.slow
def test_readme_commands_run(tmp_path):
    for cmds in blocks(""):
        run_block(cmds, tmp_path)


def test_readme_make_targets():
    cmds = [c for block in blocks("make") for c in block]
    assert cmds == ["make demo", "make test"]
    for cmd in cmds:
        proc = subprocess.run([*cmd.split(), "-n"], cwd=ROOT, capture_output=True, text=True,
                              timeout=60)
        assert proc.returncode == 0, proc.stderr
    dry = subprocess.run(["make", "-n", "demo"], cwd=ROOT, capture_output=True, text=True)
    assert "testbed hil models/paper1993.xml --report" in dry.stdout


@pytest.mark.socketcan
def test_readme_vcan_setup_commands(vcan, tmp_path):
    if os.geteuid() != 0:
        pytest.skip("bringing up an interface needs root")
    # On a fresh name: the same commands, minus sudo (we are root in the guest).
    (cmds,) = blocks("setup")
    fresh = [c.replace("sudo ", "").replace("vcan0", "vcan5") for c in cmds]
    try:
        run_block(fresh, tmp_path, timeout=60)
        link = subprocess.run(["ip", "-d", "link", "show", "vcan5"], capture_output=True,
                              text=True)
        assert "mtu 72" in link.stdout and "UP" in link.stdout, link.stdout
    finally:
        subprocess.run(["ip", "link", "delete", "vcan5"], capture_output=True)


@pytest.mark.socketcan
@pytest.mark.slow
def test_readme_vcan_commands(vcan, tmp_path):
    assert vcan == "vcan0"  # the README speaks of vcan0
    for cmds in blocks("vcan"):
        run_block(cmds, tmp_path)
    # What the blocks promise: the HIL report, the navigator's estimate, and each
    # player's replay received whole (5 s at 100 Hz).
    assert (tmp_path / "hil-vcan" / "report.json").is_file()
    # the device started by hand was scored as the device under test
    live = json.loads((tmp_path / "dut-vcan" / "live.json").read_text())
    assert live["dut"] == "external" and live["verdict"] == "answered", live
    assert json.loads((tmp_path / "navigate.json").read_text())["answers"] >= live["answers"]
    est = json.loads((tmp_path / "estimate.json").read_text())
    assert est["n_samples"] == 1201 and "errors" in est
    for name in ("by-canplayer.json", "by-python-can.json"):
        st = json.loads((tmp_path / name).read_text())["stats"]
        assert st["samples"] == 501 and st["missing_samples"] == 0, name
        assert st["received"] == st["used"], name
