"""(3.3)-(3.5) and (7.2) against the exact nonlinear map, and the OCR sign error."""

import numpy as np
import pytest
from synth import paper_record

from gradnav.exceptions import UnknownNameError
from gradnav.model.errormodels import (
    ERROR_MODELS,
    ArmLengths,
    Biases,
    corrected,
    delta_t_linear,
    error_model,
    p_matrices,
)
from gradnav.model.quadrature import integrate
from gradnav.model.tensor import differences, skew, sym, tensor_estimate, vee


@pytest.fixture(scope="module")
def rec():
    return paper_record(6.0, seed=3, noise=0.0)


def measured(rec, model, dw0, c_true):
    """What the estimator measures when the true coefficients are c_true."""
    h = rec.config.sample_step_s
    d = differences(rec.specific_force)
    n_star = d / model.arms
    q = model.q_matrices(d)
    r = integrate(model.q_skew_rates(d).reshape(len(d), -1), h, np.zeros(3 * model.n_params))
    r = r.reshape(len(d), model.n_params, 3)
    w_star = integrate(vee(n_star), h, rec.truth["omega"][0] + dw0)
    return n_star, w_star, q, r


def test_arm_model_is_exact(rec):
    model = error_model("arm_lengths", rec.config.arms_m)
    c = model.truth(rec.truth)
    n_star, w_star, q, r = measured(rec, model, rec.truth["delta_omega0"], c)
    n_c, w_c = corrected(n_star, w_star, q, r, rec.truth["delta_omega0"], c)
    t_e = np.swapaxes(rec.truth["mat_je"], 1, 2) @ rec.truth["T_J"] @ rec.truth["mat_je"]
    # the corrected data give the true rates and tensor (to quadrature error)
    np.testing.assert_allclose(w_c, rec.truth["omega"], atol=1e-12)
    np.testing.assert_allclose(tensor_estimate(n_c, w_c), t_e, atol=2e-13)


def test_35_is_the_linear_part_of_the_exact_error(rec):
    """dT_exact - dT_(3.5) == -X^2 exactly, X = Phi(dw0) + sum R_j c_j (quadratic remainder)."""
    model = error_model("arm_lengths", rec.config.arms_m)
    c = model.truth(rec.truth)
    dw0 = rec.truth["delta_omega0"]
    n_star, w_star, q, r = measured(rec, model, dw0, c)
    n_c, w_c = corrected(n_star, w_star, q, r, dw0, c)
    d_exact = tensor_estimate(n_star, w_star) - tensor_estimate(n_c, w_c)
    x = skew(dw0 + np.einsum("nmk,m->nk", r, c))
    d_lin = delta_t_linear(w_star, q, r, dw0, c)
    # rounding of T* (entries ~0.1 s^-2) is ~1e-17; X^2 itself is ~1e-13
    assert np.abs(x @ x).max() > 1e-14
    np.testing.assert_allclose(d_exact - d_lin, -(x @ x), rtol=0, atol=2e-16)
    assert np.abs(d_exact).max() > 10 * np.abs(rec.truth["T_J"]).max()  # the error is huge
    # The OCR's "- R_j Phi(w*)" is not the linear part: it is not even symmetric.
    w = skew(w_star)[:, None]
    rr = skew(r)
    p_ocr = -sym(q) + w @ rr - rr @ w
    assert np.abs(p_ocr - np.swapaxes(p_ocr, -1, -2)).max() > 1e-6
    assert np.abs(p_ocr - p_matrices(q, r, w_star)).max() > 1e-6


def test_35_matches_finite_differences(rec):
    model = error_model("arm_lengths", rec.config.arms_m)
    n_star, w_star, q, r = measured(rec, model, np.zeros(3), np.zeros(3))
    rng = np.random.default_rng(0)
    dw0, c = rng.normal(size=3) * 1e-7, rng.normal(size=3) * 1e-3
    for eps in (1e-2, 1e-3):
        n_c, w_c = corrected(n_star, w_star, q, r, -eps * dw0, -eps * c)
        fd = (tensor_estimate(n_c, w_c) - tensor_estimate(n_star, w_star)) / eps
        lin = delta_t_linear(w_star, q, r, dw0, c)
        rel = np.abs(fd - lin).max() / np.abs(lin).max()
        assert rel < 3 * eps  # first order: the remainder shrinks with eps
    assert rel < 3e-3


