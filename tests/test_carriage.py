"""A moving pivot: carriage laws, the field at the moving point, the truth of the pivot."""

import mujoco
import numpy as np
import pytest
from _support import ROOT

from testbed.world import scenario
from testbed.world.motions import CARRIAGES, Manoeuvre, Still, Waves
from testbed.world.simulation import scenario_field, simulate
from testbed.world.truth import mat_ij

HEAVE = ROOT / "models" / "paper1993_heave.xml"
VEHICLE = ROOT / "models" / "vehicle.xml"
PAPER = ROOT / "models" / "paper1993.xml"


def test_built_in_carriages_are_registered_through_entry_points():
    assert {"none", "waves", "manoeuvre"} <= set(CARRIAGES.names())
    assert CARRIAGES.get("none") is Still and CARRIAGES.get("waves") is Waves
    assert CARRIAGES.get("manoeuvre") is Manoeuvre


def _pivot_by_differences(law, t, u):
    # Independent of pivot_track: the inertial position R(t) p_J(t) differentiated by
    # an eighth-order central stencil (step 1e-2 s: truncation ~1e-14, rounding ~1e-13).
    h = 1e-2
    k = np.arange(-4, 5)
    d1 = np.array([1 / 280, -4 / 105, 1 / 5, -4 / 5, 0, 4 / 5, -1 / 5, 4 / 105, -1 / 280]) / h
    d2 = np.array([-1 / 560, 8 / 315, -1 / 5, 8 / 5, -205 / 72, 8 / 5, -1 / 5, 8 / 315,
                   -1 / 560]) / h**2
    pos = lambda tt: np.einsum("nij,nj->ni", mat_ij(u, tt), law.translation(tt)[0])  # noqa: E731
    stack = np.stack([pos(t + kk * h) for kk in k])  # (9, n, 3)
    return pos(t), np.einsum("k,kni->ni", d1, stack), np.einsum("k,kni->ni", d2, stack)


@pytest.mark.slow
@pytest.mark.parametrize("model", [HEAVE, VEHICLE], ids=lambda p: p.stem)
def test_the_pivot_truth_is_the_carriage_law_in_inertial_space(model):
    run = simulate(model, duration=12.0, seed=2, ideal=True)
    sc = scenario.load(model)
    law = CARRIAGES.get(sc["carriage"])(sc.params)
    u = scenario_field(sc, 2).earth_rate
    tr = run.truth
    pos, vel, acc = _pivot_by_differences(law, tr["t"], u)
    # The Earth's rotation is in (the Coriolis term 2 u x v is ~1e-4 m/s^2 here).
    assert np.abs(acc - np.einsum("nij,nj->ni", mat_ij(u, tr["t"]),
                                  law.translation(tr["t"])[2])).max() > 1e-5
    # Prescribed slides are the law exactly; the dynamics' RK4 integrates the slides from
    # their prescribed acceleration (2 ms steps: ~1e-9 m after 12 s).
    tol = 1e-12 if "sine" in model.read_text() else 1e-8
    np.testing.assert_allclose(tr["pivot_pos"], pos, rtol=0, atol=tol)
    np.testing.assert_allclose(tr["pivot_vel"], vel, rtol=0, atol=max(tol, 1e-11))
    np.testing.assert_allclose(tr["pivot_acc"], acc, rtol=0, atol=1e-10)


def _body_point_force(tr, fld, r_body, t):
    """Specific force at a body point in body axes, from the truth alone, (n, 3).

    a = a_O + alpha x r + w x (w x r) in the world frame (w, alpha = R omega, R omega_dot
    for absolute rates); the field is linear about the fixed O_0 at the point's true
    world position p_O + R r.
    """
    rot = mat_ij(fld.earth_rate, t)  # mat_ij: J to I
    m_ie = np.einsum("nij,njk->nik", rot, tr["mat_je"])
    r_w = np.einsum("nij,j->ni", m_ie, r_body)
    w = np.einsum("nij,nj->ni", m_ie, tr["omega"])
    alpha = np.einsum("nij,nj->ni", m_ie, tr["omega_dot"])
    a = tr["pivot_acc"] + np.cross(alpha, r_w) + np.cross(w, np.cross(w, r_w))
    t_i = np.einsum("nij,jk,nlk->nil", rot, fld.T_J, rot)
    g_i = np.einsum("nij,j->ni", rot, fld.gravity)
    f_w = a - g_i - np.einsum("nij,nj->ni", t_i, tr["pivot_pos"] + r_w)
    return np.einsum("nji,nj->ni", m_ie, f_w)


