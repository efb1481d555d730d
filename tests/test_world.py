"""The simulated world: plugin readings satisfy (3.1), Earth-fixed bodies, outputs."""

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest
from _support import MODELS, ROOT, phi, run_cli

from testbed import plugin
from testbed.world import field, scenario
from testbed.world.field import make_field
from testbed.world.simulation import plugin_config, scenario_field, simulate
from testbed.world.truth import mat_ij

PAPER = ROOT / "models" / "paper1993.xml"


def newton_tensor(readings: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """N = [n1 n2 n3], n_i = (a_i - a_0)/rho_i, shape (n, 3, 3)."""
    return np.stack([(readings[:, i] - readings[:, 0]) / rho[i - 1] for i in (1, 2, 3)], -1)


@pytest.mark.slow
@pytest.mark.parametrize("model", [m.stem for m in MODELS])
def test_ideal_readings_satisfy_3_1(model, ideal_runs):
    # (3.1) with the truth: N = Phi(omega_dot) + Phi(omega)^2 - T_E, T_E = C' T_J C.
    d = ideal_runs[model]
    r = np.load(d / "readings.npz")
    tr = np.load(d / "truth.npz")
    n = newton_tensor(r["specific_force"], tr["rho"])
    c = tr["mat_je"]
    t_e = np.einsum("nji,jk,nkl->nil", c, tr["T_J"], c)
    w = phi(tr["omega"])
    expected = phi(tr["omega_dot"]) + w @ w - t_e
    assert len(r["t"]) == len(c) > 1000
    assert np.abs(n - expected).max() <= 1e-12


def test_earth_fixed_body_reads_normal_gravity_and_turns_at_earth_rate():
    run = simulate(PAPER, duration=100.0, seed=0, ideal=True,
                   overrides={"motion": "earth_fixed"})
    tr = run.truth
    c = tr["mat_je"]
    np.testing.assert_allclose(c, np.broadcast_to(c[0], c.shape), atol=1e-14)
    # Expected reading at body point r (from O): -C' g_J - T_E r + Phi(w)^2 r, w = C' u_J,
    # to 2e-14 relative (the plugin turns g and T by the Earth rotation each sample).
    m = mujoco.MjModel.from_xml_path(str(PAPER))
    pos = m.site_pos[[m.site(s).id for s in scenario.SITES]]
    u_j = scenario_field(scenario.load(PAPER), 0).earth_rate
    w = c[0].T @ u_j
    t_e = c[0].T @ tr["T_J"] @ c[0]
    for k in range(4):
        expect = -c[0].T @ tr["gravity"] - t_e @ pos[k] + np.cross(w, np.cross(w, pos[k]))
        np.testing.assert_allclose(run.specific_force[:, k],
                                   np.broadcast_to(expect, (len(run.t), 3)), rtol=0, atol=2e-13)
    # Its direction in inertial space turns with the vertical at u: a vector at angle
    # theta from the Earth's axis sweeps 2 asin(sin(u t / 2) sin(theta)) in t; for the
    # vertical, theta = 90 deg - lat.
    u = np.linalg.norm(u_j)
    lat = np.radians(tr["latitude_deg"])
    f0 = mat_ij(u_j, [0.0])[0] @ c[0] @ run.specific_force[0, 0]
    f1 = mat_ij(u_j, [run.t[-1]])[0] @ c[-1] @ run.specific_force[-1, 0]
    angle = np.arctan2(np.linalg.norm(np.cross(f0, f1)), f0 @ f1)
    theta = np.arccos(f0 @ u_j / (np.linalg.norm(f0) * u))
    assert run.t[-1] == pytest.approx(100.0)
    assert angle == pytest.approx(2 * np.arcsin(np.sin(u * run.t[-1] / 2) * np.sin(theta)),
                                  rel=1e-10)
    vertical = 2 * np.arcsin(np.sin(u * run.t[-1] / 2) * np.cos(lat))
    assert angle == pytest.approx(vertical, rel=1e-6)  # f0 is within ~1e-7 rad of up
    assert np.degrees(angle) * 60 == pytest.approx(17.01, abs=0.01)  # arcminutes in 100 s


def test_plugin_matches_mujoco_accelerometer_without_gradient():
    # Second oracle: with T = 0, u = 0 and g_O equal to MuJoCo's gravity, the plugin
    # must read what MuJoCo's own accelerometer reads, in a free, tumbling motion.
    g = 9.81
    xml = f"""
    <mujoco>
      <option timestep="0.001" integrator="RK4" gravity="0 0 {-g}"/>
      <extension><plugin plugin="gradnav.gradfield"><instance name="f">
        <config key="tensor" value="0 0 0 0 0 0"/>
        <config key="gravity" value="0 0 {-g}"/>
        <config key="earth_rate" value="0 0 0"/>
      </instance></plugin></extension>
      <worldbody><body name="b" pos="0.1 0.2 0.3">
        <joint type="ball" pos="0 0 0.4" damping="0.01"/>
        <geom type="box" size=".3 .2 .1" mass="3" pos="0.1 0 -0.5"/>
        <site name="s" pos="0.3 -0.2 0.1" quat="0.9 0.1 -0.3 0.2"/>
      </body></worldbody>
      <sensor>
        <plugin name="p" instance="f" objtype="site" objname="s"/>
        <accelerometer name="a" site="s"/>
      </sensor>
    </mujoco>"""
    plugin.load()
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    d.qvel[:] = [1.0, -2.0, 0.5]
    worst = 0.0
    for _ in range(300):
        mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        worst = max(worst, np.abs(d.sensor("p").data - d.sensor("a").data).max())
    assert worst < 1e-12


@pytest.mark.parametrize("cwd", ["/", str(ROOT)], ids=["elsewhere", "in-the-checkout"])
def test_import_mujoco_alone_registers_the_plugin(cwd):
    # A fresh interpreter: `import mujoco` then load any of our files, no other step;
    # also from the checkout, where `testbed` on sys.path is the unbuilt source tree.
    code = (
        "import mujoco, sys\n"
        "for f in sys.argv[1:]:\n"
        "    m = mujoco.MjModel.from_xml_path(f)\n"
        "    d = mujoco.MjData(m)\n"
        "    mujoco.mj_step(m, d)\n"
        "    assert not any(w.number for w in d.warning), f\n"
        "print('ok', len(sys.argv) - 1)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, *map(str, MODELS)],
                          capture_output=True, text=True, cwd=cwd, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"ok {len(MODELS)}"


@pytest.mark.parametrize("model", MODELS, ids=lambda p: p.stem)
def test_plugin_config_in_file_is_the_normal_field_of_its_custom_block(model):
    # The file carries the normal field at its position (what `testbed field --mjcf`
    # prints); anomalies (U, deflection, disturbance) are the testbed's per-run part.
    sc = scenario.load(model)
    (inst,) = sc.spec.plugins
    p = sc.params
    normal = make_field(np.radians(p["latitude_deg"]), p["height_m"], p["field_model"],
                        p["ellipsoid"])
    want = plugin_config(normal)
    # (7.1) is a closed form, computed to a few ulps; the exact ellipsoid field is a
    # difference stencil of boule's potential, good to field.ELLIPSOID_ACCURACY (its
    # rounding differs between numpy and boule releases): checked to what each is worth.
    tensor_atol = field.ELLIPSOID_ACCURACY if p["field_model"] == "ellipsoid" else 1e-20
    for key in ("tensor", "gravity", "earth_rate"):
        got = np.array(inst.config[key].split(), float)
        exp = np.array(want[key].split(), float)
        atol = tensor_atol if key == "tensor" else 1e-20
        np.testing.assert_allclose(got, exp, rtol=1e-12, atol=atol, err_msg=f"{model}: {key}")


def test_version_mismatch_names_both_versions():
    with pytest.raises(plugin.PluginError) as info:
        plugin.check_version("9.9.9")
    msg = str(info.value)
    assert "9.9.9" in msg and mujoco.__version__ in msg and "\n" not in msg


def test_plugin_built_for_another_mujoco_warns_at_import_and_refuses_to_load(tmp_path):
    # A testbed/plugin whose build says 9.9.9, first on sys.path: the entry point that
    # `import mujoco` calls must not break the import, and load() must say why, once.
    import shutil

    installed = Path(plugin.__file__).parent
    assert plugin.LIBRARY.exists(), "the installed package has no plugin"
    pkg = tmp_path / "testbed" / "plugin"
    pkg.mkdir(parents=True)
    (tmp_path / "testbed" / "__init__.py").write_text("")
    shutil.copy(installed / "__init__.py", pkg)
    shutil.copy(plugin.LIBRARY, pkg)
    (pkg / "_build.py").write_text('MUJOCO_VERSION = "9.9.9"\n')
    code = (
        "import warnings\n"
        "with warnings.catch_warnings(record=True) as caught:\n"
        "    warnings.simplefilter('always')\n"
        "    import mujoco\n"
        "print('warned', [str(w.message) for w in caught if '9.9.9' in str(w.message)])\n"
        "from testbed import plugin\n"
        "assert plugin.__file__.startswith(sys.argv[1]), plugin.__file__\n"
        "try:\n"
        "    plugin.load()\n"
        "except plugin.PluginError as exc:\n"
        "    print('refused', exc)\n"
    )
    proc = subprocess.run([sys.executable, "-c", "import sys\n" + code, str(tmp_path)],
                          capture_output=True, text=True, cwd="/", timeout=120,
                          env={**os.environ, "PYTHONPATH": str(tmp_path)})
    assert proc.returncode == 0, proc.stderr
    warned, refused = proc.stdout.splitlines()
    assert warned.startswith("warned ['") and "9.9.9" in warned
    assert refused.startswith("refused ") and "9.9.9" in refused
    assert f"MuJoCo {mujoco.__version__} is running" in refused


def test_outputs_follow_the_contract(tmp_path):
    run_cli("testbed", "simulate", str(PAPER), "--duration", "2", "--seed", "4",
            "--out", str(tmp_path), "--quiet")
    r = np.load(tmp_path / "readings.npz")
    tr = np.load(tmp_path / "truth.npz")
    assert r["t"].shape == (201,) and r["specific_force"].shape == (201, 4, 3)
    for key, shape in [("omega", (201, 3)), ("omega_dot", (201, 3)), ("mat_je", (201, 3, 3)),
                       ("T_J", (3, 3)), ("U", (3, 3)), ("rho", (3,)), ("bias", (4, 3)),
                       ("delta_omega0", (3,)), ("latitude_deg", ()), ("height_m", ()),
                       ("earth_rate", ()), ("pivot_pos", (201, 3)), ("pivot_vel", (201, 3)),
                       ("pivot_acc", (201, 3))]:
        assert tr[key].shape == shape, key
    nav = tomllib.loads((tmp_path / "nav.toml").read_text())
    np.testing.assert_allclose(nav["sensors"]["arms_m"], tr["rho"] + 1e-3, rtol=1e-15)
    np.testing.assert_allclose(nav["prior"]["omega0"], tr["omega"][0] + tr["delta_omega0"])
    d0 = np.abs(tr["delta_omega0"])
    assert np.all((d0 >= 5e-8) & (d0 <= 5e-7))
    assert nav["sensors"]["sample_step_s"] == 0.01
    assert nav["estimate"]["error_model"] == "arm_lengths"
    assert "hint_mat_je" not in nav["estimate"]  # a fixed pivot resolves its branch
    assert not np.any(tr["pivot_pos"]) and not np.any(tr["pivot_acc"])
    # The noise is there, and the same seed gives the same run.
    again = simulate(PAPER, duration=2, seed=4)
    np.testing.assert_array_equal(again.specific_force, r["specific_force"])
    ideal = simulate(PAPER, duration=2, seed=4, ideal=True)
    assert np.std(r["specific_force"] - ideal.specific_force) == pytest.approx(1e-10, rel=0.1)


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (('<numeric name="gradnav/noise_std" data="1e-10"/>',
          '<numeric name="gradnav/noise_std" data="1e-10 2"/>'), "gradnav/noise_std"),
        (('<text name="gradnav/motion" data="sine"/>', '<text name="gradnav/motion" data="spin"/>'),
         "gradnav/motion"),
        (('<site name="nm2" pos="0 1 -0.3" size="0.03"/>', ""), 'site name="nm2"'),
        (('<numeric name="gradnav/height_m" data="5"/>', ""), "gradnav/height_m"),
        (('<site name="nm1" pos', '<site nme="nm1" pos'), "unrecognized attribute: 'nme'"),
        (('<numeric name="gradnav/duration" data="150"/>',
          '<numeric name="gradnav/durations" data="150"/>'), "gradnav/durations"),
        (('<body name="hull">', '<body name="hull" euler="0 0 0.3">'), 'body name="hull"'),
        (('<site name="nm1" pos="1 0 -0.3" size="0.03"/>',
          '<site name="nm1" pos="0.9 0.3 -0.3" size="0.03"/>'), 'site name="nm1"'),
        (('<site name="nm2" pos="0 1 -0.3" size="0.03"/>',
          '<site name="nm2" pos="0 1 -0.3" size="0.03" euler="0.1 0 0"/>'), 'site name="nm2"'),
        (('<text name="gradnav/motion" data="sine"/>',
          '<text name="gradnav/motion" data="dynamics"/>'), "option integrator"),
    ],
)
def test_bad_scenario_is_one_line_naming_the_element(tmp_path, edit, needle):
    text = PAPER.read_text()
    assert edit[0] in text
    bad = tmp_path / "bad.xml"
    bad.write_text(text.replace(edit[0], edit[1]))
    proc = run_cli("testbed", "simulate", str(bad), "--out", str(tmp_path / "o"), "--quiet",
                   check=False)
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    assert str(bad) in line and needle in line


