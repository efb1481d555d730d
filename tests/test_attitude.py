import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gradnav.attitude import azimuth_error_arcmin, euler_from_mat_je, vertical_error_arcsec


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
    assert azimuth_error_arcmin((tilt * c).as_matrix(), c.as_matrix()) == pytest.approx(0, abs=1e-6)
    assert azimuth_error_arcmin((yaw * c).as_matrix(), c.as_matrix()) == pytest.approx(2)
    assert vertical_error_arcsec((yaw * c).as_matrix(), c.as_matrix()) == pytest.approx(0, abs=1e-9)
    az_est = euler_from_mat_je((yaw * c).as_matrix())[0]
    assert (az_est - euler_from_mat_je(c.as_matrix())[0]) * 60 == pytest.approx(2, rel=1e-3)


def test_bad_matrix():
    with pytest.raises(ValueError, match="not orthonormal"):
        euler_from_mat_je(np.ones((3, 3)))
    with pytest.raises(ValueError, match="reflection"):
        euler_from_mat_je(-np.eye(3))
