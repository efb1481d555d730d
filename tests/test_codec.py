"""The codec's own bit packing against cantools' encode and decode (the oracle).

The codec reads signal positions from the DBC through cantools but packs and unpacks
payloads with integer arithmetic; these tests hold it to cantools for random values of
every signal of every data-path message, both profiles, and for Motorola (big-endian)
signals, which the packaged DBC does not use.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gradnav.bus.e2e import e2e_p01_crc, e2e_p05_crc
from gradnav.bus.frames import FrameCodec, Layout, Reading, packaged_dbc
from gradnav.bus.profiles import CLASSIC, FD, FrameProfile, get_profile

N = 300


def _raw_range(sig) -> tuple[int, int]:
    """Every raw value the signal's bits can hold (not only its DBC range)."""
    if sig.is_signed:
        return -(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1
    return 0, (1 << sig.length) - 1


def _fields(lay: Layout) -> list[str]:
    if lay.kind == "sync":
        return ["Counter", "SampleIndex"]
    return ["Counter", *(n for trio in zip(lay.reading_signals, lay.saturated_signals,
                                           lay.invalid_signals, strict=True) for n in trio)]


def _check_layout(lay: Layout, rng: np.random.Generator) -> None:
    msg = lay.message
    names = _fields(lay)
    for _ in range(N):
        raw = {}
        for name in names:
            lo, hi = _raw_range(msg.get_signal_by_name(name))
            # the extremes often, as they hit the sign bit and the byte edges
            raw[name] = int(rng.choice([lo, hi, 0, -1 if lo < 0 else 1,
                                        int(rng.integers(lo, hi, endpoint=True))]))
        want = msg.encode({**raw, "CRC": 0}, scaling=False, strict=False)
        assert bytes(lay.pack([raw[n] for n in names])) == want, (msg.name, raw)
        # the encoder's form: the payload with its E2E CRC (gradnav.bus.e2e, checked against
        # AUTOSAR and crccheck in test_crc.py), readings from a sample's flat lists
        # (a reading's CRC also covers its sample's freshness value f, any f here)
        f = int(rng.integers(0, 2**40)) if lay.kind == "reading" else None
        crc = (e2e_p01_crc if lay.e2e_profile == "P01" else e2e_p05_crc)(want, lay.data_id,
                                                                        lay.crc_byte, f)
        sealed = msg.encode({**raw, "CRC": crc}, scaling=False, strict=False)
        if lay.kind == "reading":
            flat = {a: [0] * 12 for a in ("raw", "sat", "inv")}
            for j, r, s, i in zip(lay.slots, lay.reading_signals, lay.saturated_signals,
                                  lay.invalid_signals, strict=True):
                flat["raw"][j], flat["sat"][j], flat["inv"][j] = raw[r], raw[s], raw[i]
            got = lay.encode(raw["Counter"], flat["raw"], flat["sat"], flat["inv"], f)
        else:
            got = lay.encode(raw["Counter"], raw["SampleIndex"])
        assert bytes(got) == sealed, (msg.name, raw)
        data = rng.integers(0, 256, size=lay.length, dtype=np.uint8).tobytes()
        back = msg.decode_simple(data, decode_choices=False, scaling=False)
        assert lay.unpack(data) == [back[n] for n in names], msg.name
        # what the decoder reads: the stored CRC, then the fields, status bits as bools
        got = lay.read(data)
        assert got[0] == back["CRC"] == lay.stored_crc(data)
        if lay.kind == "sync":
            assert got[1:] == (back["Counter"], back["SampleIndex"])
        else:
            scaled = msg.decode(data, decode_choices=False)
            assert got[1:] == (back["Counter"],
                               tuple(back[n] for n in lay.reading_signals),
                               tuple(float(scaled[n]) for n in lay.reading_signals),
                               tuple(back[n] != 0 for n in lay.saturated_signals),
                               tuple(back[n] != 0 for n in lay.invalid_signals))
            assert all(v.hex() == float(scaled[n]).hex()
                       for v, n in zip(got[3], lay.reading_signals, strict=True))


@pytest.mark.parametrize("name", ["classic", "fd"])
def test_packing_equals_cantools_for_random_values(name):
    rng = np.random.default_rng(11)
    for lay in get_profile(name).layouts:
        _check_layout(lay, rng)


@pytest.mark.parametrize("name", ["classic", "fd"])
def test_decoded_values_equal_cantools_scaled_decode(name):
    """A whole frame: the codec's decoded float is cantools' scaled decode, bit for bit."""
    profile = get_profile(name)
    rng = np.random.default_rng(12)
    for k in range(N):
        x = rng.normal(size=(4, 3)) * 10.0 ** rng.uniform(-12, 1, size=(4, 3))  # no clamping
        sat, inv = rng.random((4, 3)) < 0.2, rng.random((4, 3)) < 0.2
        for m in profile.encode_sample(k, x, saturated=sat, invalid=inv)[1:]:
            got: Reading = profile.decode(m, k)
            ref = got.layout.message.decode(bytes(m.data), decode_choices=False)
            for i, a in enumerate(got.layout.axes):
                assert got.values[i].hex() == float(ref[got.layout.reading_signals[i]]).hex()
                assert got.saturated[i] == bool(ref[got.layout.saturated_signals[i]])
                assert got.saturated[i] == sat[got.layout.newtonmeter, a]
                assert got.invalid[i] == bool(ref[got.layout.invalid_signals[i]]) \
                    == inv[got.layout.newtonmeter, a]


def test_motorola_signals_pack_as_cantools_does(tmp_path: Path):
    """Big-endian readings (alone and beside little-endian bits) in a DBC of our own."""
    text = Path(packaged_dbc()).read_text(encoding="ascii")
    lines = text.splitlines()
    moto = []
    msg = None
    for line in lines:
        if line.startswith("BO_ "):
            msg = line.split()[2].rstrip(":")
        if msg == "NM0_X" and line.startswith(" SG_ Reading :"):
            line = line.replace("16|48@1-", "23|48@0-")  # MSB at byte 2 bit 7, Motorola
        if msg == "NM1_X" and line.startswith(" SG_ Invalid :"):
            line = line.replace("13|1@1+", "15|1@0+")
        if msg == "NM0_FD" and line.startswith(" SG_ ReadingY :"):
            line = line.replace("80|48@1-", "87|48@0-")  # bytes 10..15, Motorola
        moto.append(line)
    dbc = tmp_path / "moto.dbc"
    dbc.write_text("\n".join(moto), encoding="ascii")
    codec = FrameCodec(dbc)
    rng = np.random.default_rng(13)
    changed = [codec.layouts[n] for n in ("NM0_X", "NM1_X", "NM0_FD")]
    assert all(lay.big for lay in changed)
    for lay in changed:
        _check_layout(lay, rng)
    # and end to end: what goes in comes out, on both profiles of that DBC
    for base in (CLASSIC, FD):
        profile = FrameProfile("moto", base.sync, base.readings, dbc=dbc)
        x = rng.normal(size=(4, 3)) * 9.81
        got = np.zeros((4, 3))
        for m in profile.encode_sample(5, x)[1:]:
            r = profile.decode(m, 5)
            for a, v in zip(r.layout.axes, r.values, strict=True):
                got[r.layout.newtonmeter, a] = v
        assert np.array_equal(got, codec.quantize(x)[0])
