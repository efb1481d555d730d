"""Fault injection: a data path that misbehaves as hardware does, seeded and recorded.

A :class:`FaultInjector` sits in :func:`testbed.bus.streaming.stream` (the only module that
sends on a bus): *sensor-level* kinds change a sample's readings before they are
encoded, *frame-level* kinds change the stream of frames between the codec and the bus.
Every injected fault is recorded (:attr:`FaultInjector.events`: kind, sample index,
frame name, detail) and written beside the run as ``faults.json``, so a test compares
what was injected with what the receiver counted, kind by kind.

SPEC grammar
------------
``KIND[:KEY=VALUE[,KEY=VALUE...]]``; several specs are joined by ``;`` (a scenario's
``<text name="gradnav/faults" data="loss:rate=0.01;burst:at=60s,for=30"/>``) or given
as repeated ``--fault SPEC`` (``testbed run``, ``testbed hil``). A TIME (``at``) or a
DURATION (``for``, ``lag``, ``by``) is a number of samples (``30``) or a time with a
unit (``60s``, ``250ms``: rounded to samples of h); ``at`` counts from the first sample
sent. ``rate`` is a probability per frame (frame kinds) in [0, 1]; ``nm`` is a
newtonmeter 0..3, ``axis`` one of ``x``, ``y``, ``z`` or ``all`` (default).

============  ======  ====================================  =====================================
kind          level   keys (default)                        what happens / how it is detected
============  ======  ====================================  =====================================
``loss``      frame   ``rate``                              each frame dropped with that
                                                            probability: its sample incomplete
``burst``     frame   ``at``, ``for`` (1)                   every frame of ``for`` samples from
                                                            ``at`` dropped: one gap
``sync_loss`` frame   ``rate``; or ``at``, ``for``          SYNC frames dropped: the readings
                                                            are ``no_sync``, the sample lost
``duplicate`` frame   ``rate``                              frame sent twice in a row:
                                                            ``duplicate``
``reorder``   frame   ``rate`` (per sample)                 a sample's frames sent after the
                                                            next sample's: ``out_of_order``,
                                                            both samples used
``delay``     frame   ``rate``, ``by`` (1)                  frame held ``by`` sample periods:
                                                            used within the receiver's window,
                                                            else its sample lost and it ``stale``
``stale``     frame   ``rate``, ``lag`` (15)                a reading frame re-sent ``lag``
                                                            samples later, right after that
                                                            sample's SYNC: ``stale`` (CRC
                                                            freshness, :mod:`gradnav.bus.e2e`)
``bitflip``   frame   ``rate``, ``bits`` (1)                ``bits`` random data bits inverted:
                                                            ``bad_crc`` (``bad_counter`` if the
                                                            counter became 15), sample lost
``dlc``       frame   ``rate``                              data cut to a random shorter length:
                                                            ``wrong_length``, sample lost
``jitter``    frame   ``std`` (s, e.g. ``1ms``)             timestamps + N(0, std^2): time
                                                            comes from the SYNC index, not the
                                                            stamp; only rates and silences move
``silent``    sensor  ``nm``, ``at``, ``for`` (1)           newtonmeter ``nm`` sends no frame:
                                                            its samples lost (per-newtonmeter
                                                            ``missing_samples``)
``stuck``     sensor  ``nm``, ``axis``, ``at``, ``for``     reading frozen at its value at
                                                            ``at``: no flag on the bus
``saturate``  sensor  ``nm``, ``axis``, ``at``, ``for``,    reading clamped to +-``limit`` m/s^2
                      ``limit`` (full scale)                (default: pinned at full scale) and
                                                            flagged: ``saturated_readings``
``bias``      sensor  ``nm``, ``axis``, ``at``, ``value``   a bias step of ``value`` m/s^2 from
                      (m/s^2), ``for`` (to the end)         ``at``: no flag on the bus
============  ======  ====================================  =====================================

Order within a sample period: the sensor kinds; then frames dropped (``silent``,
``loss``, ``burst``, ``sync_loss``), copies made (``duplicate``, ``stale``), frames
corrupted (``bitflip``, ``dlc``: at most one corruption per frame, never a copy), the
timing changed (``reorder``, ``delay``, ``jitter``). A fault is recorded only where it
changed what went on the bus (a frame already dropped is not also flipped).

Seeding: each spec draws from its own generator, keyed by (seed, kind, its number
among the specs of that kind), like :mod:`testbed.world.sensor_models`'s streams (keys from
100 on): the same seed and specs give the same faults.
"""

