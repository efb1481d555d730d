"""How fast the online navigator runs and how much memory it holds, against the record.

    .venv/bin/python benchmarks/bench_online.py [--duration 150] [--long 3600] [--seed 0]

The §7 record (``--duration`` s) fed three ways, then ``finish()``: in pieces of 1 s
(``push_many``), sample by sample (``push``, as the CAN receiver feeds it), and sample
by sample with the answer asked for at 10 Hz (``solution()``, as ``gradnav navigate``
publishes it): x real time by the wall clock and by the process's CPU time (on a
shared host the CPU figure is the one that says what the navigator costs; the load
average is printed), and the answer's lag (newest sample minus the answer's) at 10 Hz.
Then a long record (``--long`` s, the same scenario simulated that long) in 1 s pieces
and sample by sample at 10 Hz, timed, and again in pieces under tracemalloc: the
navigator's peak traced memory after 10 %% of the record and after all of it
(constant memory: the two agree), and the process's ru_maxrss.
"""

from __future__ import annotations

import argparse
import os
import resource
import time
import tracemalloc
from pathlib import Path

from gradnav.estimation.navconfig import from_dict
from gradnav.live.online import OnlineNavigator

SCENARIO = Path(__file__).resolve().parent.parent / "models" / "paper1993.xml"
ANSWER_HZ = 10.0  # gradnav navigate's default publishing rate


def _feed(cfg, t, f, piece: int, answer_every: int = 0) -> tuple[float, float, list,
                                                                     OnlineNavigator]:
    """Wall and CPU seconds to feed and finish; the lags (samples) of the answers asked."""
    nav = OnlineNavigator(cfg)
    lags = []
    w0, c0 = time.perf_counter(), time.process_time()
    if piece == 1:
        for k in range(len(t)):
            nav.push(t[k], f[k])
            if answer_every and k % answer_every == answer_every - 1:
                lags.append(k - nav.solution().sample)
    else:
        for lo in range(0, len(t), piece):
            nav.push_many(t[lo:lo + piece], f[lo:lo + piece])
    nav.finish()
    return time.perf_counter() - w0, time.process_time() - c0, lags, nav


def _report(span: float, label: str, wall: float, cpu: float, lags: list,
            nav: OnlineNavigator) -> None:
    sol = nav.solution()
    lag = ""
    if lags:
        h = nav.cfg.sample_step_s
        after = lags[len(lags) // 10:]  # the start-up's answers lag by its buffer
        lag = (f", answer lag {sum(after) / len(after) * h:.2f} s mean, "
               f"{max(after) * h:.2f} s max")
    print(f"{span:.0f} s record, {label}: {wall:.2f} s, {span / wall:.0f}x real time "
          f"(CPU {cpu:.2f} s, {span / cpu:.0f}x){lag}; status {sol.status.name}, "
          f"sigma {sol.sigma_vertical_arcsec:.3f}\" {sol.sigma_azimuth_arcmin:.3f}'")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=150.0)
    ap.add_argument("--long", type=float, default=3600.0)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    # start-up: imported when the command runs, not when the parser is built
    from testbed.world.simulation import simulate

    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"load average {load} on {os.cpu_count()} CPUs")
    run = simulate(SCENARIO, duration=a.duration, seed=a.seed)
    cfg = from_dict(run.nav, "run.nav")
    span = run.t[-1] - run.t[0]
    per_s = int(round(1.0 / cfg.sample_step_s))
    every = int(round(per_s / ANSWER_HZ))
    ways = (("push_many (1 s pieces)", per_s, 0), ("push (sample by sample)", 1, 0),
            (f"push + solution() at {ANSWER_HZ:.0f} Hz", 1, every))
    for label, piece, ans in ways:
        _report(span, label, *_feed(cfg, run.t, run.specific_force, piece, ans))
    t_sim = time.perf_counter()
    run = simulate(SCENARIO, duration=a.long, seed=a.seed)
    t_sim = time.perf_counter() - t_sim
    span = run.t[-1] - run.t[0]
    print(f"{span:.0f} s record: {len(run.t)} samples, simulated in {t_sim:.0f} s")
    for label, piece, ans in (ways[0], ways[2]):
        _report(span, label, *_feed(cfg, run.t, run.specific_force, piece, ans))
    nav = OnlineNavigator(cfg)
    n, tenth = len(run.t), len(run.t) // 10
    tracemalloc.start()
    peak_tenth = None
    for lo in range(0, n, per_s):
        nav.push_many(run.t[lo:lo + per_s], run.specific_force[lo:lo + per_s])
        if peak_tenth is None and lo + per_s >= tenth:
            peak_tenth = tracemalloc.get_traced_memory()[1]
    nav.finish()
    cur, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(f"tracemalloc peak: {peak_tenth / 1e6:.2f} MB after {tenth} samples, "
          f"{peak / 1e6:.2f} MB after {n} (held at the end {cur / 1e6:.2f} MB); "
          f"process ru_maxrss {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3:.0f} MB "
          f"(the record itself is {run.specific_force.nbytes / 1e6:.0f} MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
