"""Calibrating the newtonmeters (issue 19): the calibrated error model, the fit, the command.

Oracles: the world's own sensor model (testbed.world.sensor_models) applied to ideal
readings, against which the calibration model's coefficients must correct exactly; the
chi-square distribution of a Gaussian fit's NEES (63 degrees of freedom) over seeds; a
hull_waves record flown with its instrument calibrated on models/calibration_tumble.xml.
"""

import numpy as np
import pytest
from _support import ROOT, one_line_error, run_cli
from scipy.stats import chi2

from gradnav.exceptions import ConfigError
from gradnav.model.calibfile import CalibrationFile
from gradnav.model.errormodels import Calibrated, error_model
from gradnav.model.tensor import differences
from testbed.world.sensor_models import SensorErrors

ARMS_TRUE = np.array([1.0, 0.999, 1.002])
ARMS_TOLD = np.array([1.0005, 0.9992, 1.001])
TUMBLE = ROOT / "models" / "calibration_tumble.xml"


def _world(n=50, seed=0):
    """Ideal readings of four newtonmeters on a random motion, and the sensor errors."""
    rng = np.random.default_rng(seed)
    f0 = rng.normal(0.0, 3.0, (n, 3)) + np.array([0.0, 0.0, 9.8])
    k = rng.normal(0.0, 1e-3, (n, 3, 3))  # Omega^2 + Omega_dot - T, any (n, 3, 3)
    ideal = np.concatenate([f0[:, None], f0[:, None] + np.einsum(
        "nij,kj->nki", k, np.diag(ARMS_TRUE))], axis=1)
    errs = SensorErrors.draw(seed + 1, bias_max=1e-6, scale_factor_std=1e-6,
                             misalignment_std=1e-6)
    meas, _ = errs.apply(ideal, seed)
    truth = {"rho": ARMS_TRUE, "bias": errs.bias, "scale": errs.scale,
             "misalignment": errs.misalignment}
    return ideal, meas, truth


def test_the_calibration_models_truth_corrects_the_sensor_model_exactly():
    """N* - sum Q_j(a) c_j with the true c is (f_i - f_0) / rho_i: exact, not first order."""
    ideal, meas, truth = _world()
    model = error_model("calibration", ARMS_TOLD)
    c = model.truth(truth)
    n_c = differences(meas) / ARMS_TOLD - np.einsum("nmij,m->nij", model.q_from_readings(meas), c)
    n_true = differences(ideal) / ARMS_TRUE
    # rounding of 1e-3 s^-2 entries after subtracting 9.8 m/s^2 readings: ~1e-15 m/s^2
    np.testing.assert_allclose(n_c, n_true, rtol=0, atol=1e-14)


def _calibrated(seed=0):
    model = error_model("calibration", ARMS_TOLD)
    rng = np.random.default_rng(seed)
    mean = rng.normal(0.0, 1.0, model.n_params) * model.tolerance
    a = rng.normal(size=(model.n_params, model.n_params))
    cov = (a @ a.T / model.n_params + np.eye(model.n_params)) * np.outer(model.tolerance,
                                                                          model.tolerance)
    return model, Calibrated(model, mean, cov), cov


def test_a_calibrated_model_corrects_by_its_mean_and_keeps_the_raw_readings_q():
    _, meas, _ = _world(seed=3)
    base, cal, cov = _calibrated()
    corr = cal.correct(meas)
    # corrected differences: N* less the base model's correction at the mean, exactly
    expect = differences(meas) / ARMS_TOLD - np.einsum(
        "nmij,m->nij", base.q_from_readings(meas), cal.mean)
    np.testing.assert_allclose(differences(corr) / ARMS_TOLD, expect, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(corr[:, 0], meas[:, 0])  # newtonmeter 0 untouched
    # raw() inverts correct() (the navigators hold corrected readings): to a few ulp of
    # readings of ~11 m/s^2 (1.8e-15)
    np.testing.assert_allclose(cal.raw(corr), meas, rtol=0, atol=1e-14)
    # the z coordinates: Q at the corrected readings times z is the base's Q(raw) L z
    z = np.random.default_rng(4).normal(size=base.n_params)
    lhs = np.einsum("nmij,m->nij", cal.q_from_readings(corr), z)
    rhs = np.einsum("nmij,m->nij", base.q_from_readings(meas), cal.c(z) - cal.mean)
    # (sums of terms up to ~1e-2 s^-2: H_diag's 2e-3 times differences of ~3 m/s^2)
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-16)
    # its truth is the base's in z, and its factor the calibration's covariance
    np.testing.assert_allclose(cal.chol @ cal.chol.T, cov, rtol=1e-10, atol=0)
    c_true = base.truth(_world(seed=3)[2])
    np.testing.assert_allclose(cal.c(cal.truth(_world(seed=3)[2])), c_true, rtol=1e-9,
                               atol=1e-20)


