"""Honest sigma: errors over their reported 1 sigma, and the calibration model's exactness."""

import numpy as np
import pytest
from synth import paper_record

from gradnav.estimation.sigma import anomaly_triu_cov, eigen_rotation, walk_sum_cov
from gradnav.model.errormodels import Calibration, corrected, error_model
from gradnav.model.tensor import differences, skew


def test_calibration_model_is_exact_to_second_order():
    """N* - sum Q_j c_j equals the true N to the products of two errors (~1e-12 relative)."""
    rec = paper_record(3.0, seed=2, noise=0.0)
    rng = np.random.default_rng(4)
    scale, mis = rng.normal(0, 1e-6, (4, 3)), rng.normal(0, 1e-6, (4, 3))
    bias = rng.uniform(-1e-6, 1e-6, (4, 3))
    e = np.einsum("ki,ij->kij", scale, np.eye(3)) - skew(mis)
    f_true = rec.specific_force
    f = np.einsum("kij,nkj->nki", np.eye(3) + e, f_true) + bias
    model = error_model("calibration", rec.config.arms_m)
    assert isinstance(model, Calibration) and len(model.labels) == model.n_params == 63
    truth = {"rho": rec.truth["rho"], "bias": bias, "scale": scale, "misalignment": mis}
    c = model.truth(truth)
    q = model.q_from_readings(f)
    n_star = differences(f) / model.arms
    n_c, _ = corrected(n_star, np.zeros((len(f), 3)), q, np.zeros((len(f), 63, 3)),
                       np.zeros(3), c)
    n_true = differences(f_true) / rec.truth["rho"]
    err0 = np.abs(n_star - n_true).max()  # ~1e-5: G a_0 against g
    assert err0 > 1e-6
    # what is left is second order: E_i (G_i a_0) and G_i (E_0 a_0 + b_0), each
    # |E| |G a_0| at most (~1e-10 here, with entries of E up to 3e-6)
    second = np.abs(e).max() * np.abs(err0)
    assert np.abs(n_c - n_true).max() < 3 * second < 1e-5 * err0
    np.testing.assert_allclose(model.coefficient_errors(c, truth), 0.0, atol=1e-20)


def test_eigen_rotation_matches_the_perturbed_eigenvectors():
    rng = np.random.default_rng(1)
    t = np.diag([-1.5e-6, -1.3e-6, 2.8e-6])
    rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    rot *= np.linalg.det(rot)
    t_b = rot.T @ t @ rot  # the body-axes tensor; rot takes body to eigen axes
    x = rng.normal(size=(3, 3)) * 1e-12
    x = x + x.T
    _, v = np.linalg.eigh(t_b + x)
    r_new = v.T * np.sign(np.sum(v.T * rot, axis=1))[:, None]  # rows aligned with rot
    d = r_new @ rot.T  # I + Phi-like skew: the eigenframe's turn, eigen axes
    got = np.array([d[2, 1], d[0, 2], d[1, 0]])
    from gradnav.model.tensor import TRIU
    lin = eigen_rotation(rot, np.diag(t)) @ x[TRIU[0], TRIU[1]]
    np.testing.assert_allclose(np.abs(got), np.abs(lin), rtol=1e-4)


def test_walk_sum_cov_equals_the_dense_sum():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(30, 2, 3))
    q = np.diag([1.0, 2.0, 0.5])
    n = len(a)
    cov_w = np.einsum("kl,ij->kilj", np.minimum.outer(np.arange(n), np.arange(n)), q)
    dense = np.einsum("kpi,kilj,lqj->pq", a, cov_w, a)
    np.testing.assert_allclose(walk_sum_cov(a, q), dense, rtol=1e-12)


def test_anomaly_triu_cov_is_that_of_a_trace_zero_isotropic_draw():
    rng = np.random.default_rng(3)
    g = rng.normal(size=(200000, 3, 3))
    u = (g + np.swapaxes(g, 1, 2)) / np.sqrt(2)
    u -= np.trace(u, axis1=1, axis2=2)[:, None, None] * np.eye(3) / 3
    iu = np.triu_indices(3)
    emp = np.cov(u[:, iu[0], iu[1]].T)
    np.testing.assert_allclose(emp, anomaly_triu_cov(1.0), atol=0.02)


