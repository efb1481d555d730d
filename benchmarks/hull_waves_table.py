"""hull_waves over seeds: refusals at its error budget, and the calibration it would need.

    .venv/bin/python benchmarks/hull_waves_table.py --seeds 10 [--jobs 1] [--json F]

For each seed k, ``models/hull_waves.xml`` as it is (120 s) with the default methods:
each refusal's cause, the unexcited combination the whole-record fit names and the
factor on the calibration budget it reports for 1" / 1' (``budget_scale_needed``).
Then the same seed with the world's biases, scale factors and misalignments scaled by
that factor and the navigator told the scaled budget (``[estimate] budget_scale``)
and the hidden anomaly's size (``anomaly_sigma`` = 3e-10 / sqrt 3, the sigma of the
world's uniform +-3e-10 entries): every method's errors at the last sample with its
1 sigma, and the largest |error| / sigma. Prints the README's table.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "models" / "hull_waves.xml"
ANOMALY_SIGMA = 3e-10 / np.sqrt(3.0)
"""1 sigma of the world's anomaly entries (uniform in +-anomaly_max = 3e-10 s^-2)."""
CALIBRATED = ("bias_max", "scale_factor_std", "misalignment_std_rad")
"""The world's calibration errors the budget factor scales."""


def _estimate(run, scale: float | None) -> tuple[dict, float | None]:
    """Errors and sigma per default method (or its refusal), and the budget factor.

    The paper's scheme apart from the whole-record fit and the smoothed fit, so that
    the whole-record fit's refusal (:class:`gradnav.estimation.sigma.UnexcitedError`) gives its
    factor (``budget_scale_needed``; None where it estimates).
    """
    # start-up: imported when the command runs, not when the parser is built
    from gradnav.estimation.methods import default_methods
    from gradnav.estimation.navconfig import from_dict
    from gradnav.estimation.navigator import Navigator
    from gradnav.exceptions import EstimationRefused

    cfg = from_dict(run.nav, SCENARIO.stem)
    if scale is not None:
        cfg = cfg.replace(anomaly_sigma=ANOMALY_SIGMA, budget_scale=scale)
    out: dict = {}
    factor = None
    methods = default_methods()
    for group in ([m for m in methods if m == "paper"], [m for m in methods if m != "paper"]):
        nav = Navigator(cfg, group)
        nav.push_many(run.t, run.specific_force)
        try:
            res = nav.result()
        except EstimationRefused as exc:  # every method of the group refused
            out.update({m: {"refused": str(exc)} for m in group})
            factor = getattr(exc, "budget_scale_needed", None) or factor
            continue
        out.update({m: {"refused": why} for m, why in res.refused.items()})
        d = res.to_dict(run.truth)
        for m, e in res.errors(run.truth).items():
            s = d["methods"][m]["sigma"]
            out[m] = {"vertical_arcsec": float(e["vertical_arcsec"]),
                      "azimuth_arcmin": float(abs(e["azimuth_arcmin"])),
                      "sigma_vertical_arcsec": float(s["vertical_arcsec"]),
                      "sigma_azimuth_arcmin": float(s["azimuth_arcmin"])}
    return out, factor


def one(seed: int) -> dict:
    """Seed ``seed``: as it is, then calibrated to the factor the navigator names."""
    # start-up: imported when the command runs, not when the parser is built
    from testbed.world.simulation import simulate

    as_is, factor = _estimate(simulate(SCENARIO, seed=seed), None)
    scale = 1.0 if factor is None else float(factor)
    ov = {k: 1e-6 * scale for k in CALIBRATED}
    scaled, _ = _estimate(simulate(SCENARIO, seed=seed, overrides=ov), scale)
    return {"seed": seed, "as_is": as_is, "budget_scale": scale, "calibrated": scaled}


def table(rows: list[dict]) -> str:
    """The README's markdown table: median and worst error, sigma beside each."""
    lines = ["| world | method | vertical (σ) median / worst | azimuth (σ) median / worst "
             "| max \\|err\\|/σ |", "|---|---|---|---|---|"]
    for world in ("as_is", "calibrated"):
        runs = [r[world] for r in rows]
        methods = sorted({m for r in runs for m in r})
        for m in methods:
            ok = [r[m] for r in runs if m in r and "refused" not in r[m]]
            n_ref = sum(1 for r in runs if "refused" in r.get(m, {}))
            if not ok:
                lines.append(f"| {world} | {m} | refused on {n_ref} of {len(runs)} | | |")
                continue
            cells = []
            ratio = 0.0
            for key, unit in (("vertical_arcsec", "″"), ("azimuth_arcmin", "′")):
                e = np.array([o[key] for o in ok])
                s = np.array([o["sigma_" + key] for o in ok])
                med, worst = int(np.argsort(e)[len(e) // 2]), int(np.argmax(e))
                cells.append(f"{e[med]:.3g}{unit} ({s[med]:.3g}) / {e[worst]:.3g}{unit} "
                             f"({s[worst]:.3g})")
                ratio = max(ratio, float(np.max(e / s)))
            extra = f" ({n_ref} refused)" if n_ref else ""
            lines.append(f"| {world} | {m}{extra} | {cells[0]} | {cells[1]} | {ratio:.2f} |")
    return "\n".join(lines)


def main() -> None:
    """Run the seeds, print the table and the factors; optionally write the JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    seeds = range(args.seeds)
    if args.jobs > 1:
        with mp.get_context("spawn").Pool(args.jobs) as pool:
            rows = pool.map(one, seeds)
    else:
        rows = [one(s) for s in seeds]
    print(table(rows))
    k = np.array([r["budget_scale"] for r in rows])
    print(f"budget factor named (budget_scale_needed): median {np.median(k):.2g}, "
          f"range {k.min():.2g} .. {k.max():.2g}")
    for r in rows:
        for m, e in r["as_is"].items():
            print(r["seed"], m, e.get("refused", "estimated")[:200])
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
