"""Sample loss on the §7 scenario: clean, 1 % and 5 % frame loss, a 30-sample burst.

Frame loss is simulated at the sample level: a sample travels in 13 frames (SYNC and
12 readings), and is lost when any of them is, so a frame-loss rate q loses a sample
with probability ``1 - (1 - q)^13`` (1 %: 12.2 %, 5 %: 48.7 %), independently per
sample (so the gaps come in runs of geometric length). The navigator is fed the
present samples and a Gap for every run of lost ones, as :func:`feed_events` does.

``python tests/gap_faults.py [seeds]`` writes FAULT_TABLE.md; tests/test_gaps.py checks
the acceptance on fewer seeds.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from gradnav.estimation.navconfig import from_dict
from gradnav.estimation.navigator import Navigator

FRAMES_PER_SAMPLE = 13
BURST = 30
BURST_AT = 6000  # sample index (60 s)


def lost_mask(n: int, frame_loss: float, seed: int) -> np.ndarray:
    """Lost samples (n,) bool for i.i.d. frame loss ``frame_loss`` (sample 0 kept)."""
    rng = np.random.default_rng([seed, int(round(frame_loss * 1e6))])
    lost = rng.random((n, FRAMES_PER_SAMPLE)) < frame_loss
    out = lost.any(axis=1)
    out[0] = False  # the prior omega0 is at sample 0
    return out


def feed(cfg, t, f, lost, methods=None) -> Navigator:
    """A navigator fed the present samples, and a gap for each run of lost ones."""
    nav = Navigator(cfg, methods)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], lost.view(np.int8), [0]])))
    pos = 0
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        nav.push_many(t[pos:a], f[pos:a])
        nav.push_gap(int(b - a))
        pos = int(b)
    nav.push_many(t[pos:], f[pos:])
    return nav


def cases(n: int, seed: int) -> dict[str, np.ndarray]:
    """The faults, as lost-sample masks; ``shortened`` cuts the clean record by BURST."""
    burst = np.zeros(n, dtype=bool)
    burst[BURST_AT:BURST_AT + BURST] = True
    return {"clean": np.zeros(n, dtype=bool), "1% frames": lost_mask(n, 0.01, seed),
            "5% frames": lost_mask(n, 0.05, seed), "30-sample burst": burst,
            "shortened by 30": np.r_[np.zeros(n - BURST, bool), np.ones(BURST, bool)]}


def measure(seeds, duration: float | None = None) -> dict:
    """Per case and method: lists of (vertical arcsec, |azimuth| arcmin) or a refusal."""
    from testbed.world.simulation import simulate

    out: dict = {}
    for seed in seeds:
        run = simulate(Path(__file__).resolve().parents[1] / "models" / "paper1993.xml",
                       duration=duration, seed=seed)
        cfg = from_dict(run.nav, "run.nav")
        for case, lost in cases(len(run.t), seed).items():
            res = feed(cfg, run.t, run.specific_force, lost).result()
            row = out.setdefault(case, {"lost": [], "refused": {}, "primary": [],
                                        "max_gap": [], "bridge_error": []})
            row["lost"].append(res.health["lost_samples"])
            row["max_gap"].append(res.health["bridged"]["max_samples"])
            row["bridge_error"].append(res.health["bridged"]["max_added_error_s^-1"])
            row["primary"].append(res.primary)
            for name, why in res.refused.items():
                row["refused"].setdefault(name, []).append(f"seed {seed}: {why}")
            for name, e in res.errors(run.truth).items():
                row.setdefault(name, []).append((e["vertical_arcsec"],
                                                 abs(e["azimuth_arcmin"])))
    return out


def table(res: dict, n_seeds: int) -> str:
    """FAULT_TABLE.md."""
    methods = ["smoothed", "whole_record", "paper"]
    lines = [
        "# Sample loss on the §7 scenario (models/paper1993.xml, 150 s)",
        "",
        f"Seeds 0-{n_seeds - 1}; median / worst over the seeds; vertical arcsec, |azimuth| "
        "arcmin at the record's end. Made by `python tests/gap_faults.py`; frame loss is "
        "simulated per sample (a sample is lost when any of its 13 frames is).",
        "",
        "What the navigator does in every case: each run of lost samples is a gap, bridged "
        "by a least-squares polynomial (gradnav/model/quadrature.py), its added error estimated "
        "and fed to the smoothed fit's rate walk; the matching equations and epochs at "
        "missing samples are absent; every method uses the samples after a gap.",
        "",
        "| fault | lost samples (median) | longest gap | max bridge error s^-1 | "
        + " | ".join(f"{m} vert | {m} az" for m in methods) + " | refused |",
        "|" + "---|" * (4 + 2 * len(methods) + 1),
    ]
    for case, row in res.items():
        cells = [case, f"{np.median(row['lost']):.0f}", f"{max(row['max_gap'])}",
                 f"{max(row['bridge_error']):.2g}"]
        for m in methods:
            v = np.array(row.get(m, [(np.nan, np.nan)]))
            cells += [f"{np.median(v[:, 0]):.3f} / {np.max(v[:, 0]):.3f}",
                      f"{np.median(v[:, 1]):.3f} / {np.max(v[:, 1]):.3f}"]
        ref = "; ".join(f"{k}: {len(v)}x ({v[0]})" for k, v in row["refused"].items())
        cells.append(ref or "none")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    t0 = time.time()
    res = measure(range(n))
    text = table(res, n) + f"\n({time.time() - t0:.0f} s to measure)\n"
    (Path(__file__).resolve().parents[1] / "FAULT_TABLE.md").write_text(text)
    print(text)
