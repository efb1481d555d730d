"""The navigator's frames: DBC facts, cantools as the oracle, round trips, E2E faults."""

from __future__ import annotations

import math
import re
from importlib import resources

import can
import cantools
import crccheck.crc
import numpy as np
import pytest
from _support import ROOT
from cantools.autosar.end_to_end import compute_profile5_crc
from scipy.spatial.transform import Rotation

from gradnav.bus.bustiming import message_time
from gradnav.bus.navframes import STATS_KEYS, NavDecoder, NavEncoder, nav_frames_of
from gradnav.bus.profiles import CLASSIC, FD, FrameProfile, get_profile
from gradnav.exceptions import InputError
from gradnav.solution import NavSolution, NavStatus

DBC = resources.files("gradnav.data").joinpath("gradnav.dbc")
ARCSEC = math.pi / 180 / 3600
#: LSBs as the README and the DBC comments state them
LSB = {"angle_deg": 1e-7, "sigma": 1e-4, "rate": 1e-12}
SIGMA_TOP = (2**26 - 1) * 1e-4  # the saturated / unknown value, arcsec or arcmin
RATE_MAX = (2**47 - 1) * 1e-12
CLASSIC_NAV = ("NAV_STATUS", "NAV_AZIMUTH", "NAV_PITCH", "NAV_ROLL", "NAV_SIGMA",
               "NAV_RATE_X", "NAV_RATE_Y", "NAV_RATE_Z")
PROFILES = ("classic", "fd")


@pytest.fixture(scope="module")
def db():
    return cantools.database.load_string(DBC.read_text(), "dbc", strict=True)


def _solution(rng: np.random.Generator, sample: int, status: NavStatus | None = None
              ) -> NavSolution:
    """A random answer: any attitude, rates over 14 decades, sigmas incl. saturation."""
    status = NavStatus(rng.integers(len(NavStatus))) if status is None else status
    mat = Rotation.random(random_state=rng).as_matrix()
    rate = rng.choice([-1, 1], 3) * 10.0 ** rng.uniform(-13, 1.2, 3)
    sig = [float(x) for x in 10.0 ** rng.uniform(-4, 4.5, 2)]  # up to 31623: saturates
    return NavSolution.from_mat_je(sample, status, mat, sigma_vertical_arcsec=sig[0],
                                   sigma_azimuth_arcmin=sig[1], rate=rate)


def _fields(sol: NavSolution) -> tuple:
    return (sol.sample, sol.status, sol.azimuth_deg, sol.pitch_deg, sol.roll_deg,
            sol.sigma_vertical_arcsec, sol.sigma_azimuth_arcmin, *sol.rate.tolist())


def _same(a: NavSolution, b: NavSolution) -> bool:
    return _fields(a) == _fields(b)


def _close_to_sent(got: NavSolution, sent: NavSolution) -> None:
    """``got`` is ``sent`` within the stated resolution (half an LSB), saturation aside."""
    assert got.sample == sent.sample and got.status is sent.status
    half = LSB["angle_deg"] / 2 * (1 + 1e-6)
    d_az = (got.azimuth_deg - sent.azimuth_deg + 180) % 360 - 180
    d_roll = (got.roll_deg - sent.roll_deg + 180) % 360 - 180
    assert abs(d_az) <= half and abs(got.pitch_deg - sent.pitch_deg) <= half
    assert abs(d_roll) <= half
    assert 0 <= got.azimuth_deg < 360 and -180 < got.roll_deg <= 180
    # the attitude itself: three rotations of at most half an LSB each, far below 0.01"
    err = Rotation.from_matrix(got.mat_je.T @ sent.mat_je).magnitude()
    assert err <= 3 * math.radians(half) and err < 0.001 * ARCSEC
    for g, s in ((got.sigma_vertical_arcsec, sent.sigma_vertical_arcsec),
                 (got.sigma_azimuth_arcmin, sent.sigma_azimuth_arcmin)):
        if not s < SIGMA_TOP - LSB["sigma"] / 2:  # NaN too
            assert g == math.inf  # saturated: "that much or more, or unknown"
        else:
            assert abs(g - s) <= LSB["sigma"] / 2 * (1 + 1e-6)
    want = np.clip(sent.rate, -RATE_MAX, RATE_MAX)
    assert np.all(np.abs(got.rate - want) <= LSB["rate"] / 2 * (1 + 1e-6) + 1e-16 * abs(want))


