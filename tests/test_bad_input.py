"""Bad input is one line naming the file (and the position), exit status 2, no traceback,
found before any long computation; an interrupted run says so in its files."""

import sys
import time
from pathlib import Path

import numpy as np
import pytest
from _support import ROOT, run_cli
from _support import one_line_error as one_line

PAPER = ROOT / "models" / "paper1993.xml"
BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("run") / "r"
    run_cli("testbed", "simulate", str(PAPER), "--duration", "3", "--out", str(d), "--quiet")
    return d


def copy_run(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    return dst


@pytest.mark.parametrize("name", ["readings.npz", "truth.npz"])
def test_truncated_npz(run_dir, tmp_path, name):
    d = copy_run(run_dir, tmp_path / "cut")
    data = (d / name).read_bytes()
    (d / name).write_bytes(data[: len(data) // 2])
    proc = run_cli("gradnav", "estimate", "--readings", str(d), "--nav", str(d / "nav.toml"),
                   "--truth", str(d), check=False)
    one_line(proc, str(d / name), "not a readable .npz file")


def test_json_naming_a_directory_fails_before_the_estimate(run_dir, tmp_path):
    t0 = time.monotonic()
    proc = run_cli("gradnav", "estimate", "--readings", str(run_dir), "--nav",
                   str(run_dir / "nav.toml"), "--json", str(tmp_path), check=False)
    one_line(proc, str(tmp_path), "is a directory")
    assert time.monotonic() - t0 < 20  # no estimation ran (it takes longer than start-up)


@pytest.mark.parametrize("cmd", [("testbed", "simulate", str(PAPER), "--quiet", "--out"),
                                 ("testbed", "hil", str(PAPER), "--quiet", "--report"),
                                 ("testbed", "run", str(PAPER), "-i", "virtual", "--out")])
def test_output_directory_naming_a_file(tmp_path, cmd):
    f = tmp_path / "a-file"
    f.write_text("keep me")
    proc = run_cli(*cmd, str(f), check=False)
    one_line(proc, str(f), "not a directory")
    assert f.read_text() == "keep me"


def test_latitude_out_of_range_is_refused_by_the_scenario(tmp_path):
    bad = tmp_path / "lat95.xml"
    text = PAPER.read_text()
    start = text.index('<numeric name="gradnav/latitude_deg"')
    end = text.index("/>", start) + 2
    bad.write_text(text[:start] + '<numeric name="gradnav/latitude_deg" data="95"/>'
                   + text[end:])
    proc = run_cli("testbed", "simulate", str(bad), "--out", str(tmp_path / "o"), "--quiet",
                   check=False)
    one_line(proc, str(bad), "gradnav/latitude_deg", "must be in (-90, 90)")
    assert not (tmp_path / "o").exists()


def test_a_duration_shorter_than_a_sample_is_refused(tmp_path):
    proc = run_cli("testbed", "simulate", str(PAPER), "--duration", "0.005", "--out",
                   str(tmp_path / "o"), "--quiet", check=False)
    one_line(proc, "duration 0.005 s is shorter than one sample step (0.01 s)")


def test_readings_out_of_order_name_the_sample(run_dir, tmp_path):
    d = copy_run(run_dir, tmp_path / "swap")
    with np.load(d / "readings.npz") as z:
        arrays = {k: z[k].copy() for k in z.files}
    arrays["t"][[100, 101]] = arrays["t"][[101, 100]]
    np.savez(d / "readings.npz", **arrays)
    proc = run_cli("gradnav", "estimate", "--readings", str(d), "--nav", str(d / "nav.toml"),
                   check=False)
    one_line(proc, "sample 100: time 1.01 s is not the next sample time 1 s", "out of order")


def test_a_nan_reading_names_the_file_and_sample(run_dir, tmp_path):
    d = copy_run(run_dir, tmp_path / "nan")
    with np.load(d / "readings.npz") as z:
        arrays = {k: z[k].copy() for k in z.files}
    arrays["specific_force"][123, 2, 1] = np.nan
    np.savez(d / "readings.npz", **arrays)
    proc = run_cli("gradnav", "estimate", "--readings", str(d), "--nav", str(d / "nav.toml"),
                   check=False)
    one_line(proc, str(d / "readings.npz"), "sample 123 (t = 1.23 s) is not finite")


def test_a_binary_nav_toml(run_dir, tmp_path):
    nav = tmp_path / "nav.toml"
    nav.write_bytes(bytes(range(256)))
    proc = run_cli("gradnav", "estimate", "--readings", str(run_dir), "--nav", str(nav),
                   check=False)
    one_line(proc, str(nav), "not a text file")


def test_a_nan_in_arms_names_the_entry(run_dir, tmp_path):
    nav = tmp_path / "nav.toml"
    text = (run_dir / "nav.toml").read_text()
    start = text.index("arms_m = [")
    end = text.index("]", start) + 1
    nav.write_text(text[:start] + "arms_m = [1.001, nan, 1.001]" + text[end:])
    proc = run_cli("gradnav", "estimate", "--readings", str(run_dir), "--nav", str(nav),
                   check=False)
    one_line(proc, str(nav), "[sensors] arms_m", "got nan at index 1")


