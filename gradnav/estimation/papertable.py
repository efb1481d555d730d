"""The paper's §7 results table as cases: how the world is set up, what the navigator does.

The cases are SPEC §4's rows (:data:`CASES`); :func:`evaluate` runs the navigator on one
simulated record of a case and gives each method's errors. ``benchmarks/paper_table.py``
and ``make paper-table`` simulate them as campaigns (:mod:`testbed.campaign`);
``gradnav paper-table`` re-reads saved runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from gradnav.estimation.navconfig import from_dict
from gradnav.estimation.navigator import Navigator
from gradnav.exceptions import EstimationRefused


@dataclass(frozen=True)
class Case:
    """One row of the table: how the world is set up and what the navigator does."""

    name: str
    paper: str
    overrides: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)
    uncompensated: bool = False


U_MAX = 3e-10


CASES = (
    Case("U=0", "dw0 ~1e-10, rho ~1e-8 m, vertical ~1\", azimuth units of ' "
         "(single epochs: units of deg)"),
    Case("U!=0", "dw0, rho, vertical ~10x worse; azimuth 2-3x",
         {"anomaly_max": U_MAX, "anomaly_known": "yes"}, {"invariants_use_anomaly": False}),
    Case("U!=0+2 unknowns", "back to the U=0 accuracy",
         {"anomaly_max": U_MAX, "anomaly_known": "yes"},
         {"invariants_use_anomaly": False, "extra_unknowns": True}),
    Case("U hidden+2 unknowns", "(not in the paper: no map; SPEC: degrees of azimuth)",
         {"anomaly_max": U_MAX, "anomaly_known": "no"}, {"extra_unknowns": True}),
    Case("biases", "similar to U=0",
         {"error_model": "biases", "arm_error_m": [0.0, 0.0, 0.0], "bias_max": 1e-6}),
    Case("rho 1e-6 uncompensated", "vertical: arcminutes; azimuth: degrees to tens of deg",
         {"arm_error_m": [1e-6] * 3, "omega0_error_range": [0.0, 0.0]}, uncompensated=True),
    Case("rate 1e-8 uncompensated", "vertical: arcminutes; azimuth: degrees to tens of deg",
         {"arm_error_m": [0.0] * 3, "omega0_error_range": [1e-8, 1e-8]}, uncompensated=True),
)


CASE_BY_NAME = {c.name: c for c in CASES}


def evaluate(case: Case, t, specific_force, truth: dict, nav: dict) -> dict:
    """Run the navigator on one record; errors per method (plain floats).

    Returns
    -------
    dict
        ``{method: {"dw0", "coef", "vertical_arcsec", "azimuth_arcmin", ...}}`` with
        ``dw0`` and ``coef`` the largest absolute errors (s^-1; m or m/s^2).
    """
    cfg = from_dict(nav, f"nav of case {case.name}")
    if case.config:
        cfg = cfg.replace(**case.config)
    fixed = None
    if case.uncompensated:
        # arcminutes of tilt error leave the fixed-point branch rule undecided (it needs
        # << 4'), so these rows get a user hint: the true start attitude turned by 5 deg
        fixed = np.zeros(Navigator(cfg).problem.n_unknowns)
        hint = Rotation.from_rotvec(np.radians([3.0, -4.0, 0.0])).as_matrix() @ truth["mat_je"][0]
        cfg = cfg.replace(hint_mat_je=hint)
    nav_obj = Navigator(cfg, fixed_theta=fixed)
    nav_obj.push_many(t, specific_force)
    try:
        res = nav_obj.result()
    except EstimationRefused as exc:  # every method refused: refused rows
        nan = {"dw0": np.nan, "coef": np.nan, "vertical_arcsec": np.nan,
               "azimuth_arcmin": np.nan, "single_azimuth_arcmin": np.nan,
               "condition_number": np.nan, "refused": str(exc)}
        return {name: dict(nan) for name in nav_obj.methods}
    out = {name: {"dw0": np.nan, "coef": np.nan, "vertical_arcsec": np.nan,
                  "azimuth_arcmin": np.nan, "single_azimuth_arcmin": np.nan,
                  "condition_number": np.nan, "refused": why}
           for name, why in res.refused.items()}
    for name, e in res.errors(truth).items():
        sig = res.methods[name].sigma or {}
        out[name] = {
            "dw0": float(np.abs(e["delta_omega0"]).max()),
            "coef": e["coefficient_max_error"],
            "vertical_arcsec": float(e["vertical_arcsec"]),
            "azimuth_arcmin": float(abs(e["azimuth_arcmin"])),
            "single_azimuth_arcmin": float(e.get("single_epoch_azimuth_rms_arcmin", np.nan)),
            "condition_number": float(res.methods[name].match.condition_number),
            # how honest the sigma is (testbed.campaign.summary.coverage)
            "sigma_vertical_arcsec": float(sig.get("vertical_arcsec", np.nan)),
            "sigma_azimuth_arcmin": float(sig.get("azimuth_arcmin", np.nan)),
            **{k: float(e[k]) for k in ("nees", "nees_vertical", "nees_azimuth") if k in e},
        }
    return out
