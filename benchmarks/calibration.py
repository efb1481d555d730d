"""Calibrate hull_waves' instrument on the tumble table, then fly it: length against accuracy.

    .venv/bin/python benchmarks/calibration.py [--seeds 4] [--dwell 5,20,45]
        [--hull-seed 5] [--hull-duration 60] [--surveyed] [--json FILE]

One hull_waves record (``--hull-seed``, ``--hull-duration`` s; its instrument drawn from
that seed, written as an instrument file) is navigated with ``nav.toml`` as
``testbed simulate`` wrote it plus ``[estimate] calibration`` (the budget_scale it wrote
dropped: the calibration is the prior) and a compass's branch hint (3 degrees off: the
floating hull's a_0 does not fit a fixed point, so the branch rule cannot decide). The
calibration comes from models/calibration_tumble.xml flown with that instrument
(``--instrument``), seeds 1..``--seeds``, each of the given dwell times (24 positions,
(dwell + 5 s) each), through ``gradnav calibrate``'s fit
(:func:`gradnav.estimation.calibrate.calibrate`), the site's anomaly unknown as the
scenario has it (the calibration estimates it, and cannot tell it from the arm lengths:
the motion at sea does); ``--surveyed``: known (nav.toml's U, held).

Prints per calibration: its length, the coefficients' NEES against the truth (63
degrees of freedom), their median sigma per block, and the smoothed fit's (and the
whole-record fit's) end error against its sigma on the hull.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from gradnav.estimation.calibrate import calibrate
from gradnav.estimation.navconfig import from_dict
from gradnav.estimation.navigator import Navigator
from gradnav.model.errormodels import error_model
from testbed.world.instrument import Instrument
from testbed.world.simulation import simulate

MODELS = Path(__file__).resolve().parent.parent / "models"


def _hull(seed: int, duration: float, folder: Path):
    """The hull record and its instrument file."""
    run = simulate(MODELS / "hull_waves.xml", duration, seed)
    inst = folder / "hull-instrument.toml"
    Instrument.from_dict(run.meta["instrument"]).save(inst, "hull_waves' newtonmeters")
    return run, inst


def _calibration(inst: Path, seed: int, dwell: float, surveyed: bool):
    """The tumble run with ``inst`` and its fit."""
    over = {"instrument": str(inst), "dwell_s": dwell,
            "anomaly_known": "yes" if surveyed else "no"}
    cal_run = simulate(MODELS / "calibration_tumble.xml", 24 * (dwell + 5.0), seed,
                       overrides=over)
    cfg = cal_run.nav_config()
    res = calibrate(cfg, cal_run.t, cal_run.specific_force, cal_run.truth["mat_je"])
    true_c = error_model(cfg.error_model, cfg.arms_m).truth(cal_run.truth)
    d = res.file.mean - true_c
    nees = float(d @ np.linalg.solve(res.file.covariance, d))
    sd = np.sqrt(np.diag(res.file.covariance))
    return res.file, float(cal_run.t[-1]), nees, sd


def _fly(run, cal_file: Path, hint_deg: float = 3.0) -> dict:
    nav = dict(run.nav)
    est = dict(nav["estimate"])
    est.pop("budget_scale", None)
    est["calibration"] = str(cal_file)
    hint = Rotation.from_euler("z", hint_deg, degrees=True).as_matrix() @ run.truth["mat_je"][0]
    est["hint_mat_je"] = hint.tolist()
    nav["estimate"] = est
    cfg = from_dict(nav, str(cal_file.parent / "nav.toml"))
    n = Navigator(cfg, ["whole_record", "smoothed"])
    n.push_many(run.t, run.specific_force)
    res = n.result()
    out = {}
    errs = res.errors(run.truth)
    for name, m in res.methods.items():
        e, s = errs[name], m.sigma
        out[name] = {"vertical_arcsec": e["vertical_arcsec"],
                     "azimuth_arcmin": abs(e["azimuth_arcmin"]),
                     "sigma_vertical_arcsec": s["vertical_arcsec"],
                     "sigma_azimuth_arcmin": s["azimuth_arcmin"], "nees": e["nees"]}
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the table; 0."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--dwell", default="5,20,45", help="dwell times, s (comma-separated)")
    ap.add_argument("--hull-seed", type=int, default=5)
    ap.add_argument("--hull-duration", type=float, default=60.0)
    ap.add_argument("--surveyed", action="store_true")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="calibration-") as tmp:
        folder = Path(tmp)
        run, inst = _hull(args.hull_seed, args.hull_duration, folder)
        for dwell in [float(x) for x in args.dwell.split(",")]:
            for seed in range(1, args.seeds + 1):
                file, length, nees, sd = _calibration(inst, seed, dwell, args.surveyed)
                path = folder / f"cal-{dwell:g}-{seed}.toml"
                path.write_text(file.to_toml())
                try:
                    flown = _fly(run, path)
                except Exception as exc:  # noqa: BLE001 - a refusal is a result here
                    flown = {"refused": f"{type(exc).__name__}: {exc}"}
                row = {"dwell_s": dwell, "length_s": length, "seed": seed,
                       "nees_per_dof": nees / len(sd), "sd_beta": float(np.median(sd[:9])),
                       "sd_G": float(np.median(sd[9:36])), "sd_H": float(np.median(sd[36:])),
                       **flown}
                rows.append(row)
                sm = flown.get("smoothed")
                what = (f"smoothed {sm['vertical_arcsec']:.3g}\" "
                        f"({sm['sigma_vertical_arcsec']:.3g}) {sm['azimuth_arcmin']:.3g}' "
                        f"({sm['sigma_azimuth_arcmin']:.3g})"
                        if sm else flown.get("refused", "")[:160])
                print(f"{length:6.0f} s seed {seed}: NEES/63 {row['nees_per_dof']:.2f}, sigma "
                      f"beta {row['sd_beta']:.2g} G {row['sd_G']:.2g} H {row['sd_H']:.2g}; "
                      f"{what}", flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
