"""The DBC's comments say what the code does: the attitude convention and the E2E rules.

A device is written from the DBC alone (tests/dbc_device.py), so its words are a
specification: here they are parsed and checked against the code. The convention's
formula and matrices are read from the comment and evaluated on random rotations
against :func:`gradnav.attitude.euler_from_mat_je` and ``NavSolution.mat_je``; each
navigator frame's CRC recipe is read from its comment and computed with crccheck (an
independent CRC library) over the frames :class:`gradnav.bus.navframes.NavEncoder` makes;
the readings' freshness header the same way over the codec's frames.
"""

from __future__ import annotations

import math
import re
from importlib import resources

import numpy as np
import pytest
from crccheck.crc import Crc8Base, Crc16CcittFalse

from gradnav.attitude import euler_from_mat_je
from gradnav.bus.navframes import NavEncoder
from gradnav.bus.profiles import get_profile
from gradnav.solution import NavSolution, NavStatus

TEXT = resources.files("gradnav.data").joinpath("gradnav.dbc").read_text()


class Crc8P01(Crc8Base):
    """CRC-8 with the SAE J1850 polynomial, E2E P01's start and XOR value 0x00."""

    _poly, _initvalue, _xoroutput = 0x1D, 0x00, 0x00


def database_comment() -> str:
    (text,) = re.findall(r'^CM_ "(.*?)";$', TEXT, flags=re.M | re.S)
    return text


def message_comment(frame_id: int) -> str:
    return re.search(rf'^CM_ BO_ {frame_id} "(.*?)";$', TEXT, flags=re.M | re.S).group(1)


def data_id(frame_id: int) -> int:
    return int(re.search(rf'^BA_ "E2E_DataID" BO_ {frame_id} (\d+);', TEXT, flags=re.M)[1])


def _matrix(text: str):
    """A matrix literal of the comment, ``[[1, 0, 0], [0, cos a, -sin a], ...]``, as a
    function of the angle a (radians); only numbers, cos a and sin a are allowed."""
    rows = re.findall(r"\[([^\[\]]+)\]", text)
    assert len(rows) == 3, text

    def cell(c: str):
        c = c.strip()
        sign = -1.0 if c.startswith("-") else 1.0
        c = c.lstrip("-").strip()
        if c in ("cos a", "sin a"):
            f = math.cos if c == "cos a" else math.sin
            return lambda a: sign * f(a)
        v = float(c)
        return lambda a: sign * v

    cells = [[cell(c) for c in r.split(",")] for r in rows]
    return lambda a: np.array([[f(a) for f in row] for row in cells])


def test_the_attitude_convention_as_written_is_the_code():
    text = database_comment()
    rot = {ax: _matrix(re.search(rf"R{ax}\(a\) = (\[\[.*?\]\])", text).group(1))
           for ax in "xyz"}
    formula = re.search(r"C = (R[xyz]\([^)]*\)(?: \* R[xyz]\([^)]*\))*)", text).group(1)
    factors = re.findall(r"R([xyz])\(([^)]*)\)", formula)
    assert [f[0] for f in factors] == ["z", "y", "x"]  # the Z-Y-X sequence it states

    def angle(expr: str, az: float, pitch: float, roll: float) -> float:
        # the argument as written, e.g. "90 - Azimuth", "-Pitch", "Roll": degrees
        e = expr.replace("Azimuth", repr(az)).replace("Pitch", repr(pitch)).replace(
            "Roll", repr(roll))
        assert re.fullmatch(r"[-0-9.e+ ()]+", e), e
        return math.radians(eval(e))  # noqa: S307 numbers and + - only (checked)

    rng = np.random.default_rng(5)
    for _ in range(200):
        az, pitch, roll = rng.uniform(0, 360), rng.uniform(-89, 89), rng.uniform(-180, 180)
        c = np.eye(3)
        for ax, expr in factors:
            c = c @ rot[ax](angle(expr, az, pitch, roll))
        # the code reads the same angles back, in the stated ranges
        got = euler_from_mat_je(c)
        np.testing.assert_allclose(got, [az, pitch, roll], atol=1e-9)
        np.testing.assert_allclose(NavSolution(0, NavStatus.NAVIGATING, az, pitch, roll).mat_je,
                                   c, atol=1e-12)
        # and the comment's closed forms, C[i][j] row i, column j
        assert math.degrees(math.atan2(c[0][0], c[1][0])) % 360 == pytest.approx(az)
        assert math.degrees(math.asin(c[2][0])) == pytest.approx(pitch)
        assert math.degrees(math.atan2(c[2][1], c[2][2])) == pytest.approx(roll)
    # the stated ranges are those the code gives (the loop above drew inside them;
    # here the edges)
    for stated in ("Azimuth = atan2(C[0][0], C[1][0]) in [0, 360)",
                   "Pitch = asin(C[2][0]) in [-90, 90]",
                   "Roll = atan2(C[2][1], C[2][2]) in (-180, 180]"):
        assert stated in text, stated
    edge = euler_from_mat_je(np.diag([-1.0, -1.0, 1.0]) @ np.diag([1.0, -1.0, -1.0]))
    assert 0 <= edge[0] < 360 and edge[2] == pytest.approx(180.0)  # roll 180, not -180
    for words in ("maps body coordinates", "east, north, up", "Z-Y-X sequence",
                  "heading difference"):
        assert words in text, words


