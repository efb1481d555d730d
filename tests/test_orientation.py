"""(5.1)-(5.4): V'W in every branch, branch rules, F's sign, averaging."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from synth import paper_record

from gradnav.earth import earth_rate_j, normal_tensor_71
from gradnav.model.orientation import (
    BRANCH_SIGNS,
    average_rotations,
    branches,
    earth_increment,
    eigenframe,
    orthonormalize,
    resolve_branch,
)
from testbed.world.truth import mat_ij

T_J = normal_tensor_71(0.825, 5.0)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_vw_recovers_random_rotations_in_every_branch(seed):
    c = Rotation.random(random_state=seed).as_matrix()
    t_e = c.T @ T_J @ c
    cand = branches(T_J, t_e)
    err = [np.abs(x - c).max() for x in cand]
    assert min(err) < 1e-9
    # the four candidates are C turned by 180 deg about each principal axis of T_J
    _, v = eigenframe(T_J)
    for s in BRANCH_SIGNS:
        turned = v.T @ s @ v @ c
        assert min(np.abs(x - turned).max() for x in cand) < 1e-9
        np.testing.assert_allclose(turned.T @ T_J @ turned, t_e, atol=1e-15)


def test_eigenframe_is_proper_and_ordered():
    lam, v = eigenframe(T_J)
    assert np.all(np.diff(lam) > 0) and np.linalg.det(v) == pytest.approx(1.0)
    np.testing.assert_allclose(v @ T_J @ v.T, np.diag(lam), atol=1e-20)
    with pytest.raises(ValueError, match="repeated eigenvalue"):
        eigenframe(np.diag([1.0, 1.0, -2.0]))


def test_earth_increment_sign_against_truth():
    """C(t) = F(t, 0) C(0) Psi(t): F = mat_ij(t)' (dC/dt = C Phi(w) - Phi(u_J) C)."""
    u = earth_rate_j(0.825)
    t = np.array([0.0, 50.0, 150.0])
    np.testing.assert_allclose(earth_increment(t, 0.0, u), np.swapaxes(mat_ij(u, t), 1, 2),
                               atol=1e-15)
    f = earth_increment(t, 0.0, u)
    f_wrong = earth_increment(t, 0.0, -u)  # the OCR's F' = F Phi(u_J)
    assert np.abs(f_wrong - f).max() > 1e-3


def test_average_and_orthonormalize():
    rng = np.random.default_rng(0)
    c = Rotation.random(random_state=1)
    noisy = (Rotation.from_rotvec(rng.normal(size=(400, 3)) * 1e-3) * c).as_matrix()
    avg = average_rotations(noisy)
    assert (Rotation.from_matrix(avg) * c.inv()).magnitude() < 3e-4
    np.testing.assert_allclose(avg.T @ avg, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(orthonormalize(2.0 * c.as_matrix()), c.as_matrix(), atol=1e-14)


@pytest.fixture(scope="module")
def swing():
    rec = paper_record(8.0, seed=4, noise=0.0, arm_error=0.0)
    c = rec.truth["mat_je"]
    sub = np.arange(0, len(c), 12)
    u = earth_rate_j(0.825)
    f_mat = earth_increment(rec.t[sub], 0.0, u)
    psi = np.einsum("ji,njk->nik", c[0], np.swapaxes(f_mat, 1, 2) @ c[sub])  # C*' F' C
    t_e0 = c[0].T @ rec.config.t_j @ c[0]
    cand = branches(rec.config.t_j, t_e0)
    from gradnav.model.tensor import n_matrix

    n = n_matrix(rec.specific_force[sub], rec.config.arms_m)
    return cand, np.stack([f_mat, psi], 1), rec.specific_force[sub, 0], n, c[0]


def test_branch_from_up_and_fixed_point(swing):
    cand, prop, f0, n, c0 = swing
    dec = resolve_branch(cand, prop, f0, n)
    assert dec.rule == "up+fixed-point"
    np.testing.assert_allclose(cand[dec.index], c0, atol=1e-9)
    assert np.sum(dec.up_components > 0) == 2
    assert "a0 fixed-point rms" in dec.detail


def test_branch_from_hint_and_refusals(swing):
    cand, prop, f0, n, c0 = swing
    wrong = int(np.argmax([np.abs(x - c0).max() for x in cand]))
    hint = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix() @ cand[wrong]
    dec = resolve_branch(cand, prop, f0, n, hint=hint)
    assert dec.rule == "hint" and dec.index == wrong
    with pytest.raises(ValueError, match="cannot resolve the attitude branch: 0 of 4"):
        resolve_branch(cand, prop, np.zeros_like(f0), n)
    with pytest.raises(ValueError, match="differ by only"):
        resolve_branch(cand, prop, f0, n, min_ratio=np.inf)
