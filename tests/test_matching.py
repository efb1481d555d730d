"""(4.1)-(4.2): linearization vs finite differences, solvers, refusal, extra unknowns."""

import numpy as np
import pytest
from synth import paper_record

from gradnav.estimation.matching import (
    ConvergenceError,
    IllConditionedError,
    PiecewiseSolver,
    Problem,
    solve_lsq,
)
from gradnav.estimation.methods import make_epochs
from gradnav.estimation.navigator import Navigator
from gradnav.model.errormodels import error_model


def setup(rec, extra=False, every=3, t_j=None):
    nav = Navigator(rec.config, methods=("whole_record",))
    nav.push_many(rec.t, rec.specific_force)
    f, y, _ = nav.record()
    ep = make_epochs(nav.cfg, nav.model, f, y, np.arange(0, len(f), every))
    model = error_model("arm_lengths", rec.config.arms_m)
    prob = Problem(model, rec.config.t_j if t_j is None else t_j, extra)
    truth = np.r_[rec.truth["delta_omega0"], model.truth(rec.truth)]
    return prob, ep, truth


@pytest.fixture(scope="module")
def short():
    return paper_record(12.0, seed=5, noise=0.0)


@pytest.mark.parametrize("extra", [False, True])
def test_jacobian_matches_finite_differences(short, extra):
    prob, ep, truth = setup(short, extra)
    theta = np.r_[truth * 0.7, [3e-11, -2e-11] if extra else []]
    jac = prob.jacobian(ep, theta)
    sc = prob.scale
    for p in range(prob.n_unknowns):
        e = np.zeros(prob.n_unknowns)
        e[p] = 1e-4 * sc[p]
        fd = (prob.residuals(ep, theta + e) - prob.residuals(ep, theta - e)) / (2 * e[p])
        for q in range(3):  # central differences: error ~ (1e-4)^2 relative
            if np.abs(fd[:, q]).max() > 0:
                rel = np.abs(jac[:, q, p] - fd[:, q]).max() / np.abs(fd[:, q]).max()
                assert rel < 1e-4, (p, q, rel)


def test_paper_42_rows_are_the_linearization_less_one_term(short):
    """(4.2)+(3.5) equal -Jacobian except dI2's tr(T*) tr(dT), which vanishes at the truth."""
    prob, ep, truth = setup(short)
    for theta, close in ((truth, True), (truth * 0.5, False)):
        a, b = prob.paper_rows(ep, theta)
        jac = prob.jacobian(ep, theta)
        res = prob.residuals(ep, theta)
        # (4.2) is written for the errors left: eq. 1 as -J z = e, eqs. 2-3 as J z = -e
        sign = np.array([-1.0, 1.0, 1.0])
        np.testing.assert_allclose(b, -sign * res, rtol=1e-9, atol=1e-25)
        for q in (0, 2):
            rel = np.abs(a[:, q] - sign[q] * jac[:, q]).max() / np.abs(jac[:, q]).max()
            assert rel < 1e-9
        gap = np.abs(a[:, 1] - jac[:, 1]).max() / np.abs(jac[:, 1]).max()
        assert (gap < 1e-5) if close else (gap > 1e-2)


def test_lsq_recovers_truth_from_noise_free_data(short):
    prob, ep, truth = setup(short, every=1)
    res = solve_lsq(prob, ep)
    np.testing.assert_allclose(res.theta[:3], truth[:3], atol=1e-12)
    np.testing.assert_allclose(res.theta[3:], truth[3:], atol=1e-10)
    assert res.condition_number < 100


def test_piecewise_complete_converges_and_literal_42_stalls_far_away(short):
    prob, ep, truth = setup(short, every=12)
    good = PiecewiseSolver(prob, [6.0, 12.0])
    good.add(ep)
    res = good.finish(ep)
    np.testing.assert_allclose(res.theta[3:], truth[3:], atol=1e-9)
    literal = PiecewiseSolver(prob, [6.0, 12.0], complete=False, max_refinements=10)
    literal.add(ep)
    # the stalled estimate is far off, and finish() refuses it rather than report it
    with pytest.raises(ConvergenceError, match="local minimum"):
        literal.finish(ep)
    assert np.abs(literal.theta[3:] - truth[3:]).max() > 1e-4
    # ... but from near the solution the paper's own equations converge too
    near = PiecewiseSolver(prob, [6.0, 12.0], complete=False)
    near.theta = truth * (1 + 1e-3)
    near.add(ep)
    np.testing.assert_allclose(near.finish(ep).theta[3:], truth[3:], atol=1e-9)


