"""How fast the online navigator runs and how much memory it holds, against the record.

    .venv/bin/python benchmarks/bench_online.py [--duration 150] [--long 3600] [--seed 0]

The §7 record (``--duration`` s) fed in pieces of 1 s (``push_many``) and sample by
sample (``push``, as the CAN receiver feeds it), then ``finish()``: x real time. Then a
long record (``--long`` s, the same scenario simulated that long) fed in 1 s pieces,
timed, and again under tracemalloc: the navigator's peak traced memory after 10 %% of
the record and after all of it (constant memory: the two agree), and the process's
ru_maxrss.
"""

from __future__ import annotations

import argparse
import resource
import time
import tracemalloc
from pathlib import Path

from gradnav.navconfig import from_dict
from gradnav.online import OnlineNavigator

SCENARIO = Path(__file__).resolve().parent.parent / "models" / "paper1993.xml"


def _feed(cfg, t, f, piece: int) -> tuple[float, OnlineNavigator]:
    nav = OnlineNavigator(cfg)
    t0 = time.perf_counter()
    if piece == 1:
        for k in range(len(t)):
            nav.push(t[k], f[k])
    else:
        for lo in range(0, len(t), piece):
            nav.push_many(t[lo:lo + piece], f[lo:lo + piece])
    nav.finish()
    return time.perf_counter() - t0, nav


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=150.0)
    ap.add_argument("--long", type=float, default=3600.0)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    from testbed.simulation import simulate

    run = simulate(SCENARIO, duration=a.duration, seed=a.seed)
    cfg = from_dict(run.nav, "run.nav")
    span = run.t[-1] - run.t[0]
    per_s = int(round(1.0 / cfg.sample_step_s))
    for label, piece in (("push_many (1 s pieces)", per_s), ("push (sample by sample)", 1)):
        el, nav = _feed(cfg, run.t, run.specific_force, piece)
        sol = nav.solution()
        print(f"{span:.0f} s record, {label}: {el:.2f} s, {span / el:.0f}x real time "
              f"(status {sol.status.name}, sigma {sol.sigma_vertical_arcsec:.3f}\" "
              f"{sol.sigma_azimuth_arcmin:.3f}')")
    t_sim = time.perf_counter()
    run = simulate(SCENARIO, duration=a.long, seed=a.seed)
    t_sim = time.perf_counter() - t_sim
    span = run.t[-1] - run.t[0]
    el, nav = _feed(cfg, run.t, run.specific_force, per_s)
    print(f"{span:.0f} s record (simulated in {t_sim:.0f} s): {el:.1f} s, "
          f"{span / el:.0f}x real time, {len(run.t)} samples")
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
