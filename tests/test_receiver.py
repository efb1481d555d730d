"""Receiver: loss, duplicates, reordering, bad CRC, silence, saturation, full accounting."""

from __future__ import annotations

import threading
import time

import can
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gradnav.bus import frames as F
from gradnav.bus.busreader import BusReader
from gradnav.bus.profiles import get_profile
from gradnav.bus.receiver import Receiver
from gradnav.samples import Gap, Sample

H = 0.01
N = 40


def truth(n: int = N, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, 4, 3)) * 9.81


def stream_frames(x: np.ndarray, profile: str = "classic",
                  k0: int = 0) -> list[list[can.Message]]:
    """Frames per sample, stamped like a bus at 100 Hz."""
    out = []
    for i, sf in enumerate(x):
        frames = get_profile(profile).encode_sample(k0 + i, sf)
        for j, m in enumerate(frames):
            m.timestamp = 1000.0 + (k0 + i) * H + j * 1e-4
        out.append(frames)
    return out


def run(frames: list[can.Message], **kw) -> tuple[list[Sample], list[Gap], Receiver]:
    rx = Receiver(sample_step=H, **kw)
    samples, gaps = [], []
    for m in frames:
        for ev in rx.feed(m):
            (samples if isinstance(ev, Sample) else gaps).append(ev)
        st_ = rx.stats
        assert st_.received == st_.used + st_.rejected_total + st_.pending
    for ev in rx.flush():
        (samples if isinstance(ev, Sample) else gaps).append(ev)
    st_ = rx.stats
    assert st_.pending == 0 and st_.received == st_.used + st_.rejected_total
    return samples, gaps, rx


def check_against_truth(samples: list[Sample], x: np.ndarray, k0: int = 0) -> None:
    q = F.quantize(x)[0]
    for s in samples:
        assert np.array_equal(s.specific_force, q[s.index - k0])
        assert s.t == s.index * H


def flat(blocks):
    return [m for b in blocks for m in b]


@pytest.mark.parametrize("profile", ["classic", "fd"])
def test_clean_stream(profile):
    x = truth()
    samples, gaps, rx = run(flat(stream_frames(x, profile)), profile=profile)
    assert [s.index for s in samples] == list(range(N)) and gaps == []
    check_against_truth(samples, x)
    st_ = rx.stats
    per = {"classic": 13, "fd": 5}[profile]
    assert st_.received == st_.used == per * N and st_.rejected_total == 0
    assert st_.samples == N and st_.missing_samples == 0 and st_.counter_jumps == 0
    assert all(nm.frames == (N * 3 if profile == "classic" else N) for nm in st_.newtonmeters)
    assert st_.sync.e2e == {"initial": 1, "ok": N - 1}


@pytest.mark.parametrize("profile", ["classic", "fd"])
def test_lost_reading_frame_is_a_gap(profile):
    x = truth()
    blocks = stream_frames(x, profile)
    del blocks[10][3]  # NM0_Z (classic) / NM2_FD (fd)
    samples, gaps, rx = run(flat(blocks), profile=profile)
    assert gaps == [Gap(10, 1, 10 * H)]
    assert 10 not in [s.index for s in samples] and len(samples) == N - 1
    check_against_truth(samples, x)
    st_ = rx.stats
    per = {"classic": 13, "fd": 5}[profile]
    assert st_.rejected == {"incomplete": per - 1}
    assert st_.missing_samples == 1 and st_.counter_jumps == 1
    nm = 0 if profile == "classic" else 2
    assert [c.missing_samples for c in st_.newtonmeters] == [int(k == nm) for k in range(4)]


def test_lost_sync_is_a_gap_and_its_frames_are_counted():
    x = truth()
    blocks = stream_frames(x)
    del blocks[7][0]
    del blocks[8][0]
    samples, gaps, rx = run(flat(blocks))
    assert gaps == [Gap(7, 2, 7 * H)]
    assert rx.stats.rejected == {"no_sync": 24}
    assert rx.stats.sync.missing_samples == 2
    check_against_truth(samples, x)


