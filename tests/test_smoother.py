"""The whole-record smoother (gradnav.estimation.smoother) against independent oracles."""

import numpy as np
import pytest

from gradnav.estimation.linear import NormalEquations, solve_linear
from gradnav.estimation.matching import chunks
from gradnav.estimation.noise import (
    rate_noise_covariance,
    tensor_noise_covariance,
    walk_step_factor,
)
from gradnav.model.quadrature import integrate
from gradnav.model.tensor import TRIU, n_matrix, sym, vee


def _random_problem(rng, n=40, e=3, p=4):
    jw = rng.normal(size=(n, e, 3))
    jt = rng.normal(size=(n, e, p))
    a = rng.normal(size=(3, 3))
    q = a @ a.T + 0.5 * np.eye(3)
    return jw, jt, q


def _dense(jw, jt, r, q, m):
    """The same problem stacked as one dense least-squares system (numpy lstsq)."""
    n, e, p = jt.shape
    nw = 3 * (n - 1)
    rows, rhs = [], []
    for k in range(n):
        for i in range(e):
            row = np.zeros(nw + p)
            if k:
                row[3 * (k - 1):3 * k] = jw[k, i]
            row[nw:] = jt[k, i]
            rows.append(row)
            rhs.append(r[k, i])
    s = np.linalg.cholesky(np.linalg.inv(q)).T  # |s x|^2 = x' Q^-1 x
    for k in range(n - 1):
        d = np.zeros((3, nw + p))
        d[:, 3 * k:3 * k + 3] = np.eye(3)
        if k:
            d[:, 3 * (k - 1):3 * k] = -np.eye(3)
        rows.extend(s @ d)
        rhs.extend(s @ m[k])
    a, b = np.array(rows), np.array(rhs)
    x = np.linalg.lstsq(a, b, rcond=None)[0]
    return x[:nw].reshape(n - 1, 3), x[nw:], np.linalg.inv(a.T @ a)[nw:, nw:]


