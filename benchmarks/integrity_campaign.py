"""The integrity campaign: every fault kind at two doses, many seeds, end to end on the bus.

    .venv/bin/python benchmarks/integrity_campaign.py [--seeds 20] [--duration 40]
        [--out reports/integrity] [--workers K] [--only KIND,...]

Each (fault, dose) is a ``testbed campaign`` of the §7 scenario with the built-in online
navigator on the bus (``--dut builtin --fault SPEC``), seeds 0..N-1; its store is
``OUT/<kind>-<dose>/`` (a second call resumes). Then one table over the stores, per
fault and dose: runs, HMI (answers with an attitude more than 5 sigma off, summed over
the runs: the column must be all zeros), the share of the streamed time per status (mean
over the runs), the recovery from the data's return to the first attitude and to 10'
(median and worst, where the fault has a window), the last answer's error in its
sigmas (worst over the runs) and the verdicts. Written to ``OUT/table.md`` (the
README's table) and printed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from testbed.campaign.grid import Campaign
from testbed.campaign.runner import run_campaign
from testbed.campaign.store import RUNS_DIR

SCENARIO = Path(__file__).resolve().parent.parent / "models" / "paper1993.xml"

#: Every kind of testbed/bus/faults.py, at the acceptance suite's realistic dose and at
#: a heavy one (the windows at 20 s: after the cold start's first attitude).
FAULTS = (
    ("loss", "loss:rate=0.001", "loss:rate=0.05"),
    ("burst", "burst:at=20s,for=1s", "burst:at=20s,for=4s"),
    ("sync_loss", "sync_loss:rate=0.001", "sync_loss:rate=0.05"),
    ("duplicate", "duplicate:rate=0.001", "duplicate:rate=0.05"),
    ("reorder", "reorder:rate=0.001", "reorder:rate=0.05"),
    ("delay", "delay:rate=0.001,by=1", "delay:rate=0.05,by=3"),
    ("stale", "stale:rate=0.001,lag=15", "stale:rate=0.01,lag=15"),
    ("bitflip", "bitflip:rate=0.001,bits=1", "bitflip:rate=0.01,bits=2"),
    ("dlc", "dlc:rate=0.0005", "dlc:rate=0.01"),
    ("jitter", "jitter:std=1ms", "jitter:std=5ms"),
    ("silent", "silent:nm=2,at=20s,for=2s", "silent:nm=2,at=20s,for=10s"),
    ("stuck", "stuck:nm=1,at=20s,for=2s", "stuck:nm=1,at=20s,for=10s"),
    ("saturate", "saturate:nm=3,axis=z,at=20s,for=0.5s", "saturate:nm=3,axis=z,at=20s,for=3s"),
    ("bias", "bias:nm=1,axis=x,at=20s,value=1e-10", "bias:nm=1,at=20s,for=1,value=1e-7"),
)


def _rows(store: Path) -> pd.DataFrame:
    files = sorted((store / RUNS_DIR).glob("p*-s*.parquet"))
    return pd.concat([pd.read_parquet(f) for f in files], ignore_index=True) if files \
        else pd.DataFrame()


def _fmt(values: pd.Series) -> str:
    """Median / worst of a recovery time, s ("-" without a window, "never" if one failed)."""
    v = values.dropna().to_numpy(dtype=float)
    if not len(v):
        return "-"
    worst = np.max(v)
    return f"{np.median(v):.1f} / " + ("never" if np.isinf(worst) else f"{worst:.1f}")


def table(out: Path, faults=FAULTS) -> str:
    """The markdown table over the stores under ``out`` (module docstring)."""
    statuses = ("initialising", "aligning", "navigating", "degraded", "fault", "silent")
    head = ("| fault | dose | runs | HMI | " + " | ".join(statuses) +
            " | recovery: attitude (s) | to 10' (s) | last error/σ | verdicts |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for kind, *specs in faults:
        for dose, spec in zip(("realistic", "heavy"), specs, strict=True):
            df = _rows(out / f"{kind}-{dose}")
            if df.empty:
                continue
            ok = df[df["status"] == "ok"]
            share = [f"{ok.get(f'live.share.{s}', pd.Series([0.0])).fillna(0).mean():.1%}"
                     for s in statuses]
            z = np.fmax(ok["live.last.vertical_arcsec"].abs() /
                        ok["live.last.sigma_vertical_arcsec"],
                        ok["live.last.azimuth_arcmin"].abs() /
                        ok["live.last.sigma_azimuth_arcmin"])
            verdicts = ", ".join(f"{k} {v}" for k, v in
                                 ok["live.verdict"].value_counts().items())
            failed = len(df) - len(ok)
            lines.append(
                f"| {kind} | `{spec}` | {len(ok)}{f' (+{failed} failed)' if failed else ''} | "
                f"{int(ok['live.hmi'].sum())} | " + " | ".join(share) + " | "
                f"{_fmt(ok['live.recovery.first_attitude_s'])} | "
                f"{_fmt(ok['live.recovery.to_10_arcmin_s'])} | {z.max():.2f} | {verdicts} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--out", type=Path, default=Path("reports/integrity"))
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--only", default="", help="fault kinds, comma-separated (default: all)")
    a = ap.parse_args(argv)
    only = {k for k in a.only.split(",") if k}
    faults = [f for f in FAULTS if not only or f[0] in only]
    for kind, *specs in faults:
        for dose, spec in zip(("realistic", "heavy"), specs, strict=True):
            camp = Campaign(SCENARIO, a.seeds, a.duration, dut="builtin", faults=(spec,))
            counts = run_campaign(camp, a.out / f"{kind}-{dose}", workers=a.workers)
            print(f"{kind} {dose} ({spec}): {counts['done']} runs now, "
                  f"{counts['skipped']} stored before, {counts['failed']} failed", flush=True)
    text = table(a.out, faults)
    (a.out / "table.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