from __future__ import annotations

import argparse
import math
import re
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

import can
import numpy as np

from gradnav.bus.profiles import DEFAULT, FrameProfile, get_profile
from gradnav.exceptions import InputError
from gradnav.record import write_json

__all__ = [
    "FAULTS_FILE",
    "add_fault_argument",
    "injector_for",
    "KINDS",
    "FaultEvent",
    "FaultInjector",
    "FaultSpec",
    "parse_fault",
    "parse_faults",
]

#: The record's name beside the run files.
FAULTS_FILE = "faults.json"

#: First key of the faults' generator streams (the sensor models use 1..6).
_STREAM_BASE = 100

# kind: (level, {key: (value type, default)}); a default of None is required.
# Types: "rate" in [0, 1], "time" samples or a time, "count" a positive integer,
# "nm" 0..3, "axis" x/y/z/all, "float" any finite number, "seconds" a time in s.
_REQ = None
KINDS: dict[str, tuple[str, dict[str, tuple[str, Any]]]] = {
    "loss": ("frame", {"rate": ("rate", _REQ)}),
    "burst": ("frame", {"at": ("time", _REQ), "for": ("time", 1)}),
    "sync_loss": ("frame", {"rate": ("rate", 0.0), "at": ("time", -1), "for": ("time", 1)}),
    "duplicate": ("frame", {"rate": ("rate", _REQ)}),
    "reorder": ("frame", {"rate": ("rate", _REQ)}),
    "delay": ("frame", {"rate": ("rate", _REQ), "by": ("time", 1)}),
    "stale": ("frame", {"rate": ("rate", _REQ), "lag": ("time", 15)}),
    "bitflip": ("frame", {"rate": ("rate", _REQ), "bits": ("count", 1)}),
    "dlc": ("frame", {"rate": ("rate", _REQ)}),
    "jitter": ("frame", {"std": ("seconds", _REQ)}),
    "silent": ("sensor", {"nm": ("nm", _REQ), "at": ("time", _REQ), "for": ("time", 1)}),
    "stuck": ("sensor", {"nm": ("nm", _REQ), "axis": ("axis", "all"), "at": ("time", _REQ),
                         "for": ("time", 1)}),
    "saturate": ("sensor", {"nm": ("nm", _REQ), "axis": ("axis", "all"),
                            "at": ("time", _REQ), "for": ("time", 1),
                            "limit": ("float", math.inf)}),
    "bias": ("sensor", {"nm": ("nm", _REQ), "axis": ("axis", "all"), "at": ("time", _REQ),
                        "for": ("time", -1), "value": ("float", _REQ)}),
}
_AXES = {"x": (0,), "y": (1,), "z": (2,), "all": (0, 1, 2)}
_TIME = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(s|ms)?\s*$")


@dataclass(frozen=True)
class FaultSpec:
    """One parsed ``--fault`` spec.

    Attributes
    ----------
    kind : str
        A key of :data:`KINDS`.
    params : dict
        Every key of the kind, defaults filled in. Times and durations are kept as
        given (``("samples", n)`` or ``("s", seconds)``) until the sample step is
        known (:meth:`samples`).
    text : str
        The spec as written.
    """

    kind: str
    params: dict[str, Any]
    text: str

    @property
    def level(self) -> str:
        """``frame`` or ``sensor``."""
        return KINDS[self.kind][0]

    def samples(self, key: str, h: float) -> int:
        """A time or duration parameter in samples of step ``h`` (s)."""
        value = self.params[key]
        if isinstance(value, int):  # a default
            return value
        unit, v = value
        return int(v) if unit == "samples" else round(v / h)


