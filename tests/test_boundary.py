"""One error boundary, and nothing half-written (issue 16's cases, each as a new user meets it).

Every case is a command line run as a subprocess: bad input or a machine that refuses
an output is one line on stderr naming the file, field or option, exit status 2, and
no file is left half-written (a file appears whole or not at all). Outputs that cannot
be written are refused before the long work: the unwritable place is ``/sys`` (a
read-only file system: it refuses root too, as a permission test would not).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from _support import ROOT, one_line_error, run_cli

from gradnav.cliutil import dispatch
from gradnav.exceptions import OutputError
from gradnav.record import RunRecord, atomic_files, check_writable, save_npz

PAPER = str(ROOT / "models" / "paper1993.xml")
#: A folder no one may write in, root included (sysfs is read-only to file creation).
UNWRITABLE = Path("/sys")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("run") / "run"
    run_cli("testbed", "simulate", PAPER, "--duration", "20", "--out", str(d), "--quiet")
    return d


def _with_readings(run_dir: Path, dest: Path, f: np.ndarray) -> Path:
    dest.mkdir()
    for name in ("truth.npz", "nav.toml", "run.json"):
        (dest / name).write_bytes((run_dir / name).read_bytes())
    z = np.load(run_dir / "readings.npz")
    np.savez(dest / "readings.npz", t=z["t"], specific_force=f, saturated=z["saturated"])
    return dest


def test_unwritable_place_refuses_root_too():
    with pytest.raises(OSError):
        (UNWRITABLE / "probe").open("xb")


# -- bad values ------------------------------------------------------------------------

def test_readings_beyond_full_scale_name_the_file_and_sample(run_dir, tmp_path):
    f = np.load(run_dir / "readings.npz")["specific_force"] * 1e30
    d = _with_readings(run_dir, tmp_path / "big", f)
    proc = run_cli("gradnav", "estimate", "--readings", str(d), "--nav", str(d / "nav.toml"),
                   check=False)
    one_line_error(proc, f"{d / 'readings.npz'}: specific_force: sample 0", "full scale")


def test_readings_cast_to_int8_are_refused(run_dir, tmp_path):
    f = np.load(run_dir / "readings.npz")["specific_force"].astype(np.int8)
    d = _with_readings(run_dir, tmp_path / "i8", f)
    proc = run_cli("gradnav", "estimate", "--readings", str(d), "--nav", str(d / "nav.toml"),
                   check=False)
    one_line_error(proc, "gradnav estimate: error:")


def test_a_non_number_for_a_numeric_vary_names_the_override(tmp_path):
    proc = run_cli("testbed", "campaign", PAPER, "--runs", "1", "--duration", "5", "--vary",
                   "noise_std=abc", "--out", str(tmp_path / "c"), "--quiet", check=False)
    one_line_error(proc, "--vary noise_std=abc", "'noise_std'", "must be a number")
    assert not (tmp_path / "c").exists()  # refused before the store is made


@pytest.mark.parametrize("cmd", [
    ("testbed", "hil", PAPER, "--duration", "3", "--quiet"),
    ("testbed", "run", PAPER, "-i", "virtual", "-c", "boundary-bits", "--duration", "3"),
])
def test_more_bits_to_flip_than_a_frame_has(tmp_path, cmd):
    proc = run_cli(*cmd, "--fault", "bitflip:rate=0.1,bits=65", check=False, cwd=tmp_path)
    one_line_error(proc, "bitflip:rate=0.1,bits=65", "64 data bits of SYNC")


@pytest.mark.slow
@pytest.mark.parametrize("fault", ["loss:rate=0.3", "delay:rate=0.5,by=100000"])
def test_a_record_too_damaged_to_bridge_is_a_refusal(tmp_path, fault):
    proc = run_cli("testbed", "hil", PAPER, "--duration", "20", "--quiet", "--dut", "none",
                   "--fault", fault, check=False, cwd=tmp_path)
    one_line_error(proc, "samples measured", "too few to estimate anything")


def test_history_with_another_suffix_is_refused(run_dir, tmp_path):
    proc = run_cli("gradnav", "estimate", "--readings", str(run_dir), "--nav",
                   str(run_dir / "nav.toml"), "--history", str(tmp_path / "hist.dat"),
                   check=False)
    one_line_error(proc, f"--history {tmp_path / 'hist.dat'}: must end in .npz")
    assert list(tmp_path.iterdir()) == []


# -- outputs that cannot be written ------------------------------------------------------

@pytest.mark.parametrize("cmd, option", [
    (("gradnav", "estimate", "--readings", "{run}", "--nav", "{run}/nav.toml", "--json",
      "{bad}/x.json"), "--json"),
    (("gradnav", "estimate", "--readings", "{run}", "--nav", "{run}/nav.toml", "--history",
      "{bad}/h.npz"), "--history"),
    (("testbed", "hil", PAPER, "--duration", "5", "--quiet", "--report", "{bad}/rep"),
     "--report"),
    (("testbed", "simulate", PAPER, "--duration", "5", "--quiet", "--out", "{bad}/sim"),
     "--out"),
    (("testbed", "run", PAPER, "--duration", "5", "-i", "virtual", "-c", "x", "--out",
      "{bad}/o"), "--out"),
    (("testbed", "run", PAPER, "--duration", "5", "-i", "virtual", "-c", "x", "--log",
      "{bad}/t.log"), "--log"),
    (("testbed", "campaign", PAPER, "--runs", "1", "--duration", "5", "--quiet", "--out",
      "{bad}/camp"), "--out"),
    (("gradnav", "listen", "--log", "{run}/nav.toml", "--json", "{bad}/rx.json"), "--json"),
    (("gradnav", "paper-table", "--runs", "{run}", "--json", "{bad}/t.json"), "--json"),
])
def test_an_unwritable_output_is_one_line_before_the_work(run_dir, tmp_path, cmd, option):
    args = [a.format(run=run_dir, bad=UNWRITABLE) for a in cmd]
    t0 = time.monotonic()
    proc = run_cli(*args, check=False, cwd=tmp_path)
    line = one_line_error(proc)
    if option is not None:
        assert option in line and str(UNWRITABLE) in line, line
    # refused before the long work: no simulation, no estimate (start-up only)
    assert time.monotonic() - t0 < 30


def test_a_full_device_is_one_line(run_dir):
    proc = run_cli("gradnav", "estimate", "--readings", str(run_dir), "--nav",
                   str(run_dir / "nav.toml"), "--json", "/dev/full", check=False)
    one_line_error(proc, "/dev/full: cannot write: No space left on device")


def _limited(limit_bytes: int):
    def pre() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return pre


def _run_limited(tmp_path: Path, limit: int, *args: str) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name(args[0])
    return subprocess.run([str(exe), *args[1:]], capture_output=True, text=True, cwd=tmp_path,
                          timeout=600, preexec_fn=_limited(limit))


def test_a_file_size_limit_leaves_no_half_written_record(tmp_path):
    """``ulimit -f 200``: EFBIG was a traceback, a truncated truth.npz beside a whole
    readings.npz and no nav.toml. Now: one line, and the run directory holds none of
    its four files (they are renamed into place together)."""
    out = tmp_path / "ul"
    proc = _run_limited(tmp_path, 200 * 1024, "testbed", "simulate", PAPER, "--duration", "60",
                        "--out", str(out), "--quiet")
    one_line_error(proc, "cannot write: File too large")
    assert not out.exists() or list(out.iterdir()) == []


@pytest.mark.slow
def test_a_file_size_limit_on_hil_leaves_no_cut_log(tmp_path):
    rep = tmp_path / "rep"
    proc = _run_limited(tmp_path, 200 * 1024, "testbed", "hil", PAPER, "--duration", "30",
                        "--quiet", "--dut", "none", "--report", str(rep))
    one_line_error(proc, "traffic.log: cannot write: File too large")
    assert not (rep / "traffic.log").exists()
    assert not [p.name for p in rep.rglob("*") if p.name.endswith((".tmp", ".tmp.log"))]


# -- the helpers themselves -------------------------------------------------------------

def test_atomic_files_appear_together_or_not_at_all(tmp_path):
    a, b = tmp_path / "a.bin", tmp_path / "b.bin"
    a.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_files(a, b) as (fa, fb):
        fa.write(b"new")
        fb.write(b"new")
        raise RuntimeError("cut")
    assert a.read_bytes() == b"old" and not b.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin"]  # no temporary left
    with atomic_files(a, b) as (fa, fb):
        fa.write(b"A")
        fb.write(b"B")
    assert (a.read_bytes(), b.read_bytes()) == (b"A", b"B")
    assert oct(a.stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_save_npz_writes_exactly_the_name_given(tmp_path):
    save_npz(tmp_path / "h.data", x=np.arange(3))
    assert [p.name for p in tmp_path.iterdir()] == ["h.data"]
    assert np.array_equal(np.load(tmp_path / "h.data")["x"], np.arange(3))


def test_check_writable_names_the_option():
    with pytest.raises(OutputError, match=r"^--json /sys/x\.json: cannot write in /sys"):
        check_writable(UNWRITABLE / "x.json", option="--json")
    with pytest.raises(OutputError, match="must end in .npz"):
        check_writable("h.dat", suffix=".npz")


def test_a_saved_record_says_it_is_complete(run_dir):
    assert json.loads((run_dir / "run.json").read_text())["complete"] is True
    assert RunRecord.from_dir(run_dir).complete


# -- a signal whose raise the interpreter swallowed ----------------------------------------

def test_a_swallowed_sigint_still_ends_the_run_as_interrupted(capsys):
    """A SIGINT raised inside a weakref callback or a __del__ is printed as "Exception
    ignored in ..." and lost: the run went on and exited 0. dispatch remembers it."""
    import argparse
    import signal
    import threading

    from gradnav import interrupts

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("a signal handler is installed from the main thread only")

    def swallowing(args) -> int:
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.1)
        except KeyboardInterrupt:
            pass  # what the interpreter does with it in a callback
        return 0

    parser = argparse.ArgumentParser(prog="testbed")
    sub = parser.add_subparsers(dest="command")
    sub.add_parser("x").set_defaults(func=swallowing)
    assert dispatch(parser, ["x"]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["testbed x: interrupted: the run went on to its end"]
    # what came under the command is its own: a later stream in this process runs on
    assert interrupts.received() is None
    interrupts.check()