@pytest.mark.slow
def test_ill_conditioned_system_is_refused():
    rec = paper_record(6.0, seed=1, noise=0.0, amplitude=(0, 0, 0))  # no swinging
    prob, ep, _ = setup(rec)
    with pytest.raises(IllConditionedError, match="ill-conditioned .*condition number"):
        solve_lsq(prob, ep)
    with pytest.raises(IllConditionedError, match="too short"):
        solve_lsq(prob, ep.select(slice(0, 1)))


def test_extra_unknowns_absorb_an_unknown_anomaly():
    u = np.array([[2e-10, -1e-10, 3e-10], [-1e-10, -3e-10, 2e-10], [3e-10, 2e-10, 1e-10]])
    rec = paper_record(30.0, seed=2, noise=0.0, anomaly=u)
    normal = rec.config.t_normal
    prob, ep, truth = setup(rec, extra=False, t_j=normal)
    blind = solve_lsq(prob, ep)
    prob2, ep2, _ = setup(rec, extra=True, t_j=normal)
    absorbed = solve_lsq(prob2, ep2)
    err_blind = np.abs(blind.theta[3:6] - truth[3:]).max()
    err_abs = np.abs(absorbed.theta[3:6] - truth[3:]).max()
    assert err_abs < 1e-10 < err_blind
    # k2, k3 are the anomaly's invariant offsets
    from gradnav.model.tensor import invariants

    inv_full, inv_normal = invariants(normal + u), invariants(normal)
    nrm = np.linalg.norm(normal)
    np.testing.assert_allclose(absorbed.theta[-2:], [(inv_full[1] - inv_normal[1]) / nrm,
                                                     (inv_full[2] - inv_normal[2]) / nrm**2],
                               rtol=1e-4)


@pytest.fixture(scope="module")
def noisy40():
    return paper_record(40.0, seed=11, noise=1e-10)


def test_piecewise_result_is_the_minimum_of_its_last_segment_alone(noisy40):
    """Issue 10, item 6: the paper's scheme itself is why it trails a global fit.

    Its refined estimate is the least-squares minimum of the last segment's epochs (a
    fit there from it does not move, its Gauss–Newton step is zero) and not of all
    epochs; carrying the earlier segments' normal equations (``accumulate``) gives
    the global fit. (150 s, seed 11 of the §7 scenario: rho 6.9e-9 m literal, 8.1e-10 m
    accumulated = global; vertical 1.8" -> 1.2", azimuth 31' -> 25': the rest is the
    averaging of single-epoch eigenvectors.)
    """
    prob, ep, truth = setup(noisy40, every=12)
    bounds = [4.0, 12.0, 40.0]
    lit = PiecewiseSolver(prob, bounds)
    lit.add(ep)
    th_lit = lit.finish(ep).theta
    last = ep.select(ep.t > 12.0 + 1e-9)
    sc = prob.scale
    a, b = lit.rows(last, th_lit)
    assert np.abs(np.linalg.lstsq(a, b, rcond=None)[0]).max() < 1e-6  # scaled units
    th_last = solve_lsq(prob, last, theta0=th_lit).theta
    np.testing.assert_allclose(th_last / sc, th_lit / sc, atol=1e-5)
    th_glob = solve_lsq(prob, ep, theta0=th_lit).theta
    assert np.abs(th_glob - th_lit)[3:].max() > 1e-10  # a different minimum
    acc = PiecewiseSolver(prob, bounds, accumulate=True)
    acc.add(ep)
    th_acc = acc.finish(ep).theta
    # recursive least squares: the accumulated estimate is the global fit (to its
    # linearization's second order)
    np.testing.assert_allclose(th_acc / sc, th_glob / sc, atol=2e-3)
    cost = [float(np.sum(prob.residuals(ep, th) ** 2)) for th in (th_lit, th_acc)]
    assert cost[1] < cost[0]
