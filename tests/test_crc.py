"""CRC and E2E protection: catalogue check values, independent implementations, bit flips."""

from __future__ import annotations

import can
import crccheck.crc
import numpy as np
import pytest
from cantools.autosar.end_to_end import compute_profile5_crc
from hypothesis import given
from hypothesis import strategies as st

from gradnav.bus import e2e
from gradnav.bus.frames import Reason
from gradnav.bus.profiles import get_profile
from gradnav.exceptions import FrameError

CHECK = b"123456789"


def _bitwise_crc8(data: bytes, init: int) -> int:
    reg = init
    for byte in data:
        reg ^= byte
        for _ in range(8):
            reg = ((reg << 1) ^ 0x1D) & 0xFF if reg & 0x80 else (reg << 1) & 0xFF
    return reg


def _autosar_crc8(data: bytes, start: int, first: bool) -> int:
    """AUTOSAR Crc_CalculateCRC8 (SAE J1850) with its chaining convention."""
    return _bitwise_crc8(data, 0xFF if first else start ^ 0xFF) ^ 0xFF


def _p01_reference(data: bytes, data_id: int) -> int:
    """E2E_P01 CRC, DataID mode BOTH, CRC at offset 0, written as the profile chains it."""
    crc = _autosar_crc8(bytes([data_id & 0xFF]), 0xFF, False)
    crc = _autosar_crc8(bytes([data_id >> 8]), crc, False)
    crc = _autosar_crc8(data[1:], crc, False)
    return crc ^ 0xFF


def test_catalogue_check_values():
    # reveng catalogue: CRC-8/SAE-J1850 0x4B, CRC-8/GSM-A (P01's start/xor 0) 0x37,
    # CRC-16/IBM-3740 a.k.a. CCITT-FALSE 0x29B1
    assert e2e.crc8(CHECK) == 0x4B
    assert e2e.crc8(CHECK, 0x00, 0x00) == 0x37
    assert e2e.crc16(CHECK) == 0x29B1


@given(st.binary(max_size=80))
def test_crcs_match_crccheck(data):
    assert e2e.crc8(data) == crccheck.crc.Crc8SaeJ1850.calc(data)
    assert e2e.crc8(data, 0, 0) == crccheck.crc.Crc8GsmA.calc(data)
    assert e2e.crc16(data) == crccheck.crc.Crc16CcittFalse.calc(data)


@given(st.binary(min_size=8, max_size=8), st.integers(0, 0xFFFF))
def test_p01_matches_autosar_chaining(data, data_id):
    assert e2e.e2e_p01_crc(data, data_id) == _p01_reference(data, data_id)


@given(st.binary(min_size=2, max_size=30), st.integers(0, 0xFFFF), st.data())
def test_p01_crc_anywhere_skips_its_byte(data, data_id, draw):
    # the CRC byte may sit anywhere: the CRC covers the Data ID, then every other byte
    at = draw.draw(st.integers(0, len(data) - 1))
    rest = data[:at] + data[at + 1:]
    want = _bitwise_crc8(bytes((data_id & 0xFF, data_id >> 8)) + rest, 0)
    assert e2e.e2e_p01_crc(data, data_id, at) == want


@given(st.binary(min_size=24, max_size=24), st.integers(0, 0xFFFF))
def test_p05_matches_cantools(data, data_id):
    # cantools' own AUTOSAR E2E profile 5 implementation is the oracle
    assert e2e.e2e_p05_crc(data, data_id) == compute_profile5_crc(data, data_id)


@given(st.binary(min_size=3, max_size=30), st.integers(0, 0xFFFF), st.data())
def test_p05_crc_anywhere_skips_its_bytes(data, data_id, draw):
    at = draw.draw(st.integers(0, len(data) - 2))
    rest = data[:at] + data[at + 2:]
    want = crccheck.crc.Crc16CcittFalse.calc(rest + bytes((data_id & 0xFF, data_id >> 8)))
    assert e2e.e2e_p05_crc(data, data_id, at) == want


