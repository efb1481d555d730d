"""NavSolution: the angles it carries give back the attitude they came from."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gradnav.attitude import azimuth_error_arcmin, vertical_error_arcsec
from gradnav.solution import NavSolution, NavStatus


@pytest.mark.parametrize("seed", range(20))
def test_angles_round_trip_to_the_same_mat_je(seed):
    mat = Rotation.random(random_state=seed).as_matrix()
    sol = NavSolution.from_mat_je(7, NavStatus.NAVIGATING, mat)
    np.testing.assert_allclose(sol.mat_je, mat, atol=1e-14)
    assert vertical_error_arcsec(sol.mat_je, mat) < 1e-9
    assert abs(azimuth_error_arcmin(sol.mat_je, mat)) < 1e-9


def test_status_says_whether_the_angles_mean_anything():
    mat = np.eye(3)
    assert not NavSolution.from_mat_je(0, NavStatus.INITIALISING, mat).has_attitude
    assert not NavSolution.from_mat_je(0, NavStatus.FAULT, mat).has_attitude
    assert NavSolution.from_mat_je(0, NavStatus.DEGRADED, mat).has_attitude
    # body x along north: azimuth 0; the identity points body x east: azimuth 90
    assert NavSolution.from_mat_je(0, 2, mat).azimuth_deg == pytest.approx(90.0)
