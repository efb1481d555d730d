"""The DBC: canonical form, strict round trips, resolution, extremes, counter wrap-around."""

from __future__ import annotations

import subprocess
import sys
from fractions import Fraction
from importlib import resources
from pathlib import Path

import cantools
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gradnav.bus import frames as F
from gradnav.bus.bustiming import FD_LENGTHS
from gradnav.bus.e2e import E2EChecker, E2EStatus
from gradnav.bus.profiles import CLASSIC, FrameProfile, get_profile
from gradnav.exceptions import InputError

DBC = resources.files("gradnav.data").joinpath("gradnav.dbc")
CANTOOLS = Path(sys.executable).with_name("cantools")
RAW_MAX = 2**47 - 1


@pytest.fixture(scope="module")
def db():
    return cantools.database.load_string(DBC.read_text(), "dbc", strict=True)


def test_dump_reload_has_no_differences(db):
    text = db.as_dbc_string()
    again = cantools.database.load_string(text, "dbc", strict=True)
    assert again.is_similar(db, tolerance=0.0)
    assert again.as_dbc_string() == text
    # the shipped file is already in cantools' canonical form (CRLF lines): a golden file
    assert DBC.read_bytes().decode("ascii") == text


def test_cantools_dump_cli_shows_every_message():
    proc = subprocess.run([str(CANTOOLS), "dump", str(DBC)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    names = {line.split(":", 1)[1].strip() for line in proc.stdout.splitlines()
             if line.strip().startswith("Name:")}
    expected = {"SYNC", "SYNC_FD"} | {f"NM{k}_{a}" for k in range(4) for a in "XYZ"} | {
        f"NM{k}_FD" for k in range(4)} | {"NAV_STATUS", "NAV_AZIMUTH", "NAV_PITCH", "NAV_ROLL",
                                          "NAV_SIGMA", "NAV_RATE_X", "NAV_RATE_Y",
                                          "NAV_RATE_Z", "NAV_FD"}
    assert names == expected


def _values(msg, where: str) -> dict[str, float]:
    out = {}
    for s in msg.signals:
        lo, hi = s.minimum, s.maximum
        out[s.name] = {"min": lo, "max": hi, "mid": round((lo + hi) / 2 / s.scale) * s.scale}[where]
    return out


@pytest.mark.parametrize("where", ["min", "max", "mid"])
def test_every_message_round_trips_strictly(db, where):
    for msg in db.messages:
        values = _values(msg, where)
        data = msg.encode(values, strict=True)
        assert len(data) == msg.length
        back = msg.decode(data, decode_choices=False, allow_excess=False)
        assert back == values, msg.name


def test_profile_invariants(db):
    msgs = {m.name: m for m in db.messages}
    for m in db.messages:
        assert not m.is_extended_frame, m.name
        assert m.frame_id < 0x800, m.name
    classic = [m for m in db.messages if not m.is_fd]
    fd = [m for m in db.messages if m.is_fd]
    assert {m.length for m in classic} == {8}
    assert {m.length for m in fd} <= set(FD_LENGTHS)
    # SYNC wins arbitration against every reading frame of its profile
    assert msgs["SYNC"].frame_id == min(m.frame_id for m in classic)
    assert msgs["SYNC_FD"].frame_id == min(m.frame_id for m in fd)
    ids = [m.dbc.attributes["E2E_DataID"].value for m in db.messages]
    assert len(set(ids)) == len(ids)


def test_resolution_and_range(db):
    readings = [s for m in db.messages for s in m.signals if s.name.startswith("Reading")]
    assert len(readings) == 24
    for s in readings:
        assert s.scale <= 1e-12
        assert s.is_signed and s.length == 48
        assert s.maximum >= 140.0 and s.minimum == -s.maximum
        assert s.unit == "m/s^2"
    codec = F.default_codec()
    assert codec.lsb == 1e-12 and codec.raw_max == RAW_MAX


def _exact(v: float, raw: int) -> bool:
    """v identifies raw exactly: raw == round(v * 10**12) in rational arithmetic, and v
    lies within one ulp of raw * 10**-12 (the float product raw * fl(1e-12) need not be
    the nearest float, but it is never ambiguous)."""
    target = Fraction(raw, 10**12)
    return round(Fraction(v) * 10**12) == raw and abs(Fraction(v) - target) <= abs(
        Fraction(float(np.spacing(v))))


@pytest.mark.parametrize("name", ["classic", "fd"])
def test_extremes_round_trip_bit_exactly(name):
    profile = get_profile(name)
    codec = profile.codec
    raws = np.array([[RAW_MAX, -RAW_MAX, 1], [-1, 0, RAW_MAX - 1],
                     [-(RAW_MAX - 1), 2**46, -(2**46)], [12345678901234, -98765432109876, 7]])
    x = raws * 1e-12
    frames = profile.encode_sample(2**48 - 1, x)
    assert codec.decode(frames[0]).index == 2**48 - 1
    got = np.zeros((4, 3))
    for msg in frames[1:]:
        r = codec.decode(msg, index=2**48 - 1)
        for a, v in zip(r.layout.axes, r.values, strict=True):
            got[r.layout.newtonmeter, a] = v
        assert not any(r.saturated)
    assert np.array_equal(got.view(np.int64), x.view(np.int64))  # bit-exact
    assert all(_exact(float(v), int(r)) for v, r in zip(got.ravel(), raws.ravel(), strict=True))
    # and back: the decoded values re-encode to the same raw values
    _, raw2, sat = codec.quantize(got)
    assert np.array_equal(raw2, raws) and not sat.any()


@given(st.integers(-RAW_MAX, RAW_MAX))
def test_any_raw_value_is_exact_in_float64(raw):
    v, back, sat = F.quantize(np.array([raw * 1e-12]))
    assert int(back[0]) == raw and not sat[0]
    assert _exact(float(v[0]), raw)
    msg = CLASSIC.encode_sample(0, np.full((4, 3), float(v[0])))[1]
    assert CLASSIC.decode(msg, 0).values[0] == float(v[0])


@pytest.mark.parametrize("name", ["classic", "fd"])
def test_saturation_clamps_and_flags(name):
    profile = get_profile(name)
    x = np.zeros((4, 3))
    x[0, 0], x[1, 2], x[3, 1] = 200.0, -np.inf, 140.0
    frames = profile.encode_sample(5, x)
    decoded = [profile.decode(m, 5) for m in frames[1:]]
    flat = {(r.layout.newtonmeter, a): (v, s) for r in decoded
            for a, v, s in zip(r.layout.axes, r.values, r.saturated, strict=True)}
    assert flat[0, 0] == (RAW_MAX * 1e-12, True)
    assert flat[1, 2] == (-RAW_MAX * 1e-12, True)
    assert flat[3, 1] == (140.0, False)
    assert sum(s for _, s in flat.values()) == 2


def test_nan_needs_invalid_flag():
    x = np.zeros((4, 3))
    x[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"specific_force\[2, 1\] is NaN"):
        CLASSIC.encode_sample(0, x)
    inv = np.zeros((4, 3), bool)
    inv[2, 1] = True
    r = CLASSIC.decode(CLASSIC.encode_sample(0, x, invalid=inv)[1 + 2 * 3 + 1], 0)
    assert r.values == (0.0,) and r.invalid == (True,)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match=r"specific_force: shape must be \(4, 3\)"):
        CLASSIC.encode_sample(0, np.zeros((3, 4)))
    with pytest.raises(ValueError, match="index: must be an integer"):
        CLASSIC.encode_sample(-1, np.zeros((4, 3)))
    with pytest.raises(ValueError, match="index: must be an integer"):
        CLASSIC.encode_sample(2**48, np.zeros((4, 3)))


@pytest.mark.parametrize("name, modulus", [("classic", 15), ("fd", 256)])
def test_counter_wraps_around(name, modulus):
    profile = get_profile(name)
    assert profile.modulus == modulus
    checkers: dict[str, E2EChecker] = {}
    for k in range(3 * modulus - 2, 3 * modulus + 3):
        for msg in profile.encode_sample(k, np.zeros((4, 3))):
            r = profile.decode(msg, k)
            assert r.counter == k % modulus
            chk = checkers.setdefault(r.layout.name, E2EChecker(r.layout.modulus, 3))
            status = chk.check(r.counter)
            assert status is (E2EStatus.INITIAL if k == 3 * modulus - 2 else E2EStatus.OK)


def test_e2e_checker_statuses():
    chk = E2EChecker(15, 3)
    # 2 after 3 is backwards (reference stays 3); 10 after 4 jumps forward (resync)
    seq = [(13, "initial"), (14, "ok"), (0, "ok"), (0, "repeated"), (3, "ok_some_lost"),
           (2, "wrong_sequence"), (4, "ok"), (10, "wrong_sequence"), (11, "ok")]
    assert [(c, chk.check(c).value) for c, _ in seq] == seq


def test_bad_dbc_is_named(tmp_path):
    bad = tmp_path / "bad.dbc"
    bad.write_text(DBC.read_text().replace(" SG_ SampleIndex : 16|", " SG_ Index : 16|", 1))
    profile = FrameProfile("bad", CLASSIC.sync, CLASSIC.readings, dbc=bad)
    with pytest.raises(InputError, match=r"frame profile 'bad': .*bad\.dbc: message SYNC: "
                       r"signal 'SampleIndex' missing"):
        profile.encode_sample(0, np.zeros((4, 3)))
    bad.write_text(DBC.read_text().replace(" SG_ Counter : 8|4@1+", " SG_ Count : 8|4@1+", 1))
    with pytest.raises(InputError, match=r"bad\.dbc: message SYNC: signal 'Counter' missing"):
        F.FrameCodec(bad)


@pytest.mark.parametrize("sync, readings, why", [
    ("SYNC", CLASSIC.readings[:-1], "cover newtonmeters 0..3 x axes X, Y, Z exactly once"),
    ("SYNC", (*CLASSIC.readings, "NM3_FD"), "exactly once"),
    ("SYNC_FD", CLASSIC.readings, "mix classic and CAN FD"),
    ("SYNC", ("NM0_X", "NM0_Y", "NM0_Q"), "message NM0_Q missing"),
    ("NM0_X", CLASSIC.readings, "message NM0_X: signal 'SampleIndex' missing"),
])
def test_bad_selection_is_named(sync, readings, why):
    with pytest.raises(InputError, match=f"frame profile 'x': .*gradnav.dbc: .*{why}"):
        FrameProfile("x", sync, readings).encode_sample(0, np.zeros((4, 3)))


def test_sync_must_win_arbitration(tmp_path):
    low = tmp_path / "low.dbc"
    low.write_text(DBC.read_text().replace("BO_ 128 SYNC:", "BO_ 1000 SYNC:", 1)
                   .replace(" BO_ 128 ", " BO_ 1000 "))
    with pytest.raises(InputError, match="SYNC must have the lowest frame ID"):
        FrameProfile("x", CLASSIC.sync, CLASSIC.readings, dbc=low).encode_sample(
            0, np.zeros((4, 3)))