K = 123457  # the sample of _frames


def _frames(name: str) -> list:
    rng = np.random.default_rng(3)
    return get_profile(name).encode_sample(K, rng.normal(size=(4, 3)) * 30)


@pytest.mark.parametrize("name", ["classic", "fd"])
def test_every_single_bit_flip_is_detected(name):
    codec = get_profile(name).codec
    n = 0
    for msg in _frames(name):
        codec.decode(msg, index=K)  # the intact frame is accepted
        for bit in range(8 * len(msg.data)):
            data = bytearray(msg.data)
            data[bit // 8] ^= 1 << (bit % 8)
            bad = _copy(msg, data)
            with pytest.raises(FrameError) as err:
                codec.decode(bad, index=K)
            assert err.value.reason is Reason.BAD_CRC
            n += 1
    assert n == (8 * (8 + 12 * 8) if name == "classic" else 8 * (12 + 4 * 24))


def _copy(msg, data):
    return can.Message(arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                       is_fd=msg.is_fd, bitrate_switch=msg.bitrate_switch, data=data)


@pytest.mark.parametrize("name", ["classic", "fd"])
def test_frame_under_another_known_id_fails_crc(name):
    # the Data ID in the CRC binds a payload to its message
    codec = get_profile(name).codec
    msgs = _frames(name)
    for a in msgs[1:]:
        for b in msgs[1:]:
            if a is b:
                continue
            moved = _copy(a, a.data)
            moved.arbitration_id = b.arbitration_id
            with pytest.raises(FrameError) as err:
                codec.decode(moved, index=K)
            assert err.value.reason is Reason.BAD_CRC


@pytest.mark.parametrize("name, periods", [("classic", range(1, 256)),
                                           ("fd", [*range(1, 300), 4095, 65535])])
def test_reading_placed_a_whole_counter_period_later_fails_its_crc(name, periods):
    """Freshness: the CRC of a reading covers F = k div M, so the frame of sample K
    fails in sample K + jM (same counter) for every j the implicit byte(s) tell apart."""
    profile = get_profile(name)
    m = profile.modulus
    for msg in _frames(name)[1:]:
        profile.decode(msg, K)
        for j in periods:
            with pytest.raises(FrameError) as err:
                profile.decode(msg, K + j * m)
            assert err.value.reason is Reason.BAD_CRC


def test_freshness_wraps_where_documented():
    """P01 covers F mod 2^8: 256 periods (3840 samples) later the frame passes again."""
    profile = get_profile("classic")
    for msg in _frames("classic")[1:]:
        assert profile.decode(msg, K + 256 * 15).counter == K % 15


@pytest.mark.parametrize("fresh", [0, 1, 255, 256, 70000])
def test_reading_crc_is_the_profile_crc_over_the_freshness_header(fresh):
    """P01: Data ID low, high, then F mod 2^8 precede the data (oracle: the bitwise
    reference above); P05: Data ID then F mod 2^16 (low, high) follow the data."""
    rng = np.random.default_rng(fresh)
    data = rng.integers(0, 256, size=8, dtype=np.uint8).tobytes()
    data_id = 0x1103
    crc = 0xFF
    for part in (bytes([data_id & 0xFF]), bytes([data_id >> 8]), bytes([fresh & 0xFF]),
                 data[1:]):
        crc = _autosar_crc8(part, crc, False)
    assert e2e.e2e_p01_crc(data, data_id, fresh=fresh) == crc ^ 0xFF
    fd = rng.integers(0, 256, size=24, dtype=np.uint8).tobytes()
    want = crccheck.crc.Crc16CcittFalse.calc(fd[2:] + bytes((data_id & 0xFF, data_id >> 8))
                                             + (fresh & 0xFFFF).to_bytes(2, "little"))
    assert e2e.e2e_p05_crc(fd, data_id, fresh=fresh) == want
