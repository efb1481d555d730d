"""Ctrl-C (SIGINT) and SIGTERM mid-run keep what ran, cut at one sample, marked incomplete.

Each test starts a command as a subprocess, waits until it has streamed some samples
(its traffic log, written under a temporary name, has grown), sends the signal, and
checks the exit status (130 / 143), the one line on stderr, and the files: the
readings, the truth, the live score and the traffic log end with the same sample, and
every record says ``complete: false``. The oracle of the cut is the traffic log itself,
decoded by python-can and the codec: its SYNC frames are samples ``0 .. n - 1``.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import numpy as np
import pytest
from _support import ROOT

from gradnav.bus.profiles import get_profile
from gradnav.record import RunRecord, read_npz

PAPER = str(ROOT / "models" / "paper1993.xml")
SIGNALS = [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")]


def _start(*args: str, cwd: Path) -> subprocess.Popen:
    exe = Path(sys.executable).with_name(args[0])
    return subprocess.Popen([str(exe), *args[1:]], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, cwd=cwd)


def _wait_for_log(proc: subprocess.Popen, folder: Path, lines: int, timeout: float = 180) -> None:
    """Until the log being written in ``folder`` (``.<name>.<id>.tmp.log``) has ``lines``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()[1]
        for tmp in folder.glob(".*.tmp.log"):
            try:
                if tmp.read_bytes().count(b"\n") >= lines:
                    return
            except FileNotFoundError:
                pass
        time.sleep(0.2)
    proc.kill()
    raise AssertionError(f"no log of {lines} lines in {folder} within {timeout} s")


def _stop(proc: subprocess.Popen, signum: int) -> tuple[int, list[str]]:
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err.strip().splitlines()


def _sync_indices(log: Path) -> list[int]:
    """The sample index of every SYNC frame of a log, decoded by the codec."""
    profile = get_profile("classic")
    sync_id = profile.frames.sync.frame_id
    return [profile.codec.decode(m).index for m in can.LogReader(str(log))
            if m.arbitration_id == sync_id]


def _check_log_cut(log: Path, n: int) -> None:
    """A whole log (every line whole) of samples 0 .. n - 1: 13 frames each."""
    text = log.read_text()
    assert text.endswith("\n")
    assert _sync_indices(log) == list(range(n))
    frames = list(can.LogReader(str(log)))
    readings = [m for m in frames if m.arbitration_id != get_profile("classic").frames.sync.frame_id
                and m.arbitration_id < 0x200]  # the readings, not the navigator's answers
    assert len(readings) == 12 * n


@pytest.mark.slow
@pytest.mark.parametrize("signum, status, word", SIGNALS)
def test_hil_keeps_what_ran_cut_at_one_sample(tmp_path, signum, status, word):
    rep = tmp_path / "rep"
    proc = _start("testbed", "hil", PAPER, "--duration", "300", "--quiet", "--report",
                  str(rep), cwd=tmp_path)
    _wait_for_log(proc, rep, 13 * 300)
    code, err = _stop(proc, signum)
    assert code == status, err
    assert len(err) == 1 and err[0].startswith(f"testbed hil: {word}: after "), err
    meta = json.loads((rep / "meta.json").read_text())
    n, total = meta["samples_of_planned"]
    assert meta["complete"] is False and total == 30001 and 300 <= n < total
    assert f"after {n} of {total} samples" in err[0]
    # the readings and the truth: the same n samples, the record marked incomplete
    rec = RunRecord.from_dir(rep / "run")
    assert not rec.complete and rec.meta["samples_of_planned"] == [n, total]
    assert len(rec.t) == len(rec.specific_force) == len(rec.truth["mat_je"]) == n
    # the live score: up to the same sample
    live = json.loads((rep / "live.json").read_text())
    assert live["complete"] is False and live["samples_of_planned"] == [n, total]
    series = read_npz(rep / "live.npz")
    assert len(series["truth.t"]) == n
    h = 0.01
    assert len(series["answer.t"]) > 0 and np.all(series["answer.t"] < n * h)
    # the traffic log: whole lines, samples 0 .. n - 1 and nothing after
    _check_log_cut(rep / "traffic.log", n)
    assert not (rep / "estimate.json").exists()  # no estimate presented for a partial run
    assert not [p for p in rep.rglob(".*") if ".tmp" in p.name]


@pytest.mark.slow
@pytest.mark.parametrize("signum, status, word", SIGNALS)
def test_run_keeps_what_ran_cut_at_one_sample(tmp_path, signum, status, word):
    out, log = tmp_path / "out", tmp_path / "t.log"
    proc = _start("testbed", "run", PAPER, "--duration", "120", "-i", "virtual", "-c",
                  f"interrupt-{signum}", "--pace", "realtime", "--out", str(out), "--log",
                  str(log), cwd=tmp_path)
    _wait_for_log(proc, tmp_path, 13 * 100)
    code, err = _stop(proc, signum)
    assert code == status, err
    assert len(err) == 1 and err[0].startswith(f"testbed run: {word}: after "), err
    rec = RunRecord.from_dir(out)
    n, total = rec.meta["samples_of_planned"]
    assert not rec.complete and total == 12001 and 100 <= n < total
    assert f"after {n} of {total} samples" in err[0]
    assert len(rec.t) == len(rec.truth["mat_je"]) == n
    _check_log_cut(log, n)
    # the readings are those the log carries, sample by sample (the codec's oracle)
    profile = get_profile("classic")
    frames = list(can.LogReader(str(log)))
    rx_first = profile.codec.decode(frames[1], profile.frames, index=0)
    q = profile.codec.quantize(rec.specific_force[0])[0]
    nm, axis = rx_first.layout.newtonmeter, rx_first.layout.axes[0]
    assert rx_first.values[0] == q[nm, axis]