# ------------------------------------------------------------------ the DBC's facts


def test_profiles_name_their_navigator_messages(db):
    assert CLASSIC.nav_messages == CLASSIC_NAV and FD.nav_messages == ("NAV_FD",)
    for profile, n, modulus, length in ((CLASSIC, 8, 15, 8), (FD, 1, 256, 48)):
        frames = nav_frames_of(profile)
        assert [m.name for m in frames.messages] == list(profile.nav_messages)
        assert frames.frames_per_epoch == n and frames.modulus == modulus
        assert frames.fd == profile.fd and {m.length for m in frames.messages} == {length}
        assert frames.head.name == profile.nav_messages[0]
        for m in frames.messages:
            msg = db.get_message_by_name(m.name)
            assert msg.senders == ["NAV"]
            assert all(s.receivers == ["HIL"] for s in msg.signals)
            assert m.e2e_profile == ("P05" if profile.fd else "P01")
    # every navigator frame yields to every reading frame (the data path keeps priority)
    readings = [m.frame_id for m in db.messages if not m.name.startswith("NAV_")]
    assert min(m.frame_id for p in (CLASSIC, FD) for m in nav_frames_of(p).messages) > max(readings)


def test_status_value_table_is_navstatus(db):
    for name in ("NAV_STATUS", "NAV_FD"):
        choices = db.get_message_by_name(name).get_signal_by_name("Status").choices
        assert {int(k): str(v).upper() for k, v in choices.items()} == {
            s.value: s.name for s in NavStatus}


def test_resolution_and_range(db):
    sig = {(m.name, s.name): s for m in db.messages if m.name.startswith("NAV_") for s in m.signals}
    for (_, name), s in sig.items():
        if name in ("Azimuth", "Pitch", "Roll"):
            assert s.unit == "deg" and s.scale == LSB["angle_deg"] <= 0.01 / 3600
            raw = (round(s.minimum / s.scale), round(s.maximum / s.scale))
            assert raw == {"Azimuth": (0, 3_599_999_999), "Pitch": (-900_000_000, 900_000_000),
                           "Roll": (-1_800_000_000, 1_800_000_000)}[name]
        elif name.startswith("Rate"):
            assert s.unit == "rad/s" and s.scale == LSB["rate"] and s.is_signed
            assert s.maximum == RATE_MAX >= 10 and s.minimum == -s.maximum
        elif name.startswith("Sigma"):
            assert s.unit == {"SigmaVertical": "arcsec", "SigmaAzimuth": "arcmin"}[name]
            assert s.scale == LSB["sigma"] and s.maximum == SIGMA_TOP  # 1.86 deg, 112 deg
            assert s.choices == {2**26 - 1: "SaturatedOrUnknown"}
        elif name == "NavSampleIndex":
            assert s.length == 48 and not s.is_signed
    assert len(sig) == 8 * 2 + 10 + 2 + 10  # Counter, CRC per message; 10 quantities


# ------------------------------------------------------------ cantools as the oracle


def _crc_oracle(data: bytes, data_id: int, fd: bool, head: bool, k: int) -> int:
    """The E2E CRC the DBC's comment states, from crccheck's catalogue CRCs."""
    ident = bytes((data_id & 0xFF, data_id >> 8))
    if fd:
        assert head
        want = crccheck.crc.Crc16CcittFalse.calc(data[2:] + ident)
        assert want == compute_profile5_crc(data, data_id)
        return want
    # P01: CRC-8 0x1D, start 0, no final XOR, Data ID low, high, [k mod 2^8], data
    return crccheck.crc.Crc8GsmA.calc(ident + (b"" if head else bytes((k & 0xFF,))) + data[1:])


