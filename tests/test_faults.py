"""Fault injection: every kind, injected on a bus, counted exactly by the receiver.

The oracle of each test is the injector's own record (``faults.json``: kind, sample,
frame) and the clean readings; the receiver's counters must equal what the record
implies, kind by kind. :class:`TestFaultsVirtual` runs on python-can's virtual bus;
:class:`TestFaultsSocketcan` reruns the bit-flip, loss and silence cases on a real
``vcan0`` (in the UML guest kernel, tests/test_socketcan.py).
"""

from __future__ import annotations

import json
import uuid
from collections import Counter

import can
import crccheck.crc
import numpy as np
import pytest
from _support import ROOT, one_line_error, run_cli
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from gradnav.bus import frames as F
from gradnav.bus.busreader import BusReader
from gradnav.bus.profiles import get_profile
from gradnav.bus.receiver import Receiver
from gradnav.exceptions import InputError
from gradnav.samples import Gap, Sample
from testbed.bus.faults import FAULTS_FILE, FaultInjector, parse_fault, parse_faults
from testbed.bus.streaming import stream

H = 0.01


def truth(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, 4, 3)) * 9.81


def q(x: np.ndarray) -> np.ndarray:
    return F.quantize(x)[0]


class Run:
    def __init__(self, samples, gaps, rx, inj, x, sent):
        self.samples, self.gaps, self.rx, self.inj, self.x, self.sent = (
            samples, gaps, rx, inj, x, sent)
        self.st = rx.stats

    def events(self, kind: str) -> list:
        return [e for e in self.inj.events if e.kind == kind]

    def exact_where_used(self, x: np.ndarray | None = None) -> None:
        ref = q(self.x if x is None else x)
        for s in self.samples:
            assert np.array_equal(s.specific_force, ref[s.index]), s.index