def test_duplicates_are_rejected_and_counted():
    x = truth()
    blocks = stream_frames(x)
    blocks[5].insert(4, blocks[5][3])  # immediate repeat: E2E REPEATED
    blocks[6].append(blocks[6][1])  # later repeat of the same slot
    blocks[9].insert(1, blocks[9][0])  # repeated SYNC
    samples, gaps, rx = run(flat(blocks))
    assert len(samples) == N and gaps == []
    assert rx.stats.rejected == {"duplicate": 3} and rx.stats.duplicates == 3
    check_against_truth(samples, x)


def test_reordered_samples_come_out_in_order():
    x = truth()
    blocks = stream_frames(x)
    blocks[12], blocks[13] = blocks[13], blocks[12]
    samples, gaps, rx = run(flat(blocks))
    assert [s.index for s in samples] == list(range(N)) and gaps == []
    st_ = rx.stats
    # Each of the 13 frames of sample 13 steps 11 -> 13 on its Data ID (a jump, as
    # the E2E check sees it then); each of the 13 of sample 12 then goes backwards.
    assert st_.out_of_order == 13 and st_.counter_jumps == 13 and st_.duplicates == 0
    assert st_.sync.out_of_order == 1
    assert [c.out_of_order for c in st_.newtonmeters] == [3, 3, 3, 3]
    assert st_.sync.e2e == {"initial": 1, "ok": N - 3, "ok_some_lost": 1, "wrong_sequence": 1}
    check_against_truth(samples, x)


def test_reading_late_but_within_window_is_used():
    x = truth()
    blocks = stream_frames(x)
    late = blocks[20].pop(5)
    blocks[21].append(late)  # arrives after SYNC 21: still in the window
    samples, gaps, _ = run(flat(blocks))
    assert len(samples) == N and gaps == []
    check_against_truth(samples, x)


def test_frame_after_its_sample_closed_is_stale():
    x = truth()
    blocks = stream_frames(x)
    blocks[23].insert(1, blocks[20].pop(5))  # right after SYNC 23 closed sample 20
    blocks[33].append(blocks[30].pop(5))  # 3 samples later: its CRC names sample 30
    samples, gaps, rx = run(flat(blocks))
    assert gaps == [Gap(20, 1, 20 * H), Gap(30, 1, 30 * H)]
    assert rx.stats.rejected == {"incomplete": 24, "stale": 2}


def test_bad_crc_and_wrong_length_and_unknown_id():
    x = truth()
    blocks = stream_frames(x)
    bad = blocks[3][2]
    bad.data[4] ^= 0x10
    short = blocks[4][6]
    blocks[4][6] = can.Message(arbitration_id=short.arbitration_id, is_extended_id=False,
                               data=short.data[:7], timestamp=short.timestamp)
    blocks[5].append(can.Message(arbitration_id=0x7FF, is_extended_id=False, data=b"\x00"))
    blocks[5].append(can.Message(arbitration_id=0x100, is_extended_id=True, data=bytes(8)))
    samples, gaps, rx = run(flat(blocks))
    assert gaps == [Gap(3, 2, 3 * H)]
    st_ = rx.stats
    assert st_.crc_failures == 1 and st_.wrong_length == 1 and st_.unknown_ids == 2
    assert st_.newtonmeters[0].crc_failures == 1 and st_.newtonmeters[1].wrong_length == 1
    assert st_.rejected["incomplete"] == 24


def test_silence_is_counted():
    x = truth()
    blocks = stream_frames(x)
    for b in blocks[20:]:
        for m in b:
            m.timestamp += 0.5
    samples, gaps, rx = run(flat(blocks), silence_periods=10)
    assert len(samples) == N and gaps == []
    assert rx.stats.silences == 1
    assert rx.stats.longest_silence_s == pytest.approx(0.5 + H - 12e-4, abs=1e-6)
    assert rx.silent_for(blocks[-1][-1].timestamp + 2.0) == pytest.approx(2.0)