def test_a_wide_calibration_keeps_its_tight_combinations():
    """The covariance spans ~13 decades (arm lengths 1e-3, bias differences 1e-10): its
    factor must keep a combination known to 1e-12 of the largest sigma."""
    base = error_model("calibration", ARMS_TOLD)
    sd = np.where(np.arange(63) < 36, 1e-9, 1e-3)
    # c_0 and c_9 known together to 1e-15 (a bias and the scale factor acting on g)
    corr = np.eye(63)
    rho = 1.0 - 0.5e-12
    corr[0, 9] = corr[9, 0] = -rho
    cov = corr * np.outer(sd, sd)
    cal = Calibrated(base, np.zeros(63), cov)
    v = np.zeros(63)
    v[0] = v[9] = 1.0
    got = np.sqrt(v @ cal.chol @ cal.chol.T @ v)
    assert got == pytest.approx(np.sqrt(v @ cov @ v), rel=1e-3)


def test_a_calibration_file_round_trips_and_bad_ones_are_named(tmp_path):
    base, cal, _ = _calibrated()
    f = CalibrationFile("calibration", ARMS_TOLD, base.labels, cal.mean,
                        cal.chol @ cal.chol.T, {"positions": 24})
    p = tmp_path / "cal.toml"
    p.write_text(f.to_toml())
    g = CalibrationFile.load(p)
    np.testing.assert_array_equal(g.mean, f.mean)
    np.testing.assert_array_equal(g.covariance, f.covariance)
    assert g.info == {"positions": 24}
    bad = tmp_path / "bad.toml"
    bad.write_text(f.to_toml().replace("[calibration]", "[calib]"))
    with pytest.raises(ConfigError, match=r"bad.toml: \[calibration\]: missing"):
        CalibrationFile.load(bad)
    with pytest.raises(ConfigError, match="no such calibration file"):
        CalibrationFile.load(tmp_path / "none.toml")


@pytest.fixture(scope="module")
def tumble_runs(tmp_path_factory):
    """Two short tumble runs (5 s at each of the 24 positions) of hull_waves' instrument."""
    out = tmp_path_factory.mktemp("tumble")
    hull = out / "hull"
    run_cli("testbed", "simulate", "models/hull_waves.xml", "--seed", "5", "--duration", "1",
            "--out", str(hull))
    short = out / "tumble_short.xml"  # the same table, 5 s at each position: 240 s
    short.write_text(TUMBLE.read_text().replace('name="gradnav/dwell_s" data="20"',
                                                'name="gradnav/dwell_s" data="5"'))
    runs = []
    for seed in (1, 2):
        d = out / f"cal{seed}"
        run_cli("testbed", "simulate", str(short), "--seed", str(seed), "--instrument",
                str(hull / "instrument.toml"), "--duration", "240", "--out", str(d))
        runs.append(d)
    return hull, runs


@pytest.mark.slow
def test_gradnav_calibrate_fits_within_its_covariance(tumble_runs):
    """Over 2 seeds, 126 coefficient errors: their NEES within chi-square's 99 % region
    (the site's anomaly, 10 E, estimated with them: at rest it is not told from a scale
    of the arms, so it is the coefficients' marginal that is checked)."""
    from gradnav.record import read_truth

    _, runs = tumble_runs
    nees = 0.0
    for d in runs:
        proc = run_cli("gradnav", "calibrate", "--readings", str(d), "--nav",
                       str(d / "nav.toml"), "--reference", str(d / "truth.npz"), "--out",
                       str(d / "cal.toml"))
        assert "24 positions at rest" in proc.stdout
        cal = CalibrationFile.load(d / "cal.toml")
        truth = read_truth(d / "truth.npz")
        dc = cal.mean - error_model("calibration", cal.arms_m).truth(truth)
        nees += float(dc @ np.linalg.solve(cal.covariance, dc))
    dof = 2 * 63
    assert chi2.ppf(0.005, dof) < nees < chi2.ppf(0.995, dof), nees / dof


