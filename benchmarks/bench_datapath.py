"""Frames per second through the data path, against python-can's raw virtual bus.

    python benchmarks/bench_datapath.py [--samples N] [--rounds R]

Pipeline: encode (DBC + E2E CRC) -> virtual bus send -> drain thread -> decode + checks
-> complete samples. Baseline: the same frames, pre-encoded, sent and received on a
virtual bus with no codec. Both run R times, alternately, in this process, and the best
time of each counts (as timeit does: the machine's other load only ever slows a run
down). Every registered frame profile is measured. Real time needs 100 samples/s x 13
frames = 1300 frames/s (classic) or 500 frames/s (FD). Prints figures; not a test.
"""

from __future__ import annotations

import argparse
import threading
import time
import uuid

import can
import numpy as np

from gradnav.bus.busreader import BusReader
from gradnav.bus.bustiming import bus_load
from gradnav.bus.profiles import PROFILES, FrameProfile, get_profile
from gradnav.bus.receiver import Receiver
from gradnav.samples import Sample
from testbed.bus.streaming import stream

REALTIME_HZ = 100.0


def pipeline(x: np.ndarray, profile: FrameProfile) -> tuple[float, int]:
    chan = f"bench-{uuid.uuid4().hex[:8]}"
    tx, rxbus = can.Bus(interface="virtual", channel=chan), can.Bus(interface="virtual",
                                                                    channel=chan)
    rx = Receiver(profile)
    n = 0
    try:
        with BusReader(rxbus, rx, poll=0.01) as reader:
            t0 = time.perf_counter()
            sender = threading.Thread(target=stream, args=(list(enumerate(x)), tx),
                                      kwargs={"profile": profile, "sample_step": 0.01})
            sender.start()
            for ev in reader.events(duration=120.0, idle=0.5):
                if isinstance(ev, Sample):
                    n += 1
                    if n == len(x):
                        break
            dt = time.perf_counter() - t0
            sender.join()
    finally:
        tx.shutdown()
        rxbus.shutdown()
    assert n == len(x), f"only {n} of {len(x)} samples arrived"
    return dt, rx.stats.received


def raw_virtual(frames: list[can.Message]) -> float:
    chan = f"raw-{uuid.uuid4().hex[:8]}"
    tx, rxbus = can.Bus(interface="virtual", channel=chan), can.Bus(interface="virtual",
                                                                    channel=chan)
    got = 0

    def drain() -> None:
        nonlocal got
        while got < len(frames) and rxbus.recv(1.0) is not None:
            got += 1

    try:
        t0 = time.perf_counter()
        th = threading.Thread(target=drain)
        th.start()
        for m in frames:
            tx.send(m)
        th.join()
        dt = time.perf_counter() - t0
    finally:
        tx.shutdown()
        rxbus.shutdown()
    assert got == len(frames)
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=3000)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    n = args.samples
    x = np.random.default_rng(0).normal(size=(n, 4, 3)) * 9.81
    print(f"{n} samples; real time = {REALTIME_HZ:.0f} samples/s")
    for name in PROFILES.names():
        profile = get_profile(name)
        label = f"{name} ({'CAN FD' if profile.fd else 'classic CAN'})"
        per = profile.frames_per_sample
        frames = [m for k in range(n) for m in profile.encode_sample(k, x[k])]
        t0 = time.perf_counter()
        for k in range(n):
            profile.encode_sample(k, x[k])
        t_enc = time.perf_counter() - t0
        t0 = time.perf_counter()
        for m in frames:
            profile.decode(m)
        t_dec = time.perf_counter() - t0
        t_feed = float("inf")  # Receiver.feed alone: the hot path, no bus, no thread
        for _ in range(args.rounds):
            rx = Receiver(profile)
            t0 = time.perf_counter()
            for m in frames:
                rx.feed(m)
            t_feed = min(t_feed, time.perf_counter() - t0)
            assert rx.stats.samples == n, rx.stats.samples
        t_pipe = t_raw = float("inf")
        for _ in range(args.rounds):
            dt, nframes = pipeline(x, profile)
            t_pipe = min(t_pipe, dt)
            t_raw = min(t_raw, raw_virtual(frames))
        need = REALTIME_HZ * per
        pipe_fps, raw_fps = nframes / t_pipe, len(frames) / t_raw
        print(f"{label}: {per} frames/sample, real time needs {need:.0f} frames/s, bus load "
              f"{100 * bus_load(REALTIME_HZ, profile):.1f} % (worst-case stuffing)")
        print(f"  encode only        {len(frames) / t_enc:10.0f} frames/s")
        print(f"  decode only        {len(frames) / t_dec:10.0f} frames/s")
        print(f"  receiver only      {len(frames) / t_feed:10.0f} frames/s "
              f"(Receiver.feed, best of {args.rounds})")
        print(f"  full pipeline      {pipe_fps:10.0f} frames/s "
              f"({pipe_fps / per:.0f} samples/s, {pipe_fps / need:.0f}x real time)")
        print(f"  raw virtual bus    {raw_fps:10.0f} frames/s (pre-encoded, no codec)")
        print(f"  pipeline / raw     {pipe_fps / raw_fps:10.2f} (best of {args.rounds} each)")


if __name__ == "__main__":
    main()