def test_banded_solution_equals_dense_least_squares():
    rng = np.random.default_rng(0)
    jw, jt, q = _random_problem(rng)
    n = len(jw)
    r = rng.normal(size=(n, 3))
    m = rng.normal(size=(n - 1, 3))
    sol = solve_linear(jw, jt, r, np.linalg.inv(q), m)
    w, theta, cov = _dense(jw, jt, r, q, m)
    np.testing.assert_allclose(sol.theta, theta, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(sol.w[1:], w, rtol=1e-10, atol=1e-12)
    assert np.all(sol.w[0] == 0)
    np.testing.assert_allclose(sol.theta_cov, cov, rtol=1e-10, atol=1e-14)
    # the walk alone (no constants): the dense solution of the same system without them
    sol0 = solve_linear(jw, jt[:, :, :0], r, np.linalg.inv(q), m)
    w0, _, _ = _dense(jw, jt[:, :, :0], r, q, m)
    np.testing.assert_allclose(sol0.w[1:], w0, rtol=1e-10, atol=1e-12)


def test_chunks_cover_the_record_in_order_with_no_single_sample():
    for n, size in ((2, 4096), (4096, 4096), (4097, 4096), (10_000, 3), (9, 2)):
        parts = chunks(n, size)
        idx = np.concatenate([np.arange(n)[sl] for sl in parts])
        np.testing.assert_array_equal(idx, np.arange(n))
        assert min(sl.stop - sl.start for sl in parts) >= 2
        assert max(sl.stop - sl.start for sl in parts) <= max(size, 3)
    assert [(sl.start, sl.stop) for sl in chunks(4097, 4096)] == [(0, 2048), (2048, 4097)]


@pytest.mark.slow
def test_normal_equations_assembled_in_blocks_equal_all_rows_at_once():
    """The smoother's block-by-block assembly solves the very problem of solve_linear.

    Random rows (6 per sample, 9 constants), a step covariance per step, prior step
    means, a prior on the constants: the same solution, to ~1e-12 relative, whether the
    rows come in blocks of 2, 37 or 100 samples, in any order of the blocks, or all at
    once; and all at once equals the dense least-squares oracle.
    """
    rng = np.random.default_rng(4)
    n, e, p = 257, 6, 9
    jw, jt, r = (rng.normal(size=(n, e, 3)), rng.normal(size=(n, e, p)),
                 rng.normal(size=(n, e)))
    a = rng.normal(size=(n - 1, 3, 3))
    q_inv = a @ np.swapaxes(a, 1, 2) + 0.5 * np.eye(3)
    m = rng.normal(size=(n - 1, 3))
    pp, now = rng.uniform(0.0, 1.0, p), rng.normal(size=p)
    whole = solve_linear(jw, jt, r, q_inv, m, pp, now)
    for size in (2, 37, 100):
        parts = chunks(n, size)
        for order in (parts, parts[::-1]):
            ne = NormalEquations(n, p)
            for sl in order:
                ne.add(sl.start, jw[sl], jt[sl], r[sl])
            sol = ne.solve(q_inv, m, pp, now)
            np.testing.assert_allclose(sol.theta, whole.theta, rtol=1e-12,
                                       atol=1e-12 * np.abs(whole.theta).max())
            np.testing.assert_allclose(sol.w, whole.w, rtol=1e-12,
                                       atol=1e-12 * np.abs(whole.w).max())
            np.testing.assert_allclose(sol.theta_cov, whole.theta_cov, rtol=1e-12,
                                       atol=1e-12 * np.abs(whole.theta_cov).max())
    # the oracle: no prior on the constants, one step covariance
    q = np.linalg.inv(q_inv[0])
    w_d, theta_d, cov_d = _dense(jw, jt, r, q, m)
    ne = NormalEquations(n, p)
    for sl in chunks(n, 37):
        ne.add(sl.start, jw[sl], jt[sl], r[sl])
    sol = ne.solve(q_inv[0], m)
    np.testing.assert_allclose(sol.theta, theta_d, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sol.w[1:], w_d, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sol.theta_cov, cov_d, rtol=1e-9, atol=1e-14)
    with pytest.raises(ValueError, match="do not fit"):
        ne.add(n - 1, jw[:2], jt[:2], r[:2])


def test_covariance_matches_the_monte_carlo_scatter():
    """Linear-Gaussian: a true walk with step covariance Q, unit white measurement noise."""
    rng = np.random.default_rng(1)
    jw, jt, q = _random_problem(rng, n=60, p=4)
    n, p = len(jw), jt.shape[2]
    lq = np.linalg.cholesky(q)
    theta_true = rng.normal(size=p)
    draws = 600
    err = np.empty((draws, p))
    for k in range(draws):
        w = np.vstack([np.zeros(3), np.cumsum(rng.normal(size=(n - 1, 3)) @ lq.T, axis=0)])
        r = (np.einsum("kei,ki->ke", jw, w) + jt @ theta_true
             + rng.normal(size=(n, 3)))
        sol = solve_linear(jw, jt, r, np.linalg.inv(q))
        err[k] = sol.theta - theta_true
    cov = sol.theta_cov  # the same for every draw (it depends on the design only)
    sd = np.sqrt(np.diag(cov))
    # unbiased: mean error within 4 standard errors
    assert np.all(np.abs(err.mean(axis=0)) < 4 * sd / np.sqrt(draws))
    # variances: a sample variance of 600 draws has a relative spread of sqrt(2/600) = 6 %
    np.testing.assert_allclose(err.var(axis=0), sd**2, rtol=0.25)
    # the whole matrix: E[z' C^-1 z] = p, spread sqrt(2p / draws)
    chi2 = np.einsum("ki,ij,kj->k", err, np.linalg.inv(cov), err)
    assert abs(chi2.mean() - p) < 4 * np.sqrt(2 * p / draws)


@pytest.fixture(scope="module")
def sampled_noise():
    rng = np.random.default_rng(2)
    arms = np.array([0.8, 1.0, 1.3])
    sigma = 1e-10
    noise = rng.normal(0.0, sigma, (200_000, 4, 3))
    return arms, sigma, n_matrix(noise, arms)


def test_rate_noise_covariance_matches_sampled_readings(sampled_noise):
    arms, sigma, dn = sampled_noise
    emp = np.cov(vee(dn).T)
    model = rate_noise_covariance(arms, sigma)
    np.testing.assert_allclose(emp, model, atol=0.02 * sigma**2)
    # newtonmeter 0 enters two components: correlated, not diagonal
    assert model[0, 1] < -0.1 * sigma**2


def test_tensor_noise_covariance_matches_sampled_readings(sampled_noise):
    arms, sigma, dn = sampled_noise
    comps = (-sym(dn))[:, TRIU[0], TRIU[1]]
    emp = np.cov(comps.T)
    np.testing.assert_allclose(emp, tensor_noise_covariance(arms, sigma),
                               atol=0.03 * sigma**2 / arms.min() ** 2)


@pytest.mark.parametrize("order", [6, 8])
def test_walk_step_factor_matches_the_quadrature_of_white_noise(order):
    """Variance of omega* integrated from unit white noise by the product's quadrature."""
    rng = np.random.default_rng(3)
    steps, draws, h = 240, 4000, 0.01
    noise = rng.normal(size=(steps + 1, draws))
    end = integrate(noise, h, np.zeros(draws), order)[-1]
    factor = end.var() / (steps * h * h)
    assert factor == pytest.approx(walk_step_factor(order), rel=0.08)  # ~2.2 % sampling
    assert walk_step_factor(order) > 1.1  # larger than a rectangle rule's 1


@pytest.fixture(scope="module")
def world80():
    from gradnav.estimation.navconfig import from_dict, phases_for
    from gradnav.estimation.navigator import estimate
    from testbed.world.simulation import simulate

    run = simulate("models/paper1993.xml", duration=80.0, seed=1)
    cfg = from_dict(run.nav, "run.nav").replace(**phases_for(80.0))
    return run, estimate(cfg, run.t, run.specific_force, methods=("whole_record", "smoothed"))


@pytest.mark.slow
def test_smoothed_beats_whole_record_on_a_shortened_scenario(world80):
    """80 s of the section-7 scenario, seed 1.

    Over seeds 0-5 at 80 s the smoothed azimuth error was 2.3-8.6x smaller (whole
    record 0.5-4.1', smoothed 0.2-0.8'), the vertical smaller on 4 of 6 seeds, rho
    and Delta omega0 3-20x smaller. (At 40 s the attitude gain is gone: the gain grows
    with the record's length; see the report in gradnav.estimation.smoother's module docstring.)
    Seed 1: whole record 0.36" / -2.66', smoothed 0.06" / -0.50'.
    """
    run, res = world80
    e = res.errors(run.truth)
    w, s = e["whole_record"], e["smoothed"]
    assert abs(s["azimuth_arcmin"]) < 0.5 * abs(w["azimuth_arcmin"])
    assert s["vertical_arcsec"] < 0.5 * w["vertical_arcsec"]
    assert np.abs(s["rho_m"]).max() < np.abs(w["rho_m"]).max() / 3
    assert np.abs(s["delta_omega0"]).max() < np.abs(w["delta_omega0"]).max() / 2
    assert res.primary == "smoothed"
    d = res.to_dict(run.truth)
    assert d["method"] == "smoothed" and set(d["methods"]) == {"whole_record", "smoothed"}
    assert set(d["errors"]) == {"whole_record", "smoothed"}
    m = res.methods["smoothed"].match
    assert m.method == "smoothed" and m.n_equations == 6 * res.n_samples
    assert 0.5 < m.noise_ratio < 2  # the Laplace residual is white at the solution


@pytest.mark.slow
def test_smoothed_repairs_the_biases_case():
    """150 s, constant biases of 1e-5 m/s^2 instead of arm errors (9 coefficients), seed 1.

    The whole-record V'W errs by 6.5" / 29' here (seed 2: 22" / 95'); the weighted fit
    of the whole tensor gives 0.11" / 0.2' (seed 2: 0.16" / 0.09').
    """
    from gradnav.estimation.navconfig import from_dict
    from gradnav.estimation.navigator import estimate
    from testbed.world.simulation import simulate

    run = simulate("models/paper1993.xml", seed=1,
                   overrides={"arm_error_m": [0, 0, 0], "bias_max": 1e-5,
                              "error_model": "biases"})
    res = estimate(from_dict(run.nav), run.t, run.specific_force,
                   methods=("whole_record", "smoothed"))
    e = res.errors(run.truth)
    w, s = e["whole_record"], e["smoothed"]
    assert s["vertical_arcsec"] < 0.1 * w["vertical_arcsec"] and s["vertical_arcsec"] < 0.5
    assert abs(s["azimuth_arcmin"]) < 0.1 * abs(w["azimuth_arcmin"])
    assert abs(s["azimuth_arcmin"]) < 1.0
    assert np.abs(s["bias"]).max() < np.abs(w["bias"]).max() / 3


@pytest.mark.slow
def test_smoothed_fit_is_the_same_whatever_the_block_size(world80, monkeypatch):
    """The record's Jacobians formed a block of samples at a time (matching.CHUNK)
    give the same estimates, to rounding, as in one block (80 s: 8001 samples; blocks of
    997 and the default 4096 against one of 10^6)."""
    import gradnav.estimation.matching
    from gradnav.estimation.navconfig import from_dict, phases_for
    from gradnav.estimation.navigator import estimate

    run, default = world80
    cfg = from_dict(run.nav, "run.nav").replace(**phases_for(80.0))
    out = {}
    for size in (997, 10**6):
        monkeypatch.setattr(gradnav.estimation.matching, "CHUNK", size)
        out[size] = estimate(cfg, run.t, run.specific_force,
                             methods=("whole_record", "smoothed"))
    for res in (default, out[997]):
        for name in ("whole_record", "smoothed"):
            a, b = res.methods[name], out[10**6].methods[name]
            np.testing.assert_allclose(a.match.theta, b.match.theta, rtol=1e-10,
                                       atol=1e-12 * np.abs(b.match.theta).max())
            # attitude to 1e-12 rad (the errors are ~1e-7 rad)
            np.testing.assert_allclose(a.mat_je, b.mat_je, rtol=0, atol=1e-12)
            for key in ("vertical_arcsec", "azimuth_arcmin"):
                assert a.sigma[key] == pytest.approx(b.sigma[key], rel=1e-9)