def test_72_matches_paper_formula(rec):
    """The paper's (7.2) for dT11, dT12 is our P_j for the arm model (with rho* = 1)."""
    model = error_model("arm_lengths", np.ones(3))
    h = rec.config.sample_step_s
    d = differences(rec.specific_force)
    n = d  # rho* = 1
    q = model.q_matrices(d)
    r = integrate(model.q_skew_rates(d).reshape(len(d), -1), h, np.zeros(9)).reshape(-1, 3, 3)
    w = integrate(vee(n), h, rec.truth["omega"][0])
    p = p_matrices(q, r, w)
    s = integrate(n.reshape(len(n), 9), h, np.zeros(9)).reshape(-1, 3, 3)  # S_ij = int n_ij
    w1, w2, w3 = w.T
    dt11 = np.stack([n[:, 0, 0] - w2 * s[:, 2, 0] + w3 * s[:, 1, 0], -w3 * s[:, 0, 1],
                     w2 * s[:, 0, 2]], axis=-1)
    dt12 = 0.5 * np.stack([n[:, 1, 0] + w1 * s[:, 2, 0], n[:, 0, 1] - w2 * s[:, 2, 1],
                           w2 * s[:, 1, 2] - w1 * s[:, 0, 2]], axis=-1)
    np.testing.assert_allclose(p[:, :, 0, 0], dt11, atol=1e-14)
    np.testing.assert_allclose(p[:, :, 0, 1], dt12, atol=1e-14)


def test_bias_model_is_exact_and_reports_differences():
    rng = np.random.default_rng(1)
    bias = rng.normal(size=(4, 3)) * 1e-6
    rec = paper_record(4.0, seed=2, noise=0.0, arm_error=0.0, bias=bias)
    model = error_model("biases", rec.config.arms_m)
    c = model.truth({"bias": bias})
    n_star, w_star, q, r = measured(rec, model, np.zeros(3), c)
    rec0 = paper_record(4.0, seed=2, noise=0.0, arm_error=0.0)
    np.testing.assert_allclose(n_star - np.einsum("nmij,m->nij", q, c),
                               differences(rec0.specific_force), atol=1e-15)
    np.testing.assert_allclose(model.report(c)["bias"], bias - bias[0], atol=1e-20)


def test_bad_model():
    with pytest.raises(UnknownNameError,
                       match=r"^unknown error model 'scale': registered are .*arm_lengths"):
        error_model("scale", np.ones(3))
    with pytest.raises(ValueError, match="needs the true arms"):
        error_model("arm_lengths", np.ones(3)).truth({})


def test_builtins_come_from_entry_points():
    assert {"arm_lengths", "biases"} <= set(ERROR_MODELS.names())
    assert ERROR_MODELS.get("arm_lengths") is ArmLengths and ERROR_MODELS.get("biases") is Biases


def test_errors_against_the_truth_in_physical_units():
    """Errors of estimated coefficients, by hand: arm lengths in m, biases as differences."""
    arms = np.array([1.001, 0.999, 1.002])
    rho_true = np.array([1.0, 1.0, 1.0])
    arm = error_model("arm_lengths", arms)
    rho_est = rho_true + np.array([2e-9, -3e-9, 0.0])
    c = 1.0 / rho_est - 1.0 / arms
    np.testing.assert_allclose(arm.errors(c, {"rho": rho_true})["rho_m"], rho_est - rho_true,
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(arm.coefficient_errors(c, {"rho": rho_true}),
                               rho_est - rho_true, rtol=0, atol=1e-15)
    b_true = np.arange(12.0).reshape(4, 3) * 1e-7
    bias = error_model("biases", arms)
    b_est = b_true - b_true[0]
    b_est[2, 1] += 5e-9
    c = ((b_est[1:]) / arms[:, None]).ravel()
    err = bias.errors(c, {"bias": b_true})["bias"]
    expected = np.zeros((4, 3))
    expected[2, 1] = 5e-9
    np.testing.assert_allclose(err, expected, rtol=0, atol=1e-20)
    assert bias.coefficient_errors(c, {"bias": b_true}).shape == (9,)
    np.testing.assert_allclose(bias.effective_arms(c), arms)
    np.testing.assert_allclose(arm.effective_arms(1.0 / rho_true - 1.0 / arms), rho_true)