def _value(spec: str, key: str, kind: str, text: str) -> Any:
    def bad(why: str) -> InputError:
        return InputError(f"fault {spec!r}: {key}={text}: {why}")

    if kind in ("time", "seconds"):
        m = _TIME.match(text)
        if m is None:
            raise bad("expected a sample count (30) or a time (60s, 250ms)")
        v, unit = float(m.group(1)), m.group(2)
        if unit is None and kind == "time":
            if v != int(v):
                raise bad("a sample count must be a whole number (or give a unit: s, ms)")
            return ("samples", int(v))
        if unit is None:
            raise bad("give a unit: s or ms")
        return ("s", v / 1000 if unit == "ms" else v) if kind == "time" else \
            (v / 1000 if unit == "ms" else v)
    if kind == "axis":
        if text not in _AXES:
            raise bad("expected x, y, z or all")
        return text
    try:
        v = float(text)
    except ValueError:
        raise bad("not a number") from None
    if not math.isfinite(v):
        raise bad("must be finite")
    if kind == "rate":
        if not 0.0 <= v <= 1.0:
            raise bad("a rate must be in [0, 1]")
        return v
    if kind in ("count", "nm"):
        if v != int(v):
            raise bad("must be a whole number")
        if kind == "nm" and not 0 <= v <= 3:
            raise bad("a newtonmeter is 0..3")
        if kind == "count" and v < 1:
            raise bad("must be at least 1")
        return int(v)
    return v


def parse_fault(text: str) -> FaultSpec:
    """Parse one ``KIND[:KEY=VALUE,...]`` spec (module docstring).

    Raises
    ------
    InputError
        One line naming the spec, the key and what is wrong (unknown kinds and keys
        list the accepted ones).
    """
    spec = text.strip()
    kind, _, rest = spec.partition(":")
    kind = kind.strip()
    if kind not in KINDS:
        raise InputError(f"fault {spec!r}: unknown kind {kind!r}: kinds are "
                         f"{', '.join(KINDS)}")
    level, keys = KINDS[kind]
    params: dict[str, Any] = {}
    for item in filter(None, (p.strip() for p in rest.split(","))):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq:
            raise InputError(f"fault {spec!r}: {item!r}: expected KEY=VALUE")
        if key not in keys:
            raise InputError(f"fault {spec!r}: unknown key {key!r}: {kind} takes "
                             f"{', '.join(keys)}")
        if key in params:
            raise InputError(f"fault {spec!r}: {key} given twice")
        params[key] = _value(spec, key, keys[key][0], value.strip())
    given = set(params)
    for key, (_, default) in keys.items():
        if key not in params:
            if default is _REQ:
                raise InputError(f"fault {spec!r}: {key}= is required "
                                 f"({kind} takes {', '.join(keys)})")
            params[key] = default
    if kind == "sync_loss" and not given & {"rate", "at"}:
        raise InputError(f"fault {spec!r}: give rate= or at= (and for=)")
    for key in ("for", "lag", "by"):
        if key in params and isinstance(params[key], tuple) and params[key][1] <= 0:
            raise InputError(f"fault {spec!r}: {key}= must be positive")
    return FaultSpec(kind, params, spec)


def parse_faults(text: str | Sequence[str]) -> list[FaultSpec]:
    """Parse ``;``-joined specs (a scenario's ``gradnav/faults``) or a list of them."""
    parts = text.split(";") if isinstance(text, str) else [
        p for t in text for p in t.split(";")]
    return [parse_fault(p) for p in parts if p.strip()]


@dataclass(frozen=True, slots=True)
class FaultEvent:
    """One injected fault.

    Attributes
    ----------
    kind : str
    sample : int
        Index k of the sample it hit.
    frame : str
        DBC name of the frame (frame kinds, ``silent``), or ``NM<k>.<axis>`` (sensor
        kinds that change a reading).
    detail : str
        What was done (the bit, the new length, the sample it was sent in, ...).
    """

    kind: str
    sample: int
    frame: str
    detail: str = ""


@dataclass
class _Live:
    """A spec bound to a sample step and its own generator."""

    spec: FaultSpec
    rng: np.random.Generator
    start: int = 0  # first sample (absolute), for interval kinds
    stop: int = 0  # one past the last
    held: dict[int, float] = field(default_factory=dict)  # stuck values by slot

    def active(self, k: int) -> bool:
        return self.start <= k < self.stop