@pytest.mark.slow
def test_bad_calibration_input_is_one_line(tumble_runs, tmp_path):
    hull, runs = tumble_runs
    d = runs[0]
    proc = run_cli("gradnav", "calibrate", "--readings", str(d), "--nav", str(d / "nav.toml"),
                   "--reference", str(hull / "truth.npz"), "--out", str(tmp_path / "c.toml"),
                   check=False)
    one_line_error(proc, "mat_je", "fewer than the record's")
    nav = tmp_path / "nav.toml"
    nav.write_text((hull / "nav.toml").read_text().replace(
        'error_model = "calibration"', 'error_model = "calibration"\ncalibration = "x.toml"'))
    proc = run_cli("gradnav", "estimate", "--readings", str(hull), "--nav", str(nav),
                   check=False)
    one_line_error(proc, "[estimate] calibration", "no such calibration file")


@pytest.mark.slow
def test_hull_waves_calibrated_on_the_tumble_navigates_within_three_sigma(tmp_path):
    """hull_waves seed 5, 60 s, the world not scaled: its instrument calibrated on the
    tumble (600 s, the site's anomaly unknown), nav.toml as written plus the calibration
    (its budget_scale dropped: the calibration is the prior) and a compass's branch hint
    3 degrees off (a floating hull's a_0 fits no fixed point: the branch rule refuses)."""
    from scipy.spatial.transform import Rotation

    from gradnav.estimation.calibrate import calibrate
    from gradnav.estimation.navconfig import from_dict
    from gradnav.estimation.navigator import Navigator
    from testbed.world.instrument import Instrument
    from testbed.world.simulation import simulate

    run = simulate(ROOT / "models" / "hull_waves.xml", 60.0, 5)
    inst = tmp_path / "instrument.toml"
    Instrument.from_dict(run.meta["instrument"]).save(inst, "hull_waves seed 5")
    tumble = simulate(TUMBLE, 600.0, 1, overrides={"instrument": str(inst)})
    fit = calibrate(tumble.nav_config(), tumble.t, tumble.specific_force,
                    tumble.truth["mat_je"])
    path = tmp_path / "cal.toml"
    path.write_text(fit.file.to_toml())
    nav = dict(run.nav)
    est = {k: v for k, v in nav["estimate"].items() if k != "budget_scale"}
    est["calibration"] = str(path)
    est["hint_mat_je"] = (Rotation.from_euler("z", 3.0, degrees=True).as_matrix()
                          @ run.truth["mat_je"][0]).tolist()
    cfg = from_dict({**nav, "estimate": est}, str(tmp_path / "nav.toml"))
    navigator = Navigator(cfg, ["whole_record", "smoothed"])
    navigator.push_many(run.t, run.specific_force)
    res = navigator.result()
    errs = res.errors(run.truth)
    for name, m in res.methods.items():
        e, s = errs[name], m.sigma
        assert e["vertical_arcsec"] < 3 * s["vertical_arcsec"], (name, e, s)
        assert abs(e["azimuth_arcmin"]) < 3 * s["azimuth_arcmin"], (name, e, s)
    # the smoothed fit's vertical is the hidden anomaly's (~13"); its azimuth ~1'
    assert res.methods["smoothed"].sigma["azimuth_arcmin"] < 1.5, res.methods["smoothed"].sigma


@pytest.mark.slow
def test_gradnav_calibrate_from_a_can_log_is_the_readings_fit(tmp_path):
    """The table's frames on a bus (testbed run's log) give the readings' fit exactly:
    the bus carries the readings bit for bit."""
    short = tmp_path / "tumble_short.xml"
    short.write_text(TUMBLE.read_text().replace('name="gradnav/dwell_s" data="20"',
                                                'name="gradnav/dwell_s" data="5"'))
    run = tmp_path / "run"
    run_cli("testbed", "run", str(short), "-i", "virtual", "-c", "caltest", "--pace", "max",
            "--duration", "240", "--log", str(tmp_path / "t.log"), "--out", str(run))
    common = ("--nav", str(run / "nav.toml"), "--reference", str(run / "truth.npz"))
    run_cli("gradnav", "calibrate", "--log", str(tmp_path / "t.log"), *common, "--out",
            str(tmp_path / "log.toml"))
    run_cli("gradnav", "calibrate", "--readings", str(run), *common, "--out",
            str(tmp_path / "readings.toml"))
    a = CalibrationFile.load(tmp_path / "log.toml")
    b = CalibrationFile.load(tmp_path / "readings.toml")
    np.testing.assert_array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(a.covariance, b.covariance)