def test_saturation_is_counted_per_newtonmeter():
    x = truth()
    x[4, 2, 1] = 1e3
    x[9, 3, 0] = -1e3
    samples, gaps, rx = run(flat(stream_frames(x)))
    assert rx.stats.saturated_readings == 2
    assert [c.saturated_readings for c in rx.stats.newtonmeters] == [0, 0, 1, 1]
    s4 = samples[4]
    assert s4.saturated.sum() == 1 and s4.saturated[2, 1]
    assert s4.specific_force[2, 1] == (2**47 - 1) * 1e-12


def test_implausible_sync_jump_is_held_and_confirmed_jump_is_a_gap():
    x = truth()
    blocks = stream_frames(x)
    forged = get_profile("classic").encode_sample(10**9, np.zeros((4, 3)))[0]
    blocks[15].insert(5, forged)  # a CRC-valid SYNC far ahead, once
    samples, gaps, rx = run(flat(blocks))
    assert len(samples) == N and gaps == []
    assert rx.stats.rejected == {"implausible_index": 1}
    # an unconfirmed index is not classified and leaves the E2E reference alone
    assert (rx.stats.counter_jumps, rx.stats.out_of_order, rx.stats.duplicates) == (0, 0, 0)
    assert rx.stats.sync.e2e == {"initial": 1, "ok": N - 1, "wrong_sequence": 1}
    # a real outage: the stream resumes 1000 samples later (confirmed by the next SYNC)
    y = truth(10, seed=1)
    after = stream_frames(y, k0=N + 1000)
    samples, gaps, rx = run(flat(stream_frames(x)) + flat(after))
    # 1000 silent samples and not one more: the first SYNC after the outage is held
    # with its readings until the next SYNC confirms the jump, then makes its sample
    assert gaps == [Gap(N, 1000, N * H)]
    assert [s.index for s in samples] == [*range(N), *range(N + 1000, N + 1010)]
    check_against_truth(samples[N:], y, k0=N + 1000)
    assert rx.stats.rejected == {} and rx.stats.missing_samples == 1000
    st_ = rx.stats
    assert st_.pending == 0 and st_.received == st_.used == 13 * (N + 10)
    # one jump per Data ID: the readings of the held SYNC's sample are placed by it
    assert rx.stats.counter_jumps == 13 and rx.stats.out_of_order == 0


def p01_status(step: int, modulus: int, max_delta: int = 3) -> str:
    """AUTOSAR E2E status of a counter step of ``step`` frames (oracle)."""
    delta = step % modulus
    return ("repeated" if delta == 0 else "ok" if delta == 1
            else "ok_some_lost" if delta <= max_delta else "wrong_sequence")


@pytest.mark.parametrize("profile, lost", [("classic", 4), ("classic", 10), ("classic", 14),
                                           ("classic", 15), ("classic", 29), ("fd", 4),
                                           ("fd", 10), ("fd", 255), ("fd", 300)])
