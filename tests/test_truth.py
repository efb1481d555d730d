"""Truth trajectories: RK4 order, agreement with finer integration, exact rotations."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from testbed.world.truth import ConstantMotion, SineMotion, integrate_attitude, mat_ij

PAPER = SineMotion(np.array([0.3, 0.03, 0.015]), np.array([1.0, 0.31, 0.31]))


def test_rk4_is_fourth_order():
    t = np.arange(101) * 0.1  # coarse samples so truncation dominates rounding
    q0 = Rotation.from_euler("ZY", [60, 5], degrees=True).as_quat(scalar_first=True)
    ref = integrate_attitude(PAPER, q0, t, substeps=64)
    errs = []
    for sub in (1, 2, 4):
        q = integrate_attitude(PAPER, q0, t, substeps=sub)
        errs.append(np.abs(q - ref).max())
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 13) & (ratios < 19)), ratios  # 2^4 = 16


@pytest.mark.slow
def test_default_steps_agree_with_finer_over_the_paper_run():
    t = np.arange(15001) * 0.01
    q0 = np.array([1.0, 0, 0, 0])
    a = integrate_attitude(PAPER, q0, t)
    b = integrate_attitude(PAPER, q0, t, substeps=40)
    assert np.abs(a - b).max() < 3e-13


def test_constant_rate_is_an_exact_rotation():
    w = np.array([1e-3, -2e-3, 4e-4])
    t = np.arange(1001) * 0.01
    q = integrate_attitude(ConstantMotion(w), np.array([1.0, 0, 0, 0]), t)
    exact = Rotation.from_rotvec(np.outer(t, w)).as_quat(scalar_first=True)
    np.testing.assert_allclose(q, exact, atol=1e-14)


def test_mat_ij_turns_about_the_earth_axis():
    u = 7.292115e-5 * np.array([0.0, np.cos(0.825), np.sin(0.825)])
    m = mat_ij(u, np.array([0.0, 3600.0]))
    np.testing.assert_allclose(m[0], np.eye(3), atol=0)
    np.testing.assert_allclose(m[1] @ u, u, atol=1e-20)
    assert np.degrees(np.arccos((np.trace(m[1]) - 1) / 2)) == pytest.approx(15.041, abs=1e-3)
