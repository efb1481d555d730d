"""The normal gravity-gradient field: (7.1), the exact ellipsoid field, anomalies, CLI."""

import json

import boule
import numpy as np
import pytest
from _support import run_cli

from gradnav import earth
from gradnav.earth import EOTVOS, normal_tensor_71
from testbed.world import field

LAT_PAPER = 0.825


def test_paper_values_at_spec_position():
    # SPEC §4: T_ee -1540.36, T_nn -1542.64, T_uu 3083.00, T_nu -5.49 E (GRS80).
    t = normal_tensor_71(LAT_PAPER, 5.0) / EOTVOS
    assert t[0, 0] == pytest.approx(-1540.36, abs=0.005)
    assert t[1, 1] == pytest.approx(-1542.64, abs=0.005)
    assert t[2, 2] == pytest.approx(3083.00, abs=0.005)
    assert t[1, 2] == pytest.approx(-5.49, abs=0.005)
    assert t[0, 1] == t[0, 2] == 0.0
    np.testing.assert_array_equal(t, t.T)


@pytest.mark.parametrize("lat_deg", [-60.0, 0.0, 20.0, 47.269, 70.0, 89.0])
@pytest.mark.parametrize("model", ["paper", "ellipsoid"])
def test_trace_is_zero(lat_deg, model):
    t = field.normal_tensor(np.radians(lat_deg), 5.0, model)
    # (7.1) is traceless up to rounding; the numerical Hessian to its noise level.
    tol = 4 * np.finfo(float).eps * np.abs(t).max() if model == "paper" else 1e-3 * EOTVOS
    assert abs(np.trace(t)) < tol
    np.testing.assert_allclose(t, t.T, atol=1e-6 * EOTVOS)


@pytest.mark.parametrize("ell", ["GRS80", "WGS84"])
@pytest.mark.parametrize("lat_deg", [-45.0, 0.0, 10.0, 30.0, 47.269, 60.0, 80.0, 90.0])
def test_paper_formula_agrees_with_exact_ellipsoid(lat_deg, ell):
    paper = field.normal_tensor(np.radians(lat_deg), 5.0, "paper", ell)
    exact = field.normal_tensor(np.radians(lat_deg), 5.0, "ellipsoid", ell)
    assert np.abs(paper - exact).max() < 0.5 * EOTVOS


@pytest.mark.parametrize("lat_deg", [0.0, 47.269, 75.0])
def test_exact_vertical_gradient_matches_boule_normal_gravity(lat_deg):
    # Independent oracle: boule's closed-form normal gravity (Li & Goetze) at two
    # heights. The gravity potential's Hessian W = V'' + centrifugal; in ENU the
    # centrifugal part is u^2 (I - e_z' e_z) rotated, giving W_uu = T_uu + u^2 cos^2(lat),
    # and W_uu = -d(gamma)/dh.
    ell = boule.GRS80
    lat = np.radians(lat_deg)
    dh = 4.0
    g = [ell.normal_gravity((None, lat_deg, 5.0 + s * dh), si_units=True) for s in (-1, 1)]
    w_uu = (g[0] - g[1]) / (2 * dh)
    t = field.normal_tensor(lat, 5.0, "ellipsoid")
    centrifugal_uu = ell.angular_velocity**2 * np.cos(lat) ** 2
    assert t[2, 2] + centrifugal_uu == pytest.approx(w_uu, abs=2e-3 * EOTVOS)


def test_exact_tensor_converges_in_the_stencil_step(monkeypatch):
    values = []
    for step in (6400.0, 12800.0, 25600.0):  # the stencil, not normal_tensor's cache
        monkeypatch.setattr(earth, "_STEP", step)
        values.append(earth.ellipsoid_tensor(LAT_PAPER, 5.0))
    assert np.abs(values[1] - values[2]).max() < field.ELLIPSOID_ACCURACY
    assert np.abs(values[0] - values[1]).max() < 2 * field.ELLIPSOID_ACCURACY


def test_exact_tensor_rounding_noise_is_within_its_stated_accuracy():
    # Moving the point by 1e-12 rad (6 um) changes the true tensor by ~1e-21 s^-2: what
    # changes is boule's rounding, amplified by the stencil.
    base = field.normal_tensor(LAT_PAPER, 5.0, "ellipsoid")
    noise = [np.abs(field.normal_tensor(LAT_PAPER + k * 1e-12, 5.0, "ellipsoid") - base).max()
             for k in range(1, 6)]
    assert 0 < max(noise) < field.ELLIPSOID_ACCURACY / 2


def test_random_anomaly_is_symmetric_traceless_and_bounded():
    rng = np.random.default_rng(3)
    draws = np.array([field.random_anomaly(3e-10, rng) for _ in range(2000)])
    np.testing.assert_array_equal(draws, draws.transpose(0, 2, 1))
    assert np.abs(np.trace(draws, axis1=1, axis2=2)).max() < 1e-25
    assert np.abs(draws).max() <= 3e-10
    # Off-diagonal entries uniform on [-3e-10, 3e-10]: mean 0, variance a^2/3.
    off = draws[:, 0, 1]
    assert abs(off.mean()) < 4 * 3e-10 / np.sqrt(3 * len(off))
    assert np.std(off) == pytest.approx(3e-10 / np.sqrt(3), rel=0.08)


def test_check_anomaly_rejects_a_trace():
    with pytest.raises(ValueError, match="trace 0"):
        field.check_anomaly(np.diag([1e-10, 0, 0]))


def test_gravity_points_down_with_deflection():
    arcsec = np.pi / 648000
    f = field.make_field(LAT_PAPER, 5.0, deflection=(3 * arcsec, -2 * arcsec))
    g = f.gravity / np.linalg.norm(f.gravity)
    # Positive xi puts the astronomic zenith north of the geodetic one, so gravity
    # (pointing down) gains a southward component; eta likewise east-west.
    assert g[1] == pytest.approx(-3 * arcsec, rel=1e-6)
    assert g[0] == pytest.approx(2 * arcsec, rel=1e-6)
    assert np.linalg.norm(f.gravity) == pytest.approx(9.80823571, abs=1e-7)


def test_cli_prints_the_contract_json():
    out = json.loads(run_cli("testbed", "field", "--latitude", "47.26901809829291",
                             "--height", "5").stdout)
    assert out["frame"] == "ENU" and out["units"] == "s^-2" and out["model"] == "paper"
    np.testing.assert_allclose(out["T_J"], normal_tensor_71(LAT_PAPER, 5.0), rtol=1e-15)
    out = json.loads(run_cli("testbed", "field", "--latitude", "47.26901809829291",
                             "--height", "5", "--model", "ellipsoid", "--ellipsoid",
                             "WGS84").stdout)
    np.testing.assert_allclose(
        out["T_J"], field.normal_tensor(LAT_PAPER, 5.0, "ellipsoid", "WGS84"), rtol=1e-12
    )


def test_cli_bad_latitude_is_one_line():
    proc = run_cli("testbed", "field", "--latitude", "123", "--height", "5", check=False)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert "--latitude" in proc.stderr and "123" in proc.stderr