class TestFaultsVirtual:
    """Streamer with faults and receiver on one bus (python-can's pattern)."""

    INTERFACE = "virtual"
    CHANNEL: str | None = None

    def roundtrip(self, specs, n: int = 120, profile: str = "classic", seed: int = 1,
                  x: np.ndarray | None = None, ends: bool = False) -> Run:
        """Stream ``n`` samples with faults to a receiver; ``ends``: it knows the record's
        first sample (0) and its end (``n``), as the testbed's own receiver does."""
        x = truth(n) if x is None else x
        chan = self.CHANNEL or f"faults-{uuid.uuid4().hex[:8]}"
        fd = get_profile(profile).fd
        rxbus = can.Bus(interface=self.INTERFACE, channel=chan, fd=fd)
        txbus = can.Bus(interface=self.INTERFACE, channel=chan, fd=fd)
        inj = FaultInjector(parse_faults(specs), seed=seed, sample_step=H, profile=profile)
        rx = Receiver(profile, sample_step=H, first_index=0 if ends else None)
        try:
            with BusReader(rxbus, rx) as reader:
                sent = stream(list(enumerate(x)), txbus, profile=profile, sample_step=H,
                              faults=inj)
                got = [e for e in reader.events(duration=20.0, idle=0.5) if e is not None]
        finally:
            txbus.shutdown()
            rxbus.shutdown()
        got += rx.flush(end=n if ends else None)
        st_ = rx.stats
        assert st_.pending == 0 and st_.received == st_.used + st_.rejected_total
        assert st_.received == sent.frames and sent.faults == len(inj.events)
        return Run([e for e in got if isinstance(e, Sample)],
                   [e for e in got if isinstance(e, Gap)], rx, inj, x, sent)

    # -- frame kinds ---------------------------------------------------------------

    def test_loss(self):
        r = self.roundtrip("loss:rate=0.02")
        lost = r.events("loss")
        assert len(lost) > 10
        per: dict[int, list[str]] = {}
        for e in lost:
            per.setdefault(e.sample, []).append(e.frame)
        sync_lost = {k for k, names in per.items() if "SYNC" in names}
        assert r.st.missing_samples == len(per) and r.st.samples == 120 - len(per)
        assert sorted(s.index for s in r.samples) == sorted(set(range(120)) - set(per))
        want = Counter()
        for k, names in per.items():
            want["no_sync" if k in sync_lost else "incomplete"] += 13 - len(names)
        assert r.st.rejected == want
        assert r.st.sync.missing_samples == len(sync_lost)
        for nm in range(4):
            hit = {k for k, names in per.items() if k not in sync_lost
                   and any(n.startswith(f"NM{nm}_") for n in names)}
            assert r.st.newtonmeters[nm].missing_samples == len(hit)
        r.exact_where_used()

    def test_burst(self):
        r = self.roundtrip("burst:at=30,for=10")
        assert len(r.events("burst")) == 13 * 10
        assert r.gaps == [Gap(30, 10, 30 * H)] and r.st.rejected == {}
        assert r.st.samples == 110
        r.exact_where_used()

    @pytest.mark.parametrize("at, length", [(110, 30), (0, 5), (119, 1)])
    def test_burst_at_the_record_s_ends_is_counted_exactly(self, at, length):
        """A burst running past the last sample, or from the first: counted 0 lost of
        601 before; a receiver that knows the record's ends counts them exactly."""
        r = self.roundtrip(f"burst:at={at},for={length}", ends=True)
        lost = sorted({e.sample for e in r.events("burst")})  # the injector's record
        assert lost == list(range(at, min(at + length, 120)))
        assert r.gaps == [Gap(at, len(lost), at * H)]
        assert r.st.missing_samples == len(lost) and r.st.samples == 120 - len(lost)
        assert r.st.rejected == {}
        r.exact_where_used()

    @pytest.mark.parametrize("length", [101, 150, 400])
    def test_a_gap_longer_than_max_jump_costs_its_own_samples(self, length):
        """The first SYNC after an outage of more than max_jump (100) samples is held
        until the next confirms it: held with its readings, not lost (it cost one more
        sample, rejected implausible_index)."""
        n = length + 60
        r = self.roundtrip(f"burst:at=30,for={length}", n=n)
        lost = sorted({e.sample for e in r.events("burst")})
        assert r.gaps == [Gap(30, len(lost), 30 * H)] and len(lost) == length
        assert r.st.missing_samples == length and r.st.samples == n - length
        assert r.st.rejected == {}
        r.exact_where_used()

    def test_burst_in_seconds(self):
        r = self.roundtrip("burst:at=0.5s,for=50ms", n=80)
        assert r.gaps == [Gap(50, 5, 50 * H)]

    def test_sync_loss(self):
        r = self.roundtrip("sync_loss:rate=0.05")
        lost = {e.sample for e in r.events("sync_loss")}
        assert len(lost) == len(r.events("sync_loss")) > 2
        # a receiver starts at the first SYNC it sees: sample 0 lost is not "missing"
        assert r.st.sync.missing_samples == r.st.missing_samples == len(lost - {0})
        assert r.st.rejected == {"no_sync": 12 * len(lost)}
        r.exact_where_used()

    def test_duplicate(self):
        r = self.roundtrip("duplicate:rate=0.02")
        n = len(r.events("duplicate"))
        assert n > 10 and r.st.rejected == {"duplicate": n} and r.st.duplicates == n
        assert r.st.samples == 120
        r.exact_where_used()

    def test_reorder(self):
        r = self.roundtrip("reorder:rate=0.1")
        moved = [e.sample for e in r.events("reorder")]
        assert len(moved) > 3
        assert [s.index for s in r.samples] == list(range(120)) and r.st.rejected == {}
        # a sample sent after the next one: each of its 13 Data IDs goes backwards once
        # (the last sample, sent after nothing, stays in order)
        assert r.st.out_of_order == 13 * sum(k < 119 for k in moved)
        r.exact_where_used()

    @pytest.mark.parametrize("by", [1, 2])
    def test_delay_within_the_window_is_used(self, by):
        """A reading held up to the window is used; a SYNC held at all lets the
        readings of its sample arrive before it (no_sync): that sample is lost."""
        r = self.roundtrip(f"delay:rate=0.02,by={by}")
        ev = r.events("delay")
        sync_late = {e.sample for e in ev if e.frame == "SYNC"}
        assert len(ev) > 10 and sync_late
        assert [s.index for s in r.samples] == sorted(set(range(120)) - sync_late)
        assert set(r.st.rejected) <= {"no_sync", "incomplete"}
        assert r.st.rejected_total == 13 * len(sync_late)
        r.exact_where_used()

    def test_delay_beyond_the_window_is_stale(self):
        r = self.roundtrip("delay:rate=0.02,by=5")
        # frames due after the last sample are sent at the end: within the window of
        # the last SYNC (119 - 2) that is still in time
        ev = [e for e in r.events("delay") if e.sample < 117 or e.frame == "SYNC"]
        hit = {e.sample for e in ev}
        assert len(ev) > 10 and r.st.missing_samples == len(hit)
        readings = Counter(e.sample for e in ev if e.frame != "SYNC")
        sync_late = {e.sample for e in ev if e.frame == "SYNC"}
        want = Counter(stale=sum(readings.values()), late=len(sync_late))
        for k in hit:
            want["no_sync" if k in sync_late else "incomplete"] += (
                12 - readings[k] if k in sync_late else 13 - readings[k])
        assert r.st.rejected == want
        r.exact_where_used()

    @pytest.mark.parametrize("profile, lag", [("classic", 15), ("classic", 30), ("classic", 4),
                                              ("fd", 256), ("fd", 20)])
    def test_stale(self, profile, lag):
        n = 300 if profile == "fd" else 120
        r = self.roundtrip(f"stale:rate=0.02,lag={lag}", n=n, profile=profile)
        k = len(r.events("stale"))
        assert k > 5
        assert r.st.rejected == {"stale": k} and r.st.samples == n
        assert r.st.out_of_order == 0  # counted once, as stale (it was out_of_order too)
        r.exact_where_used()  # a stale reading never replaces the genuine one

    @pytest.mark.parametrize("profile", ["classic", "fd"])
    def test_bitflip(self, profile):
        r = self.roundtrip("bitflip:rate=0.02", profile=profile)
        ev = r.events("bitflip")
        assert len(ev) > 5
        p = get_profile(profile)
        by_name = {lay.name: lay for lay in p.codec.layouts.values()}
        # the counter a flipped reading now carries, decoded by cantools (independent)
        bad_counter = 0
        for e in ev:
            lay = by_name[e.frame]
            clean = next(m for m in p.encode_sample(e.sample, r.x[e.sample])
                         if m.arbitration_id == lay.frame_id)
            data = bytearray(clean.data)
            for b in map(int, e.detail.split()[1:]):
                data[b // 8] ^= 1 << (b % 8)
            ctr = lay.message.decode_simple(bytes(data), decode_choices=False,
                                            scaling=False)["Counter"]
            bad_counter += lay.kind == "reading" and ctr >= lay.modulus
        rej = r.st.rejected
        assert rej["bad_counter"] == bad_counter
        # every flip detected; a corrupted reading counts stale when its CRC happens to
        # hold for an earlier sample (about tries/2^8, receiver docstring)
        assert rej["bad_crc"] + rej["bad_counter"] + rej["stale"] == len(ev)
        assert r.st.missing_samples == len({e.sample for e in ev})
        r.exact_where_used()

    def test_dlc(self):
        r = self.roundtrip("dlc:rate=0.02")
        ev = r.events("dlc")
        assert len(ev) > 10 and r.st.wrong_length == len(ev)
        assert r.st.missing_samples == len({e.sample for e in ev})
        r.exact_where_used()

    def test_jitter(self):
        r = self.roundtrip("jitter:std=2ms", n=60)
        assert len(r.events("jitter")) == 60 * 13
        assert [s.index for s in r.samples] == list(range(60)) and r.st.rejected == {}
        r.exact_where_used()

    # -- sensor kinds ----------------------------------------------------------------

    def test_silent(self):
        r = self.roundtrip("silent:nm=2,at=20,for=15")
        assert len(r.events("silent")) == 15 * 3
        assert r.gaps == [Gap(20, 15, 20 * H)]
        assert [c.missing_samples for c in r.st.newtonmeters] == [0, 0, 15, 0]
        assert r.st.rejected == {"incomplete": 15 * 10}
        r.exact_where_used()

    def test_stuck(self):
        r = self.roundtrip("stuck:nm=1,axis=y,at=10,for=20", n=60)
        assert len(r.events("stuck")) == 20
        y = r.x.copy()
        y[10:30, 1, 1] = r.x[10, 1, 1]
        r.exact_where_used(y)
        assert len({s.specific_force[1, 1] for s in r.samples[10:30]}) == 1
        assert r.st.saturated_readings == 0

    def test_saturate_at_full_scale(self):
        r = self.roundtrip("saturate:nm=0,axis=x,at=5,for=4", n=30)
        assert len(r.events("saturate")) == 4
        assert r.st.saturated_readings == r.st.newtonmeters[0].saturated_readings == 4
        for s in r.samples[5:9]:
            assert s.saturated[0, 0] and s.saturated.sum() == 1
            assert abs(s.specific_force[0, 0]) == (2**47 - 1) * 1e-12

    def test_saturate_at_a_limit(self):
        r = self.roundtrip("saturate:nm=3,at=0,for=40,limit=8", n=40)
        over = int((np.abs(r.x[:, 3]) > 8).sum())
        assert over > 5 and len(r.events("saturate")) == over
        assert r.st.saturated_readings == r.st.newtonmeters[3].saturated_readings == over
        y = r.x.copy()
        y[:, 3] = np.clip(y[:, 3], -8, 8)
        r.exact_where_used(y)

    def test_bias_step(self):
        r = self.roundtrip("bias:nm=3,axis=z,at=50,value=0.001", n=80)
        assert len(r.events("bias")) == 30
        y = r.x.copy()
        y[50:, 3, 2] += 0.001
        r.exact_where_used(y)

    def test_faults_json_and_seed(self, tmp_path):
        a = self.roundtrip("loss:rate=0.05;duplicate:rate=0.02", n=40, seed=7)
        b = self.roundtrip("loss:rate=0.05;duplicate:rate=0.02", n=40, seed=7)
        c = self.roundtrip("loss:rate=0.05;duplicate:rate=0.02", n=40, seed=8)
        assert a.inj.events == b.inj.events != c.inj.events
        path = a.inj.save(tmp_path)
        assert path.name == FAULTS_FILE
        rec = json.loads(path.read_text())
        assert rec["counts"] == dict(Counter(e.kind for e in a.inj.events))
        assert len(rec["events"]) == len(a.inj.events) and rec["seed"] == 7


@pytest.mark.socketcan
@pytest.mark.usefixtures("vcan")
class TestFaultsSocketcan(TestFaultsVirtual):
    """The bit-flip, loss and silence cases on a real SocketCAN ``vcan0``."""

    INTERFACE = "socketcan"
    CHANNEL = "vcan0"


_VIRTUAL_ONLY = [name for name in dir(TestFaultsVirtual) if name.startswith("test_")
                 and not any(k in name for k in ("bitflip", "loss", "silent"))]
for _name in _VIRTUAL_ONLY:
    setattr(TestFaultsSocketcan, _name, None)  # not collected: the class runs three cases


# -- the spec grammar ------------------------------------------------------------


@pytest.mark.parametrize("text, why", [
    ("lose:rate=0.1", "unknown kind 'lose': kinds are loss, burst"),
    ("loss", "rate= is required"),
    ("loss:rate=2", "rate=2: a rate must be in [0, 1]"),
    ("loss:p=0.1", "unknown key 'p': loss takes rate"),
    ("burst:at=5x", "expected a sample count (30) or a time (60s, 250ms)"),
    ("burst:at=1.5", "a sample count must be a whole number"),
    ("silent:nm=4,at=1", "a newtonmeter is 0..3"),
    ("stuck:nm=0,axis=w,at=1", "expected x, y, z or all"),
    ("jitter:std=3", "give a unit: s or ms"),
    ("loss:rate", "expected KEY=VALUE"),
    ("stale:rate=0.1,lag=0", "lag= must be positive"),
])
def test_bad_specs_areone_line_error(text, why):
    with pytest.raises(InputError) as err:
        parse_fault(text)
    msg = str(err.value)
    assert msg.startswith(f"fault {text!r}: ") and why in msg and "\n" not in msg


def test_spec_defaults_and_units():
    s = parse_fault("stale:rate=0.5")
    assert s.params == {"rate": 0.5, "lag": 15} and s.level == "frame"
    b = parse_fault("burst:at=60s,for=250ms")
    assert b.samples("at", 0.01) == 6000 and b.samples("for", 0.01) == 25
    assert [f.kind for f in parse_faults("loss:rate=0.01; burst:at=3 ;")] == ["loss", "burst"]


# -- random mixes ----------------------------------------------------------------

_MIX = st.lists(st.one_of(
    st.builds(lambda r: f"loss:rate={r}", st.floats(0, 0.05)),
    st.builds(lambda a, n: f"burst:at={a},for={n}", st.integers(0, 50), st.integers(1, 8)),
    st.builds(lambda r: f"sync_loss:rate={r}", st.floats(0, 0.1)),
    st.builds(lambda r: f"duplicate:rate={r}", st.floats(0, 0.05)),
    st.builds(lambda r: f"reorder:rate={r}", st.floats(0, 0.2)),
    st.builds(lambda r, b: f"delay:rate={r},by={b}", st.floats(0, 0.05), st.integers(1, 6)),
    st.builds(lambda r, g: f"stale:rate={r},lag={g}", st.floats(0, 0.05), st.integers(3, 30)),
    st.builds(lambda r, b: f"bitflip:rate={r},bits={b}", st.floats(0, 0.05), st.integers(1, 3)),
    st.builds(lambda r: f"dlc:rate={r}", st.floats(0, 0.05)),
    st.builds(lambda s: f"jitter:std={s}ms", st.floats(0, 5)),
    st.builds(lambda k, a, n: f"silent:nm={k},at={a},for={n}", st.integers(0, 3),
              st.integers(0, 50), st.integers(1, 10)),
), min_size=1, max_size=6)


# derandomized: the same 30 mixes on every run (CI must not depend on luck); a mix a
# random search found (a delayed SYNC after a burst: a reading placed a counter period
# early and counted bad_crc) is pinned as a regression
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow],
          derandomize=True)