def test_outage_gives_exact_health_counts(profile, lost):
    """Samples 0..9, then sample 10 cut short (left open), ``lost`` samples of silence,
    then 20 samples. ``lost`` = M - 1 (14, 255) and 2M - 1 (29) make the first sample
    after the outage share sample 10's counter while 10 is still open. ``max_jump``
    admits every jump here (held jumps: the next test)."""
    x = truth(11 + 20, seed=3)
    k_after = 11 + lost
    blocks = stream_frames(x[:11], profile) + stream_frames(x[11:], profile, k0=k_after)
    per = len(blocks[0])
    part = 1 + 2  # SYNC and the first two reading frames of sample 10
    partial = blocks[10][:part]
    blocks[10] = partial
    samples, gaps, rx = run(flat(blocks), profile=profile, max_jump=1000)
    st_ = rx.stats
    assert [s.index for s in samples] == [*range(10), *range(k_after, k_after + 20)]
    assert gaps == [Gap(10, lost + 1, 10 * H)]
    check_against_truth(samples[:10], x[:10])
    check_against_truth(samples[10:], x[11:], k0=k_after)
    assert st_.received == 30 * per + part and st_.used == 30 * per
    assert st_.rejected == {"incomplete": part}
    assert st_.missing_samples == lost + 1 and st_.gaps == 1
    assert (st_.first_index, st_.last_index) == (0, k_after + 19)
    # Nothing was duplicated or reordered; every Data ID jumped exactly once.
    assert st_.duplicates == 0 and st_.out_of_order == 0
    assert st_.counter_jumps == per and st_.sync.counter_jumps == 1
    assert [c.counter_jumps for c in st_.newtonmeters] == [per // 4] * 4
    assert st_.sync.missing_samples == lost
    # AUTOSAR statuses from the counter alone: one for the jump, then OK again
    modulus = 15 if profile == "classic" else 256
    readings = get_profile(profile).reading_layouts
    got_10 = {m.arbitration_id for m in partial}
    for ch, lays in [(st_.sync, [get_profile(profile).sync_layout]),
                     *[(st_.newtonmeters[nm], [lay for lay in readings if lay.newtonmeter == nm])
                       for nm in range(4)]]:
        want: dict[str, int] = {}
        for lay in lays:
            before = 11 if lay.message.frame_id in got_10 else 10
            for key, n in [("initial", 1), ("ok", before - 1 + 19),
                           (p01_status(k_after - (before - 1), modulus), 1)]:
                want[key] = want.get(key, 0) + n
        assert ch.e2e == want


@pytest.mark.parametrize("profile", ["classic", "fd"])
def test_open_sample_with_the_counter_of_a_new_one_does_not_swallow_it(profile):
    """Only the SYNC of sample 0, then samples M and M + 1 (reviewer's repro)."""
    m = 15 if profile == "classic" else 256
    x = truth(2)
    blocks = stream_frames(x, profile, k0=m)
    head = get_profile(profile).encode_sample(0, np.zeros((4, 3)))[0]
    samples, gaps, rx = run([head, *flat(blocks)], profile=profile, max_jump=1000)
    assert [s.index for s in samples] == [m, m + 1] and gaps == [Gap(0, m, 0.0)]
    check_against_truth(samples, x, k0=m)
    assert rx.stats.rejected == {"incomplete": 1}
    assert (rx.stats.counter_jumps, rx.stats.out_of_order, rx.stats.duplicates) == (1, 0, 0)


@pytest.mark.parametrize("profile, lost", [("classic", 104), ("fd", 255)])
def test_held_jump_with_an_open_sample_s_counter_never_mixes_samples(profile, lost):
    """Sample 10 open (SYNC and one reading), then an outage beyond ``max_jump`` whose
    first sample shares 10's counter: its SYNC is held, and its readings must not
    complete sample 10."""
    x = truth(11 + 10, seed=4)
    k_after = 11 + lost
    blocks = stream_frames(x[:11], profile) + stream_frames(x[11:], profile, k0=k_after)
    per = len(blocks[0])
    blocks[10] = blocks[10][:2]
    samples, gaps, rx = run(flat(blocks), profile=profile)
    # sample 10 incomplete; sample k_after, held with its SYNC, kept once confirmed
    assert [s.index for s in samples] == [*range(10), *range(k_after, k_after + 10)]
    assert gaps == [Gap(10, lost + 1, 10 * H)]
    check_against_truth(samples[:10], x[:10])
    check_against_truth(samples[10:], x[11:], k0=k_after)
    # their CRCs name the held sample, not sample 10 (another freshness value)
    assert rx.stats.rejected == {"incomplete": 2}
    assert rx.stats.counter_jumps == per and rx.stats.out_of_order == 0
    assert rx.stats.duplicates == 0


def test_first_index_is_the_first_sample_handed_out():
    x = truth()
    blocks = stream_frames(x)
    del blocks[0][5]  # sample 0 is lost: its SYNC must not set first_index
    samples, gaps, rx = run(flat(blocks))
    assert gaps == [Gap(0, 1, 0.0)] and samples[0].index == 1
    assert (rx.stats.first_index, rx.stats.last_index) == (1, N - 1)


def test_late_frame_of_a_lost_sync_is_placed_backwards_not_ahead():
    """A reading 3 samples late (no SYNC left to match) is stale, counted once (not also
    out of order), and the frames after it stay in order: the counter places it 3
    back, not 12 ahead."""
    x = truth()
    blocks = stream_frames(x)
    blocks[33].append(blocks[30].pop(5))
    samples, gaps, rx = run(flat(blocks))
    assert gaps == [Gap(30, 1, 30 * H)] and rx.stats.rejected == {"incomplete": 12,
                                                                   "stale": 1}
    assert rx.stats.out_of_order == 0 and rx.stats.duplicates == 0
    assert rx.stats.counter_jumps == 1  # the slot's frame of sample 31 after 29


def test_wrong_profile_is_rejected():
    x = truth(5)
    fd_frames = flat(stream_frames(x, "fd"))
    samples, gaps, rx = run(fd_frames, profile="classic")
    assert samples == [] and rx.stats.rejected == {"wrong_profile": len(fd_frames)}
    classic = flat(stream_frames(x, "classic"))
    samples, gaps, rx = run(classic, profile="fd")
    assert samples == [] and rx.stats.rejected == {"wrong_profile": len(classic)}


# ------------------------------------------------------------------ properties

frames_st = st.builds(
    can.Message,
    timestamp=st.floats(allow_nan=True, allow_infinity=True),
    arbitration_id=st.one_of(st.sampled_from([0x80, 0x90, *range(0x100, 0x10C),
                                              *range(0x110, 0x114)]),
                             st.integers(0, 0x1FFFFFFF)),
    is_extended_id=st.booleans(),
    is_remote_frame=st.booleans(),
    is_error_frame=st.booleans(),
    is_fd=st.booleans(),
    bitrate_switch=st.booleans(),
    data=st.binary(max_size=64),
    check=st.just(False),
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.one_of(frames_st, st.integers(0, 20 * 13 - 1)), max_size=120),
       st.sampled_from(["classic", "fd"]))