@pytest.mark.parametrize("name", PROFILES)
def test_every_frame_decodes_with_cantools_to_the_values_encoded(db, name):
    rng = np.random.default_rng(5)
    enc = NavEncoder(name)
    modulus = enc.frames.modulus
    for epoch in range(2 * modulus + 3):
        sol = _solution(rng, int(rng.integers(0, 2**48)), NavStatus(epoch % len(NavStatus)))
        sent = enc.quantize(sol)
        _close_to_sent(sent, sol)
        got: dict[str, float] = {}
        msgs = enc.encode(sol, timestamp=1.5, channel="x")
        assert len(msgs) == enc.frames.frames_per_epoch
        for msg in msgs:
            m = db.get_message_by_frame_id(msg.arbitration_id)
            assert msg.is_fd == m.is_fd and len(msg.data) == m.length and not msg.is_extended_id
            assert msg.timestamp == 1.5 and msg.channel == "x"
            values = db.decode_message(msg.arbitration_id, msg.data, decode_choices=False)
            assert values.pop("Counter") == epoch % modulus
            data_id = m.dbc.attributes["E2E_DataID"].value
            assert values.pop("CRC") == _crc_oracle(bytes(msg.data), data_id, m.is_fd,
                                                    "NavSampleIndex" in values, sent.sample)
            assert not set(values) & set(got)
            got.update(values)
        assert got.pop("NavSampleIndex") == sent.sample
        assert got.pop("Status") == sent.status.value
        for key, want in (("Azimuth", sent.azimuth_deg), ("Pitch", sent.pitch_deg),
                          ("Roll", sent.roll_deg),
                          ("SigmaVertical", min(sent.sigma_vertical_arcsec, SIGMA_TOP)),
                          ("SigmaAzimuth", min(sent.sigma_azimuth_arcmin, SIGMA_TOP)),
                          ("RateX", sent.rate[0]), ("RateY", sent.rate[1]),
                          ("RateZ", sent.rate[2])):
            assert got.pop(key) == want, key
        assert not got


# -------------------------------------------------------------------- round trips


@pytest.mark.parametrize("name", PROFILES)
def test_round_trip_within_the_resolution(name):
    rng = np.random.default_rng(11)
    enc, dec = NavEncoder(name), NavDecoder(name)
    sols = [_solution(rng, 100 + 10 * i) for i in range(300)]
    # the corners: saturated and unknown sigmas, rates beyond the range, the wraps
    corners = [dict(sigma_vertical_arcsec=math.inf, sigma_azimuth_arcmin=math.nan),
               dict(sigma_vertical_arcsec=SIGMA_TOP, sigma_azimuth_arcmin=0.0),
               dict(sigma_vertical_arcsec=SIGMA_TOP - 0.51e-4,
                    sigma_azimuth_arcmin=SIGMA_TOP - 0.49e-4),
               dict(rate=np.array([math.inf, -math.inf, 1e3])),
               dict(rate=np.array([RATE_MAX, -RATE_MAX, 0.0]))]
    for i, kw in enumerate(corners):
        base = dict(sigma_vertical_arcsec=1.0, sigma_azimuth_arcmin=1.0, rate=np.zeros(3))
        sols.append(NavSolution(10_000 + i, NavStatus.DEGRADED, 359.99999996, 90.0,
                                -180.0, **{**base, **kw}))
    sols.append(NavSolution(2**48 - 1, NavStatus.NAVIGATING, 0.0, -90.0, 179.99999996))
    for sol in sols:
        out = [s for msg in enc.encode(sol) if (s := dec.feed(msg)) is not None]
        assert len(out) == 1
        _close_to_sent(out[0], sol)
        assert _same(out[0], enc.quantize(sol))
    assert {s.status for s in sols} == set(NavStatus)
    assert dec.stats["epochs"] == len(sols) and dec.rejected == 0
    assert dec.stats["used"] == dec.stats["frames"] == len(sols) * enc.frames.frames_per_epoch
    # 360 - 0.4 LSB rounds to 0, -180 is +180, inf and NaN sigmas are "unknown"
    q = enc.quantize(sols[-6])
    assert (q.azimuth_deg, q.roll_deg, q.sigma_vertical_arcsec, q.sigma_azimuth_arcmin) == (
        0.0, 180.0, math.inf, math.inf)
    assert enc.quantize(sols[-3]).rate.tolist() == [RATE_MAX, -RATE_MAX, RATE_MAX]