@pytest.mark.slow
@pytest.mark.parametrize("model", [HEAVE, VEHICLE], ids=lambda p: p.stem)
def test_newtonmeter_0_reads_the_specific_force_of_the_moving_point(model):
    run = simulate(model, duration=12.0, seed=3, ideal=True)
    tr = run.truth
    fld = scenario_field(scenario.load(model), 3)
    m = mujoco.MjModel.from_xml_path(str(model))
    ball = m.jnt_bodyid[m.joint("swing").id]
    for k, site in enumerate(scenario.SITES):
        # Site positions relative to the pivot, body axes (the ball joint at the body origin).
        r_body = m.site_pos[m.site(site).id] - m.jnt_pos[m.joint("swing").id]
        assert m.site_bodyid[m.site(site).id] == ball
        want = _body_point_force(tr, fld, r_body, tr["t"])
        got = run.specific_force[:, k]
        assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()
    # The gradient over the carriage's travel is in the readings: metres times T_uu,
    # about 3e-6 m/s^2 per metre, far above the 1e-12 agreement.
    travel = np.abs(np.einsum("ij,nj->ni", fld.T_J, tr["pivot_pos"])).max()
    assert travel > 1e-6


def test_a_heaving_carriage_changes_newtonmeter_0_only():
    # The same rotation with and without the carriage: differences (N) agree to the
    # readings' rounding, a_0 differs by the pivot's acceleration (~0.7 m/s^2).
    heave = simulate(HEAVE, duration=10.0, seed=4, ideal=True)
    fixed = simulate(PAPER, duration=10.0, seed=4, ideal=True)
    np.testing.assert_array_equal(heave.truth["mat_je"], fixed.truth["mat_je"])
    diff = lambda r: r.specific_force[:, 1:] - r.specific_force[:, :1]  # noqa: E731
    assert np.abs(diff(heave) - diff(fixed)).max() <= 1e-13
    assert np.abs(heave.specific_force[:, 0] - fixed.specific_force[:, 0]).max() > 0.5


@pytest.mark.slow
def test_the_body_swings_under_the_vehicle_s_inertial_load():
    # Euler's equation about the accelerating pivot O, body axes, from the truth alone:
    # I_O w' + w x I_O w = m r_c x R'(g - a_O) - d w (d: the ball's damping). Without
    # the carriage's load (-m r_c x R' a_O) it fails by ~m |r_c| 1 m/s^2.
    run = simulate(VEHICLE, duration=12.0, seed=5, ideal=True)
    tr = run.truth
    m = mujoco.MjModel.from_xml_path(str(VEHICLE))
    body = m.body("hull").id
    mass, r_c = m.body_mass[body], m.body_ipos[body]
    assert np.allclose(m.body_iquat[body], [1, 0, 0, 0])  # principal axes = body axes
    i_o = np.diag(m.body_inertia[body]) + mass * (r_c @ r_c * np.eye(3) - np.outer(r_c, r_c))
    u = scenario_field(scenario.load(VEHICLE), 5).earth_rate
    m_ie = np.einsum("nij,njk->nik", mat_ij(u, tr["t"]), tr["mat_je"])
    load = np.einsum("nji,nj->ni", m_ie, m.opt.gravity - tr["pivot_acc"])
    w, wd = tr["omega"], tr["omega_dot"]
    torque = mass * np.cross(r_c, load) - m.dof_damping[m.joint("swing").dofadr[0]] * w
    lhs = wd @ i_o.T + np.cross(w, w @ i_o.T)
    scale = np.abs(torque).max()
    assert np.abs(lhs - torque).max() <= 1e-10 * scale
    unloaded = mass * np.cross(r_c, np.einsum("nji,j->ni", m_ie, m.opt.gravity))
    assert np.abs(lhs - unloaded + m.dof_damping[m.joint("swing").dofadr[0]] * w).max() \
        > 0.05 * scale


