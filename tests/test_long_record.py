"""Long records (issue 19): the walk of omega* integrated into attitude, and its sigma.

The smoothed fit's Psi is integrated from omega*, whose noise-driven walk W turns it by
``eps(t) = int Psi W dt`` (a double integral of the readings' noise: ~T^1.5). Left out,
it was 0.72" of the 0.78" vertical error of a 1 h record against a sigma of 0.015"
(:mod:`gradnav.estimation.walkattitude`).
"""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from synth import paper_record

from gradnav.attitude import ARCSEC, up_rotation_arcmin, vertical_error_arcsec
from gradnav.estimation.navigator import Navigator
from gradnav.estimation.walkattitude import WalkAttitudeSRIF
from gradnav.live.online import OnlineNavigator
from gradnav.model.orientation import earth_increment


def _dense(rows, s, psi, prior, now):
    """The same least squares with e substituted: e_k = sum_m c_km Psi_m w_m (lstsq)."""
    n, e, ncol = rows.shape
    p = ncol - 7
    nw = 3 * (n - 1)
    # e_k as a linear map of w_1..w_(n-1): trapezoid, w_0 = 0
    emap = np.zeros((n, 3, nw))
    for k in range(1, n):
        emap[k] = emap[k - 1]
        for j, wt in ((k - 1, 0.5), (k, 0.5)):
            if j:
                emap[k][:, 3 * (j - 1):3 * j] += wt * psi[j]
    a, b = [], []
    for k in range(n):
        for i in range(e):
            row = np.zeros(nw + p)
            if k:
                row[3 * (k - 1):3 * k] = rows[k, i, :3]
            row[:nw] += rows[k, i, 3:6] @ emap[k]
            row[nw:] = rows[k, i, 6:6 + p]
            a.append(row)
            b.append(rows[k, i, -1])
    for k in range(n - 1):
        d = np.zeros((3, nw + p))
        d[:, 3 * k:3 * k + 3] = s
        if k:
            d[:, 3 * (k - 1):3 * k] = -s
        a.extend(d)
        b.extend(np.zeros(3))
    sp = np.sqrt(prior)
    for i in range(p):
        row = np.zeros(nw + p)
        row[nw + i] = sp[i]
        a.append(row)
        b.append(-sp[i] * now[i])
    a, b = np.array(a), np.array(b)
    x = np.linalg.lstsq(a, b, rcond=None)[0]
    cov = np.linalg.inv(a.T @ a)
    # the end state (w_n, e_n, theta) as a linear map of x
    lmap = np.zeros((6 + p, nw + p))
    lmap[:3, nw - 3:nw] = np.eye(3)
    lmap[3:6, :nw] = emap[-1]
    lmap[6:, nw:] = np.eye(p)
    return lmap @ x, lmap @ cov @ lmap.T


