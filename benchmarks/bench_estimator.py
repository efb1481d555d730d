"""How many times faster than real time the estimator runs on the 150 s §7 scenario.

    .venv/bin/python benchmarks/bench_estimator.py [--duration 150] [--seed 0]

offline: one ``push_many`` of the whole record, then ``result()``;
online: ``push`` sample by sample (as the CAN receiver feeds it), then ``result()``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from gradnav.estimation.navconfig import from_dict
from gradnav.estimation.navigator import Navigator

SCENARIO = Path(__file__).resolve().parent.parent / "models" / "paper1993.xml"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=150.0)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    # start-up: imported when the command runs, not when the parser is built
    from testbed.world.simulation import simulate

    run = simulate(SCENARIO, duration=a.duration, seed=a.seed)
    cfg = from_dict(run.nav, "run.nav")
    span = run.t[-1] - run.t[0]
    for mode in ("offline", "online"):
        nav = Navigator(cfg)
        t0 = time.perf_counter()
        if mode == "offline":
            nav.push_many(run.t, run.specific_force)
        else:
            for t, f in zip(run.t, run.specific_force, strict=True):
                nav.push(t, f)
        t1 = time.perf_counter()
        nav.result()
        t2 = time.perf_counter()
        print(f"{mode:8s} {span:.0f} s of data: push {t1 - t0:.2f} s + result {t2 - t1:.2f} s "
              f"= {span / (t2 - t0):.0f}x real time (push alone {span / (t1 - t0):.0f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