@example(specs=["burst:at=13,for=6", "delay:rate=0.03125,by=2"], seed=251, profile="classic")
@given(specs=_MIX, seed=st.integers(0, 2**16), profile=st.sampled_from(["classic", "fd"]))
def test_random_fault_mixes_are_accounted_for(specs, seed, profile):
    _check_mix(*_run_mix(specs, seed, profile))


def _run_mix(specs, seed, profile, n=60):
    """``n`` samples through a fault mix: (injector, receiver, handed out, clean samples)."""
    x = truth(n, seed=seed % 7)
    inj = FaultInjector(parse_faults(specs), seed=seed, sample_step=H, profile=profile)
    sent: list[can.Message] = []

    class Capture(can.BusABC):  # the frames as the bus gets them, in order
        def __init__(self) -> None:
            super().__init__(channel="capture")

        def send(self, msg: can.Message, timeout: float | None = None) -> None:
            sent.append(msg)

        def _recv_internal(self, timeout):  # pragma: no cover - never received from
            return None, False

    bus = Capture()
    try:
        stream(list(enumerate(x)), bus, profile=profile, sample_step=H, faults=inj)
    finally:
        bus.shutdown()
    rx = Receiver(profile, sample_step=H)
    got = list(rx.iter(sent))
    assert rx.stats.received == len(sent)
    return inj, rx, got, q(x)