@pytest.fixture(scope="module")
def runs80():
    from gradnav.estimation.navconfig import from_dict, phases_for
    from gradnav.estimation.navigator import estimate
    from testbed.world.simulation import simulate

    out = []
    for seed in (0, 1, 2):
        run = simulate("models/paper1993.xml", duration=80.0, seed=seed)
        cfg = from_dict(run.nav, "run.nav").replace(**phases_for(80.0))
        out.append(estimate(cfg, run.t, run.specific_force).to_dict(run.truth))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("method", ["paper", "whole_record", "smoothed"])
def test_errors_lie_within_their_sigma(runs80, method):
    """80 s of the section-7 scenario, seeds 0-2: every |error| / sigma below 4.

    The 10-seed figures (150 s) are in RESULTS.md.
    """
    z = []
    for d in runs80:
        e, s = d["errors"][method], d["methods"][method]["sigma"]
        z += [e["vertical_arcsec"] / s["vertical_arcsec"],
              e["azimuth_arcmin"] / s["azimuth_arcmin"]]
        z += list(np.asarray(e["delta_omega0"]) / np.asarray(s["delta_omega0"]))
        z += list(np.asarray(e["rho_m"]) / np.asarray(s["rho_m"]))
    z = np.abs(z)
    assert np.max(z) < 4.0
    assert 0.2 < np.median(z) < 1.5


def test_poorly_observed_names_the_degenerate_combination():
    from gradnav.estimation.sigma import poorly_observed

    rng = np.random.default_rng(5)
    j = rng.normal(size=(50, 4))
    j[:, 3] = j[:, 0] * 2.0  # c4 = 2 c1 in every row: c1 - 2 c4 ... is not seen
    info = j.T @ j
    weak = poorly_observed(info, ["a", "b", "c", "d"], np.ones(4))
    assert len(weak) == 1 and weak[0]["data_sigma"] > 1e6
    names = weak[0]["combination"].split()
    assert set(names[1::2][:2]) == {"a", "d"}  # the two that trade off
    assert poorly_observed(info, ["a", "b", "c", "d"], np.array([1.0, 1.0, 1.0, np.inf])) == []


@pytest.mark.slow
def test_calibration_fit_names_what_a_one_axis_swing_cannot_excite():
    """Swinging about body x only, a_0's x component (g sin 5 deg) never changes: each arm's
    G_i[:, x] a_0 is a constant like its bias beta_i, and the navigator names them."""
    from gradnav.estimation.matching import Problem, solve_lsq
    from gradnav.estimation.methods import MethodContext
    from gradnav.estimation.navigator import Navigator
    from gradnav.estimation.noise import rate_noise_covariance, tensor_noise_covariance
    from gradnav.estimation.sigma import data_information, poorly_observed, residual_tensor_map

    rec = paper_record(8.0, seed=3, amplitude=(0.3, 0.0, 0.0), arm_error=0.0)
    cfg = rec.config.replace(error_model="calibration")
    nav = Navigator(cfg, methods=("whole_record",))
    nav.push_many(rec.t, rec.specific_force)
    f, y, _ = nav.record()
    cx = MethodContext(cfg, nav.problem, f, y)
    ep = cx.epochs(np.arange(0, cx.n, 4))
    prob = Problem(nav.problem.model, cfg.t_j)
    fit = solve_lsq(prob, ep)
    t_c = prob.tensor(ep, fit.theta)[0]
    arms = cfg.arms_m
    info = data_information(prob.jacobian(ep, fit.theta), residual_tensor_map(t_c, prob.norm),
                            tensor_noise_covariance(arms, 1e-10),
                            rate_noise_covariance(arms, 1e-10) * (4 * 0.01) ** 2)
    weak = poorly_observed(info, prob.labels, prob.tolerance)
    assert weak, "nothing named"
    named = " ".join(w["combination"] for w in weak)
    assert "beta" in named and any(f"G{i}" in named for i in (1, 2, 3))
