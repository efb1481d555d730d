"""Receiver: the per-frame fast path decides every frame as the general path does.

The oracle is the same receiver with its fast path switched off (no message in its
frame-ID tables), i.e. every frame through ``FrameCodec.decode`` and ``_on_sync`` /
``_on_reading``. Damaged, reordered, duplicated, jumped, stale (a reading re-sent 15
samples later, whose CRC fails for the open sample its counter names) and junk
streams, with status bits, must give the same samples and gaps, the same statistics to
the last counter and float, and the same E2E checker states.
"""

from __future__ import annotations

import can
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gradnav.bus.profiles import get_profile
from gradnav.bus.receiver import Receiver
from gradnav.exceptions import FrameError
from gradnav.samples import Gap, Sample

H = 0.01


def encoded(profile: str, n: int, seed: int, k0: int) -> list[can.Message]:
    """Frames of n samples from index k0, some readings saturated or invalid."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 4, 3)) * 9.81
    out = []
    for i in range(n):
        sat = rng.random((4, 3)) < 0.05
        inv = rng.random((4, 3)) < 0.05
        sf = x[i].copy()
        sf[rng.random((4, 3)) < 0.03] = np.inf  # clamped: saturated by the codec
        frames = get_profile(profile).encode_sample(k0 + i, sf, saturated=sat, invalid=inv)
        for j, m in enumerate(frames):
            m.timestamp = 1000.0 + (k0 + i) * H + j * 1e-4
        out += frames
    return out


def events(rx: Receiver, frames: list[can.Message], flush: bool = True) -> list[tuple]:
    out = []
    for m in frames:
        out += rx.feed(m)
    if flush:
        out += rx.flush()
    return [(e.index, e.t, e.specific_force.tobytes(), e.status.tobytes())
            if isinstance(e, Sample) else (e.first_index, e.count, e.t) for e in out
            if isinstance(e, (Sample, Gap))]


def state(rx: Receiver) -> tuple:
    """Everything a receiver remembers between frames."""
    return (rx._next, rx._newest, rx._candidate, rx._gap_first, rx._gap_count,
            {lay.name: k for lay, k in rx._seq.items()}, dict(rx._by_counter),
            {k: (op.values, op.status, op.filled, op.flagged, op.frames)
             for k, op in rx._open.items()},
            {lay.name: (c.last, c.lost) for lay, c in rx._checkers.items()},
            rx.stats.to_dict())


def general(profile: str) -> Receiver:
    rx = Receiver(profile, sample_step=H)
    rx._hot_std, rx._hot_ext = {}, {}  # every frame the general way
    return rx


def lockstep(profile: str, frames: list[can.Message]) -> tuple[Receiver, list[tuple]]:
    """Feed both receivers; the same events and the same state after every frame.

    Returns the fast receiver and its events, flush included."""
    fast, slow = Receiver(profile, sample_step=H), general(profile)
    assert fast._hot_std  # the fast path is on
    out = []
    for m in frames:
        got = events(fast, [m], flush=False)
        assert got == events(slow, [m], flush=False)
        assert state(fast) == state(slow)
        out += got
    got = events(fast, [])
    assert got == events(slow, [])
    out += got
    assert fast.stats.to_dict() == slow.stats.to_dict()
    assert {lay.name: (c.last, c.lost) for lay, c in fast._checkers.items()} == \
        {lay.name: (c.last, c.lost) for lay, c in slow._checkers.items()}
    return fast, out


junk = st.builds(
    can.Message,
    timestamp=st.floats(allow_nan=True, allow_infinity=True),
    arbitration_id=st.one_of(st.sampled_from([0x80, 0x90, *range(0x100, 0x10C),
                                              *range(0x110, 0x114)]),
                             st.integers(0, 0x1FFFFFFF)),
    is_extended_id=st.booleans(),
    is_remote_frame=st.booleans(),
    is_error_frame=st.booleans(),
    is_fd=st.sampled_from([False, True, 0, 1]),
    bitrate_switch=st.sampled_from([False, True, 0, 1]),
    data=st.binary(max_size=64),
    check=st.just(False),
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(0, 10**6),
                          st.sampled_from(["drop", "dup", "flip", "swap", "move", "again",
                                           "reflag", "stale"]),
                          st.integers(0, 10**6)), max_size=30),
       st.lists(junk, max_size=5),
       st.sampled_from(["classic", "fd"]),
       st.integers(0, 3),
       st.sampled_from([0, 7, 250, 2**20]))
@pytest.mark.slow
def test_fast_path_matches_the_general_path(damage, junk_frames, profile, seed, k0):
    frames = encoded(profile, 24, seed, k0)
    fps = get_profile(profile).frames.frames_per_sample
    # a jump (an outage of 150 samples), then more samples
    frames += encoded(profile, 6, seed + 1, k0 + 24 + 150)
    for pos, kind, r in damage:
        pos %= len(frames)
        m = frames[pos]
        if kind == "drop":
            del frames[pos]
        elif kind == "dup":
            frames.insert(pos, m)
        elif kind == "swap" and pos + 1 < len(frames):
            frames[pos], frames[pos + 1] = frames[pos + 1], m
        elif kind == "move":
            frames.insert(r % len(frames), frames.pop(pos))
        elif kind == "again":  # an old frame much later (a stale repeat)
            frames.insert(min(len(frames), pos + 1 + r % 60), m)
        elif kind == "stale":  # re-sent 15 samples later, before that sample's own
            frames.insert(min(len(frames), pos + 15 * fps), m)
        elif kind == "reflag":  # flags a bus may set by value, not as bools
            frames[pos] = can.Message(timestamp=m.timestamp, arbitration_id=m.arbitration_id,
                                      is_extended_id=m.is_extended_id, is_fd=int(m.is_fd),
                                      bitrate_switch=r % 2, data=m.data)
        elif kind == "flip":
            data = bytearray(m.data)
            bit = r % (8 * len(data))
            data[bit // 8] ^= 1 << (bit % 8)
            frames[pos] = can.Message(timestamp=m.timestamp, arbitration_id=m.arbitration_id,
                                      is_fd=m.is_fd, bitrate_switch=m.bitrate_switch,
                                      data=data)
    for i, m in enumerate(junk_frames):
        frames.insert((i * 37) % (len(frames) + 1), m)
    lockstep(profile, frames)


@pytest.mark.parametrize(("profile", "later"), [("classic", 15), ("fd", 15), ("fd", 256)])
@pytest.mark.parametrize("k0", [0, 7, 2**20])
def test_stale_resend_is_decided_as_the_general_path_does(profile, later, k0):
    """Readings of sample k re-sent ``later`` samples later, just before the same
    message of sample k + later (open, that slot empty; the same counter when
    ``later`` is the counter range M, 15 for P01, 256 for P05, so only the freshness
    value in the CRC tells them apart): stale on both paths, and every sample handed
    out with its own readings."""
    n, every = later + 30, 4
    fps = get_profile(profile).frames.frames_per_sample
    clean = encoded(profile, n, 5, k0)
    frames = []
    for i in range(n):
        for j in range(fps):
            if j and i >= later and (i - later) % every == 0 and j % 2:  # odd slots again
                frames.append(clean[(i - later) * fps + j])
            frames.append(clean[i * fps + j])
    resent = len(frames) - len(clean)
    fast, got = lockstep(profile, frames)
    assert fast.stats.rejected["stale"] == resent > 0
    # nothing replaced: the samples of the clean stream, bit for bit
    assert got == events(Receiver(profile, sample_step=H), clean)
    assert fast.stats.samples == n


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(["classic", "fd"]), st.integers(0, 10**9), st.data())
def test_checked_read_is_decode_s_accept_case(profile, which, data):
    """checked_read gives decode's counter and values, or None where decode refuses or a
    status bit is set; payloads with a valid CRC and any field values, or corrupted. A
    reading is sealed for sample k and read as a frame of k, of k + jM (another
    freshness value: decode refuses its CRC) or of no sample (None)."""
    prof = get_profile(profile)
    lay = prof.layouts[which % len(prof.layouts)]
    values = [data.draw(st.integers(0, f.mask)) for f in lay.fields]
    if lay.kind == "reading" and data.draw(st.booleans()):
        for j in range(len(lay.slots)):  # mostly in range, no status bits
            values[1 + 3 * j] = data.draw(st.integers(-prof.codec.raw_max - 2,
                                                      prof.codec.raw_max + 2)) & lay.fields[1].mask
            values[2 + 3 * j] = values[3 + 3 * j] = data.draw(st.sampled_from([0, 0, 0, 1]))
    if lay.kind == "sync" and data.draw(st.booleans()):
        values[0] = values[1] % lay.modulus  # a consistent counter
    k = data.draw(st.integers(0, 2**24))
    payload = lay.pack(values)
    lay.put_crc(payload, k)
    if data.draw(st.booleans()):
        payload[data.draw(st.integers(0, lay.length - 1))] ^= 1 << data.draw(st.integers(0, 7))
    msg = can.Message(arbitration_id=lay.frame_id, is_extended_id=lay.extended, is_fd=lay.fd,
                      data=payload)
    checked = prof.codec.checked_read(lay)
    if lay.kind == "sync":
        got, index = checked(payload), None
    else:
        index = k + lay.modulus * data.draw(st.sampled_from([0, 0, 1, 3]))
        index_of = {values[0]: index} if data.draw(st.integers(0, 4)) else {}
        got = checked(payload, index_of)
        if values[0] not in index_of:
            assert got is None
            return
    try:
        frame = prof.decode(msg, index=index)
    except FrameError:
        assert got is None
        return
    if lay.kind == "sync":
        assert got == (frame.counter, frame.index)
    elif True in frame.saturated or True in frame.invalid:
        assert got is None
    else:
        assert got == (frame.counter, index, frame.values)