def test_no_attitude_sends_nan_as_zero_and_attitude_needs_numbers():
    enc = NavEncoder("classic")
    for status in (NavStatus.INITIALISING, NavStatus.FAULT):
        q = enc.quantize(NavSolution(7, status, math.nan, math.nan, math.nan,
                                     rate=np.full(3, math.nan)))
        assert (q.azimuth_deg, q.pitch_deg, q.roll_deg) == (0.0, 0.0, 0.0)
        assert q.rate.tolist() == [0.0] * 3 and q.sigma_vertical_arcsec == math.inf
    for bad, match in ((dict(azimuth_deg=math.nan), "azimuth_deg: NaN"),
                       (dict(roll_deg=math.inf), "roll_deg: must be finite"),
                       (dict(pitch_deg=90.001), "pitch_deg: 90.001 outside"),
                       (dict(sigma_azimuth_arcmin=-1.0), "SigmaAzimuth: must be >= 0"),
                       (dict(rate=np.array([0.0, math.nan, 0.0])), "rate: NaN"),
                       (dict(rate=np.zeros(4)), r"rate: shape must be \(3,\)"),
                       (dict(sample=-1), "sample: must be an integer in 0..281474976710655"),
                       (dict(sample=2**48), "sample: must be an integer")):
        kw = dict(sample=1, status=NavStatus.NAVIGATING, azimuth_deg=1.0, pitch_deg=2.0,
                  roll_deg=3.0)
        with pytest.raises(ValueError, match=match):
            enc.encode(NavSolution(**{**kw, **bad}))
    assert enc.epoch == 0  # nothing was sent


@pytest.mark.parametrize("name", PROFILES)
def test_counters_advance_per_epoch_and_wrap(name):
    enc = NavEncoder(name, first_epoch=7)
    modulus = enc.frames.modulus
    dec = NavDecoder(name)
    for e in range(7, 7 + 2 * modulus + 2):
        sol = NavSolution(50 * e, NavStatus.NAVIGATING, 1.0, 2.0, 3.0)
        msgs = enc.encode(sol)
        assert {m.data[1] & 0xF if not m.is_fd else m.data[2] for m in msgs} == {e % modulus}
        assert [dec.feed(m) is not None for m in msgs][-1]
    assert dec.stats["epochs"] == 2 * modulus + 2 and dec.stats["counter_jumps"] == 0


# ---------------------------------------------------------------- faults on the bus


def _epochs(name: str, n: int, step: int = 10, seed: int = 3
            ) -> tuple[NavEncoder, list[NavSolution], list[list[can.Message]]]:
    rng = np.random.default_rng(seed)
    enc = NavEncoder(name)
    sols = [_solution(rng, 1000 + step * e) for e in range(n)]
    return enc, [enc.quantize(s) for s in sols], [enc.encode(s) for s in sols]


def _feed(dec: NavDecoder, msgs: list[can.Message]) -> list[NavSolution]:
    out = [s for m in msgs if (s := dec.feed(m)) is not None]
    dec.flush()
    st = dec.stats
    assert st["frames"] == st["used"] + st["pending"] + st["dropped"] + dec.rejected
    assert st["pending"] == 0
    return out


def _assert_only(dec: NavDecoder, **want: int) -> None:
    """The stats hold exactly ``want`` besides frames, used, epochs, dropped, ignored."""
    free = {"frames", "used", "epochs", "dropped", "pending", "ignored"}
    got = {k: v for k, v in dec.stats.items() if k not in free and v}
    assert got == {k: v for k, v in want.items() if v}


