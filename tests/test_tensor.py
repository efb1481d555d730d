import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gradnav.earth import normal_tensor_71
from gradnav.model.tensor import (
    cofactors,
    differences,
    invariants,
    n_matrix,
    omega_dot_star,
    skew,
    tensor_estimate,
    vee,
)

T_J = normal_tensor_71(0.825, 5.0)


def random_sym(rng, trace_free=True):
    a = rng.normal(size=(3, 3)) * 1e-6
    a = a + a.T
    if trace_free:
        a -= np.trace(a) / 3 * np.eye(3)
    return a


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_invariants_are_basis_independent(seed):
    rng = np.random.default_rng(seed)
    t = random_sym(rng, trace_free=False)
    c = Rotation.random(random_state=seed).as_matrix()
    np.testing.assert_allclose(invariants(c.T @ t @ c), invariants(t), rtol=1e-9,
                               atol=1e-30)


def test_invariants_match_definitions():
    rng = np.random.default_rng(3)
    t = random_sym(rng, trace_free=False)
    minors = (t[0, 0] * t[1, 1] + t[0, 0] * t[2, 2] + t[1, 1] * t[2, 2]
              - t[0, 1] ** 2 - t[0, 2] ** 2 - t[1, 2] ** 2)
    # characteristic polynomial: det(l - T) = l^3 + I1 l^2 + I2 l + I3
    lam = np.linalg.eigvalsh(t)
    np.testing.assert_allclose(invariants(t), [-lam.sum(), minors, -np.prod(lam)], rtol=1e-12)
    np.testing.assert_allclose(np.poly(t)[1:], invariants(t), rtol=1e-12)
    assert abs(invariants(T_J)[0]) < 1e-20  # Laplace


def test_cofactors_are_det_times_inverse():
    t = random_sym(np.random.default_rng(4), trace_free=False)
    np.testing.assert_allclose(cofactors(t), np.linalg.det(t) * np.linalg.inv(t).T, rtol=1e-12)


def test_skew_vee():
    v = np.random.default_rng(5).normal(size=(7, 3))
    p = np.random.default_rng(6).normal(size=3)
    np.testing.assert_allclose(skew(v) @ p, np.cross(v, p))
    np.testing.assert_allclose(vee(skew(v)), v)


def test_n_satisfies_31_and_t_estimate_recovers_t_e():
    # readings of the world's formula at four body points, exact rates
    rng = np.random.default_rng(7)
    c = Rotation.random(random_state=7).as_matrix()
    w, wd = rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.3
    t_e = c.T @ T_J @ c
    k = skew(wd) + skew(w) @ skew(w) - t_e
    rho = np.array([1.0, 0.9, 1.1])
    p = np.array([0.1, -0.2, -0.7]) + np.vstack([np.zeros(3), np.diag(rho)])
    f = (p @ k.T + 9.8 * c[2])[None]
    n = n_matrix(f, rho)[0]
    np.testing.assert_allclose(n, k, atol=1e-15)
    np.testing.assert_allclose(omega_dot_star(n), wd, atol=1e-15)
    np.testing.assert_allclose(tensor_estimate(n, w), t_e, atol=1e-15)
    np.testing.assert_allclose(differences(f)[0][:, 1], f[0, 2] - f[0, 0])


def test_bad_readings():
    import pytest

    with pytest.raises(ValueError, match=r"shape \(n, 4, 3\)"):
        n_matrix(np.zeros((3, 3, 3)), np.ones(3))
    with pytest.raises(ValueError, match="NaN"):
        n_matrix(np.full((2, 4, 3), np.nan), np.ones(3))
    with pytest.raises(ValueError, match="3 positive lengths"):
        n_matrix(np.zeros((2, 4, 3)), [1, 0, 1])
