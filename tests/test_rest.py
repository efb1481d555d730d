"""Levelling at rest (smoothed_rest): the noise model, what it reaches, its refusals."""

import numpy as np
import pytest
from _support import ROOT

from gradnav.estimation import rest
from gradnav.estimation.methods import METHODS, default_methods
from gradnav.estimation.navconfig import from_dict
from gradnav.estimation.navigator import Navigator
from gradnav.exceptions import BranchError
from gradnav.model.orientation import branches, earth_increment, resolve_branch
from gradnav.model.tensor import n_matrix
from testbed.world.simulation import simulate

MODELS = ROOT / "models"


def navigate(run, methods=("smoothed", "smoothed_rest")):
    nav = Navigator(from_dict(run.nav, "test"), list(methods))
    nav.push_many(run.t, run.specific_force)
    return nav.result()


def test_registered_and_opt_in():
    assert METHODS.get("smoothed_rest") is rest.SmoothedRest
    assert "smoothed_rest" not in default_methods()
    assert rest.SmoothedRest.requires == ("smoothed",)


def test_fixed_point_noise_is_that_of_the_reading_combination():
    # Monte Carlo of f0 - N r from white readings, N the (3.1) differences.
    rng = np.random.default_rng(0)
    arms, r, sigma = np.array([1.0, 0.8, 1.2]), np.array([0.1, -0.4, 0.3]), 1e-10
    f = rng.normal(0.0, sigma, (200_000, 4, 3))
    combo = f[:, 0] - np.einsum("kij,j->ki", n_matrix(f, arms), r)
    assert np.std(combo) == pytest.approx(rest.fixed_point_noise(sigma, arms, r), rel=0.01)


# Azimuth bounds: ~2x the worst of seeds 0-9 (RESULTS.md: 0.021' and 0.24'), against the
# smoothed fit's medians of 0.22' and 0.57'.
@pytest.mark.slow
@pytest.mark.parametrize(("model", "azimuth_arcmin"), [("paper1993", 0.05), ("pendulum", 0.5)])
def test_at_rest_newtonmeter_0_levels_far_below_the_tensor(model, azimuth_arcmin):
    run = simulate(MODELS / f"{model}.xml", seed=1)
    res = navigate(run)
    assert not res.refused
    err = res.errors(run.truth)
    sm, fused = err["smoothed"], err["smoothed_rest"]
    # The vertical from gravity: 1e-10 m/s^2 against g over a 2 s window is ~1e-12 rad
    # (2e-7"); the tensor's vertical is ~0.01-0.1".
    assert fused["vertical_arcsec"] < 1e-5 < 1e-2 < sm["vertical_arcsec"]
    assert abs(fused["azimuth_arcmin"]) < azimuth_arcmin
    # Its lever arm is the truth's offset of M0 from O.
    r = res.methods["smoothed_rest"].coefficients["lever_arm_m"]
    np.testing.assert_allclose(r, run.truth["m0_from_o"], rtol=0, atol=1e-7)


@pytest.mark.slow
def test_the_detector_refuses_a_moving_pivot_naming_the_residual():
    # Even a 1 mm heave at 9 s (5e-4 m/s^2) is ~1e6x the noise: refused, smoothed stays.
    for amp in ([0.8, 0.6, 1.5], [0.0, 0.0, 1e-3]):
        run = simulate(MODELS / "paper1993_heave.xml", duration=20.0, seed=2,
                       overrides={"wave_amplitude_m": amp})
        res = navigate(run)
        assert "smoothed" in res.methods
        why = res.refused["smoothed_rest"]
        assert "not at rest" in why and "m/s^2" in why and "noise level" in why
        ratio = float(why.split("(")[1].split("x its noise")[0])
        assert ratio > 1e4 * rest.REST_MAX_RATIO


@pytest.mark.slow
def test_the_detector_at_rest_sits_at_the_noise():
    # Every window of a fixed-pivot run fits to the white-noise level: the ratio is ~1
    # (its spread over 2 s windows ~0.03), far under the threshold 3.
    seen = []
    orig = rest.gravity_fit

    def spy(*a, **k):
        fit = orig(*a, **k)
        seen.append(fit.ratio)
        return fit

    run = simulate(MODELS / "paper1993.xml", duration=30.0, seed=3)
    rest.gravity_fit = spy
    try:
        navigate(run)
    finally:
        rest.gravity_fit = orig
    assert len(seen) == 15 + 2  # 15 detector windows, then the two fused ones
    assert 0.85 < min(seen) and max(seen) < 1.2


def _truth_branch_inputs(run):
    """resolve_branch's inputs built from the truth: C* = C(0), its four branches."""
    tr = run.truth
    cfg = from_dict(run.nav, "test")
    f_mat = earth_increment(tr["t"], tr["t"][0], cfg.earth_rate)
    c0 = tr["mat_je"][0]
    psi = np.einsum("ji,nkj,nkl->nil", c0, f_mat, tr["mat_je"])
    cand = branches(tr["T_J"], c0.T @ tr["T_J"] @ c0)
    n = n_matrix(run.specific_force, tr["rho"])
    sub = slice(None, None, 10)
    return cand, np.stack([f_mat, psi], 1)[sub], run.specific_force[sub, 0], n[sub], c0


@pytest.mark.slow
def test_the_branch_rule_says_when_a0_is_no_fixed_point():
    # Fixed pivot: the fixed-point rule picks the true branch. A vehicle at ~1 m/s^2:
    # the "up" rule still holds (the refusal is the fixed-point one, not the up one)
    # and the fixed-point rule says the model does not hold instead of choosing.
    run = simulate(MODELS / "pendulum.xml", duration=20.0, seed=4, ideal=True)
    cand, prop, f0, n, c0 = _truth_branch_inputs(run)
    dec = resolve_branch(cand, prop, f0, n)
    assert dec.rule == "up+fixed-point"
    assert np.abs(cand[dec.index] - c0).max() < 1e-9
    run = simulate(MODELS / "vehicle.xml", duration=20.0, seed=4, ideal=True)
    assert np.abs(run.truth["pivot_acc"]).max() > 0.9
    with pytest.raises(BranchError, match="fixed-point model of a0 does not hold.*pivot moves"):
        resolve_branch(*_truth_branch_inputs(run)[:4])
