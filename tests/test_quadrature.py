import numpy as np
import pytest

from gradnav.quadrature import OnlineIntegrator, integrate, partial_weights

NU = np.array([1.0, 0.31, 0.62])


def wdot(t):
    return NU * np.cos(np.outer(t, NU))


def w_exact(t):
    return np.sin(np.outer(t, NU))


def test_boole_and_seven_point_weights():
    np.testing.assert_allclose(partial_weights(2)[-1], np.array([14, 64, 24, 64, 14]) / 45)
    np.testing.assert_allclose(partial_weights(3)[-1],
                               np.array([41, 216, 27, 272, 27, 216, 41]) / 140)


@pytest.mark.parametrize("order", [6, 8])
def test_exact_for_polynomials_of_degree_2s_plus_1(order):
    s = (order - 2) // 2
    rng = np.random.default_rng(order)
    coef = rng.normal(size=2 * s + 2)  # integral is a polynomial of degree 2s+1
    h = 0.1
    t = np.arange(37) * h
    y = np.polynomial.polynomial.polyval(t, coef)
    dy = np.polynomial.polynomial.polyval(t, np.polynomial.polynomial.polyder(coef))
    got = integrate(dy[:, None], h, y[:1], order)[:, 0]
    np.testing.assert_allclose(got, y, rtol=0, atol=1e-14 * np.abs(y).max())


@pytest.mark.parametrize("order", [6, 8])
def test_global_convergence_order(order):
    errs = []
    for h in (0.2, 0.1, 0.05):
        t = np.arange(int(round(12 / h)) + 1) * h
        errs.append(np.abs(integrate(wdot(t), h, np.zeros(3), order) - w_exact(t)).max())
    rates = np.log2(np.array(errs[:-1]) / errs[1:])
    assert np.all(np.abs(rates - order) < 0.3), rates


@pytest.mark.parametrize("order", [6, 8])
@pytest.mark.parametrize("n", [25, 27, 30])  # whole blocks and tails of every length
def test_online_equals_offline_bitwise(order, n):
    h = 0.05
    t = np.arange(n) * h
    offline = integrate(wdot(t), h, np.ones(3), order)
    one = OnlineIntegrator(np.ones(3), h, order)
    got = [one.push(x) for x in wdot(t)] + [one.flush()]
    chunks = OnlineIntegrator(np.ones(3), h, order)
    got2 = [chunks.push_many(wdot(t)[:7]), chunks.push_many(wdot(t)[7:]), chunks.flush()]
    np.testing.assert_array_equal(np.concatenate(got), offline)
    np.testing.assert_array_equal(np.concatenate(got2), offline)


def test_bad_input():
    with pytest.raises(ValueError, match="order must be 6 or 8"):
        integrate(np.zeros((10, 3)), 0.1, np.zeros(3), 4)
    with pytest.raises(ValueError, match="at least 5 samples"):
        integrate(np.zeros((4, 3)), 0.1, np.zeros(3), 6)
    with pytest.raises(ValueError, match="y0 must have shape"):
        integrate(np.zeros((10, 3)), 0.1, np.zeros(2), 6)
    with pytest.raises(ValueError, match="sample step must be positive"):
        OnlineIntegrator(np.zeros(3), 0.0)