def _crc_recipe(comment: str) -> tuple[str, bool]:
    """The CRC the comment states: ``P01``/``P05``, and whether k mod 256 is covered."""
    if "CRC-16 over bytes 2 to 47, then Data ID low and high byte" in comment:
        return "P05", False
    m = re.search(r"CRC-8 over Data ID low byte, Data ID high byte, (k mod 256, )?then "
                  r"bytes 1 to 7", comment)
    assert m, comment
    return "P01", m.group(1) is not None


@pytest.mark.parametrize("profile", ["classic", "fd"])
def test_each_navigator_frame_carries_the_crc_its_comment_states(profile):
    enc = NavEncoder(profile)
    rng = np.random.default_rng(2)
    heads = set()
    for n in range(40):
        k = int(rng.integers(0, 2**40))
        sol = NavSolution.from_mat_je(k, NavStatus.NAVIGATING, np.eye(3),
                                      sigma_vertical_arcsec=1.0, sigma_azimuth_arcmin=1.0)
        frames = enc.encode(sol)
        for msg in frames:
            comment = message_comment(msg.arbitration_id)
            kind, implicit = _crc_recipe(comment)
            did = data_id(msg.arbitration_id)
            data = bytes(msg.data)
            modulus = int(re.search(r"Counter = n mod (\d+)", comment)[1])
            if kind == "P01":
                assert data[1] & 0x0F == n % modulus == n % 15
                body = bytes([did & 0xFF, did >> 8]) + (bytes([k % 256]) if implicit else b"")
                assert Crc8P01.calc(body + data[1:8]) == data[0]
            else:
                assert data[2] == n % modulus == n % 256
                crc = Crc16CcittFalse.calc(data[2:48] + bytes([did & 0xFF, did >> 8]))
                assert crc == data[0] | data[1] << 8
            if not implicit:
                heads.add(msg.arbitration_id)
    # the head frames, and only they, have no implicit header
    assert heads == ({0x200} if profile == "classic" else {0x210})
    assert "NAV_STATUS, the head frame, has no implicit header" in database_comment()


def test_the_readings_freshness_header_is_k_div_m():
    text = database_comment()
    assert "F = k div M" in text and "P01 the byte F mod 256 after the two Data ID bytes" in text
    prof = get_profile("classic")
    for k in (0, 14, 15, 3839, 3840, 123457):
        frames = prof.encode_sample(k, np.full((4, 3), 0.5))
        for msg in frames[1:]:
            did = data_id(msg.arbitration_id)
            data = bytes(msg.data)
            fresh = (k // 15) % 256
            assert Crc8P01.calc(bytes([did & 0xFF, did >> 8, fresh]) + data[1:8]) == data[0]