DYNAMICS = [m for m in MODELS if 'data="dynamics"' in m.read_text()]


@pytest.mark.slow
@pytest.mark.parametrize("model", DYNAMICS, ids=lambda p: p.stem)
def test_dynamics_truth_is_one_trajectory(model):
    # The (3.1) check compares quantities of the same instant; this one ties the
    # instants together: omega must be the integral of omega_dot (a torque evaluated
    # off the integrator's stage times breaks it), and the attitude the integral of
    # omega, each against an independent integrator (scipy's).
    from scipy.integrate import cumulative_simpson, solve_ivp
    from scipy.interpolate import CubicSpline
    from scipy.spatial.transform import Rotation

    run = simulate(model, duration=30.0, seed=1, ideal=True)
    tr = run.truth
    t, w = tr["t"], tr["omega"]
    integral = cumulative_simpson(tr["omega_dot"], x=t, axis=0, initial=0)
    assert np.abs(w - w[0] - integral).max() < 2e-8  # Simpson's own error ~5e-9

    u_j = scenario_field(scenario.load(model), 1).earth_rate
    m_ie = np.einsum("nij,njk->nik", mat_ij(u_j, t), tr["mat_je"])
    rate = CubicSpline(t, w)

    def rhs(tt, y):
        return (y.reshape(3, 3) @ phi(rate(tt))).ravel()

    sol = solve_ivp(rhs, (t[0], t[-1]), m_ie[0].ravel(), t_eval=t[::50], method="DOP853",
                    rtol=1e-12, atol=1e-13)
    got = sol.y.T.reshape(-1, 3, 3)
    err = Rotation.from_matrix(np.swapaxes(got, 1, 2) @ m_ie[::50]).magnitude()
    assert err.max() < 2e-6  # spline interpolation of omega: ~4e-7 rad in 30 s