def test_every_single_bit_flip_is_rejected_never_a_wrong_solution():
    enc, sols, epochs = _epochs("classic", 3)
    for i in range(8):
        for bit in range(64):
            msgs = [m for e in epochs for m in e]
            j = 8 + i  # frame i of epoch 1
            bad = bytearray(msgs[j].data)
            bad[bit // 8] ^= 1 << bit % 8
            msgs[j] = can.Message(arbitration_id=msgs[j].arbitration_id, data=bad,
                                  is_extended_id=False)
            dec = NavDecoder("classic")
            out = _feed(dec, msgs)
            assert [s.sample for s in out] == [sols[0].sample, sols[2].sample]
            assert all(_same(a, b) for a, b in zip(out, (sols[0], sols[2]), strict=True))
            counter_bit = bit // 8 == 1 and bit % 8 < 4
            if i == 0:  # the head: its epoch's other frames are behind a rejected head
                # (not lost), and the next head's counter says one epoch was lost
                _assert_only(dec, bad_crc=1, behind_bad_head=7, epochs_skipped=1)
            else:
                new = (epochs[1][i].data[1] & 0xF) ^ (1 << bit % 8)
                why = ("bad_counter" if counter_bit and new == 15 else
                       "wrong_counter" if counter_bit else "bad_crc")
                _assert_only(dec, incomplete=1, **{why: 1})
                assert dec.stats["dropped"] == 7


def test_fd_bit_flips_are_rejected():
    _, sols, epochs = _epochs("fd", 3)
    for bit in range(48 * 8):
        msgs = [m for e in epochs for m in e]
        bad = bytearray(msgs[1].data)
        bad[bit // 8] ^= 1 << bit % 8
        msgs[1] = can.Message(arbitration_id=msgs[1].arbitration_id, data=bad, is_fd=True,
                              bitrate_switch=True, is_extended_id=False)
        dec = NavDecoder("fd")
        out = _feed(dec, msgs)
        assert len(out) == 2 and _same(out[0], sols[0]) and _same(out[1], sols[2])
        _assert_only(dec, bad_crc=1, epochs_skipped=1)


def _reframe(msg: can.Message, counter: int, k: int, name: str = "classic") -> can.Message:
    """``msg`` with another counter and the CRC that is valid for sample ``k`` (P01)."""
    data = bytearray(msg.data)
    data[1] = data[1] & 0xF0 | counter
    m = cantools.database.load_string(DBC.read_text(), "dbc").get_message_by_frame_id(
        msg.arbitration_id)
    head = any(s.name == "NavSampleIndex" for s in m.signals)
    data[0] = _crc_oracle(bytes(data), m.dbc.attributes["E2E_DataID"].value, False, head, k)
    return can.Message(arbitration_id=msg.arbitration_id, data=data, is_extended_id=False)


def test_wrong_counter_missing_frame_and_other_epochs_frames_are_rejected():
    enc, sols, epochs = _epochs("classic", 40, step=7)

    def run(msgs, **want):
        dec = NavDecoder("classic")
        out = _feed(dec, msgs)
        _assert_only(dec, **want)
        for s in out:  # every solution returned is exactly one that was sent
            assert any(_same(s, t) for t in sols)
        return out, dec

    flat = [m for e in epochs for m in e]
    out, dec = run(flat)
    assert len(out) == 40 and dec.stats["used"] == 320
    # a data frame with the next epoch's counter and a CRC valid for its own sample
    e2 = [list(e) for e in epochs]
    e2[5][3] = _reframe(e2[5][3], 6, sols[5].sample)
    out, _ = run([m for e in e2 for m in e], wrong_counter=1, incomplete=1)
    assert sols[5].sample not in {s.sample for s in out} and len(out) == 39
    # a missing data frame; a missing head (the next head's counter says so)
    e2 = [list(e) for e in epochs]
    del e2[8][6]
    out, dec = run([m for e in e2 for m in e], incomplete=1)
    assert len(out) == 39 and dec.stats["dropped"] == 7
    e2 = [list(e) for e in epochs]
    del e2[9][0]
    out, dec = run([m for e in e2 for m in e], no_status=7, epochs_skipped=1)
    assert len(out) == 39 and dec.stats["dropped"] == 0
    # epoch 20's NAV_ROLL replaced by epoch 5's (the same counter: 15 epochs earlier):
    # its CRC covers sample 1035, not 1140
    e2 = [list(e) for e in epochs]
    assert e2[20][3].data[1] == e2[5][3].data[1]
    e2[20][3] = e2[5][3]
    out, _ = run([m for e in e2 for m in e], bad_crc=1, incomplete=1)
    assert len(out) == 39 and sols[20].sample not in {s.sample for s in out}
    # a frame of the previous epoch repeated inside the next; an old head again; a
    # duplicate
    e2 = [list(e) for e in epochs]
    e2[11].insert(2, e2[10][5])
    e2[12].append(e2[11][0])
    e2[13].insert(3, e2[13][2])
    out, _ = run([m for e in e2 for m in e], wrong_counter=1, stale=1, duplicate=1)
    assert len(out) == 40
    # a lost epoch is seen by the counter; frames without an epoch are rejected
    e2 = [list(e) for e in epochs]
    late = e2[30][4]
    del e2[30]
    out, _ = run([m for e in e2 for m in e] + [late], epochs_skipped=1, no_status=1)
    assert len(out) == 39


def test_a_head_re_signed_for_another_sample_cannot_join_frames():
    # the head of epoch 5 with its counter and sample index changed to epoch 20's,
    # its CRC made valid: the data frames of epoch 5 that follow fail their CRC for
    # the new sample index (the implicit header), so nothing of epoch 5 is delivered
    enc, sols, epochs = _epochs("classic", 20, step=7)
    head = bytearray(epochs[5][0].data)
    head[2:8] = (10**9).to_bytes(6, "little")
    msgs = [m for e in epochs for m in e] + [
        _reframe(can.Message(arbitration_id=0x200, data=head, is_extended_id=False),
                 5, 10**9)] + epochs[5][1:]
    dec = NavDecoder("classic")
    out = _feed(dec, msgs)
    assert len(out) == 20
    _assert_only(dec, bad_crc=7, incomplete=1)


def test_shared_bus_with_readings_and_other_traffic():
    """Readings, the other profile's navigator frames and foreign IDs are ignored."""
    enc, sols, epochs = _epochs("classic", 5)
    fd_frames = NavEncoder("fd").encode(sols[0])
    msgs = []
    for k, e in enumerate(epochs):
        msgs += CLASSIC.encode_sample(k, np.full((4, 3), 9.8))
        msgs += [e[0], *fd_frames, can.Message(arbitration_id=0x7FF, data=b"\0" * 8), *e[1:]]
        msgs.append(can.Message(arbitration_id=0x200, is_extended_id=True, data=b"\1" * 8))
    dec = NavDecoder("classic")
    out = _feed(dec, msgs)
    assert len(out) == 5 and all(_same(a, b) for a, b in zip(out, sols, strict=True))
    assert dec.stats["ignored"] == 5 * (13 + 1 + 1 + 1) and dec.rejected == 0


def test_wrong_format_and_length_are_rejected():
    _, sols, epochs = _epochs("classic", 2)
    m = epochs[0][1]
    msgs = [epochs[0][0],
            can.Message(arbitration_id=m.arbitration_id, data=m.data, is_fd=True,
                        is_extended_id=False),
            can.Message(arbitration_id=m.arbitration_id, data=m.data[:7],
                        is_extended_id=False),
            can.Message(arbitration_id=m.arbitration_id, is_remote_frame=True, dlc=8,
                        is_extended_id=False),
            *epochs[0][1:], *epochs[1]]
    dec = NavDecoder("classic")
    out = _feed(dec, msgs)
    assert len(out) == 2
    _assert_only(dec, wrong_format=2, wrong_length=1)


def test_status_outside_the_value_table_is_rejected():
    _, _, epochs = _epochs("classic", 1)
    head = bytearray(epochs[0][0].data)
    head[1] = head[1] & 0x0F | 0x50  # Status 5: not in the table (the DBC range 0..4)
    msgs = [_reframe(can.Message(arbitration_id=0x200, data=head, is_extended_id=False), 0,
                     0)] + epochs[0][1:]
    dec = NavDecoder("classic")
    assert _feed(dec, msgs) == []
    _assert_only(dec, bad_value=1, behind_bad_head=7)


# ----------------------------------------------------------------------- profiles


def test_profile_without_navigator_messages_cannot_carry_answers():
    bare = FrameProfile("bare", CLASSIC.sync, CLASSIC.readings)
    assert bare.nav_messages == ()
    bare.encode_sample(0, np.zeros((4, 3)))  # its readings work as before
    for cls in (NavEncoder, NavDecoder):
        with pytest.raises(InputError, match="frame profile 'bare' has no navigator messages"):
            cls(bare)


@pytest.mark.parametrize("nav, why", [
    (CLASSIC_NAV[:-1], r"signal\(s\) RateZ missing"),
    ((*CLASSIC_NAV, "NAV_FD"), "signal 'NavSampleIndex' is carried twice"),
    (("NAV_PITCH", "NAV_STATUS", *CLASSIC_NAV[3:], "NAV_AZIMUTH"), None),
    (("NAV_STATUS", "NAV_NOPE"), "message NAV_NOPE missing"),
    (("NAV_STATUS", "NM0_X"), r"signal\(s\) Azimuth, Pitch"),
])
def test_bad_navigator_selection_is_named(nav, why):
    profile = FrameProfile("x", CLASSIC.sync, CLASSIC.readings, nav_messages=nav)
    if why is None:  # any order, the head put first
        assert NavEncoder(profile).frames.head.name == "NAV_STATUS"
        return
    with pytest.raises(InputError, match=f"frame profile 'x': .*gradnav.dbc: .*({why})"):
        NavEncoder(profile)


def test_head_must_be_sent_first(tmp_path):
    moved = tmp_path / "moved.dbc"
    moved.write_text(DBC.read_text().replace("BO_ 512 NAV_STATUS:", "BO_ 600 NAV_STATUS:")
                     .replace(" BO_ 512 ", " BO_ 600 ").replace(" 512 ", " 600 "))
    profile = FrameProfile("m", CLASSIC.sync, CLASSIC.readings, dbc=moved,
                           nav_messages=CLASSIC_NAV)
    with pytest.raises(InputError, match=r"NAV_STATUS\) must have the lowest frame ID"):
        NavDecoder(profile)


def test_range_must_fit_the_bits(tmp_path):
    wide = tmp_path / "wide.dbc"
    wide.write_text(DBC.read_text().replace(" SG_ Status : 12|4@1+ (1,0) [0|4]",
                                            " SG_ Status : 12|4@1+ (1,0) [0|40]"))
    profile = FrameProfile("w", CLASSIC.sync, CLASSIC.readings, dbc=wide,
                           nav_messages=CLASSIC_NAV)
    with pytest.raises(InputError, match=r"message NAV_STATUS: signal 'Status': range "
                       r"\[0\|40\] does not fit its 4 bits"):
        NavEncoder(profile)


def test_registered_profiles_carry_navigator_answers():
    for name in PROFILES:
        assert nav_frames_of(get_profile(name)) is nav_frames_of(get_profile(name))  # cached
    assert set(NavDecoder("fd").stats) == set(STATS_KEYS)


def test_readme_bus_load_is_the_worst_case_at_10_hz():
    rows = re.findall(r"^\| `(classic|fd)` \| `NAV_.*\| ([\d.]+) % \|$",
                      (ROOT / "README.md").read_text(), re.M)
    assert [name for name, _ in rows] == list(PROFILES)
    for name, printed in rows:
        profile = get_profile(name)
        msgs = NavEncoder(profile).encode(NavSolution(1, NavStatus.NAVIGATING, 1.0, 2.0, 3.0))
        load = 10 * sum(message_time(m, profile.bitrate, profile.data_bitrate) for m in msgs)
        assert float(f"{100 * load:.2g}") == float(printed), (name, 100 * load)


@pytest.mark.parametrize("profile", PROFILES)
def test_can_filters_pass_exactly_the_navigator_frames_of_the_profile(db, profile):
    # python-can applies the filters itself on the virtual bus: what comes through is what
    # the kernel lets through on SocketCAN. The oracle: the DBC's NAV_* names of the profile.
    names = CLASSIC_NAV if profile == "classic" else ("NAV_FD",)
    dec = NavDecoder(profile)
    channel = f"navfilters-{profile}"
    with can.Bus(interface="virtual", channel=channel, can_filters=dec.can_filters) as rx, \
            can.Bus(interface="virtual", channel=channel) as tx:
        for m in db.messages:
            tx.send(can.Message(arbitration_id=m.frame_id, is_extended_id=m.is_extended_frame,
                                is_fd=m.length > 8, data=bytes(m.length)))
        # the same IDs as extended frames are other frames: they must not pass
        tx.send(can.Message(arbitration_id=db.get_message_by_name(names[0]).frame_id,
                            is_extended_id=True, data=bytes(8)))
        got = []
        while (msg := rx.recv(0.2)) is not None:
            got.append(db.get_message_by_frame_id(msg.arbitration_id).name)
    assert sorted(got) == sorted(names)