def test_walk_attitude_srif_equals_dense_least_squares():
    rng = np.random.default_rng(3)
    n, e, p = 25, 4, 5
    rows = rng.normal(size=(n, e, 6 + p + 1))
    psi = Rotation.random(n, random_state=4).as_matrix()
    q = rng.normal(size=(3, 3))
    s = np.linalg.cholesky(np.linalg.inv(q @ q.T + 0.5 * np.eye(3))).T
    prior = np.array([0.0, 0.5, 2.0, 0.0, 1.0])
    now = rng.normal(size=p)
    f = WalkAttitudeSRIF(p, prior, now)
    for k in range(n):
        f.update(rows[k], s if k else None, psi[k - 1] if k else None, psi[k])
    x, cov = f.solution()
    x_ref, cov_ref = _dense(rows, s, psi, prior, now)
    np.testing.assert_allclose(x, x_ref, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(cov, cov_ref, rtol=1e-7, atol=1e-10)


def _psi_end_error(res, rec):
    """Psi(t_end)'s share of the end error (vertical arcsec), and the fit's sigma."""
    m = res.methods["smoothed"]
    t = rec.t
    f_end = earth_increment(t[-1:], t[0], rec.config.earth_rate)[0]
    c_true = rec.truth["mat_je"]
    psi_e = m.mat_je_ref.T @ f_end.T @ m.mat_je
    # the estimate's Psi_end after the true C*: Psi's error alone
    mat = f_end @ c_true[0] @ psi_e
    return float(vertical_error_arcsec(mat, c_true[-1])), m.sigma["vertical_arcsec"]


@pytest.mark.slow
def test_psi_end_is_turned_back_by_the_walk_integral():
    """600 s: Psi_end's error was 0.6 sigma (the walk's integral, 0.023" at seed 3)."""
    rec = paper_record(600.0, seed=3)
    nav = Navigator(rec.config, ["whole_record", "smoothed"])
    nav.push_many(rec.t, rec.specific_force)
    res = nav.result()
    err, sig = _psi_end_error(res, rec)
    assert err < 0.05 * sig, f"Psi_end off by {err:.4f}\" (sigma {sig:.4f}\")"


@pytest.mark.slow
def test_long_record_sigma_covers_the_error():
    """1200 s, 4 seeds: the tilt's NEES (chi^2, 2 dof) averages ~1; it was ~20."""
    nees, z_az = [], []
    for seed in range(4):
        rec = paper_record(1200.0, seed=seed)
        nav = Navigator(rec.config, ["whole_record", "smoothed"])
        nav.push_many(rec.t, rec.specific_force)
        res = nav.result()
        m = res.methods["smoothed"]
        c_end = rec.truth["mat_je"][-1]
        e = Rotation.from_matrix(m.mat_je @ c_end.T).as_rotvec()
        sv, sa = m.sigma["vertical_arcsec"] * ARCSEC, m.sigma["azimuth_arcmin"] * np.pi / 10800
        # sigma_v^2 = var_E + var_N: |tilt|^2 / sigma_v^2 has mean 1 (a 2-dof NEES
        # would need the 2x2 covariance; this is its trace form)
        nees.append(float(e[0] ** 2 + e[1] ** 2) / sv**2)
        z_az.append(float(e[2] / sa))
    assert np.mean(nees) < 3.0, f"tilt |e|^2/sigma^2 per seed: {np.round(nees, 2)}"
    assert np.max(np.abs(z_az)) < 3.5, f"azimuth error/sigma per seed: {np.round(z_az, 2)}"


@pytest.fixture(scope="module")
def hour():
    """paper1993 as testbed simulate writes it, 3600 s, seed 3 (the issue's case: 50 sigma
    vertical for the smoothed fit, 26 sigma for the online navigator)."""
    from _support import ROOT

    from testbed.world.simulation import simulate

    rec = simulate(ROOT / "models" / "paper1993.xml", 3600.0, 3)
    return rec, rec.nav_config(), np.asarray(rec.truth["mat_je"])


@pytest.mark.slow
def test_an_hour_long_record_is_within_three_sigma(hour):
    """The smoothed fit's end attitude within 3 sigma, vertical and azimuth."""
    rec, cfg, c_true = hour
    nav = Navigator(cfg, ["whole_record", "smoothed"])
    nav.push_many(rec.t, rec.specific_force)
    m = nav.result().methods["smoothed"]
    v, az = _errors(m.mat_je, c_true[-1])
    assert v < 3 * m.sigma["vertical_arcsec"], (v, m.sigma)
    assert az < 3 * m.sigma["azimuth_arcmin"], (az, m.sigma)


@pytest.mark.slow
def test_an_hour_long_record_is_within_three_sigma_online(hour):
    """The online navigator's end attitude within 3 sigma, vertical and azimuth."""
    rec, cfg, c_true = hour
    online = OnlineNavigator(cfg)
    online.push_many(rec.t, rec.specific_force)
    online.finish()
    sig = online.sigma()
    v, az = _errors(online.mat_je, c_true[online.sample])
    assert v < 3 * sig["vertical_arcsec"], (v, sig)
    assert az < 3 * sig["azimuth_arcmin"], (az, sig)


def _errors(mat, c_true):
    """Vertical (arcsec) and the rotation about up (arcmin, what the sigma is of)."""
    return float(vertical_error_arcsec(mat, c_true)), float(abs(up_rotation_arcmin(mat, c_true)))