def crc8_misses(detail: str) -> bool:
    """Whether a classic (P01) frame's CRC-8 cannot see the flips ``"bits b1 b2 .."``.

    Bit b is bit ``b % 8`` of byte ``b // 8`` (testbed.bus.faults), byte 0 the CRC over what
    precedes the data (Data ID, freshness) and bytes 1..7. The CRC is affine in the data:
    a flip pattern e passes iff its CRC byte equals the CRC's linear part of its data
    bytes, crccheck's SAE J1850 of e's bytes 1..7 against that of zeros. (P01's CRC-8,
    polynomial 0x1D, has Hamming distance 3 at this length: 141 of the 27 720 3-bit
    patterns of the data bytes pass; every 1- and 2-bit one is caught.)
    """
    e = bytearray(8)
    for b in map(int, detail.split()[1:]):
        e[b // 8] ^= 1 << (b % 8)
    crc = crccheck.crc.Crc8SaeJ1850
    return e[0] == crc.calc(bytes(e[1:])) ^ crc.calc(bytes(7))


def _check_mix(inj, rx, got, ref):
    st_ = rx.stats
    assert st_.received == st_.used + st_.rejected_total + st_.pending
    assert st_.pending == 0
    counts = Counter(e.kind for e in inj.events)
    rej = st_.rejected
    # detectable kinds, counted as injected
    assert rej["wrong_length"] == counts["dlc"]
    corrupted = rej["bad_crc"] + rej["bad_counter"]
    # a reading's CRC covers its sample's freshness, which only its SYNC gives: a flipped
    # reading of a sample whose SYNC did not come intact and first cannot be checked,
    # and is rejected as no_sync (module docstring of gradnav.bus.receiver)
    no_sync_of = {e.sample for e in inj.events
                  if e.frame in ("SYNC", "*") and e.kind not in ("jitter", "duplicate")}
    unverifiable = sum(1 for e in inj.events if e.kind == "bitflip" and e.frame != "SYNC"
                       and e.sample in no_sync_of)
    assert unverifiable <= rej["no_sync"]
    # flips the CRC cannot see (P01 only: P05's CRC-16 sees every 1..3-bit flip of a
    # 64-byte frame, Hamming distance 4 up to 32 751 bits) may pass as valid frames
    fs = inj.profile.frames
    e2e = {lay.message.name: lay.e2e_profile for lay in (fs.sync, *fs.readings)}
    missed = [e for e in inj.events if e.kind == "bitflip" and e2e[e.frame] == "P01"
              and crc8_misses(e.detail)]
    assert corrupted <= counts["bitflip"]
    assert counts["bitflip"] - len(missed) <= corrupted + rej["stale"] + unverifiable
    # (a reordered first sample arrives after the SYNC the receiver starts at: stale)
    per = inj.profile.frames_per_sample
    assert rej["stale"] <= (counts["bitflip"] + counts["stale"] + counts["delay"]
                            + per * counts["reorder"])
    # nothing handed out mixes samples: every sample is the clean one, bit for bit, but
    # for at most one per flip the CRC cannot see
    samples = [e for e in got if isinstance(e, Sample)]
    wrong = [s for s in samples if not np.array_equal(s.specific_force, ref[s.index])]
    assert len(wrong) <= len(missed)
    # every sample is handed out or lost, once, in index order
    seen = [k for e in got for k in ([e.index] if isinstance(e, Sample)
                                     else range(e.first_index, e.first_index + e.count))]
    assert seen == list(range(seen[0], seen[0] + len(seen))) if seen else True
    assert st_.samples == len(samples)
    return wrong, missed


# -- the commands ----------------------------------------------------------------

PAPER = ROOT / "models" / "paper1993.xml"


def _with_faults(tmp_path, data: str):
    text = PAPER.read_text()
    at = text.index('<numeric name="gradnav/latitude_deg"')
    path = tmp_path / "faulty.xml"
    path.write_text(text[:at] + f'<text name="gradnav/faults" data="{data}"/>\n' + text[at:])
    return path


def test_testbed_run_writes_the_fault_record(tmp_path):
    scen = _with_faults(tmp_path, "burst:at=10,for=5")
    out = tmp_path / "out"
    run_cli("testbed", "run", str(scen), "-i", "virtual", "--duration", "0.5", "--out",
            str(out), "--fault", "dlc:rate=0.05", "--fault", "duplicate:rate=0.05",
            "--seed", "3")
    rec = json.loads((out / FAULTS_FILE).read_text())
    assert rec["specs"] == ["burst:at=10,for=5", "dlc:rate=0.05", "duplicate:rate=0.05"]
    assert rec["counts"]["burst"] == 13 * 5 and rec["counts"]["dlc"] > 0
    assert rec["seed"] == 3
    assert sorted({e["sample"] for e in rec["events"] if e["kind"] == "burst"}) == list(
        range(10, 15))


@pytest.mark.parametrize("cmd", ["run", "hil"])
def test_bad_fault_spec_is_one_line_before_any_work(tmp_path, cmd):
    extra = ["-i", "virtual"] if cmd == "run" else ["--quiet"]
    proc = run_cli("testbed", cmd, str(PAPER), *extra, "--fault", "loss:rate=1.5",
                   check=False)
    one_line_error(proc, "fault 'loss:rate=1.5': rate=1.5: a rate must be in [0, 1]")


def test_bad_fault_in_a_scenario_names_the_file_and_element(tmp_path):
    scen = _with_faults(tmp_path, "loss:rate=0.01;brust:at=3")
    proc = run_cli("testbed", "run", str(scen), "-i", "virtual", check=False)
    one_line_error(proc, str(scen), '<text name="gradnav/faults">', "unknown kind 'brust'")


def test_a_3_bit_flip_the_crc_8_cannot_see_reaches_the_navigator():
    # found by a random search (an xfail, "one flipped frame not counted as corrupted"):
    # of 33 3-bit flips, sample 8's SYNC and its NM1_Z are both flipped (NM1_Z, whose
    # CRC needs the SYNC's freshness, is no_sync), and sample 44's NM0_Z flip (bits 26
    # 40 57) is one P01's CRC-8 cannot see: that sample is handed out with NM0 z wrong.
    inj, rx, got, ref = _run_mix(["bitflip:rate=0.046875,bits=3"], 74, "classic")
    wrong, missed = _check_mix(inj, rx, got, ref)
    assert [(e.sample, e.frame, e.detail) for e in missed] == [(44, "NM0_Z", "bits 26 40 57")]
    assert [s.index for s in wrong] == [44]
    diff = wrong[0].specific_force != ref[44]
    assert diff.sum() == 1 and diff[0, 2]
    assert rx.stats.rejected["no_sync"] >= 1

def test_crc8_misses_exactly_the_patterns_the_polynomial_divides():
    # the oracle's own oracle: a flip pattern of the data bytes passes iff the CRC's
    # polynomial x^8 + x^4 + x^3 + x^2 + 1 divides it, by long division here
    import itertools

    def divides(bits) -> bool:
        v = 0
        for b in bits:  # data byte j = b // 8 - 1 of 7, shifted in MSB first
            v ^= 1 << ((6 - (b // 8 - 1)) * 8 + b % 8)
        for i in range(55, -1, -1):
            if v >> (i + 8) & 1:
                v ^= 0x11D << i
        return v == 0

    for k, want in ((1, 0), (2, 0), (3, 141)):
        combos = list(itertools.combinations(range(8, 64), k))
        missed = [c for c in combos if crc8_misses("bits " + " ".join(map(str, c)))]
        assert len(missed) == want and missed == [c for c in combos if divides(c)]


def test_hil_receiver_is_flushed_and_counts_a_burst_past_the_end(tmp_path):
    """testbed hil's receiver was never flushed (38 frames pending, a sample fewer than
    gradnav estimate --log of its own traffic) and a burst past the end counted 0 lost:
    the counts are exact against the injector's faults.json."""
    from testbed.hil.loop import run_hil

    out = tmp_path / "hil"
    run = run_hil(PAPER, duration=6.0, directory=out, dut="none",
                  faults=["burst:at=5.5s,for=1s"])
    rec = json.loads((out / "run" / FAULTS_FILE).read_text())
    lost = sorted({e["sample"] for e in rec["events"] if e["kind"] == "burst"})
    n = len(run.truth["mat_je"])
    assert n == 601 and lost == list(range(550, 601))
    h = run.estimate["health"]
    assert h["pending"] == 0 and h["received"] == h["used"] + h["rejected_total"]
    assert h["received_samples"] == n - len(lost) and h["missing_samples"] == len(lost)
    assert h["received"] == 13 * (n - len(lost))
    # the same traffic read back from its log: the same samples
    js = tmp_path / "log.json"
    run_cli("gradnav", "estimate", "--log", str(out / "traffic.log"), "--nav",
            str(out / "run" / "nav.toml"), "--json", str(js))
    back = json.loads(js.read_text())["health"]
    assert back["received_samples"] == h["received_samples"] and back["pending"] == 0