def test_a_carriage_needs_its_slides_and_a_law_must_ride_it(tmp_path):
    text = PAPER.read_text()
    bad = tmp_path / "bad.xml"
    bad.write_text(text.replace('<text name="gradnav/motion" data="sine"/>',
                                '<text name="gradnav/motion" data="sine"/>'
                                '<text name="gradnav/carriage" data="waves"/>'
                                '<numeric name="gradnav/wave_amplitude_m" data="1 1 1"/>'
                                '<numeric name="gradnav/wave_period_s" data="9 9 9"/>'))
    with pytest.raises(scenario.ScenarioError, match="three slide joints"):
        scenario.load(bad)
    with pytest.raises(scenario.ScenarioError, match="no slide joint"):
        scenario.load(HEAVE, {"carriage": "none"})
    with pytest.raises(scenario.ScenarioError, match="carriage law 'ship'.*registered are"):
        scenario.load(HEAVE, {"carriage": "ship"})
    with pytest.raises(scenario.ScenarioError, match="wave_period_s.*required"):
        scenario.load(_without(tmp_path, HEAVE,
                               '<numeric name="gradnav/wave_period_s" data="14 12 9"/>'))
    rotated = _without(tmp_path, HEAVE, '<joint name="surge" type="slide" axis="0 1 0"/>',
                       '<joint name="surge" type="slide" axis="0 0.6 0.8"/>')
    with pytest.raises(scenario.ScenarioError, match="slides must run along x, y and z"):
        simulate(rotated, duration=1.0)


def test_the_compass_hint_is_the_start_attitude_turned_about_the_vertical():
    from scipy.spatial.transform import Rotation

    run = simulate(HEAVE, duration=1.0, seed=6)
    hint = np.asarray(run.nav["estimate"]["hint_mat_je"])
    turn = Rotation.from_matrix(hint @ run.truth["mat_je"][0].T)
    np.testing.assert_allclose(turn.as_rotvec(), [0, 0, np.radians(10.0)], atol=1e-12)
    with pytest.raises(scenario.ScenarioError, match="hint_heading_error_deg.*at most 1"):
        scenario.load(HEAVE, {"hint_heading_error_deg": [1.0, 2.0]})


def _without(tmp_path, model, old, new=""):
    text = model.read_text()
    assert old in text
    out = tmp_path / f"edit{abs(hash((old, new)))}.xml"
    out.write_text(text.replace(old, new))
    return out


@pytest.mark.slow
def test_the_heaving_carriage_navigates_as_well_as_the_fixed_pivot():
    # Issue 10's acceptance, on two seeds (benchmarks/moving_pivot.py runs ten: the
    # medians agree to 0.3%): the same seed draws the same noise and rotation, so each
    # seed's errors on the heaving carriage must lie within 1.5x the fixed pivot's.
    # The differences do not see the carriage; the branch comes from the compass hint.
    from gradnav.estimation.navconfig import from_dict
    from gradnav.estimation.navigator import Navigator

    def errors(model, seed):
        run = simulate(model, seed=seed)
        nav = Navigator(from_dict(run.nav, model.stem))
        nav.push_many(run.t, run.specific_force)
        res = nav.result()
        assert not res.refused, res.refused
        return res.errors(run.truth)

    for seed in (0, 1):
        fixed, heave = errors(PAPER, seed), errors(HEAVE, seed)
        for method in ("smoothed", "whole_record", "paper"):
            for key in ("vertical_arcsec", "azimuth_arcmin"):
                assert abs(heave[method][key]) <= 1.5 * abs(fixed[method][key]), (method, key)
        assert heave["smoothed"]["vertical_arcsec"] < 0.3
