import numpy as np
import pytest

from gradnav.model.quadrature import OnlineIntegrator, integrate, partial_weights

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


@pytest.mark.parametrize("order", [6, 8])
def test_bridge_converges_at_the_order_of_its_degree(order):
    """A gap of 3 samples, degree 2s + 1 through 2s + 2 nodes a side (noise-free).

    The prediction error of a degree-p fit over a window of width W = (g + 2L) h is
    O(W^(p+1)), integrated over the gap's g h: O(h^(p+2)) for g, L fixed, h -> 0.
    """
    from gradnav.model.quadrature import bridge_nodes, half_width, prediction_weights

    s = half_width(order)
    p, g = 2 * s + 1, 3
    big = bridge_nodes(s, g)
    errs = []
    for h in (0.2, 0.1, 0.05):
        miss = np.arange(g)
        known = np.r_[np.arange(-big, 0), np.arange(g, g + big)]
        w = prediction_weights(known, miss, p)
        fill = w @ wdot(known * h)
        errs.append(np.abs(h * np.sum(fill - wdot(miss * h), axis=0)).max())
    rates = np.log2(np.array(errs[:-1]) / errs[1:])
    assert np.all(np.abs(rates - (p + 2)) < 0.4), rates


def test_bridge_exact_for_its_degree_and_estimates_its_error():
    from gradnav.model.quadrature import bridge, bridge_nodes, prediction_weights

    h, g = 0.01, 30
    big = bridge_nodes(2, g)
    known = np.r_[np.arange(1000 - big, 1000), np.arange(1000 + g, 1000 + g + big)]
    miss = np.arange(1000, 1000 + g)
    poly = np.polynomial.Polynomial([0.3, -0.2, 0.1, 0.05, -0.02, 0.01])  # degree 5
    tk = known * h
    y = np.stack([poly(tk)] * 3, 1)
    fill, info = bridge(known, y, miss, h, 6)
    # Exact in exact arithmetic (degree >= 5); in float64 the least-squares prediction
    # P y errs by about eps cond(V) |P| |y| (V the Legendre Vandermonde matrix it solves,
    # the values ~1e3): that, with a factor 4, is the tolerance.
    c, w = 0.5 * (known.min() + known.max()), 0.5 * (known.max() - known.min())
    cond = np.linalg.cond(np.polynomial.legendre.legvander((known - c) / w, info.degree))
    p = prediction_weights(known, miss, info.degree)
    tol = 4 * np.finfo(float).eps * cond * (np.abs(p) @ np.abs(y[:, 0]))
    assert np.all(np.abs(fill[:, 0] - poly(miss * h)) <= tol)
    # §7-like rates with the reading noise of omega_dot* (1.4e-10 s^-2): over 40 draws
    # the estimate is the actual error's standard deviation (noise dominates at g = 30)
    rng = np.random.default_rng(3)
    ratio = []
    for _ in range(40):
        ph = rng.uniform(0, 2 * np.pi)
        tt = np.arange(1000 + g + big + 1) * h
        y = np.stack([0.3 * np.cos(tt + ph), 0.0093 * np.cos(0.31 * tt),
                      0.09 * np.cos(2 * tt + ph)], 1)
        y += 1.4e-10 * rng.standard_normal(y.shape)
        fill, info = bridge(known, y[known], miss, h, 6)
        ok = y.copy()
        ok[miss] = fill
        actual = np.abs(integrate(ok, h, np.zeros(3))[-1] - integrate(y, h, np.zeros(3))[-1])
        ratio.append(actual / info.added_error)
        assert info.degree in (5, 7, 9, 11) and not info.one_sided
    rms = np.sqrt(np.mean(np.square(ratio)))
    assert 0.6 < rms < 1.4 and np.max(ratio) < 4, (rms, np.max(ratio))
    assert info.added_error.max() < 1e-10  # below the walk of omega* over 150 s (1.2e-10)
