"""Frame profiles: a third-party profile from an entry point, streamed and decoded by the CLIs.

The package is made here, in a temporary folder: a module with a
:class:`~gradnav.bus.profiles.FrameProfile` and its own DBC (the packaged one with every
classic frame moved to other IDs, readings sent newtonmeter 3 first), and a
``*.dist-info`` declaring it in the entry-point group ``gradnav.frame_profiles``. The
commands find it on ``PYTHONPATH`` as they would find an installed package.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _support import ROOT

from gradnav.bus.frames import packaged_dbc
from gradnav.bus.profiles import CLASSIC, FD, PROFILES, FrameProfile, get_profile

PAPER = ROOT / "models" / "paper1993.xml"
#: The alt profile's frame IDs: SYNC 0x80 -> 0x300, NM0_X..NM3_Z 0x100.. -> 0x310..
MOVED = {128: 0x300, **{0x100 + i: 0x310 + i for i in range(12)}}

PROFILE_MODULE = '''
from pathlib import Path

from gradnav.bus.profiles import FrameProfile

ALT = FrameProfile(
    "alt", sync="SYNC",
    readings=tuple(f"NM{k}_{a}" for k in (3, 2, 1, 0) for a in "XYZ"),
    dbc=Path(__file__).with_name("alt.dbc"), bitrate=500_000,
    description="classic frames on other IDs, newtonmeter 3 first")
'''


def _moved_dbc() -> str:
    """The packaged DBC with the classic messages at the IDs of ``MOVED``."""
    text = Path(packaged_dbc()).read_text(encoding="ascii")

    def move(m: re.Match) -> str:
        return f"{m[1]} {MOVED.get(int(m[2]), int(m[2]))} "

    # every place a message ID appears: BO_ definitions, CM_ BO_/SG_, BA_ ... BO_, VAL_
    return re.sub(r"\b(BO_|SG_|VAL_) (\d+) ", move, text)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """A folder with the package ``altprof`` as pip would install it."""
    root = tmp_path_factory.mktemp("site")
    pkg = root / "altprof"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(PROFILE_MODULE)
    (pkg / "alt.dbc").write_text(_moved_dbc(), encoding="ascii")
    info = root / "altprof-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: altprof\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[gradnav.frame_profiles]\nalt = altprof:ALT\n")
    return root


def _run(site: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name(args[0])
    env = {**os.environ, "PYTHONPATH": str(site)}
    proc = subprocess.run([str(exe), *args[1:]], capture_output=True, text=True, cwd=ROOT,
                          env=env, timeout=600)
    if check and proc.returncode != 0:
        raise AssertionError(f"{args} failed ({proc.returncode}):\n{proc.stderr}")
    return proc


@pytest.mark.slow
def test_third_party_profile_streams_and_decodes_bit_exactly(site, tmp_path):
    log, run = tmp_path / "x.log", tmp_path / "run"
    out = _run(site, "testbed", "run", str(PAPER), "-i", "virtual", "-c", "alt-test",
               "--duration", "2", "--seed", "3", "--profile", "alt", "--log", str(log),
               "--out", str(run)).stdout
    out = " ".join(out.split())  # rich wraps at 80 columns off a terminal
    assert "profile alt (classic CAN)" in out and "at 0.5 Mbit/s" in out
    # the frames are on the alt DBC's IDs, in the alt profile's order
    ids = [int(line.split()[2].split("#")[0], 16) for line in log.read_text().splitlines()]
    per = [0x300] + [0x310 + 3 * k + a for k in (3, 2, 1, 0) for a in range(3)]
    sent = np.load(run / "readings.npz")
    n = len(sent["t"])
    assert n == 201 and ids == per * n

    _run(site, "gradnav", "listen", "--log", str(log), "--profile", "alt", "--quiet",
         "--json", str(tmp_path / "rx.json"), "--samples", str(tmp_path / "rx.npz"))
    rx = np.load(tmp_path / "rx.npz")
    np.testing.assert_array_equal(rx["index"], np.arange(n))
    np.testing.assert_array_equal(rx["t"], sent["t"])
    assert np.array_equal(rx["specific_force"].view(np.int64),
                          sent["specific_force"].view(np.int64))  # bit-exact
    rep = json.loads((tmp_path / "rx.json").read_text())
    assert rep["profile"] == "alt" and rep["bitrate"] == 500_000
    assert rep["stats"]["received"] == rep["stats"]["used"] == 13 * n

    # the packaged DBC does not know these IDs: the classic profile rejects every frame,
    # and says which profile would read them
    proc = _run(site, "gradnav", "listen", "--log", str(log), "--quiet", "--json",
                str(tmp_path / "classic.json"), check=False)
    assert proc.returncode == 2 and not (tmp_path / "classic.json").exists()
    assert proc.stderr.strip().endswith(
        f"{log}: 0 of {13 * n} frames matched profile classic: {13 * n} have IDs that are "
        f"not in its DBC ({packaged_dbc()}): try --profile alt")

    dbc = _run(site, "gradnav", "dbc", "--profile", "alt").stdout.strip()
    assert dbc == str(site / "altprof" / "alt.dbc")


@pytest.mark.parametrize("command", [
    ("gradnav", "listen", "--log", "x.log", "--quiet"),
    ("testbed", "run", str(PAPER), "-i", "virtual", "--duration", "1"),
    ("gradnav", "dbc"),
])
def test_unknown_profile_is_one_line_listing_the_registered(site, tmp_path, command):
    (tmp_path / "x.log").write_text("")
    args = [a if a != "x.log" else str(tmp_path / a) for a in command]
    proc = _run(site, *args, "--profile", "nosuch", check=False)
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert "\n" not in err and "Traceback" not in err
    assert err.endswith("unknown frame profile 'nosuch': registered are alt, classic, fd")


def test_built_in_profiles_come_from_entry_points():
    assert {"classic", "fd"} <= set(PROFILES.names())
    assert get_profile("classic") is CLASSIC and get_profile("fd") is FD
    assert (CLASSIC.fd, CLASSIC.frames_per_sample, CLASSIC.modulus) == (False, 13, 15)
    assert (FD.fd, FD.frames_per_sample, FD.modulus) == (True, 5, 256)
    # both select messages of the one packaged DBC, so they share its codec
    assert CLASSIC.codec is FD.codec


def test_a_profile_registered_in_process_is_used_by_name():
    # the same messages in another order: a value, not a flag
    rev = FrameProfile("rev", "SYNC_FD", tuple(reversed(FD.readings)))
    PROFILES.register("rev", rev)
    try:
        frames = get_profile("rev").encode_sample(7, np.ones((4, 3)))
        assert [m.arbitration_id for m in frames] == [0x90, 0x113, 0x112, 0x111, 0x110]
    finally:
        PROFILES.unregister("rev")
    PROFILES.register("other", rev)
    try:
        with pytest.raises(ValueError, match="names the profile 'rev'"):
            get_profile("other")
    finally:
        PROFILES.unregister("other")
