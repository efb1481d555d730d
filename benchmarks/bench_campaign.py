"""Campaign throughput on a LocalCluster with 1 and 2 worker processes (goal: >= 1.8x).

Both campaigns run the same 8 runs (models/paper1993.xml, 20 s each, end to end through
the in-process bus) into fresh stores; the figure is runs per minute, cluster start-up
included, and the ratio of the two measured in this run.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from testbed.campaign.grid import Campaign
from testbed.campaign.runner import run_campaign

SCENARIO = Path(__file__).resolve().parent.parent / "models" / "paper1993.xml"
RUNS, DURATION = 8, 20.0


def rate(workers: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        counts = run_campaign(Campaign(SCENARIO, RUNS, DURATION), Path(tmp), workers=workers)
        dt = time.perf_counter() - t0
    assert counts["done"] == RUNS and counts["failed"] == 0, counts
    return RUNS / dt * 60


def main() -> None:
    one = rate(1)
    two = rate(2)
    print(f"campaign, {RUNS} runs of {DURATION:g} s: 1 worker {one:.1f} runs/min, "
          f"2 workers {two:.1f} runs/min: {two / one:.2f}x (goal >= 1.8x on two cores)")


if __name__ == "__main__":
    main()