def test_arbitrary_frames_only_give_samples_or_counted_rejections(items, profile):
    """Junk, mixed with valid frames (the integers pick one), never raises."""
    valid = flat(stream_frames(truth(20), profile))
    frames = [valid[i % len(valid)] if isinstance(i, int) else i for i in items]
    rx = Receiver(sample_step=H, profile=profile)
    out = []
    for m in frames:
        out += rx.feed(m)
    out += rx.flush()
    assert all(isinstance(e, (Sample, Gap)) for e in out)
    st_ = rx.stats
    # a random ID may be one of the profile's navigator frames: another node's traffic,
    # counted apart (ReceiverStats.navigator_frames), not received
    assert st_.received + st_.navigator_frames == len(frames)
    assert st_.received == st_.used + st_.rejected_total and st_.pending == 0
    idx = [e.index for e in out if isinstance(e, Sample)]
    assert idx == sorted(set(idx))
    assert st_.samples == len(idx)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 30 * 13 - 1),
                          st.sampled_from(["drop", "dup", "flip", "swap"]),
                          st.integers(0, 10**6)), max_size=25),
       st.sampled_from(["classic", "fd"]))
def test_damaged_stream_gives_exact_samples_and_a_consistent_timeline(damage, profile):
    x = truth(30, seed=2)
    blocks = stream_frames(x, profile)
    frames = flat(blocks)
    for pos, kind, r in damage:
        pos %= len(frames)
        m = frames[pos]
        if kind == "drop":
            del frames[pos]
        elif kind == "dup":
            frames.insert(pos, m)
        elif kind == "swap" and pos + 1 < len(frames):
            frames[pos], frames[pos + 1] = frames[pos + 1], m
        elif kind == "flip":
            data = bytearray(m.data)
            bit = r % (8 * len(data))
            data[bit // 8] ^= 1 << (bit % 8)
            frames[pos] = can.Message(arbitration_id=m.arbitration_id, is_extended_id=False,
                                      is_fd=m.is_fd, bitrate_switch=m.bitrate_switch, data=data)
    samples, gaps, rx = run(frames, profile=profile)
    check_against_truth(samples, x)  # single-bit flips never get through the CRC
    # Samples and gaps tile, without overlap, the indices from the first SYNC to arrive
    # intact to the largest intact SYNC index (intact: the bytes sent; two flips of one
    # bit restore them). Each damage drops or changes one frame, so at least 30 - 25 of
    # the SYNCs arrive.
    sync_index = {(b[0].arbitration_id, bytes(b[0].data)): k for k, b in enumerate(blocks)}
    arrived = [sync_index[key] for m in frames
               if (key := (m.arbitration_id, bytes(m.data))) in sync_index]
    assert len(set(arrived)) >= 30 - len(damage)
    covered = sorted([s.index for s in samples]
                     + [g.first_index + i for g in gaps for i in range(g.count)])
    assert covered == list(range(arrived[0], max(arrived) + 1))
    assert rx.stats.missing_samples == sum(g.count for g in gaps)


# ------------------------------------------------------------------ bus drain


def test_bus_reader_drains_in_a_thread_and_stops_before_shutdown():
    x = truth(200)
    chan = f"rx-{id(x)}"
    tx = can.Bus(interface="virtual", channel=chan)
    rxbus = can.Bus(interface="virtual", channel=chan)
    rx = Receiver(sample_step=H)
    try:
        reader = BusReader(rxbus, rx)
        with reader:
            for m in flat(stream_frames(x)):
                tx.send(m)  # all at once: the drain thread keeps up
            got = [e for e in reader.events(duration=5.0, idle=0.3) if e is not None]
        assert not reader.running  # stopped before the bus shuts down
    finally:
        tx.shutdown()
        rxbus.shutdown()
    rx_samples = [e for e in got if isinstance(e, Sample)]
    assert len(rx_samples) == 200 and rx.stats.rejected_total == 0
    check_against_truth(rx_samples, x)


class _FailingBus(can.BusABC):
    """Yields a few frames, then every recv() fails like an unplugged adapter."""

    def __init__(self, frames):
        super().__init__(channel="failing")
        self.frames = list(frames)
        self.calls = 0
        self.lock = threading.Lock()

    def _recv_internal(self, timeout):
        with self.lock:
            self.calls += 1
            if self.frames:
                return self.frames.pop(0), False
        time.sleep(0.001)
        raise can.CanOperationError("adapter gone")

    def send(self, msg, timeout=None):
        raise NotImplementedError


def test_bus_error_is_reported_after_the_frames_before_it():
    x = truth(5)
    bus = _FailingBus(flat(stream_frames(x)))
    rx = Receiver(sample_step=H, window=0)
    got = []
    with BusReader(bus, rx, poll=0.01) as reader:
        with pytest.raises(can.CanOperationError, match="bus receive failed: adapter gone"):
            for e in reader.events(duration=5.0):
                if e is not None:
                    got.append(e)
        assert reader.error is not None
    bus.shutdown()
    assert [s.index for s in got] == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("profile, lag", [("classic", 15), ("classic", 30), ("classic", 7),
                                          ("classic", 16), ("fd", 256), ("fd", 3)])
def test_reading_re_sent_later_is_stale_and_never_replaces(profile, lag):
    """A reading frame of sample 5 re-sent ``lag`` samples later, before the genuine
    frame of that period: at a multiple of M it passes the counter (issue 9: it used to
    replace the genuine reading); it is ``stale``, the genuine one is used."""
    x = truth(lag + 20, seed=5)
    blocks = stream_frames(x, profile)
    blocks[5 + lag].insert(1, blocks[5][2])  # right after the SYNC of sample 5 + lag
    samples, gaps, rx = run(flat(blocks), profile=profile)
    assert [s.index for s in samples] == list(range(lag + 20)) and gaps == []
    check_against_truth(samples, x)  # bit-exact: nothing replaced
    assert rx.stats.rejected == {"stale": 1}  # counted once: not also out of order
    assert rx.stats.duplicates == 0 and rx.stats.out_of_order == 0


# -- bad logs and interrupted listening (gradnav listen --log) ----------------------


def write_log(path, blocks) -> None:
    """A candump -L log of ``blocks`` (frames per sample), as python-can writes it."""
    with can.Logger(str(path)) as log:
        for m in flat(blocks):
            log.on_message_received(m)


def listen_refuses(path, *needles: str, args=()) -> str:
    from _support import one_line_error, run_cli

    proc = run_cli("gradnav", "listen", "--log", str(path), "--quiet", *args, check=False)
    return one_line_error(proc, *needles)


@pytest.fixture
def good_log(tmp_path):
    path = tmp_path / "good.log"
    write_log(path, stream_frames(truth(20)))
    return path


@pytest.mark.parametrize("cut, why", [
    (-7, "the data has an odd number of hex digits (cut off?)"),  # inside the data
    (-6, "the file ends inside this line (cut off?): no newline after it"),  # whole bytes
    ("ts", "timestamp '(1000.19' is not '(seconds)'"),  # inside the timestamp
])
def test_a_log_cut_off_is_refused_naming_the_line(tmp_path, good_log, cut, why):
    text = good_log.read_text()
    lines = text.splitlines()
    n = len(lines)
    last = lines[-1]
    if cut == "ts":
        lines[-1] = last[:last.index(".") + 3]
    else:
        lines[-1] = last[:cut]
    bad = tmp_path / "cut.log"
    bad.write_text("\n".join(lines))  # no newline: the file ends where it was cut
    listen_refuses(bad, f"{bad}:{n}: {why}")


def test_a_bad_line_in_the_middle_names_file_line_and_reason(tmp_path, good_log):
    lines = good_log.read_text().splitlines()
    lines[7] = lines[7].split("#")[0]  # no data part
    lines[9] = lines[9].replace(" ", "  ")  # extra spaces are fine
    bad = tmp_path / "bad.log"
    bad.write_text("\n".join(lines) + "\n")
    listen_refuses(bad, f"{bad}:8: frame ", "is not id#data")


def test_candump_named_asc_says_so(tmp_path, good_log):
    bad = tmp_path / "really-candump.asc"
    bad.write_text(good_log.read_text())
    listen_refuses(bad, f"{bad}: not an ASC file: its first line looks like candump",
                   "name it .log")


def test_asc_named_log_says_so(tmp_path):
    asc = tmp_path / "t.asc"
    with can.Logger(str(asc)) as log:
        for m in flat(stream_frames(truth(3))):
            log.on_message_received(m)
    bad = tmp_path / "really-asc.log"
    bad.write_text(asc.read_text())
    listen_refuses(bad, f"{bad}:1: ", "the file looks like ASC: name it .asc")


@pytest.mark.parametrize("profile, other", [("fd", "classic"), ("classic", "fd")])
def test_log_of_another_profile_gives_a_hint(tmp_path, profile, other):
    path = tmp_path / f"{profile}.log"
    write_log(path, stream_frames(truth(10), profile))
    n = 10 * get_profile(profile).frames_per_sample
    args = () if other == "classic" else ("--profile", "fd")
    listen_refuses(path, f"{path}: 0 of {n} frames matched profile {other}: {n} are frames "
                   f"of profile {profile}: try --profile {profile}", args=args)


def test_interrupted_listen_leaves_open_samples_pending_not_lost(tmp_path, good_log,
                                                                 monkeypatch):
    """Ctrl-C while sample 12's frames are still coming: 12 stays pending, nothing lost."""
    import json

    from gradnav.cliutil import build_parser, dispatch
    from gradnav.commands import listen

    frames = list(can.LogReader(str(good_log)))
    cut = 12 * 13 + 5  # SYNC and four readings of sample 12

    def interrupted(path):
        yield from frames[:cut]
        raise KeyboardInterrupt

    monkeypatch.setattr(listen, "log_frames", interrupted)
    out = tmp_path / "rx.json"
    parser = build_parser("gradnav", "gradnav.commands", ("listen",), "test")
    code = dispatch(parser, ["listen", "--log", str(good_log), "--quiet", "--json", str(out)])
    st_ = json.loads(out.read_text())["stats"]
    assert code == 0
    assert st_["samples"] == 12 and st_["missing_samples"] == 0 and st_["gaps"] == 0
    assert st_["pending"] == 5 and st_["received"] == cut == st_["used"] + 5
    assert json.loads(out.read_text())["open_samples"] == 1
