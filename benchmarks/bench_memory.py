"""Peak memory of ``gradnav estimate`` on a record, per sample, at two record lengths.

    .venv/bin/python benchmarks/bench_memory.py                  # 150 s and 600 s
    .venv/bin/python benchmarks/bench_memory.py --duration 3600  # 150 s and 1 h

For each length the §7 scenario is simulated (``testbed simulate``, into a temporary
directory, removed afterwards) and estimated (``gradnav estimate --readings DIR --truth
DIR --json``), each in its own process; its peak resident set size comes from the
kernel's accounting of that child (``os.wait4``). Printed: the wall time and peak RSS of
both, the estimate's bytes per sample all-in and above the baseline (a process that
only imports what ``gradnav estimate`` imports), and between the two lengths the
ratio of those per-sample figures and the increment per added sample: a constant
per-sample cost (ratio ~1, increment ~ the per-sample figure) means the batch report
is O(n) in memory. Figures only; nothing is asserted.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SCENARIO = Path(__file__).resolve().parent.parent / "models" / "paper1993.xml"
REFERENCE_S = 150.0
"""The shorter length when one ``--duration`` is given."""
BASELINE = ("import numpy, scipy.linalg, scipy.optimize, scipy.spatial.transform, "
            "gradnav.commands.estimate, gradnav.estimation.navigator, gradnav.estimation.smoother")


def _script(name: str) -> list[str]:
    """The console script ``name`` of this interpreter's environment, as a command."""
    exe = Path(sys.executable).parent / name
    return [str(exe)] if exe.exists() else [sys.executable, "-m", f"{name}.cli"]


def measure(cmd: list[str]) -> tuple[float, int]:
    """Run ``cmd``; its wall time (s) and peak RSS (bytes). Raises on a failure."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)  # this child's own rusage
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    proc.stderr.close()
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}): {err.strip()}")
    return wall, usage.ru_maxrss * 1024  # Linux: kilobytes


def run_length(duration: float, seed: int, tmp: Path) -> dict:
    """Simulate ``duration`` s and estimate it; the figures of both."""
    out = tmp / f"run{duration:g}"
    sim_wall, sim_rss = measure(_script("testbed") + [
        "simulate", str(SCENARIO), "--duration", f"{duration:g}", "--seed", str(seed),
        "--out", str(out), "--quiet"])
    est_wall, est_rss = measure(_script("gradnav") + [
        "estimate", "--readings", str(out), "--nav", str(out / "nav.toml"),
        "--truth", str(out), "--json", str(tmp / f"estimate{duration:g}.json")])

    with np.load(out / "readings.npz") as z:
        n = len(z["t"])
    return {"duration": duration, "n": n, "sim_wall": sim_wall, "sim_rss": sim_rss,
            "est_wall": est_wall, "est_rss": est_rss}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, nargs="+", default=[REFERENCE_S, 600.0],
                    metavar="S", help="record lengths, s (one: compared with 150 s)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    lengths = sorted(set(a.duration) | ({REFERENCE_S} if len(a.duration) == 1 else set()))
    _, base = measure([sys.executable, "-c", BASELINE])
    print(f"baseline (imports only): peak RSS {base / 1e6:.0f} MB")
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-memory-") as tmp:
        for d in lengths:
            r = run_length(d, a.seed, Path(tmp))
            r["per_sample"] = r["est_rss"] / r["n"]
            r["above"] = (r["est_rss"] - base) / r["n"]
            rows.append(r)
            print(f"{d:7.0f} s, {r['n']:7d} samples: simulate {r['sim_wall']:6.1f} s, "
                  f"{r['sim_rss'] / 1e6:6.0f} MB | estimate {r['est_wall']:6.1f} s, "
                  f"{r['est_rss'] / 1e6:6.0f} MB peak RSS = {r['per_sample']:6.0f} B/sample "
                  f"all-in, {r['above']:6.0f} B/sample above the baseline", flush=True)
    for lo, hi in zip(rows[:-1], rows[1:], strict=True):
        slope = (hi["est_rss"] - lo["est_rss"]) / (hi["n"] - lo["n"])
        print(f"{lo['duration']:g} s -> {hi['duration']:g} s: per-sample cost above the "
              f"baseline x{hi['above'] / lo['above']:.2f}; each added sample "
              f"{slope:.0f} B; estimate {hi['n'] / hi['est_wall'] * 0.01:.0f}x real time "
              f"at {hi['duration']:g} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
