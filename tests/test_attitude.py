import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gradnav.attitude import (
    azimuth_error_arcmin,
    euler_from_mat_je,
    up_rotation_arcmin,
    vertical_error_arcsec,
)


def test_euler_against_scipy():
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b, c = rng.uniform(-170, 170), rng.uniform(-80, 80), rng.uniform(-170, 170)
        m = Rotation.from_euler("ZYX", [a, b, c], degrees=True).as_matrix()
        az, pitch, roll = euler_from_mat_je(m)
        assert az == pytest.approx((90 - a) % 360)
        assert pitch == pytest.approx(-b) and roll == pytest.approx(c)


def test_errors_of_known_perturbations():
    c = Rotation.from_euler("ZYX", [30, 4, -7], degrees=True)
    tilt = Rotation.from_rotvec(np.radians([3 / 3600, 4 / 3600, 0]))  # 5 arcsec about a horizontal
    yaw = Rotation.from_rotvec(np.radians([0, 0, -2 / 60]))  # heading +2 arcmin
    assert vertical_error_arcsec((tilt * c).as_matrix(), c.as_matrix()) == pytest.approx(5)
    assert up_rotation_arcmin((tilt * c).as_matrix(), c.as_matrix()) == pytest.approx(0, abs=1e-9)
    assert azimuth_error_arcmin((yaw * c).as_matrix(), c.as_matrix()) == pytest.approx(2)
    assert vertical_error_arcsec((yaw * c).as_matrix(), c.as_matrix()) == pytest.approx(0, abs=1e-9)
    az_est = euler_from_mat_je((yaw * c).as_matrix())[0]
    assert (az_est - euler_from_mat_je(c.as_matrix())[0]) * 60 == pytest.approx(2, rel=1e-3)


def test_bad_matrix():
    with pytest.raises(ValueError, match="not orthonormal"):
        euler_from_mat_je(np.ones((3, 3)))
    with pytest.raises(ValueError, match="reflection"):
        euler_from_mat_je(-np.eye(3))


def test_the_azimuth_error_is_the_heading_difference():
    # the issue's case: a 3' heading offset and a 40" roll offset at 5 deg of pitch; the
    # heading (body x's direction) does not see the roll, the rotation about up of
    # C_est C_true' sees sin(pitch) of it
    true = Rotation.from_euler("ZYX", [90 - 60, -5, 12], degrees=True).as_matrix()
    est = Rotation.from_euler("ZYX", [90 - 60 - 3 / 60, -5, 12 + 40 / 3600],
                              degrees=True).as_matrix()
    assert azimuth_error_arcmin(est, true) == pytest.approx(3.0, abs=1e-9)
    assert up_rotation_arcmin(est, true) == pytest.approx(
        3.0 - 40 / 60 * np.sin(np.radians(5)), abs=1e-6)
    # wrapped: 359.9 deg against 0.1 deg is -12'
    a = Rotation.from_euler("ZYX", [90 - 359.9, 0, 0], degrees=True).as_matrix()
    b = Rotation.from_euler("ZYX", [90 - 0.1, 0, 0], degrees=True).as_matrix()
    assert azimuth_error_arcmin(a, b) == pytest.approx(-12.0, abs=1e-9)


def test_heading_difference_to_first_order():
    # oracle: for dC = exp(Phi(e)) (e in ENU, small), heading difference =
    # -e_up + tan(pitch) (e_h . x_h), x_h the horizontal unit vector of body x
    rng = np.random.default_rng(4)
    for _ in range(50):
        c = Rotation.from_euler("ZYX", [rng.uniform(-180, 180), rng.uniform(-60, 60),
                                        rng.uniform(-180, 180)], degrees=True).as_matrix()
        e = rng.normal(0, 1e-6, 3)
        est = Rotation.from_rotvec(e).as_matrix() @ c
        x = c[:, 0]
        xh = x[:2] / np.hypot(*x[:2])
        pitch = np.arcsin(x[2])
        want = (-e[2] + np.tan(pitch) * (e[:2] @ xh)) * 180 / np.pi * 60
        assert azimuth_error_arcmin(est, c) == pytest.approx(want, rel=1e-4, abs=1e-9)
        assert up_rotation_arcmin(est, c) == pytest.approx(-e[2] * 180 / np.pi * 60,
                                                           rel=1e-4)
