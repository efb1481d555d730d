"""The bias error model end to end: convergence, size independence, the accuracy limit.

With biases b_k the measured N* = N + B, ``B[:, i] = (b_{i+1} - b_0) / rho_i``, a matrix
constant in the body frame. Its skew part adds a constant to omega_dot*, so omega*
drifts linearly and the ``Phi(w)^2`` term makes it strongly observable; its symmetric part
is a constant body-frame offset of T_E*, seen by the invariants only through
``u' B u`` with u the body's vertical, which the §7 swing (17 deg of roll about x,
5 deg of tilt) moves little: the horizontal part (xy, xx - yy) is poorly determined,
and the horizontal eigenvalues of T differ by only 2.3 E, so what is left of it turns
the azimuth. These tests pin both facts with oracles independent of the solver: the
synthetic world's true biases (tests/synth.py).
"""

import numpy as np
import pytest
from synth import paper_record

from gradnav.estimation.matching import ConvergenceError, solve_lsq
from gradnav.estimation.methods import make_epochs
from gradnav.estimation.navigator import Navigator
from gradnav.model.errormodels import error_model

SHORT = {"error_model": "biases", "segments_s": (10.0, 20.0, 40.0), "estimation_s": 30.0,
         "averaging_s": 8.0}


def record(seed: int, bias_max: float):
    b = np.random.default_rng(seed).uniform(-1, 1, (4, 3)) * bias_max
    rec = paper_record(40.0, seed=seed, arm_error=0.0, bias=b, **SHORT)
    c = error_model("biases", rec.config.arms_m).truth({"bias": b})
    return rec, np.r_[rec.truth["delta_omega0"], c]


def whole_record(rec, theta=None):
    nav = Navigator(rec.config, methods=("whole_record",), fixed_theta=theta)
    nav.push_many(rec.t, rec.specific_force)
    res = nav.result()
    return res.methods["whole_record"], res.errors(rec.truth)["whole_record"]


@pytest.mark.slow
def test_continuation_escapes_the_local_minimum_and_size_does_not_matter():
    """From zero, LM stops in a local minimum (refused); in stages it finds the truth.

    The model is exactly linear in the biases and the noise draws are the same, so the
    error left must not depend on the biases' size (1e-6 to 1e-4 m/s^2).
    """
    errors = []
    for bias_max in (1e-6, 1e-5, 1e-4):
        rec, truth = record(3, bias_max)
        nav = Navigator(rec.config, methods=("whole_record",))
        nav.push_many(rec.t, rec.specific_force)
        f, y, _ = nav.record()
        ep = make_epochs(nav.cfg, nav.model, f, y, np.arange(len(f)))
        if bias_max >= 1e-5:
            with pytest.raises(ConvergenceError, match="local minimum"):
                solve_lsq(nav.problem, ep)
        m = solve_lsq(nav.problem, ep, stages=(10.0, 20.0), stage_step=12)
        assert m.noise_ratio < 1.2  # the trace residual is white noise: converged
        errors.append(m.theta - truth)
    assert np.abs(errors[0][:3]).max() < 5e-10  # Delta omega0: the paper's order
    np.testing.assert_allclose(errors[1], errors[0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(errors[2], errors[0], rtol=0, atol=1e-13)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [4, 6])
def test_azimuth_is_limited_by_the_symmetric_part_of_the_bias_error(seed):
    """The error left in sym(B), not its skew part, is what costs the attitude."""
    rec, truth = record(seed, 1e-6)
    est, e_est = whole_record(rec)
    b_true = truth[3:].reshape(3, 3).T  # B[:, i] = c[3i:3i+3]
    b_est = est.match.theta[3:].reshape(3, 3).T
    d = b_est - b_true
    sym_err, skew_err = np.abs(d + d.T).max() / 2, np.abs(d - d.T).max() / 2
    assert sym_err > 4 * skew_err  # the skew part is the well-observed one
    assert np.abs(e_est["delta_omega0"]).max() < 5e-10
    # the estimate with only its symmetric part replaced by the truth
    mixed = est.match.theta.copy()
    mixed[3:] = ((b_true + b_true.T) / 2 + (b_est - b_est.T) / 2).T.ravel()
    _, e_mix = whole_record(rec, mixed)
    _, e_true = whole_record(rec, truth)
    assert abs(e_mix["azimuth_arcmin"]) < 5 and e_mix["vertical_arcsec"] < 0.5
    assert abs(e_true["azimuth_arcmin"]) < 5 and e_true["vertical_arcsec"] < 0.5
    # ~5e-11 s^-2 (0.05 E) of sym(B) error: tens of arcminutes of azimuth, arcseconds
    # of vertical (measured 85' / 8" and 45' / 4.6" for seeds 4 and 6)
    assert abs(e_est["azimuth_arcmin"]) > 5 * abs(e_mix["azimuth_arcmin"])
    assert abs(e_est["azimuth_arcmin"]) > 20 and e_est["vertical_arcsec"] > 2
