"""The acceptance suite's run time on two workers, in-process bus (goal: <= 5 min).

Runs ``testbed verify models/acceptance.toml`` as a user would (a Dask LocalCluster of
two worker processes, cluster start-up included) and prints its wall time, the
simulated seconds it covered (their ratio, beside the 5-minute goal) and how many
requirements passed; a failed requirement is the navigator's verdict, not the bench's,
so it does not fail the benchmark.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from testbed.verify.runner import run_suite
from testbed.verify.suite import load_suite

SUITE = Path(__file__).resolve().parent.parent / "models" / "acceptance.toml"
GOAL_S = 300.0


def main() -> None:
    suite = load_suite(SUITE)
    simulated = sum((c.duration or 0.0) * len(c.seeds) for c in suite.cases)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = run_suite(suite, report=Path(tmp), workers=2)
        wall = time.perf_counter() - t0
    n = result.counts()
    slowest = max((r for c in result.cases for r in c.runs), key=lambda r: r.get("wall_s", 0))
    load = os.getloadavg()[0]
    print(f"acceptance suite: {len(suite.cases)} cases, {simulated:.0f} s simulated, "
          f"{wall:.0f} s on 2 workers ({simulated / wall:.1f}x real time; goal <= "
          f"{GOAL_S:.0f} s: {'met' if wall <= GOAL_S else 'NOT met'}); load {load:.1f}; "
          f"slowest run {slowest['case']} {slowest['wall_s']:.0f} s; requirements: "
          f"{n['pass']} passed, {n['fail']} failed, {n['inconclusive']} inconclusive")


if __name__ == "__main__":
    main()