class FaultInjector:
    """Apply fault specs to a stream of samples; record every fault.

    Parameters
    ----------
    specs : sequence of FaultSpec or str
        Parsed specs, or spec texts (:func:`parse_faults`).
    seed : int
        Seed of the faults' generators.
    sample_step : float
        h, s: turns times in the specs into samples.
    profile : FrameProfile or str
        The frame profile streamed (frame names, the SYNC's ID).

    Notes
    -----
    :func:`testbed.bus.streaming.stream` calls :meth:`readings` and :meth:`frames` per
    sample, in index order, and :meth:`drain` at the end (held frames). Times ``at``
    count from the first sample seen.
    """

    def __init__(self, specs: Sequence[FaultSpec | str], *, seed: int = 0,
                 sample_step: float, profile: FrameProfile | str = DEFAULT) -> None:
        self.specs = [parse_fault(s) if isinstance(s, str) else s for s in specs]
        self.seed, self.h = int(seed), float(sample_step)
        self.profile = get_profile(profile)
        codec = self.profile.codec
        self._name = {(lay.extended, lay.frame_id): lay.name for lay in codec.layouts.values()}
        sync = self.profile.frames.sync
        self._sync_id = (sync.extended, sync.frame_id)
        # newtonmeter of each reading frame, by ID
        self._nm = {(lay.extended, lay.frame_id): lay.newtonmeter
                    for lay in self.profile.frames.readings}
        shortest = min(self.profile.frames.layouts, key=lambda lay: lay.length)
        for s in self.specs:
            if s.kind == "bitflip" and s.params["bits"] > 8 * shortest.length:
                raise InputError(f"--fault {s.text}: bits={s.params['bits']} is more than "
                                 f"the {8 * shortest.length} data bits of {shortest.name} "
                                 f"({shortest.length} bytes, profile {self.profile.name})")
        self.events: list[FaultEvent] = []
        seen: Counter[str] = Counter()
        self._live: list[_Live] = []
        for s in self.specs:
            n = seen[s.kind]
            seen[s.kind] += 1
            key = list(KINDS).index(s.kind)
            self._live.append(_Live(s, np.random.default_rng([self.seed, _STREAM_BASE + key, n])))
        self._k0: int | None = None
        self._later: dict[int, list[can.Message]] = {}  # frames to send in sample k
        self._held_block: list[can.Message] | None = None  # a reordered sample
        self._last: int | None = None

    @property
    def empty(self) -> bool:
        """Whether there is no spec (the stream then takes its fast path)."""
        return not self.specs

    def counts(self) -> dict[str, int]:
        """Injected faults per kind."""
        return dict(sorted(Counter(e.kind for e in self.events).items()))

    def _of(self, kind: str) -> list[_Live]:
        return [lv for lv in self._live if lv.spec.kind == kind]

    def _start(self, k: int) -> None:
        self._k0 = k
        for lv in self._live:
            s = lv.spec
            if "at" in s.params:
                at = s.samples("at", self.h)
                length = s.samples("for", self.h) if "for" in s.params else 1
                lv.start = k + at if at >= 0 else -1
                lv.stop = (k + at + length) if length >= 0 else 2**62
                if at < 0:
                    lv.start = lv.stop = -1  # sync_loss by rate only

    def _log(self, kind: str, k: int, frame: str, detail: str = "") -> None:
        self.events.append(FaultEvent(kind, k, frame, detail))

    # -- sensor level ------------------------------------------------------------

    def readings(self, k: int, sf: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The readings of sample k after the sensor kinds, and saturated flags (or None).

        Parameters
        ----------
        k : int
            Sample index.
        sf : ndarray, shape (4, 3)
            Specific force, m/s^2.

        Returns
        -------
        sf : ndarray, shape (4, 3)
            A copy if changed.
        saturated : ndarray of bool, shape (4, 3), or None
        """
        if self._k0 is None:
            self._start(k)
        out, sat = sf, None
        for lv in self._live:
            s = lv.spec
            if s.level != "sensor" or s.kind == "silent" or not lv.active(k):
                continue
            if out is sf:
                out = np.array(sf, dtype=np.float64)
            nm = s.params["nm"]
            for a in _AXES[s.params["axis"]]:
                where = f"NM{nm}.{'xyz'[a]}"
                x = out[nm, a]
                if s.kind == "stuck":
                    v = lv.held.setdefault(nm * 3 + a, float(x))
                    out[nm, a] = v
                    self._log("stuck", k, where, f"held at {v!r}")
                elif s.kind == "bias":
                    out[nm, a] = x + s.params["value"]
                    self._log("bias", k, where, f"{s.params['value']:+g} m/s^2")
                elif s.kind == "saturate":
                    limit = s.params["limit"]
                    if abs(x) > limit or math.isinf(limit):
                        # inf: the codec clamps to full scale and flags it itself
                        out[nm, a] = math.copysign(limit, x)
                        if sat is None:
                            sat = np.zeros((4, 3), dtype=bool)
                        sat[nm, a] = True
                        self._log("saturate", k, where, f"{x!r} -> {out[nm, a]!r}")
        return out, sat

    # -- frame level -------------------------------------------------------------

    def frames(self, k: int, msgs: list[can.Message]) -> list[can.Message]:
        """The frames to send in sample k's period, from the codec's frames of sample k.

        Parameters
        ----------
        k : int
            Sample index (increasing between calls).
        msgs : list of can.Message
            The SYNC, then the readings of sample k, timestamps set.

        Returns
        -------
        list of can.Message
            Possibly fewer, more, altered, or frames of earlier samples.
        """
        if self._k0 is None:
            self._start(k)
        if self._last is not None:  # samples skipped by the caller: release what was due
            for j in range(self._last + 1, k):
                msgs = self._later.pop(j, []) + msgs if j in self._later else msgs
        self._last = k
        # the stages in a fixed order (each kind draws from its own generator, in turn)
        out = self._copies(k, self._drops(k, msgs))
        self._corrupt(k, out)
        frames = self._timing(k, [m for m, _ in out])
        for lv in self._of("jitter"):
            std = lv.spec.params["std"]
            for msg in frames:
                dt = float(lv.rng.normal(0.0, std))
                msg.timestamp += dt
                self._log("jitter", k, self._name[(msg.is_extended_id, msg.arbitration_id)],
                          f"{dt:+.3e} s")
        return frames

    def _drops(self, k: int, msgs: list[can.Message]) -> list[can.Message]:
        """Sample k's frames that survive ``silent``, ``loss``, ``burst`` and ``sync_loss``."""
        keep = []
        for msg in msgs:
            key = (msg.is_extended_id, msg.arbitration_id)
            nm = self._nm.get(key)
            dropped = False
            for lv in self._live:
                s = lv.spec
                kind = s.kind
                if kind == "silent" and nm == s.params["nm"] and lv.active(k):
                    dropped = True
                elif kind == "loss" and lv.rng.random() < s.params["rate"]:
                    dropped = True
                elif kind == "burst" and lv.active(k):
                    dropped = True
                elif kind == "sync_loss" and key == self._sync_id and (
                        lv.active(k) or (s.params["rate"] > 0
                                         and lv.rng.random() < s.params["rate"])):
                    dropped = True
                if dropped:
                    self._log(kind, k, self._name[key])
                    break
            if not dropped:
                keep.append(msg)
        return keep

    def _copies(self, k: int, keep: list[can.Message]) -> list[tuple[can.Message, bool]]:
        """``duplicate`` copies after each frame, ``stale`` copies for later samples.

        Returns (frame, whether it is an original) pairs.
        """
        out: list[tuple[can.Message, bool]] = []
        for msg in keep:
            out.append((msg, True))
            key = (msg.is_extended_id, msg.arbitration_id)
            for lv in self._of("duplicate"):
                if lv.rng.random() < lv.spec.params["rate"]:
                    out.append((_copy(msg), False))
                    self._log("duplicate", k, self._name[key])
            if key != self._sync_id:
                for lv in self._of("stale"):
                    if lv.rng.random() < lv.spec.params["rate"]:
                        lag = lv.spec.samples("lag", self.h)
                        self._later.setdefault(k + lag, []).append(_copy(msg))
                        self._log("stale", k, self._name[key], f"re-sent in sample {k + lag}")
        return out

    def _corrupt(self, k: int, out: list[tuple[can.Message, bool]]) -> None:
        """``bitflip`` and ``dlc``, in place: one corruption per original frame at most."""
        corrupt = [lv for lv in self._live if lv.spec.kind in ("bitflip", "dlc")]
        if not corrupt:
            return
        for i, (msg, orig) in enumerate(out):
            if not orig:
                continue
            for lv in corrupt:
                if lv.rng.random() >= lv.spec.params["rate"]:
                    continue
                key = (msg.is_extended_id, msg.arbitration_id)
                data = bytearray(msg.data)
                if lv.spec.kind == "bitflip":
                    bits = lv.rng.choice(8 * len(data), size=lv.spec.params["bits"],
                                         replace=False)
                    for b in sorted(int(b) for b in bits):
                        data[b // 8] ^= 1 << (b % 8)
                    detail = "bits " + " ".join(str(int(b)) for b in sorted(bits))
                else:
                    n = int(lv.rng.integers(0, len(data)))
                    detail = f"{len(data)} -> {n} bytes"
                    data = data[:n]
                out[i] = (_copy(msg, data), False)
                self._log(lv.spec.kind, k, self._name[key], detail)
                break

    def _timing(self, k: int, frames: list[can.Message]) -> list[can.Message]:
        """``delay`` (frames held), the frames due now after the SYNC, ``reorder``."""
        for lv in self._of("delay"):
            by = lv.spec.samples("by", self.h)
            still = []
            for msg in frames:
                if lv.rng.random() < lv.spec.params["rate"]:
                    self._later.setdefault(k + by, []).append(msg)
                    key = (msg.is_extended_id, msg.arbitration_id)
                    self._log("delay", k, self._name[key], f"sent in sample {k + by}")
                else:
                    still.append(msg)
            frames = still
        due = self._later.pop(k, None)
        if due:
            at = 1 if frames and (frames[0].is_extended_id, frames[0].arbitration_id) \
                == self._sync_id else 0
            frames[at:at] = due
        if self._held_block is not None:  # the sample held back goes after this one
            frames = frames + self._held_block
            self._held_block = None
        else:
            for lv in self._of("reorder"):
                if frames and lv.rng.random() < lv.spec.params["rate"]:
                    self._held_block, frames = frames, []
                    self._log("reorder", k, "*", f"sent after sample {k + 1}")
                    break
        return frames

    def drain(self) -> list[can.Message]:
        """Frames still held at the end of the stream (sent after the last sample)."""
        out = self._held_block or []
        self._held_block = None
        for j in sorted(self._later):
            out += self._later.pop(j)
        return out

    # -- record ------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record: seed, specs, counts per kind and every event."""
        return {
            "seed": self.seed,
            "sample_step": self.h,
            "profile": self.profile.name,
            "specs": [s.text for s in self.specs],
            "counts": self.counts(),
            "events": [{"kind": e.kind, "sample": e.sample, "frame": e.frame,
                        "detail": e.detail} for e in self.events],
        }

    def save(self, directory: str | PathLike[str]) -> Path:
        """Write :data:`FAULTS_FILE` into ``directory``; return its path."""
        return write_json(Path(directory) / FAULTS_FILE, self.to_dict(), indent=1)


def _copy(msg: can.Message, data: bytes | bytearray | None = None) -> can.Message:
    return can.Message(timestamp=msg.timestamp, arbitration_id=msg.arbitration_id,
                       is_extended_id=msg.is_extended_id, is_fd=msg.is_fd,
                       bitrate_switch=msg.bitrate_switch,
                       data=bytearray(msg.data if data is None else data),
                       channel=msg.channel, is_rx=False)


def add_fault_argument(parser: argparse.ArgumentParser) -> None:
    """``--fault SPEC`` (repeatable) on a testbed subcommand."""
    parser.add_argument("--fault", action="append", default=[], metavar="SPEC",
                        help="inject a fault, e.g. loss:rate=0.01 or burst:at=60s,for=30 "
                        f"(repeatable; kinds: {', '.join(KINDS)}; see testbed.bus.faults)")


def injector_for(scenario_faults: str, specs: Sequence[str], *, seed: int,
                 sample_step: float,
                 profile: FrameProfile | str = DEFAULT) -> FaultInjector | None:
    """The injector of a run: the scenario's ``gradnav/faults``, then ``--fault`` specs.

    Parameters
    ----------
    scenario_faults : str
        The scenario's specs (a simulation's ``meta["faults"]``), ``;``-joined.
    specs : sequence of str
        ``--fault`` specs.
    seed : int
        Seed of the faults' generators (the run's seed).
    sample_step : float
        h, s.
    profile : FrameProfile or str
        The frame profile streamed.

    Returns
    -------
    FaultInjector or None
        None when there is no fault (the stream's plain path).

    Raises
    ------
    InputError
        A bad spec (the scenario's are checked when it loads).
    """
    parsed = parse_faults(scenario_faults or "") + parse_faults(list(specs))
    if not parsed:
        return None
    return FaultInjector(parsed, seed=seed, sample_step=sample_step, profile=profile)
