"""hull_waves: the unexcited calibration combinations are named, sigma covers the errors,
and at the calibration the navigator says it needs the smoothed fit navigates."""

import numpy as np
import pytest

from gradnav.attitude import ARCMIN, ARCSEC
from gradnav.estimation.navconfig import NavConfig
from gradnav.estimation.sigma import (
    LINEAR_LIMIT,
    UnexcitedError,
    attitude_budget,
    data_information,
    posterior_cov,
)
from gradnav.model.errormodels import Calibration

SEED, DURATION = 0, 30.0
ANOMALY_SIGMA = 3e-10 / np.sqrt(3.0)  # the world's uniform +-3e-10 entries
CALIBRATED = ("bias_max", "scale_factor_std", "misalignment_std_rad")


def test_posterior_keeps_the_budget_of_what_the_data_do_not_see():
    # Two coefficients seen only through their sum, 1e10 times better than their
    # budget: their difference keeps its prior variance exactly. Oracle: (I_data + P)^-1
    # in closed form, the eigenvalues of [[a+1, a], [a, a+1]] being 2a + 1 and 1.
    a = 1e20
    info = np.array([[a, a], [a, a]])
    cov = posterior_cov(info, np.ones(2))
    u, v = np.array([1.0, 1.0]) / np.sqrt(2), np.array([1.0, -1.0]) / np.sqrt(2)
    assert v @ cov @ v == pytest.approx(1.0, rel=1e-9)
    assert u @ cov @ u == pytest.approx(1.0 / (2 * a + 1), rel=1e-6)
    # the old diagonal-scaled pseudo-inverse dropped it: the variance came out ~0
    d = np.sqrt(np.diag(info + np.eye(2)))
    old = np.linalg.pinv((info + np.eye(2)) / np.outer(d, d), rcond=1e-15) / np.outer(d, d)
    assert v @ old @ v < 0.5


def test_data_information_is_zero_on_the_jacobians_null_space():
    # Columns 1 and 2 of the Jacobian equal: their difference changes no residual.
    rng = np.random.default_rng(0)
    jac = rng.normal(size=(500, 3, 4)) * np.array([1e8, 1.0, 1.0, 1e-3])
    jac[..., 2] = jac[..., 1]
    g = rng.normal(size=(500, 3, 6))
    info = data_information(jac, g, np.eye(6), 1e-3 * np.eye(3))
    null = np.array([0.0, 1.0, -1.0, 0.0]) / np.sqrt(2)
    assert abs(null @ info @ null) <= 1e-12 * info[1, 1]
    # and the rest is seen: the information is positive on the complement
    ev = np.linalg.eigvalsh(info / np.sqrt(np.outer(np.diag(info), np.diag(info))))
    assert np.sum(ev > 1e-9) == 3 and ev.min() > -1e-12


def test_attitude_budget_scales_with_the_budget():
    # Coefficient 2 turns the azimuth by 1 rad per unit, coefficient 1 the vertical by
    # 1e-6 rad; budgets 1 and 1e-3 (precisions 1 and 1e6): the sigma is 1 rad of
    # azimuth, 1e-9 rad of vertical, and the budget must shrink to 1' / 1 rad.
    sens = np.array([[1e-6, 0.0], [0.0, 0.0], [0.0, 1.0]])
    b = attitude_budget(np.array([1e6, 1.0]), sens)
    assert b["azimuth_arcmin"] == pytest.approx(1.0 / ARCMIN, rel=1e-12)
    assert b["vertical_arcsec"] == pytest.approx(1e-9 / ARCSEC, rel=1e-12)
    assert b["budget_scale_needed"] == pytest.approx(ARCMIN, rel=1e-12)


def _cfg(run, anomaly: bool):
    from gradnav.estimation.navconfig import from_dict

    cfg = from_dict(run.nav, "hull_waves").replace(
        estimation_s=DURATION - 10.0, segments_s=(7.68, DURATION - 10.0))
    return cfg.replace(anomaly_sigma=ANOMALY_SIGMA) if anomaly else cfg


def _navigate(run, cfg, methods):
    from gradnav.estimation.navigator import Navigator

    nav = Navigator(cfg, methods)
    nav.push_many(run.t, run.specific_force)
    return nav.result()


@pytest.fixture(scope="module")
def refusal():
    """hull_waves as it is: the whole-record fit's refusal (the smoothed fit's start)."""
    from gradnav.estimation.navigator import AllRefused
    from testbed.world.simulation import simulate

    run = simulate("models/hull_waves.xml", seed=SEED, duration=DURATION)
    with pytest.raises(AllRefused) as info:  # every method refused: the lead is its cause
        _navigate(run, _cfg(run, False), ["whole_record", "smoothed"])
    assert info.value.lead == "whole_record"
    exc = info.value.causes["whole_record"]
    assert isinstance(exc, UnexcitedError)
    return run, exc


@pytest.mark.slow
def test_hull_waves_refuses_naming_the_unexcited_combinations(refusal):
    run, exc = refusal
    labels = Calibration(np.ones(3)).labels
    assert exc.combinations and "does not excite" in str(exc) and "\n" not in str(exc)
    for w in exc.combinations:  # each names the model's coefficients
        names = w["combination"].split()[1::2]
        assert names and set(names) <= set(labels), w
        assert w["data_sigma"] > 0.5  # worse than half its budget: poorly observed
    # the budget turns the attitude beyond first order: k well below 1" / LINEAR_LIMIT
    assert 0.0 < exc.budget_scale_needed < ARCSEC / LINEAR_LIMIT
    # the paper's scheme, which solves its segments without the budget, names them too
    from gradnav.estimation.navigator import AllRefused

    with pytest.raises(AllRefused, match="does not excite") as info:
        _navigate(run, _cfg(run, False), ["paper"])
    assert isinstance(info.value.causes["paper"], UnexcitedError)


@pytest.mark.slow
def test_hull_waves_navigates_at_the_calibration_it_names(refusal):
    from testbed.world.simulation import simulate

    _, exc = refusal
    k = exc.budget_scale_needed
    run = simulate("models/hull_waves.xml", seed=SEED, duration=DURATION,
                   overrides={key: 1e-6 * k for key in CALIBRATED})
    # the user's way: the refusal names the factor, nav.toml is told it
    cfg = _cfg(run, True).replace(budget_scale=k)
    assert NavConfig.from_toml(cfg.to_toml()).build_error_model().tolerance[0] == pytest.approx(
        k * Calibration.BUDGET["beta"], rel=1e-12)
    res = _navigate(run, cfg, ["paper", "whole_record", "smoothed"])
    assert set(res.methods) == {"whole_record", "smoothed"}
    assert "does not excite" in res.refused["paper"]
    sig = res.to_dict(run.truth)["methods"]
    for name, e in res.errors(run.truth).items():  # honest: within 3 sigma
        s = sig[name]["sigma"]
        assert e["vertical_arcsec"] <= 3 * s["vertical_arcsec"], (name, e, s)
        assert abs(e["azimuth_arcmin"]) <= 3 * s["azimuth_arcmin"], (name, e, s)
    # the smoothed fit navigates: to the hidden anomaly's share in the vertical
    # (~U / (lambda_3 - lambda_2) = 13") and to a few arcminutes in azimuth (30 s)
    e, s = res.errors(run.truth)["smoothed"], sig["smoothed"]["sigma"]
    assert e["vertical_arcsec"] < 30.0 and abs(e["azimuth_arcmin"]) < 10.0, e
    assert s["vertical_arcsec"] < 30.0 and s["azimuth_arcmin"] < 10.0, s
